"""Rendezvous hints: robot-to-robot detections turned into candidate map transforms.

The paper's rendezvous step (Fig. 2 and equation 4): when robot a, at pose ``P_a`` in its own
map frame, sees robot b at range ``r`` and bearing ``beta``, b's position in a's frame is
``P_a (+) (r cos beta, r sin beta)``. If b also saw a (at pose ``P_b`` in b's frame, bearing
``beta'``) at nearly the same time, b's heading in a's frame follows from the direction in
which b sees a, and the whole transform is ``T_ab = Q_b (+) P_b^-1``, with ``Q_b`` b's pose in
a's frame. A one-way detection fixes only b's position; combined with a rotation hypothesis
from the Hough spectra it gives a full candidate (:class:`Anchor`).

File format (``"format": "collabslam-hints"``, version 1), written by ``detect`` and
``simulate`` and documented in docs/merge.md::

    {"format": "collabslam-hints", "version": 1,
     "detections": [
       {"t": 12.3, "detector": "robot_0", "target": "robot_1",
        "range": 2.10, "bearing": 0.31,
        "detector_pose": {"x": 1.0, "y": 2.0, "theta": 0.5},
        "target_pose": {"x": -0.4, "y": 0.7, "theta": 2.1}}   # optional
     ]}

``range`` metres from the detector's LIDAR centre to the target's centre; ``bearing`` radians
CCW from the detector's heading; ``detector_pose`` in the detector's own map frame;
the optional ``target_pose`` is the target's pose in the *target's* own map frame at ``t``
(needed for a one-way detection to be usable, because nothing else says where b was in its
own frame).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from collabslam.errors import MergeError, shown
from collabslam.geometry import Pose2D, compose, invert, wrap_angle
from collabslam.io.textio import json_loads, read_text

HINTS_FORMAT = "collabslam-hints"
HINTS_VERSION = 1
#: Default largest time gap (s) between a's and b's detections that still form a mutual pair.
MUTUAL_MAX_DT = 0.5


@dataclass(frozen=True, slots=True)
class Detection:
    """One robot seeing another: ``detector`` at ``detector_pose`` (its own map frame) saw
    ``target`` at ``range`` metres, ``bearing`` radians CCW from its heading, at time ``t`` s."""

    t: float
    detector: str
    target: str
    range: float = field(metadata={"ge": 0.0})
    bearing: float
    detector_pose: Pose2D
    #: The target's pose in the target's own map frame at ``t``, when the writer knew it.
    target_pose: Pose2D | None = None

    def target_in_detector_frame(self) -> tuple[float, float]:
        """(x, y) metres of the target in the detector's map frame."""
        p = self.detector_pose
        a = p.theta + self.bearing
        return (p.x + self.range * math.cos(a), p.y + self.range * math.sin(a))

    def to_json(self) -> dict[str, object]:
        """This detection as one entry of a hints file's ``detections`` list (floats at full
        precision, so a file reads back exactly)."""
        out: dict[str, object] = {
            "t": self.t,
            "detector": self.detector,
            "target": self.target,
            "range": self.range,
            "bearing": self.bearing,
            "detector_pose": self.detector_pose.to_json(),
        }
        if self.target_pose is not None:
            out["target_pose"] = self.target_pose.to_json()
        return out


def hints_json(detections: Sequence[Detection]) -> dict[str, object]:
    """The hints document ``merge --hints`` reads (the format above)."""
    return {
        "format": HINTS_FORMAT,
        "version": HINTS_VERSION,
        "detections": [d.to_json() for d in detections],
    }


@dataclass(frozen=True, slots=True)
class Anchor:
    """A point known in both maps: ``p_b`` in b's frame is ``p_a`` in a's frame (metres)."""

    p_a: tuple[float, float]
    p_b: tuple[float, float]


@dataclass(frozen=True, slots=True)
class PairHints:
    """Candidates for ``T_ab`` (b's map frame into a's) from the detections between a and b."""

    transforms: tuple[Pose2D, ...]
    anchors: tuple[Anchor, ...]


def parse_hints(doc: Any, *, path: Path | None = None) -> tuple[Detection, ...]:
    """Validate a parsed hints document and return its detections (file order).

    Each entry of ``detections`` is read by the configuration reader into a
    :class:`Detection` (so an unknown or missing key, or a value of the wrong type, names
    ``detections[i].<key>``); robot names must be non-empty and differ.
    """
    if not isinstance(doc, dict) or doc.get("format") != HINTS_FORMAT:
        raise MergeError(f'not a hints file (expected "format": "{HINTS_FORMAT}")', path=path)
    if doc.get("version") != HINTS_VERSION:
        raise MergeError(
            f"unsupported hints version {shown(doc.get('version'))} (this reads {HINTS_VERSION})",
            path=path,
        )
    # the configuration reader only here: merging grids with hints already read (the merge
    # command without --hints) does not import it (docs/merge.md, start-up, round 8)
    from collabslam.io.config import read_config

    dets = doc.get("detections")
    if not isinstance(dets, list):
        raise MergeError('"detections" must be a list', path=path)
    out = []
    for i, d in enumerate(dets):
        where = f"detections[{i}]"
        det = read_config(Detection, d, where=where, source=path, error=MergeError)
        for name in ("detector", "target"):
            if not getattr(det, name):
                raise MergeError("must be a non-empty robot name", path=path, key=f"{where}.{name}")
        if det.detector == det.target:
            raise MergeError(
                f"a robot cannot detect itself ({det.detector!r})", path=path, key=where
            )
        out.append(det)
    return tuple(out)


def read_hints(path: str | Path) -> tuple[Detection, ...]:
    """Read and validate a hints JSON file (format above)."""
    p = Path(path)
    text = read_text(p, error=MergeError, what="hints file")
    try:
        doc = json_loads(text)
    except json.JSONDecodeError as exc:
        raise MergeError(f"not valid JSON (line {exc.lineno}: {exc.msg})", path=p) from None
    except (ValueError, RecursionError) as exc:
        raise MergeError(f"not valid JSON ({str(exc)[:80]})", path=p) from None
    return parse_hints(doc, path=p)


def mutual_transform(ab: Detection, ba: Detection) -> Pose2D:
    """``T_ab`` from a seeing b (``ab``) and b seeing a (``ba``) at nearly the same time.

    b's position in a's frame comes from ``ab``; b's heading in a's frame is the direction
    from b to a (in a's frame) minus the bearing at which b saw a. The two ranges measure the
    same distance, so b's position uses their mean.
    """
    pa = ab.detector_pose
    rng = 0.5 * (ab.range + ba.range)
    ang = pa.theta + ab.bearing
    qx, qy = pa.x + rng * math.cos(ang), pa.y + rng * math.sin(ang)
    heading = wrap_angle(math.atan2(pa.y - qy, pa.x - qx) - ba.bearing)
    return compose(Pose2D(qx, qy, heading), invert(ba.detector_pose))


def pair_hints(
    detections: Sequence[Detection], name_a: str, name_b: str, *, max_dt: float = MUTUAL_MAX_DT
) -> PairHints:
    """Candidate ``T_ab`` transforms and anchors from the detections between a and b.

    Every a-saw-b detection is paired with the b-saw-a detection closest in time within
    ``max_dt`` seconds (and vice versa); each such pair gives a full transform. Detections
    without a partner give an :class:`Anchor` when they carry ``target_pose``.
    """
    ab = [d for d in detections if d.detector == name_a and d.target == name_b]
    ba = [d for d in detections if d.detector == name_b and d.target == name_a]
    transforms: list[Pose2D] = []
    anchors: list[Anchor] = []
    paired_ba: set[int] = set()
    for d in ab:
        best = min(range(len(ba)), key=lambda j: abs(ba[j].t - d.t), default=None)
        if best is not None and abs(ba[best].t - d.t) <= max_dt:
            transforms.append(mutual_transform(d, ba[best]))
            paired_ba.add(best)
        elif d.target_pose is not None:
            tp = d.target_pose
            anchors.append(Anchor(d.target_in_detector_frame(), (tp.x, tp.y)))
    for j, d in enumerate(ba):
        if j in paired_ba:
            continue
        best = min(range(len(ab)), key=lambda i: abs(ab[i].t - d.t), default=None)
        if best is not None and abs(ab[best].t - d.t) <= max_dt:
            transforms.append(mutual_transform(ab[best], d))
        elif d.target_pose is not None:
            # b saw a: a's position in b's frame is known, and a's own pose in a's frame.
            tp = d.target_pose
            anchors.append(Anchor((tp.x, tp.y), d.target_in_detector_frame()))
    return PairHints(tuple(transforms), tuple(anchors))


def robots_named(detections: Sequence[Detection]) -> set[str]:
    """Every robot name a detection mentions."""
    return {d.detector for d in detections} | {d.target for d in detections}
