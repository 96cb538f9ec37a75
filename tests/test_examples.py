"""The console examples of README.md and docs/ are run and compared with what they show
(tests/helpers/examples.py: whitespace and table boxes ignored, timings masked, ``...``
elides). The quick ones run here; the full check (the demo runs, videos and whole studies,
several minutes) is ``python -m tests.helpers.examples README.md docs/*.md``, run by hand
after a change that moves figures (README, Development)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.helpers import examples

DOCS = [Path("README.md"), *sorted(Path("docs").glob("*.md"))]


def test_the_comparison_masks_timings_and_elides() -> None:
    shown = ["runs/demo: 3000 ticks, 300 s simulated in 8.7 s (35x real time), 271 detections",
             '{"path": [[0.0, 1.0], ...], "time_s": 0.0007, ...}',
             "7 points, length 15.067 m, cost 16.397, 11.1 ms          (stderr)"]  # fmt: skip
    printed = (
        "runs/demo: 3000 ticks, 300 s simulated in 62.0 s (5x real time), 271 detections\n"
        '{"path": [[0.0, 1.0], [2.0, 3.0]], "time_s": 0.00123, "expanded": 4}\n'
        "7 points, length 15.067 m, cost 16.397, 30.6 ms\n"
    )
    assert examples.pattern(shown).fullmatch(examples.normalise(printed))
    # a figure that changed is a mismatch, a timing is not
    assert not examples.pattern(shown).fullmatch(
        examples.normalise(printed.replace("271 detections", "270 detections"))
    )
    table = "┃ map ┃ x (m) ┃\n│ a   │ 0.000 │\n"
    assert examples.pattern([" map  x (m)", " a    0.000"]).fullmatch(examples.normalise(table))


def test_every_doc_with_examples_parses() -> None:
    found = {p.name: examples.parse(p) for p in DOCS}
    assert len(found["README.md"]) >= 15
    assert all(e.command.startswith("collabslam") for e in found["navigation.md"])


def quick(example: examples.Example) -> bool:
    """Runs in a moment: needs no earlier run (runs/...) and no real data (../shared)."""
    return example.runs and "runs/" not in example.command and "../shared" not in example.command


WITH_QUICK = [p for p in DOCS if any(quick(e) and e.expected for e in examples.parse(p))]


@pytest.mark.slow  # a subprocess per command (about 20 s per doc on the shared machine)
@pytest.mark.parametrize("doc", WITH_QUICK, ids=[p.name for p in WITH_QUICK])
def test_quick_examples_print_what_the_docs_show(doc: Path) -> None:
    cwd = examples.scratch()
    for example in filter(quick, examples.parse(doc)):
        code, output = examples.run(example, cwd)
        if example.expected:
            match = examples.pattern(example.expected).fullmatch(examples.normalise(output))
            assert match, f"{example.source}: $ {example.command}\n{output}"
