"""Reading image files in tests (OpenCV returns None for a missing or unreadable file)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray


def read_image(path: str | Path, flags: int = cv2.IMREAD_UNCHANGED) -> NDArray[Any]:
    """The pixels of ``path`` as OpenCV decodes them (BGR order); fails the test when the
    file does not decode."""
    img = cv2.imread(str(path), flags)
    assert img is not None, f"{path}: not an image OpenCV reads"
    return np.asarray(img)


def decode_image(data: bytes, flags: int = cv2.IMREAD_COLOR) -> NDArray[Any]:
    """The pixels of encoded image bytes (BGR order); fails the test when they do not decode."""
    img = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    assert img is not None, "bytes that OpenCV does not decode"
    return np.asarray(img)
