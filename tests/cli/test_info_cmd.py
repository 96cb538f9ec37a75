from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from collabslam.cli.app import app
from tests.conftest import all_shared_maps

runner = CliRunner()


def test_version() -> None:
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0 and result.stdout.startswith("collabslam ")


def test_info_json_on_bundled_map() -> None:
    result = runner.invoke(app, ["info", "maps/office.yaml", "--json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert (doc["width"], doc["height"], doc["resolution"]) == (420, 320, 0.05)
    c = doc["counts"]
    assert c["free"] + c["occupied"] + c["unknown"] == 420 * 320
    assert doc["known_bbox_m"] == pytest.approx([0.0, 0.0, 20.0, 15.0])


@pytest.mark.parametrize("yaml_path", all_shared_maps(), ids=lambda p: p.stem)
def test_info_reads_every_shared_map(yaml_path: Path) -> None:
    result = runner.invoke(app, ["info", str(yaml_path), "--json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert doc["counts"]["occupied"] > 0 and doc["counts"]["free"] > 0


def test_info_table_is_human_readable() -> None:
    result = runner.invoke(app, ["info", "maps/office.yaml"])
    assert result.exit_code == 0
    assert "resolution" in result.stdout and "known bbox" in result.stdout


@pytest.mark.parametrize(
    ("yaml_text", "image", "message"),
    [
        ("image: gone.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n", None, "image file not found"),
        ("image: a.pgm\norigin: [0, 0, 0]\n", None, "missing required key 'resolution'"),
        (
            "image: a.pgm\nresolution: -1\norigin: [0, 0, 0]\n",
            None,
            "must be 0.0001 to 1000 m per cell",
        ),
        ("image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n", b"P5\n4 4\n255\n\0\0", "truncated"),
        ("image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n", b"just text\n", "not a PGM"),
        ("[1, 2, 3]\n", None, "must be a mapping"),
        ("image: x/y/z.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n", None, "image file not found"),
    ],
)
def test_bad_maps_give_one_line_and_exit_1(
    tmp_path: Path, yaml_text: str, image: bytes | None, message: str
) -> None:
    if image is not None:
        (tmp_path / "a.pgm").write_bytes(image)
    y = tmp_path / "m.yaml"
    y.write_text(yaml_text)
    result = runner.invoke(app, ["info", str(y)])
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("collabslam: error: ") and message in lines[0]
    assert "Traceback" not in result.output


def test_missing_argument_is_usage_error() -> None:
    assert runner.invoke(app, ["info"]).exit_code == 2


def test_console_script_error_path(tmp_path: Path) -> None:
    import subprocess
    import sys

    y = tmp_path / "m.yaml"
    y.write_text("- not a map\n")
    proc = subprocess.run(
        [sys.executable, "-c", "from collabslam.cli.app import main; main()", "info", str(y)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 1
    assert (
        proc.stderr.strip() == f"collabslam: error: {y}: map YAML must be a mapping "
        "with image/resolution/origin, got list"
    )
