"""Type stub of the compiled A* kernels (core/nav/_astar.c); see collabslam.nav.astar."""

from typing import Any

def search(
    padded: Any,
    start: int,
    goal: int,
    use_heuristic: bool,
    g: Any,
    parent: Any,
    stamp: Any,
    gen: int,
    /,
) -> int: ...
def dijkstra_to(
    padded: Any,
    start: int,
    targets: Any,
    g: Any,
    parent: Any,
    stamp: Any,
    gen: int,
    /,
) -> int: ...
def goal_rings(padded: Any, gr: int, gc: int, /) -> bytes: ...
def chain(parent: Any, goal: int, /) -> bytes: ...
def segment_cost(cost: Any, r0: int, c0: int, r1: int, c1: int, /) -> float: ...
def shortcut(cost: Any, path: Any, cum: Any, /) -> bytes: ...
