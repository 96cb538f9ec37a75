"""A second thread for the independent steps of one merge: the same results, less wall
time on an idle core (docs/merge.md, round 9).

The two maps' preparations (crop, classes, wall list, distance transform) spend most of
their time in OpenCV and in numpy's large-array loops, which release the GIL, and neither
reads the other's data, so each gives what it gives alone and the answer does not depend
on the thread count (``SearchConfig.threads``; tests/core/merge/test_threads.py checks
whole merges). The rotations' coarse correlations were tried too and were slower on two
threads (OpenCV already runs its DFTs on its own threads).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")


def both(f: Callable[[], T], g: Callable[[], R], threads: int) -> tuple[T, R]:
    """``(f(), g())``, g on a second thread when ``threads`` > 1."""
    if threads <= 1:
        return f(), g()
    box: list[R] = []
    errors: list[BaseException] = []

    def run_g() -> None:
        try:
            box.append(g())
        except BaseException as exc:  # re-raised by the caller
            errors.append(exc)

    t = threading.Thread(target=run_g)
    t.start()
    try:
        first = f()
    finally:
        t.join()
    if errors:
        raise errors[0]
    return first, box[0]
