"""Team runs in the bundled office for the simulator's tests: two robots of team ``blue``
exploring with SLAM, with a ``team_map`` section when one is given."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from collabslam.sim import scenario

# Two robots 2 m apart in the office's north-west room, facing each other: they see each
# other from the first scan (a rendezvous at the very start of the run).
MEET = [
    {"name": "a", "team": "blue", "start": [1.0, 13.0, 0.0]},
    {"name": "b", "team": "blue", "start": [3.0, 13.0, 3.14159]},
]


def office_team(team_map: dict[str, Any] | None, **changes: Any) -> scenario.Scenario:
    """The team scenario (robots MEET, 25 s, seed 5; ``changes`` override any key)."""
    data: dict[str, Any] = {
        "map": "office.yaml",
        "duration": 25.0,
        "seed": 5,
        "robots": MEET,
        "controller": {"type": "explore"},
        "slam": {"enabled": True},
        **changes,
    }
    if team_map is not None:
        data["team_map"] = team_map
    return scenario.parse(data, base=Path("maps"))
