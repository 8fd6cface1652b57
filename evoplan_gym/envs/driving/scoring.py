"""CARLA Leaderboard 2.0 scoring for Driving-v0 routes.

A route's Driving Score is its route completion (RC, %) times a penalty: the product of one
coefficient per infraction, as in the leaderboard (collision with a pedestrian 0.50, a vehicle
0.60, a static object 0.65, red-light run 0.70, stop-sign 0.80, scenario timeout 0.70, min-speed
failure 0.70). Driving outside the route's lanes lowers RC by the share of the route driven so;
route deviation, a blocked vehicle and the route timeout end the route without a coefficient.
:meth:`RouteScore.metrics` uses the leaderboard's result-file names, infractions as counts.

:class:`InfractionMonitor` is the leaderboard's per-tick checks (its criteria), recording into a
:class:`RouteScore` what the env saw on a tick; scenario timeouts are the env's to record, as
only the scenario knows when its event fired.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from highway_env.vehicle.kinematics import Vehicle

__all__ = [
    "ENDING_INFRACTIONS",
    "INFRACTIONS",
    "PENALTY_COEFFICIENTS",
    "InfractionMonitor",
    "MinSpeedMonitor",
    "RouteScore",
]

#: Coefficient multiplied into the penalty once per infraction.
PENALTY_COEFFICIENTS: dict[str, float] = {
    "collisions_pedestrian": 0.50,
    "collisions_vehicle": 0.60,
    "collisions_layout": 0.65,
    "red_light": 0.70,
    "stop_infraction": 0.80,
    "scenario_timeouts": 0.70,
    "min_speed_infractions": 0.70,
}
#: Infractions that end the route and carry no coefficient.
ENDING_INFRACTIONS = ("route_dev", "vehicle_blocked", "route_timeout")
#: Every infraction count of ``episode_metrics``, in the leaderboard's order.
INFRACTIONS = (
    "collisions_pedestrian",
    "collisions_vehicle",
    "collisions_layout",
    "red_light",
    "stop_infraction",
    "outside_route_lanes",
    "route_dev",
    "vehicle_blocked",
    "route_timeout",
    "min_speed_infractions",
    "scenario_timeouts",
)


@dataclass
class RouteScore:
    """The running score of one route.

    :param route_length: the route's length (m), from the ego's start to its end.
    """

    route_length: float
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(INFRACTIONS, 0))
    outside_m: float = 0.0  # m driven outside the route's lanes

    def record(self, infraction: str) -> None:
        """Count one infraction (a name of :data:`INFRACTIONS`)."""
        if infraction not in self.counts:
            raise KeyError(f"unknown infraction {infraction!r}; valid: {', '.join(INFRACTIONS)}")
        self.counts[infraction] += 1

    @property
    def ended(self) -> bool:
        """Whether an ending infraction (route deviation, blocked, timeout) happened."""
        return any(self.counts[name] for name in ENDING_INFRACTIONS)

    @property
    def penalty(self) -> float:
        """The product of the coefficients of every infraction so far."""
        return math.prod(
            coefficient ** self.counts[name] for name, coefficient in PENALTY_COEFFICIENTS.items()
        )

    def route_completion(self, progress_m: float) -> float:
        """RC (%): the share of the route completed, less the share driven outside its lanes."""
        done = min(max(progress_m, 0.0), self.route_length) / self.route_length
        outside = min(self.outside_m / self.route_length, done)
        return 100.0 * (done - outside)

    def infraction_free(self) -> bool:
        """Whether no infraction at all was counted."""
        return not any(self.counts.values())

    def metrics(self, progress_m: float) -> dict[str, float | int]:
        """Leaderboard result-file fields: scores and infraction counts."""
        route = self.route_completion(progress_m)
        penalty = self.penalty
        return {
            "score_route": route,
            "score_penalty": penalty,
            "score_composed": route * penalty,
            **self.counts,
        }


@dataclass
class MinSpeedMonitor:
    """Counts min-speed infractions: the ego much slower than the traffic around it.

    Over each window of ``window_s`` with traffic nearby for at least half of it, the ego's mean
    speed below ``ratio`` times the traffic's mean speed (when that is above ``min_traffic``
    m/s) is one infraction, the leaderboard's ``min_speed_infractions``.
    """

    window_s: float = 20.0
    ratio: float = 0.5
    min_traffic: float = 3.0
    _elapsed: float = 0.0
    _ego: float = 0.0
    _traffic: float = 0.0
    _traffic_s: float = 0.0

    def update(self, dt: float, ego_speed: float, traffic_speed: float | None) -> bool:
        """Add one tick; return whether a window just closed with an infraction."""
        self._elapsed += dt
        self._ego += ego_speed * dt
        if traffic_speed is not None:
            self._traffic += traffic_speed * dt
            self._traffic_s += dt
        if self._elapsed < self.window_s:
            return False
        slow = False
        if self._traffic_s >= self.window_s / 2:
            traffic = self._traffic / self._traffic_s
            slow = traffic > self.min_traffic and self._ego / self._elapsed < self.ratio * traffic
        self._elapsed = self._ego = self._traffic = self._traffic_s = 0.0
        return slow


_BLOCKED_SPEED = 0.1  # m/s, below which the ego stands still
_NEARBY_TRAFFIC = 50.0  # m, radius of the traffic the min-speed check compares the ego with


def _touching(a: Vehicle, b: Vehicle) -> bool:
    """Whether two vehicles are within a car length (the one highway-env just crashed)."""
    return bool(np.linalg.norm(a.position - b.position) < a.LENGTH + 1.0)


@dataclass
class InfractionMonitor:
    """The leaderboard's infraction checks of one route, tick by tick, into :attr:`score`.

    :param score: the route's score, which :meth:`tick` records into.
    :param blocked_s: seconds standing still (not waiting at a light) that end the route.
    :param timeout_s: the route timeout (s).
    :param outside_lateral: distance (m) from the route lane's centre beyond which the ego is
        outside the route's lanes; ``deviation_lateral`` the same for a route deviation.
    """

    score: RouteScore
    blocked_s: float
    timeout_s: float
    outside_lateral: float
    deviation_lateral: float
    min_speed: MinSpeedMonitor = field(default_factory=MinSpeedMonitor)
    _contacts: set[int] = field(default_factory=set)  # ids of the vehicles touched last tick
    _walker_contacts: set[int] = field(default_factory=set)
    _outside: bool = False
    _still_s: float = 0.0

    def tick(
        self,
        ego: Vehicle,
        vehicles: Sequence[Vehicle],
        *,
        time: float,
        dt: float,
        lateral: float,
        crossed_on_red: bool,
        walkers_hit: set[int],
        waiting_at_light: bool,
    ) -> None:
        """Record the infractions of one tick.

        :param ego: the ego after the tick (``crashed`` if highway-env found a collision).
        :param vehicles: every vehicle on the road, the ego included.
        :param time: the simulated time (s) after the tick; ``dt`` the tick (s).
        :param lateral: the ego's offset (m) from its route lane's centre.
        :param crossed_on_red: whether the front bumper crossed a stop line on red this tick (the
            ``crossed_on_red`` signal: stop lines are over 90 m apart, so one at most).
        :param walkers_hit: the walkers (indices) the ego touches.
        :param waiting_at_light: whether the light ahead is red or yellow (standing still then
            is not being blocked).
        """
        score = self.score
        if crossed_on_red:
            score.record("red_light")
        contacts = set()
        if ego.crashed:
            for v in vehicles:
                if v is not ego and v.crashed and _touching(ego, v):
                    contacts.add(id(v))
                    if id(v) not in self._contacts:
                        score.record("collisions_vehicle")
            if not contacts and not self._contacts:
                score.record("collisions_layout")
        self._contacts = contacts
        for _ in walkers_hit - self._walker_contacts:
            score.record("collisions_pedestrian")
        self._walker_contacts = walkers_hit
        speed = max(float(ego.speed), 0.0)
        outside = abs(lateral) > self.outside_lateral
        if outside:
            score.outside_m += speed * dt
            if not self._outside:
                score.record("outside_route_lanes")
        self._outside = outside
        if abs(lateral) > self.deviation_lateral and not score.ended:
            score.record("route_dev")
        self._still_s = (
            self._still_s + dt if speed < _BLOCKED_SPEED and not waiting_at_light else 0.0
        )
        if self._still_s > self.blocked_s and not score.ended:
            score.record("vehicle_blocked")
        if time > self.timeout_s and not score.ended:
            score.record("route_timeout")
        x, y = ego.position
        nearby = [  # traffic going the ego's way within _NEARBY_TRAFFIC
            v.speed
            for v in vehicles
            if v is not ego
            and (v.position[0] - x) ** 2 + (v.position[1] - y) ** 2 < _NEARBY_TRAFFIC**2
            and math.cos(v.heading - ego.heading) > 0.7
        ]
        if self.min_speed.update(dt, speed, float(np.mean(nearby)) if nearby else None):
            score.record("min_speed_infractions")
