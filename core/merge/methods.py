"""The merge methods by name (imports nothing heavy: the CLI builds its choices from here).

The functions behind the names are in :mod:`collabslam.merge.registry`.
"""

from __future__ import annotations

import enum


class MergeMethod(str, enum.Enum):
    """How the transform of a pair of maps is searched."""

    #: Hough spectra, coarse correlation, pattern search and evidence (:mod:`.pair`).
    HOUGH = "hough"
    #: The m-explore ``map_merge``-style ORB + RANSAC baseline (:mod:`.features`).
    FEATURES = "features"
