"""Differential-drive kinematics for N robots, shared by an env's step and its predictive model.

The robot is a disc commanded by four discrete actions (VLN-CE's set): STOP, FORWARD, LEFT, RIGHT.
Each action sets a target (forward speed, yaw rate); within one env step the robot ramps towards it
under acceleration limits over fixed sub-steps, so speed, acceleration and yaw rate are continuous
across steps. The sub-step integration is exactly the one pymunk applies to a body whose velocity
is set before each `Space.step` (semi-implicit Euler: position += velocity · dt, angle += ω · dt,
velocity along the heading at the start of the sub-step), which is why the analytic rollout used
for prediction reproduces the physics bit for bit whenever nothing touches the robot.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Action", "DiffDriveLimits", "RobotState", "rollout", "step_profile"]


class Action(enum.IntEnum):
    """The discrete actions; STOP does not end an episode, so a shield can use it."""

    STOP = 0
    FORWARD = 1
    LEFT = 2
    RIGHT = 3


@dataclass(frozen=True)
class DiffDriveLimits:
    """Geometry, step size and limits of a Jackal-sized differential-drive robot."""

    radius: float = 0.25  # m, body disc
    step_s: float = 0.25  # s of simulated time per env step
    substeps: int = 5  # fixed physics sub-steps per env step
    cruise_speed: float = 1.0  # m/s, FORWARD's target (~0.25 m a step)
    turn_rate: float = math.radians(15.0) / 0.25  # rad/s, LEFT/RIGHT's target (~15° a step)
    max_accel: float = 2.0  # m/s², speeding up
    max_decel: float = 3.0  # m/s², slowing down (STOP brakes at this limit)
    max_yaw_accel: float = 12.0  # rad/s², change of yaw rate

    def __post_init__(self) -> None:
        for name in ("radius", "step_s", "cruise_speed", "turn_rate", "max_accel", "max_decel"):
            if not getattr(self, name) > 0:
                raise ValueError(f"robot.{name} must be > 0, got {getattr(self, name)!r}")
        if self.max_yaw_accel <= 0:
            raise ValueError(f"robot.max_yaw_accel must be > 0, got {self.max_yaw_accel!r}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"robot.substeps must be an int >= 1, got {self.substeps!r}")

    @property
    def dt(self) -> float:
        """Physics sub-step, s."""
        return self.step_s / self.substeps

    def commands(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Target forward speed and yaw rate of each action (any shape), as float arrays."""
        actions = np.asarray(actions)
        speed = np.where(actions == Action.FORWARD, self.cruise_speed, 0.0)
        turns = [actions == Action.LEFT, actions == Action.RIGHT]
        yaw_rate = np.select(turns, [self.turn_rate, -self.turn_rate], 0.0)
        return speed, yaw_rate


@dataclass
class RobotState:
    """Kinematic state of N robots, arrays of shape (N,); `accel` is the last step's signed dv/dt."""

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    speed: np.ndarray
    yaw_rate: np.ndarray
    accel: np.ndarray

    @classmethod
    def at_rest(cls, poses: np.ndarray) -> RobotState:
        """Robots standing still at `poses` (N, 3) rows [x, y, yaw]."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        zeros = np.zeros(len(poses))
        return cls(poses[:, 0].copy(), poses[:, 1].copy(), poses[:, 2].copy(), zeros, zeros, zeros)

    def copy(self) -> RobotState:
        return RobotState(
            self.x.copy(),
            self.y.copy(),
            self.yaw.copy(),
            self.speed.copy(),
            self.yaw_rate.copy(),
            self.accel.copy(),
        )


def step_profile(
    limits: DiffDriveLimits, speed: np.ndarray, yaw_rate: np.ndarray, actions: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Speed and yaw rate at each sub-step of one env step, shape (..., substeps).

    Closed form of the rate-limited ramp: after i sub-steps the speed has moved towards the target
    by at most i · dt · limit, so the whole profile is one clip, not a loop.
    """
    target_speed, target_yaw_rate = limits.commands(actions)
    ramp = np.arange(1, limits.substeps + 1) * limits.dt
    speed = np.asarray(speed, dtype=np.float64)[..., None]
    yaw_rate = np.asarray(yaw_rate, dtype=np.float64)[..., None]
    speeds = speed + np.clip(
        target_speed[..., None] - speed, -limits.max_decel * ramp, limits.max_accel * ramp
    )
    yaw_rates = yaw_rate + np.clip(
        target_yaw_rate[..., None] - yaw_rate,
        -limits.max_yaw_accel * ramp,
        limits.max_yaw_accel * ramp,
    )
    return speeds, yaw_rates


def rollout(
    limits: DiffDriveLimits, state: RobotState, actions: np.ndarray
) -> dict[str, np.ndarray]:
    """Analytic rollout of robot `i` of `state` under `actions[i]` (N, K): per-step end states.

    Returns arrays of shape (N, K): ``x``, ``y``, ``yaw``, ``speed``, ``yaw_rate``, ``accel``
    (signed, m/s²), ``jerk`` (signed, m/s³) and ``cmd_yaw_rate`` (the action's target). Positions
    are accumulated in the same order as pymunk does, sub-step by sub-step.
    """
    actions = np.asarray(actions)
    n, k = actions.shape
    s = limits.substeps
    speeds = np.empty((n, k, s))
    yaw_rates = np.empty((n, k, s))
    speed, yaw_rate = state.speed, state.yaw_rate
    for step in range(k):
        profile = step_profile(limits, speed, yaw_rate, actions[:, step])
        speeds[:, step], yaw_rates[:, step] = profile
        speed, yaw_rate = speeds[:, step, -1], yaw_rates[:, step, -1]
    dt = limits.dt
    flat_yaw_rate = yaw_rates.reshape(n, k * s)
    # yaw before each sub-step: yaw0, yaw0 + w1 dt, ... (sequential sums, as the physics adds them).
    yaws = np.cumsum(np.concatenate([state.yaw[:, None], flat_yaw_rate * dt], axis=1), axis=1)
    flat_speed = speeds.reshape(n, k * s)
    heading = yaws[:, :-1]
    xs = np.cumsum(
        np.concatenate([state.x[:, None], (flat_speed * np.cos(heading)) * dt], axis=1), axis=1
    )
    ys = np.cumsum(
        np.concatenate([state.y[:, None], (flat_speed * np.sin(heading)) * dt], axis=1), axis=1
    )
    end = np.arange(1, k + 1) * s
    end_speed = speeds[:, :, -1]
    previous_speed = np.concatenate([state.speed[:, None], end_speed[:, :-1]], axis=1)
    accel = (end_speed - previous_speed) / limits.step_s
    previous_accel = np.concatenate([state.accel[:, None], accel[:, :-1]], axis=1)
    _, cmd_yaw_rate = limits.commands(actions)
    return {
        "x": xs[:, end],
        "y": ys[:, end],
        "yaw": yaws[:, end],
        "speed": end_speed,
        "yaw_rate": yaw_rates[:, :, -1],
        "accel": accel,
        "jerk": (accel - previous_accel) / limits.step_s,
        "cmd_yaw_rate": cmd_yaw_rate,
    }
