"""Coordinated frontier choice: teammates do not drive to the same frontier.

A robot merged into its team map sees the goals its teammates are driving to
(:attr:`collabslam.robot.TeamView.claims`, team frame). Before it picks a frontier, every
candidate's utility (:mod:`collabslam.nav.frontier`, ``size - travel``, metres) is lowered
near a claim::

    utility' = utility - claim_penalty_m * max(0, 1 - d / claim_radius_m)

with ``d`` the distance from the candidate's goal (or its frontier's centroid, whichever is
nearer) to the nearest teammate's goal. So a frontier a teammate is already heading for
costs ``claim_penalty_m`` more metres of travel, falling to nothing ``claim_radius_m``
away; a robot still takes it when nothing else is left or it is much better. Robots choose
one after another as they replan, each against the goals already chosen: a greedy
sequential assignment, with no messages beyond the goals themselves (the team map service
relays them).

>>> from collabslam.nav.frontier import Frontier
>>> near = Frontier(10, 0.5, (1.0, 0.0), (1.0, 0.0), (0, 0), 1.0, -0.5)
>>> far = Frontier(10, 0.5, (9.0, 0.0), (9.0, 0.0), (0, 0), 5.0, -4.5)
>>> [f.goal for f in rerank((near, far), [(1.2, 0.0)])]
[(9.0, 0.0), (1.0, 0.0)]
>>> [f.goal for f in rerank((near, far), [])]
[(1.0, 0.0), (9.0, 0.0)]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

from collabslam.io.config import check_bounds
from collabslam.nav.frontier import Frontier


@dataclass(frozen=True, slots=True)
class CoordinationConfig:
    """The claim penalty (metres of utility) and its reach (metres)."""

    claim_radius_m: float = field(default=4.0, metadata={"gt": 0.0})
    claim_penalty_m: float = field(default=10.0, metadata={"ge": 0.0})

    def __post_init__(self) -> None:
        check_bounds(self, what="coordination")


def claim_penalty(
    point: tuple[float, float],
    claims: Sequence[tuple[float, float]],
    config: CoordinationConfig,
) -> float:
    """The penalty (metres) for a goal at ``point`` given teammates' goals ``claims``."""
    if not claims:
        return 0.0
    d = min(math.dist(point, c) for c in claims)
    return config.claim_penalty_m * max(0.0, 1.0 - d / config.claim_radius_m)


def rerank(
    frontiers: Sequence[Frontier],
    claims: Sequence[tuple[float, float]],
    config: CoordinationConfig | None = None,
) -> tuple[Frontier, ...]:
    """``frontiers`` with their utility lowered near ``claims``, best first (stable)."""
    cfg = config or CoordinationConfig()
    if not claims:
        return tuple(frontiers)
    out = []
    for f in frontiers:
        pen = max(claim_penalty(f.goal, claims, cfg), claim_penalty(f.centroid, claims, cfg))
        out.append(replace(f, utility=f.utility - pen) if pen > 0.0 else f)
    out.sort(key=lambda f: -f.utility)
    return tuple(out)
