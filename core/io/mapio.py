"""ROS map_server map files: YAML + PGM (P5/P2, 8 or 16 bit) or PNG (or any OpenCV image).

Reading follows ROS 2's nav2_map_server (``map_io.cpp``) exactly:

- ``shade`` = mean of the pixel's R, G, B (grey images count as R = G = B), on 0..1; in
  ``trinary`` mode an alpha channel is averaged in too (nav2 "preserves existing behaviour");
- ``occ = shade`` if ``negate`` else ``1 - shade``;
- ``trinary``: 100 if ``occ > occupied_thresh``, 0 if ``occ < free_thresh``, else -1;
- ``scale``: as trinary at the ends, -1 where alpha is not opaque, otherwise
  ``rint((occ - free) / (occupied - free) * 100)``;
- ``raw``: ``round(shade * 255)`` when it lies in 0..100, else -1.

``origin`` is the pose of the image's lower-left pixel corner; image row 0 is the top, and
this module is the only place rows are flipped (see :mod:`collabslam.grid`).

Writing emits PGM P5 with 0 (occupied), 205 (unknown), 254 (free) and a YAML with
``mode: trinary``, ``negate: 0``, ``occupied_thresh: 0.65``, ``free_thresh: 0.196``
(map_saver's trinary output), via temporary files renamed into place.
"""

from __future__ import annotations

import contextlib
import enum
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from collabslam.errors import MapFormatError, shown
from collabslam.geometry import Pose2D
from collabslam.grid import FREE_MAX, OCCUPIED_MIN, OccupancyGrid
from collabslam.io.outputs import OutputSet, write_bytes
from collabslam.io.textio import load_yaml, printable

#: Pixel values written for each class (map_saver's trinary encoding).
PIXEL_OCCUPIED = 0
PIXEL_UNKNOWN = 205
PIXEL_FREE = 254


#: Bounds on what a map's YAML may say (a robot map, from a lab to a city in UTM
#: coordinates): cell size in metres, origin x/y and yaw magnitudes.
MIN_RESOLUTION = 1e-4
MAX_RESOLUTION = 1e3
MAX_ORIGIN_M = 1e8
MAX_YAW_RAD = 1e3
#: Most cells a map may have (16384 x 16384): reading costs a few bytes per cell and every
#: command holds several grids of this size, so a bigger map is refused with its size.
MAX_CELLS = 2**28


def check_size(width: int, height: int, path: Path) -> None:
    """Refuse an image too big to hold as a map (:data:`MAX_CELLS`), naming its size."""
    if width * height > MAX_CELLS:
        need = width * height * 4 / 2**30  # image + cells + a working copy, bytes per cell
        raise MapFormatError(
            f"image is {width} x {height} pixels ({width * height:.3g} cells, about "
            f"{need:.3g} GiB to read); at most {MAX_CELLS:.3g} cells are supported",
            path=path,
        )


class MapMode(str, enum.Enum):
    """map_server's ``mode`` key."""

    TRINARY = "trinary"
    SCALE = "scale"
    RAW = "raw"


@dataclass(frozen=True, slots=True)
class MapMetadata:
    """The YAML's interpretation settings, as read (defaults filled in)."""

    image: Path
    resolution: float
    origin: Pose2D
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196
    mode: MapMode = MapMode.TRINARY


# --------------------------------------------------------------------------------------
# YAML
# --------------------------------------------------------------------------------------
def _as_float(value: object) -> float | None:
    """A YAML scalar as map_server's yaml-cpp ``as<double>()`` reads it, or None.

    PyYAML (YAML 1.1) leaves ``1e-05`` as a string; yaml-cpp parses it as a number, so
    numeric strings are accepted too.
    """
    if isinstance(value, bool):
        return None
    try:
        if isinstance(value, int | float | str):
            number = float(value)
        else:
            return None
    except (ValueError, OverflowError):
        return None
    return number if math.isfinite(number) else None


def _number(doc: dict[str, Any], key: str, path: Path) -> float:
    number = _as_float(doc[key])
    if number is None:
        raise MapFormatError(f"'{key}' must be a finite number, got {shown(doc[key])}", path=path)
    return number


def read_metadata(yaml_path: str | Path) -> MapMetadata:
    """Parse and validate a map_server YAML (does not open the image)."""
    path = Path(yaml_path)
    doc = load_yaml(path, error=MapFormatError, what="map YAML")
    if not isinstance(doc, dict):
        raise MapFormatError(
            f"map YAML must be a mapping with image/resolution/origin, got {type(doc).__name__}",
            path=path,
        )
    for key in ("image", "resolution", "origin"):
        if key not in doc:
            raise MapFormatError(f"missing required key '{key}'", path=path)
    if not isinstance(doc["image"], str) or not doc["image"].strip():
        raise MapFormatError(f"'image' must be a file name, got {shown(doc['image'])}", path=path)
    if "\0" in doc["image"]:
        raise MapFormatError(
            f"'image' contains a NUL byte ({printable(doc['image'])!r})", path=path
        )
    resolution = _number(doc, "resolution", path)
    if not MIN_RESOLUTION <= resolution <= MAX_RESOLUTION:
        raise MapFormatError(
            f"'resolution' must be {MIN_RESOLUTION:g} to {MAX_RESOLUTION:g} m per cell, "
            f"got {resolution:g}",
            path=path,
        )
    origin_raw = doc["origin"]
    origin = [_as_float(v) for v in origin_raw] if isinstance(origin_raw, list) else []
    if len(origin) != 3 or any(v is None for v in origin):
        raise MapFormatError(
            f"'origin' must be [x, y, yaw] numbers, got {shown(origin_raw)}", path=path
        )
    ox, oy, oyaw = (float(v) for v in origin if v is not None)
    if max(abs(ox), abs(oy)) > MAX_ORIGIN_M or abs(oyaw) > MAX_YAW_RAD:
        raise MapFormatError(
            f"'origin' must have |x|, |y| <= {MAX_ORIGIN_M:g} m and |yaw| <= "
            f"{MAX_YAW_RAD:g} rad, got {shown(origin_raw)}",
            path=path,
        )
    negate_raw = doc.get("negate", 0)
    if negate_raw not in (0, 1, True, False):
        raise MapFormatError(f"'negate' must be 0 or 1, got {shown(negate_raw)}", path=path)
    occ = _number(doc, "occupied_thresh", path) if "occupied_thresh" in doc else 0.65
    free = _number(doc, "free_thresh", path) if "free_thresh" in doc else 0.196
    for key, value in (("occupied_thresh", occ), ("free_thresh", free)):
        if not 0.0 <= value <= 1.0:
            raise MapFormatError(f"'{key}' must lie in [0, 1], got {value}", path=path)
    if free > occ:
        raise MapFormatError(
            f"'free_thresh' ({free}) must not exceed 'occupied_thresh' ({occ})", path=path
        )
    mode_raw = doc.get("mode", "trinary")
    try:
        mode = MapMode(str(mode_raw).lower())
    except ValueError:
        raise MapFormatError(
            f"'mode' must be trinary, scale or raw, got {shown(mode_raw)}", path=path
        ) from None
    image = Path(doc["image"])
    with contextlib.suppress(RuntimeError):  # ~user of an unknown user: kept as written
        image = image.expanduser()
    if not image.is_absolute():
        image = path.parent / image
    return MapMetadata(
        image=image,
        resolution=resolution,
        origin=Pose2D(ox, oy, oyaw),
        negate=bool(negate_raw),
        occupied_thresh=occ,
        free_thresh=free,
        mode=mode,
    )


# --------------------------------------------------------------------------------------
# images
# --------------------------------------------------------------------------------------
def _pgm_tokens(buf: bytes, path: Path) -> tuple[str, int, int, int, int]:
    """Parse a PGM header: returns (magic, width, height, maxval, data_offset)."""
    pos = 2
    tokens: list[int] = []
    n = len(buf)
    while len(tokens) < 3:
        while pos < n and buf[pos : pos + 1].isspace():
            pos += 1
        if pos < n and buf[pos : pos + 1] == b"#":
            while pos < n and buf[pos : pos + 1] not in (b"\n", b"\r"):
                pos += 1
            continue
        start = pos
        while pos < n and buf[pos : pos + 1].isdigit():
            pos += 1
        if start == pos:
            raise MapFormatError("truncated or malformed PGM header", path=path)
        if pos - start > 12:
            raise MapFormatError(
                f"PGM header number with {pos - start} digits is out of range", path=path
            )
        tokens.append(int(buf[start:pos]))
    if pos >= n or not buf[pos : pos + 1].isspace():
        raise MapFormatError("truncated or malformed PGM header", path=path)
    width, height, maxval = tokens
    if width <= 0 or height <= 0:
        raise MapFormatError(f"PGM size {width}x{height} is empty", path=path)
    if not 0 < maxval < 65536:
        raise MapFormatError(f"PGM maxval must be 1..65535, got {maxval}", path=path)
    check_size(width, height, path)
    return buf[:2].decode(), width, height, maxval, pos + 1


@dataclass(frozen=True, slots=True, eq=False)
class RawImage:
    """An image's integer pixel levels, as map_server averages them.

    ``colour`` is the sum of the colour channels (the grey value itself for grey images),
    ``channels`` how many were summed (1 or 3), ``alpha`` the alpha channel or None, all
    on ``0..maxval``; image row 0 at the top. Keeping integers (instead of float shades)
    lets :func:`interpret` classify through a lookup table: a 10000 x 10000 8-bit map costs
    about 200 MB to read instead of several GB.
    """

    colour: NDArray[np.integer[Any]]
    channels: int
    alpha: NDArray[np.integer[Any]] | None
    maxval: int

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.colour.shape[0]), int(self.colour.shape[1]))


def _read_pgm(buf: bytes, path: Path) -> RawImage:
    magic, width, height, maxval, offset = _pgm_tokens(buf, path)
    count = width * height
    pix: NDArray[np.integer[Any]]
    if magic == "P5":
        itemsize = 1 if maxval < 256 else 2
        need = count * itemsize
        have = len(buf) - offset
        if have < need:
            raise MapFormatError(
                f"truncated PGM: header says {width}x{height} ({need} bytes of pixels), "
                f"file has {have}",
                path=path,
            )
        if buf[offset + need :].strip():
            raise MapFormatError(
                f"PGM has {have - need} bytes after the {width}x{height} pixels its header "
                "declares (wrong size in header?)",
                path=path,
            )
        dtype = np.uint8 if itemsize == 1 else np.dtype(">u2")
        pix = np.frombuffer(buf, dtype=dtype, count=count, offset=offset)
        if itemsize == 2:
            pix = pix.astype(np.uint16)
    else:
        tokens_p2 = buf[offset:].split()
        if len(tokens_p2) != count:
            raise MapFormatError(
                f"P2 PGM header says {width}x{height} ({count} pixels), file has {len(tokens_p2)}",
                path=path,
            )
        if any(len(t) > 6 for t in tokens_p2):  # 65535 has 5 digits; leave room for a sign
            raise MapFormatError(f"PGM pixel value exceeds maxval {maxval}", path=path)
        try:
            values = [int(t) for t in tokens_p2]
        except ValueError:
            raise MapFormatError("P2 PGM pixel data is not all integers", path=path) from None
        pix = np.asarray(values, dtype=np.int64)
        if pix.min(initial=0) < 0:
            raise MapFormatError("P2 PGM has negative pixel values", path=path)
    if int(pix.max(initial=0)) > maxval:
        raise MapFormatError(f"PGM pixel value exceeds maxval {maxval}", path=path)
    return RawImage(pix.reshape(height, width), 1, None, maxval)


def _read_other(buf: bytes, path: Path) -> RawImage:
    import cv2

    if buf[:8] == b"\x89PNG\r\n\x1a\n" and len(buf) >= 24 and buf[12:16] == b"IHDR":
        check_size(int.from_bytes(buf[16:20], "big"), int.from_bytes(buf[20:24], "big"), path)
    try:
        decoded = cv2.imdecode(np.frombuffer(buf, np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:  # OpenCV's own limits (pixel count, corrupt data)
        reason = str(exc).strip().splitlines()[-1][:120]
        raise MapFormatError(f"cannot decode image ({reason})", path=path) from None
    if decoded is None:
        raise MapFormatError("not a readable image (PGM, PNG or another OpenCV format)", path=path)
    img: NDArray[Any] = decoded
    check_size(int(img.shape[1]), int(img.shape[0]), path)
    if img.dtype == np.uint8:
        maxval = 255
    elif img.dtype == np.uint16:
        maxval = 65535
    else:  # float data (EXR/TIFF): 0..1 as map_server's ImageMagick quantum scale does
        maxval = 65535
        img = np.rint(np.clip(img, 0.0, 1.0) * maxval).astype(np.uint16)
    if img.ndim == 2:
        return RawImage(img, 1, None, maxval)
    n = img.shape[2]
    if n == 1:
        return RawImage(img[:, :, 0], 1, None, maxval)
    if n == 2:  # grey + alpha
        return RawImage(img[:, :, 0], 1, img[:, :, 1], maxval)
    colour = img[:, :, :3].sum(axis=2, dtype=np.int32)
    return RawImage(colour, 3, img[:, :, 3] if n >= 4 else None, maxval)


def read_image(image_path: str | Path) -> RawImage:
    """Read an image's pixel levels (see :class:`RawImage`); image row 0 at the top."""
    path = Path(image_path)
    if "\0" in str(path):
        raise MapFormatError("image path contains a NUL byte", path=printable(path))
    try:
        buf = path.read_bytes()
    except FileNotFoundError:
        raise MapFormatError("image file not found", path=path) from None
    except IsADirectoryError:
        raise MapFormatError("image path is a directory", path=path) from None
    except OSError as exc:
        raise MapFormatError(f"cannot read image ({exc.strerror})", path=path) from None
    if len(buf) == 0:
        raise MapFormatError("image file is empty", path=path)
    if buf[:2] in (b"P5", b"P2"):
        return _read_pgm(buf, path)
    if path.suffix.lower() == ".pgm":
        raise MapFormatError(f"not a PGM file (starts with {buf[:8]!r})", path=path)
    return _read_other(buf, path)


def classify_shades(shade: NDArray[np.float64], meta: MapMetadata) -> NDArray[np.int8]:
    """map_server's rule for shades on 0..1 (mean channel value): (N,) -> (N,) int8."""
    out = np.full(shade.shape, -1, dtype=np.int8)
    if meta.mode is MapMode.RAW:
        value = np.round(shade * 255.0)
        ok = (value >= 0) & (value <= 100)
        out[ok] = value[ok].astype(np.int8)
        return out
    occ = shade if meta.negate else 1.0 - shade
    occupied = occ > meta.occupied_thresh
    free = occ < meta.free_thresh
    span = meta.occupied_thresh - meta.free_thresh
    if meta.mode is MapMode.SCALE and span > 0:
        mid = ~occupied & ~free
        out[mid] = np.rint((occ[mid] - meta.free_thresh) / span * 100.0).astype(np.int8)
    out[occupied] = 100
    out[free] = 0
    return out


def interpret(image: RawImage, meta: MapMetadata) -> NDArray[np.int8]:
    """Apply map_server's rules to an image: (H, W) int8 cells, image rows (row 0 = top).

    Every possible pixel level is classified once into a lookup table, then indexed.
    """
    levels: NDArray[np.integer[Any]]
    if meta.mode is MapMode.TRINARY and image.alpha is not None:
        # nav2 averages alpha in as a fourth channel (grey counts as R = G = B).
        levels = image.colour.astype(np.int32) * (3 // image.channels) + image.alpha
        denom = 4 * image.maxval
    else:
        levels = image.colour
        denom = image.channels * image.maxval
    table = classify_shades(np.arange(denom + 1, dtype=np.float64) / denom, meta)
    out = table[levels]
    if meta.mode is MapMode.SCALE and image.alpha is not None:
        out[image.alpha < image.maxval] = -1
    return out


def read(yaml_path: str | Path) -> OccupancyGrid:
    """Read a map_server map (YAML + image) into an :class:`OccupancyGrid` (row 0 = low y).

    Raises
    ------
    MapFormatError
        Naming the file and the problem, for any YAML or image that map_server would reject.
    """
    meta = read_metadata(yaml_path)
    cells = interpret(read_image(meta.image), meta)
    return OccupancyGrid(np.ascontiguousarray(cells[::-1]), meta.resolution, meta.origin)


# --------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------
def encode_pgm(grid: OccupancyGrid) -> bytes:
    """PGM P5 bytes (0 occupied, 205 unknown, 254 free) with image row 0 = highest y."""
    data = grid.data[::-1]
    pix = np.full(data.shape, PIXEL_UNKNOWN, dtype=np.uint8)
    pix[(data >= 0) & (data <= FREE_MAX)] = PIXEL_FREE
    pix[data >= OCCUPIED_MIN] = PIXEL_OCCUPIED
    comment = f"# CREATOR: collabslam {grid.resolution:.3f} m/pix"
    header = f"P5\n{comment}\n{grid.width} {grid.height}\n255\n"
    return header.encode("ascii") + pix.tobytes()


def _yaml_float(value: float) -> str:
    """Shortest exact repr that YAML 1.1 readers (PyYAML, yaml-cpp) parse as a float.

    ``repr`` gives ``1e-05``, which YAML 1.1 reads as a string: it needs ``1.0e-05``.
    """
    text = repr(float(value))
    mantissa, sep, exponent = text.partition("e")
    if sep and "." not in mantissa:
        text = f"{mantissa}.0e{exponent}"
    return text


def yaml_text(grid: OccupancyGrid, image_name: str) -> str:
    """The map_server YAML for ``grid`` stored in ``image_name`` (beside the YAML)."""
    o = grid.origin
    x, y, yaw = (_yaml_float(v) for v in (o.x, o.y, o.theta))
    return (
        f"image: {image_name}\n"
        f"mode: trinary\n"
        f"resolution: {_yaml_float(grid.resolution)}\n"
        f"origin: [{x}, {y}, {yaw}]\n"
        f"negate: 0\n"
        f"occupied_thresh: 0.65\n"
        f"free_thresh: 0.196\n"
    )


def map_files(yaml_path: str | Path, image_suffix: str = ".pgm") -> tuple[Path, Path]:
    """The two files of a map output: the YAML and its image beside it (same stem).

    Raises
    ------
    MapFormatError
        For a name that does not end in .yaml or .yml.
    """
    ypath = Path(yaml_path)
    if ypath.suffix.lower() not in (".yaml", ".yml"):
        raise MapFormatError("map output must end in .yaml or .yml", path=ypath)
    return ypath, ypath.with_suffix(image_suffix)


def stage(out: OutputSet, yaml_path: str | Path, grid: OccupancyGrid) -> Path:
    """Stage ``grid`` as ``<stem>.pgm`` + ``yaml_path`` in the output set ``out`` (image
    first); they appear together at ``out.commit()``. Returns the image path."""
    ypath, image = map_files(yaml_path)
    out.stage_bytes(image, encode_pgm(grid))
    out.stage_bytes(ypath, yaml_text(grid, image.name).encode("utf-8"))
    return image


@contextmanager
def atomic_path(target: str | Path, *, overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; rename it onto ``target`` on success.

    Nothing is left behind if the body raises. ``target`` is checked first
    (:func:`collabslam.io.outputs.check_target`): with ``overwrite=False`` an existing
    target raises :class:`OutputExistsError` before anything is written; a target that
    cannot be written raises :class:`~collabslam.errors.OutputError`.
    """
    with OutputSet([target], overwrite=overwrite) as out:
        with out.staged_path(target) as tmp:
            yield tmp
        out.commit()


def write_bytes_atomic(target: str | Path, payload: bytes, *, overwrite: bool = True) -> None:
    """Write ``payload`` to ``target`` via a temporary file and a rename."""
    write_bytes(target, payload, overwrite=overwrite)


def write(yaml_path: str | Path, grid: OccupancyGrid, *, overwrite: bool = True) -> Path:
    """Write ``grid`` as ``<stem>.pgm`` + ``yaml_path``; returns the image path.

    Both files are checked first, written to temporaries and renamed into place together
    (:class:`~collabslam.io.outputs.OutputSet`): a failure leaves neither (nor an orphan
    image). Round trip: ``read(write(g))`` equals ``g`` for trinary grids (values -1, 0,
    100); other values collapse to those classes by map_saver's thresholds (>= 65 occupied,
    <= 19 free, else unknown).
    """
    with OutputSet(map_files(yaml_path), overwrite=overwrite) as out:
        image = stage(out, yaml_path, grid)
        out.commit()
    return image
