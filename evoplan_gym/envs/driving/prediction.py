"""The predictor of Driving-v0: the env's signals rolled out under a model of the next decisions.

:meth:`DrivingEnv.predict_signals <evoplan_gym.envs.driving.env.DrivingEnv.predict_signals>`
(the :class:`~evoplan_gym.predictor.SignalPredictor` protocol) calls :func:`predict_signals`.
The ego follows its route's lane centres under the exact keyword latch and P-controller
(:mod:`~evoplan_gym.envs.driving.vehicles`); every other vehicle keeps its velocity (a straight
line: a cut-in drifting into the ego's lane becomes the lead, a crossing car counts while it is
on a route lane), or, if it is braking, keeps braking as hard until it stands (a lead braking
hard, held at constant velocity, looked farther ahead than it was, and the shield certified a
COAST into it), and holds at a red stop line as the NPCs do; a follower
(behind the ego on its route) stays behind it, as the NPCs' IDM keeps it: at constant velocity
it would drive through a braking ego and become a lead at a negative gap, so braking would look
unsafe. Lights and walkers follow their exact schedules. The signals are the env's own
(:mod:`~evoplan_gym.envs.driving.signals`), tick by tick for all N plans at once, reduced as the
env reduces them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from highway_env.vehicle.kinematics import Vehicle

from evoplan_gym.envs.driving.lights import RED, STOP_MARGIN, YELLOW, YELLOW_COMMIT_DECEL
from evoplan_gym.envs.driving.pedestrians import clearance
from evoplan_gym.envs.driving.signals import (
    EgoTick,
    TrafficFrames,
    tick_signals,
    worst_over_ticks,
)
from evoplan_gym.envs.driving.vehicles import latch, p_control

if TYPE_CHECKING:
    from evoplan_gym.envs.driving.env import DrivingEnv

__all__ = ["predict_signals"]


def predict_signals(
    env: DrivingEnv, actions: npt.NDArray[np.integer[Any]]
) -> dict[str, npt.NDArray[np.float64]]:
    """Predicted per-decision signals of N keyword plans of K decisions from ``env``'s state
    (shape ``(N, K)`` each). Nothing of the env changes and its RNG is not drawn."""
    actions = np.asarray(actions)
    n, horizon = actions.shape
    cfg, dt = env.config, env.dt
    ticks = horizon * cfg.decision_period
    times = np.cumsum(np.concatenate([[env.time], np.full(ticks, dt)]))[1:]
    traffic = _traffic(env, env._others(), times - env.time, env.progress)
    walkers = env.crosswalk.positions(times) if env.crosswalk is not None else None
    v = np.full(n, float(env.ego.speed))
    s = np.full(n, env.progress)
    target = np.full(n, float(env.ego.target_speed))
    last_accel = np.full(n, env._accel)
    half = env.ego.LENGTH / 2
    out = {name: np.empty((n, horizon)) for name in env.signal_names}
    for k in range(horizon):
        target, brake = latch(actions[:, k], target, cfg.ego)
        decision = []
        for tick in range(k * cfg.decision_period, (k + 1) * cfg.decision_period):
            accel = p_control(target, v, brake, cfg.ego)
            front_before = s + half
            s = s + v * dt
            v = v + accel * dt
            lane = env.geometry.lane_at(s)
            ego = EgoTick(s, lane, front_before, v, accel, last_accel, target, env.ego.LENGTH)
            distance = _walker_distance(env, s, walkers, tick) if cfg.pedestrians else None
            t = float(times[tick])
            signals = tick_signals(env.geometry, env.lights, t, dt, ego, traffic.at(tick), distance)
            decision.append(signals)
            last_accel = accel
        for name, value in worst_over_ticks(decision).items():
            out[name][:, k] = value
    return out


def _walker_distance(
    env: DrivingEnv,
    s: npt.NDArray[np.float64],
    walkers: tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]] | None,
    tick: int,
) -> npt.NDArray[np.float64]:
    """Distance (m) from egos on the route's lane centres at distances ``s`` to each walker at
    ``tick``, from the walkers' positions and presence at every predicted tick (``None``: no
    zebra, so no walkers)."""
    if walkers is None:
        return np.empty((len(s), 0))
    xy, heading = env.geometry.pose(s)
    points, present = walkers[0][tick], walkers[1][tick]
    return clearance(xy, heading, env.ego.LENGTH / 2, env.ego.WIDTH / 2, points, present)


def _traffic(
    env: DrivingEnv, others: list[Vehicle], elapsed: npt.NDArray[np.float64], ego_s: float
) -> TrafficFrames:
    """``others`` seen from the route lanes after ``elapsed`` s (shape ``(ticks,)``, equal
    steps of ``dt``): at constant velocity, except that a vehicle approaching a red light (or
    a yellow it can stop for, as :class:`~evoplan_gym.envs.driving.lights.SignalAwareIDMVehicle`
    decides) holds at its stop line until the light lets it go, and a follower (on the route
    now, behind the ego's centre at route distance ``ego_s`` on every route lane it is on) is on
    none of the route lanes ahead of the ego: it never becomes the lead."""
    positions = np.array([v.position for v in others], dtype=np.float64).reshape(-1, 2)
    directions = np.array([v.direction for v in others], dtype=np.float64).reshape(-1, 2)
    speeds = np.array([v.speed for v in others], dtype=np.float64)
    travel = speeds * elapsed[:, None]  # (ticks, vehicles), m along the heading
    moving = np.broadcast_to(speeds, travel.shape).copy()
    braking = _braking(others, speeds, elapsed)
    if braking is not None:
        index, brake_travel, brake_speed = braking
        travel[:, index], moving[:, index] = brake_travel, brake_speed
    held = _held_at_lights(env, others, elapsed)
    if held is not None:
        index, held_travel, held_speed = held
        sooner = held_travel < travel[:, index]  # whichever stops it first: the line or braking
        travel[:, index] = np.where(sooner, held_travel, travel[:, index])
        moving[:, index] = np.where(sooner, held_speed, moving[:, index])
    frames = TrafficFrames.of_vehicles(
        env.geometry, others, positions + travel[..., None] * directions, moving
    )
    now = TrafficFrames.of_vehicles(env.geometry, others)
    follower = now.on_lane.any(axis=1) & ~(now.on_lane & (now.route_s >= ego_s)).any(axis=1)
    if follower.any():
        frames.on_lane[:, follower, :] = False
    return frames


def _braking(
    others: list[Vehicle], speeds: npt.NDArray[np.float64], elapsed: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64], npt.NDArray[np.float64]] | None:
    """For the vehicles of ``others`` that are braking: their indices, and their travel (m)
    and speed (m/s) per tick if they keep braking as hard until they stand (``None`` if none
    is). The deceleration is the one each showed over the last simulation tick (what a
    tracker reads off two velocity readings); a vehicle speeding up is kept at constant
    velocity. Ticks are taken as highway-env steps a vehicle: it moves at its speed, then
    the speed changes."""
    accel = np.array([float(v.action.get("acceleration", 0.0)) for v in others])
    index = np.flatnonzero((accel < 0.0) & (speeds > 0.0))
    if not len(index):
        return None
    dt = float(elapsed[0])
    start = np.arange(len(elapsed))[:, None] * dt  # each tick's start, s
    during = np.maximum(speeds[index] + accel[index] * start, 0.0)  # (ticks, braking)
    travel = np.cumsum(during * dt, axis=0)
    return index, travel, np.maximum(speeds[index] + accel[index] * (start + dt), 0.0)


def _held_at_lights(
    env: DrivingEnv, others: list[Vehicle], elapsed: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64], npt.NDArray[np.float64]] | None:
    """For the vehicles of ``others`` before a stop line: their indices, and their travel
    (m) and speed (m/s) per tick when they stop for its light (``None`` if none are)."""
    if env.lights is None:
        return None
    rows = []
    for i, v in enumerate(others):
        if ":in" not in v.lane_index[1]:
            continue
        lane = env.layout.network.get_lane(v.lane_index)
        to_line = lane.length - lane.local_coordinates(v.position)[0] - v.LENGTH / 2
        if to_line - STOP_MARGIN > 0.0:
            rows.append((i, to_line - STOP_MARGIN, *env.layout.stop_line(v.lane_index[1])))
    if not rows:
        return None
    table = np.array(rows, dtype=np.float64)
    index, room = table[:, 0].astype(np.int64), table[:, 1]
    offsets = env.lights.offsets[table[:, 2].astype(np.int64)]
    states, _ = env.lights.timing.state(env.time + elapsed[:, None], offsets, table[:, 3] % 2)
    speeds = np.array([others[i].speed for i in index], dtype=np.float64)
    travel, moving = np.empty((2, len(elapsed), len(index)))
    done, speed = np.zeros(len(index)), speeds
    for tick, step in enumerate(np.diff(elapsed, prepend=0.0)):
        left = room - done  # m to the stop point; negative once past it
        stop = (left >= 0.0) & (
            (states[tick] == RED)
            | ((states[tick] == YELLOW) & (speed**2 <= 2.0 * YELLOW_COMMIT_DECEL * left))
        )
        done = np.where(stop, np.minimum(done + speeds * step, room), done + speeds * step)
        speed = np.where(stop & (done >= room), 0.0, speeds)
        travel[tick], moving[tick] = done, speed
    return index, travel, moving
