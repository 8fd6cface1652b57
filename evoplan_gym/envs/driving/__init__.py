"""Driving-v0: keyword driving through signalised intersections on highway-env.

- :mod:`~evoplan_gym.envs.driving.env`: :class:`DrivingEnv` (``evoplan/Driving-v0``); the module
  docstring documents the observation, keywords, signals and scoring;
- :mod:`~evoplan_gym.envs.driving.roads`, :mod:`~evoplan_gym.envs.driving.lights`,
  :mod:`~evoplan_gym.envs.driving.pedestrians` and :mod:`~evoplan_gym.envs.driving.routes`: the
  world; :mod:`~evoplan_gym.envs.driving.scoring`: CARLA leaderboard 2.0 scoring.
"""

from evoplan_gym._lazy import lazy_exports

__all__ = [
    "SIGNAL_NAMES",
    "SIGNAL_UNITS",
    "DrivingConfig",
    "DrivingEnv",
    "EgoConfig",
    "EgoVehicle",
    "Keyword",
    "RewardConfig",
    "ScenarioVehicle",
]

__getattr__, __dir__ = lazy_exports(__name__, dict.fromkeys(__all__, f"{__name__}.env"))
