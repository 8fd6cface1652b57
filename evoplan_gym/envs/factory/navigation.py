"""Grounding a roadmap action into motion: a global route on the grid, a local time-stamped plan.

**Global stage.** :func:`global_route` is CrowdNav's geodesic wavefront
(:meth:`~evoplan_gym.envs.crowdnav.navgrid.NavGrid.distance_field`, an exact 8-connected
Dijkstra, as good as A* on this grid) over the warehouse's navigation grid restricted to an
*admissible* region: the corridor of the roadmap edge (the aisle it names), minus the discs
around people observed standing still that a robot centre must keep out of to respect the
clearance floor. No route means the edge is blocked (the execution loop's ``route-blocked``).

**Local stage.** :func:`plan_legs` tracks the route with the four discrete actions (a
pure-pursuit rule, :func:`track_action`) under the robot's acceleration and turn-rate limits,
using the robot's exact analytic rollout (:func:`~evoplan_gym.envs.crowdnav.robot.rollout`), so
the result is a sequence of actions with a pose every 0.25 s. Its predicted signal trace is
CrowdNav's signal kernels along that rollout with the people predicted forward
(:func:`predict_people`): at constant velocity for ``walker_horizon_s``; after that only people
standing still are kept (a walker's later whereabouts are unknown, and the online monitor and
the shield handle them during execution). :func:`ground_legs` tries the plan after waiting 0, 1,
2, … s and keeps the first whose trace satisfies the formula (STL robustness ≥ 0) or, clause
by clause, violates it no worse than standing still would (a walker heading for the robot
makes every plan violate; one that moves out of the way is still admissible).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from evoplan_gym.envs.crowdnav.navgrid import NavGrid
from evoplan_gym.envs.crowdnav.robot import Action, DiffDriveLimits, RobotState, rollout
from evoplan_gym.stl import Formula, clause_robustness

__all__ = [
    "Leg",
    "MotionPlan",
    "admissible_region",
    "global_route",
    "ground_legs",
    "plan_legs",
    "predict_people",
    "roadmap_trace",
    "track_action",
]

_FAR = 1.0e4  # m: where a person no longer predicted is put, out of every sensor's range
STANDING_SPEED = 0.2  # m/s: an observed person slower than this counts as standing still


@dataclass(frozen=True)
class Leg:
    """One stretch of a grounded action: follow ``route`` (P, 2), then stop and dwell
    ``dwell_steps`` steps at its end when ``stop``, else pass through within ``pass_radius``.
    ``turn`` (``Action.LEFT`` or ``Action.RIGHT``) is the way a robot standing still turns to a
    point more than 90° off its heading; ``None``: the shorter way."""

    route: np.ndarray
    stop: bool = False
    dwell_steps: int = 0
    pass_radius: float = 0.5
    turn: int | None = None


@dataclass(frozen=True)
class MotionPlan:
    """A grounded action: time-stamped actions and poses and the predicted signal trace.

    :param actions: (K,) the discrete actions, one per 0.25 s step, waits included.
    :param times: (K,) the time at the end of each step, s from now.
    :param poses: (K, 3) the predicted pose ``[x, y, yaw]`` at the end of each step.
    :param signals: every signal name -> (K,) its predicted value at each step.
    :param rho: STL robustness of ``signals`` at sample 0 (≥ 0: admissible).
    :param wait_steps: leading STOP steps (waiting for the way to clear).
    :param legs: the legs the actions track.
    """

    actions: np.ndarray
    times: np.ndarray
    poses: np.ndarray
    signals: dict[str, np.ndarray]
    rho: float
    wait_steps: int
    legs: tuple[Leg, ...]


def admissible_region(
    grid: NavGrid,
    corridor: Sequence[tuple[np.ndarray, np.ndarray]],
    half_width: float,
    people: np.ndarray,
    people_radius: np.ndarray,
    keep_out: float,
    robot: np.ndarray,
) -> np.ndarray:
    """Free cells within ``half_width`` of any corridor segment ``(a, b)`` and at least
    ``radius + keep_out`` from every person in ``people`` (rows x, y), as a (ny, nx) mask. A
    person the ``robot`` is already closer to than that keeps it out of the cells closer still
    (a route may lead away from a person, never nearer)."""
    ends = np.array([p for segment in corridor for p in segment], dtype=np.float64)
    lo = np.floor((ends.min(axis=0) - half_width) / grid.resolution).astype(int)
    hi = np.ceil((ends.max(axis=0) + half_width) / grid.resolution).astype(int) + 1
    ny, nx = grid.shape
    x0, y0 = max(0, lo[0]), max(0, lo[1])
    x1, y1 = min(nx, hi[0]), min(ny, hi[1])
    out = np.zeros((ny, nx), dtype=bool)
    if x1 <= x0 or y1 <= y0:
        return out
    # Only the corridor's bounding box is computed: the grid has ~150,000 cells.
    centres = grid.cell_centres(*np.meshgrid(np.arange(y0, y1), np.arange(x0, x1), indexing="ij"))
    inside = np.zeros(centres.shape[:2], dtype=bool)
    for a, b in corridor:
        d = b - a
        t = np.clip(((centres - a) @ d) / max(float(d @ d), 1e-12), 0.0, 1.0)
        near = np.hypot(*np.moveaxis(centres - a - t[..., None] * d, -1, 0)) <= half_width
        inside |= near
    for (px, py), radius in zip(people, people_radius, strict=True):
        now = math.hypot(robot[0] - px, robot[1] - py) - grid.resolution
        inside &= np.hypot(centres[..., 0] - px, centres[..., 1] - py) >= min(
            radius + keep_out, now
        )
    out[y0:y1, x0:x1] = inside & grid.free[y0:y1, x0:x1]
    return out


def global_route(
    grid: NavGrid, start: np.ndarray, goal: np.ndarray, region: np.ndarray
) -> np.ndarray | None:
    """The geodesic route (P, 2) from ``start`` to ``goal`` through ``region`` (start and goal
    points included), or ``None`` when the goal cannot be reached inside it."""
    rows, cols = np.nonzero(region)
    if rows.size == 0:
        return None
    # The search runs on the region's bounding box (plus a margin), a few thousand cells.
    margin = 5
    y0, x0 = max(0, rows.min() - margin), max(0, cols.min() - margin)
    y1, x1 = (
        min(region.shape[0], rows.max() + margin + 1),
        min(region.shape[1], cols.max() + margin + 1),
    )
    offset = np.array([x0, y0]) * grid.resolution
    # A robot pressed against a wall or a person's keep-out starts from the clearance band
    # beside the region, which the wavefront extends into (see NavGrid.distance_field).
    sub = NavGrid(
        grid.clearance,
        grid.resolution,
        (x1 - x0) * grid.resolution,
        (y1 - y0) * grid.resolution,
        grid.surface_distance[y0:y1, x0:x1],
        region[y0:y1, x0:x1].copy(),
    )
    local_goal, local_start = np.asarray(goal) - offset, np.asarray(start) - offset
    if not bool(sub.is_free(local_goal)):
        return None
    try:
        cells = sub.distance_field(local_goal).path(local_start) + offset
    except ValueError:
        return None
    return np.concatenate([np.asarray(start, float)[None], cells[1:-1], np.asarray(goal)[None]])


def track_action(
    limits: DiffDriveLimits,
    pose: tuple[float, float, float, float],
    route: np.ndarray,
    *,
    stop: bool,
    lookahead: float = 0.7,
    stop_radius: float = 0.15,
    turn: int | None = None,
) -> int:
    """The discrete action a pure-pursuit tracker takes at ``pose`` (x, y, yaw, speed) to follow
    ``route``: turn when the lookahead point is more than 20° off the heading (the shorter way,
    or ``turn`` when standing still and it is more than 90° off), brake when the end (if
    ``stop``) is within braking distance, else drive forward."""
    x, y, yaw, speed = pose
    offsets = route - (x, y)
    distances = np.hypot(offsets[:, 0], offsets[:, 1])
    nearest = int(np.argmin(distances))
    ahead = np.flatnonzero(distances[nearest:] >= lookahead)
    target = route[nearest + int(ahead[0])] if ahead.size else route[-1]
    to_end = float(distances[-1])
    if stop:
        if to_end <= stop_radius:
            return int(Action.STOP)
        braking = speed * speed / (2.0 * limits.max_decel) + 0.5 * speed * limits.step_s
        if to_end <= braking:
            return int(Action.STOP)
    error = (math.atan2(target[1] - y, target[0] - x) - yaw + math.pi) % (2 * math.pi) - math.pi
    if turn is not None and speed < 0.05 and abs(error) > math.radians(90.0):
        return int(turn)
    if abs(error) > math.radians(20.0):
        return int(Action.LEFT if error > 0 else Action.RIGHT)
    return int(Action.FORWARD)


def _leg_done(leg: Leg, x: float, y: float, speed: float) -> bool:
    to_end = math.hypot(leg.route[-1, 0] - x, leg.route[-1, 1] - y)
    if leg.stop:
        return speed < 0.05 and to_end <= 0.3
    return to_end <= leg.pass_radius


def plan_legs(
    limits: DiffDriveLimits,
    state: RobotState,
    legs: Sequence[Leg],
    *,
    wait_steps: int = 0,
    max_steps: int = 600,
) -> np.ndarray | None:
    """The tracker's actions along ``legs`` from ``state`` (simulated with the robot's exact
    rollout), after ``wait_steps`` STOPs; ``None`` when they do not finish in ``max_steps``."""
    actions = [int(Action.STOP)] * wait_steps
    current = state.copy()
    if wait_steps:
        current = _advance(limits, current, np.array(actions))
    for leg in legs:
        dwelt = 0
        while True:
            x, y, yaw, speed = (
                float(v[0]) for v in (current.x, current.y, current.yaw, current.speed)
            )
            if _leg_done(leg, x, y, speed):
                if dwelt >= leg.dwell_steps:
                    break
                action, dwelt = int(Action.STOP), dwelt + 1
            else:
                action = track_action(
                    limits, (x, y, yaw, speed), leg.route, stop=leg.stop, turn=leg.turn
                )
            actions.append(action)
            if len(actions) > max_steps:
                return None
            current = _advance(limits, current, np.array([action]))
    # A robot already at the end of its legs (put there by the shield or by making room) holds
    # still for a step: the motion's trace then has a sample to check.
    return np.array(actions or [int(Action.STOP)], dtype=np.int64)


def _advance(limits: DiffDriveLimits, state: RobotState, actions: np.ndarray) -> RobotState:
    roll = rollout(limits, state, actions[None])
    return RobotState(
        roll["x"][:, -1],
        roll["y"][:, -1],
        roll["yaw"][:, -1],
        roll["speed"][:, -1],
        roll["yaw_rate"][:, -1],
        roll["accel"][:, -1],
    )


def predict_people(
    positions: np.ndarray,
    velocities: np.ndarray,
    steps: int,
    step_s: float,
    walker_horizon_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """People's predicted positions and velocities (K, H, 2) at the next ``steps`` ticks: constant
    velocity up to ``walker_horizon_s``; beyond it, walkers are dropped (moved out of range) and
    people standing still (slower than :data:`STANDING_SPEED`) stay where they are (with
    ``walker_horizon_s=0``, only they are kept)."""
    times = np.arange(1, steps + 1) * step_s
    clipped = np.minimum(times, walker_horizon_s)
    future = positions[None] + clipped[:, None, None] * velocities[None]
    speeds = np.hypot(velocities[:, 0], velocities[:, 1])
    gone = (times[:, None] > walker_horizon_s) & (speeds[None] >= STANDING_SPEED)
    future[gone] = _FAR
    vel = np.broadcast_to(velocities, future.shape).copy()
    vel[gone] = 0.0
    vel[:, speeds < STANDING_SPEED] = 0.0
    return future, vel


class _SignalModel(Protocol):
    """What grounding reads of an env: the robot's limits and state, the people, and the
    signal kernels along a rollout (``FactoryEnv.signals_along``)."""

    limits: DiffDriveLimits
    state: RobotState

    def human_states(self) -> tuple[np.ndarray, np.ndarray]: ...

    def signals_along(
        self, roll: dict[str, np.ndarray], humans_pos: np.ndarray, humans_vel: np.ndarray
    ) -> dict[str, np.ndarray]: ...


def _trace(
    env: _SignalModel,
    actions: np.ndarray,
    people: np.ndarray,
    velocities: np.ndarray,
    walker_horizon_s: float,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The robot's exact rollout of ``actions`` and the predicted signals along it."""
    roll = rollout(env.limits, env.state, actions[None])
    future, future_vel = predict_people(
        people, velocities, len(actions), env.limits.step_s, walker_horizon_s
    )
    return roll, {k: v[0] for k, v in env.signals_along(roll, future, future_vel).items()}


def roadmap_trace(
    env: _SignalModel, points: Sequence[np.ndarray], dwell_steps: Sequence[int]
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The predicted signal trace of driving straight through ``points`` (from the robot's
    position) at cruise speed, stopping ``dwell_steps[i]`` steps at ``points[i]``: what a plan
    would meet, cheap enough to score every plan the loop weighs (no tracker, no turns, no
    waits), with every person predicted to stay where observed (an occupancy prior: a worker
    seen in an aisle paces or picks there, so a route through it will meet them), and the
    index of the sample at which each point is reached.

    :returns: ``(signals, reached)``: every signal name -> (T,) values, and (len(points),)."""
    limits = env.limits
    stride = limits.cruise_speed * limits.step_s
    here = np.array([float(env.state.x[0]), float(env.state.y[0])])
    xy: list[np.ndarray] = []
    speed: list[np.ndarray] = []
    yaw: list[np.ndarray] = []
    heading = float(env.state.yaw[0])
    reached = np.zeros(len(points), dtype=np.int64)
    for i, (point, dwell) in enumerate(zip(points, dwell_steps, strict=True)):
        point = np.asarray(point, dtype=np.float64)
        length = float(np.hypot(*(point - here)))
        n = math.ceil(length / stride)
        if n:
            heading = math.atan2(point[1] - here[1], point[0] - here[0])
            t = np.arange(1, n + 1) / n
            xy.append(here + t[:, None] * (point - here))
            speed.append(np.full(n, limits.cruise_speed))
            yaw.append(np.full(n, heading))
        xy.append(np.repeat(point[None], dwell, axis=0))
        speed.append(np.zeros(dwell))
        yaw.append(np.full(dwell, heading))
        here = point
        reached[i] = sum(len(s) for s in speed) - 1
    if not xy or sum(len(s) for s in speed) == 0:  # already there: one sample where it stands
        xy, speed, yaw = [here[None]], [np.zeros(1)], [np.full(1, heading)]
        reached[:] = 0
    path, v, heading_k = np.concatenate(xy), np.concatenate(speed), np.concatenate(yaw)
    k = len(v)
    zeros = np.zeros((1, k))
    roll = {
        "x": path[None, :, 0],
        "y": path[None, :, 1],
        "yaw": heading_k[None],
        "speed": v[None],
        **{name: zeros for name in ("yaw_rate", "accel", "jerk", "cmd_yaw_rate")},
    }
    people, _ = env.human_states()
    still = np.broadcast_to(people, (k, *people.shape))
    signals = env.signals_along(roll, still, np.zeros_like(still))
    return {name: value[0] for name, value in signals.items()}, np.maximum(reached, 0)


def _clauses(
    formula: Formula, signals: dict[str, np.ndarray], steps: int | None = None
) -> np.ndarray:
    """Each top-level clause's robustness at sample 0 (of the first ``steps`` samples)."""
    cut = {k: v[:steps] for k, v in signals.items()} if steps is not None else signals
    return np.atleast_1d(clause_robustness(formula, cut, 0))


def ground_legs(
    env: _SignalModel,
    legs: Sequence[Leg],
    formula: Formula,
    *,
    walker_horizon_s: float = 3.0,
    max_wait_s: float = 6.0,
    wait_step_s: float = 1.0,
    max_steps: int = 600,
    rho_now: float = 0.0,
) -> tuple[MotionPlan | None, float]:
    """The first admissible :class:`MotionPlan` along ``legs`` from the env's current state,
    waiting 0, ``wait_step_s``, … up to ``max_wait_s`` first; ``(None, best rho)`` when none
    is. The trace checked is the predicted one from the next tick on. It is admissible when its
    robustness is at least ``min(0, rho_now)``, ``rho_now`` the formula's robustness on the
    present tick, or else when each clause's robustness is at least ``min(0, rho_now,
    rho_stay)``, ``rho_stay`` that clause's robustness had the robot stayed stopped (STOP) for
    as long as the plan lasts. A robot a person has already come too close to may move away,
    not nearer; and a person predicted to walk up to the robot does not make every plan
    inadmissible: a plan is refused only when it does worse than standing still, as the
    shield's clause rule treats an unavoidable clause (the robot cannot keep a walker from
    approaching it, and a contact with a stopped robot is not agent-initiated).
    ``walker_horizon_s=0`` checks against the people standing still only (what tells a
    passing walker from a lasting blockage)."""
    limits = env.limits
    people, velocities = env.human_states()
    best = -math.inf
    wait_every = max(1, round(wait_step_s / limits.step_s))
    max_wait = round(max_wait_s / limits.step_s)
    stay: dict[str, np.ndarray] | None = None
    first = legs[0] if legs else None
    turned = [list(legs)] + [
        [replace(first, turn=int(way)), *legs[1:]]
        for way in (Action.LEFT, Action.RIGHT)
        if first is not None and first.turn is None
    ]
    seen: set[bytes] = set()  # a turn that changes nothing gives the same actions: skip it
    for wait, candidate in itertools.product(range(0, max_wait + 1, wait_every), turned):
        actions = plan_legs(limits, env.state, candidate, wait_steps=wait, max_steps=max_steps)
        if actions is None or actions.tobytes() in seen:
            continue
        seen.add(actions.tobytes())
        roll, signals = _trace(env, actions, people, velocities, walker_horizon_s)
        clauses = _clauses(formula, signals)
        rho = float(clauses.min())
        best = max(best, rho)
        admissible = rho >= min(0.0, rho_now)
        if not admissible:
            if stay is None or len(stay["speed"]) < len(actions):  # STOP held as long
                stops = np.full(len(actions) + max_wait, int(Action.STOP), dtype=np.int64)
                stay = _trace(env, stops, people, velocities, walker_horizon_s)[1]
            floors = np.minimum(min(0.0, rho_now), _clauses(formula, stay, len(actions)))
            admissible = bool(np.all(clauses >= floors))
        if admissible:
            poses = np.stack([roll["x"][0], roll["y"][0], roll["yaw"][0]], axis=1)
            times = np.arange(1, len(actions) + 1) * limits.step_s
            return MotionPlan(actions, times, poses, signals, rho, wait, tuple(candidate)), rho
    return None, best
