"""Merge confidence calibration: right/wrong evidence distributions and the confident rule.

Reads per-case dumps of ``bench/merge_accuracy.py --dump`` (clean and noisy sets) and,
optionally, simulator runs (``collabslam simulate ... -o DIR``: every pair of the robots'
SLAM maps is merged with the run's hints, truth ``T_ij = relative(start_i, start_j)`` from
the log header), and prints, per set, how many best answers are right and how many are
confident-and-right / confident-but-wrong under the current ``Thresholds``. Draws
the right/wrong distributions of each piece of evidence with its thresholds.

    nice python bench/merge_calibration.py runs/clean.json runs/noisy.json \
        --sim /tmp/ex4 --figure docs/figures/merge_calibration.png
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from collabslam.geometry import Pose2D, relative
from collabslam.io import hints as hintsio
from collabslam.io import mapio
from collabslam.merge.decision import confidence_reasons
from collabslam.merge.evaluation import rms_error
from collabslam.merge.evidence import quality
from collabslam.merge.pair import merge_pair
from collabslam.merge.types import Hypothesis, Thresholds

#: Success radius of the evaluation (RMS displacement of B's occupied cells, in B's cells).
SUCCESS_CELLS = 3.0


@dataclass(frozen=True, slots=True)
class Row:
    """The best hypothesis's evidence of one case, and whether it was right."""

    name: str
    right: bool
    hyp: Hypothesis
    margin: float
    quality_margin: float


def _hypothesis(h: dict[str, Any]) -> Hypothesis:
    return Hypothesis(
        transform=Pose2D(h["x"], h["y"], h["theta"]),
        acceptance=h["acceptance"],
        score=h["score"],
        overlap=h["overlap"],
        wall_agreement=h["wall_agreement"],
        contradiction=h["contradiction"],
        overlap_fraction=h.get("overlap_fraction", 1.0),
    )


def from_dump(path: Path) -> list[Row]:
    """Rows of the hough cases of a merge_accuracy dump (needs ``quality_margin``-era
    dumps for the quality margin; older ones get it recomputed from the hypotheses with
    'clearly different' = more than 2 degrees or 0.4 m apart)."""
    doc = json.loads(path.read_text())
    rows = []
    for c in doc["cases"]:
        if c["method"] != "hough" or not c["hypotheses"]:
            continue
        hs = c["hypotheses"]
        best = hs[0]
        if "quality_margin" in c:
            qm = c["quality_margin"]
        else:
            rivals = [
                quality(_hypothesis(h))
                for h in hs[1:]
                if h["overlap"] >= Thresholds().min_overlap
                and h.get("overlap_fraction", 1.0) >= Thresholds().min_overlap_fraction
                and (
                    abs(math.remainder(h["theta"] - best["theta"], 2 * math.pi)) > math.radians(2)
                    or math.hypot(h["x"] - best["x"], h["y"] - best["y"]) > 0.4
                )
            ]
            qm = quality(_hypothesis(best)) - max(rivals, default=0.0)
        name = f"{c['world']} {round(100 * c['target_overlap'])}%"
        rows.append(Row(name, bool(c["success"]), _hypothesis(best), c["margin"], qm))
    return rows


def from_simulation(run: Path) -> list[Row]:
    """Every pair of a simulator run's SLAM maps, merged with the run's hints."""
    with (run / "log.jsonl").open() as f:
        header = json.loads(f.readline())
    starts = {r["name"]: Pose2D(*r["start"]) for r in header["robots"]}
    names = sorted(starts)
    grids = {n: mapio.read(run / f"{n}.yaml") for n in names}
    hint_file = run / "detections.json"
    detections = hintsio.read_hints(hint_file) if hint_file.exists() else ()
    rows = []
    for i, j in itertools.combinations(names, 2):
        ph = hintsio.pair_hints(detections, i, j)
        r = merge_pair(grids[i], grids[j], hints=ph.transforms, anchors=ph.anchors)
        err = rms_error(grids[j], r.transform, relative(starts[i], starts[j]))
        right = err <= SUCCESS_CELLS
        rows.append(Row(f"{run.name} {i}-{j}", right, r.hypotheses[0], r.margin, r.quality_margin))
    return rows


def confident(row: Row, thr: Thresholds) -> bool:
    return not confidence_reasons(row.hyp, row.margin, row.quality_margin, thr)


def summary(sets: dict[str, list[Row]], thr: Thresholds) -> None:
    print(f"{'set':>14} {'n':>4} {'right':>6} {'conf-right':>10} {'conf-wrong':>10} {'c-b-w %':>8}")
    total_n = total_w = 0
    for name, rows in sets.items():
        n = len(rows)
        cr = sum(r.right and confident(r, thr) for r in rows)
        cw = sum(not r.right and confident(r, thr) for r in rows)
        total_n, total_w = total_n + n, total_w + cw
        right = sum(r.right for r in rows)
        print(f"{name:>14} {n:>4} {right:>6} {cr:>10} {cw:>10} {100 * cw / max(1, n):>7.1f}%")
        for r in rows:
            if not r.right and confident(r, thr):
                h = r.hyp
                print(
                    f"{'':>14} confident-but-wrong: {r.name} omega {h.acceptance:.4f} "
                    f"wall {h.wall_agreement:.3f} contra {h.contradiction:.3f} "
                    f"overlap {h.overlap} margin {r.margin:.2f} lead {r.quality_margin:.3f}"
                )
    print(f"{'all':>14} {total_n:>4} confident-but-wrong {100 * total_w / max(1, total_n):.2f} %")


def figure(sets: dict[str, list[Row]], thr: Thresholds, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for rs in sets.values() for r in rs]
    panels = [
        (
            "omega",
            lambda r: r.hyp.acceptance,
            (0.85, 1.0),
            [thr.min_acceptance, thr.strict_min_acceptance],
        ),
        (
            "wall agreement",
            lambda r: r.hyp.wall_agreement,
            (0.6, 1.0),
            [thr.tolerant_min_wall_agreement, thr.min_wall_agreement],
        ),
        (
            "contradiction",
            lambda r: r.hyp.contradiction,
            (0.0, 0.12),
            [thr.max_contradiction, thr.tolerant_max_contradiction],
        ),
        ("score margin", lambda r: r.margin, (0.0, 1.0), [thr.min_margin, thr.tolerant_min_margin]),
        (
            "omega x walls lead",
            lambda r: r.quality_margin,
            (-0.1, 0.4),
            [thr.min_quality_margin, thr.tolerant_min_quality_margin],
        ),
        (
            "overlap / smaller map",
            lambda r: r.hyp.overlap_fraction,
            (0.0, 1.0),
            [thr.min_overlap_fraction],
        ),
    ]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    for ax, (title, get, lim, lines) in zip(axes.ravel(), panels, strict=True):
        bins = np.linspace(*lim, 41)
        for right, colour, label in ((True, "tab:green", "right"), (False, "tab:red", "wrong")):
            vals = np.clip([get(r) for r in rows if r.right is right], *lim)
            ax.hist(vals, bins=bins, color=colour, alpha=0.6, label=f"{label} (n={len(vals)})")
        for x in lines:
            ax.axvline(x, color="k", ls="--", lw=1)
        ax.set_yscale("log")
        ax.set_title(title)
    axes[0, 0].legend()
    fig.suptitle(
        "best hypothesis evidence, right vs wrong ("
        + ", ".join(f"{k}: {len(v)}" for k, v in sets.items())
        + "); dashed: thresholds"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    print(f"figure: {path}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dumps", nargs="*", type=Path, help="merge_accuracy --dump files")
    ap.add_argument("--sim", action="append", type=Path, default=[], help="simulator run dir")
    ap.add_argument("--figure", type=Path, default=None)
    args = ap.parse_args(argv)
    sets: dict[str, list[Row]] = {}
    for p in args.dumps:
        sets[p.stem] = from_dump(p)
    sim: list[Row] = []
    for run in args.sim:
        sim.extend(from_simulation(run))
    if sim:
        sets["slam"] = sim
    if not sets:
        print("nothing to read: give dumps and/or --sim runs")
        return 1
    thr = Thresholds()
    summary(sets, thr)
    if args.figure is not None:
        figure(sets, thr, args.figure)
    return 0


if __name__ == "__main__":
    sys.exit(main())
