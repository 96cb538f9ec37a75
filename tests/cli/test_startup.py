"""Start-up: the quick commands never load the heavy libraries (docs/architecture.md,
start-up; the times are measured by bench/startup.py, not here).

Each case runs a command in a fresh interpreter (through typer's CliRunner, so the
command really runs) and lists which of the heavy modules it left in ``sys.modules``.
"""

from __future__ import annotations

import json
import subprocess
import sys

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
    main()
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
    commands = {m.removeprefix("collabslam.cli.") for m in loaded} - {"app", "options"}
    assert commands == {module}, sorted(loaded)


def test_the_whole_app_has_every_subcommand() -> None:
    from typer.main import get_command

    from collabslam.cli.app import COMMANDS, app

    group = get_command(app)
    assert sorted(group.commands) == sorted(COMMANDS)  # type: ignore[attr-defined]
