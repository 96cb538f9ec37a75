"""The pair-merge functions behind each :class:`~collabslam.merge.methods.MergeMethod`.

A merge method takes two grids and the options every method is offered (the search
configuration, the confidence thresholds, rendezvous hints and anchors, labels for error
messages) and returns a :class:`~collabslam.merge.types.PairResult`. To add a method: a
name in :class:`~collabslam.merge.methods.MergeMethod` and its function here (the CLI's
``--method`` choices follow the enum; a test keeps the two in step).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol

from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.io.hints import Anchor
from collabslam.merge import features, pair
from collabslam.merge.methods import MergeMethod
from collabslam.merge.types import PairResult, SearchConfig, Thresholds


class PairMethod(Protocol):
    """The signature of a pair-merge method."""

    def __call__(
        self,
        a: OccupancyGrid,
        b: OccupancyGrid,
        *,
        search: SearchConfig = ...,
        thresholds: Thresholds = ...,
        hints: Sequence[Pose2D] = ...,
        anchors: Sequence[Anchor] = ...,
        labels: tuple[str, str] = ...,
    ) -> PairResult: ...


def _features(
    a: OccupancyGrid,
    b: OccupancyGrid,
    *,
    search: SearchConfig = SearchConfig(),
    thresholds: Thresholds = Thresholds(),
    hints: Sequence[Pose2D] = (),
    anchors: Sequence[Anchor] = (),
    labels: tuple[str, str] = ("map A", "map B"),
) -> PairResult:
    """The feature baseline with map_merge's own confidence rule: the Hough search's
    configuration, the thresholds and the rendezvous hints are deliberately not used."""
    del search, thresholds, hints, anchors, labels
    return features.merge_pair_features(a, b)


#: Every merge method by name.
PAIR_METHODS: Mapping[MergeMethod, PairMethod] = {
    MergeMethod.HOUGH: pair.merge_pair,
    MergeMethod.FEATURES: _features,
}
