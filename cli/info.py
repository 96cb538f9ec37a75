"""``collabslam info MAP.yaml``: size, resolution, origin, cell counts, known bbox."""

from __future__ import annotations

import typer

from collabslam.cli.options import JsonOpt, MapArg, console, emit_json, guarded


@guarded
def info(map_yaml: MapArg, as_json: JsonOpt = False) -> None:
    """Describe a map_server map: size, resolution, origin, free/occupied/unknown counts and
    the bounding box of known cells (read with ROS map_server's rules)."""
    from collabslam import grid
    from collabslam.io import mapio

    stats = grid.grid_stats(mapio.read(map_yaml))
    if as_json:
        emit_json({"map": str(map_yaml), **stats.to_json()})
        return
    from rich.table import Table

    total = stats.width * stats.height
    table = Table(title=str(map_yaml), show_header=False)
    table.add_row(
        "size",
        f"{stats.width} x {stats.height} cells "
        f"({stats.width * stats.resolution:.2f} x "
        f"{stats.height * stats.resolution:.2f} m)",
    )
    table.add_row("resolution", f"{stats.resolution:g} m/cell")
    o = stats.origin
    table.add_row("origin", f"x {o.x:g} m, y {o.y:g} m, yaw {o.theta:g} rad")
    for name, count in (
        ("free", stats.free),
        ("occupied", stats.occupied),
        ("unknown", stats.unknown),
    ):
        table.add_row(name, f"{count} ({100.0 * count / total:.1f}%)")
    if stats.known_cells is None or stats.known_world is None:
        table.add_row("known bbox", "none (every cell is unknown)")
    else:
        r0, c0, r1, c1 = stats.known_cells
        x0, y0, x1, y1 = stats.known_world
        table.add_row("known bbox", f"rows {r0}..{r1}, cols {c0}..{c1} (row 0 = lowest y)")
        table.add_row("known bbox (m)", f"x {x0:.3f}..{x1:.3f}, y {y0:.3f}..{y1:.3f}")
    console().print(table)


def register(app: typer.Typer) -> None:
    app.command("info")(info)
