"""Differential-drive kinematics for N robots, shared by an env's step and its predictive model.

The robot is a disc commanded by four discrete actions (VLN-CE's set): STOP, FORWARD, LEFT, RIGHT.
Each action sets a target (forward speed, yaw rate); within one env step the robot ramps towards it
under acceleration limits over fixed sub-steps, so speed, acceleration and yaw rate are continuous
across steps. The sub-step integration is exactly the one pymunk applies to a body whose velocity
is set before each `Space.step` (semi-implicit Euler: position += velocity · dt, angle += ω · dt,
velocity along the heading at the start of the sub-step), which is why the analytic rollout used
for prediction reproduces the physics bit for bit whenever nothing touches the robot.

Against static walls the rollout can also do what pymunk's contact solver does (`WallContact`):
frictionless, inelastic capsule walls that remove the approaching part of the velocity and push
the robot back out of any penetration beyond the space's slop, so a predicted pose slides along a
wall instead of passing through it.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np

__all__ = ["Action", "DiffDriveLimits", "RobotState", "WallContact", "rollout", "step_profile"]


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
    # Comfort limits: |accel| <= 0.7 m/s² keeps every step-to-step change of acceleration, hence
    # jerk, within 2 * 0.7 / 0.25 = 5.6 m/s³, inside the kinematic envelope the paper mined from
    # SCAND (accel <= 3.2 m/s², jerk <= 5.9 m/s³), so braking never scores worse than a collision.
    max_accel: float = 0.7  # m/s², speeding up
    max_decel: float = 0.7  # m/s², slowing down (STOP brakes at this limit)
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
    def kernel_limits(self) -> tuple[float, ...]:
        """(cruise, turn rate, accel, decel, yaw accel, dt, step): what the kernels read."""
        return (
            float(self.cruise_speed),
            float(self.turn_rate),
            float(self.max_accel),
            float(self.max_decel),
            float(self.max_yaw_accel),
            self.dt,
            float(self.step_s),
        )

    @property
    def dt(self) -> float:
        """Physics sub-step, s."""
        return self.step_s / self.substeps

    def commands(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Target forward speed and yaw rate of each action (any shape), as float arrays."""
        actions = np.asarray(actions)
        speed = np.array([0.0, self.cruise_speed, 0.0, 0.0])[actions]
        yaw_rate = np.array([0.0, 0.0, self.turn_rate, -self.turn_rate])[actions]
        return speed, yaw_rate


@dataclass
class RobotState:
    """Kinematic state of N robots, arrays (N,); `accel` is the last step's signed dv/dt."""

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
        n = len(poses)
        return cls(
            poses[:, 0].copy(),
            poses[:, 1].copy(),
            poses[:, 2].copy(),
            np.zeros(n),
            np.zeros(n),
            np.zeros(n),
        )  # every field its own array: the multi-robot env writes them in place

    def copy(self) -> RobotState:
        return RobotState(
            self.x.copy(),
            self.y.copy(),
            self.yaw.copy(),
            self.speed.copy(),
            self.yaw_rate.copy(),
            self.accel.copy(),
        )


@nb.njit(cache=True)
def _profile(
    speed: float, yaw_rate: float, action: int, limits: tuple[float, ...], out: np.ndarray
) -> None:
    """Speed and yaw rate after each sub-step into `out` (2, substeps): the rate-limited ramp."""
    cruise, turn, accel, decel, yaw_accel, dt, _ = limits
    target_speed = cruise if action == 1 else 0.0
    target_yaw_rate = turn if action == 2 else (-turn if action == 3 else 0.0)
    for i in range(out.shape[1]):
        ramp = (i + 1) * dt
        out[0, i] = speed + min(max(target_speed - speed, -decel * ramp), accel * ramp)
        out[1, i] = yaw_rate + min(
            max(target_yaw_rate - yaw_rate, -yaw_accel * ramp), yaw_accel * ramp
        )


@nb.njit(cache=True)
def _profiles(
    speed: np.ndarray,
    yaw_rate: np.ndarray,
    actions: np.ndarray,
    limits: tuple[float, ...],
    out: np.ndarray,
) -> None:
    """`_profile` of each robot into `out` (N, 2, substeps)."""
    for n in range(actions.shape[0]):
        _profile(speed[n], yaw_rate[n], actions[n], limits, out[n])


def step_profiles(
    limits: DiffDriveLimits, speed: np.ndarray, yaw_rate: np.ndarray, actions: np.ndarray
) -> np.ndarray:
    """:func:`step_profile` of N robots at once, (N, 2, substeps): rows speed and yaw rate."""
    out = np.empty((len(actions), 2, limits.substeps))
    _profiles(
        np.asarray(speed, np.float64),
        np.asarray(yaw_rate, np.float64),
        np.asarray(actions, np.int64),
        limits.kernel_limits,
        out,
    )
    return out


@nb.njit(cache=True)
def _rollout(
    start: np.ndarray,
    actions: np.ndarray,
    limits: tuple[float, ...],
    substeps: int,
    out: np.ndarray,
) -> None:
    """Integrate every robot's sequence sub-step by sub-step, as pymunk does; see `rollout`."""
    step_s = limits[6]
    profile = np.empty((2, substeps))
    for n in range(actions.shape[0]):
        x, y, yaw, speed, yaw_rate, accel = start[:, n]
        dt = limits[5]
        for k in range(actions.shape[1]):
            _profile(speed, yaw_rate, actions[n, k], limits, profile)
            for i in range(substeps):
                # velocity set along the heading at the sub-step's start, then p += v * dt
                x = x + (profile[0, i] * np.cos(yaw)) * dt
                y = y + (profile[0, i] * np.sin(yaw)) * dt
                yaw = yaw + profile[1, i] * dt
            new_speed = profile[0, substeps - 1]
            new_accel = (new_speed - speed) / step_s
            out[0, n, k], out[1, n, k], out[2, n, k] = x, y, yaw
            out[3, n, k], out[4, n, k] = new_speed, profile[1, substeps - 1]
            out[5, n, k], out[6, n, k] = new_accel, (new_accel - accel) / step_s
            speed, yaw_rate, accel = new_speed, profile[1, substeps - 1], new_accel


def step_profile(
    limits: DiffDriveLimits, speed: float, yaw_rate: float, action: int
) -> tuple[np.ndarray, np.ndarray]:
    """Speed and yaw rate at each sub-step of one env step, (substeps,) each: what the env sets
    on the pymunk body before each `Space.step`."""
    out = np.empty((2, limits.substeps))
    _profile(float(speed), float(yaw_rate), int(action), limits.kernel_limits, out)
    return out[0], out[1]


@dataclass(frozen=True)
class WallContact:
    """The static walls a rollout must respect, with the pymunk contact constants it reproduces.

    Build it with :meth:`of` from the wall segments and the `pymunk.Space` the env steps.
    ``geometry`` rows ax, ay, dx, dy, length² of each capsule's axis, a column a segment;
    ``reach`` robot plus wall radius; ``slop``, ``bias`` and ``iterations`` the space's
    ``collision_slop``, ``collision_bias`` and solver iterations.
    """

    geometry: np.ndarray
    reach: float
    slop: float
    bias: float
    iterations: int

    @classmethod
    def of(
        cls, segments: np.ndarray, wall_radius: float, robot_radius: float, space: Any
    ) -> WallContact:
        """Walls ``segments`` (S, 4) rows x1, y1, x2, y2, capsules of ``wall_radius``."""
        segments = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        geometry = np.empty((5, len(segments)))
        geometry[:2] = segments[:, :2].T
        geometry[2:4] = segments[:, 2:].T - geometry[:2]
        geometry[4] = geometry[2] * geometry[2] + geometry[3] * geometry[3]
        return cls(
            geometry,
            float(wall_radius + robot_radius),
            float(space.collision_slop),
            float(space.collision_bias),
            int(space.iterations),
        )


@nb.njit(cache=True)
def _contacts(
    x: float, y: float, near: np.ndarray, count: int, seg: np.ndarray, reach: float, out: np.ndarray
) -> int:
    """Contacts of a disc at (x, y) with the ``count`` capsules ``near`` indexes, as pymunk's
    circle-segment collision finds them: rows (nx, ny, penetration) into ``out``; their number."""
    found = 0
    for j in range(count):
        s = near[j]
        ax, ay, dx, dy, lsq = seg[0, s], seg[1, s], seg[2, s], seg[3, s], seg[4, s]
        t = min(max((dx * (x - ax) + dy * (y - ay)) / lsq, 0.0), 1.0)
        ex, ey = x - (ax + dx * t), y - (ay + dy * t)
        distsq = ex * ex + ey * ey
        if distsq < reach * reach:
            dist = math.sqrt(distsq)
            if dist > 0.0:
                out[found, 0], out[found, 1] = ex / dist, ey / dist
            else:
                out[found, 0], out[found, 1] = 1.0, 0.0
            out[found, 2] = reach - dist
            found += 1
    return found


@nb.njit(cache=True)
def _solve(
    vx: float, vy: float, contacts: np.ndarray, found: int, target: np.ndarray, iterations: int
) -> tuple[float, float]:
    """Sequential impulses with accumulated clamping (pymunk's solver for a body of infinite
    moment against static shapes): the velocity whose normal part reaches at least ``target``
    at every contact, each impulse only pushing."""
    acc = np.zeros(found)
    for _ in range(iterations):
        for c in range(found):
            nx, ny = contacts[c, 0], contacts[c, 1]
            j = target[c] - (vx * nx + vy * ny)
            new = max(acc[c] + j, 0.0)
            vx, vy = vx + nx * (new - acc[c]), vy + ny * (new - acc[c])
            acc[c] = new
    return vx, vy


@nb.njit(cache=True)
def _rollout_walls(
    start: np.ndarray,
    actions: np.ndarray,
    limits: tuple[float, ...],
    substeps: int,
    seg: np.ndarray,
    contact: tuple[float, float, float, int],
    touching: bool,
    out: np.ndarray,
) -> None:
    """`_rollout` with the walls' contact impulses of pymunk's step: positions move by the set
    velocity plus the last solve's bias velocity (which pushes out penetration beyond the slop),
    then contacts are found and solved; a touched wall reports the measured forward speed, as
    the env's step does."""
    reach, slop, bias_coef, iterations = contact
    step_s, dt, cruise = limits[6], limits[5], limits[0]
    profile = np.empty((2, substeps))
    found_rows = np.empty((8, 3))
    zero = np.zeros(8)
    target = np.empty(8)
    near = np.empty(seg.shape[1], dtype=np.int64)
    # Only capsules the robot could reach within the horizon (plus any bias push) can touch it.
    bound = reach + cruise * step_s * actions.shape[1] + 0.25  # farther than the robot can get
    # Every robot of one call starts from the same pose (the env's): the capsules near it and
    # the bias the last real solve left on the body are the same for all of them.
    x0, y0 = start[0, 0], start[1, 0]
    count = 0
    for s in range(seg.shape[1]):
        ax, ay, dx, dy, lsq = seg[0, s], seg[1, s], seg[2, s], seg[3, s], seg[4, s]
        t = min(max((dx * (x0 - ax) + dy * (y0 - ay)) / lsq, 0.0), 1.0)
        if math.hypot(x0 - (ax + dx * t), y0 - (ay + dy * t)) < bound:
            near[count] = s
            count += 1
    found = _contacts(x0, y0, near, count, seg, reach, found_rows)
    for c in range(found):
        target[c] = bias_coef * max(0.0, found_rows[c, 2] - slop) / dt
    bx0, by0 = _solve(0.0, 0.0, found_rows, found, target, iterations)
    for n in range(actions.shape[0]):
        x, y, yaw, speed, yaw_rate, accel = start[:, n]
        bx, by = bx0, by0
        in_contact = touching
        for k in range(actions.shape[1]):
            _profile(speed, yaw_rate, actions[n, k], limits, profile)
            touched = in_contact
            vx, vy = 0.0, 0.0
            heading = yaw
            for i in range(substeps):
                heading = yaw
                vx, vy = profile[0, i] * np.cos(yaw), profile[0, i] * np.sin(yaw)
                x = x + (vx + bx) * dt
                y = y + (vy + by) * dt
                yaw = yaw + profile[1, i] * dt
                found = _contacts(x, y, near, count, seg, reach, found_rows)
                bx, by = 0.0, 0.0
                if found:
                    touched = True
                    vx, vy = _solve(vx, vy, found_rows, found, zero, iterations)
                    for c in range(found):
                        target[c] = bias_coef * max(0.0, found_rows[c, 2] - slop) / dt
                    bx, by = _solve(0.0, 0.0, found_rows, found, target, iterations)
            in_contact = found > 0
            new_speed = profile[0, substeps - 1]
            if touched:  # as the env reports a blocked robot: the measured forward speed
                measured = vx * math.cos(heading) + vy * math.sin(heading)
                new_speed = min(new_speed, max(0.0, measured))
            new_accel = (new_speed - speed) / step_s
            out[0, n, k], out[1, n, k], out[2, n, k] = x, y, yaw
            out[3, n, k], out[4, n, k] = new_speed, profile[1, substeps - 1]
            out[5, n, k], out[6, n, k] = new_accel, (new_accel - accel) / step_s
            speed, yaw_rate, accel = new_speed, profile[1, substeps - 1], new_accel


_ROLLOUT_KEYS = ("x", "y", "yaw", "speed", "yaw_rate", "accel", "jerk")


def rollout(
    limits: DiffDriveLimits,
    state: RobotState,
    actions: np.ndarray,
    walls: WallContact | None = None,
    touching: bool = False,
) -> dict[str, np.ndarray]:
    """Analytic rollout of robot `i` of `state` under `actions[i]` (N, K): per-step end states.

    Returns arrays of shape (N, K): ``x``, ``y``, ``yaw``, ``speed``, ``yaw_rate``, ``accel``
    (signed, m/s²), ``jerk`` (signed, m/s³) and ``cmd_yaw_rate`` (the action's target). Positions
    are accumulated in the same order as pymunk does, sub-step by sub-step, so with nothing in
    contact the env's stepped robot lands on exactly these numbers. With ``walls`` the robot
    slides along them as pymunk's contact solver makes it (``touching``: the robot touched a
    wall at the end of the last real step); without, it passes through them. With ``walls``
    every robot of ``state`` must start from the same pose (the env's, as in a prediction). A
    ``state`` of one robot starts every row of ``actions``.
    """
    actions = np.asarray(actions, dtype=np.int64)
    start = np.stack([state.x, state.y, state.yaw, state.speed, state.yaw_rate, state.accel])
    if start.shape[1] == 1 and len(actions) != 1:
        start = np.repeat(start, len(actions), axis=1)
    out = np.empty((7, *actions.shape))
    if walls is None:
        _rollout(start.astype(np.float64), actions, limits.kernel_limits, limits.substeps, out)
    else:
        _rollout_walls(
            start.astype(np.float64),
            actions,
            limits.kernel_limits,
            limits.substeps,
            walls.geometry,
            (walls.reach, walls.slop, 1.0 - walls.bias**limits.dt, walls.iterations),
            bool(touching),
            out,
        )
    result = dict(zip(_ROLLOUT_KEYS, out, strict=True))
    result["cmd_yaw_rate"] = limits.commands(actions)[1]
    return result
