"""Draw the second battle map: maps/battle_rooms.yaml + maps/battle_rooms.pgm.

A floor plan of the project's generator (``collabslam.sim.worldgen``, kind ``rooms``,
seed 7, 20 x 20 m at 0.05 m/cell): rooms off corridors, a layout nobody tuned the battle
tactics on (they were tuned on maps/office.yaml). Run from the repository root:
python maps/make_battle_map.py
"""

from __future__ import annotations

from pathlib import Path

from collabslam.io import mapio
from collabslam.sim import worldgen

KIND, SEED, SIZE_M, RES = "rooms", 7, 20.0, 0.05


def main() -> None:
    grid = worldgen.generate(KIND, seed=SEED, size_m=SIZE_M, resolution=RES)
    mapio.write(Path(__file__).resolve().parent / "battle_rooms.yaml", grid)


if __name__ == "__main__":
    main()
