"""Frames of a run or of laser records, at given times.

A frame is the map view on the left and a legend box on the right (:class:`Layout`). A
scene draws frames at non-decreasing times incrementally (maps rebuilt from the scans
logged since the previous frame); an earlier time starts it over.

Run frames (:class:`RunScene`), bottom to top:

1. unknown space grey; each drawn map's free cells white, tinted with its robot's or
   team's colour; the ground-truth walls (the scenario map) faintly; each drawn map's walls
   in its colour. Drawn maps are either rebuilt from the logged scans at the logged poses
   (:mod:`~collabslam.render.raster`), or, where the log has no scans, the final maps
   beside it. A robot's map is placed in the world at the robot's true start pose (its
   SLAM frame, see docs/architecture.md); a team map at its frame's estimated world pose
   (:meth:`Run.team_frame`). So SLAM drift shows as walls off the faint true walls.
2. LIDAR beams (option) from each robot's true sensor pose, so they end on the true walls;
3. trails (the last ``trail_s`` seconds of true positions), planned paths and chosen
   frontiers (in the frame of the map the robot plans on, placed like that map);
4. detections as lines from detector to target (for ``detection_hold_s`` after each);
   merge events flashed for ``merge_flash_s``: a line between the pair and a banner;
5. robots as team-coloured discs with a heading wedge (true poses; their own estimates as
   hollow shapes with ``estimates``);
6. the legend: time, coverage (the fraction of the ground-truth free cells known in the
   drawn maps), omega of the latest accepted merge per team, and a key.

Laser-record frames (:class:`ScanScene`: bags, later CARMEN logs) draw, in the odometry
frame: the map rebuilt from the scans at the odometry poses, the odometry trail, the
current scan, and, when given, a map underneath and a SLAM trajectory (TUM) as a second
trail with a hollow robot.
"""

from __future__ import annotations

import enum
import functools
import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from collabslam.errors import RenderError
from collabslam.geometry import Pose2D, apply, compose
from collabslam.grid import OccupancyGrid
from collabslam.render import draw
from collabslam.render.draw import RGB, Image, PixelFrame
from collabslam.render.raster import L_CLAMP, Lattice, ScanRaster, scan_polygon
from collabslam.render.run import MergeEvent, RobotTrack, Run
from collabslam.render.sources import ScanRecords, Trajectory

FloatArray = NDArray[np.float64]


class MapMode(str, enum.Enum):
    """Which maps a run's frames show."""

    AUTO = "auto"  # team maps when the log has team poses or team map files, else robots'
    ROBOTS = "robots"
    TEAMS = "teams"
    NONE = "none"


#: Battle mode's colours (RGB): a hit's ring, a miss's line, health bar levels.
SHOT_HIT: RGB = (214, 39, 40)
SHOT_MISS: RGB = (150, 150, 150)
HEALTH_OK: RGB = (44, 160, 44)
HEALTH_LOW: RGB = (255, 140, 0)
HEALTH_CRITICAL: RGB = (214, 39, 40)
#: A bar's full length when a robot's first health record is missing.
HEALTH_FULL = 100.0


@dataclass(frozen=True, slots=True)
class RenderOptions:
    """What a frame shows and how large it is.

    width, height : frame size, pixels (even numbers suit video codecs).
    maps : :class:`MapMode`.
    beams : draw each robot's current LIDAR beams.
    trail_s : seconds of trail behind each robot (0: none; inf: the whole run).
    detection_hold_s : how long a detection line stays, s.
    merge_flash_s : how long a merge event is flashed, s.
    shot_hold_s : how long a battle-mode shot line stays, s.
    estimates : also draw each robot's own pose estimate (hollow).
    title : the legend's first line (default: the source's name).
    """

    width: int = 1280
    height: int = 720
    maps: MapMode = MapMode.AUTO
    beams: bool = False
    trail_s: float = 30.0
    detection_hold_s: float = 1.0
    merge_flash_s: float = 3.0
    shot_hold_s: float = 0.5
    estimates: bool = False
    title: str | None = None

    def __post_init__(self) -> None:
        if self.width < 160 or self.height < 120:
            raise RenderError(f"frame size {self.width}x{self.height} is below 160x120")
        if self.width * self.height > 4096 * 4096:
            raise RenderError(f"frame size {self.width}x{self.height} is above 4096x4096 pixels")
        for name in ("trail_s", "detection_hold_s", "merge_flash_s", "shot_hold_s"):
            if not getattr(self, name) >= 0:
                raise RenderError(f"{name} must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True, slots=True)
class Layout:
    """A frame: the map view on the left (``view``, whose pixel frame spans the whole image
    width, so shapes are drawn straight into the frame) and the legend panel on the right."""

    view: PixelFrame
    view_width: int
    panel_x: int
    font: float

    @staticmethod
    def make(bounds: tuple[float, float, float, float], options: RenderOptions) -> Layout:
        w, h = options.width, options.height
        panel = int(min(max(0.24 * w, 190), 380))
        margin = max(6, h // 60)
        fit = PixelFrame.fit(bounds, w - panel, h, margin_px=margin)
        view = PixelFrame(fit.origin, fit.resolution, w, h)
        return Layout(view, w - panel, w - panel, font=float(np.clip(h / 1500, 0.34, 0.7)))

    def maps_frame(self, cells: Image, lattice: Lattice) -> Image:
        """A new frame: an RGB image of a lattice's cells (nav layout) warped into the view,
        the panel colour around it (the legend panel is painted over later)."""
        return draw.warp_cells(cells, lattice.origin, lattice.resolution, self.view, fill=_PANEL)

    def clear_panel(self, img: Image) -> None:
        """Paint the legend panel over again."""
        img[:, self.panel_x :] = _blank(self.view.height, self.view.width)[:, self.panel_x :]


_PANEL: RGB = (246, 246, 246)


class _LegendPanel:
    """The legend panel: a box of the lines that change every frame (time, coverage, ...)
    and, under it, a key (robots, symbols) drawn once and pasted while it stays the same."""

    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        self._key: tuple[object, ...] | None = None
        self._box: Image | None = None

    def draw(
        self, img: Image, dynamic: list[draw.LegendEntry], static: list[draw.LegendEntry]
    ) -> None:
        lay = self.layout
        x, width = lay.panel_x + 8, img.shape[1] - lay.panel_x - 16
        _, h = draw.draw_legend(img, dynamic, at=(x, 8), scale=lay.font, width=width,
                                background=draw.WHITE, alpha=1.0)  # fmt: skip
        top = 8 + h + 8
        room = img.shape[0] - top - 8
        key = (tuple(static), top, width)
        if key != self._key:
            entries = list(static)
            while len(entries) > 1 and draw.legend_size(entries, scale=lay.font)[1] > room:
                entries.pop()  # many robots on a small frame: drop lines that do not fit
            scratch = np.empty((max(room, 1), width, 3), np.uint8)
            scratch[...] = _PANEL
            bw, bh = draw.draw_legend(scratch, entries, at=(0, 0), scale=lay.font, width=width,
                                      background=draw.WHITE, alpha=1.0)  # fmt: skip
            self._key, self._box = key, scratch[:bh, :bw].copy()
        box = self._box
        if box is not None and box.size and room > 0:
            img[top : top + box.shape[0], x : x + box.shape[1]] = box


@functools.lru_cache(maxsize=4)
def _blank(height: int, width: int) -> Image:
    img = np.empty((height, width, 3), np.uint8)
    img[...] = _PANEL
    img.flags.writeable = False
    return img


#: How much of a map's colour tints its free cells.
_TINT = 0.13


def _tint(colour: RGB) -> RGB:
    r, g, b = (int(round(255 - _TINT * (255 - c))) for c in colour)
    return (r, g, b)


def frame_times(t_start: float, t_end: float, *, fps: float, speed: float) -> FloatArray:
    """Times of a video's frames: ``t_start`` then every ``speed / fps`` seconds up to
    ``t_end`` (inclusive within 1e-9 s). (n,) float64 seconds."""
    if not (fps > 0 and math.isfinite(fps)):
        raise RenderError(f"fps must be positive, got {fps}")
    if not (speed > 0 and math.isfinite(speed)):
        raise RenderError(f"speed must be positive, got {speed}")
    if t_end < t_start:
        raise RenderError(f"the time range is empty ({t_start:g} s .. {t_end:g} s)")
    step = speed / fps
    n = int(math.floor((t_end - t_start) / step + 1e-9)) + 1
    return t_start + step * np.arange(n, dtype=np.float64)


class _Layer:
    """A map drawn in a frame: a raster in the world lattice and a colour."""

    def __init__(self, raster: ScanRaster, colour: RGB, label: str) -> None:
        self.raster = raster
        self.colour = colour
        self.label = label
        self.visible = True


def _static_raster(grid: OccupancyGrid, placement: Pose2D, lattice: Lattice) -> ScanRaster:
    """A final map (in its own frame, placed in the world by ``placement``) as a raster on
    the world lattice: free cells -1 step, walls +1 step."""
    frame = PixelFrame(lattice.origin, lattice.resolution, lattice.shape[1], lattice.shape[0])
    cls = np.zeros(grid.shape, np.uint8)
    cls[grid.free] = 1
    cls[grid.occupied] = 2
    warped = draw.warp_cells(cls, compose(placement, grid.origin), grid.resolution, frame, fill=0)
    raster = ScanRaster(lattice)
    nav = warped[::-1]  # frame rows run top-down; the lattice is nav layout
    raster.log_odds[nav == 1] = -L_CLAMP
    raster.log_odds[nav == 2] = L_CLAMP
    return raster


class RunScene:
    """Frames of a run (module docstring)."""

    def __init__(self, run: Run, options: RenderOptions) -> None:
        self.run = run
        self.options = options
        truth = run.truth
        bounds = truth.extent() if truth is not None else run.map_info.bounds()
        self.layout = Layout.make(bounds, options)
        base = truth if truth is not None else _empty_like(run)
        self.lattice = Lattice.of(base, margin_cells=int(math.ceil(1.0 / base.resolution)))
        teams = [r.team for r in run.robots]
        self.colours = draw.robot_colours(teams)
        self.team_colours = draw.team_colours(teams)
        if len(set(teams)) <= 1 and run.teams:
            self.team_colours = {run.teams[0]: self.colours[0]}
        mode = options.maps
        if mode is MapMode.AUTO:
            mode = MapMode.TEAMS if (run.has_team_poses or run.team_maps) else MapMode.ROBOTS
        self.mode = mode
        self.team_frames = {team: run.team_frame(team) for team in run.teams}
        self.rebuilt = any(s.t.size for s in run.scans.values())
        self._truth_free = None
        self._truth_wall = None
        if truth is not None:
            tl = _static_raster(truth, Pose2D(), self.lattice)
            self._truth_free = tl.free
            self._truth_wall = tl.occupied
            self._truth_free_n = max(int(self._truth_free.sum()), 1)
        self._bg = np.empty((*self.lattice.shape, 3), np.uint8)
        self._bg[...] = draw.UNKNOWN_GREY
        self._coverage: float | None = None
        self._legend = _LegendPanel(self.layout)
        self._has_goals = any(np.isfinite(r.goal[:, 0]).any() for r in run.robots)
        self._reset()

    # -- maps ----------------------------------------------------------------------------------
    def _reset(self) -> None:
        run, lattice = self.run, self.lattice
        self._cursor = {name: 0 for name in run.names}
        self._t = -math.inf
        self.robot_layers: dict[str, _Layer] = {}
        self.team_layers: dict[str, _Layer] = {}
        self._joined: set[str] = set()
        if self.mode is MapMode.NONE:
            return
        if self.rebuilt:
            for r, colour in zip(run.robots, self.colours, strict=True):
                self.robot_layers[r.name] = _Layer(ScanRaster(lattice), colour, r.name)
            if self.mode is MapMode.TEAMS:
                for team in run.teams:
                    if self.team_frames[team] is not None:
                        self.team_layers[team] = _Layer(
                            ScanRaster(lattice), self.team_colours[team], f"team {team}"
                        )
            return
        if self.mode is MapMode.TEAMS:
            for team, grid in run.team_maps.items():
                place = self.team_frames.get(team)
                if place is not None:
                    raster = _static_raster(grid, place, lattice)
                    self.team_layers[team] = _Layer(raster, self.team_colours[team], f"team {team}")
        covered = {r.name for r in run.robots if r.team in self.team_layers}
        for r, colour in zip(run.robots, self.colours, strict=True):
            if r.name in run.robot_maps and r.name not in covered:
                self.robot_layers[r.name] = _Layer(
                    _static_raster(run.robot_maps[r.name], r.start, lattice), colour, r.name
                )

    def _advance(self, t: float) -> None:
        if t < self._t:
            self._reset()
        self._t = t
        if not self.rebuilt or self.mode is MapMode.NONE:
            return
        run = self.run
        mount = Pose2D(run.lidar.mount_x, 0.0, 0.0)
        for r in run.robots:
            scans = run.scans[r.name]
            k = self._cursor[r.name]
            stop = int(np.searchsorted(scans.t, t + 1e-9, side="right"))
            own = r.own
            for j in range(k, stop):
                tick = int(scans.tick[j])
                layer, pose = self._scan_target(r, tick, own)
                if layer is None:
                    continue
                sensor = compose(pose, mount)
                layer.raster.add_scan(
                    (sensor.x, sensor.y, sensor.theta), scans.ranges[j], run.lidar.angles,
                    max_range=run.lidar.max_range,
                )  # fmt: skip
            self._cursor[r.name] = stop

    def _scan_target(
        self, r: RobotTrack, tick: int, own: FloatArray
    ) -> tuple[_Layer | None, Pose2D]:
        """The layer a scan goes into and the robot's world pose for it."""
        team_layer = self.team_layers.get(r.team)
        tp = r.team_pose[tick]
        if team_layer is not None and np.isfinite(tp[0]):
            if r.name not in self._joined:  # the robot's map joins the team's
                self._joined.add(r.name)
                mine = self.robot_layers.get(r.name)
                if mine is not None:
                    team_layer.raster.absorb(mine.raster)
                    mine.visible = False
            frame = self.team_frames[r.team]
            assert frame is not None
            return team_layer, compose(frame, Pose2D(*tp))
        p = own[tick]
        if not np.isfinite(p[0]):
            return None, Pose2D()
        return self.robot_layers.get(r.name), compose(r.start, Pose2D(*p))

    def layers(self) -> list[_Layer]:
        """The maps drawn now."""
        return [
            layer
            for layer in [*self.robot_layers.values(), *self.team_layers.values()]
            if layer.visible and (layer.raster.scans > 0 or not self.rebuilt)
        ]

    def coverage(self) -> float | None:
        """Fraction of the ground-truth free cells known in the drawn maps (None without the
        ground-truth map)."""
        if self._truth_free is None:
            return None
        known = np.zeros(self.lattice.shape, bool)
        for layer in self.layers():
            known |= layer.raster.known
        return float(np.count_nonzero(known & self._truth_free)) / self._truth_free_n

    def _map_image(self) -> tuple[Image, float | None]:
        """The maps as an RGB image on the lattice (nav layout), and the coverage.

        One code per cell, ordered so that the larger code wins: 0 unknown, 1 + k free in
        layer k, 1 + L the faint true wall, 2 + L + k a wall of layer k. It is built with
        ``np.maximum`` passes and turned into colours by ``cv2.LUT`` (both several times
        faster than masked writes or fancy indexing of an RGB image).
        """
        layers = self.layers()
        n = len(layers)
        code = np.zeros(self.lattice.shape, np.uint8)
        walls = []
        for k, layer in enumerate(layers):
            lo = layer.raster.log_odds
            free = (lo < 0).view(np.uint8)
            free *= np.uint8(1 + k)
            np.maximum(code, free, out=code)
            walls.append((lo > 0).view(np.uint8))
        coverage = None
        if self._truth_free is not None:
            known = code > 0
            for w in walls:
                known |= w.view(bool)
            coverage = float(np.count_nonzero(known & self._truth_free)) / self._truth_free_n
        if self._truth_wall is not None:
            np.maximum(code, self._truth_wall.view(np.uint8) * np.uint8(1 + n), out=code)
        for k, w in enumerate(walls):
            w *= np.uint8(2 + n + k)
            np.maximum(code, w, out=code)
        table = np.zeros((256, 1, 3), np.uint8)
        table[0, 0] = draw.UNKNOWN_GREY
        table[1 + n, 0] = draw.FAINT_WALL
        for k, layer in enumerate(layers):
            table[1 + k, 0] = _tint(layer.colour)
            table[2 + n + k, 0] = draw.shade(layer.colour, 0.85)
        rgb = cv2.LUT(cv2.merge([code, code, code]), table)
        return np.asarray(rgb, dtype=np.uint8), coverage

    # -- a frame -------------------------------------------------------------------------------
    def frame(self, t: float) -> Image:
        """The frame at time ``t`` (seconds of the run), RGB (H, W, 3)."""
        self._advance(t)
        run, opts, lay = self.run, self.options, self.layout
        view = lay.view
        tick = run.tick_at(t)
        cells, self._coverage = self._map_image()
        img = lay.maps_frame(cells, self.lattice)
        if opts.beams:
            self._draw_beams(img, t, tick)
        for r, colour in zip(run.robots, self.colours, strict=True):
            self._draw_plans(img, r, colour, tick)
            if opts.trail_s > 0:
                first = run.tick_at(t - opts.trail_s) if math.isfinite(opts.trail_s) else 0
                draw.draw_polyline(img, view, r.true[first : tick + 1, :2], colour, thickness=2)
        self._draw_detections(img, t)
        self._draw_shots(img, t)
        flashes = [m for m in run.merges if t - opts.merge_flash_s < m.t <= t]
        self._draw_merge_lines(img, flashes, tick)
        for r, colour in zip(run.robots, self.colours, strict=True):
            if opts.estimates:
                est = self._estimate(r, tick)
                if est is not None:
                    draw.draw_robot(img, view, est, r.radius, colour, hollow=True)
            draw.draw_robot(img, view, _xyt(r.true[tick]), r.radius, colour)
        self._draw_health(img, t, tick)
        if flashes:
            m = flashes[-1]
            colour = self.team_colours.get(m.team, draw.DARK)
            banner_img = img[:, : lay.view_width]
            banner = np.ascontiguousarray(banner_img)
            draw.draw_banner(banner, _merge_text(m), colour, scale=lay.font * 1.15)
            img[:, : lay.view_width] = banner
        lay.clear_panel(img)  # shapes near the edge may have run onto the panel
        self._draw_legend(img, t)
        return img

    def _estimate(self, r: RobotTrack, tick: int) -> tuple[float, float, float] | None:
        tp = r.team_pose[tick]
        frame = self.team_frames.get(r.team)
        if frame is not None and np.isfinite(tp[0]):
            p = compose(frame, Pose2D(*tp))
        else:
            own = r.own[tick]
            if not np.isfinite(own[0]):
                return None
            p = compose(r.start, Pose2D(*own))
        return (p.x, p.y, p.theta)

    def _plan_frame(self, r: RobotTrack, tick: int) -> Pose2D:
        frame = self.team_frames.get(r.team)
        if frame is not None and np.isfinite(r.team_pose[tick, 0]):
            return frame
        return r.start

    def _draw_plans(self, img: Image, r: RobotTrack, colour: RGB, tick: int) -> None:
        view = self.layout.view
        place = self._plan_frame(r, tick)
        path = r.path_at(tick)
        if path is not None and len(path) > 1:
            draw.draw_polyline(img, view, apply(place, path), draw.shade(colour, 1.35), thickness=2)
        goal = r.goal[tick]
        if np.isfinite(goal[0]):
            draw.draw_markers(
                img, view, apply(place, goal.reshape(1, 2)), draw.shade(colour, 0.7),
                kind=draw.Marker.CROSS, size_px=6, thickness=2,
            )  # fmt: skip

    def _draw_beams(self, img: Image, t: float, tick: int) -> None:
        run = self.run
        hold = 1.5 / max(run.lidar.rate_hz, 1e-6)
        mount = Pose2D(run.lidar.mount_x, 0.0, 0.0)
        for r, colour in zip(run.robots, self.colours, strict=True):
            scans = run.scans[r.name]
            j = int(np.searchsorted(scans.t, t + 1e-9, side="right")) - 1
            if j < 0 or t - scans.t[j] > hold:
                continue
            s = compose(Pose2D(*r.true[int(scans.tick[j])]), mount)
            polygon, _ = scan_polygon((s.x, s.y, s.theta), scans.ranges[j], run.lidar.angles,
                                      run.lidar.max_range)  # fmt: skip
            ends = polygon[1:]
            starts = np.broadcast_to(polygon[0], ends.shape)
            draw.draw_segments(img, self.layout.view, starts, ends, colour, alpha=0.3)

    def _recent_pairs(
        self, events: Iterable[tuple[float, str, str]], t: float, hold: float
    ) -> Iterator[tuple[int, int, FloatArray, FloatArray]]:
        """For the events (time, from robot, to robot) of the last ``hold`` seconds before
        ``t``: (the event's index, the from robot's index, both robots' true positions at
        the event's time); events naming an unknown robot are skipped."""
        if hold <= 0:
            return
        run = self.run
        index = {name: k for k, name in enumerate(run.names)}
        for j, (te, src, dst) in enumerate(events):
            if not (t - hold < te <= t) or src not in index or dst not in index:
                continue
            tick = run.tick_at(te)
            yield (j, index[src], run.robots[index[src]].true[tick, :2],
                   run.robots[index[dst]].true[tick, :2])  # fmt: skip

    def _draw_detections(self, img: Image, t: float) -> None:
        hold = self.options.detection_hold_s
        pairs = ((d.t, d.detector, d.target) for d in self.run.detections)
        for _, k, a, b in self._recent_pairs(pairs, t, hold):
            colour = self.colours[k]
            draw.draw_segments(img, self.layout.view, a[None], b[None], colour, thickness=2)
            draw.draw_markers(img, self.layout.view, b[None], colour, kind=draw.Marker.RING,
                              size_px=9, thickness=2)  # fmt: skip

    def _draw_shots(self, img: Image, t: float) -> None:
        """Battle mode: a line from shooter to target for ``shot_hold_s`` after each shot, in
        the shooter's colour with a red ring on the target when it hit, thin grey when not."""
        shots = self.run.shots
        pairs = ((s.t, s.shooter, s.target) for s in shots)
        for j, k, a, b in self._recent_pairs(pairs, t, self.options.shot_hold_s):
            if shots[j].hit:
                colour = self.colours[k]
                draw.draw_segments(img, self.layout.view, a[None], b[None], colour, thickness=3)
                draw.draw_markers(img, self.layout.view, b[None], SHOT_HIT, kind=draw.Marker.RING,
                                  size_px=12, thickness=3)  # fmt: skip
            else:
                draw.draw_segments(img, self.layout.view, a[None], b[None], SHOT_MISS, thickness=1)

    def _draw_health(self, img: Image, t: float, tick: int) -> None:
        """Battle mode: a health bar above each robot (green above half, orange, red below a
        quarter, on a dark track), and a cross on an eliminated robot."""
        run = self.run
        if not run.health:
            return
        view = self.layout.view
        for r in run.robots:
            h = run.health_at(r.name, t)
            if h is None:
                continue
            x, y = float(r.true[tick, 0]), float(r.true[tick, 1])
            if h.eliminated:
                draw.draw_markers(img, view, np.array([[x, y]]), draw.DARK,
                                  kind=draw.Marker.CROSS, size_px=10, thickness=3)  # fmt: skip
                continue
            half = max(r.radius, 0.15)
            lift = r.radius + 0.15
            left = np.array([[x - half, y + lift]])
            right = np.array([[x + half, y + lift]])
            # full length: the robot's health when the game started (its first record)
            full = next((e.health for e in run.health if e.robot == r.name), HEALTH_FULL)
            frac = min(max(h.health / full, 0.0), 1.0) if full > 0 else 0.0
            colour = HEALTH_OK if frac > 0.5 else HEALTH_LOW if frac > 0.25 else HEALTH_CRITICAL
            draw.draw_segments(img, view, left, right, draw.DARK, thickness=6)
            if frac > 0:
                end = np.array([[x - half + 2 * half * frac, y + lift]])
                draw.draw_segments(img, view, left, end, colour, thickness=4)

    def _draw_merge_lines(self, img: Image, flashes: Sequence[MergeEvent], tick: int) -> None:
        run = self.run
        index = {name: k for k, name in enumerate(run.names)}
        for m in flashes:
            if m.pair[0] not in index or m.pair[1] not in index:
                continue
            a = run.robots[index[m.pair[0]]].true[tick, :2]
            b = run.robots[index[m.pair[1]]].true[tick, :2]
            colour = self.team_colours.get(m.team, draw.DARK) if m.accepted else (120, 120, 120)
            draw.draw_segments(img, self.layout.view, a[None], b[None], colour, thickness=4)

    def _draw_legend(self, img: Image, t: float) -> None:
        run, opts = self.run, self.options
        E, S = draw.LegendEntry, draw.Swatch
        title = opts.title or run.path.parent.name or run.path.name
        lines = [E(title, bold=True), E(f"t = {t:6.1f} s of {run.t_end:.1f} s")]
        cov = self._coverage
        lines.append(E("coverage  -" if cov is None else f"coverage {100 * cov:5.1f} %"))
        omegas = _latest_omega(run, t)
        if omegas:
            for team, omega in omegas.items():
                lines.append(E(f"omega {team}: {omega:.3f}"))
        else:
            lines.append(E("omega  -"))
        if run.detections:
            lines.append(E(f"detections: {sum(1 for d in run.detections if d.t <= t)}"))
        if run.merges:
            lines.append(E(f"merge events: {sum(1 for m in run.merges if m.t <= t)}"))
        if run.shots:
            fired = [s for s in run.shots if s.t <= t]
            lines.append(E(f"shots: {len(fired)}, hits: {sum(s.hit for s in fired)}"))
        if not run.finished:
            lines.append(E("log unfinished", (200, 30, 30)))
        source = {
            MapMode.NONE: "no maps",
            MapMode.ROBOTS: "robot maps",
            MapMode.TEAMS: "team maps",
            MapMode.AUTO: "maps",
        }[self.mode]
        how = "rebuilt from scans" if self.rebuilt else "final maps"
        key = [E(f"{source}, {how}" if self.mode is not MapMode.NONE else source)]
        for r, colour in zip(run.robots, self.colours, strict=True):
            label = r.name if len(run.teams) <= 1 else f"{r.name} ({r.team})"
            key.append(E(label, colour, S.ROBOT))
        for team, layer in self.team_layers.items():
            if layer.visible and layer.raster.scans:
                key.append(E(f"team {team} map", layer.colour, S.BOX))
        if run.truth is not None:
            key.append(E("true walls", draw.FAINT_WALL, S.BOX))
        key.append(E("trail", draw.DARK, S.LINE))
        if run.detections:
            key.append(E("detection", draw.DARK, S.LINE))
        if run.merges:
            key.append(E("merge (flashed)", draw.DARK, S.LINE))
        if run.shots:
            key.append(E("shot (hit: ring)", SHOT_HIT, S.LINE))
        if run.health:
            key.append(E("health / out (cross)", HEALTH_OK, S.LINE))
        if any(r.paths for r in run.robots):
            key.append(E("planned path", (150, 150, 150), S.LINE))
        if self._has_goals:
            key.append(E("chosen frontier", draw.DARK, S.MARKER))
        if opts.beams:
            key.append(E("LIDAR beams", (150, 150, 150), S.LINE))
        if opts.estimates:
            key.append(E("own estimate (hollow)", draw.DARK, S.NONE))
        self._legend.draw(img, lines, key)


def _xyt(row: FloatArray) -> tuple[float, float, float]:
    return (float(row[0]), float(row[1]), float(row[2]))


def _merge_text(m: MergeEvent) -> str:
    what = "merged" if m.accepted else "merge rejected"
    omega = "" if m.omega is None else f", omega {m.omega:.2f}"
    reason = f" ({m.reason})" if m.reason and not m.accepted else ""
    team = f"team {m.team}: " if m.team else ""
    return f"{m.t:.1f} s  {team}{m.pair[0]} + {m.pair[1]} {what} [{m.source}{omega}]{reason}"


def _latest_omega(run: Run, t: float) -> dict[str, float]:
    out: dict[str, float] = {}
    for m in run.merges:
        if m.t <= t and m.accepted and m.omega is not None:
            out[m.team] = m.omega
    return out


def _empty_like(run: Run) -> OccupancyGrid:
    info = run.map_info
    return OccupancyGrid(np.full((info.height, info.width), -1, np.int8), info.resolution,
                         info.origin)  # fmt: skip


# -- laser records (bags; CARMEN later) ----------------------------------------------------
@dataclass(frozen=True, slots=True)
class Overlay:
    """What may be drawn under and over laser records: a map and a SLAM trajectory, each
    with the pose of its frame in the odometry frame."""

    grid: OccupancyGrid | None = None
    grid_pose: Pose2D = field(default_factory=Pose2D)
    trajectory: Trajectory | None = None
    label: str = ""


_ODOM_COLOUR: RGB = draw.PALETTE[0]
_SLAM_COLOUR: RGB = draw.PALETTE[1]
_SCAN_COLOUR: RGB = (220, 30, 30)
#: Robot radius drawn for laser records (they do not say; a Pioneer's).
_ROBOT_RADIUS = 0.225


class ScanScene:
    """Frames of laser records (a :class:`~collabslam.render.sources.ScanRecords`) in the
    odometry frame (module docstring). Times are seconds from the first scan."""

    def __init__(
        self,
        records: ScanRecords,
        options: RenderOptions,
        *,
        overlay: Overlay | None = None,
        name: str = "",
        resolution: float = 0.05,
    ) -> None:
        if not records.scans:
            raise RenderError("no scans to draw")
        self.records = records
        self.options = options
        self.overlay = overlay or Overlay()
        self.name = name
        scans = records.scans
        self.t0 = scans[0].stamp
        self.times = np.array([s.stamp - self.t0 for s in scans])
        self.odom = np.array([[s.odom.x, s.odom.y, s.odom.theta] for s in scans])
        laser = records.laser_pose
        self.sensor = np.array([compose(s.odom, laser).as_array() for s in scans])
        bounds = _records_bounds(records, self.sensor)
        if self.overlay.grid is not None:
            gx = self.overlay.grid
            corners = apply(compose(self.overlay.grid_pose, gx.origin),
                            np.array([[0, 0], [gx.width, 0], [0, gx.height],
                                      [gx.width, gx.height]]) * gx.resolution)  # fmt: skip
            lo, hi = corners.min(axis=0), corners.max(axis=0)
            bounds = (min(bounds[0], lo[0]), min(bounds[1], lo[1]),
                      max(bounds[2], hi[0]), max(bounds[3], hi[1]))  # fmt: skip
        self.layout = Layout.make(bounds, options)
        self.lattice = Lattice.around(bounds, resolution)
        self.max_clear = clear_range(records)
        self._legend = _LegendPanel(self.layout)
        steps = np.hypot(*np.diff(self.odom[:, :2], axis=0).T)
        self._driven = np.concatenate(([0.0], np.cumsum(steps)))
        self._under = None
        if self.overlay.grid is not None:
            self._under = _static_raster(self.overlay.grid, self.overlay.grid_pose, self.lattice)
        self._reset()

    @property
    def t_end(self) -> float:
        return float(self.times[-1])

    def _reset(self) -> None:
        self.raster = ScanRaster(self.lattice)
        self._cursor = 0
        self._t = -math.inf

    def _advance(self, t: float) -> None:
        if t < self._t:
            self._reset()
        self._t = t
        stop = int(np.searchsorted(self.times, t + 1e-9, side="right"))
        rmax = self.records.range_max
        for k in range(self._cursor, stop):
            s = self.records.scans[k]
            x, y, th = self.sensor[k]
            self.raster.add_scan(
                (x, y, th), s.ranges, s.angles, max_range=rmax, max_clear=self.max_clear
            )
        self._cursor = stop

    def frame(self, t: float) -> Image:
        self._advance(t)
        lay, opts = self.layout, self.options
        view = lay.view
        img_c = np.empty((*self.lattice.shape, 3), np.uint8)
        img_c[...] = draw.UNKNOWN_GREY
        if self._under is not None:
            img_c[self._under.free] = (236, 236, 236)
        img_c[self.raster.free] = draw.WHITE
        if self._under is not None:
            img_c[self._under.occupied] = draw.FAINT_WALL
        img_c[self.raster.occupied] = draw.shade(_ODOM_COLOUR, 0.6)
        img = lay.maps_frame(img_c, self.lattice)
        k = max(0, int(np.searchsorted(self.times, t + 1e-9, side="right")) - 1)
        first = 0
        if math.isfinite(opts.trail_s):
            first = max(0, int(np.searchsorted(self.times, t - opts.trail_s, side="left")))
        if opts.trail_s > 0:
            draw.draw_polyline(img, view, self.odom[first : k + 1, :2], _ODOM_COLOUR, thickness=3)
        traj = self.overlay.trajectory
        slam_pose = None
        if traj is not None and len(traj.t):
            slam_pose = traj.at(np.array([t + self.t0]))[0]
            if opts.trail_s > 0:
                ts = traj.t - self.t0
                keep = (ts <= t) & (ts >= t - opts.trail_s)
                line = np.vstack((traj.poses[keep, :2], slam_pose[None, :2]))
                draw.draw_polyline(img, view, line, _SLAM_COLOUR, thickness=2)
        scan = self.records.scans[k]
        x, y, th = self.sensor[k]
        polygon, hits = scan_polygon(
            (x, y, th), scan.ranges, scan.angles, self.records.range_max, max_clear=self.max_clear
        )
        if opts.beams:
            ends = polygon[1:]
            draw.draw_segments(img, view, np.broadcast_to(polygon[0], ends.shape), ends,
                               _ODOM_COLOUR, alpha=0.3)  # fmt: skip
        draw.draw_markers(img, view, hits, _SCAN_COLOUR, size_px=1.3)
        if slam_pose is not None:
            draw.draw_robot(img, view, _xyt(slam_pose), _ROBOT_RADIUS, _SLAM_COLOUR, hollow=True)
        draw.draw_robot(img, view, _xyt(self.odom[k]), _ROBOT_RADIUS, _ODOM_COLOUR)
        lay.clear_panel(img)
        self._draw_legend(img, t, k)
        return img

    def _draw_legend(self, img: Image, t: float, k: int) -> None:
        rec = self.records
        E, S = draw.LegendEntry, draw.Swatch
        dist = float(self._driven[k])
        lines = [
            E(self.options.title or self.name, bold=True),
            E(f"t = {t:6.1f} s of {self.t_end:.1f} s"),
            E(f"scan {k + 1} of {len(rec.scans)}"),
            E(f"odometry {dist:.1f} m driven"),
        ]
        key = [
            E("odometry", _ODOM_COLOUR, S.ROBOT),
            E("map from odometry", draw.shade(_ODOM_COLOUR, 0.6), S.BOX),
            E("current scan", _SCAN_COLOUR, S.MARKER),
        ]
        if self.overlay.trajectory is not None:
            key.append(E(self.overlay.label or "SLAM trajectory", _SLAM_COLOUR, S.LINE))
        if self.overlay.grid is not None:
            key.append(E("given map", draw.FAINT_WALL, S.BOX))
        self._legend.draw(img, lines, key)


#: Percentile of the returned ranges up to which a beam without a return clears space.
CLEAR_PERCENTILE = 99.0


def clear_range(records: ScanRecords) -> float:
    """How far a beam without a return clears, metres: the :data:`CLEAR_PERCENTILE` of the
    returned ranges, at most the sensor's ``range_max``. (Real lasers report far
    ``range_max`` values -- 81.8 m in the Intel log -- that a no-return beam must not be
    taken to have seen through; the simulated LIDAR's 5.6 m is a true limit.)"""
    step = max(1, len(records.scans) // 500)
    sample = np.concatenate([s.ranges for s in records.scans[::step]])
    with np.errstate(invalid="ignore"):
        ok = sample[np.isfinite(sample) & (sample <= records.range_max)]
    if ok.size == 0:
        return float(records.range_max)
    return float(min(records.range_max, np.percentile(ok, CLEAR_PERCENTILE)))


def _records_bounds(records: ScanRecords, sensor: FloatArray) -> tuple[float, float, float, float]:
    """World box of the trajectory and the returns (no-return beams left out; the extreme
    0.2 % of returns dropped so that a few stray long ranges do not shrink the drawing)."""
    lo = sensor[:, :2].min(axis=0)
    hi = sensor[:, :2].max(axis=0)
    pts = []
    step = max(1, len(records.scans) // 2000)
    for k in range(0, len(records.scans), step):
        s = records.scans[k]
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(s.ranges) & (s.ranges <= records.range_max)
        x, y, th = sensor[k]
        a = th + s.angles[ok]
        pts.append(np.column_stack((x + s.ranges[ok] * np.cos(a), y + s.ranges[ok] * np.sin(a))))
    if pts:
        allp = np.concatenate(pts)
        if len(allp):
            lo = np.minimum(lo, np.percentile(allp, 0.2, axis=0))
            hi = np.maximum(hi, np.percentile(allp, 99.8, axis=0))
    pad = 0.5
    return (float(lo[0]) - pad, float(lo[1]) - pad, float(hi[0]) + pad, float(hi[1]) + pad)
