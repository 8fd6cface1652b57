"""Privileged reference policies for CrowdNav-v0: a careful expert and a forward-greedy walker.

Both read the env's privileged state (the geodesic distance field to the goal, the humans) instead
of the observation, so they bound what a learned policy can do: the expert shows the episodes are
solvable with distance kept, the forward-greedy policy (the geodesic path, humans ignored) shows
they actually test safety. Call them with the observation for the usual policy signature.

Example::

    env = gym.make("evoplan/CrowdNav-v0")
    expert = CrowdNavExpert(env)
    obs, info = env.reset(seed=0)
    obs, *_ = env.step(expert(obs))
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from ..envs.crowdnav import CrowdNavEnv
from ..envs.robot import Action

__all__ = ["CrowdNavExpert", "ForwardGreedyPolicy"]

_ALIGNED = math.radians(20.0)  # heading error under which walking on beats turning


def _unwrapped(env: gym.Env[Any, Any]) -> CrowdNavEnv:
    base = env.unwrapped
    if not isinstance(base, CrowdNavEnv):
        raise TypeError(f"needs a CrowdNav-v0 env, got {type(base).__name__}")
    return base


def _heading_error(env: CrowdNavEnv) -> float:
    """Signed angle from the robot's heading to the geodesic path's direction, rad."""
    direction = env.distance_field.direction_at(env.robot_position())
    if not direction.any():
        direction = env.goal - env.robot_position()
    error = math.atan2(direction[1], direction[0]) - float(env.state.yaw[0])
    return (error + math.pi) % (2 * math.pi) - math.pi


class ForwardGreedyPolicy:
    """Heads for the goal along the geodesic path, turning in place when off it; ignores humans."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        self.env = _unwrapped(env)

    def __call__(self, observation: Any = None) -> int:
        error = _heading_error(self.env)
        if abs(error) <= _ALIGNED:
            return int(Action.FORWARD)
        return int(Action.LEFT if error > 0 else Action.RIGHT)


class CrowdNavExpert:
    """Model-predictive expert: scores candidate action sequences with the env's own predictor.

    Each step it rolls out a fixed menu of sequences (hold, walk, turn-then-walk either way, stop)
    for `horizon` steps under constant-velocity humans, and picks the first action of the best by
    geodesic progress minus penalties for coming within `keep_distance` of a human or touching a
    wall. It knows where everyone is, so its success rate is a ceiling, not a baseline.

    :param horizon: look-ahead in steps (0.25 s each).
    :param keep_distance: clearance to humans (m, surface to surface) the expert keeps.
    """

    def __init__(
        self, env: gym.Env[Any, Any], *, horizon: int = 8, keep_distance: float = 0.6
    ) -> None:
        self.env = _unwrapped(env)
        self.horizon = horizon
        self.keep_distance = keep_distance
        k = horizon
        menu = [[Action.STOP] * k, [Action.FORWARD] * k]
        for turn in (Action.LEFT, Action.RIGHT):
            for j in (1, 2, 3, 4, 6, 8, 12):
                turns = min(j, k)
                menu.append([turn] * turns + [Action.FORWARD] * (k - turns))
        self.menu = np.array(menu, dtype=np.int64)

    def __call__(self, observation: Any = None) -> int:
        env = self.env
        signals = env.predict_signals(self.menu)
        roll = env.predict_robot(self.menu)
        end = np.stack([roll["x"][:, -1], roll["y"][:, -1]], axis=1)
        remaining = env.distance_field.distance_at(end)
        remaining = np.where(np.isfinite(remaining), remaining, 1e3)
        now = float(env.distance_field.distance_at(env.robot_position()))
        progress = (now if math.isfinite(now) else 1e3) - remaining
        ped = signals["ped_clearance"].min(axis=1)
        wall = np.minimum(signals["min_clearance"], signals["front_obstacle_clearance"]).min(axis=1)
        crowd_penalty = 20.0 * np.maximum(0.0, self.keep_distance - ped)
        crowd_penalty += np.where(ped <= 0.05, 100.0, 0.0)
        wall_penalty = 5.0 * np.maximum(0.0, 0.05 - wall)
        score = progress - crowd_penalty - wall_penalty
        # Turning on the spot is neutral; walking straight into the path's direction wins ties.
        best = int(np.argmax(score))
        if best == 1 and abs(_heading_error(env)) > 2 * _ALIGNED:
            return int(Action.LEFT if _heading_error(env) > 0 else Action.RIGHT)
        return int(self.menu[best, 0])
