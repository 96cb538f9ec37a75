from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from collabslam.errors import MapFormatError
from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.io import mapio
from tests.conftest import all_shared_maps, shared_map
from tests.helpers.images import read_image

YAML = (
    "image: {image}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: {negate}\n"
    "occupied_thresh: 0.65\nfree_thresh: 0.196\n{extra}"
)


def write_map(
    tmp: Path, image_name: str, pixels: bytes | None = None, *, negate: int = 0, extra: str = ""
) -> Path:
    if pixels is not None:
        (tmp / image_name).write_bytes(pixels)
    y = tmp / "m.yaml"
    y.write_text(YAML.format(image=image_name, negate=negate, extra=extra))
    return y


def pgm_p5(img: np.ndarray, maxval: int = 255) -> bytes:
    h, w = img.shape
    body = img.astype(">u2").tobytes() if maxval > 255 else img.astype(np.uint8).tobytes()
    return f"P5\n# test\n{w} {h}\n{maxval}\n".encode() + body


def pgm_p2(img: np.ndarray, maxval: int = 255) -> bytes:
    h, w = img.shape
    rows = "\n".join(" ".join(str(int(v)) for v in row) for row in img)
    return f"P2\n{w} {h}\n# comment between tokens\n{maxval}\n{rows}\n".encode()


# ------------------------------------------------------------------ reference interpretation
def reference_trinary(path: Path, occ_t: float, free_t: float, negate: bool) -> np.ndarray:
    """map_server's trinary rule written out per pixel class from OpenCV's decode."""
    img = read_image(str(path))
    maxval = 65535.0 if img.dtype == np.uint16 else 255.0
    img = img.astype(np.float64)
    if img.ndim == 3:
        colour = img[:, :, :3].sum(axis=2)
        n = 3
        if img.shape[2] == 4:
            colour = colour + img[:, :, 3]
            n = 4
        avg = colour / n
    else:
        avg = img
    if negate:
        avg = maxval - avg
    occ = (maxval - avg) / maxval
    out = np.full(avg.shape, -1, np.int8)
    out[occ > occ_t] = 100
    out[occ < free_t] = 0
    return out[::-1]


@pytest.mark.parametrize("yaml_path", all_shared_maps(), ids=lambda p: p.stem)
def test_every_shared_map_matches_map_server_rules(yaml_path: Path) -> None:
    meta = mapio.read_metadata(yaml_path)
    grid = mapio.read(yaml_path)
    expected = reference_trinary(meta.image, meta.occupied_thresh, meta.free_thresh, meta.negate)
    assert grid.data.shape == expected.shape
    np.testing.assert_array_equal(grid.data, expected)
    assert grid.resolution == meta.resolution


def test_seed_meeting_counts_are_its_pixel_classes() -> None:
    path = shared_map("seed_meeting")
    grid = mapio.read(path)
    img = read_image(str(path.with_suffix(".pgm")))
    # occ = 1 - v/255: occupied above 0.65 means v <= 89; free below 0.196 means v >= 206,
    # so gmapping's 205 "unknown" grey stays unknown.
    assert int(grid.occupied.sum()) == int((img <= 89).sum()) == 6020
    assert int(grid.free.sum()) == int((img >= 206).sum()) == 78120
    assert int(grid.unknown.sum()) == int(((img > 89) & (img < 206)).sum()) == 278264
    assert (img == 205).sum() > 270000


def test_antialiased_rotated_png_uses_both_thresholds() -> None:
    path = shared_map("aws_warehouse_005_rotated")
    grid = mapio.read(path)
    img = read_image(str(path.with_suffix(".png"))).astype(float)
    occ = 1.0 - img.mean(axis=2) / 255.0
    assert len(np.unique(img)) > 100  # really anti-aliased
    assert int(grid.occupied.sum()) == int((occ > 0.65).sum())
    assert int(grid.free.sum()) == int((occ < 0.196).sum())
    assert grid.occupied.sum() > 1000 and grid.free.sum() > 50000


# ------------------------------------------------------------------ round trip
@settings(max_examples=25, deadline=None)
@given(
    arrays(
        np.int8,
        st.tuples(st.integers(1, 30), st.integers(1, 30)),
        elements=st.sampled_from([-1, 0, 100]),
    ),
    st.floats(0.01, 1.0),
    st.floats(-100, 100),
    st.floats(-100, 100),
    st.floats(-math.pi, math.pi),
)
def test_write_then_read_round_trips_exactly(
    tmp_path_factory: pytest.TempPathFactory,
    data: np.ndarray,
    res: float,
    ox: float,
    oy: float,
    yaw: float,
) -> None:
    out = tmp_path_factory.mktemp("rt") / "map.yaml"
    grid = OccupancyGrid(data, res, Pose2D(ox, oy, yaw))
    mapio.write(out, grid)
    back = mapio.read(out)
    np.testing.assert_array_equal(back.data, grid.data)
    assert back.resolution == res
    assert back.origin == grid.origin


def test_written_files_are_what_map_server_expects(tmp_path: Path) -> None:
    data = np.array([[-1, 0], [100, 0], [0, 0]], np.int8)  # row 0 = lowest y
    mapio.write(tmp_path / "out.yaml", OccupancyGrid(data, 0.1, Pose2D(1.0, 2.0, 0.0)))
    raw = (tmp_path / "out.pgm").read_bytes()
    assert raw.startswith(b"P5\n")
    pix = read_image(str(tmp_path / "out.pgm"))
    # image row 0 is the top = highest y = last nav row
    np.testing.assert_array_equal(pix, [[254, 254], [0, 254], [205, 254]])
    import yaml

    doc = yaml.safe_load((tmp_path / "out.yaml").read_text())
    assert doc == {
        "image": "out.pgm",
        "mode": "trinary",
        "resolution": 0.1,
        "origin": [1.0, 2.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    assert not list(tmp_path.glob("*.tmp"))


def test_written_files_get_the_umask_mode(tmp_path: Path) -> None:
    import os

    mask = os.umask(0o022)
    try:
        mapio.write(tmp_path / "m.yaml", OccupancyGrid(np.zeros((2, 2), np.int8), 0.1))
    finally:
        os.umask(mask)
    assert (tmp_path / "m.yaml").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "m.pgm").stat().st_mode & 0o777 == 0o644


def test_write_refuses_to_clobber_without_overwrite(tmp_path: Path) -> None:
    g = OccupancyGrid(np.zeros((2, 2), np.int8), 0.1)
    mapio.write(tmp_path / "a.yaml", g)
    with pytest.raises(Exception, match="exists"):
        mapio.write(tmp_path / "a.yaml", g, overwrite=False)


# ------------------------------------------------------------------ encodings and modes
SHADES = np.array([[0, 100, 160, 205], [230, 254, 255, 90]], dtype=np.uint8)


def test_p2_and_p5_read_the_same(tmp_path: Path) -> None:
    a = mapio.read(write_map(tmp_path, "a.pgm", pgm_p5(SHADES)))
    b = mapio.read(write_map(tmp_path, "b.pgm", pgm_p2(SHADES)))
    np.testing.assert_array_equal(a.data, b.data)
    # occ = 1 - v/255: 0 -> 1.0 occ, 100 -> .61 unk, 160 -> .37 unk, 205 -> .196 unk,
    # 230 -> .098 free, 254 -> free, 255 -> free, 90 -> .647 unk
    assert a.data[::-1].tolist() == [[100, -1, -1, -1], [0, 0, 0, -1]]


@pytest.mark.parametrize("encode", [pgm_p5, pgm_p2])
def test_sixteen_bit_pgm_scales_by_maxval(
    tmp_path: Path, encode: Callable[[np.ndarray, int], bytes]
) -> None:
    wide = SHADES.astype(np.uint32) * 257  # same shades at 16 bits
    a = mapio.read(write_map(tmp_path, "w.pgm", encode(wide, 65535)))
    b = mapio.read(write_map(tmp_path, "n.pgm", pgm_p5(SHADES)))
    np.testing.assert_array_equal(a.data, b.data)


def test_negate_swaps_black_and_white(tmp_path: Path) -> None:
    img = np.array([[0, 255]], np.uint8)
    g = mapio.read(write_map(tmp_path, "n.pgm", pgm_p5(img), negate=1))
    assert g.data.tolist() == [[0, 100]]


def test_scale_and_raw_modes(tmp_path: Path) -> None:
    img = np.array([[0, 254, 128, 205, 200, 155]], np.uint8)
    scale = mapio.read(write_map(tmp_path, "s.pgm", pgm_p5(img), extra="mode: scale\n"))
    occ = 1 - img[0, 2:] / 255.0
    mid = np.rint((occ - 0.196) / (0.65 - 0.196) * 100).astype(int).tolist()
    assert scale.data.tolist() == [[100, 0, *mid]]
    raw = mapio.read(
        write_map(
            tmp_path,
            "r.pgm",
            pgm_p5(np.array([[0, 50, 100, 101, 255]], np.uint8)),
            extra="mode: raw\n",
        )
    )
    assert raw.data.tolist() == [[0, 50, 100, -1, -1]]


def test_rgba_png_trinary_averages_alpha_and_scale_marks_transparent_unknown(
    tmp_path: Path,
) -> None:
    # a black opaque pixel, a black fully transparent pixel, a white opaque pixel
    bgra = np.array([[[0, 0, 0, 255], [0, 0, 0, 0], [255, 255, 255, 255]]], np.uint8)
    cv2.imwrite(str(tmp_path / "a.png"), bgra)
    tri = mapio.read(write_map(tmp_path, "a.png"))
    # trinary: (0+0+0+255)/4 -> occ .75 occupied; (0+0+0+0)/4 -> occ 1 occupied; white free
    assert tri.data.tolist() == [[100, 100, 0]]
    sc = mapio.read(write_map(tmp_path, "a.png", extra="mode: scale\n"))
    assert sc.data.tolist() == [[100, -1, 0]]


def test_rgb_png_uses_channel_mean(tmp_path: Path) -> None:
    bgr = np.array([[[0, 0, 255], [254, 254, 254]]], np.uint8)  # pure red: mean 85 -> occ .67
    cv2.imwrite(str(tmp_path / "c.png"), bgr)
    assert mapio.read(write_map(tmp_path, "c.png")).data.tolist() == [[100, 0]]


def test_image_is_relative_to_yaml_folder_and_origin_yaw_kept(tmp_path: Path) -> None:
    sub = tmp_path / "deep"
    sub.mkdir()
    (sub / "img").mkdir()
    (sub / "img" / "x.pgm").write_bytes(pgm_p5(SHADES))
    y = sub / "m.yaml"
    y.write_text("image: img/x.pgm\nresolution: 0.1\norigin: [1, 2, 0.5]\n")
    g = mapio.read(y)
    assert g.origin == Pose2D(1.0, 2.0, 0.5) and g.shape == (2, 4)


# ------------------------------------------------------------------ bad input
BAD_CASES = {
    "missing image": (lambda t: write_map(t, "nope.pgm"), "image file not found"),
    "missing resolution": (
        lambda t: _yaml(t, "image: a.pgm\norigin: [0, 0, 0]\n"),
        "missing required key 'resolution'",
    ),
    "negative resolution": (
        lambda t: _yaml(t, "image: a.pgm\nresolution: -0.05\norigin: [0, 0, 0]\n"),
        "'resolution' must be 0.0001 to 1000 m per cell",
    ),
    "truncated pgm": (lambda t: write_map(t, "a.pgm", pgm_p5(SHADES)[:-3]), "truncated PGM"),
    "header lies": (
        lambda t: write_map(t, "a.pgm", b"P5\n100 100\n255\n" + bytes(50)),
        "truncated PGM",
    ),
    "header too small": (
        lambda t: write_map(t, "a.pgm", b"P5\n2 2\n255\n" + bytes(40)),
        "bytes after",
    ),
    "text renamed pgm": (
        lambda t: write_map(t, "a.pgm", b"hello, I am a text file\n"),
        "not a PGM file",
    ),
    "yaml not a mapping": (lambda t: _yaml(t, "- just\n- a list\n"), "must be a mapping"),
    "image in missing directory": (
        lambda t: write_map(t, "../no/such/dir/a.pgm"),
        "image file not found",
    ),
    "invalid yaml": (lambda t: _yaml(t, "image: [unclosed\n"), "not valid YAML"),
    "bad origin": (
        lambda t: _yaml(t, "image: a.pgm\nresolution: 0.1\norigin: [0, 0]\n"),
        "'origin'",
    ),
    "bad mode": (lambda t: write_map(t, "a.pgm", pgm_p5(SHADES), extra="mode: fancy\n"), "'mode'"),
    "thresholds crossed": (
        lambda t: _yaml(
            t,
            "image: a.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n"
            "occupied_thresh: 0.1\nfree_thresh: 0.5\n",
        ),
        "must not exceed",
    ),
    "garbage png": (lambda t: write_map(t, "a.png", b"\x89PNG\r\n\x1a\nbroken"), "not a readable"),
    "empty image": (lambda t: write_map(t, "a.pgm", b""), "empty"),
}


def _yaml(tmp: Path, text: str) -> Path:
    y = tmp / "m.yaml"
    y.write_text(text)
    return y


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_input_raises_map_format_error_naming_the_file(tmp_path: Path, case: str) -> None:
    make, message = BAD_CASES[case]
    yaml_path = make(tmp_path)
    with pytest.raises(MapFormatError, match=message) as info:
        mapio.read(yaml_path)
    text = str(info.value)
    assert "\n" not in text
    assert str(info.value.path) in text and info.value.path is not None
    assert info.value.path.name in ("m.yaml", "nope.pgm", "a.pgm", "a.png")


def test_missing_yaml(tmp_path: Path) -> None:
    with pytest.raises(MapFormatError, match="map YAML not found"):
        mapio.read(tmp_path / "none.yaml")
