"""Driving-v0: a Bench2Drive-like keyword driving task on highway-env, with traffic lights.

The paper's rule showcase shields a vision-language driver that, every ten simulator ticks, says
one of four keywords; a latched target speed moves with it and a P-controller turns it into
throttle and brake every tick. This env is that loop on highway-env's lanes, IDM vehicles and
renderer, on a grid of signalised intersections (or a single one) with fixed routes and scripted
scenario events (:mod:`~evoplan_gym.envs.driving.routes`), traffic lights that NPCs obey
(:mod:`~evoplan_gym.envs.driving.lights`) and CARLA Leaderboard 2.0 scoring
(:mod:`~evoplan_gym.envs.driving.scoring`). This module is the env loop; its settings are in
:mod:`~evoplan_gym.envs.driving.config`, the ego and NPC classes in
:mod:`~evoplan_gym.envs.driving.vehicles`, the signals in
:mod:`~evoplan_gym.envs.driving.signals`, the predictor's model in
:mod:`~evoplan_gym.envs.driving.prediction` and rendering in
:mod:`~evoplan_gym.envs.driving.viewer`.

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
yielded to (:mod:`~evoplan_gym.envs.driving.pedestrians`), and the signals gain
``ped_clearance``.

Signals (``info["signals"]``, each the worst case over the decision's ticks; see
:data:`~evoplan_gym.envs.driving.signals.SIGNAL_UNITS`): the env implements the
:class:`~evoplan_gym.predictor.SignalPredictor` protocol, predicting them under constant-velocity
other vehicles, exact light timing and exact walker schedules, with the env's own signal
definitions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from highway_env.road.road import LaneIndex
from highway_env.vehicle.kinematics import Vehicle

from evoplan_gym.config import to_dict, with_overrides
from evoplan_gym.envs.driving.config import DrivingConfig
from evoplan_gym.envs.driving.lights import RED, YELLOW, TrafficLights
from evoplan_gym.envs.driving.lights import StopLine as LightStopLine
from evoplan_gym.envs.driving.pedestrians import Crosswalk, clearance
from evoplan_gym.envs.driving.prediction import predict_signals
from evoplan_gym.envs.driving.roads import (
    KERB_LANE,
    LANE_WIDTH,
    NearbyRoad,
    RoadLayout,
    exits,
    lane_route,
    turn_to,
)
from evoplan_gym.envs.driving.routes import (
    NUM_ROUTES,
    Route,
    RouteGeometry,
    build_layout,
    route_set,
)
from evoplan_gym.envs.driving.scoring import InfractionMonitor, RouteScore
from evoplan_gym.envs.driving.signals import (
    SIGNAL_NAMES,
    SIGNAL_UNITS,
    STOP_CAP,
    EgoTick,
    TrafficFrames,
    tick_signals,
    worst_over_ticks,
)
from evoplan_gym.envs.driving.vehicles import EgoVehicle, Keyword, ScenarioVehicle, latch
from evoplan_gym.envs.driving.viewer import DrivingViewer

# The signal tables are re-exported: code written before the split imports them from here.
__all__ = ["SIGNAL_NAMES", "SIGNAL_UNITS", "DrivingEnv", "Keyword"]

SPEED_SCALE = 20.0  # m/s
NEARBY = 8
NEARBY_RANGE = 60.0  # m
_OBS_HEAD = 10
_OUTSIDE_LATERAL = 1.5 * LANE_WIDTH  # m from the route lane: beyond the road's other lane
_DEVIATION_LATERAL = 30.0  # m from the route lane: route deviation
_FINISH_MARGIN = 1.0  # m before the route's end that counts as finished
_CUT_IN_GAP = 12.0  # m, bumper gap ahead of the ego at which the cut-in starts
_TRAFFIC_RADIUS = 200.0  # m, NPCs farther than this from the ego are retired and replaced
_SPAWN_CLEARANCE = 30.0  # m, background NPCs start at least this far before a stop line


@dataclass
class _EventState:
    """Progress of the route's scenario event."""

    actor: ScenarioVehicle | None = None
    fired_at: float | None = None  # s
    done: bool = False
    timed_out: bool = False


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
    :param overlay: draw :meth:`overlay_lines` (decision, time, keyword, speed, the light ahead
        and its timer) and a legend on ``rgb_array`` frames.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 1}  # noqa: RUF012
    safe_action = int(Keyword.EMERGENCY_STOP)
    signal_names = SIGNAL_NAMES

    def __init__(
        self,
        config: dict[str, Any] | None = None,
        render_mode: str | None = None,
        overlay: bool = False,
    ):
        self.config: DrivingConfig = with_overrides(DrivingConfig, config)
        self.overlay = overlay
        self.last_keyword: Keyword | None = None  # for the overlay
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
        self._viewer: DrivingViewer | None = None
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
        :class:`~evoplan_gym.envs.driving.routes.Route`), or one drawn by the seed."""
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
        self.geometry = RouteGeometry(self.layout, self.route)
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
        self.last_keyword = None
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
        self._score = RouteScore(self.geometry.length)
        self._infractions = InfractionMonitor(
            self._score,
            blocked_s=cfg.blocked_s,
            timeout_s=cfg.route_timeout_base_s + self.geometry.length / cfg.route_timeout_speed,
            outside_lateral=_OUTSIDE_LATERAL,
            deviation_lateral=_DEVIATION_LATERAL,
        )
        self._collided = False
        self._finished = False
        info = {"signals": self.current_signals(), "route_id": self.route.route_id}
        return self._observation(), info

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
        keyword = self.last_keyword = Keyword(int(action))
        ego = self.ego
        target, brake = latch(np.array([keyword]), np.array([ego.target_speed]), self.config.ego)
        ego.target_speed, ego.brake_limit = float(target[0]), float(brake[0])
        progress_before = self.progress
        counts_before = dict(self._score.counts)
        ticks = []
        for _ in range(self.config.decision_period):
            ticks.append(self._tick())
            if self._collided and self.config.terminate_on_collision:
                break
            if self._finished or self._score.ended:
                break
        worst = {name: float(value[0]) for name, value in worst_over_ticks(ticks).items()}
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

    def _tick(self) -> dict[str, npt.NDArray[np.float64]]:
        """One simulator tick: lights, events, highway-env's act/step, bookkeeping, signals."""
        self._update_obstacles()
        self._update_event()
        front_before = self._front()
        self.road.act()
        self.road.step(self.dt)
        self.time += self.dt
        self._accel = float(self.ego.action["acceleration"])
        self._update_progress()
        walkers = self._walker_clearance()
        signals = self._signals(front_before, walkers)
        self._last_accel = self._accel
        walkers_hit = set() if walkers is None else {int(i) for i in np.flatnonzero(walkers <= 0)}
        if self.config.scoring:
            self._score_tick(bool(signals["crossed_on_red"][0]), walkers_hit)
        elif self.ego.crashed or walkers_hit:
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

    def _score_tick(self, crossed_on_red: bool, walkers_hit: set[int]) -> None:
        """Leaderboard bookkeeping of one tick (:class:`InfractionMonitor`), and its collision:
        without ``terminate_on_collision`` the ego drives on."""
        ego = self.ego
        self._infractions.tick(
            ego,
            self.road.vehicles,
            time=self.time,
            dt=self.dt,
            lateral=self._lateral,
            crossed_on_red=crossed_on_red,
            walkers_hit=walkers_hit,
            waiting_at_light=self._light_ahead()[0] in (RED, YELLOW),
        )
        if ego.crashed:
            self._collided = True
            if not self.config.terminate_on_collision:
                ego.crashed = False
        if walkers_hit:
            self._collided = True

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

    def _walker_clearance(self) -> npt.NDArray[np.float64] | None:
        """Distance (m) from the ego's outline to each walker (inf if off the zebra), ``None``
        with pedestrians off; with them on but no zebra on the route, no walkers."""
        if not self.config.pedestrians:
            return None
        if self.crosswalk is None:
            return np.empty(0)
        walkers, present = self.crosswalk.positions(self.time)
        ego = self.ego
        return clearance(
            ego.position, np.array(ego.heading), ego.LENGTH / 2, ego.WIDTH / 2, walkers, present
        )

    def current_signals(self) -> dict[str, float]:
        """The signals of the current tick, as ``reset`` reports them (``step`` reports the worst
        case over a decision's ticks). Reading them changes nothing in the env, so a policy
        whose ``predict`` gets no ``info`` (the lapse driver) can read them here."""
        signals = self._signals(self._front(), self._walker_clearance())
        return {name: float(value[0]) for name, value in signals.items()}

    def _signals(
        self, front_before: float, walkers: npt.NDArray[np.float64] | None
    ) -> dict[str, npt.NDArray[np.float64]]:
        """The signals of the current tick (one row of :func:`tick_signals`) from the realised
        state; ``front_before`` is the front bumper's route distance a tick ago, ``walkers``
        :meth:`_walker_clearance`."""
        ego = self.ego
        state = EgoTick(
            s=np.array([self.progress]),
            lane=np.array([self._route_lane]),
            front_before=np.array([front_before]),
            speed=np.array([float(ego.speed)]),
            accel=np.array([self._accel]),
            last_accel=np.array([self._last_accel]),
            target_speed=np.array([float(ego.target_speed)]),
            length=ego.LENGTH,
        )
        traffic = TrafficFrames.of_vehicles(self.geometry, self._others())
        distance = None if walkers is None else walkers[None]
        return tick_signals(
            self.geometry, self.lights, self.time, self.dt, state, traffic, distance
        )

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
        others = self._others()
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
        """Predicted per-decision signals of N keyword plans of K decisions (see the protocol
        and :mod:`~evoplan_gym.envs.driving.prediction` for the model)."""
        return predict_signals(self, actions)

    # ------------------------------------------------------------------ rendering
    def render(self) -> npt.NDArray[np.uint8] | None:
        """Draw the road, vehicles and lights with highway-env's viewer, centred on the ego."""
        if self.render_mode is None:
            gym.logger.warn("render() needs render_mode='rgb_array' or 'human' in gym.make")
            return None
        if self._viewer is None:
            self._viewer = DrivingViewer(self)
        return self._viewer.render(self)

    def overlay_lines(self) -> list[str]:
        """What the overlay of a rendered frame says: decision and time, the last keyword, the
        ego's speed, the next light ahead (its colour, time left in it, distance)."""
        lines = [f"decision {self.decisions}  t = {self.time:.1f} s"]
        if self.last_keyword is not None:
            lines.append(f"keyword {self.last_keyword.name}")
        lines.append(f"speed {float(self.ego.speed):.1f} m/s")
        state, left, distance = self._light_ahead()
        if state >= 0:
            colour = ("GREEN", "YELLOW", "RED")[state]
            lines.append(f"light ahead {colour}, {left:.1f} s left, {distance:.0f} m")
        return lines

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
