"""Factory-v0: pick-and-drop missions on a warehouse floor among walking and standing workers.

The robot, its four actions, the social-force workers, the observation, ``info["signals"]`` (the
names of :data:`~evoplan_gym.envs.crowdnav.sensing.SIGNAL_NAMES`) and the
:class:`~evoplan_gym.predictor.SignalPredictor` model are CrowdNav-v0's: this env is
:class:`~evoplan_gym.envs.crowdnav.env.CrowdNavEnv` started on the warehouse of
:mod:`~evoplan_gym.envs.factory.warehouse` with a mission layer on top, so a
:class:`~evoplan_gym.wrappers.ShieldWrapper` or a CrowdNav policy applies unchanged.

Mission layer: a box is picked when the robot, carrying nothing, *stops* (speed below 0.05 m/s)
within ``station_radius`` of the pick station where the box waits; it is delivered when the robot
stops there at a drop station. The goal of the observation (and of the progress reward) is the
next target: the waiting box's station, else the nearest drop station while carrying, else the
dock. The episode succeeds (terminates) when every box is delivered and the robot is back at the
dock. A contact with a worker is counted with its CrowdNav cause (``info["collision_cause"]``)
and the work goes on (``end_on_collision: true`` ends the episode, as CrowdNav does).
:mod:`evoplan_gym.loop` drives the same env from a PDDL plan instead of a learned policy.

Example::

    import gymnasium as gym
    import evoplan_gym  # registers the envs

    env = gym.make("evoplan/Factory-v0", config={"mission": "M2", "pedestrians": 12})
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(1)  # FORWARD
    info["signals"]["ped_clearance"], info["mission"]["carrying"]

``reset(options={"workers": (HumanScript, ...)})`` replaces the seeded workers by a script (a
blocked aisle, a worker parked at a station); ``options={"mission": "M3"}`` switches mission
(it stays switched) and ``options={"pedestrians": 30}`` sets this episode's worker count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Literal

import numpy as np

from evoplan_gym.config import to_dict, with_overrides
from evoplan_gym.envs.crowdnav.crowd import SocialForceParams
from evoplan_gym.envs.crowdnav.env import MAX_HUMANS, CrowdNavConfig, CrowdNavEnv, RewardConfig
from evoplan_gym.envs.crowdnav.episodes import Episode, HumanScript
from evoplan_gym.envs.crowdnav.navgrid import DistanceField
from evoplan_gym.envs.crowdnav.robot import DiffDriveLimits
from evoplan_gym.envs.crowdnav.sensing import SensorConfig
from evoplan_gym.envs.factory.warehouse import (
    DOCK,
    STATIONS,
    WAYPOINTS,
    generate_workers,
    navgrid,
    resolve_mission,
    warehouse_layout,
)

__all__ = ["FactoryConfig", "FactoryEnv"]

_STOPPED = 0.05  # m/s: below this the robot counts as stopped at a station


@dataclass(frozen=True)
class FactoryConfig:
    """Every setting of Factory-v0; :meth:`FactoryEnv.default_config` gives it as a dict."""

    mission: str = "M1"  # M1-M5, or the path of a problem file for the factory domain
    pedestrians: int = 12  # workers on the floor, 0-50 (the paper's table: 9-15)
    standing_fraction: float = 0.3  # share of workers standing at shelf faces, 0-1
    inattentive_fraction: float = 0.25  # share of workers who ignore the robot, 0-1
    human_motion: Literal["social_force", "static"] = "social_force"
    end_on_collision: bool = False  # CrowdNav's rule; False: count contacts, carry on working
    max_episode_steps: int = 2400  # 600 s of simulated time at 0.25 s a step
    goal_radius: float = 0.35  # m, how close to the dock counts as back
    station_radius: float = 0.4  # m, how close to a station's spot a stop must be
    goal_distance_scale: float = 50.0  # m, normalisation of the goal distance observation
    observation: Literal["vector", "dict"] = "vector"
    # A warehouse robot drives slower than CrowdNav's 1 m/s: 0.8 m/s brakes within 0.46 m.
    robot: DiffDriveLimits = field(default_factory=lambda: DiffDriveLimits(cruise_speed=0.8))
    sensing: SensorConfig = field(default_factory=SensorConfig)
    social_force: SocialForceParams = field(default_factory=SocialForceParams)
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        if not 0 <= self.pedestrians <= MAX_HUMANS:
            raise ValueError(f"pedestrians must be in 0..{MAX_HUMANS}, got {self.pedestrians}")
        for name in ("standing_fraction", "inattentive_fraction"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if self.station_radius <= 0:
            raise ValueError(f"station_radius must be > 0, got {self.station_radius}")
        resolve_mission(self.mission)  # fails early, naming the valid missions

    def crowdnav(self) -> CrowdNavConfig:
        """The motion, sensing and reward settings in CrowdNav's form (what the inherited
        stepping, signals and predictor read); the workers come from the factory's scripts."""
        return CrowdNavConfig(
            num_humans=None,
            inattentive_fraction=self.inattentive_fraction,
            human_motion=self.human_motion,
            max_episode_steps=self.max_episode_steps,
            goal_radius=self.goal_radius,
            goal_distance_scale=self.goal_distance_scale,
            observation=self.observation,
            robot=self.robot,
            sensing=self.sensing,
            social_force=self.social_force,
            reward=self.reward,
        )


@lru_cache(maxsize=32)
def _distance_field(goal: tuple[float, float]) -> DistanceField:
    return navgrid().distance_field(goal)


class FactoryEnv(CrowdNavEnv):
    """A differential-drive robot fetching boxes among workers; see the module docstring.

    :param config: overrides of :meth:`default_config` (nested dicts merge key by key).
    :param render_mode: ``"rgb_array"`` or ``"human"``, as CrowdNav-v0.

    ``factory_config`` holds the whole :class:`FactoryConfig`; ``config`` its CrowdNav part.
    """

    def __init__(self, config: dict[str, Any] | None = None, render_mode: str | None = None):
        self.factory_config: FactoryConfig = with_overrides(FactoryConfig, config)
        self.config = self.factory_config.crowdnav()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self._make_spaces()
        self.mission, self.mission_file = resolve_mission(self.factory_config.mission)

    @staticmethod
    def default_config() -> dict[str, Any]:
        """All settings with their defaults, as a plain dict (see :class:`FactoryConfig`)."""
        return to_dict(FactoryConfig())

    # ------------------------------------------------------------------ episodes
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start the mission at the dock; workers drawn from the seed (``options["pedestrians"]``
        of them, default the config's), or ``options["workers"]``; ``options["mission"]``."""
        super(CrowdNavEnv, self).reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"workers", "mission", "pedestrians"}
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {sorted(unknown)}; valid: 'workers', 'mission', "
                "'pedestrians'"
            )
        count = int(options.get("pedestrians", self.factory_config.pedestrians))
        if not 0 <= count <= MAX_HUMANS:
            raise ValueError(f"options['pedestrians'] must be in 0..{MAX_HUMANS}, got {count}")
        if "mission" in options:
            self.mission, self.mission_file = resolve_mission(str(options["mission"]))
        episode_seed = int(self.np_random.integers(2**31))
        start = (*WAYPOINTS[DOCK], 0.0)
        if "workers" in options:
            workers = tuple(options["workers"])
            if not all(isinstance(w, HumanScript) for w in workers) or len(workers) > MAX_HUMANS:
                raise TypeError(f"options['workers'] must be at most {MAX_HUMANS} HumanScript rows")
        else:
            workers = generate_workers(
                [episode_seed, 3],
                count,
                standing_fraction=self.factory_config.standing_fraction,
                keep_clear=(start[:2],),
            )
        self.boxes: dict[str, str] = dict(self.mission.boxes)  # box -> station, robot, delivered
        self.carrying: str | None = None
        self.collisions: list[str] = []  # the cause of each contact, in order
        goal = self._next_target()
        episode = Episode(
            episode_id=f"factory-{self.mission.name}-{episode_seed}",
            split="train",  # unused: factory episodes come from seeds, not a shipped split
            layout_id=warehouse_layout().layout_id,
            layout_seed=0,
            seed=episode_seed,
            start=start,
            goal=goal,
            humans=workers,
            geodesic_distance=float(_distance_field(goal).distance_at(np.array(start[:2]))),
        )
        obs, info = self._begin(episode, warehouse_layout(), _distance_field(goal))
        info["mission"] = self._mission_info(None)
        return obs, info

    def _next_target(self) -> tuple[float, float]:
        if self.carrying is not None:  # only after a pick, so the robot has a position
            here = self.robot_position()
            drops = [s for s in STATIONS.values() if s.drop]
            nearest = min(drops, key=lambda s: float(_distance_field(s.spot).distance_at(here)))
            return nearest.spot
        for where in self.boxes.values():
            if where in STATIONS:
                return STATIONS[where].spot
        return WAYPOINTS[DOCK]

    @property
    def mission_done(self) -> bool:
        """Every box delivered and the robot back at the dock."""
        home = math.dist(self.robot_position(), WAYPOINTS[DOCK]) <= self.config.goal_radius
        return home and all(where == "delivered" for where in self.boxes.values())

    def station_here(self) -> str | None:
        """The station whose spot the robot's centre is within ``station_radius`` of, if any."""
        here = self.robot_position()
        for station in STATIONS.values():
            if math.dist(here, station.spot) <= self.factory_config.station_radius:
                return station.name
        return None

    def _station_event(self) -> str | None:
        """Pick or drop at the station the robot has stopped at, if there is one to do."""
        if self.state.speed[0] >= _STOPPED:
            return None
        name = self.station_here()
        if name is None:
            return None
        if self.carrying is None:
            box = next((b for b, where in self.boxes.items() if where == name), None)
            if box is None:
                return None
            self.boxes[box], self.carrying = "robot", box
            return f"pick {box} {name}"
        if STATIONS[name].drop:
            box, self.carrying = self.carrying, None
            self.boxes[box] = "delivered"
            return f"drop {box} {name}"
        return None

    def _mission_info(self, event: str | None) -> dict[str, Any]:
        return {
            "mission": self.mission.name,
            "carrying": self.carrying,
            "delivered": sorted(b for b, where in self.boxes.items() if where == "delivered"),
            "event": event,
            "station": self.station_here(),
        }

    # ------------------------------------------------------------------ stepping
    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, _, _, _, info = super().step(action)
        collided = "collision_cause" in info
        if collided:
            self.collisions.append(info["collision_cause"])
            self._contact = None  # a new contact is a new collision
        ended = collided and self.factory_config.end_on_collision
        event = None if ended else self._station_event()
        done = not ended and self.mission_done
        if event is not None:
            self.goal = np.array(self._next_target())
            self.distance_field = _distance_field((float(self.goal[0]), float(self.goal[1])))
            self._geodesic = float(self.distance_field.distance_at(self.robot_position()))
            obs = self._observation()
        rewards = info["rewards"]
        rewards["success"] = self.config.reward.success * ((event is not None) + done)
        terminated = ended or done
        truncated = not terminated and self.steps >= self.config.max_episode_steps
        info.pop("episode_metrics", None)
        if terminated or truncated:
            info["episode_metrics"] = self.metrics()
        info["mission"] = self._mission_info(event)
        return obs, float(sum(rewards.values())), terminated, truncated, info

    def metrics(self) -> dict[str, Any]:
        """The episode so far in CrowdNav's terms (success, path length, time, clearance, Hall
        zone fractions, P_int; ``collision_cause`` the first contact's), plus ``collisions`` (every
        contact), ``agent_collisions`` (those with the robot moving, i.e. not
        ``human_into_static``) and boxes delivered; what ``episode_metrics`` reports."""
        first = self.collisions[0] if self.collisions else None
        metrics = self._episode_metrics(self.mission_done, first)
        metrics["collisions"] = len(self.collisions)
        metrics["agent_collisions"] = sum(c != "human_into_static" for c in self.collisions)
        metrics["delivered"] = sum(where == "delivered" for where in self.boxes.values())
        metrics["boxes"] = len(self.boxes)
        return metrics
