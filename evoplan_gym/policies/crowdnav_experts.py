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

import copy
import dataclasses
import math
from typing import Any

import gymnasium as gym
import numpy as np

from evoplan_gym.envs.crowdnav.env import CrowdNavEnv
from evoplan_gym.envs.crowdnav.layout import WALL_RADIUS
from evoplan_gym.envs.crowdnav.navgrid import DistanceField, segment_distances
from evoplan_gym.envs.crowdnav.robot import Action, RobotState, rollout

__all__ = ["CrowdNavExpert", "ForwardGreedyPolicy"]

_ALIGNED = math.radians(20.0)  # heading error under which walking on beats turning


def _unwrapped(env: gym.Env[Any, Any]) -> CrowdNavEnv:
    base = env.unwrapped
    if not isinstance(base, CrowdNavEnv):
        raise TypeError(f"needs a CrowdNav-v0 env, got {type(base).__name__}")
    return base


def _path_direction(field: DistanceField, goal: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Geodesic path direction at points (N, 2); straight at the goal where the field has none."""
    direction = field.direction_at(points)
    missing = ~direction.any(axis=1)
    direction[missing] = goal - points[missing]
    return direction


def _steer(error: np.ndarray) -> np.ndarray:
    """FORWARD when roughly aligned, else turn in place towards the target heading."""
    turn = np.where(error > 0, Action.LEFT, Action.RIGHT)
    return np.where(np.abs(error) <= _ALIGNED, Action.FORWARD, turn)


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


class ForwardGreedyPolicy:
    """Heads for the goal along the geodesic path, turning in place when off it; ignores humans."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        self.env = _unwrapped(env)

    def __call__(self, observation: Any = None) -> int:
        env = self.env
        position = env.robot_position()[None]
        direction = _path_direction(env.distance_field, env.goal, position)[0]
        error = _wrap(np.array(math.atan2(direction[1], direction[0]) - float(env.state.yaw[0])))
        return int(_steer(error))


_STANDING_BERTH = 0.08  # m, to a standing human (the default berth)


class CrowdNavExpert:
    """Model-predictive expert over closed-loop candidate manoeuvres, with privileged foresight.

    Every step it

    1. **predicts the humans** `horizon` steps ahead with a copy of the env's own social-force
       crowd (routes, waypoint switching, timed crossers' start delays, human-human avoidance;
       attentive humans see the robot going on at its current velocity), so it knows where an
       inattentive walker will walk, not only where it is heading now;
    2. **plans around standing humans**: its path field is the goal's geodesic field with a disc
       round every standing human blocked (recomputed when one is pushed off its spot; the plain
       field when that cuts the robot off), so going round someone is the path, not a detour;
    3. **simulates candidate manoeuvres** with the robot's kinematics — follow the path; wait a
       few steps, then follow it; head off at a fixed angle to the path for a while (to step
       aside or let someone pass), then follow it; stand still — as action sequences;
    4. **scores them**: a manoeuvre is *safe* when its clearance to every predicted human stays
       above that human's berth (small for standing people, larger for walkers, larger still for
       inattentive ones, who will not yield; a moving human's berth shrinks with look-ahead
       time, as the prediction grows uncertain and the plan is redone every step) and it does
       no more than graze a wall. It takes the safe one that ends closest to the goal along the
       path field (a graze costs), carrying on with last step's plan — a candidate of its own —
       unless another gains clearly more (hysteresis: no dithering, and a wait once begun ends),
       or, when none is safe, the one with the largest worst-case margin (the best escape).

    It acts only through the four discrete actions and is deterministic. It knows where everyone
    is and will be, so its success rate is a ceiling, not a baseline.

    :param horizon: look-ahead in steps (0.25 s each).
    :param keep_distance: berth to walking humans over the next step (m, surface to surface).
    :param standing_berth: berth to standing humans (m); a demonstrator with a personal-space
        preference (the mining corpus, :mod:`evoplan_gym.mining.collect`) keeps a larger one.
    """

    _INATTENTIVE_EXTRA = 0.15  # m, added to the berth of humans who ignore the robot
    _RELAX = 0.04  # m per step of look-ahead by which a moving human's berth shrinks
    _GRAZE = 0.08  # m of overlap with a wall that is still safe (the physics just blocks)
    _GRAZE_COST = 5.0  # m of progress one metre of wall overlap costs
    _BLOCK = 0.3  # m, extra radius of the disc blocked round a standing human in the path field
    _MOVED = 0.15  # m a standing human must be pushed before the path field is redone
    _STICK = 0.3  # m more progress another manoeuvre needs to replace last step's

    def __init__(
        self,
        env: gym.Env[Any, Any],
        *,
        horizon: int = 16,
        keep_distance: float = 0.35,
        standing_berth: float = _STANDING_BERTH,
    ) -> None:
        self.env = _unwrapped(env)
        self.horizon = horizon
        self.keep_distance = keep_distance
        self.standing_berth = standing_berth
        # (steps to wait, heading offset from the path in degrees, steps to hold it)
        self.manoeuvres: list[tuple[int, float, int]] = [(w, 0.0, 0) for w in (0, 2, 4, 8)]
        for offset in (-90, -60, -30, 30, 60, 90, 180):
            self.manoeuvres += [(0, float(offset), hold) for hold in (4, 8, horizon)]
        self.manoeuvres.append((horizon, 0.0, 0))  # stand still throughout
        self._episode: object = None
        self._plan = np.full(horizon, -1)  # the actions chosen last step, -1 for none
        self._field: DistanceField | None = None
        self._blocked_at = np.empty((0, 2))

    # ------------------------------------------------------------------ the path field
    def _path_field(self, standing: np.ndarray, positions: np.ndarray) -> DistanceField:
        """The goal's field with standing humans blocked, redone only when one has moved."""
        env = self.env
        spots = positions[standing]
        if self._field is not None and len(spots) == len(self._blocked_at):
            moved = np.hypot(*(spots - self._blocked_at).T)
            if not (moved > self._MOVED).any():
                return self._field
        base = env.distance_field
        grid = base.grid
        centres = grid.cell_centres(*np.indices(grid.shape))
        free = grid.free.copy()
        for spot, radius in zip(spots, env.humans_radius[standing], strict=True):
            reach = radius + env.limits.radius + self._BLOCK
            if np.hypot(*(env.goal - spot)) > reach + grid.resolution:  # never block the goal
                free &= np.hypot(*(centres - spot).transpose(2, 0, 1)) > reach
        field = dataclasses.replace(grid, free=free).distance_field(env.goal)
        if not math.isfinite(float(field.distance_at(env.robot_position()))):
            field = base  # cut off from the goal by standing people: plan as if they were not
        self._field, self._blocked_at = field, spots
        return field

    # ------------------------------------------------------------------ predictions
    def _predict_humans(self) -> np.ndarray:
        """Human positions at the end of each of the next `horizon` steps, (K, H, 2)."""
        env = self.env
        crowd = copy.deepcopy(env.crowd)  # the model advances its waypoints in place
        pos, vel = env.human_states()
        step_s = env.limits.step_s
        robot = env.robot_position()
        yaw, speed = float(env.state.yaw[0]), float(env.state.speed[0])
        robot_vel = speed * np.array([[math.cos(yaw), math.sin(yaw)]])
        future = np.empty((self.horizon, *pos.shape))
        for step in range(self.horizon):
            if env.config.human_motion == "social_force" and len(pos):
                where = (robot + step * step_s * robot_vel[0])[None]
                vel = crowd.desired_velocities(
                    pos, vel, where, robot_vel, env.limits.radius, dt=step_s
                )
                vel[env._start_delay_s > (env.steps + step) * step_s] = 0.0
            else:
                vel = np.zeros_like(pos)
            pos = pos + step_s * vel
            future[step] = pos
        return future

    def _sequences(self, field: DistanceField) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Closed-loop simulation of every manoeuvre, and of the rest of last step's plan (row
        0: its remaining actions, then the path): their actions (N, K) and robot rollout."""
        env = self.env
        k = self.horizon
        manoeuvres = [(0, 0.0, 0), *self.manoeuvres]
        n = len(manoeuvres)
        waits = np.array([w for w, _, _ in manoeuvres])
        offsets = np.radians([a for _, a, _ in manoeuvres])
        holds = np.array([h for _, _, h in manoeuvres])
        fixed = np.full((n, k), -1)  # -1: the manoeuvre's rule decides
        fixed[0, : k - 1] = self._plan[1:]
        here = env.robot_position()[None]
        path_yaw = float(np.arctan2(*_path_direction(field, env.goal, here)[0, ::-1]))
        fields = RobotState.__dataclass_fields__
        state = RobotState(*(np.repeat(getattr(env.state, f), n) for f in fields))
        actions = np.zeros((n, k), dtype=np.int64)
        for step in range(k):
            direction = _path_direction(field, env.goal, np.stack([state.x, state.y], axis=1))
            follow = np.arctan2(direction[:, 1], direction[:, 0])
            target = np.where(step < holds, path_yaw + offsets, follow)
            act = np.where(step < waits, Action.STOP, _steer(_wrap(target - state.yaw)))
            actions[:, step] = np.where(fixed[:, step] >= 0, fixed[:, step], act)
            end = rollout(env.limits, state, actions[:, step : step + 1])
            state = RobotState(*(end[f][:, 0] for f in fields))
        return actions, env.predict_robot(actions)

    # ------------------------------------------------------------------ the decision
    def evaluate(self) -> dict[str, np.ndarray]:
        """Every candidate of this step: ``actions`` (N, K), ``margin`` (its worst clearance to
        a human less that human's berth, m), ``wall_margin`` (m) and ``remaining`` (path-field
        distance to the goal where it ends plus a cost for grazing walls, m); row 0 carries on
        with last step's plan."""
        env = self.env
        if env.episode is not self._episode or env.steps == 0:
            self._episode, self._field = env.episode, None
            self._plan = np.full(self.horizon, -1)
        future = self._predict_humans()  # (K, H, 2)
        pos, _ = env.human_states()
        standing = env.crowd.waypoint_counts == 0
        field = self._path_field(standing, pos)
        actions, roll = self._sequences(field)
        robot = np.stack([roll["x"], roll["y"]], axis=-1)  # (N, K, 2)

        gap = robot[:, :, None, :] - future[None]
        clearance = np.hypot(gap[..., 0], gap[..., 1]) - env.humans_radius - env.limits.radius
        berth = np.where(standing, self.standing_berth, self.keep_distance)
        berth = berth + np.where(env.humans_attentive, 0.0, self._INATTENTIVE_EXTRA)
        # Standing people stay put; predictions of the others grow less certain with time.
        relax = self._RELAX * np.arange(self.horizon)[None, :, None] * ~standing
        margin = (clearance + relax - berth).min(axis=(1, 2), initial=np.inf)

        surface = env.limits.radius + WALL_RADIUS
        walls = segment_distances(robot, env.layout.segments).min(axis=1) - surface
        here = float(segment_distances(env.robot_position(), env.layout.segments)) - surface
        wall_margin = walls - min(0.0, here) + self._GRAZE  # pressed to a wall: no worse
        remaining = field.distance_at(robot[:, -1])
        remaining = np.where(np.isfinite(remaining), remaining, 1e3)
        remaining = remaining + self._GRAZE_COST * np.maximum(0.0, -walls)
        return {
            "actions": actions,
            "margin": margin,
            "wall_margin": wall_margin,
            "remaining": remaining,
        }

    def __call__(self, observation: Any = None) -> int:
        plan = self.evaluate()
        margin, wall_margin = plan["margin"], plan["wall_margin"]
        safe = (margin >= 0) & (wall_margin >= 0)
        if safe.any():
            score = np.where(safe, plan["remaining"], np.inf)
            best = int(np.argmin(score))
            if safe[0] and score[0] <= score[best] + self._STICK:
                best = 0  # carry on with last step's plan
        else:
            best = int(np.argmax(np.minimum(margin, 1.0) + np.minimum(wall_margin, 0.0)))
        self._plan = plan["actions"][best]
        return int(self._plan[0])
