"""Gymnasium environments of evoplan-gym, registered under the ``evoplan/`` namespace.

``import evoplan_gym`` registers them; the modules themselves load only on ``gym.make``.

- ``evoplan/CrowdNav-v0``: :class:`~evoplan_gym.envs.crowdnav.CrowdNavEnv`, crowd navigation
  among social-force humans in seeded indoor layouts (pymunk).
- ``evoplan/Driving-v0``: :class:`~evoplan_gym.envs.driving.DrivingEnv`, keyword driving
  through signalised intersections (highway-env) with CARLA-leaderboard scoring.
"""

from __future__ import annotations

import gymnasium as gym

__all__ = ["register_envs"]

_ENVS = {
    "evoplan/CrowdNav-v0": "evoplan_gym.envs.crowdnav:CrowdNavEnv",
    "evoplan/Driving-v0": "evoplan_gym.envs.driving:DrivingEnv",
}


def register_envs() -> None:
    """Register every env id (idempotent, so re-importing is harmless)."""
    for env_id, entry_point in _ENVS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)
