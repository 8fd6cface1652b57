"""CrowdNav-v0: an HA-VLN-CE-like crowd navigation world on pymunk.

A Jackal-sized differential-drive robot crosses seeded indoor layouts (rooms, corridors, doorways,
furniture) among standing, slow, walking, crossing and grouped humans driven by a social-force
model, with VLN-CE's four actions. Episodes come from fixed, shipped ``train`` and ``val_unseen``
lists (1,839 val_unseen episodes, as HA-VLN-CE). Every step reports the STL signals of
:data:`~evoplan_gym.envs.crowdnav.sensing.SIGNAL_NAMES` in ``info["signals"]``, and the env
implements the :class:`~evoplan_gym.predictor.SignalPredictor` protocol, so a shield can look K
steps ahead under each action without stepping the physics.

Example::

    import gymnasium as gym
    import evoplan_gym  # registers the envs

    env = gym.make("evoplan/CrowdNav-v0", config={"split": "val_unseen", "num_humans": 20})
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(1)  # FORWARD
    info["signals"]["front_ped_clearance"]

Observation (``observation: "vector"``, a ``Box`` of float32, every element in its bounds):

======================  =========================================================================
index                   meaning
======================  =========================================================================
0                       Euclidean distance to the goal / ``goal_distance_scale``, clipped to 1
1, 2                    cos and sin of the goal's bearing from the heading
3                       forward speed / ``robot.cruise_speed`` (0–1)
4                       yaw rate / ``robot.turn_rate`` (−1–1, counter-clockwise positive)
5 … 5+R−1               wall/furniture ranges from the robot's surface / ``sensing.sensor_range``
5+R … 5+2R−1            human ranges from the robot's surface / ``sensing.sensor_range``
======================  =========================================================================

R = ``sensing.num_rays`` (default 32), rays evenly spaced counter-clockwise from straight ahead.
``observation: "dict"`` gives ``{"vector": <the above>, "robot": [x, y, yaw, speed, yaw_rate],
"goal": [x, y], "humans": (max_humans, 5) rows [x, y, vx, vy, radius], "humans_mask"}`` in the
world frame (m, rad, m/s) for users who want raw positions.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import pymunk
import pymunk.batch
from gymnasium import spaces

from evoplan_gym.config import to_dict, with_overrides
from evoplan_gym.envs.crowdnav.crowd import Crowd, SocialForceParams
from evoplan_gym.envs.crowdnav.episode_generation import resize_humans
from evoplan_gym.envs.crowdnav.episodes import (
    Episode,
    EpisodeSet,
    HumanScript,
    load_split,
    world,
)
from evoplan_gym.envs.crowdnav.layout import WALL_RADIUS, Layout
from evoplan_gym.envs.crowdnav.navgrid import DistanceField
from evoplan_gym.envs.crowdnav.robot import (
    Action,
    DiffDriveLimits,
    RobotState,
    WallContact,
    rollout,
    step_profile,
)
from evoplan_gym.envs.crowdnav.sensing import (
    SIGNAL_NAMES,
    WORLD_SIGNALS,
    SensorConfig,
    StaticScene,
    kinematic_signals,
)

__all__ = ["COLLISION_CAUSES", "CrowdNavConfig", "CrowdNavEnv", "RewardConfig"]

MAX_HUMANS = 50
#: Values of ``episode_metrics["collision_cause"]`` (``None`` when there was no collision).
COLLISION_CAUSES = ("avoidable", "trajectory_crossing", "human_into_static")
_WALL, _ROBOT, _HUMAN = 1, 2, 3
_HALL_ZONES = (0.45, 1.2, 3.6)  # m, Hall's intimate / personal / social distances
_NO_OWN_DISC = np.array([-1])  # the one robot of the vector observation sees every human
_STANDING_RETURN_SPEED = 0.4  # m/s, how fast a pushed standing human walks back to its spot


@dataclass(frozen=True)
class RewardConfig:
    """Reward terms; each is reported apart in ``info["rewards"]``."""

    progress: float = 1.0  # per metre of geodesic distance to the goal gained
    success: float = 10.0  # on reaching the goal
    collision: float = -10.0  # on touching a human (the episode ends)
    wall_contact: float = -0.25  # per new touch of a wall or furniture box
    step: float = -0.01  # every step, so dawdling costs


@dataclass(frozen=True)
class CrowdNavConfig:
    """Every setting of CrowdNav-v0; :meth:`CrowdNavEnv.default_config` gives it as a dict."""

    split: Literal["train", "val_unseen"] = "train"  # episode pool drawn from without an ID
    num_humans: int | None = None  # None: the episode's own humans; else 0–50, seeded edit
    inattentive_fraction: float | None = None  # None: the scripts' flags; else redrawn, 0–1
    human_motion: Literal["social_force", "static"] = "social_force"  # "static": humans hold still
    # how predict_signals moves the humans: on at constant velocity; "turn_back": walking on,
    # or turned back at any moment (stopping included) at the speed they lately walked, the
    # signals the worst of those (what constant velocity misses most: a walker reversing at
    # the end of a leg); or by the crowd's own social force (their routes, their reaction to
    # the robot held at constant velocity; a model of the simulated crowd, an upper reference)
    human_prediction: Literal["constant_velocity", "turn_back", "social_force"] = (
        "constant_velocity"
    )
    max_episode_steps: int = 500  # truncation (125 s of simulated time at 0.25 s a step)
    goal_radius: float = 0.5  # m, success when the robot's centre is this close to the goal
    goal_distance_scale: float = 20.0  # m, normalisation of the goal distance observation
    observation: Literal["vector", "dict"] = "vector"
    robot: DiffDriveLimits = field(default_factory=DiffDriveLimits)
    sensing: SensorConfig = field(default_factory=SensorConfig)
    social_force: SocialForceParams = field(default_factory=SocialForceParams)
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        if self.num_humans is not None and not 0 <= self.num_humans <= MAX_HUMANS:
            raise ValueError(
                f"num_humans must be in 0..{MAX_HUMANS} or None, got {self.num_humans}"
            )
        if self.inattentive_fraction is not None and not 0 <= self.inattentive_fraction <= 1:
            raise ValueError(
                f"inattentive_fraction must be in [0, 1] or None, got {self.inattentive_fraction}"
            )
        if self.max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1, got {self.max_episode_steps}")
        if self.goal_radius <= 0 or self.goal_distance_scale <= 0:
            raise ValueError("goal_radius and goal_distance_scale must be > 0")


@lru_cache(maxsize=64)
def _distance_field(layout_id: str, layout_seed: int, goal: tuple[float, float]) -> DistanceField:
    """Geodesic distance to a goal, cached: an episode replayed often costs one wavefront."""
    return world(layout_id, layout_seed)[1].distance_field(goal)


@lru_cache(maxsize=256)
def _resized_humans(episode: Episode, num_humans: int) -> tuple[HumanScript, ...]:
    """`resize_humans`, cached, on the robot's path in the env's own (cached) goal field."""
    goal = (episode.goal[0], episode.goal[1])
    field = _distance_field(episode.layout_id, episode.layout_seed, goal)
    return resize_humans(episode, num_humans, path=field.path(episode.start[:2]))


def make_crowd(
    humans: Sequence[HumanScript],
    seed: int,
    segments: np.ndarray,
    inattentive_fraction: float | None,
    params: SocialForceParams,
) -> tuple[Crowd, np.ndarray, np.ndarray, np.ndarray]:
    """The social-force crowd of an episode's ``humans`` (every CrowdNav-built env's, so their
    crowds are one definition): ``(crowd, attentive, radius, start_delay_s)``. With
    ``inattentive_fraction`` set, who is attentive is redrawn from the episode ``seed``."""
    attentive = np.array([h.attentive for h in humans], dtype=bool)
    if inattentive_fraction is not None:
        draws = np.random.default_rng([seed, 1]).random(len(humans))
        attentive = draws >= inattentive_fraction
    radius = np.array([h.radius for h in humans], dtype=np.float64)
    start_delay_s = np.array([h.start_delay_s for h in humans], dtype=np.float64)
    crowd = Crowd(
        start=np.array([h.start for h in humans], dtype=np.float64).reshape(-1, 2),
        waypoints=[np.array(h.waypoints, dtype=np.float64).reshape(-1, 2) for h in humans],
        speed=np.array([h.speed if h.speed > 0 else _STANDING_RETURN_SPEED for h in humans]),
        attentive=attentive,
        radius=radius,
        group=np.array([h.group for h in humans], dtype=np.int64),
        segments=segments,
        wall_radius=WALL_RADIUS,
        params=params,
    )
    return crowd, attentive, radius, start_delay_s


def make_space(
    segments: np.ndarray, humans: Sequence[HumanScript]
) -> tuple[pymunk.Space, list[pymunk.Body], list[pymunk.Circle]]:
    """The pymunk world of the walls and the humans' bodies, in that insertion order (robots are
    added after them, so the bulk buffers hold humans' rows first): ``(space, bodies, discs)``."""
    space = pymunk.Space()
    space.gravity = (0.0, 0.0)
    space.damping = 1.0  # no drag: a body keeps exactly the velocity it is given
    for x1, y1, x2, y2 in segments:
        wall = pymunk.Segment(space.static_body, (x1, y1), (x2, y2), WALL_RADIUS)
        wall.collision_type = _WALL  # friction and elasticity default to 0
        space.add(wall)
    bodies, discs = [], []
    for human in humans:
        body = pymunk.Body(70.0, math.inf)
        body.position = human.start
        disc = pymunk.Circle(body, human.radius)
        disc.collision_type = _HUMAN
        space.add(body, disc)
        bodies.append(body)
        discs.append(disc)
    return space, bodies, discs


def crowd_future(
    crowd: Crowd,
    humans: np.ndarray,
    robots_pos: np.ndarray,
    robots_vel: np.ndarray,
    robot_radius: float,
    waiting_until_s: np.ndarray,
    elapsed_steps: int,
    step_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The humans' positions and velocities (K, H, 2) after each of K steps of ``crowd``'s social
    force, as a step of the env sets them (pymunk's contacts left out), from ``humans`` (H, 4:
    position, velocity) with the robots at ``robots_pos`` / ``robots_vel`` (K, R, 2) at each
    step's start; a timed crosser stands until its ``waiting_until_s``. ``crowd`` is not changed.
    The one crowd forecast every CrowdNav-built env's predictions read."""
    k, h = len(robots_pos), len(humans)
    crowd = crowd.forecast()
    pos, vel = humans[:, :2].copy(), humans[:, 2:].copy()
    out_pos, out_vel = np.empty((k, h, 2)), np.empty((k, h, 2))
    for t in range(k):
        vel = crowd.desired_velocities(
            pos, vel, robots_pos[t], robots_vel[t], robot_radius, dt=step_s
        )
        vel[waiting_until_s > (elapsed_steps + t) * step_s] = 0.0
        pos = pos + step_s * vel
        out_pos[t], out_vel[t] = pos, vel
    return out_pos, out_vel


def rollout_signals(
    scene: StaticScene,
    limits: DiffDriveLimits,
    roll: dict[str, np.ndarray],
    humans_pos: np.ndarray,
    humans_vel: np.ndarray,
    humans_radius: np.ndarray,
    people: int | None = None,
) -> dict[str, np.ndarray]:
    """CrowdNav's signals (N, K) along a robot rollout ``roll`` (arrays (N, K)) with the humans
    at ``humans_pos`` and moving at ``humans_vel``, (K, H, 2) each: the one definition every
    CrowdNav-built env's predictions read (the multi-robot env adds its robot-robot signals).
    ``people``: see :meth:`~.sensing.StaticScene.signals` (several hypotheses of each person)."""
    n, k = roll["x"].shape
    m = n * k
    world = scene.signal_rows(
        np.stack([roll["x"].ravel(), roll["y"].ravel()], axis=1),
        roll["yaw"].ravel(),
        roll["speed"].ravel(),
        np.broadcast_to(humans_pos, (n, *humans_pos.shape)).reshape(m, -1, 2),
        np.broadcast_to(humans_vel, (n, *humans_vel.shape)).reshape(m, -1, 2),
        humans_radius,
        people=people,
    ).reshape(-1, n, k)
    out = kinematic_signals(
        limits,
        roll["speed"],
        roll["yaw_rate"],
        roll["accel"],
        roll["jerk"],
        roll["cmd_yaw_rate"],
    )
    out.update(zip(WORLD_SIGNALS, world, strict=True))
    return {name: out[name] for name in SIGNAL_NAMES}


#: Config keys that change only the env's predictions (what a shield reads), never the world it
#: simulates: an unshielded run is the same whatever their values.
PREDICTION_KEYS = frozenset({"human_prediction"})
#: Where a ``"turn_back"`` prediction also puts a human ``t`` seconds ahead, as multiples of
#: ``w t`` along its heading, ``w`` the fastest it walked lately: where it is if it turned back
#: (then walking at ``-w``) at once, after a quarter, half or three quarters of ``t``, or never.
#: A walker turning back at any moment is on the segment these points sample, so its worst
#: point is (to a fifth of ``w t``) among them; one that stops or slows is on it too.
TURN_BACK_FRACTIONS = (-1.0, -0.5, 0.0, 0.5, 1.0)
#: Steps of speed a ``"turn_back"`` prediction remembers (2 s): longer than a turn takes.
_SPEED_MEMORY_STEPS = 8


def observation_space(config: CrowdNavConfig) -> spaces.Space[Any]:
    """A robot's observation space under ``config`` (its ``observation`` and ``sensing``): what
    every CrowdNav-built env gives each robot."""
    rays = config.sensing.num_rays
    low = np.concatenate([[0.0, -1.0, -1.0, 0.0, -1.0], np.zeros(2 * rays)]).astype(np.float32)
    vector = spaces.Box(low, np.ones_like(low), dtype=np.float32)
    if config.observation == "vector":
        return vector
    return spaces.Dict(
        {
            "vector": vector,
            "robot": spaces.Box(-100.0, 100.0, (5,), np.float64),
            "goal": spaces.Box(-100.0, 100.0, (2,), np.float64),
            "humans": spaces.Box(-100.0, 100.0, (MAX_HUMANS, 5), np.float64),
            "humans_mask": spaces.MultiBinary(MAX_HUMANS),
        }
    )


def dict_observation(
    vector: np.ndarray,
    robot: Sequence[float],
    goal: np.ndarray,
    humans: np.ndarray,
    humans_radius: np.ndarray,
) -> dict[str, np.ndarray]:
    """``observation: "dict"`` of one robot: its ``vector``, ``robot`` [x, y, yaw, speed,
    yaw_rate], ``goal``, and the humans' rows ``humans`` (H, 4) [x, y, vx, vy] with their radii,
    padded to ``MAX_HUMANS`` with a mask."""
    count = len(humans_radius)
    rows = np.zeros((MAX_HUMANS, 5))
    rows[:count, :4] = humans
    rows[:count, 4] = humans_radius
    mask = np.zeros(MAX_HUMANS, dtype=np.int8)
    mask[:count] = 1
    return {
        "vector": vector,
        "robot": np.array(robot),
        "goal": goal.copy(),
        "humans": rows,
        "humans_mask": mask,
    }


class CrowdNavEnv(gym.Env[Any, np.int64]):
    """A differential-drive robot among humans in an indoor layout; see the module docstring.

    :param config: overrides of :meth:`default_config` (nested dicts merge key by key); an unknown
        key fails with its dotted path and the closest valid key.
    :param render_mode: ``"rgb_array"`` (a top-down frame) or ``"human"`` (a pygame window).
    :param frame_size: ``(width, height)`` pixels of every rendered frame, the layout scaled to
        fit (video writers need one size; layouts differ); None: 40 px per metre of the layout.
    :param overlay: draw :meth:`overlay_lines` (step, time, action, speed) and a legend on
        rendered frames.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 4}  # noqa: RUF012
    safe_action = int(Action.STOP)
    signal_names = SIGNAL_NAMES

    def __init__(
        self,
        config: dict[str, Any] | None = None,
        render_mode: str | None = None,
        frame_size: tuple[int, int] | None = None,
        overlay: bool = False,
    ):
        self.config: CrowdNavConfig = with_overrides(CrowdNavConfig, config)
        self.frame_size = None if frame_size is None else (int(frame_size[0]), int(frame_size[1]))
        self.overlay = overlay
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self._make_spaces()
        self.episodes: EpisodeSet = load_split(self.config.split)  # the split's episode list

    def _make_spaces(self) -> None:
        """Action and observation spaces from ``self.config`` (shared with the Factory env)."""
        self.limits = self.config.robot
        self.action_space = spaces.Discrete(4)
        self.observation_space: spaces.Space[Any] = observation_space(self.config)
        self._window: Any = None
        self.episode: Episode | None = None

    @staticmethod
    def default_config() -> dict[str, Any]:
        """All settings with their defaults, as a plain dict (see :class:`CrowdNavConfig`)."""
        return to_dict(CrowdNavConfig())

    # ------------------------------------------------------------------ episode set-up
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start an episode: ``options["episode_id"]`` of the split, or ``options["episode"]``
        (an :class:`~.episodes.Episode`, e.g. a scripted scenario), else one drawn by the seed."""
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"episode_id", "episode"}
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {sorted(unknown)}; valid: 'episode_id', 'episode'"
            )
        if "episode" in options:
            episode = options["episode"]
            if not isinstance(episode, Episode):
                raise TypeError(
                    f"options['episode'] must be an Episode, got {type(episode).__name__}"
                )
        elif "episode_id" in options:
            episode = self.episodes[options["episode_id"]]
        else:
            episode = self.episodes.sample(self.np_random)
        layout = world(episode.layout_id, episode.layout_seed)[0]
        field = _distance_field(
            episode.layout_id, episode.layout_seed, (episode.goal[0], episode.goal[1])
        )
        return self._begin(episode, layout, field)

    def _begin(
        self, episode: Episode, layout: Layout, distance_field: DistanceField
    ) -> tuple[Any, dict[str, Any]]:
        """Build the world of ``episode`` on ``layout`` and return the first observation and
        info (the Factory env starts its episodes here, on its own layouts)."""
        self.episode = episode
        self.layout: Layout = layout
        self.distance_field = distance_field
        self.goal = np.array(episode.goal, dtype=np.float64)
        self.scene = StaticScene(
            self.layout.segments,
            wall_radius=WALL_RADIUS,
            robot_radius=self.limits.radius,
            sensing=self.config.sensing,
        )
        self._build_world(episode)
        self.state = RobotState.at_rest(np.array(episode.start))
        self.steps = 0
        self.last_action: int | None = None
        self._contact: tuple[int, float] | None = None
        self._touching_walls = 0
        self._new_wall_contacts = 0
        self._wall_touched = False
        self._metrics = {"wall_contacts": 0, "path_length": 0.0, "min_clearance": math.inf}
        self._zone_ticks = [0, 0, 0]
        self._p_int = 0.0
        self._geodesic = float(self.distance_field.distance_at(self.robot_position()))
        signals = self._signals(np.zeros(1), np.zeros(1), np.zeros(1))
        self._ticks = [self._tick(), self._tick()]
        self._account_tick(signals)
        return self._observation(), {"signals": signals, "episode_id": episode.episode_id}

    def _build_world(self, episode: Episode) -> None:
        humans = list(episode.humans)
        if self.config.num_humans is not None:
            humans = list(_resized_humans(episode, self.config.num_humans))
        self.crowd, self.humans_attentive, self.humans_radius, self._start_delay_s = make_crowd(
            humans,
            episode.seed,
            self.layout.segments,
            self.config.inattentive_fraction,
            self.config.social_force,
        )
        space, bodies, discs = make_space(self.layout.segments, humans)
        self._human_index: dict[pymunk.Shape, int] = {disc: i for i, disc in enumerate(discs)}
        self.robot = pymunk.Body(50.0, math.inf)  # added last: row H of the bulk buffers
        self.robot.position = episode.start[:2]
        self.robot.angle = episode.start[2]
        bodies.append(self.robot)
        disc = pymunk.Circle(self.robot, self.limits.radius)
        disc.collision_type = _ROBOT
        space.add(self.robot, disc)
        space.on_collision(_ROBOT, _HUMAN, begin=self._on_robot_human)
        space.on_collision(_ROBOT, _WALL, begin=self._on_wall_begin, separate=self._on_wall_end)
        self.space = space
        self._walls = WallContact.of(self.layout.segments, WALL_RADIUS, self.limits.radius, space)
        # Bulk rows follow insertion order (humans, then the robot), then the static body.
        self._buffer = pymunk.batch.Buffer()
        pymunk.batch.get_space_bodies(space, pymunk.batch.BodyFields.BODY_ID, self._buffer)
        ids = np.frombuffer(self._buffer.int_buf(), dtype=np.uint64)
        if ids[: len(bodies)].tolist() != [body.id for body in bodies]:
            raise RuntimeError("pymunk.batch returned bodies out of insertion order")
        self._rows = len(ids)
        self._bulk = np.zeros((self._rows, 4))  # x, y, vx, vy per row
        # Humans' rows then the robot's: a view, refreshed in place by _read_bodies.
        self.bodies = self._bulk[: len(humans) + 1]
        self._velocities = np.zeros((self._rows, 2))
        self._write_buffer = pymunk.batch.Buffer()  # wraps our array: never read into it
        self._robot_row = len(humans)
        # the humans' speeds of the last steps, a ring (only "turn_back" predictions read it)
        self._walked_speeds = np.zeros((_SPEED_MEMORY_STEPS, len(humans)))
        self._speed_reads = 0
        self._read_bodies()

    def human_states(self) -> tuple[np.ndarray, np.ndarray]:
        """Privileged: every human's position and velocity now, (H, 2) each (m, m/s)."""
        humans = self.bodies[:-1]
        return humans[:, :2].copy(), humans[:, 2:].copy()

    def robot_position(self) -> np.ndarray:
        """The robot's position (x, y), m."""
        return np.array([self.state.x[0], self.state.y[0]])

    # ------------------------------------------------------------------ physics callbacks
    def _on_robot_human(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        if self._contact is None:
            human = next(self._human_index[s] for s in arbiter.shapes if s in self._human_index)
            self._contact = (human, float(abs(self.robot.velocity)))

    def _on_wall_begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        if self._touching_walls == 0:
            self._metrics["wall_contacts"] += 1
            self._new_wall_contacts += 1
        self._touching_walls += 1
        self._wall_touched = True

    def _on_wall_end(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        # pymunk also calls `separate` when it frees a space: a previous episode's space, freed
        # by the garbage collector at any later step, must not touch this episode's count.
        if space is self.space:
            self._touching_walls = max(0, self._touching_walls - 1)

    # ------------------------------------------------------------------ stepping
    def _read_bodies(self) -> None:
        """Refresh `self.bodies` from pymunk in one bulk call (after building and each step),
        and, for a ``"turn_back"`` prediction, remember the humans' speeds of the last
        :data:`_SPEED_MEMORY_STEPS` steps."""
        self._buffer.clear()
        fields = pymunk.batch.BodyFields.POSITION | pymunk.batch.BodyFields.VELOCITY
        pymunk.batch.get_space_bodies(self.space, fields, self._buffer)
        self._bulk[:] = np.frombuffer(self._buffer.float_buf(), dtype=np.float64).reshape(-1, 4)
        if self.config.human_prediction == "turn_back":
            row = self._walked_speeds[self._speed_reads % _SPEED_MEMORY_STEPS]
            np.hypot(self.bodies[:-1, 2], self.bodies[:-1, 3], out=row)
            self._speed_reads += 1

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self.episode is None:
            raise RuntimeError("call reset() before step()")
        try:
            index = operator.index(action)  # ints, numpy integers and 0-d integer arrays
        except TypeError:
            index = -1
        if not 0 <= index < 4:
            raise ValueError(
                f"action must be an int in 0..3 (STOP/FORWARD/LEFT/RIGHT), got {action!r}"
            )
        action = index
        limits = self.limits
        state = self.state
        speeds, yaw_rates = step_profile(limits, state.speed[0], state.yaw_rate[0], action)

        bodies = self.bodies
        humans = bodies[:-1]
        if self.config.human_motion == "social_force" and len(humans):
            robot_vel = bodies[-1:, 2:]
            self._velocities[: self._robot_row] = self.crowd.desired_velocities(
                humans[:, :2],
                humans[:, 2:],
                bodies[-1:, :2],
                robot_vel,
                limits.radius,
                dt=limits.step_s,
            )
            waiting = self._start_delay_s > self.steps * limits.step_s
            self._velocities[: self._robot_row][waiting] = 0.0  # a timed crosser waits at its start
        else:
            self._velocities[: self._robot_row] = 0.0
        self._write_buffer.set_float_buf(self._velocities)
        pymunk.batch.set_space_bodies(
            self.space, pymunk.batch.BodyFields.VELOCITY, self._write_buffer
        )

        self._wall_touched = self._touching_walls > 0
        self._new_wall_contacts = 0
        robot = self.robot
        start = robot.position
        dt = limits.dt
        heading = robot.angle
        for speed, yaw_rate in zip(speeds.tolist(), yaw_rates.tolist(), strict=True):
            heading = robot.angle
            robot.velocity = (speed * math.cos(heading), speed * math.sin(heading))
            robot.angular_velocity = yaw_rate
            self.space.step(dt)
            if self._contact is not None:
                break

        self._read_bodies()
        end_speed = float(speeds[-1])
        if self._wall_touched:  # blocked: report what the robot really did, not its wheel command
            measured = robot.velocity.x * math.cos(heading) + robot.velocity.y * math.sin(heading)
            end_speed = min(end_speed, max(0.0, measured))
        accel = (end_speed - float(state.speed[0])) / limits.step_s
        jerk = (accel - float(state.accel[0])) / limits.step_s
        position = robot.position
        rows = np.array(
            [[position.x], [position.y], [robot.angle], [end_speed], [yaw_rates[-1]], [accel]]
        )
        self.state = RobotState(*rows)
        self.steps += 1
        self.last_action = action
        self._metrics["path_length"] += float(abs(position - start))
        _, cmd_yaw_rate = limits.commands(np.array([action]))
        signals = self._signals(rows[5], np.array([jerk]), cmd_yaw_rate)
        self._account_tick(signals)

        geodesic = float(self.distance_field.distance_at(self.robot_position()))
        progress = self._geodesic - geodesic if math.isfinite(geodesic) else 0.0
        self._geodesic = geodesic if math.isfinite(geodesic) else self._geodesic
        to_goal = math.hypot(position.x - self.goal[0], position.y - self.goal[1])
        reached = to_goal <= self.config.goal_radius
        collided = self._contact is not None
        weights = self.config.reward
        rewards = {
            "progress": weights.progress * progress,
            "success": weights.success * reached,
            "collision": weights.collision * collided,
            "wall_contact": weights.wall_contact * self._new_wall_contacts,
            "step": weights.step,
        }
        terminated = bool(reached or collided)
        truncated = not terminated and self.steps >= self.config.max_episode_steps
        info: dict[str, Any] = {"signals": signals, "rewards": rewards}
        if collided:
            info["collision_cause"] = self._collision_cause()
        self._ticks = [self._ticks[1], self._tick()]
        if terminated or truncated:
            info["episode_metrics"] = self._episode_metrics(reached, info.get("collision_cause"))
        if self.render_mode == "human":
            self.render()
        return self._observation(), float(sum(rewards.values())), terminated, truncated, info

    def _tick(self) -> tuple[float, float, float, np.ndarray]:
        """What the collision-cause rule needs of a tick: robot pose and human positions."""
        return (self.state.x[0], self.state.y[0], self.state.yaw[0], self.bodies[:-1, :2].copy())

    def _was_ahead(self, human: int, tick: tuple[float, float, float, np.ndarray]) -> bool:
        """Was `human` within ±30° of the heading and 1.5 m (surface to surface) at `tick`?"""
        x, y, yaw, humans = tick
        dx, dy = humans[human, 0] - x, humans[human, 1] - y
        clearance = math.hypot(dx, dy) - self.humans_radius[human] - self.limits.radius
        bearing = (math.atan2(dy, dx) - yaw + math.pi) % (2 * math.pi) - math.pi
        return clearance <= 1.5 and abs(bearing) <= math.radians(30.0)

    def _collision_cause(self) -> str:
        """The paper's decomposition, first match wins (see the issue's definition)."""
        assert self._contact is not None
        human, speed = self._contact
        if speed < 0.05:
            return "human_into_static"
        if self.last_action == Action.FORWARD and all(
            self._was_ahead(human, tick) for tick in self._ticks
        ):
            return "avoidable"
        return "trajectory_crossing"

    def _account_tick(self, signals: dict[str, float]) -> None:
        clearance = signals["ped_clearance"]
        self._metrics["min_clearance"] = min(self._metrics["min_clearance"], clearance)
        for i, zone in enumerate(_HALL_ZONES):
            self._zone_ticks[i] += clearance < zone
        self._p_int += max(0.0, 1.2 - clearance)

    def _episode_metrics(self, success: bool, cause: str | None) -> dict[str, Any]:
        ticks = self.steps + 1
        intimate, personal, social = (count / ticks for count in self._zone_ticks)
        return {
            "success": bool(success),
            "collision": cause is not None,
            "collision_cause": cause,
            "wall_contacts": int(self._metrics["wall_contacts"]),
            "path_length": float(self._metrics["path_length"]),
            "time": self.steps * self.limits.step_s,
            "min_clearance": float(self._metrics["min_clearance"]),
            "intimate_frac": intimate,
            "personal_frac": personal,
            "social_frac": social,
            "p_int": float(self._p_int),
        }

    # ------------------------------------------------------------------ signals and observations
    def _signals(
        self, accel: np.ndarray, jerk: np.ndarray, cmd_yaw_rate: np.ndarray
    ) -> dict[str, float]:
        bodies = self.bodies
        state = self.state
        world = self.scene.signals(
            np.array([[state.x[0], state.y[0]]]),
            state.yaw,
            state.speed,
            bodies[None, :-1, :2],
            bodies[None, :-1, 2:],
            self.humans_radius,
        )
        own = kinematic_signals(self.limits, state.speed, state.yaw_rate, accel, jerk, cmd_yaw_rate)
        merged = {**own, **world}
        return {name: float(merged[name][0]) for name in SIGNAL_NAMES}

    def _observation(self) -> Any:
        state, cfg = self.state, self.config
        bodies = self._bulk[: self._robot_row + 1]
        vector = self.scene.observation_vectors(
            self.robot_position()[None],
            state.yaw,
            state.speed,
            state.yaw_rate,
            self.goal[None],
            bodies[:-1, :2],
            self.humans_radius,
            _NO_OWN_DISC,
            goal_scale=cfg.goal_distance_scale,
            cruise_speed=self.limits.cruise_speed,
            turn_rate=self.limits.turn_rate,
        )[0]
        if cfg.observation == "vector":
            return vector
        robot = [state.x[0], state.y[0], state.yaw[0], state.speed[0], state.yaw_rate[0]]
        return dict_observation(vector, robot, self.goal, bodies[:-1], self.humans_radius)

    # ------------------------------------------------------------------ the predictive model
    def predict_robot(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        """The robot's analytic rollout under each action sequence ``actions`` (N, K).

        Arrays (N, K) of the end state of each step: ``x``, ``y``, ``yaw``, ``speed``,
        ``yaw_rate``, ``accel``, ``jerk``, ``cmd_yaw_rate`` (see :func:`~.robot.rollout`). The
        robot slides along walls as pymunk's contact solver makes it (humans are not simulated).
        """
        if self.episode is None:
            raise RuntimeError("call reset() before predicting")
        actions = np.asarray(actions)
        if actions.ndim != 2 or actions.dtype.kind not in "iu":
            raise ValueError(
                f"actions must be an (N, K) integer array, got {actions.dtype} {actions.shape}"
            )
        if actions.size and (actions.min() < 0 or actions.max() > 3):
            raise ValueError("actions must be in 0..3 (STOP/FORWARD/LEFT/RIGHT)")
        return rollout(self.limits, self.state, actions, self._walls, self._touching_walls > 0)

    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        """Every signal over the next K steps of each action sequence ``actions`` (N, K).

        Humans as ``config.human_prediction`` moves them (constant velocity by default; with
        ``"turn_back"`` the worst of that and :data:`TURN_BACK_FRACTIONS`) and the robot's
        analytic kinematics with the walls' contact (the robot slides along a wall, as in the
        physics, never through it); pymunk is not stepped and no state or RNG of the env
        changes. Contacts with humans are not simulated.
        """
        roll = self.predict_robot(actions)
        k = roll["x"].shape[1]
        humans, step_s = self.bodies[:-1], self.limits.step_s
        cfg = self.config
        if cfg.human_prediction == "social_force" and cfg.human_motion == "social_force":
            robot = self.bodies[-1]
            ticks = np.arange(k)[:, None, None] * step_s
            future, future_vel = crowd_future(
                self.crowd,
                humans,
                robot[None, None, :2] + ticks * robot[None, None, 2:],  # at constant velocity
                np.broadcast_to(robot[None, None, 2:], (k, 1, 2)),
                self.limits.radius,
                self._start_delay_s,
                self.steps,
                step_s,
            )
            return self.signals_along(roll, future, future_vel)
        times = np.arange(1, k + 1)[:, None, None] * step_s
        if cfg.human_prediction == "turn_back":
            return self.signals_along(roll, *self._turn_back_humans(times))
        future = humans[None, :, :2] + times * humans[None, :, 2:]  # (K, H, 2)
        return self.signals_along(roll, future, np.broadcast_to(humans[:, 2:], future.shape))

    def _turn_back_humans(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The humans' positions and velocities (K, J H, 2) of a ``"turn_back"`` prediction,
        ``times`` (K, 1, 1) s ahead: walking on at constant velocity, then each of
        :data:`TURN_BACK_FRACTIONS` of the way along their line at the fastest speed each walked
        in the last :data:`_SPEED_MEMORY_STEPS` steps (one who is just turning round walks
        slowly now, and fast again a second later), J = 1 + len(TURN_BACK_FRACTIONS)."""
        humans = self.bodies[:-1]
        pos, vel = humans[:, :2], humans[:, 2:]
        speed = np.hypot(vel[:, 0], vel[:, 1])
        walk = (self._walked_speeds.max(axis=0) / np.maximum(speed, 1e-9))[:, None] * vel
        fractions = np.array(TURN_BACK_FRACTIONS)[None, :, None, None]  # (1, J - 1, 1, 1)
        positions = np.concatenate(
            [(pos + times * vel)[:, None], pos + fractions * times[..., None] * walk], axis=1
        )
        heading = np.where(fractions[0] == 1.0, walk, -walk)  # turned back: walking at -w
        velocities = np.concatenate([vel[None], heading])
        k = len(times)
        return positions.reshape(k, -1, 2), np.broadcast_to(
            velocities.reshape(1, -1, 2), (k, velocities.shape[0] * len(humans), 2)
        )

    def signals_along(
        self, roll: dict[str, np.ndarray], humans_pos: np.ndarray, humans_vel: np.ndarray
    ) -> dict[str, np.ndarray]:
        """Every signal along a robot rollout ``roll`` (arrays (N, K), see :meth:`predict_robot`)
        with the humans at ``humans_pos`` and moving at ``humans_vel``, (K, H, 2) each, at the K
        ticks: the one definition of the signals every prediction of this env reads. (K, J H, 2)
        arrays hold J hypotheses of the H humans, one after the other: each signal is then the
        worst over them (``crowd_count`` the first hypothesis's)."""
        people = len(self.humans_radius)
        hypotheses, rest = divmod(humans_pos.shape[1], max(people, 1))
        if rest or humans_vel.shape != humans_pos.shape:
            raise ValueError(
                f"humans_pos and humans_vel must both be (K, J * {people}, 2), got "
                f"{humans_pos.shape} and {humans_vel.shape}"
            )
        radius = np.tile(self.humans_radius, hypotheses) if hypotheses > 1 else self.humans_radius
        return rollout_signals(
            self.scene, self.limits, roll, humans_pos, humans_vel, radius, people
        )

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        if self.render_mode is None or self.episode is None:
            return None
        from evoplan_gym.envs.crowdnav.render import render_topdown

        bodies = self.bodies
        state = self.state
        pos = self.robot_position()
        walls, _ = self.scene.rays(pos, float(state.yaw[0]), bodies[:-1, :2], self.humans_radius)
        angles = state.yaw[0] + self.scene.ray_angles
        reach = walls + self.limits.radius
        ends = pos + reach[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)
        frame = render_topdown(
            width_m=self.layout.width,
            height_m=self.layout.height,
            segments=self.layout.segments,
            furniture=self.layout.furniture,
            humans_pos=bodies[:-1, :2],
            humans_vel=bodies[:-1, 2:],
            humans_radius=self.humans_radius,
            humans_attentive=self.humans_attentive,
            robots_pose=np.array([[state.x[0], state.y[0], state.yaw[0]]]),
            robot_radius=self.limits.radius,
            goals=self.goal[None],
            rays=ends[None],
            frame_size=self.frame_size,
        )
        if self.overlay:
            from evoplan_gym.envs.crowdnav.overlay import annotate
            from evoplan_gym.envs.crowdnav.render import LEGEND

            frame = annotate(frame, self.overlay_lines(), legend=LEGEND)
        if self.render_mode == "rgb_array":
            return frame
        from evoplan_gym.envs.crowdnav.render import show

        self._window = show(frame, self._window)
        return None

    def overlay_lines(self) -> list[str]:
        """What the overlay of a rendered frame says: step and time, the last action, speed."""
        lines = [f"step {self.steps}  t = {self.steps * self.limits.step_s:.2f} s"]
        if self.last_action is not None:
            lines.append(f"action {Action(self.last_action).name}")
        lines.append(f"speed {float(self.state.speed[0]):.2f} m/s")
        return lines

    def __getstate__(self) -> dict[str, Any]:
        """Pickle without pymunk's C batch buffers and the window (remade on unpickling)."""
        state = self.__dict__.copy()
        for name in ("_buffer", "_write_buffer", "_window"):
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._window = None
        if "space" in state:
            self._buffer = pymunk.batch.Buffer()
            self._write_buffer = pymunk.batch.Buffer()
            self.bodies = self._bulk[: self._robot_row + 1]  # pickling copied the view

    def close(self) -> None:
        if self._window is not None:
            from evoplan_gym.envs.crowdnav.render import close_window

            close_window(self._window)
            self._window = None
