"""Fuzz every loader with generated bad inputs; print the crash count by signature.

A crash is any exception other than collabslam's own error family (which the commands print
as one line): its signature is the exception type and the innermost frame in collabslam
(or the outermost library frame). The cases (tests/helpers/fuzz.py) start from valid files
and break them: nasty scalars (dates, 400/5000-digit integers, inf/nan, 1e300, NUL bytes),
removed/added keys, deep nesting, flipped bytes, cut files. Target: 0 crashes.

    python bench/fuzz_loaders.py --cases 3000          # every loader, 3000 cases each
    python bench/fuzz_loaders.py --cases 200 --only map,log --seed 5
"""

from __future__ import annotations

import argparse
import collections
import os
import random
import re
import shutil
import sys
import tempfile
import time
import traceback
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.helpers.fuzz

from tests.helpers.fuzz import LOADERS  # noqa: E402


def signature(exc: BaseException) -> str:
    frames = traceback.extract_tb(exc.__traceback__)
    ours = [f for f in frames if "collabslam" in f.filename or "/core/" in f.filename]
    frame = ours[-1] if ours else (frames[-1] if frames else None)
    where = "?" if frame is None else f"{Path(frame.filename).name}:{frame.lineno} {frame.name}"
    message = re.sub(r"/tmp/fuzz-[^/ '\"]+", "TMP", str(exc))
    return f"{type(exc).__name__} at {where}: {message[:70]!r}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=2000, help="cases per loader")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only", default="", help="comma-separated loaders (default: all)")
    parser.add_argument("--examples", type=int, default=3, help="signatures listed per loader")
    args = parser.parse_args()
    from collabslam.errors import CollabslamError

    # OpenCV and libpng complain about broken images on fd 2; the counts are the output.
    os.environ.setdefault("OPENCV_LOG_LEVEL", "OFF")
    saved = os.dup(2)
    os.dup2(os.open(os.devnull, os.O_WRONLY), 2)
    sys.stderr = os.fdopen(saved, "w", closefd=False)
    names = [n for n in args.only.split(",") if n] or list(LOADERS)
    total = 0
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 1000))
    for name in names:
        make, load = LOADERS[name]
        rng = random.Random(f"{args.seed}-{name}")
        crashes: collections.Counter[str] = collections.Counter()
        refused = 0
        start = time.perf_counter()
        for _ in range(args.cases):
            folder = Path(tempfile.mkdtemp(prefix="fuzz-"))
            try:
                path = make(rng, folder)
                with warnings.catch_warnings():
                    warnings.simplefilter("error")
                    load(path)
            except CollabslamError as exc:
                line = str(exc)
                if "\n" in line or len(line) > 400:
                    line = re.sub(r"/tmp/fuzz-[^/ ]+", "TMP", line)
                    crashes[f"message not one short line ({len(line)} chars): {line[:60]!r}"] += 1
                else:
                    refused += 1
            except Exception as exc:  # noqa: BLE001 - counting crashes is the point
                crashes[signature(exc)] += 1
            finally:
                shutil.rmtree(folder, ignore_errors=True)
        n = sum(crashes.values())
        total += n
        took = time.perf_counter() - start
        print(
            f"{name:9s} {args.cases} cases: {n} crashes ({len(crashes)} signatures), "
            f"{refused} refused with a one-line error, {args.cases - n - refused} loaded; "
            f"{took:.1f} s"
        )
        for sig, count in crashes.most_common(args.examples):
            print(f"    {count:6d}  {sig}")
    print(f"total crashes: {total}")


if __name__ == "__main__":
    main()
