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
from ..envs.robot import Action, RobotState, rollout

__all__ = ["CrowdNavExpert", "ForwardGreedyPolicy"]

_ALIGNED = math.radians(20.0)  # heading error under which walking on beats turning


def _unwrapped(env: gym.Env[Any, Any]) -> CrowdNavEnv:
    base = env.unwrapped
    if not isinstance(base, CrowdNavEnv):
        raise TypeError(f"needs a CrowdNav-v0 env, got {type(base).__name__}")
    return base


def _heading_error(env: CrowdNavEnv) -> float:
    """Signed angle from the robot's heading to the geodesic path's direction, rad."""
    direction = _path_direction(env, env.robot_position()[None])[0]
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
    """Model-predictive expert: plans over closed-loop candidate manoeuvres with the env's model.

    Each step it simulates a few manoeuvres for `horizon` steps with the robot's kinematics —
    follow the geodesic path, wait then follow it, head off at a fixed angle to it (to step
    aside or go round someone), stand still — turns them into action sequences, and scores those
    with the env's own predictor (constant-velocity humans). A manoeuvre is safe when its
    predicted clearance to every human stays above `keep_distance` (relaxed with look-ahead
    time, as the prediction grows uncertain) and it keeps off the walls; the expert takes the
    safe one with the most geodesic progress, or, when none is safe, the one that keeps the most
    distance. It knows where everyone is, so its success rate is a ceiling, not a baseline.

    :param horizon: look-ahead in steps (0.25 s each).
    :param keep_distance: clearance to humans (m, surface to surface) kept over the next step.
    """

    def __init__(
        self, env: gym.Env[Any, Any], *, horizon: int = 10, keep_distance: float = 0.35
    ) -> None:
        self.env = _unwrapped(env)
        self.horizon = horizon
        self.keep_distance = keep_distance
        # Manoeuvres: (steps to wait, heading offset from the path in degrees or None = follow it)
        self.manoeuvres: list[tuple[int, float | None]] = [(0, None), (2, None), (4, None)]
        self.manoeuvres += [(0, float(a)) for a in (-90, -60, -30, 30, 60, 90, 180)]
        self.manoeuvres.append((horizon, None))  # stand still throughout

    def _sequences(self) -> np.ndarray:
        """Closed-loop simulation of every manoeuvre: the actions each would take, (N, K)."""
        env = self.env
        n, k = len(self.manoeuvres), self.horizon
        waits = np.array([w for w, _ in self.manoeuvres])
        follow = np.array([a is None for _, a in self.manoeuvres])
        offsets = np.radians([0.0 if a is None else a for _, a in self.manoeuvres])
        path_yaw = float(np.arctan2(*_path_direction(env, env.robot_position()[None])[0, ::-1]))
        state = env.state
        x, y, yaw = (np.repeat(getattr(state, f), n) for f in ("x", "y", "yaw"))
        speed, yaw_rate, accel = (np.repeat(getattr(state, f), n) for f in ("speed", "yaw_rate", "accel"))
        actions = np.zeros((n, k), dtype=np.int64)
        for step in range(k):
            direction = _path_direction(env, np.stack([x, y], axis=1))
            target = np.where(follow, np.arctan2(direction[:, 1], direction[:, 0]), path_yaw + offsets)
            error = (target - yaw + np.pi) % (2 * np.pi) - np.pi
            act = np.where(
                np.abs(error) <= _ALIGNED, Action.FORWARD, np.where(error > 0, Action.LEFT, Action.RIGHT)
            )
            act = np.where(step < waits, Action.STOP, act)
            actions[:, step] = act
            end = rollout(
                env.limits, RobotState(x, y, yaw, speed, yaw_rate, accel), act[:, None]
            )
            x, y, yaw = end["x"][:, 0], end["y"][:, 0], end["yaw"][:, 0]
            speed, yaw_rate, accel = end["speed"][:, 0], end["yaw_rate"][:, 0], end["accel"][:, 0]
        return actions

    def __call__(self, observation: Any = None) -> int:
        env = self.env
        sequences = self._sequences()
        signals = env.predict_signals(sequences)
        roll = env.predict_robot(sequences)
        robot = np.stack([roll["x"], roll["y"]], axis=-1)  # (N, K, 2)
        remaining = env.distance_field.distance_at(robot[:, -1])
        remaining = np.where(np.isfinite(remaining), remaining, 1e3)
        # Per-human clearance under constant velocity, (N, K, H).
        pos, vel = env.human_states()
        times = np.arange(1, self.horizon + 1) * env.limits.step_s
        future = pos[None] + times[:, None, None] * vel[None]  # (K, H, 2)
        gap = robot[:, :, None, :] - future[None]
        clearance = np.hypot(gap[..., 0], gap[..., 1]) - env.humans_radius - env.limits.radius
        # Standing people can be passed close by; walkers get the full berth. Later predictions
        # are less certain, so the berth shrinks with look-ahead time.
        moving = np.clip(np.hypot(vel[:, 0], vel[:, 1]) / 0.5, 0.0, 1.0)
        berth = 0.08 + (self.keep_distance - 0.08) * moving  # (H,)
        slack = 0.04 * np.arange(self.horizon)[None, :, None]
        margin = (clearance + slack - berth).min(axis=(1, 2), initial=np.inf)
        walls = signals["front_obstacle_clearance"].min(axis=1)
        safe = (margin >= 0) & (walls > -0.02)
        if safe.any():
            best = int(np.argmin(np.where(safe, remaining, np.inf)))
        else:
            best = int(np.argmax(np.minimum(margin, 1.0) + np.minimum(walls, 0.0)))
        return int(sequences[best, 0])


def _path_direction(env: CrowdNavEnv, points: np.ndarray) -> np.ndarray:
    """Geodesic path direction at points (N, 2); straight at the goal where the field has none."""
    direction = env.distance_field.direction_at(points)
    to_goal = env.goal - points
    missing = ~direction.any(axis=1)
    direction[missing] = to_goal[missing]
    return direction
