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
sequential assignment.

Territory (after MinPos, Bautin et al. 2012: a frontier is left to the robot nearest to
it): the robot also sees where its teammates are (:attr:`collabslam.robot.TeamView.mates`,
team frame) and a candidate is lowered by ``closer_penalty_m`` for every teammate nearer
to it than the robot itself by more than ``closer_slack_m`` (straight-line distances from
the goal, so the rule costs no path search per teammate)::

    utility'' = utility' - closer_penalty_m * #{mates q : |g - q| + closer_slack_m < |g - me|}

So two robots that start together split the frontiers around them by side instead of the
second one taking the next-best frontier on the first one's side.

Teammates in the path cost (:func:`with_mates`): the costmap a robot plans on gets
``mate_cost`` extra cost per metre within ``mate_radius_m`` of each teammate's position,
so the travel to a frontier behind a teammate grows (the robot turns to one nobody
stands in front of) and A* goes round a teammate where another way exists instead of
squeezing past it in a passage (a teammate in the only way is still passed: the cost is
finite; the follower's obstacle stop then makes it wait). The only messages are
the goals and poses (the team map service relays them).

>>> from collabslam.nav.frontier import Frontier
>>> near = Frontier(10, 0.5, (1.0, 0.0), (1.0, 0.0), (0, 0), 1.0, -0.5)
>>> far = Frontier(10, 0.5, (9.0, 0.0), (9.0, 0.0), (0, 0), 5.0, -4.5)
>>> [f.goal for f in rerank((near, far), [(1.2, 0.0)])]
[(9.0, 0.0), (1.0, 0.0)]
>>> [f.goal for f in rerank((near, far), [])]
[(1.0, 0.0), (9.0, 0.0)]
>>> [f.goal for f in rerank((near, far), [], me=(5.0, 0.0), mates=[(0.0, 0.0)])]
[(9.0, 0.0), (1.0, 0.0)]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from collabslam.io.config import check_bounds
from collabslam.nav.costmap import Costmap
from collabslam.nav.frontier import Frontier


@dataclass(frozen=True, slots=True)
class CoordinationConfig:
    """The claim penalty (metres of utility) and its reach (metres); the territory
    penalty per nearer teammate (metres of utility; 0 turns it off) and its slack (metres)."""

    claim_radius_m: float = field(default=4.0, metadata={"gt": 0.0})
    claim_penalty_m: float = field(default=10.0, metadata={"ge": 0.0})
    closer_penalty_m: float = field(default=6.0, metadata={"ge": 0.0})
    closer_slack_m: float = field(default=1.0, metadata={"ge": 0.0})
    mate_radius_m: float = field(default=1.0, metadata={"gt": 0.0})
    mate_cost: float = field(default=0.0, metadata={"ge": 0.0})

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


def closer_penalty(
    point: tuple[float, float],
    me: tuple[float, float],
    mates: Sequence[tuple[float, float]],
    config: CoordinationConfig,
) -> float:
    """The territory penalty (metres) of a goal at ``point``: ``closer_penalty_m`` per
    teammate nearer to it than ``me`` by more than ``closer_slack_m``."""
    if not mates or config.closer_penalty_m <= 0.0:
        return 0.0
    mine = math.dist(point, me)
    n = sum(1 for q in mates if math.dist(point, q) + config.closer_slack_m < mine)
    return config.closer_penalty_m * n


def rerank(
    frontiers: Sequence[Frontier],
    claims: Sequence[tuple[float, float]],
    config: CoordinationConfig | None = None,
    *,
    me: tuple[float, float] | None = None,
    mates: Sequence[tuple[float, float]] = (),
) -> tuple[Frontier, ...]:
    """``frontiers`` with their utility lowered near ``claims`` and where a teammate
    (``mates``) is nearer than ``me``, best first (stable)."""
    cfg = config or CoordinationConfig()
    if not claims and (me is None or not mates):
        return tuple(frontiers)
    out = []
    for f in frontiers:
        pen = max(claim_penalty(f.goal, claims, cfg), claim_penalty(f.centroid, claims, cfg))
        if me is not None:
            pen += closer_penalty(f.goal, me, mates, cfg)
        out.append(replace(f, utility=f.utility - pen) if pen > 0.0 else f)
    out.sort(key=lambda f: -f.utility)
    return tuple(out)


def with_mates(
    cm: Costmap, mates: Sequence[tuple[float, float]], config: CoordinationConfig
) -> Costmap:
    """``cm`` with ``mate_cost`` added within ``mate_radius_m`` of each teammate (a new
    costmap; ``cm`` is the team's shared one and is not changed). Cells where the body
    does not fit stay blocked."""
    if not mates or config.mate_cost <= 0.0:
        return cm
    h, w = cm.shape
    cells = cm.grid().world_to_cell(np.asarray(mates, np.float64))
    k = int(round(config.mate_radius_m / cm.resolution))
    near = np.zeros((h, w), np.uint8)
    for r, c in cells.tolist():
        if -k <= r < h + k and -k <= c < w + k:
            cv2.circle(near, (int(c), int(r)), k, 1, thickness=-1)
    if not near.any():
        return cm
    cost = cm.cost + np.float32(config.mate_cost) * near
    return replace(cm, cost=cost.astype(np.float32, copy=False))
