"""The simulator's plug-ins: which controller and which SLAM a scenario's ``type`` names.

Built-in parts are registered here by direct reference, keyed by a str Enum
(:class:`ControllerType`, :class:`SlamType`): ``controller.type: explore`` is Algorithm 3
(:func:`collabslam.nav.exploration.from_context`), ``wander`` the reactive driver
(:func:`collabslam.nav.wander.from_context`); battle mode's ``tactics``
(:func:`collabslam.nav.tactics.from_context`) and ``wander_shoot``
(:func:`collabslam.nav.wander.shoot_from_context`); ``slam.type: default`` is the per-robot
mapper (:class:`collabslam.slam.mapper.Slam`). A factory takes the context of
:mod:`collabslam.robot` and returns an object with the protocol there.

Code outside the repository plugs in two ways. An installed package registers its factory
as an entry point (group ``collabslam.controllers`` or ``collabslam.slam``, name = the
``type`` a scenario writes); installing a package is the user's decision, so these run like
built-ins. A scenario may also name an import path, ``type: "package.module:factory"``, but
a scenario file is data that people share, and importing and calling whatever it names
would let a file run ``os:system``: import paths are refused
(:class:`~collabslam.errors.ImportNotAllowedError`) unless the caller opts in
(``allow_imports=True``; ``simulate --allow-imports``). :func:`import_plugin` is the one
place that imports such a path. Whatever a plug-in factory returns must have the protocol's
methods (``command`` for a controller; ``update`` and ``grid`` for SLAM), checked when the
robot is built. (Callers in Python pass factories directly instead:
:class:`collabslam.sim.loop.SimHooks`.)

>>> controller_factory(PluginConfig("explore")).__module__
'collabslam.nav.exploration'
"""

from __future__ import annotations

import enum
import importlib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar, cast

from collabslam.errors import ImportNotAllowedError, ScenarioError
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
    except Exception as exc:  # noqa: BLE001 - importing runs the module, which may raise anything
        raise ScenarioError(
            f"{kind}.type: cannot import {target!r} ({type(exc).__name__}: {exc})", path=source
        ) from None
    if not callable(found):
        raise ScenarioError(f"{kind}.type: {target!r} is not callable", path=source)
    return cast(Callable[..., Any], found)


#: Entry-point groups of installed plug-ins, by kind.
ENTRY_POINT_GROUPS = {"controller": "collabslam.controllers", "slam": "collabslam.slam"}
#: The methods a plug-in's object must have, by kind (the protocols of collabslam.robot).
PROTOCOL_METHODS = {"controller": ("command",), "slam": ("update", "grid")}


def installed_plugin(kind: str, name: str) -> Callable[..., Any] | None:
    """The factory an installed package registers as entry point ``name`` of
    :data:`ENTRY_POINT_GROUPS` [kind], or None."""
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUPS[kind]):
        if ep.name == name:
            try:
                found = ep.load()
            except Exception as exc:  # noqa: BLE001 - a broken installed package
                raise ScenarioError(
                    f"{kind}.type: installed plug-in {name!r} ({ep.value}) cannot be loaded "
                    f"({type(exc).__name__}: {exc})"
                ) from None
            if not callable(found):
                raise ScenarioError(f"{kind}.type: installed plug-in {name!r} is not callable")
            return cast(Callable[..., Any], found)
    return None


def checked(factory: Callable[..., Any], *, kind: str, name: str, source: Path | None) -> Any:
    """``factory`` wrapped so that what it returns is checked for the protocol's methods."""
    methods = PROTOCOL_METHODS[kind]

    def make(ctx: Any) -> Any:
        obj = factory(ctx)
        missing = [m for m in methods if not callable(getattr(obj, m, None))]
        if missing:
            wanted = ", ".join(f"{m}()" for m in methods)
            raise ScenarioError(
                f"{kind}.type: {name!r} made a {type(obj).__name__}, which has no "
                f"{', '.join(missing)} (a {kind} needs {wanted})",
                path=source,
            )
        return obj

    return make


def _factory(
    kind: str,
    config: PluginConfig,
    names: type[E],
    registry: Mapping[E, Any],
    source: Path | None,
    allow_imports: bool,
) -> Any:
    try:
        return registry[names(config.type)]
    except ValueError:
        pass
    installed = installed_plugin(kind, config.type)
    if installed is not None:
        return checked(installed, kind=kind, name=config.type, source=source)
    if ":" in config.type:
        if not allow_imports:
            raise ImportNotAllowedError(
                f"{kind}.type: {config.type!r} is an import path; a scenario runs only "
                "built-in and installed plug-ins unless import paths are allowed",
                path=source,
            )
        found = import_plugin(config.type, kind=kind, source=source)
        return checked(found, kind=kind, name=config.type, source=source)
    known = ", ".join(sorted(str(n.value) for n in names))
    raise ScenarioError(
        f"{kind}.type: unknown {kind} {config.type!r}; known: {known}, an installed plug-in "
        "or (allowed explicitly) 'module:factory'",
        path=source,
    )


def controller_factory(
    config: PluginConfig, *, source: Path | None = None, allow_imports: bool = False
) -> ControllerFactory:
    """The factory that a scenario's ``controller`` section names (module docstring)."""
    return cast(
        ControllerFactory,
        _factory("controller", config, ControllerType, CONTROLLERS, source, allow_imports),
    )


def slam_factory(
    config: PluginConfig, *, source: Path | None = None, allow_imports: bool = False
) -> SlamFactory:
    """The factory that a scenario's ``slam`` section names (module docstring)."""
    return cast(
        SlamFactory, _factory("slam", config, SlamType, SLAM_BACKENDS, source, allow_imports)
    )
