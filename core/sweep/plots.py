"""The sweep's figures (PNG, matplotlib's Agg backend), in the style of the paper's Fig. 3.

- ``merge_omega.png``: the best acceptance index so far against N_iter, one panel per
  (pair, stage), one line per epsilon (and theta_r);
- ``merge_omega_hypotheses.png``: the same against the hypotheses evaluated (2N, or 6N
  with epsilon), where epsilon != 0 and epsilon = 0 compare at equal work;
- ``merge_runtime.png``: runtime per hypothesis against N, mean +- std over repeats (the
  merge's process CPU time: wall time on a shared machine measures the other jobs);
- ``sim_coverage.png``: coverage against time, mean over seeds with the min-max band
  (the slowest team of each run), when the runs' metrics have coverage;
- ``sim_t90.png``: time to 90 % coverage against robot count, mean +- std over seeds;
- ``sim_real_time_factor.png``: the real-time factor against robot count (always: it is
  in every metrics.json).

matplotlib is the optional extra ``collabslam[plots]``; without it no figure is drawn and
a note says how to get them (the tables are written either way).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from collabslam.io import mapio
from collabslam.sweep import summary
from collabslam.sweep.spec import Spec

PLOTS_MISSING = (
    "plots skipped: matplotlib is not installed (pip install 'collabslam[plots]'); "
    "the tables are written"
)


def _save(fig: Any, path: Path) -> Path:
    with mapio.atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    return path


def _figure(n: int) -> tuple[Any, list[Any]]:
    import matplotlib.pyplot as plt

    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(
        rows, cols, figsize=(4.2 * cols, 3.3 * rows), squeeze=False, layout="constrained"
    )
    flat = list(axes.ravel())
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


def write_plots(
    out: Path, rows: Sequence[dict[str, Any]], spec: Spec
) -> tuple[tuple[Path, ...], list[str]]:
    """Every figure the rows allow; returns (paths, notes)."""
    try:
        import matplotlib
    except ImportError:
        return (), [PLOTS_MISSING]
    os.environ.setdefault("MPLBACKEND", "Agg")
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    made: list[Path] = []
    notes: list[str] = []
    with plt.rc_context({"axes.grid": True, "grid.alpha": 0.3, "font.size": 9}):
        made += _merge_plots(out, rows)
        paths, more = _sim_plots(out, rows, spec)
        made += paths
        notes += more
    plt.close("all")
    return tuple(made), notes


def _merge_plots(out: Path, rows: Sequence[dict[str, Any]]) -> list[Path]:
    import matplotlib.pyplot as plt

    curves = summary.merge_curves(rows)
    if not curves:
        return []
    panels = list(dict.fromkeys((k[0], k[1]) for k in curves))
    theta_rs = sorted({k[2] for k in curves})
    # one omega scale for every panel (the paper's axes), at least 0.1 tall
    lowest = min(
        float(r["omega_best"]) for by_n in curves.values() for g in by_n.values() for r in g
    )
    low = min(0.9, lowest - 0.01)
    made = []
    for name, xkey, xlabel in (
        ("merge_omega.png", "hypotheses", "N_iter (rotation peaks)"),
        ("merge_omega_hypotheses.png", "hypotheses_evaluated", "hypotheses evaluated"),
    ):
        fig, axes = _figure(len(panels))
        for ax, (pair, stage) in zip(axes, panels, strict=True):
            for key, by_n in curves.items():
                if (key[0], key[1]) != (pair, stage):
                    continue
                ns = sorted(by_n)
                xs = [by_n[n][0][xkey] for n in ns]
                best = [max(float(r["omega_best"]) for r in by_n[n]) for n in ns]
                so_far = np.maximum.accumulate(best)
                label = f"eps {key[3]}" + (f", theta_r {key[2]:g}" if len(theta_rs) > 1 else "")
                style = (
                    "-"
                    if len(theta_rs) == 1
                    else ["-", "--", ":", "-."][theta_rs.index(key[2]) % 4]
                )
                ax.plot(xs, so_far, style, marker="o", markersize=3, label=label)
            ax.set_title(f"{pair} {stage}")
            ax.set_xlabel(xlabel)
            ax.set_ylabel("best omega so far")
            ax.set_ylim(low, 1.002)
            ax.xaxis.get_major_locator().set_params(integer=True)
            ax.legend(fontsize=7)
        fig.suptitle("Acceptance index against search effort (cf. paper Fig. 3)")
        made.append(_save(fig, out / name))
        plt.close(fig)
    have_cpu = all("cpu_time_per_hypothesis_s" in r for r in rows if r.get("study") == "merge")
    col = "cpu_time_per_hypothesis_s" if have_cpu else "time_per_hypothesis_s"
    what = "CPU time" if have_cpu else "time"
    fig, axes = _figure(len(panels))
    for ax, (pair, stage) in zip(axes, panels, strict=True):
        for key, by_n in curves.items():
            if (key[0], key[1]) != (pair, stage):
                continue
            ns = sorted(by_n)
            stats = [summary.mean_std(r.get(col) for r in by_n[n]) for n in ns]
            mean = np.array([1000.0 * (m or 0.0) for m, _ in stats])
            std = np.array([1000.0 * (s or 0.0) for _, s in stats])
            ax.errorbar(
                ns,
                mean,
                yerr=std,
                marker="o",
                markersize=3,
                capsize=2,
                label=f"eps {key[3]}, theta_r {key[2]:g}",
            )
        ax.set_title(f"{pair} {stage}")
        ax.set_xlabel("N_iter (rotation peaks)")
        ax.xaxis.get_major_locator().set_params(integer=True)
        ax.set_ylabel(f"{what} per hypothesis (ms)")
        ax.set_ylim(bottom=0)
        ax.legend(fontsize=7)
    fig.suptitle(f"Runtime ({what}) per hypothesis, mean +- std over repeats (eq. 5)")
    made.append(_save(fig, out / "merge_runtime.png"))
    plt.close(fig)
    return made


def _label(keys: Sequence[str], values: Sequence[Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in zip(keys, values, strict=True)) or "all"


def _slowest_curve(row: dict[str, Any]) -> tuple[np.ndarray, np.ndarray] | None:
    teams = summary.coverage_teams(row)
    curves = []
    for t in teams:
        c = row.get("series", {}).get(f"coverage.{t}.curve")
        if c:
            arr = np.asarray(c, dtype=np.float64)
            if arr.ndim == 2 and arr.shape[1] == 2:
                curves.append(arr)
    if not curves:
        return None
    ts = curves[0][:, 0]
    ys = np.min([np.interp(ts, c[:, 0], c[:, 1]) for c in curves], axis=0)
    return ts, ys


def _sim_plots(
    out: Path, rows: Sequence[dict[str, Any]], spec: Spec
) -> tuple[list[Path], list[str]]:
    import matplotlib.pyplot as plt

    sim = [r for r in rows if r.get("study") == "simulate"]
    if not sim:
        return [], []
    grid_keys = [k for k, _ in spec.sim_grid]
    x_key = "robot_count"
    line_keys = [k for k in grid_keys if k not in ("seed", "robots")]
    made: list[Path] = []
    notes: list[str] = []
    has_cov = any(summary.coverage_teams(r) for r in sim)
    groups = summary.sim_groups(sim, [k for k in grid_keys if k != "seed"])
    if has_cov:
        fig, axes = plt.subplots(figsize=(6.5, 4.2), layout="constrained")
        for key, group in groups.items():
            got = [c for c in (_slowest_curve(r) for r in group) if c is not None]
            if not got:
                continue
            t_end = max(float(c[0][-1]) for c in got)
            ts = np.linspace(0.0, t_end, 200)
            ys = np.array([np.interp(ts, c[0], c[1]) for c in got])
            line = axes.plot(
                ts, ys.mean(axis=0), label=_label([k for k in grid_keys if k != "seed"], key)
            )
            axes.fill_between(
                ts, ys.min(axis=0), ys.max(axis=0), alpha=0.2, color=line[0].get_color()
            )
        axes.axhline(0.9, color="grey", lw=0.8, ls="--")
        axes.set_xlabel("time (s)")
        axes.set_ylabel("coverage of the reachable free area")
        axes.set_title("Coverage against time (mean over seeds, min-max band)")
        if axes.get_legend_handles_labels()[0]:
            axes.legend(fontsize=7)
        made.append(_save(fig, out / "sim_coverage.png"))
        plt.close(fig)
    else:
        notes.append("no coverage in the runs' metrics.json: coverage plots skipped")
    metrics = [("real_time_factor", "real-time factor", "sim_real_time_factor.png")]
    if has_cov:
        metrics.insert(0, ("t90", "time to 90 % coverage (s)", "sim_t90.png"))
    for metric, ylabel, name in metrics:
        fig, ax = plt.subplots(figsize=(5.5, 3.8), layout="constrained")
        lines: dict[tuple[Any, ...], dict[int, list[float]]] = {}
        for r in sim:
            value = summary.slowest(r, "t90_s") if metric == "t90" else r.get(metric)
            if value is None:
                continue
            lk = tuple(r.get(k) for k in line_keys)
            lines.setdefault(lk, {}).setdefault(int(r[x_key]), []).append(float(value))
        for lk, by_x in lines.items():
            xs = sorted(by_x)
            m = [float(np.mean(by_x[x])) for x in xs]
            s = [float(np.std(by_x[x])) for x in xs]
            ax.errorbar(xs, m, yerr=s, marker="o", capsize=3, label=_label(line_keys, lk))
        ax.set_xlabel("robots")
        ax.set_ylabel(ylabel)
        ax.set_xticks(sorted({int(r[x_key]) for r in sim}))
        if ax.get_legend_handles_labels()[0]:  # (no run reached 90 %: an empty plot)
            ax.legend(fontsize=7)
        made.append(_save(fig, out / name))
        plt.close(fig)
    return made, notes
