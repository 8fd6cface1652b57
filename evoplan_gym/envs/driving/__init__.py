"""Driving-v0: keyword driving through signalised intersections on highway-env.

- :mod:`~evoplan_gym.envs.driving.env`: :class:`DrivingEnv` (``evoplan/Driving-v0``), the env
  loop; the module docstring documents the observation, keywords, signals and scoring;
- :mod:`~evoplan_gym.envs.driving.config`: :class:`DrivingConfig` and its parts;
- :mod:`~evoplan_gym.envs.driving.vehicles`: :class:`Keyword`, the ego's latch and P-controller
  (:class:`EgoVehicle`) and the scriptable NPC (:class:`ScenarioVehicle`);
- :mod:`~evoplan_gym.envs.driving.signals`: the one definition of the signals
  (:data:`SIGNAL_UNITS`), for the env and its predictor;
  :mod:`~evoplan_gym.envs.driving.prediction`: the predictor's model;
- :mod:`~evoplan_gym.envs.driving.roads`, :mod:`~evoplan_gym.envs.driving.lights`,
  :mod:`~evoplan_gym.envs.driving.pedestrians` and :mod:`~evoplan_gym.envs.driving.routes`: the
  world; :mod:`~evoplan_gym.envs.driving.scoring`: CARLA leaderboard 2.0 scoring;
  :mod:`~evoplan_gym.envs.driving.viewer`: rendering.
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

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "DrivingEnv": f"{__name__}.env",
        "Keyword": f"{__name__}.vehicles",
        "EgoVehicle": f"{__name__}.vehicles",
        "ScenarioVehicle": f"{__name__}.vehicles",
        "DrivingConfig": f"{__name__}.config",
        "EgoConfig": f"{__name__}.config",
        "RewardConfig": f"{__name__}.config",
        "SIGNAL_NAMES": f"{__name__}.signals",
        "SIGNAL_UNITS": f"{__name__}.signals",
    },
)
