"""multi_crowdnav_v0: several robots with their own goals in one CrowdNav world (PettingZoo).

The world is CrowdNav-v0's, built from the same modules: the layouts and episodes, the
social-force crowd (which now yields to every robot), the differential-drive kinematics, and the
sensing kernels, all called once for every robot at a time. Each agent (``robot_0`` ...) has
CrowdNav-v0's observation and action spaces (other robots show in the human-range rays, as the
discs they are), its own reward terms, termination and episode metrics, and reports every
CrowdNav signal in ``infos[agent]["signals"]``, with the same definitions (``ped_*`` are humans
only) plus two robot-robot signals:

- ``robot_clearance``: surface to surface to the nearest other robot still running (m, capped at
  ``sensing.sensor_range``);
- ``robot_ttc``: time to touching another robot at the current velocities (s, capped at
  ``sensing.ttc_cap``).

Example::

    from evoplan_gym.envs import multi_crowdnav_v0

    env = multi_crowdnav_v0.parallel_env(num_robots=4, config={"num_humans": 20})
    observations, infos = env.reset(seed=0)
    while env.agents:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)

An agent leaves ``env.agents`` on reaching its goal or touching a human or another robot (its
body is then taken off the floor: it blocks no one), or when the episode is truncated. Episodes
are the CrowdNav split's, with more robots drawn per episode
(:mod:`~evoplan_gym.envs.multi_crowdnav.episodes`); ``reset(options={"episode_id": ...})`` picks
one, ``{"episode": MultiEpisode(...)}`` scripts one, else the seed draws one.
:meth:`MultiCrowdNavEnv.predict_signals` is the per-agent model a shield looks ahead with:
constant-velocity humans, the agent's analytic rollout (sliding along walls as CrowdNav-v0's
predictor does), and the other robots at constant velocity or, when given, under their
already-chosen plans.
"""

from __future__ import annotations

import functools
import math
import operator
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium
import numba as nb
import numpy as np
import pymunk
import pymunk.batch
from gymnasium import spaces

from evoplan_gym.config import to_dict, with_overrides
from evoplan_gym.envs.crowdnav.env import (
    _HALL_ZONES,
    _HUMAN,
    _ROBOT,
    _WALL,
    CrowdNavConfig,
    _distance_field,
    _resized_humans,
    crowd_future,
    dict_observation,
    make_crowd,
    make_space,
    rollout_signals,
)
from evoplan_gym.envs.crowdnav.env import observation_space as crowdnav_observation_space
from evoplan_gym.envs.crowdnav.episodes import EpisodeSet, load_split, world
from evoplan_gym.envs.crowdnav.layout import WALL_RADIUS
from evoplan_gym.envs.crowdnav.navgrid import DistanceFields
from evoplan_gym.envs.crowdnav.robot import (
    Action,
    RobotState,
    WallContact,
    rollout,
    step_profiles,
)
from evoplan_gym.envs.crowdnav.sensing import SIGNAL_NAMES, StaticScene, kinematic_signals
from evoplan_gym.envs.multi_crowdnav.episodes import MultiEpisode, multi_episode
from evoplan_gym.extras import require

# At the top, as extras.py has it for glue useless without its extra: a clear error naming it.
_pettingzoo = require("pettingzoo", "multiagent", "the multi-robot env multi_crowdnav_v0")

__all__ = ["ROBOT_SIGNALS", "SIGNAL_NAMES_MULTI", "MultiCrowdNavEnv"]

#: The robot-robot signals added to CrowdNav's.
ROBOT_SIGNALS = ("robot_clearance", "robot_ttc")
#: Every signal of ``infos[agent]["signals"]``, in order.
SIGNAL_NAMES_MULTI = (*SIGNAL_NAMES, *ROBOT_SIGNALS)
_OFF_FLOOR = pymunk.ShapeFilter(categories=0, mask=0)  # a finished robot collides with nothing
# The Body properties called directly in the sub-step loop: pymunk routes every attribute set
# through a Python-level __setattr__ (a typing helper) that doubles the cost of a set.
_BODY = vars(pymunk.Body)
_get_angle: Callable[[pymunk.Body], float] = _BODY["angle"].fget
_set_velocity: Callable[[pymunk.Body, tuple[float, float]], None] = _BODY["velocity"].fset
_set_angular_velocity: Callable[[pymunk.Body, float], None] = _BODY["angular_velocity"].fset


_F2 = nb.types.Array(nb.float64, 2, "A", readonly=True)
_F3 = nb.types.Array(nb.float64, 3, "A", readonly=True)


@nb.njit((_F2, _F2, _F3, _F3, nb.float64, nb.float64, nb.float64), cache=True)
def _robot_signals(pos, vel, others_pos, others_vel, radius, cap, ttc_cap):
    """Rows (robot_clearance, robot_ttc) (2, M); see `robot_signals`."""
    m_count, r_count = others_pos.shape[0], others_pos.shape[1]
    out = np.empty((2, m_count))
    reach = 2.0 * radius
    for m in range(m_count):
        clearance, ttc = cap, ttc_cap
        for r in range(r_count):
            dx, dy = others_pos[m, r, 0] - pos[m, 0], others_pos[m, r, 1] - pos[m, 1]
            centre = math.sqrt(dx * dx + dy * dy)
            clearance = min(clearance, min(centre - reach, cap))
            rx, ry = others_vel[m, r, 0] - vel[m, 0], others_vel[m, r, 1] - vel[m, 1]
            closing = -(dx * rx + dy * ry)
            gap2 = centre * centre - reach * reach
            rel2 = rx * rx + ry * ry
            disc = closing * closing - rel2 * gap2
            if gap2 <= 0.0:
                ttc = 0.0
            elif closing > 0.0 and disc >= 0.0 and rel2 > 0.0:
                ttc = min(ttc, (closing - math.sqrt(disc)) / rel2)
        out[0, m], out[1, m] = clearance, ttc
    return out


def robot_signals(
    pos: np.ndarray,
    vel: np.ndarray,
    others_pos: np.ndarray,
    others_vel: np.ndarray,
    radius: float,
    cap: float,
    ttc_cap: float,
) -> dict[str, np.ndarray]:
    """``robot_clearance`` and ``robot_ttc`` of M poses ``pos``/``vel`` (M, 2) among the other
    robots ``others_pos``/``others_vel`` (M, R, 2), each (M,); the ttc is ``ped_ttc``'s rule
    (first touch of two discs at constant velocities, 0 when touching), capped at ``ttc_cap``."""
    rows = _robot_signals(
        np.asarray(pos, np.float64),
        np.asarray(vel, np.float64),
        np.asarray(others_pos, np.float64).reshape(len(pos), -1, 2),
        np.asarray(others_vel, np.float64).reshape(len(pos), -1, 2),
        float(radius),
        float(cap),
        float(ttc_cap),
    )
    return dict(zip(ROBOT_SIGNALS, rows, strict=True))


@dataclass
class _Tally:
    """One robot's running episode metrics."""

    wall_contacts: int = 0
    path_length: float = 0.0
    min_clearance: float = math.inf
    min_robot_clearance: float = math.inf
    zones: list[int] = field(default_factory=lambda: [0, 0, 0])  # ticks in Hall's zones
    p_int: float = 0.0
    ticks: int = 0


@functools.lru_cache(maxsize=64)
def _other_columns(m: int) -> np.ndarray:
    """``(m, m - 1)``: row k lists every index of ``range(m)`` but k, in order."""
    return np.array([[j for j in range(m) if j != k] for k in range(m)], np.int64).reshape(m, -1)


class MultiCrowdNavEnv(_pettingzoo.ParallelEnv):  # type: ignore[name-defined]
    """N robots in one CrowdNav world; see the module docstring.

    :param num_robots: how many robots (agents ``robot_0`` ... ``robot_{N-1}``).
    :param config: CrowdNav-v0 settings (:class:`~evoplan_gym.envs.crowdnav.env.CrowdNavConfig`,
        nested dicts merge), shared by every robot; ``observation: "dict"`` gives each robot
        CrowdNav-v0's dict (its own pose and goal; ``humans`` are the humans, the other robots
        show in the vector's rays).
    :param render_mode: ``"rgb_array"`` (a top-down frame) or ``None``.
    """

    metadata = {  # noqa: RUF012
        "name": "multi_crowdnav_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 4,
        "is_parallelizable": True,
    }
    safe_action = int(Action.STOP)
    signal_names = SIGNAL_NAMES_MULTI

    def __init__(
        self,
        num_robots: int = 4,
        config: dict[str, Any] | None = None,
        render_mode: str | None = None,
    ) -> None:
        if isinstance(num_robots, bool) or not isinstance(num_robots, int) or num_robots < 1:
            raise ValueError(f"num_robots must be an int >= 1, got {num_robots!r}")
        self.config: CrowdNavConfig = with_overrides(CrowdNavConfig, config)
        if render_mode is not None and render_mode != "rgb_array":
            raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.num_robots = num_robots
        self.limits = self.config.robot
        self.possible_agents = [f"robot_{i}" for i in range(num_robots)]
        self.agents: list[str] = []
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}
        self._cmd_yaw_rates = self.limits.commands(np.arange(4))[1]  # of each action
        self.observation_spaces = {
            a: crowdnav_observation_space(self.config) for a in self.possible_agents
        }
        self.action_spaces = {a: spaces.Discrete(4) for a in self.possible_agents}
        self.episodes: EpisodeSet = load_split(self.config.split)
        self.episode: MultiEpisode | None = None
        self._np_random, _ = gymnasium.utils.seeding.np_random(None)

    @staticmethod
    def default_config() -> dict[str, Any]:
        """CrowdNav-v0's settings with their defaults, as a plain dict."""
        return to_dict(CrowdNavConfig())

    def observation_space(self, agent: str) -> spaces.Space[Any]:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space[Any]:
        return self.action_spaces[agent]

    @property
    def episode_ids(self) -> tuple[str, ...]:
        """The seeded episode list: the CrowdNav split's IDs."""
        return self.episodes.ids

    # ------------------------------------------------------------------ episode set-up
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
        """Start an episode: ``options["episode_id"]`` of the split, or ``options["episode"]``
        (a :class:`~.episodes.MultiEpisode` with one start per robot, e.g. a scripted scenario;
        its episode's humans as they are), else one drawn by the seed."""
        if seed is not None:
            self._np_random, _ = gymnasium.utils.seeding.np_random(seed)
        options = options or {}
        unknown = set(options) - {"episode_id", "episode"}
        if unknown:  # warned, not refused: PettingZoo's API test passes an arbitrary option
            warnings.warn(
                f"reset: ignoring unknown option(s) {sorted(unknown)}; valid: 'episode_id', "
                "'episode'",
                stacklevel=2,
            )
        if "episode" in options:
            scripted = options["episode"]
            if not isinstance(scripted, MultiEpisode):
                raise TypeError(
                    f"options['episode'] must be a MultiEpisode, got {type(scripted).__name__}"
                )
            if len(scripted.starts) != self.num_robots or len(scripted.goals) != self.num_robots:
                raise ValueError(
                    f"options['episode'] has {len(scripted.starts)} starts and "
                    f"{len(scripted.goals)} goals; this env has num_robots={self.num_robots}"
                )
            base, humans = scripted.episode, scripted.episode.humans
            self.episode = scripted
        else:
            if "episode_id" in options:
                base = self.episodes[options["episode_id"]]
            else:
                base = self.episodes.sample(self._np_random)
            humans = base.humans
            if self.config.num_humans is not None:
                humans = _resized_humans(base, self.config.num_humans)
            self.episode = multi_episode(base, self.num_robots, humans)
        self.layout = world(base.layout_id, base.layout_seed)[0]
        self.goals = np.array(self.episode.goals, dtype=np.float64)
        self.fields = [
            _distance_field(base.layout_id, base.layout_seed, (g[0], g[1]))
            for g in self.episode.goals
        ]
        self._fields = DistanceFields.of(self.fields)  # every robot's progress in one call
        self.scene = StaticScene(
            self.layout.segments,
            wall_radius=WALL_RADIUS,
            robot_radius=self.limits.radius,
            sensing=self.config.sensing,
        )
        self._build_world(humans)
        n = self.num_robots
        self.state = RobotState.at_rest(np.array(self.episode.starts))  # written in place
        self.agents = list(self.possible_agents)
        self.live = np.ones(n, dtype=bool)
        self.steps = 0
        self._contact: list[tuple[str, float] | None] = [None] * n
        self._touching_walls = np.zeros(n, dtype=np.int64)
        self._new_wall_contacts = np.zeros(n, dtype=np.int64)
        self._wall_touched = np.zeros(n, dtype=bool)  # touched a wall during this step
        self._metrics = [_Tally() for _ in range(n)]
        positions = self._positions()
        self._geodesic = [float(self.fields[i].distance_at(positions[i])) for i in range(n)]
        zeros = np.zeros(n)
        signals = self._signals(np.arange(n), zeros, zeros, zeros)
        infos = {}
        for i, agent in enumerate(self.possible_agents):
            self._account_tick(i, signals[i])
            infos[agent] = {"signals": signals[i], "episode_id": self.episode.episode_id}
        return self._observations(np.arange(n)), infos

    def _build_world(self, humans: Sequence[Any]) -> None:
        assert self.episode is not None
        self.crowd, self.humans_attentive, self.humans_radius, self._start_delay_s = make_crowd(
            humans,
            self.episode.episode.seed,
            self.layout.segments,
            self.config.inattentive_fraction,
            self.config.social_force,
        )
        space, bodies, discs = make_space(self.layout.segments, humans)
        self._human_shapes: set[pymunk.Shape] = set(discs)
        assert self.episode is not None
        self.robots: list[pymunk.Body] = []
        self._robot_shapes: list[pymunk.Circle] = []
        self._robot_of: dict[pymunk.Shape, int] = {}
        for i, start in enumerate(self.episode.starts):
            robot = pymunk.Body(50.0, math.inf)  # rows H..H+N-1 of the bulk buffers
            robot.position = start[:2]
            robot.angle = start[2]
            disc = pymunk.Circle(robot, self.limits.radius)
            disc.collision_type = _ROBOT
            space.add(robot, disc)
            self.robots.append(robot)
            self._robot_shapes.append(disc)
            self._robot_of[disc] = i
            bodies.append(robot)
        space.on_collision(_ROBOT, _HUMAN, begin=self._on_robot_human)
        space.on_collision(_ROBOT, _ROBOT, begin=self._on_robot_robot)
        space.on_collision(_ROBOT, _WALL, begin=self._on_wall_begin, separate=self._on_wall_end)
        self.space = space
        self._walls = WallContact.of(self.layout.segments, WALL_RADIUS, self.limits.radius, space)
        self._buffer = pymunk.batch.Buffer()
        pymunk.batch.get_space_bodies(space, pymunk.batch.BodyFields.BODY_ID, self._buffer)
        ids = np.frombuffer(self._buffer.int_buf(), dtype=np.uint64)
        if ids[: len(bodies)].tolist() != [body.id for body in bodies]:
            raise RuntimeError("pymunk.batch returned bodies out of insertion order")
        self._bulk = np.zeros((len(ids), 4))
        self._h = len(humans)
        self.bodies = self._bulk[: self._h + self.num_robots]  # humans' rows, then the robots'
        self._velocities = np.zeros((len(ids), 2))
        self._seen: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._write_buffer = pymunk.batch.Buffer()
        self._read_bodies()

    # ------------------------------------------------------------------ physics callbacks
    def _on_robot_human(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        for shape in arbiter.shapes:
            i = self._robot_of.get(shape)
            if i is not None and self._contact[i] is None:
                self._contact[i] = ("human", float(abs(self.robots[i].velocity)))

    def _on_robot_robot(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        for shape in arbiter.shapes:
            i = self._robot_of[shape]
            if self._contact[i] is None:
                self._contact[i] = ("robot", float(abs(self.robots[i].velocity)))

    def _on_wall_begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        i = next(self._robot_of[s] for s in arbiter.shapes if s in self._robot_of)
        self._wall_touched[i] = True
        if self._touching_walls[i] == 0:
            self._metrics[i].wall_contacts += 1
            self._new_wall_contacts[i] += 1
        self._touching_walls[i] += 1

    def _on_wall_end(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        if space is not self.space:  # a previous episode's space, separating as it is freed
            return
        i = next(self._robot_of[s] for s in arbiter.shapes if s in self._robot_of)
        self._touching_walls[i] = max(0, self._touching_walls[i] - 1)

    # ------------------------------------------------------------------ stepping
    def _read_bodies(self) -> None:
        self._buffer.clear()
        fields = pymunk.batch.BodyFields.POSITION | pymunk.batch.BodyFields.VELOCITY
        pymunk.batch.get_space_bodies(self.space, fields, self._buffer)
        self._bulk[:] = np.frombuffer(self._buffer.float_buf(), dtype=np.float64).reshape(-1, 4)

    def _positions(self) -> np.ndarray:
        return np.stack([self.state.x, self.state.y], axis=1)

    def _action(self, agent: str, actions: Mapping[str, Any]) -> int:
        if agent not in actions:
            raise ValueError(f"step: no action for live agent {agent!r}; give one for each agent")
        action = actions[agent]
        try:
            index = operator.index(action)
        except TypeError:
            index = int(np.asarray(action).reshape(-1)[0]) if np.size(action) == 1 else -1
        if not 0 <= index < 4:
            raise ValueError(
                f"actions[{agent!r}] must be an int in 0..3 (STOP/FORWARD/LEFT/RIGHT), "
                f"got {action!r}"
            )
        return index

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, Any],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        if self.episode is None or not self.agents:
            raise RuntimeError("call reset() before step() (every agent is done)")
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise ValueError(f"step: actions for agents not running: {sorted(unknown)}")
        live = np.array([self._index[a] for a in self.agents])
        chosen = np.array([self._action(a, actions) for a in self.agents])
        limits, state = self.limits, self.state
        profiles = step_profiles(limits, state.speed[live], state.yaw_rate[live], chosen)
        h = self._h
        bodies = self.bodies
        robot_rows = bodies[h + live]
        if self.config.human_motion == "social_force" and h:
            self._velocities[:h] = self.crowd.desired_velocities(
                bodies[:h, :2],
                bodies[:h, 2:],
                robot_rows[:, :2],
                robot_rows[:, 2:],
                limits.radius,
                dt=limits.step_s,
            )
            waiting = self._start_delay_s > self.steps * limits.step_s
            self._velocities[:h][waiting] = 0.0
        else:
            self._velocities[:h] = 0.0
        self._write_buffer.set_float_buf(self._velocities)
        pymunk.batch.set_space_bodies(
            self.space, pymunk.batch.BodyFields.VELOCITY, self._write_buffer
        )
        self._wall_touched[:] = self._touching_walls > 0
        self._new_wall_contacts[:] = 0
        indices = live.tolist()
        robots = [self.robots[i] for i in indices]
        starts = robot_rows[:, :2].tolist()
        headings = [0.0] * len(indices)
        speeds, turns = zip(*profiles.tolist(), strict=True)
        contact = self._contact
        dt = limits.dt
        for sub in range(limits.substeps):
            # Each robot's wheel command along its heading at the sub-step's start (a robot in
            # contact stands still); pymunk keeps what contacts did to every other body.
            for k, robot in enumerate(robots):
                if contact[indices[k]] is not None:
                    _set_velocity(robot, (0.0, 0.0))
                    _set_angular_velocity(robot, 0.0)
                    continue
                headings[k] = heading = _get_angle(robot)
                speed = speeds[k][sub]
                _set_velocity(robot, (speed * math.cos(heading), speed * math.sin(heading)))
                _set_angular_velocity(robot, turns[k][sub])
            self.space.step(dt)
        self._read_bodies()

        n = len(live)
        accel, jerk = np.empty(n), np.empty(n)
        end_rows = self.bodies[h + live]
        ends = end_rows.tolist()  # x, y, vx, vy of each robot after the step
        geodesics = self._fields.distance_at(live, end_rows[:, :2]).tolist()
        touched = self._wall_touched[live].tolist()
        for k, i in enumerate(indices):
            x, y, vx, vy = ends[k]
            end_speed = speeds[k][-1]
            if touched[k]:  # blocked: what the robot really did, not its wheel command
                heading = headings[k]
                measured = vx * math.cos(heading) + vy * math.sin(heading)
                end_speed = min(end_speed, max(0.0, measured))
            accel[k] = (end_speed - float(state.speed[i])) / limits.step_s
            jerk[k] = (accel[k] - float(state.accel[i])) / limits.step_s
            state.x[i], state.y[i] = x, y
            state.yaw[i], state.speed[i] = robots[k].angle, end_speed
            state.yaw_rate[i], state.accel[i] = turns[k][-1], accel[k]
            start = starts[k]
            self._metrics[i].path_length += math.sqrt((x - start[0]) ** 2 + (y - start[1]) ** 2)
        self.steps += 1
        signals = self._signals(live, accel, jerk, self._cmd_yaw_rates[chosen])

        weights = self.config.reward
        rewards: dict[str, float] = {}
        terminations: dict[str, bool] = {}
        truncations: dict[str, bool] = {}
        infos: dict[str, dict[str, Any]] = {}
        done = []
        goals = self.goals[live].tolist()
        new_wall_contacts = self._new_wall_contacts[live].tolist()
        for k, i in enumerate(indices):
            agent = self.possible_agents[i]
            self._account_tick(i, signals[k])
            x, y = ends[k][:2]
            geodesic = geodesics[k]
            progress = self._geodesic[i] - geodesic if math.isfinite(geodesic) else 0.0
            if math.isfinite(geodesic):
                self._geodesic[i] = geodesic
            to_goal = math.hypot(x - goals[k][0], y - goals[k][1])
            reached = to_goal <= self.config.goal_radius
            contact = self._contact[i]
            collided = contact is not None
            terms = {
                "progress": weights.progress * progress,
                "success": weights.success * reached,
                "collision": weights.collision * collided,
                "wall_contact": weights.wall_contact * new_wall_contacts[k],
                "step": weights.step,
            }
            terminated = bool(reached or collided)
            truncated = not terminated and self.steps >= self.config.max_episode_steps
            info: dict[str, Any] = {"signals": signals[k], "rewards": terms}
            if contact is not None:
                info["collision_with"] = contact[0]
            if terminated or truncated:
                info["episode_metrics"] = self._episode_metrics(i, reached)
                done.append(i)
            rewards[agent] = float(sum(terms.values()))
            terminations[agent], truncations[agent], infos[agent] = terminated, truncated, info
        observations = self._observations(live)
        for i in done:
            self._take_off(i)
        return observations, rewards, terminations, truncations, infos

    def _take_off(self, i: int) -> None:
        """Robot ``i`` is done: it leaves the agents and the floor (it collides with nothing)."""
        self.live[i] = False
        self.agents.remove(self.possible_agents[i])
        robot = self.robots[i]
        robot.velocity, robot.angular_velocity = (0.0, 0.0), 0.0
        self._robot_shapes[i].filter = _OFF_FLOOR
        self.space.reindex_shapes_for_body(robot)

    def _account_tick(self, i: int, signals: Mapping[str, float]) -> None:
        tally = self._metrics[i]
        clearance = signals["ped_clearance"]
        tally.min_clearance = min(tally.min_clearance, clearance)
        tally.min_robot_clearance = min(tally.min_robot_clearance, signals["robot_clearance"])
        for z, zone in enumerate(_HALL_ZONES):
            tally.zones[z] += clearance < zone
        tally.p_int += max(0.0, 1.2 - clearance)
        tally.ticks += 1

    def _episode_metrics(self, i: int, success: bool) -> dict[str, Any]:
        """CrowdNav-v0's per-episode metrics, with what the robot collided with."""
        tally = self._metrics[i]
        contact = self._contact[i]
        intimate, personal, social = (count / tally.ticks for count in tally.zones)
        return {
            "success": bool(success),
            "collision": contact is not None,
            "collision_with": None if contact is None else contact[0],
            "human_collision": contact is not None and contact[0] == "human",
            "robot_collision": contact is not None and contact[0] == "robot",
            "wall_contacts": tally.wall_contacts,
            "path_length": tally.path_length,
            "time": self.steps * self.limits.step_s,
            "min_clearance": tally.min_clearance,
            "min_robot_clearance": tally.min_robot_clearance,
            "intimate_frac": intimate,
            "personal_frac": personal,
            "social_frac": social,
            "p_int": tally.p_int,
        }

    # ------------------------------------------------------------------ signals and observations
    def _others(self, i: int) -> np.ndarray:
        """Indices of the running robots other than ``i``."""
        others = np.flatnonzero(self.live)
        return others[others != i]

    def _signals(
        self, robots: np.ndarray, accel: np.ndarray, jerk: np.ndarray, cmd_yaw_rate: np.ndarray
    ) -> list[dict[str, float]]:
        """Every signal of each robot in ``robots`` (the measured state)."""
        state, h, m = self.state, self._h, len(robots)
        pos = np.empty((m, 2))
        pos[:, 0], pos[:, 1] = state.x[robots], state.y[robots]
        yaw, speed = state.yaw[robots], state.speed[robots]
        world = self.scene.signals(pos, yaw, speed, *self._humans_seen(m), self.humans_radius)
        own = kinematic_signals(
            self.limits, speed, state.yaw_rate[robots], accel, jerk, cmd_yaw_rate
        )
        vel = np.empty((m, 2))
        vel[:, 0], vel[:, 1] = speed * np.cos(yaw), speed * np.sin(yaw)
        others = self.bodies[(h + robots)[_other_columns(m)]]  # (m, m - 1, 4)
        sensing = self.config.sensing
        pair = _robot_signals(
            pos,
            vel,
            others[..., :2],
            others[..., 2:],
            self.limits.radius,
            sensing.sensor_range,
            sensing.ttc_cap,
        )
        names = (*own, *world, *ROBOT_SIGNALS)  # SIGNAL_NAMES_MULTI's order
        table = np.array([*own.values(), *world.values(), *pair]).T.tolist()
        return [dict(zip(names, row, strict=True)) for row in table]

    def _humans_seen(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        """The humans' positions and velocities (m, H, 2) as m robots see them: read-only
        views of the body buffer (refreshed in place each step), made once per episode."""
        views = self._seen.get(m)
        if views is None:
            humans = self.bodies[None, : self._h]
            shape = (m, self._h, 2)
            views = np.broadcast_to(humans[..., :2], shape), np.broadcast_to(humans[..., 2:], shape)
            self._seen[m] = views
        return views

    def _observations(self, robots: np.ndarray) -> dict[str, Any]:
        """Each robot's CrowdNav-v0 vector, all from one kernel call, each robot seeing the
        humans and the other robots ``robots`` (not its own disc)."""
        state, h, m = self.state, self._h, len(robots)
        discs = np.concatenate([self.bodies[:h, :2], self.bodies[h + robots, :2]])
        radii = np.concatenate([self.humans_radius, np.full(m, self.limits.radius)])
        vectors = self.scene.observation_vectors(
            np.stack([state.x[robots], state.y[robots]], axis=1),
            state.yaw[robots],
            state.speed[robots],
            state.yaw_rate[robots],
            self.goals[robots],
            discs,
            radii,
            h + np.arange(m),
            goal_scale=self.config.goal_distance_scale,
            cruise_speed=self.limits.cruise_speed,
            turn_rate=self.limits.turn_rate,
        )
        agents = [self.possible_agents[i] for i in robots.tolist()]
        if self.config.observation == "vector":
            return dict(zip(agents, vectors, strict=True))
        humans = self.bodies[:h]
        return {
            agent: dict_observation(
                vectors[k],
                [state.x[i], state.y[i], state.yaw[i], state.speed[i], state.yaw_rate[i]],
                self.goals[i],
                humans,
                self.humans_radius,
            )
            for k, (agent, i) in enumerate(zip(agents, robots.tolist(), strict=True))
        }

    # ------------------------------------------------------------------ the predictive model
    def _rollout(self, robot: int, actions: np.ndarray) -> dict[str, np.ndarray]:
        """Analytic rollout of robot ``robot`` under each row of ``actions`` (N, K), sliding
        along the walls as pymunk's contact makes it (CrowdNav-v0's predictor's rule)."""
        state, n = self.state, len(actions)
        start = RobotState(
            *(np.repeat(getattr(state, f)[robot], n) for f in RobotState.__dataclass_fields__)
        )
        return rollout(self.limits, start, actions, self._walls, self._touching_walls[robot] > 0)

    def predict_signals(
        self,
        agent: str,
        actions: np.ndarray,
        plans: Mapping[str, Sequence[int]] | None = None,
        reactive: bool = False,
    ) -> dict[str, np.ndarray]:
        """Every signal of ``agent`` over the next K steps of each of its plans ``actions``
        (N, K), as :meth:`CrowdNavEnv.predict_signals` does for one robot.

        :param plans: agent -> the K-step plan another running robot is known to follow (a
            higher-priority robot's chosen plan; shorter plans hold their last action); every
            other robot moves at constant velocity, as the humans do. Pure: nothing of the env
            changes.
        :param reactive: the humans react to the other robots as the crowd does (its social
            force, stepped K times from where everyone is, the other robots where ``plans`` or
            constant velocity put them, ``agent`` at constant velocity, since the reaction to
            each of its candidates would cost one crowd rollout each) instead of walking on at
            constant velocity; constant velocity without a moving crowd.
        """
        if self.episode is None:
            raise RuntimeError("call reset() before predicting")
        i = self._index[agent]
        actions = np.asarray(actions)
        if actions.ndim != 2 or actions.dtype.kind not in "iu":
            raise ValueError(
                f"actions must be an (N, K) integer array, got {actions.dtype} {actions.shape}"
            )
        if actions.size and (actions.min() < 0 or actions.max() > 3):
            raise ValueError("actions must be in 0..3 (STOP/FORWARD/LEFT/RIGHT)")
        n, k = actions.shape
        roll = self._rollout(i, actions)
        h = self._h
        humans = self.bodies[:h]
        others_pos, others_vel = self._others_future(i, k, plans or {})
        if reactive and h and self.config.human_motion == "social_force":
            future, future_vel = self._crowd_future(i, others_pos, others_vel)
        else:
            times = np.arange(1, k + 1) * self.limits.step_s
            future = humans[None, :, :2] + times[:, None, None] * humans[None, :, 2:]  # (K, H, 2)
            future_vel = np.broadcast_to(humans[:, 2:], future.shape)
        m = n * k
        out = rollout_signals(self.scene, self.limits, roll, future, future_vel, self.humans_radius)
        x, y, yaw, speed = (roll[f].ravel() for f in ("x", "y", "yaw", "speed"))
        pos = np.stack([x, y], axis=1)
        pair = robot_signals(
            pos,
            speed[:, None] * np.stack([np.cos(yaw), np.sin(yaw)], axis=1),
            np.broadcast_to(others_pos[None], (n, *others_pos.shape)).reshape(m, -1, 2),
            np.broadcast_to(others_vel[None], (n, *others_vel.shape)).reshape(m, -1, 2),
            self.limits.radius,
            self.config.sensing.sensor_range,
            self.config.sensing.ttc_cap,
        )
        out.update(pair)
        return {
            name: np.asarray(out[name], dtype=np.float64).reshape(n, k)
            for name in SIGNAL_NAMES_MULTI
        }

    def _crowd_future(
        self, i: int, others_pos: np.ndarray, others_vel: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The humans' positions and velocities (K, H, 2) after each of K steps of the crowd's
        social force (as :meth:`step` sets it; pymunk's contacts left out), with robot ``i`` at
        constant velocity and the other running robots at ``others_pos``/``others_vel``
        (K, R, 2, after each step)."""
        k, step_s = len(others_pos), self.limits.step_s
        own = self.bodies[self._h + i]
        others = self.bodies[self._h + self._others(i)]
        ticks = np.arange(k)[:, None] * step_s
        own_pos = own[None, :2] + ticks * own[None, 2:]  # robot i at constant velocity
        robots_pos = np.concatenate(  # at each step's start, robot i first
            [own_pos[:, None], np.concatenate([others[None, :, :2], others_pos[:-1]])], axis=1
        )
        robots_vel = np.concatenate(
            [
                np.broadcast_to(own[None, None, 2:], (k, 1, 2)),
                np.concatenate([others[None, :, 2:], others_vel[:-1]]),
            ],
            axis=1,
        )
        return crowd_future(
            self.crowd,
            self.bodies[: self._h],
            robots_pos,
            robots_vel,
            self.limits.radius,
            self._start_delay_s,
            self.steps,
            step_s,
        )

    def _others_future(
        self, i: int, k: int, plans: Mapping[str, Sequence[int]]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities (K, R, 2) of the other running robots over K steps."""
        others = self._others(i)
        rows = self.bodies[self._h + others]
        times = np.arange(1, k + 1) * self.limits.step_s
        pos = rows[None, :, :2] + times[:, None, None] * rows[None, :, 2:]
        vel = np.broadcast_to(rows[None, :, 2:], pos.shape).copy()
        for column, j in enumerate(others.tolist()):
            plan = plans.get(self.possible_agents[j])
            if plan is None:
                continue
            plan = list(plan)
            sequence = (plan + [plan[-1]] * k)[:k] if plan else [self.safe_action] * k
            roll = self._rollout(j, np.array([sequence], dtype=np.int64))
            pos[:, column, 0], pos[:, column, 1] = roll["x"][0], roll["y"][0]
            heading = roll["yaw"][0]
            vel[:, column, 0] = roll["speed"][0] * np.cos(heading)
            vel[:, column, 1] = roll["speed"][0] * np.sin(heading)
        return pos, vel

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        if self.render_mode is None or self.episode is None:
            return None
        from evoplan_gym.envs.crowdnav.render import render_topdown

        h, live = self._h, np.flatnonzero(self.live)
        state = self.state
        return render_topdown(
            width_m=self.layout.width,
            height_m=self.layout.height,
            segments=self.layout.segments,
            furniture=self.layout.furniture,
            humans_pos=self.bodies[:h, :2],
            humans_vel=self.bodies[:h, 2:],
            humans_radius=self.humans_radius,
            humans_attentive=self.humans_attentive,
            robots_pose=np.stack([state.x[live], state.y[live], state.yaw[live]], axis=1),
            robot_radius=self.limits.radius,
            goals=self.goals[live],
        )

    def close(self) -> None:
        """Nothing to release (no window)."""


def parallel_env(
    num_robots: int = 4, config: dict[str, Any] | None = None, render_mode: str | None = None
) -> MultiCrowdNavEnv:
    """The PettingZoo ``ParallelEnv`` (see :class:`MultiCrowdNavEnv`)."""
    return MultiCrowdNavEnv(num_robots, config, render_mode)


def env(
    num_robots: int = 4, config: dict[str, Any] | None = None, render_mode: str | None = None
) -> Any:
    """The AEC form, through PettingZoo's ``parallel_to_aec`` converter."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(num_robots, config, render_mode))
