"""Gymnasium environments of evoplan-gym, registered under the ``evoplan/`` namespace.

One subpackage per env; each env module loads only on ``gym.make`` (or a direct import):

- ``evoplan/CrowdNav-v0``: :class:`~evoplan_gym.envs.crowdnav.CrowdNavEnv`, crowd navigation
  among social-force humans in seeded indoor layouts (pymunk). ``envs/crowdnav/`` also holds the
  robot, crowd, sensing, layout and navgrid modules that later envs import.
- ``evoplan/Driving-v0``: :class:`~evoplan_gym.envs.driving.DrivingEnv`, keyword driving
  through signalised intersections (highway-env) with CARLA-leaderboard scoring.
- ``evoplan/Factory-v0``: :class:`~evoplan_gym.envs.factory.env.FactoryEnv`, pick-and-drop
  missions on a warehouse floor among workers, built from CrowdNav's modules.
- ``multi_crowdnav_v0`` (PettingZoo, not a Gymnasium id): N robots in a CrowdNav world,
  ``from evoplan_gym.envs import multi_crowdnav_v0; multi_crowdnav_v0.parallel_env()``; the
  package :mod:`evoplan_gym.envs.multi_crowdnav` (and PettingZoo) loads on that first access.

``import evoplan_gym`` registers the ids without importing gymnasium itself (so that the CLI and
``evoplan_gym.stl`` stay light): at once when gymnasium is already loaded, else right after
gymnasium's own import finishes.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
import types
from collections.abc import Sequence
from typing import Any

__all__ = ["ENV_IDS", "multi_crowdnav_v0", "register_envs", "register_when_gymnasium_loads"]

_ENTRY_POINTS = {
    "evoplan/CrowdNav-v0": "evoplan_gym.envs.crowdnav.env:CrowdNavEnv",
    "evoplan/Driving-v0": "evoplan_gym.envs.driving.env:DrivingEnv",
    "evoplan/Factory-v0": "evoplan_gym.envs.factory.env:FactoryEnv",
}
ENV_IDS: tuple[str, ...] = tuple(_ENTRY_POINTS)
#: PettingZoo-style names (``<env>_v<N>``) -> the env package, imported on first access.
_PETTINGZOO_ENVS = {"multi_crowdnav_v0": "evoplan_gym.envs.multi_crowdnav"}


def __getattr__(name: str) -> Any:
    """``multi_crowdnav_v0``: the env package, imported now (it needs the multiagent extra)."""
    module = _PETTINGZOO_ENVS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = importlib.import_module(module)
    globals()[name] = value
    return value


def register_envs() -> None:
    """Register every env id (idempotent, so re-importing is harmless). Imports gymnasium."""
    import gymnasium as gym

    for env_id, entry_point in _ENTRY_POINTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)


def register_when_gymnasium_loads() -> None:
    """Register now if gymnasium is imported, else as soon as it is."""
    if "gymnasium" in sys.modules:
        register_envs()
    elif not any(isinstance(finder, _GymnasiumHook) for finder in sys.meta_path):
        sys.meta_path.insert(0, _GymnasiumHook())


class _RegisteringLoader(importlib.abc.Loader):
    """gymnasium's own loader, followed by :func:`register_envs` once its module has run."""

    def __init__(self, loader: importlib.abc.Loader) -> None:
        self._loader = loader

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> types.ModuleType | None:
        return self._loader.create_module(spec)

    def exec_module(self, module: types.ModuleType) -> None:
        self._loader.exec_module(module)
        register_envs()

    def __getattr__(self, name: str) -> Any:  # resource readers and the like
        return getattr(self._loader, name)


class _GymnasiumHook(importlib.abc.MetaPathFinder):
    """Finds gymnasium's real spec (once) and wraps its loader."""

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: types.ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname != "gymnasium":
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(fullname)
        if spec is not None and spec.loader is not None:
            spec.loader = _RegisteringLoader(spec.loader)
        return spec
