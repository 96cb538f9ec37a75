"""Merge accuracy on a widened set: maps and worlds the merge was never tuned on.

Families of pairs (every pair in its own random frames, truth known):

- ``plans``: procedural floor plans (:mod:`collabslam.merge.floorplans`): 7 styles (rooms
  off a corridor, double-line walls, thick walls, a corridor loop, cubicle farms, an open
  floor of round pillars, a nearly half-turn-symmetric plan), each world written in its
  storage form (trinary PGM, anti-aliased RGB PNG, Stage-style grey PNG) and read back
  with ``mapio.read``; LIDAR-along-path pairs (:func:`evaluation.make_pair`) and
  rectangular window pairs (:func:`evaluation.make_window_pair`) at 30 / 50 / 70 %.
- ``public``: ``seed_custom_medium`` (../shared/maps; hand-made, 0.15 m cells), path and
  window pairs; window pairs of the seven worlds ``merge_accuracy.py`` tunes on.
- ``logs``: the Intel and ACES corrected CARMEN logs (../shared/datasets) split into two
  overlapping halves (:mod:`collabslam.merge.logpairs`): drawn at the reference poses with
  seeded SLAM-like distortion, and mapped by our SLAM (:class:`collabslam.slam.mapper.Slam`)
  from the reference odometry (the issue's "Intel halves mapped with collabslam slam").
- ``sim``: our simulator's SLAM maps (3 robots exploring 360 s, default noise) on several
  worlds; every pair merged with the run's rendezvous hints; truth: each map placed by the
  rigid fit of its SLAM trajectory onto its true one (from the log's ticks), as for the
  log halves (the relative start poses would charge a map's drift, up to 0.3 m, to the
  merge).

Held out, fixed before any tuning and never tuned on (``HELD_OUT``): plan seeds 2-4 of every
style and every ``cubicles`` plan; ``seed_custom_medium``; the ACES log; simulator runs on
every world but ``office``, ``rooms_0`` and ``loop_0``. The rest is the tuning part.

Success: RMS displacement of B's occupied cells under the found vs the true transform <= 3
cells (B's). Overlap bins: measured overlap < 30 %, 30-50 %, >= 50 %. Beside it (never
instead of it) the report gives an additional figure with a stated rule for the pairs whose
truth is itself a rigid fit of a distorted map (log halves, simulator maps): right within
3 cells + 2 x the larger of the two maps' fit residuals (``distortion_aware_success``).

Usage (from the repo root; sim runs are cached in --cache)::

    nice python bench/merge_wide.py --dump runs/merge_wide.json
    nice python bench/merge_wide.py --families plans --styles rooms,double --cases 1 \
        --dump runs/wide_p1a.json                      # one part (docs/merge.md runs five)
    nice python bench/merge_wide.py --quick            # smoke size
    python bench/merge_wide.py --from-dump runs/wide_*.json --tune   # threshold search
    python bench/merge_wide.py --from-dump runs/merge_wide.json [more dumps, pooled]
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import math
import statistics
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from collabslam.errors import MergeError
from collabslam.geometry import Pose2D, compose, relative
from collabslam.grid import OccupancyGrid
from collabslam.io import hints as hintsio
from collabslam.io import mapio
from collabslam.merge import evaluation, floorplans, logpairs
from collabslam.merge.decision import distorted_reasons
from collabslam.merge.evaluation import TUNED_WORLDS, MergeCase
from collabslam.merge.pair import merge_pair
from collabslam.merge.types import Distorted, PairResult, Thresholds

SHARED = Path("../shared")
TUNING_WORLDS = TUNED_WORLDS
OVERLAPS = (0.3, 0.5, 0.7)
PLAN_SEEDS = (0, 1, 2, 3, 4)
SIM_WORLDS = ("office", "rooms_0", "loop_0", "rooms_2", "loop_2", "cubicles_2", "double_3")
#: Log splits (where the log is cut, fraction shared) and drawing warps.
LOG_SPLITS = ((0.5, 0.0), (0.35, 0.1), (0.65, 0.1))
LOG_WARPS = {
    "exact": logpairs.Warp(),
    "slam-like": logpairs.Warp(scale=0.002, bend=0.0003, jitter_xy=0.01, jitter_theta=0.002),
    "bent": logpairs.Warp(scale=0.004, bend=0.0006, jitter_xy=0.02, jitter_theta=0.004),
}
SUCCESS_CELLS = evaluation.SUCCESS_CELLS
BINS = ((0.0, 0.3, "<30%"), (0.3, 0.5, "30-50%"), (0.5, 1.01, ">=50%"))
TARGETS = {"30-50%": 0.80, ">=50%": 0.95}


def held_out(family: str, world: str) -> bool:
    """The held-out part of the widened set (fixed before tuning; never tuned on)."""
    if family == "plans":
        style, seed = world.rsplit("_", 1)
        return style == "cubicles" or int(seed) >= 2
    if family == "public":
        return world == "seed_custom_medium"
    if family == "logs":
        return world.startswith("aces")
    if family == "sim":
        return world not in ("office", "rooms_0", "loop_0")
    raise ValueError(family)


@dataclass
class Outcome:
    family: str
    world: str
    kind: str  # path / window / drawn:<warp> / slam / sim
    held_out: bool
    overlap: float
    error: float  # cells of B
    success: bool
    confident: bool
    time_s: float
    truth: dict[str, float]
    evidence: dict[str, Any] = field(default_factory=dict)
    hypotheses: list[dict[str, Any]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def bin(self) -> str:
        return next(b for lo, hi, b in BINS if lo <= self.overlap < hi)


def score_case(
    family: str,
    kind: str,
    case: MergeCase,
    result: PairResult,
    *,
    extra: dict[str, Any] | None = None,
) -> Outcome:
    """An Outcome: the answer's error and evidence, and every hypothesis's own error."""
    err = evaluation.rms_error(case.b, result.transform, case.transform)
    first = result.hypotheses[0].transform if result.hypotheses else result.transform
    hyps = evaluation.hypothesis_records(case.b, result.hypotheses, case.transform, first)
    ev = {
        k: v for k, v in result.to_json().items() if k not in ("hypotheses", "transform", "time_s")
    }
    return Outcome(
        family=family,
        world=case.world,
        kind=kind,
        held_out=held_out(family, case.world),
        overlap=float(case.overlap),
        error=err,
        success=err <= SUCCESS_CELLS,
        confident=result.confident,
        time_s=result.time_s,
        truth=case.transform.to_json(),
        evidence=ev,
        hypotheses=hyps,
        extra={**(extra or {}), "res_b": case.b.resolution},
    )


# -- plans and public maps -----------------------------------------------------------------
def plan_world(style: floorplans.Style, seed: int, cache: Path) -> tuple[str, OccupancyGrid, Path]:
    """The plan ``<style>_<seed>`` written in its storage form and read back."""
    name = f"{style.value}_{seed}"
    plan = floorplans.make_plan(
        style, np.random.default_rng([2024, seed, list(floorplans.Style).index(style)]), name=name
    )
    img, meta = floorplans.render(plan, np.random.default_rng([2025, seed]))
    ext = "pgm" if plan.storage is floorplans.Storage.PGM else "png"
    cache.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(cache / f"{name}.{ext}"), img[..., ::-1] if img.ndim == 3 else img)
    meta["image"] = f"{name}.{ext}"
    yml = cache / f"{name}.yaml"
    yml.write_text(yaml.safe_dump(meta))
    return name, mapio.read(yml), yml


def map_pairs(
    family: str, name: str, world: OccupancyGrid, kinds: tuple[str, ...], cases: int, seed: int
) -> Iterator[tuple[str, MergeCase]]:
    for kind in kinds:
        for o in OVERLAPS:
            for i in range(cases):
                rng = evaluation.case_rng(seed, f"{family}/{name}/{kind}", o, i)
                if kind == "path":
                    yield kind, evaluation.make_pair(world, overlap=o, rng=rng, name=name)
                else:
                    yield kind, evaluation.make_window_pair(world, overlap=o, rng=rng, name=name)


# -- logs ------------------------------------------------------------------------------------
#: Seeded odometry drift of the "slam-drift" pairs: a scale error of the distance driven
#: (std), a heading drift per metre driven (std, rad/m; drawn once per half) and per-scan
#: noise of the increments (m, rad).
DRIFT_SCALE, DRIFT_TURN, DRIFT_XY, DRIFT_THETA = 0.02, 0.01, 0.01, 0.005


def drifted_odometry(poses: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(N, 3) odometry that drifts away from ``poses``: each increment between consecutive
    poses scaled by one drawn scale error, turned by a drawn heading drift per metre, plus
    per-scan Gaussian noise, integrated from the first pose."""
    scale = 1.0 + rng.normal(0.0, DRIFT_SCALE)
    turn = rng.normal(0.0, DRIFT_TURN)
    out = [Pose2D(*poses[0])]
    for k in range(1, poses.shape[0]):
        d = relative(Pose2D(*poses[k - 1]), Pose2D(*poses[k]))
        dist = math.hypot(d.x, d.y)
        nx, ny = rng.normal(0.0, DRIFT_XY, 2)
        noisy = Pose2D(
            d.x * scale + nx,
            d.y * scale + ny,
            d.theta + turn * dist + rng.normal(0.0, DRIFT_THETA),
        )
        out.append(compose(out[-1], noisy))
    return np.array([p.as_array() for p in out])


def slam_half(
    log: logpairs.LaserLog, half: tuple[int, int], rng: np.random.Generator | None = None
) -> tuple[OccupancyGrid, np.ndarray]:
    """One half mapped by our SLAM (:class:`collabslam.slam.mapper.Slam`, default settings)
    from the log's corrected odometry, or from :func:`drifted_odometry` given ``rng``: its
    map and its trajectory (SLAM frame). Returns at 40 m or beyond are no-returns."""
    from collabslam.slam.mapper import Slam, SlamConfig

    poses = log.poses[half[0] : half[1]]
    odom = poses if rng is None else drifted_odometry(poses, rng)
    slam = Slam(SlamConfig())
    for k in range(half[1] - half[0]):
        r = log.ranges[half[0] + k].copy()
        r[r >= 40.0] = np.inf
        slam.update(Pose2D(*odom[k]), r, log.angles, max_range=40.0)
    return slam.grid(), slam.trajectory


def log_pairs(
    names: tuple[str, ...], seed: int, with_slam: bool
) -> Iterator[tuple[str, MergeCase, dict[str, Any]]]:
    for name in names:
        path = SHARED / "datasets" / f"{name}-corrected.log.gz"
        if not path.exists():
            print(f"{path}: not found, skipped", file=sys.stderr)
            continue
        log = logpairs.read_log(path)
        for (split, shared), (wname, warp) in itertools.product(LOG_SPLITS, LOG_WARPS.items()):
            rng = np.random.default_rng(
                [seed, len(name), int(split * 100), int(shared * 100), len(wname)]
            )
            lc = logpairs.make_log_pair(log, split=split, shared=shared, warp=warp, rng=rng)
            yield (
                f"drawn:{wname}",
                lc.case,
                {"split": split, "shared": shared, "distortion": lc.distortion},
            )
        if with_slam:
            for (split, shared), drift in itertools.product(LOG_SPLITS, (False, True)):
                ha, hb = logpairs.halves(log.scans, split, shared)
                rng = np.random.default_rng([seed, len(name), int(split * 100), 7])
                (ga, ta), (gb, tb) = (slam_half(log, h, rng if drift else None) for h in (ha, hb))
                lc = logpairs.log_case(log, (ha, hb), (ga, gb), (ta, tb))
                yield (
                    "slam-drift" if drift else "slam",
                    lc.case,
                    {"split": split, "shared": shared, "distortion": lc.distortion},
                )


# -- simulator -------------------------------------------------------------------------------
def sim_run(world: str, map_yaml: Path, seed: int, cache: Path) -> Path:
    """A 3-robot exploration run on ``map_yaml`` (cached in ``cache/<world>_s<seed>``)."""
    run_dir = cache / f"{world}_s{seed}"
    if (run_dir / "metrics.json").exists():
        return run_dir
    from collabslam.sim import loop, scenario

    doc = {
        "map": str(map_yaml.resolve()),
        "duration": 360.0,
        "seed": seed,
        "robots": [{"name": f"robot_{k}", "start": "random"} for k in range(3)],
        "controller": {"type": "explore"},
        "slam": {"enabled": True, "every": 0.0},
    }
    sc = scenario.parse(doc, base=map_yaml.parent)
    loop.run(sc, run_dir, overwrite=True)
    return run_dir


def sim_placements(run_dir: Path, every: int = 10) -> dict[str, tuple[Pose2D, float]]:
    """Where each robot's SLAM map lies in the world: the rigid fit of its SLAM trajectory
    onto its true one (:func:`logpairs.placement`, every ``every``-th tick), and the fit's
    RMS residual (m), as for the log halves: a SLAM map that drifted is not a rigid copy of
    the world, and the relative start poses place its late parts up to its drift off."""
    true: dict[str, list[list[float]]] = {}
    slam: dict[str, list[list[float]]] = {}
    with (run_dir / "log.jsonl").open() as f:
        ticks = 0
        for line in f:
            if '"type":"tick"' not in line[:20]:
                continue
            ticks += 1
            if (ticks - 1) % every:
                continue
            rec = json.loads(line)
            for name, r in rec["robots"].items():
                true.setdefault(name, []).append(r["true"])
                slam.setdefault(name, []).append(r["slam"])
    return {n: logpairs.placement(np.array(slam[n]), np.array(true[n])) for n in true}


def sim_pairs(
    run_dir: Path, world: str
) -> Iterator[tuple[MergeCase, list[Any], list[Any], dict[str, Any]]]:
    """Every pair of a run's SLAM maps with the run's hints between the two robots; truth
    from :func:`sim_placements` (the relative start poses are recorded too)."""
    with (run_dir / "log.jsonl").open() as f:
        header = json.loads(f.readline())
    starts = {r["name"]: Pose2D(*r["start"]) for r in header["robots"]}
    names = sorted(starts)
    grids = {n: mapio.read(run_dir / f"{n}.yaml") for n in names}
    detections = hintsio.read_hints(run_dir / "detections.json")
    placed = sim_placements(run_dir)
    for i, j in itertools.combinations(names, 2):
        ph = hintsio.pair_hints(detections, i, j)
        truth = relative(placed[i][0], placed[j][0])
        overlap = _sim_overlap(grids[i], grids[j], truth)
        case = MergeCase(
            a=grids[i],
            b=grids[j],
            transform=truth,
            overlap=overlap,
            target_overlap=float("nan"),
            world=world,
            path_a=np.zeros((0, 3)),
            path_b=np.zeros((0, 3)),
        )
        extra = {
            "distortion": (placed[i][1], placed[j][1]),
            "starts_truth": relative(starts[i], starts[j]).to_json(),
        }
        yield case, list(ph.transforms), list(ph.anchors), extra


def _sim_overlap(a: OccupancyGrid, b: OccupancyGrid, t: Pose2D) -> float:
    """Known overlap of two SLAM maps placed by the true transform ``t``, on A's lattice."""
    rc = np.argwhere(~b.unknown)
    pts = b.cell_to_world(rc)
    c, s = math.cos(t.theta), math.sin(t.theta)
    q = np.stack([c * pts[:, 0] - s * pts[:, 1] + t.x, s * pts[:, 0] + c * pts[:, 1] + t.y], axis=1)
    cells = a.world_to_cell(q)
    ok = a.in_bounds(cells)
    kb = np.zeros(a.shape, bool)
    kb[cells[ok, 0], cells[ok, 1]] = True
    ka = ~a.unknown
    both = np.count_nonzero(ka & kb)
    return both / max(1, min(int(ka.sum()), int(kb.sum())))


# -- tables ----------------------------------------------------------------------------------
def _pct(k: int, n: int) -> str:
    return f"{100.0 * k / n:5.1f}%" if n else "    -"


def table(outs: list[Outcome], key: Callable[[Outcome], str], title: str) -> str:
    groups: dict[str, list[Outcome]] = {}
    for o in outs:
        groups.setdefault(key(o), []).append(o)
    cols = ("success", "confident", "conf-right", "conf-wrong", "right|conf")
    head = f"{title:38} {'n':>4} " + " ".join(f"{c:>10}" for c in cols) + f" {'t med':>6}"
    lines = [head]
    for k in sorted(groups):
        sel = groups[k]
        n = len(sel)
        conf = [o for o in sel if o.confident]
        right = sum(o.success for o in sel)
        cr = sum(o.success for o in conf)
        cw = len(conf) - cr
        tmed = statistics.median(o.time_s for o in sel)
        lines.append(
            f"{k:38} {n:>4} {_pct(right, n):>10} {_pct(len(conf), n):>10} {_pct(cr, n):>10} "
            f"{_pct(cw, n):>10} {_pct(cr, len(conf)):>10} {tmed:6.3f}"
        )
    return "\n".join(lines)


#: The additional, stated success rule for pairs whose truth is itself uncertain (log
#: halves and simulator maps, placed by a rigid trajectory fit): an error within
#: SUCCESS_CELLS plus DISTORTION_SLACK times the larger of the two maps' fit residuals
#: (their own distortion, metres, in B's cells) counts as right. Other pairs: the 3-cell
#: rule unchanged. Reported beside, never instead of, the 3-cell figures.
DISTORTION_SLACK = 2.0


def distortion_aware_success(o: Outcome) -> bool:
    dist = o.extra.get("distortion")
    if not dist:
        return o.success
    slack = DISTORTION_SLACK * max(dist) / float(o.extra.get("res_b", 0.05))
    return o.error <= SUCCESS_CELLS + slack


#: Bins of the omega x walls lead (quality margin) for the calibration table.
QM_BINS = (-1.0, 0.02, 0.06, 0.2, 0.5, 2.0)


def tier(o: Outcome) -> str:
    """Which tier accepted a confident answer (the distortion-tolerant one reads the wide
    evidence, which the merge computes only when the other two decline)."""
    if not o.confident:
        return "declined"
    return "distortion-tolerant" if o.evidence.get("distorted") else "strict or tolerant"


def calibration(outs: list[Outcome], part: str) -> str:
    """Precision of 'confident' (confident and right / confident) per bin of the omega x
    walls lead and per accepting tier; success of all answers in the bin."""
    lines = [
        f"calibration, {part}: {'bin':>22} {'n':>4} {'success':>8} {'confident':>9} "
        f"{'precision':>9}"
    ]

    def row(label: str, sel: list[Outcome]) -> str:
        conf = [o for o in sel if o.confident]
        right = sum(o.success for o in conf)
        return (
            f"{'':{len(part) + 14}}{label:>22} {len(sel):>4} "
            f"{_pct(sum(o.success for o in sel), len(sel)):>8} {_pct(len(conf), len(sel)):>9} "
            f"{_pct(right, len(conf)):>9}"
        )

    for lo, hi in zip(QM_BINS, QM_BINS[1:], strict=False):
        sel = [o for o in outs if lo <= o.evidence.get("quality_margin", 0.0) < hi]
        lab = f"lead {max(lo, 0.0) if lo > -1 else '<0':}-{hi if hi < 2 else ''}"
        lines.append(row(lab if lo > -1 else f"lead < {hi}", sel))
    for t in ("strict or tolerant", "distortion-tolerant"):
        lines.append(row(t, [o for o in outs if tier(o) == t]))
    return "\n".join(lines)


def report(outs: list[Outcome]) -> str:
    split = lambda o: "held-out" if o.held_out else "tuned"  # noqa: E731
    parts = [
        table(outs, lambda o: f"{split(o)} {o.bin}", "split, overlap bin"),
        table(outs, lambda o: f"{split(o)} {o.family}", "split, family"),
        table(
            outs,
            lambda o: f"{split(o)} {o.family} {o.kind.split(':')[0]} {o.bin}",
            "split, family, kind, bin",
        ),
        table(outs, lambda o: f"{split(o)[:4]} {o.world}", "split, world"),
    ]
    lines = []
    ok = True
    for part in ("held-out", "tuned"):
        sel = [o for o in outs if split(o) == part]
        for b, target in TARGETS.items():
            binned = [o for o in sel if o.bin == b]
            if binned:
                rate = sum(o.success for o in binned) / len(binned)
                met = rate >= target
                ok &= met or part == "tuned"
                verdict = "met" if met else "NOT met"
                lines.append(
                    f"{part:8} success {b:>6}: {100 * rate:5.1f}% "
                    f"(target {100 * target:.0f}%) {verdict}"
                )
        if sel:
            right = sum(o.success for o in sel)
            lines.append(
                f"{part:8} success overall: {right} of {len(sel)} ({_pct(right, len(sel))})"
            )
            cw = sum(o.confident and not o.success for o in sel)
            lines.append(
                f"{part:8} confident-but-wrong: {cw} of {len(sel)} "
                f"({100 * cw / len(sel):.2f}%, target <= 1%)"
            )
            bins = ", ".join(
                f"{b} {_pct(sum(map(distortion_aware_success, g)), len(g)).strip()}"
                for b in TARGETS
                if (g := [o for o in sel if o.bin == b])
            )
            cwd = sum(o.confident and not distortion_aware_success(o) for o in sel)
            lines.append(
                f"{part:8} (additional rule: <= {SUCCESS_CELLS:g} cells + {DISTORTION_SLACK:g} x "
                f"the maps' own distortion) success {bins}; confident-but-wrong {cwd} of {len(sel)}"
            )
            ok &= cw / len(sel) <= 0.01 or part == "tuned"
    for part in ("held-out", "tuned"):
        sel = [o for o in outs if split(o) == part]
        if sel:
            parts.append(calibration(sel, part))
    intel = [
        o
        for o in outs
        if o.family == "logs" and o.world.startswith("intel") and o.kind.startswith("slam")
    ]
    for o in intel:
        t = o.hypotheses[0] if o.hypotheses else {}
        lines.append(
            f"intel halves ({o.kind}, split {o.extra.get('split')}): error {o.error * 0.05:.3f} m, "
            f"theta error {t.get('theta_error_deg', float('nan')):.2f} deg, confident {o.confident}"
            f" {'; '.join(o.evidence.get('reasons', []))}"
        )
    return (
        "\n\n".join(parts)
        + "\n\n"
        + "\n".join(lines)
        + f"\n\nheld-out targets {'met' if ok else 'NOT met'}"
    )


#: The grid searched by --tune for the distortion-tolerant tier's thresholds.
TUNE_GRID = {
    "distorted_min_wall_agreement": (0.85, 0.9, 0.93, 0.95),
    "distorted_max_contradiction": (0.01, 0.02, 0.03, 0.05),
    "distorted_min_margin": (0.3, 0.5, 0.7),
    "distorted_min_quality_margin": (0.06, 0.1, 0.2, 0.3),
}


def redecide(o: Outcome, thr: Thresholds) -> bool:
    """``o``'s confidence under the distortion-tolerant thresholds of ``thr`` (exact: the
    merge records the wide evidence whenever the strict and tolerant tiers declined and
    the overlap and omega floors passed, which is the only case the tier decides)."""
    d = o.evidence.get("distorted")
    if not d:
        return o.confident
    return not distorted_reasons(Distorted(**d), o.evidence["quality_margin"], thr)


def tune(outs: list[Outcome]) -> str:
    """The distortion-tolerant tier's thresholds searched over TUNE_GRID on the *tuning*
    part only: fewest confident-but-wrong, then most confident-right; ties go to the
    strictest setting (the held-out part is never read here)."""
    sel = [o for o in outs if not o.held_out]
    rows = []
    for values in itertools.product(*TUNE_GRID.values()):
        thr = replace(Thresholds(), **dict(zip(TUNE_GRID, values, strict=True)))
        conf = [redecide(o, thr) for o in sel]
        right = sum(c and o.success for c, o in zip(conf, sel, strict=True))
        wrong = sum(c and not o.success for c, o in zip(conf, sel, strict=True))
        intel = sum(
            c and o.success
            for c, o in zip(conf, sel, strict=True)
            if o.family == "logs" and o.world.startswith("intel") and o.kind.startswith("slam")
        )
        wa, dc, mg, qm = values
        rows.append(((wrong, -right, -intel, -wa, dc, -mg, -qm), values, wrong, right, intel))
    rows.sort(key=lambda r: r[0])
    lines = [
        f"tuning part: {len(sel)} pairs; {sum(o.success for o in sel)} right; "
        f"{sum(bool(o.evidence.get('distorted')) for o in sel)} reach the distortion tier",
        "conf-wrong conf-right intel-slam-right  " + " ".join(k[10:] for k in TUNE_GRID),
    ]
    for _, values, wrong, right, intel in rows[:15]:
        lines.append(f"{wrong:10} {right:10} {intel:16}  " + " ".join(f"{v:g}" for v in values))
    return "\n".join(lines)


def merge_code_sha1() -> str:
    h = hashlib.sha1()
    for path in sorted(Path(evaluation.__file__).parent.glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    return h.hexdigest()[:10]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--families", default="plans,public,logs,sim")
    ap.add_argument("--styles", help="comma-separated floor-plan styles (default: all)")
    ap.add_argument("--cases", type=int, default=2, help="pairs per world, kind and overlap")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--quick", action="store_true", help="smoke size: window pairs of 14 plans only"
    )
    ap.add_argument("--cache", type=Path, default=Path("runs/merge_wide"))
    ap.add_argument("--dump", type=Path)
    ap.add_argument("--from-dump", type=Path, nargs="+", help="report of these dumps, pooled")
    ap.add_argument("--sim-seeds", type=lambda v: tuple(int(x) for x in v.split(",")), default=(1,))
    ap.add_argument(
        "--tune", action="store_true", help="with --from-dump: search the tier's thresholds"
    )
    ap.add_argument("--only", choices=("tuned", "held-out"), help="run one part only")
    args = ap.parse_args(argv)
    if args.from_dump:
        outs = [
            Outcome(**c) for path in args.from_dump for c in json.loads(path.read_text())["cases"]
        ]
        for o in outs:  # the decisions under the current thresholds (exact: see redecide)
            o.confident = redecide(o, Thresholds())
        print(tune(outs) if args.tune else report(outs))
        return 0
    families = [f for f in args.families.split(",") if f]
    if not SHARED.is_dir():
        print(f"{SHARED}: not found (run from the repo root with ../shared present)")
        return 1
    outs: list[Outcome] = []
    t_start = time.perf_counter()

    def keep(family: str, world: str) -> bool:
        if args.only is None:
            return True
        return held_out(family, world) == (args.only == "held-out")

    def run(
        family: str, kind: str, case: MergeCase, extra: dict[str, Any] | None = None, **kw: Any
    ) -> None:
        if not (case.a.occupied.any() and case.b.occupied.any()):
            print(f"{family} {case.world} {kind}: a map without walls, skipped", file=sys.stderr)
            return
        try:
            r = merge_pair(case.a, case.b, **kw)
        except MergeError as exc:  # e.g. no candidate at all: a failed, declined merge
            r = PairResult(Pose2D(), 0.0, False, (), 0.0, reasons=(str(exc),))
        o = score_case(family, kind, case, r, extra=extra)
        outs.append(o)
        mark = ("ok " if o.success else "XX ") + ("C" if o.confident else "-")
        print(
            f"{family:6} {o.world:22} {kind:16} ov {o.overlap:.2f} err {o.error:8.2f} {mark}",
            file=sys.stderr,
            flush=True,
        )

    plan_cache = args.cache / "plans"
    # smoke size: seed 0 (tuning) and 2 (held out) of every style, window pairs only
    seeds = PLAN_SEEDS[:1] + PLAN_SEEDS[2:3] if args.quick else PLAN_SEEDS
    kinds = ("window",) if args.quick else ("path", "window")
    cases = 1 if args.quick else args.cases
    plan_files: dict[str, Path] = {}
    if "plans" in families or "sim" in families:
        for style in floorplans.Style:
            if args.styles and style.value not in args.styles.split(","):
                continue
            for s in seeds:
                name, world, yml = plan_world(style, s, plan_cache)
                plan_files[name] = yml
                if "plans" in families and keep("plans", name):
                    for kind, case in map_pairs("plans", name, world, kinds, cases, args.seed):
                        run("plans", kind, case)
    if "public" in families and not args.quick:
        for name in ("seed_custom_medium", *TUNING_WORLDS):
            if not keep("public", name):
                continue
            world = mapio.read(SHARED / "maps" / f"{name}.yaml")
            kinds = ("path", "window") if name == "seed_custom_medium" else ("window",)
            for kind, case in map_pairs("public", name, world, kinds, cases, args.seed):
                run("public", kind, case)
    if "logs" in families and not args.quick:
        names = tuple(n for n in ("intel", "aces") if keep("logs", n))
        for kind, case, extra in log_pairs(names, args.seed, with_slam=True):
            run("logs", kind, case, extra)
    if "sim" in families and not args.quick:
        for world in SIM_WORLDS:
            if not keep("sim", world):
                continue
            yml = Path("maps/office.yaml") if world == "office" else plan_files.get(world)
            if yml is None:
                continue
            for s in args.sim_seeds:
                run_dir = sim_run(world, yml, s, args.cache / "sim")
                for case, hints, anchors, extra in sim_pairs(run_dir, world):
                    extra["run"] = run_dir.name
                    run("sim", "sim", case, extra, hints=hints, anchors=anchors)
    elapsed = time.perf_counter() - t_start
    print(
        f"merge code sha1 {merge_code_sha1()}; {len(outs)} pairs; {elapsed:.0f} s (shared machine)"
    )
    print(report(outs))
    if args.dump:
        args.dump.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.dump.with_suffix(".tmp")
        tmp.write_text(
            json.dumps(
                {
                    "format": "collabslam-merge-wide",
                    "version": 1,
                    "merge_sha1": merge_code_sha1(),
                    "cases": [o.__dict__ for o in outs],
                }
            )
        )
        tmp.replace(args.dump)
        print(f"dump: {args.dump}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
