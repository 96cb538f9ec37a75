"""Start-up: wall time of whole commands from a fresh process, beside their in-process time
and beside the m-explore-style ORB pipeline run the same way.

For each command, ``--repeats`` fresh subprocesses are timed (wall clock from spawn to exit,
and the child's CPU time, user + system, which a loaded machine inflates less); the
median is printed. One more run per command is made first with an empty numba cache
(``NUMBA_CACHE_DIR`` pointing at a fresh folder): the "cold" figure, what the first call
after an install costs. The in-process figure is the
same work called in this process after a warm-up (median of ``--repeats``): what the
command does once its libraries are loaded.

Commands (inputs made from the real maps in ../shared/maps and written to a temporary
folder; merge pairs as in bench/merge_speed.py, a W x W crop and the plan rotated by 37
degrees, W = ``--size``):

- ``help``: ``collabslam --help``
- ``info``: ``collabslam info A.yaml`` (the table), in-process: read + stats
- ``plan``: ``collabslam plan maps/office.yaml --start 2.5,7.1 --goal 17.5,12``,
  in-process: costmap + A* (``PlanResult.time_s`` is only the search)
- ``merge``: ``collabslam merge A.yaml B.yaml --json`` (N = ``--hypotheses``), per pair;
  in-process: ``merge_maps`` on the grids already read
- ``merge -o``: ``collabslam merge A.yaml B.yaml -o OUT.yaml --overwrite``: the summary
  table on stdout and the merged map written (no in-process figure)
- ``merge features``: the same with ``--method features``: the ORB pipeline run the same
  way (the ORB search plus our evidence of its answer). The ratio columns divide by this
  row; the merge target is wall <= 1.25 x it.
- ``ORB pipeline``: only what m-explore's map_merge does for a pair, as a bare fresh
  process (no CLI): read the two maps, ORB features, ratio-test matches, RANSAC
  (:func:`collabslam.merge.features.estimate_features`), print the transform.
- ``ORB quick``: the same script with the process settings ``merge``, ``info`` and
  ``plan`` use from the shell (one OpenBLAS thread, ``os._exit`` after the answer is
  printed: cli/app.py), so the two settings' share of the ratio is visible.

Bytecode: the children import collabslam's modules from cached bytecode, as from an
installed package (pip compiles it at install). An editable install run with
``PYTHONDONTWRITEBYTECODE=1`` (as on the shared development machine) would otherwise
compile every collabslam module in every process, 50-70 ms of CPU that no installed copy
pays; the children get a private ``PYTHONPYCACHEPREFIX`` (filled before timing) and no
``PYTHONDONTWRITEBYTECODE``. ``--no-bytecode-cache`` keeps the inherited environment.

Usage (repo root; on a shared machine expect noise, compare CPU columns too)::

    nice python bench/startup.py                       # W = 1000, N = 15, 3 pairs, 7 repeats
    python bench/startup.py --smoke                    # 1 pair, 2 repeats, no cold runs
    python bench/startup.py --only help,info,plan --repeats 11
    python bench/startup.py --repeats 9 --pairs 1 --no-cold --baseline main   # before/after

Every command is run once per round and the rounds repeated (``--repeats``), so a load
spike of a shared machine falls on all of them alike. ``--baseline REF`` adds the rows
``help @REF``, ``info @REF``, ``plan @REF`` and ``merge @REF``: the same commands with
the package as of git REF (exported to a temporary folder that goes first on
PYTHONPATH, with this install's compiled kernels when REF's C sources are the working
tree's, else REF's own compiled with REF's flags), interleaved with this package's.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

WORLDS = ("stage_autolab", "stage_hospital_section", "seed_meeting")
PLAN_ARGS = ["plan", "maps/office.yaml", "--start", "2.5,7.1", "--goal", "17.5,12"]
ORB_SCRIPT = """
import json, sys
from collabslam.io import mapio
from collabslam.merge.features import estimate_features
a, b = mapio.read(sys.argv[1]), mapio.read(sys.argv[2])
t = estimate_features(a, b).transform
print(json.dumps({"x": t.x, "y": t.y, "theta": t.theta}))
"""
#: The same script with the two process settings the merge command uses
#: (cli/app.py, QUICK_EXIT): one OpenBLAS thread (set by the caller's environment here)
#: and os._exit once the answer is printed.
ORB_QUICK_SCRIPT = (
    ORB_SCRIPT
    + """sys.stdout.flush()
import os
os._exit(0)
"""
)


@dataclass
class Row:
    name: str
    wall: list[float]
    cpu: list[float]
    inproc: list[float]
    inproc_cpu: list[float]
    cold: float | None


def _cli() -> list[str]:
    """The console script next to this interpreter, else the app's main through -c."""
    script = Path(sys.executable).with_name("collabslam")
    if script.exists():
        return [str(script)]
    return [sys.executable, "-c", "from collabslam.cli.app import main; main()"]


def run_once(argv: Sequence[str], env: dict[str, str] | None = None) -> tuple[float, float, int]:
    """(wall s, child CPU s, exit code) of one fresh process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode not in (0, 3):
        raise SystemExit(f"{' '.join(argv)}: exit {proc.returncode}: {proc.stderr.decode()}")
    return wall, cpu, proc.returncode


def warm_env(tmp: Path, bytecode_cache: bool) -> dict[str, str]:
    """The children's environment: with ``bytecode_cache``, collabslam's bytecode cached
    in a private folder (compiled here, before any timing) as pip does at install."""
    env = dict(os.environ)
    if bytecode_cache:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(tmp / "pycache")
        import collabslam

        package = str(Path(collabslam.__file__).parent)
        compile_cmd = [sys.executable, "-m", "compileall", "-q", package]
        subprocess.run(compile_cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    return env


def cold_env(tmp: Path, base: dict[str, str]) -> dict[str, str]:
    """An environment with an empty numba cache: the first run after an install (which
    moves the package, so numba's cache no longer matches; pip compiles the libraries'
    bytecode at install, so that stays warm)."""
    folder = Path(tempfile.mkdtemp(dir=tmp, prefix="cold-"))
    env = dict(base)
    env["NUMBA_CACHE_DIR"] = str(folder / "numba")
    return env


def in_process(fn: Callable[[], object], repeats: int) -> tuple[list[float], list[float]]:
    """Wall and CPU seconds of ``repeats`` calls after a warm-up call."""
    fn()  # warm-up: imports, kernels
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return wall, cpu


def make_pairs(maps: Path, size: int, count: int, tmp: Path) -> list[tuple[Path, Path]]:
    from merge_speed import make_pair

    from collabslam.io import mapio

    pairs = []
    for world in WORLDS[:count]:
        a, b, _ = make_pair(mapio.read(maps / f"{world}.yaml"), size)
        pa, pb = tmp / f"{world}_a.yaml", tmp / f"{world}_b.yaml"
        mapio.write(pa, a)
        mapio.write(pb, b)
        pairs.append((pa, pb))
    return pairs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", type=Path, default=Path("../shared/maps"))
    ap.add_argument("--size", type=int, default=1000)
    ap.add_argument("--hypotheses", type=int, default=15)
    ap.add_argument("--pairs", type=int, default=3, help=f"merge pairs (worlds {WORLDS})")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--only", default="help,info,plan,merge,mergeout,features,orb,orbquick")
    ap.add_argument("--no-cold", action="store_true", help="skip the cold-cache runs")
    ap.add_argument(
        "--baseline",
        metavar="REF",
        help="also run help/info/plan/merge of git REF (e.g. main), interleaved with these",
    )
    ap.add_argument("--smoke", action="store_true", help="1 pair, 2 repeats, no cold runs")
    ap.add_argument(
        "--no-bytecode-cache",
        action="store_true",
        help="children inherit the environment (PYTHONDONTWRITEBYTECODE as set)",
    )
    args = ap.parse_args(argv)
    if args.smoke:
        args.pairs, args.repeats, args.no_cold = 1, 2, True
    if not (args.maps / f"{WORLDS[0]}.yaml").exists():
        print(f"{args.maps}: real maps not found (run from the repo root with ../shared)")
        return 1
    only = set(args.only.split(","))
    cli = _cli()
    tmp = Path(tempfile.mkdtemp(prefix="collabslam-startup-"))
    try:
        pairs = make_pairs(args.maps, args.size, args.pairs, tmp)
        rows = measure(args, only, cli, pairs, tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    report(args, rows)
    return 0


def measure(
    args: argparse.Namespace,
    only: set[str],
    cli: list[str],
    pairs: list[tuple[Path, Path]],
    tmp: Path,
) -> list[Row]:
    from collabslam.grid import grid_stats
    from collabslam.io import mapio
    from collabslam.merge import features, fusion
    from collabslam.merge.methods import MergeMethod
    from collabslam.merge.types import SearchConfig
    from collabslam.nav import astar, costmap

    n = args.hypotheses
    a0, b0 = pairs[0]
    commands: list[tuple[str, list[list[str]], Callable[[], object] | None]] = []
    if "help" in only:
        commands.append(("help", [[*cli, "--help"]], None))
    if "info" in only:
        commands.append(("info", [[*cli, "info", str(a0)]], lambda: grid_stats(mapio.read(a0))))
    if "plan" in only:
        office = mapio.read(Path("maps/office.yaml"))

        def plan() -> object:
            cm = costmap.build(office, costmap.CostmapConfig())
            return astar.plan(cm, (2.5, 7.1), (17.5, 12.0))

        commands.append(("plan", [[*cli, *PLAN_ARGS]], plan))
    grids = [(mapio.read(a), mapio.read(b)) for a, b in pairs]
    search = SearchConfig(hypotheses=n)
    if "merge" in only:
        commands.append(
            (
                "merge",
                [
                    [*cli, "merge", str(a), str(b), "--json", "--hypotheses", str(n)]
                    for a, b in pairs
                ],
                lambda: [fusion.merge_maps([a, b], search=search, fused=False) for a, b in grids],
            )
        )
    if "mergeout" in only:
        out = str(tmp / "merged.yaml")
        commands.append(
            (
                "merge -o",
                [
                    [*cli, "merge", str(a), str(b), "-o", out, "--overwrite"]
                    + ["--hypotheses", str(n)]
                    for a, b in pairs
                ],
                None,
            )
        )
    if "features" in only:
        commands.append(
            (
                "merge features",
                [
                    [*cli, "merge", str(a), str(b), "--json", "--method", "features"]
                    for a, b in pairs
                ],
                lambda: [
                    fusion.merge_maps([a, b], method=MergeMethod.FEATURES, fused=False)
                    for a, b in grids
                ],
            )
        )
    if "orb" in only:
        commands.append(
            (
                "ORB pipeline",
                [[sys.executable, "-c", ORB_SCRIPT, str(a), str(b)] for a, b in pairs],
                lambda: [features.estimate_features(a, b) for a, b in grids],
            )
        )
    if "orbquick" in only:
        commands.append(
            (
                "ORB quick",
                [[sys.executable, "-c", ORB_QUICK_SCRIPT, str(a), str(b)] for a, b in pairs],
                None,
            )
        )
    env = warm_env(tmp, not args.no_bytecode_cache)
    quick_env = {**env, "OPENBLAS_NUM_THREADS": env.get("OPENBLAS_NUM_THREADS", "1")}
    envs = {name: quick_env if name == "ORB quick" else env for name, _, _ in commands}
    if args.baseline:
        base = baseline_package(args.baseline, tmp, env)
        path = os.pathsep.join(filter(None, (str(base), env.get("PYTHONPATH"))))
        base_env = {**env, "PYTHONPATH": path}
        for name, argvs, _ in list(commands):
            if name in ("help", "info", "plan", "merge", "merge -o"):
                commands.append((f"{name} @{args.baseline}", argvs, None))
                envs[f"{name} @{args.baseline}"] = base_env
    cold: dict[str, float | None] = {}
    for name, argvs, _ in commands:
        cold[name] = None
        if not args.no_cold:
            cold[name] = statistics.median(run_once(v, cold_env(tmp, envs[name]))[0] for v in argvs)
    wall: dict[str, list[float]] = {name: [] for name, _, _ in commands}
    cpu: dict[str, list[float]] = {name: [] for name, _, _ in commands}
    # every command once per round, rounds repeated: a load spike of the shared machine
    # falls on every command alike instead of on one command's block of runs
    for _ in range(args.repeats):
        for name, argvs, _ in commands:
            for v in argvs:  # interleave the pairs
                w, c, _ = run_once(v, envs[name])
                wall[name].append(w)
                cpu[name].append(c)
    print("  measured the fresh processes", file=sys.stderr, flush=True)
    rows = []
    for name, argvs, fn in commands:
        # per pair in-process: a list over pairs is one call; divide by the pairs
        per = len(argvs)
        iw, ic = ([], []) if fn is None else in_process(fn, args.repeats)
        inproc, inproc_cpu = [t / per for t in iw], [t / per for t in ic]
        rows.append(Row(name, wall[name], cpu[name], inproc, inproc_cpu, cold[name]))
    return rows


def baseline_package(ref: str, tmp: Path, env: dict[str, str]) -> Path:
    """The package as of git ``ref`` in a folder of its own (``git archive`` of core/ and
    cli/ laid out as collabslam/ and collabslam/cli/), with the compiled kernels of this
    install copied in when ref's C sources are the working tree's, and otherwise ref's own
    C sources compiled with the flags of ref's pyproject.toml (setuptools' build_ext, as an
    install builds them). Its bytecode is compiled like this package's."""
    import collabslam

    repo = Path(__file__).resolve().parent.parent
    out = tmp / "baseline"
    out.mkdir()
    archive = subprocess.run(
        ["git", "archive", ref, "core", "cli", "pyproject.toml"],
        cwd=repo,
        check=True,
        capture_output=True,
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(out)], input=archive, check=True)
    (out / "core").rename(out / "collabslam")
    (out / "cli").rename(out / "collabslam" / "cli")
    diff = subprocess.run(
        ["git", "diff", "--quiet", ref, "--", "core/**.c", "core/**/*.c"], cwd=repo
    )
    if diff.returncode == 0:
        installed = Path(collabslam.__file__).resolve().parent
        for so in installed.rglob("*.so"):
            shutil.copy2(so, out / "collabslam" / so.relative_to(installed))
    else:
        build_kernels(out)
    compile_cmd = [sys.executable, "-m", "compileall", "-q", str(out / "collabslam")]
    subprocess.run(compile_cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    return out


def build_kernels(root: Path) -> None:
    """Compile the C extensions listed in ``root/pyproject.toml`` (sources under
    ``root/collabslam``, core/ renamed) in place, with their own compile arguments."""
    import tomllib

    from setuptools import Distribution, Extension
    from setuptools.command.build_ext import build_ext

    spec = tomllib.loads((root / "pyproject.toml").read_text())
    exts = [
        Extension(
            e["name"],
            [str(root / "collabslam" / Path(src).relative_to("core")) for src in e["sources"]],
            extra_compile_args=e.get("extra-compile-args", []),
        )
        for e in spec["tool"]["setuptools"]["ext-modules"]
    ]
    cmd = build_ext(Distribution({"ext_modules": exts}))
    cmd.build_lib = str(root)
    cmd.build_temp = str(root / "build")
    cmd.ensure_finalized()
    cmd.run()


def report(args: argparse.Namespace, rows: list[Row]) -> None:
    load = os.getloadavg()[0]
    print(
        f"start-up: {args.size} x {args.size} merge pairs x {args.pairs}, N = {args.hypotheses}; "
        f"medians of {args.repeats} fresh processes per input; load average {load:.1f} "
        f"on {os.cpu_count()} cores; bytecode "
        + ("inherited environment" if args.no_bytecode_cache else "cached (as installed)")
    )
    print(
        f"{'command':<15} {'wall s':>7} {'min s':>6} {'cpu s':>6} {'in-proc s':>9} "
        f"{'in cpu s':>8} {'cold s':>7} {'wall/ORB':>8} {'cpu/ORB':>7}"
    )
    orb = next((r for r in rows if r.name == "merge features"), None)
    for r in rows:
        wall, cpu = statistics.median(r.wall), statistics.median(r.cpu)
        inproc = f"{statistics.median(r.inproc):9.3f}" if r.inproc else f"{'-':>9}"
        in_cpu = f"{statistics.median(r.inproc_cpu):8.3f}" if r.inproc_cpu else f"{'-':>8}"
        cold = f"{r.cold:7.2f}" if r.cold is not None else f"{'-':>7}"
        ratios = ""
        if orb is not None and r.name.startswith(("merge", "ORB")):
            ratios = (
                f" {wall / statistics.median(orb.wall):8.2f}"
                f" {cpu / statistics.median(orb.cpu):7.2f}"
            )
        print(
            f"{r.name:<15} {wall:7.3f} {min(r.wall):6.3f} {cpu:6.3f} {inproc} {in_cpu} "
            f"{cold}{ratios}"
        )
    merges = [
        r
        for r in rows
        if r.name in ("merge", "merge -o") or r.name.startswith(("merge @", "merge -o @"))
    ]
    for merge in merges:
        for bare_name in ("ORB pipeline", "ORB quick"):
            bare = next((r for r in rows if r.name == bare_name), None)
            if bare is not None:
                print(
                    f"{merge.name} / "
                    f"{'bare ORB pipeline' if bare_name == 'ORB pipeline' else bare_name}: "
                    f"wall {statistics.median(merge.wall) / statistics.median(bare.wall):.2f}, "
                    f"cpu {statistics.median(merge.cpu) / statistics.median(bare.cpu):.2f}"
                )
    print(
        "ratios to `merge --method features` (the ORB pipeline run the same way); targets: "
        "help < 0.3 s, info and plan < 0.5 s wall, merge wall <= 1.25 x ORB"
    )


if __name__ == "__main__":
    raise SystemExit(main())
