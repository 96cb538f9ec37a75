"""Merge accuracy: Hough-spectrum merge vs the m-explore-style feature baseline.

Builds partial-map pairs from the real maps in ../shared/maps with
:mod:`collabslam.merge.evaluation` (LIDAR along random paths, overlap 30/50/70 %, random frames
and origins), runs both methods on every pair and prints, per method and overlap: success
rate (RMS displacement of B's occupied cells <= 3 cells), confident rate, confident-but-
wrong rate and runtime; then per world. ``--dump FILE`` writes per-case evidence (and every
Hough hypothesis with its own error) as JSON for calibrating the confidence thresholds;
``--figure`` plots the right/wrong distributions of the evidence.

Usage (from the repo root; figures depend on machine load)::

    nice python bench/merge_accuracy.py                 # 7 worlds x 3 overlaps x 10 cases
    nice python bench/merge_accuracy.py --quick         # smoke size (CI)
    nice python bench/merge_accuracy.py --cases 20 --dump runs/merge_eval.json

Case ``i`` of world ``w`` at overlap ``o`` is seeded by ``evaluation.case_rng(seed, w, o,
i)``, so any subset of worlds or a different ``--cases`` reproduces the same pairs.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import statistics
import sys
import time
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from collabslam.io import mapio
from collabslam.merge import evaluation, fusion
from collabslam.merge import features as merge_features
from collabslam.merge.methods import MergeMethod
from collabslam.merge.pair import merge_pair
from collabslam.merge.types import PairResult, SearchConfig, Thresholds

WORLDS = evaluation.TUNED_WORLDS
OVERLAPS = (0.3, 0.5, 0.7)
METHODS = ("hough", "features")
TARGETS = {0.3: 0.80, 0.5: 0.95, 0.7: 0.95}
MAX_CONFIDENT_WRONG = 0.01
FIGURE = Path("docs/figures/merge_eval_confidence.png")


@dataclass
class Outcome:
    """One method on one case."""

    method: str
    world: str
    target: float
    overlap: float
    error: float
    success: bool
    confident: bool
    time_s: float
    true: dict[str, float] = field(default_factory=dict)
    evidence: dict[str, Any] = field(default_factory=dict)
    hypotheses: list[dict[str, Any]] = field(default_factory=list)


def merge_code_sha1() -> str:
    """sha1 (10 digits) of the merge package's source files, in name order."""
    h = hashlib.sha1()
    for path in sorted(Path(evaluation.__file__).parent.glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    return h.hexdigest()[:10]


def search_config(options: dict[str, float]) -> SearchConfig:
    """The default SearchConfig with ``options`` (SearchConfig field names) changed."""
    known = {f.name for f in fields(SearchConfig)}
    bad = sorted(set(options) - known)
    if bad:
        raise SystemExit(f"--hough-option: not SearchConfig fields: {', '.join(bad)}")
    return replace(SearchConfig(), **options)  # type: ignore[arg-type]


def _evidence(r: PairResult) -> dict[str, Any]:
    return {
        "acceptance": r.acceptance,
        "overlap_cells": r.overlap,
        "wall_agreement": r.wall_agreement,
        "contradiction": r.contradiction,
        "margin": r.margin,
        "quality_margin": r.quality_margin,
        "overlap_fraction": r.overlap_fraction,
        "score": r.score,
        "reasons": list(r.reasons),
        "distorted": None if r.distorted is None else r.distorted.to_json(),
    }


def run_case(
    case: evaluation.MergeCase, method: str, options: dict[str, float] | None = None
) -> Outcome:
    if method == "hough":
        r = merge_pair(case.a, case.b, search=search_config(options or {}))
    else:
        r = merge_features.merge_pair_features(case.a, case.b)
    err = evaluation.rms_error(case.b, r.transform, case.transform)
    hyps = []
    if method == "hough":
        hyps = evaluation.hypothesis_records(case.b, r.hypotheses, case.transform, r.transform)
    return Outcome(
        method=method,
        world=case.world,
        target=case.target_overlap,
        overlap=case.overlap,
        error=err,
        success=err <= evaluation.SUCCESS_CELLS,
        confident=r.confident,
        time_s=r.time_s,
        true=case.transform.to_json(),
        evidence=_evidence(r),
        hypotheses=hyps,
    )


def _pct(k: int, n: int) -> str:
    return f"{100.0 * k / n:5.1f}%" if n else "    -"


def _outcome(c: dict[str, Any]) -> Outcome:
    """An Outcome back from a --dump case."""
    keys = (
        "acceptance",
        "overlap_cells",
        "wall_agreement",
        "contradiction",
        "margin",
        "score",
        "reasons",
    )
    return Outcome(
        method=c["method"],
        world=c["world"],
        target=c["target_overlap"],
        overlap=c["overlap"],
        error=c["error_cells"],
        success=c["success"],
        confident=c["confident"],
        time_s=c["time_s"],
        true=c.get("true", {}),
        evidence={k: c[k] for k in keys},
        hypotheses=c["hypotheses"],
    )


def _row(sel: list[Outcome]) -> dict[str, Any]:
    n = len(sel)
    conf = [x for x in sel if x.confident]
    times = sorted(x.time_s for x in sel)
    return {
        "n": n,
        "overlap": statistics.mean(x.overlap for x in sel),
        "success": sum(x.success for x in sel),
        "confident": len(conf),
        "wrong": sum(not x.success for x in conf),
        "right_conf": sum(x.success for x in conf),
        "t50": statistics.median(times),
        "t90": times[min(n - 1, int(math.ceil(0.9 * n)) - 1)],
    }


def tables(outs: list[Outcome], *, markdown: bool = False) -> tuple[str, bool]:
    """The result tables as text (or Markdown); True when the Hough method meets every
    target (success per overlap, and confident-but-wrong <= 1 % per overlap)."""
    ok = True
    head = [
        "method",
        "overlap",
        "n",
        "meas. overlap",
        "success",
        "target",
        "confident",
        "confident-but-wrong",
        "success if confident",
        "t median",
        "t p90",
    ]
    rows: list[list[str]] = []
    for method in METHODS:
        groups = [
            (f"{o:.0%}", [x for x in outs if x.method == method and x.target == o])
            for o in OVERLAPS
        ]
        groups.append(("all", [x for x in outs if x.method == method]))
        for label, sel in groups:
            if not sel:
                continue
            r = _row(sel)
            target = TARGETS.get(float(label[:-1]) / 100, 0.0) if label != "all" else 0.0
            rows.append(
                [
                    method,
                    label,
                    str(r["n"]),
                    f"{r['overlap']:.2f}",
                    _pct(r["success"], r["n"]),
                    f"{target:.0%}" if target else "",
                    _pct(r["confident"], r["n"]),
                    _pct(r["wrong"], r["n"]),
                    _pct(r["right_conf"], r["confident"]),
                    f"{r['t50']:.3f} s",
                    f"{r['t90']:.3f} s",
                ]
            )
            if method == "hough" and label != "all":
                ok &= r["success"] / r["n"] >= target
                ok &= r["wrong"] / r["n"] <= MAX_CONFIDENT_WRONG
    worlds = sorted({x.world for x in outs})
    whead = ["world"] + [f"{m}: success / confident / conf.-wrong" for m in METHODS]
    wrows = []
    for w in worlds:
        cells = [w]
        for method in METHODS:
            sel = [x for x in outs if x.method == method and x.world == w]
            if not sel:
                cells.append("")
                continue
            r = _row(sel)
            cells.append(
                f"{_pct(r['success'], r['n'])} / {_pct(r['confident'], r['n'])} / "
                f"{_pct(r['wrong'], r['n'])}"
            )
        wrows.append(cells)
    out = []
    for title, hd, body in (
        ("per method and target overlap (success: RMS <= 3 cells)", head, rows),
        ("per world, all overlaps", whead, wrows),
    ):
        if markdown:
            out.append(f"**{title}**\n")
            out.append("| " + " | ".join(hd) + " |")
            out.append("|" + "---|" * len(hd))
            out.extend("| " + " | ".join(c.strip() for c in r) + " |" for r in body)
        else:
            widths = [max(len(hd[i]), *(len(r[i]) for r in body)) for i in range(len(hd))]
            out.append(f"\n{title}")
            out.append("  ".join(h.rjust(wd) for h, wd in zip(hd, widths, strict=True)))
            out.extend(
                "  ".join(c.rjust(wd) for c, wd in zip(r, widths, strict=True)) for r in body
            )
        out.append("")
    return "\n".join(out), ok


def plot(outs: list[Outcome], path: Path) -> None:
    """Right/wrong histograms of the Hough result's evidence (matplotlib, Agg), zoomed on
    where the two overlap (values outside a panel's range are counted in its end bins), with
    the default thresholds drawn as dashed lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sel = [x for x in outs if x.method == "hough"]
    th = Thresholds()
    feats = [
        ("acceptance", "omega (eq. 1)", (0.95, 1.0), th.min_acceptance),
        ("wall_agreement", "wall agreement", (0.8, 1.0), th.min_wall_agreement),
        ("contradiction", "contradiction", (0.0, 0.15), th.max_contradiction),
        ("margin", "margin over runner-up", (0.0, 1.0), th.min_margin),
        ("overlap_cells", "overlap (log10 cells)", (2.0, 5.5), math.log10(th.min_overlap)),
    ]
    fig, axes = plt.subplots(1, len(feats), figsize=(3.6 * len(feats), 3.2))
    for ax, (key, label, (lo, hi), thr) in zip(axes, feats, strict=True):
        right = np.array([x.evidence[key] for x in sel if x.success], float)
        wrong = np.array([x.evidence[key] for x in sel if not x.success], float)
        if key == "overlap_cells":
            right, wrong = np.log10(np.maximum(right, 1)), np.log10(np.maximum(wrong, 1))
        bins = np.linspace(lo, hi, 26)
        for vals, colour, name in ((right, "tab:green", "right"), (wrong, "tab:red", "wrong")):
            ax.hist(
                np.clip(vals, lo, hi),
                bins=bins,
                alpha=0.55,
                color=colour,
                label=f"{name} ({vals.size})",
            )
        if lo <= thr <= hi:
            ax.axvline(thr, color="k", ls="--", lw=1)
        ax.set_xlabel(label)
        ax.set_yscale("log")
    axes[0].set_ylabel("cases")
    axes[0].legend(fontsize=8)
    fig.suptitle(
        "Hough merge, evidence of the chosen transform: right (RMS <= 3 cells) vs "
        "wrong; dashed: default threshold",
        fontsize=10,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=90)
    tmp.replace(path)
    plt.close(fig)


def _grey(g: Any) -> np.ndarray:
    """Picture of a grid, row 0 at the top (as a map image): walls black, free white."""
    im = np.full(g.shape, 0.6)
    im[g.free] = 1.0
    im[g.occupied] = 0.0
    return im[::-1]


def plot_pairs(world: Any, name: str, path: Path, seed: int) -> None:
    """One case per overlap: A and B each in their own frame, and B's walls (red) drawn
    into A (black) with the TRUE transform."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from collabslam.geometry import apply

    fig, axes = plt.subplots(len(OVERLAPS), 3, figsize=(11, 3.4 * len(OVERLAPS)))
    for row, o in zip(axes, OVERLAPS, strict=True):
        case = evaluation.make_pair(
            world, overlap=o, rng=evaluation.case_rng(seed, name, o, 0), name=name
        )
        row[0].imshow(_grey(case.a), cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        row[0].set_title(f"A (target {o:.0%}, measured {case.overlap:.0%})", fontsize=9)
        row[1].imshow(_grey(case.b), cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        t = case.transform
        row[1].set_title(
            f"B (true T_ab: {t.x:.1f} m, {t.y:.1f} m, {math.degrees(t.theta):.0f} deg)", fontsize=9
        )
        rgb = np.repeat(_grey(case.a)[..., None], 3, axis=2)
        pts = apply(case.transform, case.b.cell_to_world(np.argwhere(case.b.occupied)))
        rc = case.a.world_to_cell(pts)
        rc = rc[case.a.in_bounds(rc)]
        rgb[case.a.height - 1 - rc[:, 0], rc[:, 1]] = (0.85, 0.1, 0.1)
        row[2].imshow(rgb, interpolation="nearest")
        row[2].set_title("B's walls (red) in A's frame, true transform", fontsize=9)
        for ax in row:
            ax.set_xticks([])
            ax.set_yticks([])
    fig.suptitle(f"Evaluation pairs from {name} (LIDAR 180 deg, 5.6 m, along random tours)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=80)
    tmp.replace(path)
    plt.close(fig)


def run_groups(
    args: argparse.Namespace,
    worlds: list[str],
    methods: list[str],
    cases: int,
    noise: evaluation.MapperNoise,
    options: dict[str, float],
) -> int:
    """n-map mode: per world, overlap and case, ``args.robots`` maps merged with
    ``fusion.merge_maps``; a map is right when its T_0k is within 3 cells (RMS of its walls)."""
    rows: dict[tuple[str, float], list[tuple[int, int, int, bool, float]]] = {}
    for name in worlds:
        world = mapio.read(args.maps / f"{name}.yaml")
        for o in OVERLAPS:
            for i in range(cases):
                rng = evaluation.case_rng(args.seed, f"{name}/{args.robots}", o, i)
                g = evaluation.make_group(
                    world, robots=args.robots, overlap=o, rng=rng, name=name, noise=noise
                )
                for m in methods:
                    search = search_config(options if m == "hough" else {})
                    r = fusion.merge_maps(list(g.maps), method=MergeMethod(m), search=search)
                    joined = right = wrong = 0
                    for k in range(1, args.robots):
                        t = r.transforms[k]
                        if t is None:
                            continue
                        joined += 1
                        ok = evaluation.rms_error(g.maps[k], t, g.transforms[k]) <= 3.0
                        right += ok
                        wrong += not ok
                    rows.setdefault((m, o), []).append(
                        (joined, right, wrong, right == args.robots - 1, r.time_s)
                    )
            print(f"{name:24} overlap {o:.0%} done", file=sys.stderr, flush=True)
    k = args.robots - 1
    print(
        f"{args.robots} robots per case, {cases} cases per world and overlap; "
        f"mapper noise {args.noise}; merge code sha1 {merge_code_sha1()}"
    )
    print(
        f"{'method':9} {'overlap':>7} {'groups':>6} {'all right':>9} {'maps joined':>11} "
        f"{'joined+right':>12} {'joined+wrong':>12} {'t median':>9}"
    )
    for (m, o), v in sorted(rows.items()):
        n = len(v)
        print(
            f"{m:9} {o:7.0%} {n:6d} {_pct(sum(x[3] for x in v), n):>9} "
            f"{_pct(sum(x[0] for x in v), n * k):>11} {_pct(sum(x[1] for x in v), n * k):>12} "
            f"{_pct(sum(x[2] for x in v), n * k):>12} "
            f"{statistics.median(x[4] for x in v):8.3f}s"
        )
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", type=Path, default=Path("../shared/maps"))
    ap.add_argument("--worlds", default=",".join(WORLDS), help="comma-separated map stems")
    ap.add_argument("--cases", type=int, default=10, help="cases per world per overlap")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--quick", action="store_true", help="smoke size: 1 case, 2 worlds")
    ap.add_argument("--dump", type=Path, help="write per-case evidence JSON here")
    ap.add_argument(
        "--figure",
        type=Path,
        default=None,
        help=f"evidence figure PNG (default {FIGURE}; none with --quick)",
    )
    ap.add_argument("--no-figure", action="store_true")
    ap.add_argument(
        "--resolution-b",
        type=float,
        metavar="M",
        help="draw map B at this resolution (A keeps the world's)",
    )
    ap.add_argument(
        "--robots",
        type=int,
        default=2,
        help="robots per case; > 2 evaluates fusion.merge_maps on n maps",
    )
    ap.add_argument("--markdown", action="store_true", help="print the tables as Markdown")
    ap.add_argument(
        "--from-dump",
        type=Path,
        metavar="JSON",
        help="re-print tables and figure from an earlier --dump, run nothing",
    )
    ap.add_argument(
        "--hough-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a SearchConfig field for the Hough merge, e.g. hypotheses=20 (repeatable)",
    )
    ap.add_argument(
        "--pair-figure",
        type=Path,
        metavar="PNG",
        help="draw example pairs of the first world to this PNG and exit",
    )
    ap.add_argument(
        "--noise",
        default="0,0",
        metavar="XY_M,THETA_DEG",
        help="mapper pose noise per scan (std), e.g. 0.03,0.5; default none",
    )
    args = ap.parse_args(argv)
    if args.figure is None:
        # The smoke size must not overwrite the documented figure.
        args.no_figure |= args.quick
        args.figure = FIGURE
    xy, th = (float(v) for v in args.noise.split(","))
    hough_options: dict[str, float] = {}
    for item in args.hough_option:
        key, _, value = item.partition("=")
        hough_options[key] = int(value) if value.lstrip("-").isdigit() else float(value)
    noise = evaluation.MapperNoise(xy, math.radians(th))
    worlds = [w for w in args.worlds.split(",") if w]
    methods = [m for m in args.methods.split(",") if m]
    cases = args.cases
    if args.quick:
        worlds, cases = worlds[:2], 1
    if args.from_dump:
        dumped = [_outcome(c) for c in json.loads(args.from_dump.read_text())["cases"]]
        text, ok = tables(dumped, markdown=args.markdown)
        print(text)
        if not args.no_figure:
            plot(dumped, args.figure)
            print(f"figure: {args.figure}")
        return 0
    if not args.maps.is_dir():
        print(f"maps folder {args.maps} not found", file=sys.stderr)
        return 1
    if args.pair_figure:
        plot_pairs(
            mapio.read(args.maps / f"{worlds[0]}.yaml"), worlds[0], args.pair_figure, args.seed
        )
        print(f"figure: {args.pair_figure}")
        return 0
    if args.robots > 2:
        return run_groups(args, worlds, methods, cases, noise, hough_options)
    outs: list[Outcome] = []
    gen_times: list[float] = []
    for name in worlds:
        world = mapio.read(args.maps / f"{name}.yaml")
        for o in OVERLAPS:
            for i in range(cases):
                rng = evaluation.case_rng(args.seed, name, o, i)
                t0 = time.perf_counter()
                case = evaluation.make_pair(
                    world,
                    overlap=o,
                    rng=rng,
                    name=name,
                    noise=noise,
                    resolution_b=args.resolution_b,
                )
                gen_times.append(time.perf_counter() - t0)
                for m in methods:
                    outs.append(run_case(case, m, hough_options))
            done = [x for x in outs if x.world == name and x.target == o]
            line = " ".join(
                f"{m} {sum(x.success for x in done if x.method == m)}/{cases}" for m in methods
            )
            print(f"{name:24} overlap {o:.0%}: {line}", file=sys.stderr, flush=True)
    digest = merge_code_sha1()
    print(
        f"mapper noise: {xy} m, {th} deg per scan (std); merge code sha1 {digest}; "
        f"merge_pair options {hough_options or 'default'}; "
        f"B resolution {args.resolution_b or 'as the world'}"
    )
    print(
        f"{len(outs) // max(1, len(methods))} cases; generation median "
        f"{statistics.median(gen_times):.2f} s/case (machine shared with other jobs)"
    )
    text, ok = tables(outs, markdown=args.markdown)
    print(text)
    if args.dump:
        doc = {
            "format": "collabslam-merge-eval",
            "version": 1,
            "seed": args.seed,
            "noise": {"xy_m": xy, "theta_deg": th},
            "merge_sha1": digest,
            "hough_options": hough_options,
            "success_cells": evaluation.SUCCESS_CELLS,
            "cases": [
                {
                    "method": x.method,
                    "world": x.world,
                    "target_overlap": x.target,
                    "overlap": x.overlap,
                    "error_cells": x.error,
                    "success": x.success,
                    "confident": x.confident,
                    "time_s": x.time_s,
                    "true": x.true,
                    **x.evidence,
                    "hypotheses": x.hypotheses,
                }
                for x in outs
            ],
        }
        args.dump.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.dump.with_suffix(".tmp")
        tmp.write_text(json.dumps(doc, indent=1))
        tmp.replace(args.dump)
        print(f"evidence: {args.dump}")
    if not args.no_figure and "hough" in methods:
        plot(outs, args.figure)
        print(f"figure: {args.figure}")
    print("targets met (hough)" if ok else "targets NOT met (hough)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
