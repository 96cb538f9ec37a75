"""``collabslam merge``'s direct path from the shell (cli/plain.py): it reads an argument
list only when typer would read it to the same values, and the command it runs then prints,
writes and exits as the typer command does."""

from __future__ import annotations

import inspect
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import typer.main
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from collabslam.cli import merge as merge_cmd
from collabslam.cli import plain
from collabslam.cli.app import build
from collabslam.geometry import Pose2D
from collabslam.io import mapio
from tests.conftest import REPO
from tests.helpers.docs import without_times
from tests.helpers.maps import OFFICE, partial_view

MERGE_APP = build(("merge",))
runner = CliRunner()

#: Tokens of generated argument lists: every flag of the command, values good and bad for
#: each kind, spellings typer reads differently or refuses.
TOKENS = [
    *plain.MERGE_OPTIONS,
    "a.yaml", "b.yaml", "c.yaml", "out.yaml", "--out=o.yaml", "-o=o.yaml", "-oo.yaml",
    "--hypotheses=5", "5", "0", "1", "-3", "1_0", " 7", "1.5", "x", "", "-", "--",
    "2.5", "nan", "inf", "1e1", "90", "91", "45", "0.5", "1.5", "--epsilon=-1",
    "a,b", "a", "a,b,c", "hough", "features", "HOUGH", "Hough", "feat", "--method=features",
    "--json=1", "--json=", "--no-json", "--overwrite=true", "--help", "-h", "--hyp",
    "--theta_res", "--min-overlap=10", "--names=x,y", "--hints=h.json", "-x", "--version",
]  # fmt: skip


def typer_reads(argv: list[str], monkeypatch: pytest.MonkeyPatch) -> tuple[int, Any]:
    """(exit code, the keyword arguments ``run_merge`` got) of the typer command."""
    seen: dict[str, Any] = {}
    params = list(inspect.signature(plain.run_merge).parameters)

    def fake(*args: Any) -> int:
        seen.update(zip(params, args, strict=True))
        return 0

    monkeypatch.setattr(plain, "run_merge", fake)
    res = runner.invoke(MERGE_APP, ["merge", *argv])
    return res.exit_code, seen or None


def test_options_and_defaults_are_the_typer_command_s() -> None:
    click_cmd = typer.main.get_command(MERGE_APP).commands["merge"]  # type: ignore[attr-defined]
    flags = {
        f: p.name for p in click_cmd.params for f in (*p.opts, *p.secondary_opts) if f != "--help"
    }
    flags = {f: n for f, n in flags.items() if f.startswith("-")}
    assert {f: dest for f, (dest, _) in plain.MERGE_OPTIONS.items()} == flags
    signature = inspect.signature(merge_cmd.merge).parameters
    assert {k: p.default for k, p in signature.items() if k != "maps"} == plain.MERGE_DEFAULTS
    assert list(signature) == list(inspect.signature(plain.run_merge).parameters)


@settings(max_examples=400, deadline=None)
@given(
    st.lists(st.sampled_from(["a.yaml", "b.yaml"]), min_size=0, max_size=3),
    st.lists(st.sampled_from(TOKENS), max_size=6),
)
def test_direct_path_reads_what_typer_reads(head: list[str], tail: list[str]) -> None:
    argv = head + tail
    mine = plain.parse_merge(argv)
    if mine is None:
        return  # typer's to parse (and to refuse)
    with pytest.MonkeyPatch.context() as mp:
        code, theirs = typer_reads(argv, mp)
    assert code == 0, argv
    assert theirs == mine, argv


@pytest.mark.parametrize(
    "argv",
    [
        ["a.yaml", "b.yaml", "--json"],
        ["a.yaml", "b.yaml", "c.yaml", "-o", "out/m.yaml", "--overwrite"],
        ["--hypotheses", "20", "a.yaml", "--epsilon=2", "b.yaml", "--method", "features"],
        ["a.yaml", "b.yaml", "--names", "r0,r1", "--hints", "h.json", "--overlay", "p.png"],
        ["a.yaml", "b.yaml", "--theta-res", "0.5", "--min-acceptance", "0.8"],
        ["a.yaml", "b.yaml", "--min-overlap", "100", "--hypotheses", "3", "--hypotheses", "4"],
    ],
)
def test_the_usual_argument_lists_take_the_direct_path(
    argv: list[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    mine = plain.parse_merge(argv)
    assert mine is not None
    assert typer_reads(argv, monkeypatch) == (0, mine)


@pytest.mark.parametrize(
    "argv",
    [
        ["a.yaml", "b.yaml", "--help"],
        ["a.yaml"],  # one map: typer's usage error
        ["a.yaml", "b.yaml", "--hypotheses", "0"],  # out of range
        ["a.yaml", "b.yaml", "--epsilon", "-1"],  # a dash-led value
        ["a.yaml", "b.yaml", "--names", "x"],  # one name for two maps
        ["a.yaml", "b.yaml", "--method", "magic"],
        ["a.yaml", "b.yaml", "--hyp", "3"],  # click has no abbreviations
        ["a.yaml", "--", "b.yaml"],
        ["a.yaml", "b.yaml", "-oout.yaml"],
        ["a.yaml", "b.yaml", "--json=1"],
    ],
)
def test_anything_else_is_left_to_typer(argv: list[str]) -> None:
    assert plain.parse_merge(argv) is None


# -- the whole command, both ways, in fresh processes --------------------------------------

DIRECT = """
import json, sys
from collabslam.cli.plain import merge_direct
status = merge_direct(sys.argv[1:])
sys.stdout.flush()
print(json.dumps({"status": status, "typer": "typer" in sys.modules}))
"""
TYPER = """
import json, sys
from collabslam.cli.app import build
try:
    build(("merge",))(["merge", *sys.argv[1:]], prog_name="collabslam")
except SystemExit as exc:
    status = exc.code
sys.stdout.flush()
print(json.dumps({"status": status, "typer": True}))
"""


def run(code: str, argv: list[str]) -> tuple[int, str, str, bool]:
    """(status, stdout without the probe's line, stderr, typer imported)."""
    proc = subprocess.run(
        [sys.executable, "-c", code, *argv], capture_output=True, text=True, cwd=REPO
    )
    *out, probe = proc.stdout.splitlines(keepends=True)
    doc = json.loads(probe)
    return doc["status"], "".join(out), proc.stderr, doc["typer"]


@pytest.fixture(scope="module")
def maps(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    world = mapio.read(OFFICE)
    d = tmp_path_factory.mktemp("maps")
    true = Pose2D(3.0, -1.0, 0.5)
    mapio.write(d / "robot_0.yaml", partial_view(world, Pose2D(), (-1.0, 12.5), 0.05))
    mapio.write(d / "robot_1.yaml", partial_view(world, true, (7.0, 21.0), 0.05))
    mapio.write(d / "far.yaml", partial_view(world, Pose2D(1.0, 1.0, 2.0), (14.0, 21.0), 0.05))
    return d / "robot_0.yaml", d / "robot_1.yaml", d / "far.yaml"


def test_direct_and_typer_give_the_same_answers(
    maps: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    a, b, far = maps
    cases = {
        "json": [str(a), str(b), "--json"],
        "table": [str(a), str(b)],
        "not confident": [str(a), str(far), "-o", "{d}/m.yaml", "--json"],
        "written": [str(a), str(b), "-o", "{d}/m.yaml", "--overlay", "{d}/o.png"],
    }
    for name, template in cases.items():
        outcomes = []
        for way, code in (("direct", DIRECT), ("typer", TYPER)):
            d = tmp_path / name / way
            d.mkdir(parents=True)
            status, out, err, used_typer = run(code, [t.format(d=d) for t in template])
            assert used_typer == (way == "typer"), name
            files = sorted(p.name for p in d.iterdir())
            body = without_times(json.loads(out)) if "--json" in template else out
            pgm = (d / "m.pgm").read_bytes() if (d / "m.pgm").exists() else None
            outcomes.append((status, body, err, files, pgm))
        assert outcomes[0] == outcomes[1], name
    assert outcomes[0][0] == 0 and outcomes[0][3] == ["m.pgm", "m.yaml", "o.png"]


def test_direct_and_typer_give_the_same_errors(
    maps: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    a, b, _ = maps
    (tmp_path / "taken.yaml").write_text("x")
    bad = tmp_path / "bad.yaml"
    bad.write_text("image: nowhere.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    for argv in (
        [str(a), str(tmp_path / "missing.yaml")],
        [str(a), str(bad), "--json"],
        [str(a), str(b), "-o", str(tmp_path / "taken.yaml")],
        [str(a), str(b), "--hints", str(tmp_path / "missing.json")],
    ):
        direct, typed = run(DIRECT, argv), run(TYPER, argv)
        assert direct[:3] == typed[:3], argv
        assert direct[0] == 1 and direct[2].startswith("collabslam: error: ")
        assert direct[2].count("\n") == 1
    assert (tmp_path / "taken.yaml").read_text() == "x"


def test_the_console_script_imports_no_typer_for_merge(maps: tuple[Path, Path, Path]) -> None:
    a, b, _ = maps
    code = "from collabslam.cli import app; app.main()"  # what the console script runs
    direct = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", code, "merge", str(a), str(b), "--json"],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert direct.returncode == 0, direct.stderr
    imported = {line.rsplit("|", 1)[-1].strip() for line in direct.stderr.splitlines()}
    assert "collabslam.merge.pair" in imported  # -X importtime lists every import
    assert not {m.split(".")[0] for m in imported} & {"typer", "click", "rich"}
    assert json.loads(direct.stdout)["confident"] is True
    # a usage error still gets typer's message and status
    usage = subprocess.run(
        [sys.executable, "-c", code, "merge", str(a), "--hypotheses", "0", str(b)],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert usage.returncode == 2 and "must be >= 1, got 0" in usage.stderr


# -- the summary's tables without rich ------------------------------------------------------

WORDS = st.text(alphabet="abcxyz0189.-;:()#<>=", min_size=0, max_size=9)
CELL = st.lists(WORDS, min_size=1, max_size=4).map(" ".join)


def rich_text(specs: list[plain.TableSpec], width: int) -> str:
    import io

    from rich.console import Console

    buffer = io.StringIO()
    Console(file=buffer, width=width, highlight=False).print(plain.rich_tables(specs))
    return buffer.getvalue()


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.tuples(
            CELL,
            st.integers(1, 8).flatmap(
                lambda n: st.tuples(
                    st.lists(CELL, min_size=n, max_size=n).map(tuple),
                    st.lists(st.lists(CELL, min_size=n, max_size=n).map(tuple), max_size=4),
                )
            ),
        ),
        min_size=1,
        max_size=3,
    ),
    st.integers(20, 140),
)
def test_plain_tables_are_what_rich_prints(
    tables: list[tuple[str, tuple[tuple[str, ...], list[tuple[str, ...]]]]], width: int
) -> None:
    specs: list[plain.TableSpec] = [(title, heads, rows) for title, (heads, rows) in tables]
    text = plain.plain_tables(specs, width)
    if text is not None:
        assert text == rich_text(specs, width)


def test_the_summary_is_rich_s_table(maps: tuple[Path, Path, Path]) -> None:
    from collabslam.merge import fusion

    a, b, far = maps
    for pair in ((a, b), (a, far)):
        result = fusion.merge_maps([mapio.read(p) for p in pair], names=["r0", "r1"])
        specs = plain.summary_tables(result)
        text = plain.plain_tables(specs, 500)
        assert text is not None and text == rich_text(specs, 500)
        # a declined pair's reasons make its table wider than 80 columns: rich wraps them
        narrow = plain.plain_tables(specs, 80)
        assert (narrow is None) == (not result.confident)
        assert narrow is None or narrow == rich_text(specs, 80)


def test_the_plain_table_is_printed_only_where_rich_would_style_nothing(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv("COLUMNS", raising=False)
    for name in ("FORCE_COLOR", "TTY_COMPATIBLE", "TTY_INTERACTIVE", "JUPYTER_COLUMNS"):
        monkeypatch.delenv(name, raising=False)
    assert plain._plain_width() is not None  # pytest's captured stdout is not a terminal
    monkeypatch.setenv("COLUMNS", "123")
    assert plain._plain_width() == 123
    monkeypatch.setenv("FORCE_COLOR", "1")
    assert plain._plain_width() is None
