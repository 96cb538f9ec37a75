"""Start-up: the quick commands never load the heavy libraries (docs/architecture.md,
start-up; the times are measured by bench/startup.py, not here).

Each case runs a command in a fresh interpreter (through typer's CliRunner, so the
command really runs) and lists which of the heavy modules it left in ``sys.modules``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

#: Libraries that cost a large part of a second to import or initialise: numba (and its
#: LLVM), scipy (numba's BLAS check imports it), the physics and bag readers, plotting,
#: pydantic (typer >= 0.29 imports it to parse options), rich's Markdown (typer's rich help).
HEAVY = ("numba", "llvmlite", "scipy", "pymunk", "rosbags", "matplotlib", "pydantic")

PROBE = """
import json, sys
from typer.testing import CliRunner
from collabslam.cli.app import app
result = CliRunner().invoke(app, json.loads(sys.argv[1]))
loaded = {m.split(".")[0] for m in sys.modules} | ({"rich.markdown"} & set(sys.modules))
loaded = sorted(loaded)
print(json.dumps({"exit": result.exit_code, "output": result.output, "loaded": loaded}))
"""


def loaded_by(args: list[str], *, code: str = PROBE) -> tuple[int, set[str]]:
    """(exit code, top-level modules loaded) of ``collabslam ARGS`` in a fresh process."""
    proc = subprocess.run(
        [sys.executable, "-c", code, json.dumps(args)],
        capture_output=True,
        text=True,
        cwd=REPO,
        check=True,
    )
    doc = json.loads(proc.stdout.splitlines()[-1])
    assert doc["exit"] == 0, doc["output"]
    return doc["exit"], set(doc["loaded"])


@pytest.mark.parametrize(
    "args",
    [
        ["--help"],
        ["merge", "--help"],
        ["info", "maps/office.yaml"],
        ["info", "maps/office.yaml", "--json"],
        ["plan", "maps/office.yaml", "--start", "2.5,7.1", "--goal", "17.5,12", "--smooth"],
        ["merge", "maps/office.yaml", "maps/office.yaml", "--json"],
    ],
    ids=["help", "merge-help", "info", "info-json", "plan", "merge"],
)
def test_quick_commands_load_no_heavy_library(args: list[str]) -> None:
    _, loaded = loaded_by(args)
    assert not loaded & set(HEAVY), f"{args} loaded {sorted(loaded & set(HEAVY))}"


def test_help_loads_neither_numpy_nor_rich_markdown() -> None:
    _, loaded = loaded_by(["--help"])
    assert not loaded & {"numpy", "cv2", "yaml", "rich.markdown"}, sorted(loaded)


def test_info_on_a_pgm_map_needs_no_opencv() -> None:
    _, loaded = loaded_by(["info", "maps/office.yaml"])
    assert "numpy" in loaded and "cv2" not in loaded


def test_orb_pipeline_alone_loads_no_numba() -> None:
    # the feature baseline's own pipeline (map_merge's steps) must not pay for our kernels:
    # bench/startup.py compares the merge's wall time with it
    code = """
import json, sys
from collabslam.io import mapio
from collabslam.merge.features import estimate_features
est = estimate_features(mapio.read("maps/office.yaml"), mapio.read("maps/office.yaml"))
assert est.estimated
loaded = sorted({m.split(".")[0] for m in sys.modules})
print(json.dumps({"exit": 0, "output": "", "loaded": loaded}))
"""
    _, loaded = loaded_by([], code=code)
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))


SHELL_PROBE = """
import json, sys
from collabslam.cli.app import main
sys.argv = ["collabslam", *json.loads(sys.argv[1])]
try:
    main(quick_exit=False)
except SystemExit as e:
    code = e.code or 0
else:
    code = 0
mods = sorted(m for m in sys.modules if m.startswith("collabslam.cli."))
print(json.dumps({"exit": code, "output": "", "loaded": mods}), file=sys.__stdout__)
"""


@pytest.mark.parametrize(
    ("args", "module"),
    [
        (["info", "maps/office.yaml", "--json"], "info"),
        (["merge", "maps/office.yaml", "maps/office.yaml", "--json"], "merge"),
    ],
    ids=["info", "merge"],
)
def test_a_command_from_the_shell_builds_only_its_subcommand(args: list[str], module: str) -> None:
    # main() registers only the named subcommand: the other seven modules (and their click
    # commands) are not built for it
    _, loaded = loaded_by(args, code=SHELL_PROBE)
    commands = {m.removeprefix("collabslam.cli.") for m in loaded}
    commands -= {"app", "options", "plain", "root"}  # the shared modules
    assert commands == {module}, sorted(loaded)


def test_the_whole_app_has_every_subcommand() -> None:
    from typer.main import get_command

    from collabslam.cli.app import COMMANDS, app

    group = get_command(app)
    assert sorted(group.commands) == sorted(COMMANDS)  # type: ignore[attr-defined]


def _shell(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    """``collabslam ARGS`` as the console script runs it (main() with its quick exit)."""
    code = "import sys; sys.argv[0] = 'collabslam'; from collabslam.cli.app import main; main()"
    return subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=cwd
    )


def test_quick_exit_keeps_outputs_stdout_and_status(tmp_path: Path) -> None:
    # merge, info and plan end with os._exit once they returned: what they wrote and
    # printed must be complete and the exit status the command's own
    out = tmp_path / "merged.yaml"
    office = str(REPO / "maps/office.yaml")
    done = _shell(["merge", office, office, "--json", "-o", str(out)], REPO)
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout)  # the whole object reached the pipe
    assert doc["confident"] is True
    assert out.exists() and out.with_suffix(".pgm").exists()
    info = _shell(["info", str(out), "--json"], REPO)
    assert info.returncode == 0 and json.loads(info.stdout)["width"] > 0
    missing = _shell(["merge", office, str(out.with_name("nope.yaml"))], REPO)
    assert missing.returncode == 1
    assert missing.stderr.strip().splitlines() == [
        f"collabslam: error: {out.with_name('nope.yaml')}: map YAML not found"
    ]
    usage = _shell(["plan", office, "--start", "x"], REPO)
    assert usage.returncode == 2 and "Usage" in usage.stderr


def test_exit_status_follows_sys_exit() -> None:
    from collabslam.cli.app import QUICK_EXIT, exit_status

    assert exit_status(None) == 0 and exit_status(3) == 3
    assert exit_status("a message") == 1
    assert set(QUICK_EXIT) == {"merge", "info", "plan"}


def test_other_commands_exit_through_the_interpreter() -> None:
    # --version is not a quick command: main() raises SystemExit as before (atexit
    # handlers and the interpreter's shutdown run)
    import signal

    from collabslam.cli.app import main

    argv, handler = sys.argv, signal.getsignal(signal.SIGTERM)
    sys.argv = ["collabslam", "--version"]
    try:
        with pytest.raises(SystemExit) as exc:
            main()
    finally:
        sys.argv = argv
        signal.signal(signal.SIGTERM, handler)
    assert exc.value.code in (0, None)
