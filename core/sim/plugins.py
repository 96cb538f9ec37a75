"""The simulator's plug-ins: which controller and which SLAM a scenario's ``type`` names.

Built-in parts are registered here by direct reference, keyed by a str Enum
(:class:`ControllerType`, :class:`SlamType`): ``controller.type: explore`` is Algorithm 3
(:func:`collabslam.nav.exploration.from_context`), ``wander`` the reactive driver
(:func:`collabslam.nav.wander.from_context`); battle mode's ``tactics``
(:func:`collabslam.nav.tactics.from_context`) and ``wander_shoot``
(:func:`collabslam.nav.wander.shoot_from_context`); ``slam.type: default`` is the per-robot
mapper (:class:`collabslam.slam.mapper.Slam`). A factory takes the context of
:mod:`collabslam.robot` and returns an object with the protocol there.

Code outside the repository plugs in by import path, ``type: "package.module:factory"``;
:func:`import_plugin` is the one place that imports such a path. (Callers in Python pass
factories directly instead: :class:`collabslam.sim.loop.SimHooks`.)

>>> controller_factory(PluginConfig("explore")).__module__
'collabslam.nav.exploration'
"""

from __future__ import annotations

import enum
import importlib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar, cast

from collabslam.errors import ScenarioError
from collabslam.geometry import Pose2D
from collabslam.io.config import read_config
from collabslam.nav import exploration, tactics, wander
from collabslam.robot import ControllerFactory, SlamContext, SlamFactory, SlamLike
from collabslam.sim.scenario import PluginConfig
from collabslam.slam.mapper import Slam, SlamConfig

E = TypeVar("E", bound=enum.Enum)


class ControllerType(str, enum.Enum):
    """The built-in controllers (``controller.type``)."""

    WANDER = "wander"
    EXPLORE = "explore"
    TACTICS = "tactics"  # battle mode: team tactics
    WANDER_SHOOT = "wander_shoot"  # battle mode: the baseline


class SlamType(str, enum.Enum):
    """The built-in SLAM back ends (``slam.type``)."""

    DEFAULT = "default"


def default_slam(ctx: SlamContext) -> SlamLike:
    """``slam.type: default``: :class:`~collabslam.slam.mapper.Slam` with the scenario's
    ``slam.params`` read into :class:`~collabslam.slam.mapper.SlamConfig`; the laser sits
    ``lidar.mount_x`` ahead of the base unless ``laser_pose`` says otherwise."""
    base = SlamConfig(laser_pose=Pose2D(ctx.lidar.mount_x, 0.0, 0.0))
    config = read_config(SlamConfig, ctx.params, where="slam.params", source=ctx.source, base=base)
    return Slam(config)


#: Controllers by name.
CONTROLLERS: Mapping[ControllerType, ControllerFactory] = {
    ControllerType.WANDER: wander.from_context,
    ControllerType.EXPLORE: exploration.from_context,
    ControllerType.TACTICS: tactics.from_context,
    ControllerType.WANDER_SHOOT: wander.shoot_from_context,
}

#: SLAM back ends by name.
SLAM_BACKENDS: Mapping[SlamType, SlamFactory] = {SlamType.DEFAULT: default_slam}


def import_plugin(target: str, *, kind: str, source: Path | None = None) -> Callable[..., Any]:
    """The callable that ``"package.module:attribute"`` names (a plug-in from outside the
    repository). This is the only place a scenario makes the simulator import code.

    Raises
    ------
    ScenarioError
        ``<kind>.type: cannot import ...`` when the module or attribute is missing or the
        attribute is not callable.
    """
    module_name, _, attr = target.partition(":")
    try:
        found = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError, ValueError) as exc:
        raise ScenarioError(f"{kind}.type: cannot import {target!r} ({exc})", path=source) from None
    if not callable(found):
        raise ScenarioError(f"{kind}.type: {target!r} is not callable", path=source)
    return cast(Callable[..., Any], found)


def _factory(
    kind: str,
    config: PluginConfig,
    names: type[E],
    registry: Mapping[E, Any],
    source: Path | None,
) -> Any:
    try:
        return registry[names(config.type)]
    except ValueError:
        pass
    if ":" in config.type:
        return import_plugin(config.type, kind=kind, source=source)
    known = ", ".join(sorted(str(n.value) for n in names))
    raise ScenarioError(
        f"{kind}.type: unknown {kind} {config.type!r}; known: {known} or 'module:factory'",
        path=source,
    )


def controller_factory(config: PluginConfig, *, source: Path | None = None) -> ControllerFactory:
    """The factory that a scenario's ``controller`` section names."""
    return cast(
        ControllerFactory, _factory("controller", config, ControllerType, CONTROLLERS, source)
    )


def slam_factory(config: PluginConfig, *, source: Path | None = None) -> SlamFactory:
    """The factory that a scenario's ``slam`` section names."""
    return cast(SlamFactory, _factory("slam", config, SlamType, SLAM_BACKENDS, source))
