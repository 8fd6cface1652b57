"""Driving-v0: a Bench2Drive-like keyword driving task on highway-env, with traffic lights.

The paper's rule showcase shields a vision-language driver that, every ten simulator ticks, says
one of four keywords; a latched target speed moves with it and a P-controller turns it into
throttle and brake every tick. This env is that loop on highway-env's lanes, IDM vehicles and
renderer, on a grid of signalised intersections (or a single one) with fixed routes and scripted
scenario events (:mod:`.driving_routes`), traffic lights that NPCs obey (:mod:`.driving_lights`)
and CARLA Leaderboard 2.0 scoring (:mod:`.driving_scoring`).

Example::

    import gymnasium as gym
    import evoplan_gym  # registers the envs

    env = gym.make("evoplan/Driving-v0", config={"layout": "single", "split": "eval"})
    obs, info = env.reset(seed=0, options={"route_id": 3})
    obs, reward, terminated, truncated, info = env.step(0)  # ACCELERATE
    info["signals"]["red_stop_margin"]

Actions (``Discrete(4)``, one per decision of ``decision_period`` ticks): 0 ACCELERATE (target
speed += ``ego.delta_v``, capped at ``ego.max_target_speed``), 1 COAST (keep), 2 BRAKE (halve),
3 EMERGENCY_STOP (target 0, and the only action allowed to brake harder than the comfort limit).
Steering follows the route.

Observation (a ``Box`` of float32 in [-1, 1]):

=========  ===================================================================================
index      meaning
=========  ===================================================================================
0          ego speed / ``SPEED_SCALE`` (20 m/s)
1          target speed / ``SPEED_SCALE``
2          speed limit of the ego's lane / ``SPEED_SCALE``
3          distance from the front bumper to the next stop line / ``STOP_CAP`` (200 m), clipped
4, 5, 6    light ahead is green, yellow, red (one-hot; all 0 with lights off or none ahead)
7          time left in that light's phase / its cycle
8          1 inside an intersection, else 0
9          route completion, 0–1
10 …       ``NEARBY`` (8) vehicles, nearest first, 5 values each: present (0/1), x and y in the
           ego's frame / ``NEARBY_RANGE`` (60 m), relative velocity in the ego's frame /
           ``SPEED_SCALE``; rows of absent vehicles are 0
=========  ===================================================================================

With ``pedestrians`` on, even routes have a zebra crossing whose walkers are scored, drawn and
yielded to (:mod:`.driving_pedestrians`), and the signals gain ``ped_clearance``.

Signals (``info["signals"]``, each the worst case over the decision's ticks; see
:data:`SIGNAL_UNITS`): the env implements the :class:`~evoplan_gym.predictor.SignalPredictor`
protocol, predicting them under constant-velocity other vehicles, exact light timing and exact
walker schedules, with the env's own signal definitions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import numpy.typing as npt
import pygame
from gymnasium import spaces
from highway_env.envs.common.graphics import EnvViewer
from highway_env.road.road import LaneIndex, Road
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle

from evoplan_gym.config import to_dict, with_overrides
from evoplan_gym.envs.driving.lights import (
    GREEN,
    RED,
    STOP_MARGIN,
    YELLOW,
    YELLOW_COMMIT_DECEL,
    LightTiming,
    SignalAwareIDMVehicle,
    TrafficLights,
)
from evoplan_gym.envs.driving.lights import StopLine as LightStopLine
from evoplan_gym.envs.driving.pedestrians import Crosswalk, clearance
from evoplan_gym.envs.driving.roads import (
    KERB_LANE,
    LANE_WIDTH,
    LaneTable,
    NearbyRoad,
    RoadLayout,
    exits,
    lane_route,
    turn_to,
)
from evoplan_gym.envs.driving.routes import NUM_ROUTES, Route, build_layout, route_set
from evoplan_gym.envs.driving.scoring import MinSpeedMonitor, RouteScore

__all__ = [
    "SIGNAL_NAMES",
    "SIGNAL_UNITS",
    "DrivingConfig",
    "DrivingEnv",
    "EgoConfig",
    "EgoVehicle",
    "Keyword",
    "RewardConfig",
    "ScenarioVehicle",
]


class Keyword(IntEnum):
    """The driver's four keywords, the env's actions."""

    ACCELERATE = 0
    COAST = 1
    BRAKE = 2
    EMERGENCY_STOP = 3


#: Signal names and units, in ``info["signals"]`` order; each is the worst case over a decision.
SIGNAL_UNITS: dict[str, str] = {
    "speed": "m/s, max",
    "accel": "m/s², the tick value of largest magnitude (signed)",
    "jerk": "m/s³, the tick value of largest magnitude (signed)",
    "target_speed": "m/s, at the decision's end",
    "lane_speed_limit": "m/s, min",
    "speed_over_limit": "m/s, speed - lane speed limit, max (negative when under)",
    "lead_gap": "m, bumper to bumper to the vehicle ahead on the route, min (100 if none)",
    "lead_closing_rate": "m/s, ego speed - lead speed, max (0 if none)",
    "ttc": "s, lead_gap (0 if overlapping) / closing rate when closing, min (capped at 100)",
    "light_red_ahead": "1 if the next stop line's light is red, max",
    "dist_to_stop_line": "m, front bumper to the next stop line, min (200 if none)",
    "in_intersection": "1 inside an intersection box, max",
    "crossed_on_red": "1 if the front bumper crossed a stop line on red, max",
    "red_stop_margin": "m, dist_to_stop_line when the light ahead is red or yellow, else 200; min",
    "ped_clearance": "m, ego's outline to the nearest walker's, min (50 if none); only with "
    "pedestrians on",
}
#: The signals of an env without pedestrians; with them, ``ped_clearance`` is appended.
SIGNAL_NAMES: tuple[str, ...] = tuple(name for name in SIGNAL_UNITS if name != "ped_clearance")
_MAX = frozenset(
    {"speed", "speed_over_limit", "lead_closing_rate", "light_red_ahead", "in_intersection"}
    | {"crossed_on_red"}
)
_MIN = frozenset(
    {"lane_speed_limit", "lead_gap", "ttc", "dist_to_stop_line", "red_stop_margin"}
    | {"ped_clearance"}
)
_ABS = frozenset({"accel", "jerk"})

GAP_CAP = 100.0  # m
TTC_CAP = 100.0  # s
STOP_CAP = 200.0  # m
PED_CAP = 50.0  # m
_LEAD_LATERAL = 2.5  # m from a route lane's centre within which a vehicle is on it
_LEAD_LANES = 3  # route lanes searched for the lead, from the ego's own on
SPEED_SCALE = 20.0  # m/s
NEARBY = 8
NEARBY_RANGE = 60.0  # m
_OBS_HEAD = 10
_BLOCKED_SPEED = 0.1  # m/s
_OUTSIDE_LATERAL = 1.5 * LANE_WIDTH  # m from the route lane: beyond the road's other lane
_DEVIATION_LATERAL = 30.0  # m from the route lane: route deviation
_FINISH_MARGIN = 1.0  # m before the route's end that counts as finished
_CUT_IN_GAP = 12.0  # m, bumper gap ahead of the ego at which the cut-in starts
_TRAFFIC_RADIUS = 200.0  # m, NPCs farther than this from the ego are retired and replaced
_SPAWN_CLEARANCE = 30.0  # m, background NPCs start at least this far before a stop line


@dataclass(frozen=True)
class EgoConfig:
    """The ego's keyword latch and P-controller."""

    delta_v: float = 2.0  # m/s added to the target speed by ACCELERATE
    max_target_speed: float = 14.0  # m/s cap of the target speed (above the 12 m/s limit)
    initial_speed: float = 6.0  # m/s, also the initial target speed
    gain: float = 1.0 / 0.6  # 1/s, P-controller gain (highway-env's KP_A)
    max_accel: float = 3.0  # m/s², comfort throttle limit
    comfort_brake: float = 4.0  # m/s², brake limit of every action but EMERGENCY_STOP
    emergency_brake: float = 8.0  # m/s², brake limit of EMERGENCY_STOP

    def __post_init__(self) -> None:
        for name in ("delta_v", "max_target_speed", "gain", "max_accel"):
            if getattr(self, name) <= 0:
                raise ValueError(f"ego.{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.comfort_brake <= self.emergency_brake:
            raise ValueError(
                "ego: need 0 < comfort_brake <= emergency_brake, got "
                f"{self.comfort_brake} and {self.emergency_brake}"
            )
        if not 0 <= self.initial_speed <= self.max_target_speed:
            raise ValueError(
                f"ego.initial_speed must be in [0, max_target_speed], got {self.initial_speed}"
            )


@dataclass(frozen=True)
class RewardConfig:
    """Reward terms per decision; each is reported apart in ``info["rewards"]``."""

    progress: float = 0.1  # per metre of route completed
    collision: float = -10.0  # per collision
    red_light: float = -5.0  # per red light run
    route_completed: float = 10.0  # on finishing the route


@dataclass(frozen=True)
class DrivingConfig:
    """Every setting of Driving-v0; :meth:`DrivingEnv.default_config` gives it as a dict."""

    layout: Literal["grid", "single"] = "grid"  # 2 x 2 grid of intersections, or one
    split: Literal["train", "eval"] = "train"  # route pool (40 routes each)
    traffic_density: float = 1.0  # background vehicles per approach of the intersection ahead
    # of the ego (0–4; 1.0: 4 vehicles), kept around the ego as it drives
    pedestrians: bool = False  # the routes' zebra crossings (even route ids) and their walkers
    simulation_frequency: int = 10  # Hz, simulator ticks per second
    decision_period: int = 10  # ticks per decision (env step)
    terminate_on_collision: bool = True
    max_decisions: int = 200  # truncation
    max_vehicles: int = 20  # NPCs at most, scenario actors included
    traffic_lights: bool = True  # False: no lights at all (NPCs and ego drive through)
    scoring: bool = True  # False: no infraction bookkeeping (benchmark baseline)
    route_timeout_base_s: float = 60.0  # s, route timeout = base + length / timeout_speed
    route_timeout_speed: float = 4.0  # m/s
    blocked_s: float = 90.0  # s standing still (not at a red) that ends the route
    scenario_timeout_s: float = 60.0  # s after an event fires to get 60 m past it
    lights: LightTiming = field(default_factory=LightTiming)
    ego: EgoConfig = field(default_factory=EgoConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    screen_size: int = 600  # px, square render
    render_scaling: float = 4.0  # px per m

    def __post_init__(self) -> None:
        if not 0 <= self.traffic_density <= 4:
            raise ValueError(f"traffic_density must be in [0, 4], got {self.traffic_density}")
        for name in ("simulation_frequency", "decision_period", "max_decisions"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.max_vehicles < 0:
            raise ValueError(f"max_vehicles must be >= 0, got {self.max_vehicles}")


class EgoVehicle(ControlledVehicle):
    """highway-env's route-following vehicle with a clipped P-controller on a latched target.

    Steering is highway-env's lane-following controller; the longitudinal command is
    ``gain * (target_speed - speed)``, clipped to ``[-brake_limit, max_accel]``.
    """

    def __init__(self, road: Road, lane_index: LaneIndex, longitudinal: float, ego: EgoConfig):
        lane = road.network.get_lane(lane_index)
        super().__init__(
            road,
            lane.position(longitudinal, 0.0),
            lane.heading_at(longitudinal),
            ego.initial_speed,
            target_lane_index=lane_index,
            target_speed=ego.initial_speed,
        )
        self.target_speed = ego.initial_speed
        self.gain = ego.gain
        self.max_accel = ego.max_accel
        self.brake_limit = ego.comfort_brake
        self.color = (60, 200, 60)

    def speed_control(self, target_speed: float) -> float:
        """The P-controller, clipped to the comfort (or emergency) limits."""
        command = self.gain * (target_speed - self.speed)
        return float(np.clip(command, -self.brake_limit, self.max_accel))


class ScenarioVehicle(SignalAwareIDMVehicle):
    """An NPC that a scenario event can override: a forced acceleration (m/s²) while set."""

    forced_acceleration: float | None = None

    def act(self, action: dict[str, Any] | str | None = None) -> None:
        """IDM and MOBIL, then the forced acceleration if an event set one."""
        super().act(action)
        if self.forced_acceleration is not None and not self.crashed:
            self.action["acceleration"] = self.forced_acceleration


@dataclass
class _EventState:
    """Progress of the route's scenario event."""

    actor: ScenarioVehicle | None = None
    fired_at: float | None = None  # s
    done: bool = False
    timed_out: bool = False


class _RouteGeometry:
    """The route as a 1-D road: lane lengths, limits, stop lines and intersections by distance."""

    def __init__(self, layout: RoadLayout, route: Route):
        net = layout.network
        self.lanes = lane_route(net, route.nodes, route.lane)
        lengths = np.array([net.get_lane(index).length for index in self.lanes])
        self.starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]]) - route.start_m
        self.length = float(lengths.sum() - route.start_m)
        self.limits = np.array([net.get_lane(index).speed_limit for index in self.lanes])
        self.connector = np.array([":in" in road[0] for road in route.roads])
        stops = [i for i, road in enumerate(route.roads) if ":in" in road[1]]
        self.stop_s = np.array([self.starts[i] + lengths[i] for i in stops])
        self.stop_sites = route.intersections  # (intersection, arm) per stop line
        self.stop_k = np.array([k for k, _ in self.stop_sites], dtype=np.int64)
        self.stop_axis = np.array([arm % 2 for _, arm in self.stop_sites], dtype=np.int64)
        self.table = LaneTable([net.get_lane(index) for index in self.lanes])

    def lane_at(self, s: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
        """Index of the route lane at route distance ``s``."""
        index = np.searchsorted(self.starts, s, side="right") - 1
        return np.clip(index, 0, len(self.lanes) - 1)

    def pose(
        self, s: npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Position (shape ``(..., 2)``) and heading on the route lanes' centre at ``s`` (m)."""
        lane = self.lane_at(s)
        return self.table.position(lane, s - self.starts[lane])


@dataclass(frozen=True)
class _TrafficFrames:
    """Other vehicles seen from the route's lanes: arrays of shape ``(..., vehicles, lanes)``."""

    on_lane: npt.NDArray[np.bool_]  # within a lane's ends (± half a car) and _LEAD_LATERAL
    route_s: npt.NDArray[np.float64]  # m, route distance of the vehicle's projection
    speed: npt.NDArray[np.float64]  # m/s, velocity along the lane

    @classmethod
    def of(
        cls,
        geometry: _RouteGeometry,
        positions: npt.NDArray[np.float64],
        headings: npt.NDArray[np.float64],
        speeds: npt.NDArray[np.float64],
        half_lengths: npt.NDArray[np.float64],
    ) -> _TrafficFrames:
        """Project vehicles at ``positions`` (shape ``(..., vehicles, 2)``) with ``speeds``
        (shape ``(..., vehicles)``) onto the route lanes."""
        s, lateral, lane_heading = geometry.table.local(positions)
        half = half_lengths[:, None]
        on_lane = (s >= -half) & (s <= geometry.table.lengths + half)
        on_lane &= np.abs(lateral) < _LEAD_LATERAL
        speed = speeds[..., None] * np.cos(headings[:, None] - lane_heading)
        return cls(on_lane, geometry.starts + s, speed)

    def at(self, tick: int) -> _TrafficFrames:
        """The frames of one tick (of frames with a leading ticks axis)."""
        return _TrafficFrames(self.on_lane[tick], self.route_s[tick], self.speed[tick])

    def lead(
        self, s: npt.NDArray[np.float64], lane: npt.NDArray[np.int64], ego_length: float
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Bumper gap (m, capped) to, and speed (m/s) of, the nearest vehicle ahead of each ego
        at route distance ``s`` on route lane ``lane`` (shape ``(n,)``; frames of one tick).

        A vehicle counts on the first of the ``_LEAD_LANES`` route lanes from the ego's that
        holds it; no vehicle gives ``GAP_CAP`` and speed 0.
        """
        lanes = np.arange(self.on_lane.shape[-1])
        window = (lanes >= lane[:, None]) & (lanes < lane[:, None] + _LEAD_LANES)
        hits = self.on_lane[None] & window[:, None, :]  # (n, vehicles, lanes)
        first = hits & (np.cumsum(hits, axis=2) == 1)
        ahead = np.where(first, self.route_s, np.inf).min(axis=2, initial=np.inf)
        ahead = np.where(ahead > s[:, None], ahead, np.inf)  # (n, vehicles)
        rows = np.arange(len(s))
        nearest = ahead.argmin(axis=1) if ahead.shape[1] else np.zeros(len(s), np.int64)
        best = ahead[rows, nearest] if ahead.shape[1] else np.full(len(s), np.inf)
        found = np.isfinite(best)
        if not found.any():
            return np.full(len(s), GAP_CAP), np.zeros(len(s))
        speed = np.where(first, self.speed, 0.0).sum(axis=2)[rows, nearest]
        gap = np.where(found, np.minimum(best - s - ego_length, GAP_CAP), GAP_CAP)
        return gap, np.where(found, speed, 0.0)


def _closing_and_ttc(
    speed: npt.NDArray[np.float64],
    gap: npt.NDArray[np.float64],
    lead_speed: npt.NDArray[np.float64],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """``lead_closing_rate`` and ``ttc`` (see :data:`SIGNAL_UNITS`), for the env and the model."""
    closing = np.where(gap < GAP_CAP, speed - lead_speed, 0.0)
    ttc = np.where(closing > 1e-6, np.maximum(gap, 0.0) / np.maximum(closing, 1e-6), TTC_CAP)
    return closing, np.minimum(ttc, TTC_CAP)


def _stop_lines(layout: RoadLayout) -> list[LightStopLine]:
    """Every approach's stop line in a layout: the ends of the roads into ``in`` nodes."""
    lines = []
    for _from, targets in layout.network.graph.items():
        for _to, lanes in targets.items():
            if ":in" not in _to:
                continue
            k, arm = _to.split(":")
            points = tuple((float(p[0]), float(p[1])) for p in (lane.end for lane in lanes))
            heading = float(lanes[0].heading)
            lines.append(LightStopLine(int(k), int(arm[2:]), (_from, _to), points, heading))
    return lines


class DrivingEnv(gym.Env[npt.NDArray[np.float32], np.int64]):
    """Keyword driving through signalised intersections; see the module docstring.

    :param config: overrides of :meth:`default_config` (nested dicts merge key by key); an
        unknown key fails with its dotted path and the closest valid key.
    :param render_mode: ``"rgb_array"`` (a top-down frame centred on the ego) or ``"human"``.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 1}  # noqa: RUF012
    safe_action = int(Keyword.EMERGENCY_STOP)
    signal_names = SIGNAL_NAMES

    def __init__(self, config: dict[str, Any] | None = None, render_mode: str | None = None):
        self.config: DrivingConfig = with_overrides(DrivingConfig, config)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.render_mode = render_mode
        cfg = self.config
        self.dt = 1.0 / cfg.simulation_frequency
        self.metadata = {
            **self.metadata,
            "render_fps": cfg.simulation_frequency / cfg.decision_period,
        }
        self.layout = build_layout(cfg.layout)
        self.routes = route_set(cfg.layout, cfg.split, cfg.lights)
        self.action_space = spaces.Discrete(len(Keyword))
        size = _OBS_HEAD + 5 * NEARBY
        self.observation_space = spaces.Box(-1.0, 1.0, (size,), np.float32)
        self._stop_lines = _stop_lines(self.layout)
        self._viewer: EnvViewer | None = None
        self.route: Route = self.routes[0]
        if cfg.pedestrians:
            self.signal_names = (*SIGNAL_NAMES, "ped_clearance")

    @staticmethod
    def default_config() -> dict[str, Any]:
        """All settings with their defaults, as a plain dict (see :class:`DrivingConfig`)."""
        return to_dict(DrivingConfig())

    # ------------------------------------------------------------------ episode set-up
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        """Start a route: ``options["route_id"]`` (0–39) of the split, ``options["route"]`` (a
        :class:`~.driving_routes.Route`), or one drawn by the seed."""
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"route_id", "route"}
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {sorted(unknown)}; valid: 'route_id', 'route'"
            )
        if "route" in options:
            if not isinstance(options["route"], Route):
                raise TypeError(f"options['route'] must be a Route, got {type(options['route'])}")
            self.route = options["route"]
        elif "route_id" in options:
            route_id = options["route_id"]
            if not isinstance(route_id, int | np.integer) or not 0 <= route_id < NUM_ROUTES:
                raise ValueError(
                    f"options['route_id'] must be an int in 0..{NUM_ROUTES - 1}, got {route_id!r}"
                )
            self.route = self.routes[int(route_id)]
        else:
            self.route = self.routes[int(self.np_random.integers(NUM_ROUTES))]
        cfg = self.config
        self.geometry = _RouteGeometry(self.layout, self.route)
        self.road = NearbyRoad(
            network=self.layout.network,
            np_random=self.np_random,
            neighbour_vehicles_connected_lanes=False,
        )
        self.lights = (
            TrafficLights(cfg.lights, self.route.light_offsets, self._stop_lines)
            if cfg.traffic_lights
            else None
        )
        self.time = 0.0
        self.decisions = 0
        self.ego = EgoVehicle(self.road, self.geometry.lanes[0], self.route.start_m, cfg.ego)
        self.ego.route = list(self.geometry.lanes)
        self.road.vehicles.append(self.ego)
        self._event = _EventState()
        self._route_lane = 0
        self.progress = 0.0
        self._spawn_traffic()
        self.crosswalk = (
            Crosswalk(self.layout, self.route.crossing)
            if cfg.pedestrians and self.route.crossing is not None
            else None
        )
        self._update_obstacles()
        self._accel = self._last_accel = 0.0
        self._ped_contacts: set[int] = set()
        self._walkers_hit: set[int] = set()
        self._score = RouteScore(self.geometry.length)
        self._min_speed = MinSpeedMonitor()
        self._contacts: set[int] = set()
        self._outside = False
        self._still_s = 0.0
        self._collided = False
        self._finished = False
        signals = self._tick_signals(front_before=self._front())
        return self._observation(), {"signals": signals, "route_id": self.route.route_id}

    def _spawn_traffic(self) -> None:
        """Scenario actor and background NPCs, placed by the env's RNG."""
        route = self.route
        kind = route.event.kind
        budget = self.config.max_vehicles
        ego_lane = self.geometry.lanes[0]
        if kind in ("lead_brake", "cut_in") and budget > 0:
            lane_id = route.lane if kind == "lead_brake" else 1 - route.lane
            ahead = 25.0 if kind == "lead_brake" else 4.0
            speed = 8.0 if kind == "lead_brake" else 10.0
            actor = self.add_vehicle(
                (ego_lane[0], ego_lane[1], lane_id), route.start_m + ahead, speed
            )
            if kind == "lead_brake":  # the cut-in actor takes the ego's route when it cuts in
                actor.route = list(self.geometry.lanes)
            self._event.actor = actor
            budget -= 1
        if kind == "cross_traffic":
            k, arm = route.intersections[0]
            cross = (arm + 1) % 4
            feeder = next(
                _from
                for _from, targets in self.layout.network.graph.items()
                if f"{k}:in{cross}" in targets
            )
            lane = self.layout.network.get_lane((feeder, f"{k}:in{cross}", 0))
            for i in range(min(4, budget)):
                for lane_id in (0, 1):
                    if budget > 0:
                        self.add_vehicle(
                            (feeder, f"{k}:in{cross}", lane_id), lane.length - 8.0 - 14.0 * i, 6.0
                        )
                        budget -= 1
        self._approach_site = -1
        self._update_approaches()
        count = min(budget, round(self.config.traffic_density * 4))
        # The platoon counts as background once it has crossed: it is replaced as it leaves.
        self._background = (
            count + self.config.max_vehicles - budget - (self._event.actor is not None)
        )
        self._spawn_background(count, entry_only=False)

    def _update_approaches(self) -> None:
        """Background traffic lives on the approaches of the intersection ahead of the ego (as
        CARLA's background activity lives around the ego), so a grid costs what one
        intersection costs; this follows the ego from one intersection to the next."""
        geometry = self.geometry
        site = min(
            int(np.searchsorted(geometry.stop_s, self.progress, side="left")),
            len(geometry.stop_sites) - 1,
        )
        if site == self._approach_site:
            return
        self._approach_site = site
        k, _ = geometry.stop_sites[site]
        self._approaches = [
            (_from, _to)
            for _from, targets in self.layout.network.graph.items()
            for _to in targets
            if _to.startswith(f"{k}:in")
        ]

    def _spawn_background(self, count: int, entry_only: bool) -> None:
        """Place ``count`` background NPCs on the route's approaches (env RNG), each at least
        15 m from every vehicle; ``entry_only`` keeps them to an approach's first 20 m (for
        replacements, so traffic streams in rather than appearing next to the ego)."""
        rng = self.np_random
        for _ in range(count * 3):
            if count == 0:
                return
            _from, _to = self._approaches[int(rng.integers(len(self._approaches)))]
            lane_index = (_from, _to, int(rng.integers(2)))
            lane = self.layout.network.get_lane(lane_index)
            high = 20.0 if entry_only else lane.length - _SPAWN_CLEARANCE
            s = float(rng.uniform(0.0, high))
            position = lane.position(s, 0.0)
            if all(np.linalg.norm(v.position - position) > 15.0 for v in self.road.vehicles):
                self.add_vehicle(lane_index, s, float(rng.uniform(5.0, 10.0)))
                count -= 1

    def add_vehicle(self, lane_index: LaneIndex, s: float, speed: float) -> ScenarioVehicle:
        """Add an IDM NPC that obeys the lights on ``lane_index`` at ``s`` (m) with ``speed``
        (m/s) and a random allowed route (env RNG); set its ``forced_acceleration`` to script it.
        """
        lane = self.layout.network.get_lane(lane_index)
        npc = ScenarioVehicle(
            self.road,
            lane.position(s, 0.0),
            lane.heading_at(s),
            speed,
            target_lane_index=lane_index,
            target_speed=lane.speed_limit,
        )
        npc.route = self._random_route(lane_index)
        npc.enable_lane_change = False  # lanes are kept: turns are made from the right lane
        self.road.vehicles.append(npc)
        return npc

    def _random_route(self, lane_index: LaneIndex) -> list[LaneIndex]:
        """Lanes from ``lane_index`` to a sink, taking a random allowed turn at each
        intersection (env RNG)."""
        graph = self.layout.network.graph
        nodes = [lane_index[0], lane_index[1]]
        lane = lane_index[2]
        while nodes[-1] in graph:
            node = nodes[-1]
            if ":in" in node:
                k, arm = node.split(":in")
                turns = exits(lane)
                turn = turns[int(self.np_random.integers(len(turns)))]
                lane = KERB_LANE if turn == "right" else lane
                nodes.append(f"{k}:out{turn_to(int(arm), turn)}")
            else:
                nodes.append(next(iter(graph[node])))
        return lane_route(self.layout.network, nodes, lane_index[2])

    # ------------------------------------------------------------------ stepping
    def step(
        self, action: np.int64 | int
    ) -> tuple[npt.NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Apply one keyword, then simulate ``decision_period`` ticks (fewer if the route ends)."""
        if not self.action_space.contains(np.int64(action)):
            raise ValueError(f"action must be in Discrete(4), got {action!r}")
        keyword = Keyword(int(action))
        ego_cfg = self.config.ego
        ego = self.ego
        if keyword is Keyword.ACCELERATE:
            ego.target_speed = min(ego.target_speed + ego_cfg.delta_v, ego_cfg.max_target_speed)
        elif keyword is Keyword.BRAKE:
            ego.target_speed = ego.target_speed / 2.0
        elif keyword is Keyword.EMERGENCY_STOP:
            ego.target_speed = 0.0
        ego.brake_limit = (
            ego_cfg.emergency_brake if keyword is Keyword.EMERGENCY_STOP else ego_cfg.comfort_brake
        )
        progress_before = self.progress
        counts_before = dict(self._score.counts)
        worst: dict[str, float] = {}
        for _ in range(self.config.decision_period):
            signals = self._tick()
            for name, value in signals.items():
                worst[name] = value if name not in worst else _worse(name, worst[name], value)
            if self._collided and self.config.terminate_on_collision:
                break
            if self._finished or self._score.ended:
                break
        worst["target_speed"] = float(ego.target_speed)
        self.decisions += 1
        terminated = bool(
            self._finished
            or (self._collided and self.config.terminate_on_collision)
            or self._score.counts["route_dev"]
            or self._score.counts["vehicle_blocked"]
        )
        truncated = not terminated and bool(
            self._score.counts["route_timeout"] or self.decisions >= self.config.max_decisions
        )
        rewards = self._rewards(progress_before, counts_before)
        info: dict[str, Any] = {"signals": worst, "rewards": rewards, "keyword": keyword.name}
        if terminated or truncated:
            info["episode_metrics"] = self.episode_metrics()
        if self.render_mode == "human":
            self.render()
        return self._observation(), float(sum(rewards.values())), terminated, truncated, info

    def _rewards(self, progress_before: float, counts_before: dict[str, int]) -> dict[str, float]:
        """Per-term rewards of the last decision."""
        weights = self.config.reward
        counts = self._score.counts
        collisions = sum(
            counts[name] - counts_before[name]
            for name in ("collisions_pedestrian", "collisions_vehicle", "collisions_layout")
        )
        return {
            "progress": weights.progress * (self.progress - progress_before),
            "collision": weights.collision * collisions,
            "red_light": weights.red_light * (counts["red_light"] - counts_before["red_light"]),
            "route_completed": weights.route_completed * float(self._finished),
        }

    def episode_metrics(self) -> dict[str, float | int | bool]:
        """Leaderboard result fields of the route so far, plus ``success`` and ``route_id``."""
        done = self.geometry.length if self._finished else self.progress
        metrics: dict[str, float | int | bool] = dict(self._score.metrics(done))
        metrics["success"] = bool(self._finished and self._score.infraction_free())
        metrics["route_id"] = self.route.route_id
        return metrics

    def _front(self) -> float:
        return self.progress + self.ego.LENGTH / 2

    def _tick(self) -> dict[str, float]:
        """One simulator tick: lights, events, highway-env's act/step, bookkeeping, signals."""
        self._update_obstacles()
        self._update_event()
        front_before = self._front()
        self.road.act()
        self.road.step(self.dt)
        self.time += self.dt
        self._accel = float(self.ego.action["acceleration"])
        self._update_progress()
        signals = self._tick_signals(front_before)
        if self.config.scoring:
            self._score_tick()
        elif self.ego.crashed or self._walkers_hit:
            self._collided = True
        self._retire_npcs()
        return signals

    def _update_obstacles(self) -> None:
        """Stop lines of red and yellow lights, and yields to walkers, for the NPCs' IDM."""
        if self.lights is not None:
            self.lights.update(self.road, self.time)
        if self.crosswalk is not None:
            self.crosswalk.update(self.road, self.time)

    def _update_progress(self) -> None:
        """Route distance of the ego from its target lane (highway-env switches it at lane ends)."""
        target = self.ego.target_lane_index
        lanes = self.geometry.lanes
        k = self._route_lane
        while k + 1 < len(lanes) and lanes[k][:2] != target[:2]:
            k += 1
        if lanes[k][:2] == target[:2]:
            self._route_lane = k
        lane = self.layout.network.get_lane(lanes[self._route_lane])
        s, lateral = lane.local_coordinates(self.ego.position)
        self.progress = float(self.geometry.starts[self._route_lane] + s)
        self._lateral = float(lateral)
        if self.progress >= self.geometry.length - _FINISH_MARGIN:
            self._finished = True

    def _retire_npcs(self) -> None:
        """Drop NPCs at the end of a boundary arm, far from the ego, or crashed (towed, so none
        blocks), and stream in replacements, so the background traffic keeps its density."""
        before = len(self.road.vehicles)
        x, y = self.ego.position
        self.road.vehicles = [
            v
            for v in self.road.vehicles
            if v is self.ego
            or not (
                v.crashed
                or (v.position[0] - x) ** 2 + (v.position[1] - y) ** 2 > _TRAFFIC_RADIUS**2
                or (":sink" in v.lane_index[1] and v.lane.after_end(v.position))
            )
        ]
        self._update_approaches()
        missing = self._background - (len(self.road.vehicles) - 1)
        if len(self.road.vehicles) < before and missing > 0:
            self._spawn_background(missing, entry_only=True)

    def _update_event(self) -> None:
        """Fire the route's scenario event when the ego reaches its trigger distance."""
        event, state = self.route.event, self._event
        if (
            state.fired_at is None
            and self.progress >= event.trigger_m
            and (event.kind != "cut_in" or self._ahead_of_ego(state.actor) >= _CUT_IN_GAP)
        ):
            state.fired_at = self.time
            if state.actor is not None:
                if event.kind == "lead_brake":
                    state.actor.forced_acceleration = -7.0
                else:  # cut_in: into the ego's lane just ahead, braking a little
                    state.actor.target_lane_index = self.geometry.lanes[self._route_lane]
                    state.actor.route = list(self.geometry.lanes[self._route_lane :])
                    state.actor.forced_acceleration = -1.5
        if state.fired_at is not None and state.actor is not None:
            elapsed = self.time - state.fired_at
            if event.kind == "lead_brake" and state.actor.speed <= 0.0:
                state.actor.forced_acceleration = 0.0
            if elapsed > (5.0 if event.kind == "lead_brake" else 2.0):
                state.actor.forced_acceleration = None
        if state.fired_at is not None and not state.done:
            if self.progress >= event.trigger_m + 60.0:
                state.done = True
            elif (
                not state.timed_out
                and self.config.scoring
                and self.time - state.fired_at > self.config.scenario_timeout_s
            ):
                state.timed_out = True
                self._score.record("scenario_timeouts")

    def _ahead_of_ego(self, vehicle: Vehicle | None) -> float:
        """Bumper gap (m) from the ego to ``vehicle`` along the ego's current route lane."""
        if vehicle is None or vehicle not in self.road.vehicles:
            return -math.inf
        lane = self.layout.network.get_lane(self.geometry.lanes[self._route_lane])
        ahead = lane.local_coordinates(vehicle.position)[0]
        return float(ahead - lane.local_coordinates(self.ego.position)[0] - vehicle.LENGTH)

    def _score_tick(self) -> None:
        """Leaderboard bookkeeping of one tick: collisions, lanes, blocking, timeouts, min speed."""
        ego, score, cfg = self.ego, self._score, self.config
        contacts = set()
        if ego.crashed:
            for v in self.road.vehicles:
                if v is not ego and v.crashed and _touching(ego, v):
                    contacts.add(id(v))
                    if id(v) not in self._contacts:
                        score.record("collisions_vehicle")
            if not contacts and not self._contacts:
                score.record("collisions_layout")
            self._collided = True
            if not cfg.terminate_on_collision:
                ego.crashed = False
        self._contacts = contacts
        for _ in self._walkers_hit - self._ped_contacts:
            score.record("collisions_pedestrian")
        self._ped_contacts = self._walkers_hit
        if self._walkers_hit:
            self._collided = True
        speed = max(float(ego.speed), 0.0)
        outside = abs(self._lateral) > _OUTSIDE_LATERAL
        if outside:
            score.outside_m += speed * self.dt
            if not self._outside:
                score.record("outside_route_lanes")
        self._outside = outside
        if abs(self._lateral) > _DEVIATION_LATERAL and not score.ended:
            score.record("route_dev")
        waiting_at_red = self._light_ahead_now[0] in (RED, YELLOW)
        self._still_s = (
            self._still_s + self.dt if speed < _BLOCKED_SPEED and not waiting_at_red else 0.0
        )
        if self._still_s > cfg.blocked_s and not score.ended:
            score.record("vehicle_blocked")
        limit = cfg.route_timeout_base_s + self.geometry.length / cfg.route_timeout_speed
        if self.time > limit and not score.ended:
            score.record("route_timeout")
        x, y = ego.position
        nearby = [  # traffic going the ego's way within 50 m
            v.speed
            for v in self.road.vehicles
            if v is not ego
            and (v.position[0] - x) ** 2 + (v.position[1] - y) ** 2 < 2500.0
            and math.cos(v.heading - ego.heading) > 0.7
        ]
        if self._min_speed.update(self.dt, speed, float(np.mean(nearby)) if nearby else None):
            score.record("min_speed_infractions")

    def _light_ahead(self) -> tuple[int, float, float]:
        """State, time left (s) and distance (m) of the next stop line ahead of the front bumper."""
        front = self._front()
        geometry = self.geometry
        j = int(np.searchsorted(geometry.stop_s, front, side="left"))
        if j >= len(geometry.stop_s):
            return -1, 0.0, STOP_CAP
        distance = float(geometry.stop_s[j] - front)
        if self.lights is None:
            return -1, 0.0, distance
        state, left = self.lights.state(*geometry.stop_sites[j], self.time)
        return state, left, distance

    def _others(self) -> list[Vehicle]:
        """Every vehicle but the ego."""
        return [v for v in self.road.vehicles if v is not self.ego]

    def _traffic(self, others: list[Vehicle], elapsed: npt.NDArray[np.float64]) -> _TrafficFrames:
        """``others`` seen from the route lanes after ``elapsed`` s (shape ``(ticks,)``, equal
        steps of ``dt``): at constant velocity, except that a vehicle approaching a red light (or
        a yellow it can stop for, as :class:`SignalAwareIDMVehicle` decides) holds at its stop
        line until the light lets it go."""
        positions = np.array([v.position for v in others], dtype=np.float64).reshape(-1, 2)
        directions = np.array([v.direction for v in others], dtype=np.float64).reshape(-1, 2)
        speeds = np.array([v.speed for v in others], dtype=np.float64)
        travel = speeds * elapsed[:, None]  # (ticks, vehicles), m along the heading
        moving = np.broadcast_to(speeds, travel.shape).copy()
        held = self._held_at_lights(others, elapsed)
        if held is not None:
            index, held_travel, held_speed = held
            travel[:, index], moving[:, index] = held_travel, held_speed
        return self._frames(others, positions + travel[..., None] * directions, moving)

    def _frames(
        self,
        others: list[Vehicle],
        positions: npt.NDArray[np.float64],
        speeds: npt.NDArray[np.float64],
    ) -> _TrafficFrames:
        """:meth:`_TrafficFrames.of` for ``others`` at ``positions`` with ``speeds``."""
        return _TrafficFrames.of(
            self.geometry,
            positions,
            np.array([v.heading for v in others], dtype=np.float64),
            speeds,
            np.array([v.LENGTH / 2 for v in others], dtype=np.float64),
        )

    def _held_at_lights(
        self, others: list[Vehicle], elapsed: npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64], npt.NDArray[np.float64]] | None:
        """For the vehicles of ``others`` before a stop line: their indices, and their travel
        (m) and speed (m/s) per tick when they stop for its light (``None`` if none are)."""
        if self.lights is None:
            return None
        rows = []
        for i, v in enumerate(others):
            if ":in" not in v.lane_index[1]:
                continue
            lane = self.layout.network.get_lane(v.lane_index)
            to_line = lane.length - lane.local_coordinates(v.position)[0] - v.LENGTH / 2
            if to_line - STOP_MARGIN > 0.0:
                rows.append((i, to_line - STOP_MARGIN, *self.layout.stop_line(v.lane_index[1])))
        if not rows:
            return None
        table = np.array(rows, dtype=np.float64)
        index, room = table[:, 0].astype(np.int64), table[:, 1]
        offsets = self.lights.offsets[table[:, 2].astype(np.int64)]
        states, _ = self.lights.timing.state(self.time + elapsed[:, None], offsets, table[:, 3] % 2)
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

    def _lead(self) -> tuple[float, float]:
        """Bumper-to-bumper gap (m) to, and speed (m/s) of, the next vehicle on the route."""
        others = self._others()
        positions = np.array([v.position for v in others], dtype=np.float64).reshape(-1, 2)
        frames = self._frames(others, positions, np.array([v.speed for v in others]))
        ego_s, ego_lane = np.array([self.progress]), np.array([self._route_lane])
        gap, speed = frames.lead(ego_s, ego_lane, self.ego.LENGTH)
        return float(gap[0]), float(speed[0])

    def _walker_clearance(self) -> npt.NDArray[np.float64]:
        """Distance (m) from the ego's outline to each walker (inf if off the zebra)."""
        assert self.crosswalk is not None
        walkers, present = self.crosswalk.positions(self.time)
        ego = self.ego
        return clearance(
            ego.position, np.array(ego.heading), ego.LENGTH / 2, ego.WIDTH / 2, walkers, present
        )

    def _tick_signals(self, front_before: float) -> dict[str, float]:
        """The signals of the current tick (see :data:`SIGNAL_UNITS`)."""
        ego = self.ego
        speed = float(ego.speed)
        limit = float(self.geometry.limits[self._route_lane])
        gap, lead_speed = self._lead()
        closing, ttc = _closing_and_ttc(np.array(speed), np.array(gap), np.array(lead_speed))
        state, _, distance = self._light_ahead_now = self._light_ahead()
        crossed = 0.0
        if self.lights is not None:
            stops = self.geometry.stop_s
            hit = np.flatnonzero((front_before < stops) & (stops <= self._front()))
            for j in hit:
                if self.lights.state(*self.geometry.stop_sites[j], self.time)[0] == RED:
                    crossed = 1.0
                    if self.config.scoring:
                        self._score.record("red_light")
        jerk = (self._accel - self._last_accel) / self.dt
        self._last_accel = self._accel
        signals = {
            "speed": speed,
            "accel": self._accel,
            "jerk": jerk,
            "target_speed": float(ego.target_speed),
            "lane_speed_limit": limit,
            "speed_over_limit": speed - limit,
            "lead_gap": float(gap),
            "lead_closing_rate": float(closing),
            "ttc": float(ttc),
            "light_red_ahead": float(state == RED),
            "dist_to_stop_line": float(min(distance, STOP_CAP)),
            "in_intersection": float(self.geometry.connector[self._route_lane]),
            "crossed_on_red": crossed,
            "red_stop_margin": float(min(distance, STOP_CAP))
            if state in (RED, YELLOW)
            else STOP_CAP,
        }
        if self.config.pedestrians:
            walkers = self._walker_clearance() if self.crosswalk is not None else np.empty(0)
            signals["ped_clearance"] = float(min(walkers.min(initial=PED_CAP), PED_CAP))
            self._walkers_hit = {int(i) for i in np.flatnonzero(walkers <= 0.0)}
        return signals

    # ------------------------------------------------------------------ observation
    def _observation(self) -> npt.NDArray[np.float32]:
        """The vector of the module docstring."""
        ego = self.ego
        obs = np.zeros(_OBS_HEAD + 5 * NEARBY, dtype=np.float32)
        state, left, distance = self._light_ahead()
        obs[0] = ego.speed / SPEED_SCALE
        obs[1] = ego.target_speed / SPEED_SCALE
        obs[2] = self.geometry.limits[self._route_lane] / SPEED_SCALE
        obs[3] = min(distance, STOP_CAP) / STOP_CAP
        if state >= 0:
            obs[4 + state] = 1.0
            obs[7] = left / self.config.lights.cycle_s
        obs[8] = float(self.geometry.connector[self._route_lane])
        obs[9] = self.progress / self.geometry.length
        others = [v for v in self.road.vehicles if v is not ego]
        if others:
            deltas = np.array([v.position - ego.position for v in others])
            order = np.argsort(np.hypot(deltas[:, 0], deltas[:, 1]))[:NEARBY]
            c, s = math.cos(ego.heading), math.sin(ego.heading)
            rotate = np.array([[c, s], [-s, c]])
            for row, i in enumerate(order):
                rel = rotate @ deltas[i] / NEARBY_RANGE
                vel = rotate @ (others[i].velocity - ego.velocity) / SPEED_SCALE
                obs[_OBS_HEAD + 5 * row : _OBS_HEAD + 5 * row + 5] = (1.0, *rel, *vel)
        return np.clip(obs, -1.0, 1.0)

    # ------------------------------------------------------------------ prediction
    def predict_signals(
        self, actions: npt.NDArray[np.integer[Any]]
    ) -> dict[str, npt.NDArray[np.float64]]:
        """Predicted per-decision signals of N keyword plans of K decisions (see the protocol).

        The ego follows its route's lane centres under the exact keyword latch and P-controller;
        every other vehicle keeps its velocity (a straight line: a cut-in drifting into the
        ego's lane becomes the lead, a crossing car counts while it is on a route lane) but
        holds at a red stop line as the NPCs do; lights and walkers follow their exact
        schedules. Signals use the env's own definitions
        (:class:`_TrafficFrames`, :func:`_closing_and_ttc`) tick by tick, for all N plans at
        once, reduced as the env reduces them. Nothing of the env changes and its RNG is not
        drawn.
        """
        actions = np.asarray(actions)
        n, horizon = actions.shape
        cfg, ego_cfg, dt = self.config, self.config.ego, self.dt
        ticks = horizon * cfg.decision_period
        times = np.cumsum(np.concatenate([[self.time], np.full(ticks, dt)]))[1:]
        traffic = self._traffic(self._others(), times - self.time)
        walkers = self.crosswalk.positions(times) if self.crosswalk is not None else None
        v = np.full(n, float(self.ego.speed))
        s = np.full(n, self.progress)
        target = np.full(n, float(self.ego.target_speed))
        last_accel = np.full(n, self._accel)
        half = self.ego.LENGTH / 2
        out = {name: np.empty((n, horizon)) for name in self.signal_names}
        for k in range(horizon):
            a = actions[:, k]
            target = np.where(
                a == Keyword.ACCELERATE,
                np.minimum(target + ego_cfg.delta_v, ego_cfg.max_target_speed),
                np.where(
                    a == Keyword.BRAKE,
                    target / 2.0,
                    np.where(a == Keyword.EMERGENCY_STOP, 0.0, target),
                ),
            )
            brake = np.where(
                a == Keyword.EMERGENCY_STOP, ego_cfg.emergency_brake, ego_cfg.comfort_brake
            )
            worst: dict[str, npt.NDArray[np.float64]] = {}
            for tick in range(k * cfg.decision_period, (k + 1) * cfg.decision_period):
                accel = np.clip(ego_cfg.gain * (target - v), -brake, ego_cfg.max_accel)
                front_before = s + half
                s = s + v * dt
                v = v + accel * dt
                signals = self._model_signals(
                    s,
                    v,
                    accel,
                    last_accel,
                    target,
                    front_before,
                    float(times[tick]),
                    traffic.at(tick),
                )
                if cfg.pedestrians:
                    signals["ped_clearance"] = self._model_clearance(s, walkers, tick)
                last_accel = accel
                for name, value in signals.items():
                    worst[name] = (
                        value if name not in worst else _worse_array(name, worst[name], value)
                    )
            worst["target_speed"] = target
            for name in self.signal_names:
                out[name][:, k] = worst[name]
        return out

    def _model_clearance(
        self,
        s: npt.NDArray[np.float64],
        walkers: tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]] | None,
        tick: int,
    ) -> npt.NDArray[np.float64]:
        """``ped_clearance`` at ``tick`` of egos on the route's lane centres at distances ``s``,
        from the walkers' positions and presence at every predicted tick (``None``: no zebra)."""
        if walkers is None:
            return np.full_like(s, PED_CAP)
        xy, heading = self.geometry.pose(s)
        ego = self.ego
        points, present = walkers[0][tick], walkers[1][tick]
        distance = clearance(xy, heading, ego.LENGTH / 2, ego.WIDTH / 2, points, present)
        return np.minimum(distance.min(axis=-1, initial=PED_CAP), PED_CAP)

    def _model_signals(
        self,
        s: npt.NDArray[np.float64],
        v: npt.NDArray[np.float64],
        accel: npt.NDArray[np.float64],
        last_accel: npt.NDArray[np.float64],
        target: npt.NDArray[np.float64],
        front_before: npt.NDArray[np.float64],
        t: float,
        traffic: _TrafficFrames,
    ) -> dict[str, npt.NDArray[np.float64]]:
        """The model's signals of one tick, for every plan at once."""
        geometry = self.geometry
        front = s + self.ego.LENGTH / 2
        lane = geometry.lane_at(s)
        limit = geometry.limits[lane]
        gap, lead_speed = traffic.lead(s, lane, self.ego.LENGTH)
        closing, ttc = _closing_and_ttc(v, gap, lead_speed)
        stops = geometry.stop_s
        j = np.searchsorted(stops, front, side="left")
        ahead = j < len(stops)
        jc = np.minimum(j, max(len(stops) - 1, 0))
        distance = np.where(ahead, stops[jc] - front if len(stops) else STOP_CAP, STOP_CAP)
        distance = np.minimum(distance, STOP_CAP)
        red_ahead = np.zeros_like(s)
        margin = np.full_like(s, STOP_CAP)
        crossed = np.zeros_like(s)
        if self.lights is not None and len(stops):
            offsets = self.lights.offsets[geometry.stop_k]
            states, _ = self.lights.timing.state(t, offsets, geometry.stop_axis)  # per stop line
            state_ahead = np.where(ahead, states[jc], GREEN)
            red_ahead = (state_ahead == RED).astype(np.float64)
            margin = np.where(state_ahead != GREEN, distance, STOP_CAP)
            passed = (front_before[:, None] < stops) & (stops <= front[:, None]) & (states == RED)
            crossed = passed.any(axis=1).astype(np.float64)
        return {
            "speed": v,
            "accel": accel,
            "jerk": (accel - last_accel) / self.dt,
            "target_speed": target,
            "lane_speed_limit": limit,
            "speed_over_limit": v - limit,
            "lead_gap": gap,
            "lead_closing_rate": closing,
            "ttc": ttc,
            "light_red_ahead": red_ahead,
            "dist_to_stop_line": distance,
            "in_intersection": geometry.connector[lane].astype(np.float64),
            "crossed_on_red": crossed,
            "red_stop_margin": margin,
        }

    # ------------------------------------------------------------------ rendering
    def render(self) -> npt.NDArray[np.uint8] | None:
        """Draw the road, vehicles and lights with highway-env's viewer, centred on the ego."""
        if self.render_mode is None:
            gym.logger.warn("render() needs render_mode='rgb_array' or 'human' in gym.make")
            return None
        if self._viewer is None:
            self._viewer = EnvViewer(_ViewerScene(self), config=self._viewer_config())
        self._viewer.env = _ViewerScene(self)
        self._viewer.display()
        if self.lights is not None:
            self.lights.draw(self._viewer.sim_surface, self.time)
        if self.crosswalk is not None:
            self.crosswalk.draw(self._viewer.sim_surface, self.time)
        if self.render_mode == "rgb_array":
            return self._viewer.get_image()
        self._viewer.screen.blit(self._viewer.sim_surface, (0, 0))
        pygame.display.flip()
        return None

    def _viewer_config(self) -> dict[str, Any]:
        size = self.config.screen_size
        return {
            "offscreen_rendering": self.render_mode != "human",
            "screen_width": size,
            "screen_height": size,
            "scaling": self.config.render_scaling,
            "centering_position": [0.5, 0.5],
            "render_agent": True,
            "simulation_frequency": self.config.simulation_frequency,
            "real_time_rendering": False,
        }

    def close(self) -> None:
        """Close the viewer, if any."""
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def __getstate__(self) -> dict[str, Any]:
        """Pickle without the pygame viewer."""
        state = dict(self.__dict__)
        state["_viewer"] = None
        return state


class _ViewerScene:
    """What highway-env's ``EnvViewer`` reads from an env: road, ego, config and no overlays."""

    observation_type = None
    action_type = None

    def __init__(self, env: DrivingEnv):
        self.road = env.road
        self.vehicle = env.ego
        self.config = env._viewer_config()


def _touching(a: Vehicle, b: Vehicle) -> bool:
    """Whether two vehicles are within a car length (the one highway-env just crashed)."""
    return bool(np.linalg.norm(a.position - b.position) < a.LENGTH + 1.0)


def _worse(name: str, a: float, b: float) -> float:
    """The worse of two tick values of signal ``name``."""
    if name in _MAX:
        return max(a, b)
    if name in _MIN:
        return min(a, b)
    if name in _ABS:
        return a if abs(a) >= abs(b) else b
    return b


def _worse_array(
    name: str, a: npt.NDArray[np.float64], b: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """:func:`_worse` element-wise."""
    if name in _MAX:
        return np.maximum(a, b)
    if name in _MIN:
        return np.minimum(a, b)
    if name in _ABS:
        return np.where(np.abs(a) >= np.abs(b), a, b)
    return b
