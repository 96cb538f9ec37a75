"""Generated bad inputs for every loader (map YAML + image, scenario, Stage world, log, hints,
bag path), shared by the hypothesis tests (tests/core/io/test_fuzz_loaders.py, which drive
the ``random.Random`` through ``st.randoms()`` so failures shrink) and bench/fuzz_loaders.py
(many thousand cases per loader, crash counts by signature).

Each case starts from a valid file and breaks it the way a user or a damaged disk would: a
value replaced by a nasty scalar (dates, 400- and 5000-digit integers, inf/nan, 1e300,
NUL bytes, ``~nosuchuser``), a key removed or added, a nested block repeated, bytes flipped,
the file cut short. ``LOADERS[name](path)`` reads the case the way the commands do; the
contract is that it returns or raises a :class:`~collabslam.errors.CollabslamError`.
"""

from __future__ import annotations

import json
import random
import struct
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

#: Scalars as raw YAML text (dates, huge integers, non-finite numbers, odd strings, ...).
YAML_NASTY = [
    "2001-13-45", "2001-02-30", "2001-02-03", "2001-02-03 04:05:06", "1" * 400, "9" * 5000,
    "-" + "7" * 400, ".inf", "-.inf", ".nan", "1e300", "-1e300", "1e-300", "1e400", "1.0e+400",
    "-5", "0", "-1", "1", "1e11", "100000000000", "0.0", "1e-9", "1e9", '"a\\0b.pgm"', '"\\0"',
    '"~nosuchuser/x.pgm"', '"/"', '"."', '""', "abc", "null", "true", "false", "[]", "{}",
    "[1, 2]", "[.nan, 0, 0]", "[1e300, 0, 0]", "[0, 0, 1e300]", '"nan"', '"inf"', "0x10",
    "1_000", "0o17", "!!binary aGVsbG8=", "!!python/name:os.system", "[[[[[]]]]]",
    "{a: {b: {c: 1}}}", '"os:system"', '"collabslam.errors:CollabslamError"', "5e-324",
    "2", "3", "360", "400", "-360", "0.5", "65536", "1e6", "[1, 2, 3, 4]",
]  # fmt: skip

#: Values as raw JSON text.
JSON_NASTY = [
    "1" * 400, "9" * 5000, "-" + "3" * 400, "NaN", "Infinity", "-Infinity", "1e400", "1e300",
    "-1e300", "1e-300", "-1", "0", "-4", "1e11", '"abc"', '"nan"', '"2001-13-45"', '""',
    "null", "true", "false", "[]", "{}", "[1, 2]", '[NaN, 0, 0]', "[1e300, 0, 0]",
    '{"x": 1}', '"\\u0000"', "0.5", "3", "2", "-5", "500", "100000000000",
    '[1, 2, 3]', '{"x": NaN, "y": 0, "theta": 0}',
]  # fmt: skip

_MARK = "@@FUZZ{}@@"


def _paths(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key path into a nested dict/list document."""
    out = [prefix] if prefix else []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _paths(v, (*prefix, i))
    return out


def _set(doc: Any, path: tuple[Any, ...], value: Any) -> None:
    for k in path[:-1]:
        doc = doc[k]
    doc[path[-1]] = value


def _delete(doc: Any, path: tuple[Any, ...]) -> None:
    for k in path[:-1]:
        doc = doc[k]
    del doc[path[-1]]


def mutate_doc(rng: random.Random, doc: Any, nasty: list[str], dump: Callable[[Any], str]) -> str:
    """``doc`` with 1-3 random edits, as text: values replaced by raw nasty snippets (put in
    after dumping, so dates and 5000-digit integers reach the parser as written), keys
    deleted or added."""
    doc = json.loads(json.dumps(doc))
    snippets: dict[str, str] = {}
    for _ in range(rng.randint(1, 3)):
        paths = _paths(doc)
        if not paths:
            break
        path = rng.choice(paths)
        action = rng.random()
        try:
            if action < 0.75:
                mark = _MARK.format(len(snippets))
                snippets[mark] = rng.choice(nasty)
                _set(doc, path, mark)
            elif action < 0.88 and isinstance(path[-1], str):
                _delete(doc, path)
            else:
                target: Any = doc
                for k in path[:-1]:
                    target = target[k]
                if isinstance(target, dict):
                    target[rng.choice(["extra", "seed", "beams", "image", "x"])] = 1
        except (KeyError, IndexError, TypeError):
            continue
    text = dump(doc)
    for mark, raw in snippets.items():
        text = text.replace(f"'{mark}'", raw).replace(f'"{mark}"', raw).replace(mark, raw)
    return text


def mutate_bytes(rng: random.Random, data: bytes) -> bytes:
    """Flip, drop or insert a few bytes, or cut the data short."""
    buf = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        if not buf:
            break
        k = rng.randrange(len(buf))
        action = rng.random()
        if action < 0.4:
            buf[k] = rng.randrange(256)
        elif action < 0.6:
            del buf[k]
        elif action < 0.8:
            buf.insert(k, rng.choice(b"\x00\xff9 \n-.e#"))
        else:
            del buf[k:]
    return bytes(buf)


def _yaml_dump(doc: Any) -> str:
    import yaml

    return yaml.safe_dump(doc, default_flow_style=None, sort_keys=False)


def _json_dump(doc: Any) -> str:
    return json.dumps(doc)


# --------------------------------------------------------------------------------------
# images
# --------------------------------------------------------------------------------------
def _png_chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def png_claiming(width: int, height: int) -> bytes:
    """A PNG whose header claims ``width x height`` grey pixels (with one tiny IDAT)."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    idat = zlib.compress(b"\x00" * 16)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _png_chunk(b"IHDR", ihdr)
        + _png_chunk(b"IDAT", idat)
        + _png_chunk(b"IEND", b"")
    )


def _image_bytes(rng: random.Random) -> tuple[str, bytes]:
    w, h = rng.randint(1, 6), rng.randint(1, 6)
    pick = rng.random()
    if pick < 0.35:
        pix = bytes(rng.choice([0, 205, 254, 255, 100]) for _ in range(w * h))
        data = f"P5\n{w} {h}\n255\n".encode() + pix
        return "m.pgm", mutate_bytes(rng, data) if rng.random() < 0.5 else data
    if pick < 0.6:
        values = [rng.choice(["0", "205", "254", str(2**63), str(2**64 + 5), "-3", "1" * 400])
                  for _ in range(w * h)]  # fmt: skip
        maxval = rng.choice(["255", "65535", "0", "70000", "1" * 30])
        data = f"P2\n{w} {h}\n{maxval}\n{' '.join(values)}\n".encode()
        return "m.pgm", data
    if pick < 0.8:
        size = rng.choice([(100000, 100000), (1, 1), (0, 5), (2**31 - 1, 1), (40000, 40000)])
        return "m.png", png_claiming(*size)
    import cv2

    ok, enc = cv2.imencode(".png", np.full((h, w), 254, np.uint8))
    assert ok
    return "m.png", mutate_bytes(rng, enc.tobytes())


# --------------------------------------------------------------------------------------
# cases
# --------------------------------------------------------------------------------------
def map_case(rng: random.Random, folder: Path) -> Path:
    """A map YAML with its image (either or both broken)."""
    name, image = _image_bytes(rng)
    (folder / name).write_bytes(image)
    doc = {
        "image": name,
        "mode": "trinary",
        "resolution": 0.05,
        "origin": [-1.0, -2.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    text = mutate_doc(rng, doc, YAML_NASTY, _yaml_dump) if rng.random() < 0.8 else _yaml_dump(doc)
    if rng.random() < 0.1:
        text = mutate_bytes(rng, text.encode()).decode("utf-8", "replace")
    path = folder / "m.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def _tiny_map(folder: Path) -> None:
    pix = np.full((20, 20), 254, np.uint8)
    pix[0, :] = pix[-1, :] = pix[:, 0] = pix[:, -1] = 0
    (folder / "tiny.pgm").write_bytes(b"P5\n20 20\n255\n" + pix.tobytes())
    (folder / "tiny.yaml").write_text(
        "image: tiny.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\n", encoding="utf-8"
    )


def scenario_case(rng: random.Random, folder: Path) -> Path:
    _tiny_map(folder)
    doc = {
        "map": "tiny.yaml",
        "duration": 1.0,
        "dt": 0.1,
        "physics_substeps": 2,
        "seed": 3,
        "robots": [{"name": "a", "team": "blue", "start": [1.0, 1.0, 0.0], "size": 0.3}],
        "lidar": {"beams": 30, "fov_deg": 180.0, "max_range": 3.0, "rate_hz": 10.0},
        "odometry": {"translation_std": 0.02, "scale_error": 0.01},
        "detection": {"range_std": 0.02},
        "controller": {"type": "wander", "params": {"speed": 0.3}},
        "slam": {"enabled": False, "every": 0.0},
        "scans_every": 1,
    }
    path = folder / "s.yaml"
    path.write_text(mutate_doc(rng, doc, YAML_NASTY, _yaml_dump), encoding="utf-8")
    return path


_WORLD = """\
# a Stage world
interval_sim {interval}
define floorplan model ( color "gray30" )
define pioneer position ( size [0.45 0.45 0.25] odom_error [0.01 0.01 0.0 0.01]
  ranger ( pose [ 0.1 0 0 0 ] sensor ( range [ {rmin} {rmax} ] fov {fov} samples {samples} ) ) )
floorplan ( name "cave" bitmap "{bitmap}" size [{sx} {sy} 0.5] pose [ 0 0 0 0 ] )
pioneer ( name "r0" pose [ {x} {y} 0 {yaw} ] )
{extra}
"""


def world_case(rng: random.Random, folder: Path) -> Path:
    import cv2

    ok, enc = cv2.imencode(".png", np.full((20, 20), 254, np.uint8))
    assert ok
    (folder / "cave.png").write_bytes(enc.tobytes())
    nums = ["inf", "nan", "1e400", "-1", "0", "1e11", "1" * 400, "abc", '"x"', "[1 2]", "1e300"]

    def num(ok_value: str) -> str:
        return rng.choice(nums) if rng.random() < 0.2 else ok_value

    extra = ""
    pick = rng.random()
    if pick < 0.1:
        depth = rng.choice([50, 500, 5000])
        extra = "m ( " * depth + ")" * depth
    elif pick < 0.2:
        (folder / "inc.inc").write_bytes(rng.choice([b"\xff\xfe bad", b"interval_sim 100\n"]))
        extra = 'include "inc.inc"'
    elif pick < 0.25:
        extra = 'include "missing.inc"'
    elif pick < 0.3:
        extra = 'include "{}"'.format(rng.choice(["\\0", "/", ".", "~nosuchuser/x"]))
    text = _WORLD.format(
        interval=num("100"), rmin=num("0"), rmax=num("5"), fov=num("180"),
        samples=num("90"), bitmap=rng.choice(["cave.png"] * 8 + ["a\0b.png", "~nosuchuser/x"]),
        sx=num("2"), sy=num("2"), x=num("0"), y=num("0"), yaw=num("0"), extra=extra,
    )  # fmt: skip
    if rng.random() < 0.15:
        text = mutate_bytes(rng, text.encode()).decode("utf-8", "replace")
    path = folder / "w.world"
    path.write_text(text, encoding="utf-8")
    return path


def _log_header() -> dict[str, Any]:
    return {
        "type": "header", "t": 0.0, "format": "collabslam-log", "version": 1,
        "scenario": {"detection": {"range_std": 0.02, "bearing_std": 0.01}},
        "map": {"path": "m.yaml", "resolution": 0.05, "origin": [0.0, 0.0, 0.0],
                "width": 100, "height": 100, "unknown_is_free": False},
        "robots": [
            {"name": "a", "team": "0", "radius": 0.2, "detector": True, "start": [1, 1, 0]},
            {"name": "b", "team": "1", "radius": 0.2, "detector": True, "start": [3, 1, 3.1]},
        ],
        "lidar": {"beams": 4, "fov_deg": 360.0, "max_range": 5.0, "rate_hz": 10.0,
                  "range_std": 0.01, "mount_x": 0.0, "angle_min": -3.14159,
                  "angle_increment": 1.5708},
        "dt": 0.1, "seed": 0,
    }  # fmt: skip


def _log_tick(t: float, step: int) -> list[dict[str, Any]]:
    robots = {
        n: {"true": [x + 0.1 * t, 1.0, th], "odom": [0.1 * t, 0, 0], "slam": None,
            "cmd": [0.1, 0.0], "contact": False}
        for n, x, th in (("a", 1.0, 0.0), ("b", 3.0, 3.1))
    }  # fmt: skip
    out: list[dict[str, Any]] = [{"type": "tick", "t": t, "step": step, "robots": robots}]
    for n in ("a", "b"):
        out.append({"type": "scan", "t": t, "robot": n, "ranges_mm": [1800, None, 900, 2000]})
    return out


def _write_case(rng: random.Random, data: bytes, path: Path) -> Path:
    """Write a case's bytes, now and then with bytes mutated as well (15 %)."""
    if rng.random() < 0.15:
        data = mutate_bytes(rng, data)
    path.write_bytes(data)
    return path


def log_case(rng: random.Random, folder: Path) -> Path:
    records = [_log_header()]
    for step in range(3):
        records += _log_tick(round(0.1 * step, 6), step)
    if rng.random() < 0.7:
        records.append(
            {"type": "summary", "t": 0.2, "ticks": 2, "interrupted": False, "detections": 0}
        )
    k = rng.randrange(len(records)) if rng.random() < 0.5 else 0
    lines = [json.dumps(r) for r in records]
    lines[k] = mutate_doc(rng, records[k], JSON_NASTY, _json_dump)
    data = ("\n".join(lines) + "\n").encode()
    return _write_case(rng, data, folder / "log.jsonl")


def hints_case(rng: random.Random, folder: Path) -> Path:
    det = {
        "t": 1.0, "detector": "a", "target": "b", "range": 2.0, "bearing": 0.3,
        "detector_pose": {"x": 1.0, "y": 2.0, "theta": 0.5},
        "target_pose": {"x": 0.0, "y": 0.0, "theta": 0.0},
    }  # fmt: skip
    doc = {"format": "collabslam-hints", "version": 1, "detections": [det, dict(det, t=2.0)]}
    data = mutate_doc(rng, doc, JSON_NASTY, _json_dump).encode()
    return _write_case(rng, data, folder / "hints.json")


def bag_case(rng: random.Random, folder: Path) -> Path:
    """A bag path that is not a bag: missing, a plain folder, garbage, a broken metadata."""
    pick = rng.random()
    if pick < 0.15:
        return folder / "missing.bag"
    if pick < 0.3:
        (folder / "plain").mkdir(exist_ok=True)
        (folder / "plain" / "x.txt").write_text("x", encoding="utf-8")
        return folder / "plain"
    if pick < 0.5:
        path = folder / "g.bag"
        head = rng.choice([b"", b"#ROSBAG V2.0\n", b"#ROSBAG V1.2\n", b"\x00" * 8])
        path.write_bytes(head + bytes(rng.randrange(256) for _ in range(rng.randint(0, 300))))
        return path
    if pick < 0.6:
        return Path(rng.choice(["a\0b.bag", "~nosuchuser/x.bag", "", "."]))
    bag = folder / "ros2"
    bag.mkdir(exist_ok=True)
    meta = {
        "rosbag2_bagfile_information": {
            "version": 5, "storage_identifier": "sqlite3", "relative_file_paths": ["ros2_0.db3"],
            "duration": {"nanoseconds": 1}, "starting_time": {"nanoseconds_since_epoch": 0},
            "message_count": 1, "topics_with_message_count": [], "compression_format": "",
            "compression_mode": "",
        }
    }  # fmt: skip
    (bag / "metadata.yaml").write_text(
        mutate_doc(rng, meta, YAML_NASTY, _yaml_dump), encoding="utf-8"
    )
    if rng.random() < 0.5:
        (bag / "ros2_0.db3").write_bytes(bytes(rng.randrange(256) for _ in range(64)))
    return bag


# --------------------------------------------------------------------------------------
# loaders: what the commands do with such a file
# --------------------------------------------------------------------------------------
def load_map(path: Path) -> None:
    from collabslam import grid
    from collabslam.io import mapio

    g = mapio.read(path)
    grid.grid_stats(g)
    g.cell_to_world(np.array([[0, 0], [g.height - 1, g.width - 1]]))


def load_scenario(path: Path) -> None:
    from collabslam.io import log as runlog
    from collabslam.sim import plugins, scenario

    s = scenario.load(path)
    runlog.dumps({"type": "header", "t": 0.0, "scenario": s.to_json()})
    plugins.controller_factory(s.controller, source=s.source)
    s.lidar.angles()


def load_world(path: Path) -> None:
    from collabslam.io import log as runlog
    from collabslam.sim import stage
    from collabslam.sim.world import load_map as world_map

    s = stage.load(path)
    runlog.dumps({"type": "header", "t": 0.0, "scenario": s.to_json()})
    s.lidar.angles()
    world_map(s)


def load_log(path: Path) -> None:
    from collabslam.io import log as runlog
    from collabslam.sim import detect

    for _ in runlog.read_records(path):
        pass
    detect.detect_log(path, rng=np.random.default_rng(0))


def load_hints(path: Path) -> None:
    from collabslam.io import hints

    hints.read_hints(path)


def load_bag(path: Path) -> None:
    from collabslam.io import bag

    bag.read_scans(path)


#: name -> (make a case in a folder, load it)
LOADERS: dict[str, tuple[Callable[[random.Random, Path], Path], Callable[[Path], None]]] = {
    "map": (map_case, load_map),
    "scenario": (scenario_case, load_scenario),
    "world": (world_case, load_world),
    "log": (log_case, load_log),
    "hints": (hints_case, load_hints),
    "bag": (bag_case, load_bag),
}
