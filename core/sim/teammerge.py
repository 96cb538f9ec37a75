"""The one door from the simulator into the merge core (collaborative exploration).

The team map service (:mod:`collabslam.sim.teammap`) needs four things of
:mod:`collabslam.merge`, all through its public API and all here, so the service never
depends on how merging is organised inside:

- :func:`merge_into`: the pair merge (:func:`collabslam.merge.pair.merge_pair`, the Hough
  method) of a robot's map into its team map, with rendezvous candidates. The service
  runs the first search only (:data:`SERVICE_SEARCH`): the merge's second, wider search
  for a declined pair costs about 3x and the service tries again anyway as the maps grow;
- :func:`fuse`: the team map from its members' maps and transforms
  (:func:`collabslam.merge.fusion.fuse`: known beats unknown, the majority wins, ties go
  to occupied);
- :func:`evidence`: omega, wall agreement and score of a given transform
  (:func:`collabslam.merge.evidence.evaluate_transform`), for re-checks and for the team
  map against the ground truth;
- :func:`warm_up`: load the compiled kernels once, before the run's clock starts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from collabslam.errors import MergeError
from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.io.hints import Anchor
from collabslam.merge import fusion, pair
from collabslam.merge.evidence import evaluate_transform
from collabslam.merge.types import HypothesisSource, PairResult, SearchConfig

#: The team map service's search: the defaults without the second, wider search.
SERVICE_SEARCH = SearchConfig(retry_peaks=0)


@dataclass(frozen=True, slots=True)
class Evidence:
    """What the merge core says of one transform (omega of equation 1, the share of
    overlapping walls that agree, the ranking score, cells known in both maps)."""

    omega: float
    wall_agreement: float
    score: float
    overlap: int


@dataclass(frozen=True, slots=True)
class PairAnswer:
    """A pair merge's answer as the service uses it."""

    transform: Pose2D
    confident: bool
    evidence: Evidence
    #: "rendezvous" when the winning hypothesis came from a detection, else "hough".
    origin: str
    reasons: tuple[str, ...]
    time_s: float


def warm_up() -> None:
    pair.load_kernels()


def merge_into(
    team: OccupancyGrid,
    robot: OccupancyGrid,
    *,
    hints: Sequence[Pose2D] = (),
    anchors: Sequence[Anchor] = (),
    labels: tuple[str, str] = ("team map", "robot map"),
) -> PairAnswer | None:
    """``T_team_robot`` by the pair merge, or None when either map cannot be merged yet
    (no walls, nothing known)."""
    try:
        r: PairResult = pair.merge_pair(
            team, robot, search=SERVICE_SEARCH, hints=hints, anchors=anchors, labels=labels
        )
    except MergeError:
        return None
    best = r.hypotheses[0] if r.hypotheses else None
    rendezvous = best is not None and best.source in (
        HypothesisSource.HINT,
        HypothesisSource.ANCHOR,
    )
    return PairAnswer(
        r.transform,
        r.confident,
        Evidence(r.acceptance, r.wall_agreement, r.score, r.overlap),
        "rendezvous" if rendezvous else "hough",
        r.reasons,
        r.time_s,
    )


def evidence(a: OccupancyGrid, b: OccupancyGrid, t_ab: Pose2D) -> Evidence | None:
    """The evidence for ``T_ab`` (b's frame into a's), None when a map has no walls."""
    try:
        h = evaluate_transform(a, b, t_ab)
    except MergeError:
        return None
    return Evidence(h.acceptance, h.wall_agreement, h.score, h.overlap)


def fuse(
    grids: Sequence[OccupancyGrid],
    transforms: Sequence[Pose2D],
    *,
    ties: Literal["occupied", "free"] = "occupied",
) -> OccupancyGrid:
    """One grid in the first grid's frame (transforms: each grid into that frame); a 1:1
    disagreement goes to ``ties`` (:func:`collabslam.merge.fusion.fuse`)."""
    return fusion.fuse(grids, list(transforms), ties=ties)
