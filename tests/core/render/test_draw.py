"""The drawing module: the world <-> pixel frame, maps as images, shapes at known pixels."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.render import draw
from collabslam.render.draw import PixelFrame
from tests.helpers.images import decode_image


def test_frame_known_pixels() -> None:
    f = PixelFrame(Pose2D(1.0, 2.0, 0.0), 0.1, width=100, height=50)
    # the lower-left corner of the image is the origin; row 0 is the top
    assert f.to_pixel(np.array([[1.0, 2.0]])).tolist() == [[0.0, 50.0]]
    assert f.pixel_of(np.array([[1.05, 2.05], [10.95, 6.95]])).tolist() == [[0, 49], [99, 0]]
    assert f.bounds() == pytest.approx((1.0, 2.0, 11.0, 7.0))


def test_rotated_frame_known_pixel() -> None:
    # origin rotated by 90 degrees: the image's +u axis is the world's +y
    f = PixelFrame(Pose2D(0.0, 0.0, math.pi / 2), 1.0, width=10, height=10)
    uv = f.to_pixel(np.array([[0.0, 3.0], [-2.0, 0.0]]))
    assert uv == pytest.approx(np.array([[3.0, 10.0], [0.0, 8.0]]))


@given(
    st.floats(-50, 50), st.floats(-50, 50), st.floats(-math.pi, math.pi), st.floats(0.01, 1.0),
    st.lists(st.tuples(st.floats(-100, 100), st.floats(-100, 100)), min_size=1, max_size=5),
)  # fmt: skip
def test_frame_round_trip(
    x: float, y: float, th: float, res: float, pts: list[tuple[float, float]]
) -> None:
    f = PixelFrame(Pose2D(x, y, th), res, width=64, height=48)
    p = np.array(pts)
    assert f.to_world(f.to_pixel(p)) == pytest.approx(p, abs=1e-9)


def test_fit_shows_the_box_centred() -> None:
    f = PixelFrame.fit((0.0, 0.0, 20.0, 10.0), 400, 400, margin_px=10)
    corners = f.to_pixel(np.array([[0.0, 0.0], [20.0, 10.0]]))
    assert corners[0, 0] == pytest.approx(10.0) and corners[1, 0] == pytest.approx(390.0)
    assert corners[:, 1].mean() == pytest.approx(200.0)  # centred vertically
    assert f.resolution == pytest.approx(20.0 / 380)


def test_warp_cells_places_one_cell() -> None:
    data = np.zeros((4, 6), np.int8)
    data[1, 4] = 100  # row 1 from the bottom, column 4
    grid = OccupancyGrid(data, 0.5, Pose2D(-1.0, 0.0, 0.0))
    frame = PixelFrame.of_grid(grid, scale=4)
    img = np.zeros((frame.height, frame.width, 3), np.uint8)
    draw.draw_grid(img, frame, grid, free=draw.WHITE, occupied=(255, 0, 0))
    red = np.all(img == (255, 0, 0), axis=2)
    rows, cols = np.nonzero(red)
    # image rows count from the top: cell row 1 of 4 is image rows 8..11
    assert set(rows.tolist()) == {8, 9, 10, 11} and set(cols.tolist()) == {16, 17, 18, 19}
    assert np.all(img[~red] == 255)


def test_draw_grid_with_a_placement() -> None:
    data = np.zeros((2, 2), np.int8)
    data[0, 1] = 100  # cell centre (0.75, 0.25) in the map's own frame
    grid = OccupancyGrid(data, 0.5)
    frame = PixelFrame(Pose2D(-2.0, -2.0, 0.0), 0.05, width=80, height=80)
    img = np.full((80, 80, 3), 128, np.uint8)
    draw.draw_grid(img, frame, grid, placement=Pose2D(0.0, 0.0, math.pi / 2))
    # turned by 90 degrees the wall cell's centre is at (-0.25, 0.75)
    col, row = frame.pixel_of(np.array([[-0.25, 0.75]]))[0]
    assert tuple(img[row, col]) == draw.BLACK
    col, row = frame.pixel_of(np.array([[0.75, 0.25]]))[0]
    assert tuple(img[row, col]) == (128, 128, 128)  # outside the turned map: untouched
    col, row = frame.pixel_of(np.array([[-0.25, 0.25]]))[0]
    assert tuple(img[row, col]) == draw.WHITE  # a free cell of the turned map


def test_draw_grid_keeps_thin_walls_when_shrinking() -> None:
    data = np.zeros((100, 100), np.int8)
    data[:, 50] = 100  # a one-cell wall, 5 cm wide
    grid = OccupancyGrid(data, 0.05)
    frame = PixelFrame(Pose2D(), 0.23, width=22, height=22)  # 4.6 cells per pixel
    img = np.full((22, 22, 3), 255, np.uint8)
    draw.draw_grid(img, frame, grid, free=None)
    assert np.all(np.any(np.all(img == 0, axis=2), axis=1))  # every row still shows it


@pytest.mark.parametrize("heading", [0.0, math.pi / 2, -2.5])
def test_robot_drawn_at_its_pixel_pointing_its_heading(heading: float) -> None:
    frame = PixelFrame(Pose2D(0.0, 0.0, 0.0), 0.02, width=300, height=200)
    img = np.full((200, 300, 3), 255, np.uint8)
    colour = (10, 120, 200)
    x, y, r = 3.0, 2.0, 0.5
    draw.draw_robot(img, frame, (x, y, heading), r, colour)

    def at(dx: float, dy: float) -> tuple[int, int, int]:
        """Colour at a point given in the robot's frame."""
        c, s = math.cos(heading), math.sin(heading)
        col, row = frame.pixel_of(np.array([[x + c * dx - s * dy, y + s * dx + c * dy]]))[0]
        return tuple(int(v) for v in img[row, col])  # type: ignore[return-value]

    assert at(0.6 * r, 0.0) == draw.WHITE  # the wedge points ahead
    assert at(0.0, 0.7 * r) == colour  # beside the wedge: the disc
    assert at(-0.8 * r, 0.0) == colour  # behind the wedge: the disc
    assert at(1.3 * r, 0.0) == draw.WHITE and at(0.0, 1.3 * r) == draw.WHITE  # outside


def test_tiny_robot_keeps_a_minimum_size() -> None:
    frame = PixelFrame(Pose2D(), 1.0, width=40, height=40)  # a 0.2 m robot is 0.2 px
    img = np.zeros((40, 40, 3), np.uint8)
    draw.draw_robot(img, frame, (20.0, 20.0, 0.0), 0.1, (255, 0, 0), min_radius_px=5)
    drawn = np.count_nonzero(img.any(axis=2))
    assert 60 <= drawn <= 130  # a disc of 5 px radius (pi 25 = 79 px, plus anti-aliasing)
    assert np.count_nonzero((img[:, :, 0] > 200) & (img[:, :, 1] < 60)) > 10


def test_polyline_and_segments_and_nan_gaps() -> None:
    frame = PixelFrame(Pose2D(), 0.1, width=100, height=100)
    img = np.zeros((100, 100, 3), np.uint8)
    pts = np.array([[1.0, 1.0], [3.0, 1.0], [np.nan, np.nan], [5.0, 5.0], [8.0, 5.0]])
    draw.draw_polyline(img, frame, pts, (0, 255, 0), thickness=1)
    row = lambda y: frame.pixel_of(np.array([[0.0, y]]))[0, 1]  # noqa: E731
    assert img[row(1.0), 20, 1] > 0 and img[row(5.0), 65, 1] > 0
    # no line across the NaN gap (from (3, 1) to (5, 5))
    col, r = frame.pixel_of(np.array([[4.0, 3.0]]))[0]
    assert img[r, col, 1] == 0
    seg = np.zeros((100, 100, 3), np.uint8)
    draw.draw_segments(seg, frame, np.array([[1.0, 9.05]]), np.array([[9.0, 9.05]]), (0, 0, 255),
                       alpha=0.5)  # fmt: skip
    assert 110 < seg[row(9.05), 50, 2] < 145  # half-blended over black


def test_colours() -> None:
    named = draw.team_colours(["red", "blue", "alpha", "red"])
    assert named["red"] == draw.NAMED_COLOURS["red"] and named["blue"] == draw.NAMED_COLOURS["blue"]
    assert named["alpha"] not in (named["red"], named["blue"])
    one_team = draw.robot_colours(["0", "0", "0"])
    assert len(set(one_team)) == 3  # a single team: robots told apart by colour
    two = draw.robot_colours(["red", "red", "blue"])
    assert two[0] == draw.NAMED_COLOURS["red"] and two[1] != two[0] and two[2] == draw.PALETTE[0]
    assert draw.shade((100, 100, 100), 0.5) == (50, 50, 50)
    assert draw.shade((100, 100, 100), 2.0) == (255, 255, 255)


def test_legend_stays_in_its_box_and_png_keeps_rgb() -> None:
    img = np.zeros((200, 300, 3), np.uint8)
    entries = [
        draw.LegendEntry("title", bold=True),
        draw.LegendEntry("robot", (255, 0, 0), draw.Swatch.ROBOT),
        draw.LegendEntry("path", (0, 255, 0), draw.Swatch.LINE),
    ]
    w, h = draw.draw_legend(img, entries, at=(20, 30), scale=0.5)
    assert (w, h) == draw.legend_size(entries, scale=0.5)
    touched = np.argwhere(img.any(axis=2))
    assert touched[:, 0].min() >= 30 and touched[:, 0].max() < 30 + h
    assert touched[:, 1].min() >= 20 and touched[:, 1].max() < 20 + w
    assert np.any(np.all(img == (255, 0, 0), axis=2))  # the swatch, in RGB
    decoded = decode_image(draw.encode_png(img))
    assert np.array_equal(decoded[:, :, ::-1], img)


def test_banner_is_centred_text_on_colour() -> None:
    img = np.zeros((100, 400, 3), np.uint8)
    draw.draw_banner(img, "merge a + b", (200, 0, 0), top=10, alpha=1.0)
    band = np.all(img == (200, 0, 0), axis=2)
    cols = np.flatnonzero(band.any(axis=0))
    assert abs((cols[0] + cols[-1]) / 2 - 200) <= 2 and np.all(img[:10] == 0)
    assert np.any(np.all(img == 255, axis=2))  # white text
