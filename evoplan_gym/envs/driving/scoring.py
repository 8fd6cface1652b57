"""CARLA Leaderboard 2.0 scoring for Driving-v0 routes.

A route's Driving Score is its route completion (RC, %) times a penalty: the product of one
coefficient per infraction, as in the leaderboard (collision with a pedestrian 0.50, a vehicle
0.60, a static object 0.65, red-light run 0.70, stop-sign 0.80, scenario timeout 0.70, min-speed
failure 0.70). Driving outside the route's lanes lowers RC by the share of the route driven so;
route deviation, a blocked vehicle and the route timeout end the route without a coefficient.
:meth:`RouteScore.metrics` uses the leaderboard's result-file names, infractions as counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = [
    "ENDING_INFRACTIONS",
    "INFRACTIONS",
    "PENALTY_COEFFICIENTS",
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
