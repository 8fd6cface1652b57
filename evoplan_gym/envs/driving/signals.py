"""The signals of Driving-v0, defined once for the env and its predictor.

Every tick yields the signals of :data:`SIGNAL_UNITS` from the ego's state on the route
(:class:`EgoTick`), the other vehicles seen from the route's lanes (:class:`TrafficFrames`), the
lights' exact schedule and the walkers' distances; a decision reports, per signal, the worst of
its ticks (:func:`worst_over_ticks`). Both functions are vectorised over egos: the env calls them
with one row (its realised state), the predictor with one row per plan (its model's state), so
a predicted signal and a reported one differ only where the two states differ.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from highway_env.vehicle.kinematics import Vehicle

from evoplan_gym.envs.driving.lights import GREEN, RED, TrafficLights
from evoplan_gym.envs.driving.routes import RouteGeometry

__all__ = [
    "GAP_CAP",
    "PED_CAP",
    "SIGNAL_NAMES",
    "SIGNAL_UNITS",
    "STOP_CAP",
    "TTC_CAP",
    "EgoTick",
    "TrafficFrames",
    "closing_and_ttc",
    "tick_signals",
    "worst_over_ticks",
]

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
_ABS = frozenset({"accel", "jerk"})  # the rest (target_speed) reports the last tick

GAP_CAP = 100.0  # m
TTC_CAP = 100.0  # s
STOP_CAP = 200.0  # m
PED_CAP = 50.0  # m
_LEAD_LATERAL = 2.5  # m from a route lane's centre within which a vehicle is on it
_LEAD_LANES = 3  # route lanes searched for the lead, from the ego's own on


@dataclass
class EgoTick:
    """The ego's state at one tick, for n egos at once (arrays of shape ``(n,)``).

    ``lane`` is the route lane the ego drives on: the env's is highway-env's target lane (which
    switches when the front bumper reaches a lane's end), the predictor's the lane at ``s``.
    """

    s: npt.NDArray[np.float64]  # m, route distance of the ego's centre
    lane: npt.NDArray[np.int64]  # index into the route's lanes
    front_before: npt.NDArray[np.float64]  # m, route distance of the front bumper a tick ago
    speed: npt.NDArray[np.float64]  # m/s
    accel: npt.NDArray[np.float64]  # m/s², this tick's
    last_accel: npt.NDArray[np.float64]  # m/s², the previous tick's
    target_speed: npt.NDArray[np.float64]  # m/s
    length: float  # m, the ego's length


@dataclass(frozen=True)
class TrafficFrames:
    """Other vehicles seen from the route's lanes: arrays of shape ``(..., vehicles, lanes)``."""

    on_lane: npt.NDArray[np.bool_]  # within a lane's ends (± half a car) and _LEAD_LATERAL
    route_s: npt.NDArray[np.float64]  # m, route distance of the vehicle's projection
    speed: npt.NDArray[np.float64]  # m/s, velocity along the lane

    @classmethod
    def of(
        cls,
        geometry: RouteGeometry,
        positions: npt.NDArray[np.float64],
        headings: npt.NDArray[np.float64],
        speeds: npt.NDArray[np.float64],
        half_lengths: npt.NDArray[np.float64],
    ) -> TrafficFrames:
        """Project vehicles at ``positions`` (shape ``(..., vehicles, 2)``) with ``speeds``
        (shape ``(..., vehicles)``) onto the route lanes."""
        s, lateral, lane_heading = geometry.table.local(positions)
        half = half_lengths[:, None]
        on_lane = (s >= -half) & (s <= geometry.table.lengths + half)
        on_lane &= np.abs(lateral) < _LEAD_LATERAL
        speed = speeds[..., None] * np.cos(headings[:, None] - lane_heading)
        return cls(on_lane, geometry.starts + s, speed)

    @classmethod
    def of_vehicles(
        cls,
        geometry: RouteGeometry,
        vehicles: Sequence[Vehicle],
        positions: npt.NDArray[np.float64] | None = None,
        speeds: npt.NDArray[np.float64] | None = None,
    ) -> TrafficFrames:
        """:meth:`of` for highway-env ``vehicles`` at their headings and lengths, at
        ``positions`` with ``speeds`` (default: where they are now, at their speed)."""
        if positions is None:
            positions = np.array([v.position for v in vehicles], dtype=np.float64).reshape(-1, 2)
        if speeds is None:
            speeds = np.array([v.speed for v in vehicles], dtype=np.float64)
        return cls.of(
            geometry,
            positions,
            np.array([v.heading for v in vehicles], dtype=np.float64),
            speeds,
            np.array([v.LENGTH / 2 for v in vehicles], dtype=np.float64),
        )

    def at(self, tick: int) -> TrafficFrames:
        """The frames of one tick (of frames with a leading ticks axis)."""
        return TrafficFrames(self.on_lane[tick], self.route_s[tick], self.speed[tick])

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


def closing_and_ttc(
    speed: npt.NDArray[np.float64],
    gap: npt.NDArray[np.float64],
    lead_speed: npt.NDArray[np.float64],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """``lead_closing_rate`` and ``ttc`` (see :data:`SIGNAL_UNITS`)."""
    closing = np.where(gap < GAP_CAP, speed - lead_speed, 0.0)
    ttc = np.where(closing > 1e-6, np.maximum(gap, 0.0) / np.maximum(closing, 1e-6), TTC_CAP)
    return closing, np.minimum(ttc, TTC_CAP)


def tick_signals(
    geometry: RouteGeometry,
    lights: TrafficLights | None,
    t: float,
    dt: float,
    ego: EgoTick,
    traffic: TrafficFrames,
    walker_distance: npt.NDArray[np.float64] | None = None,
) -> dict[str, npt.NDArray[np.float64]]:
    """The signals of one tick at time ``t`` (s), one array of shape ``(n,)`` each.

    :param lights: the lights (``None``: none, so nothing is red).
    :param dt: the tick (s), for ``jerk``.
    :param traffic: the other vehicles at this tick.
    :param walker_distance: distance (m) from each ego's outline to each walker, shape
        ``(n, walkers)`` (:func:`~evoplan_gym.envs.driving.pedestrians.clearance`); given, the
        signals gain ``ped_clearance``.
    """
    s = ego.s
    front = s + ego.length / 2
    limit = geometry.limits[ego.lane]
    gap, lead_speed = traffic.lead(s, ego.lane, ego.length)
    closing, ttc = closing_and_ttc(ego.speed, gap, lead_speed)
    stops = geometry.stop_s
    j = np.searchsorted(stops, front, side="left")
    ahead = j < len(stops)
    jc = np.minimum(j, max(len(stops) - 1, 0))
    distance = (
        np.where(ahead, np.minimum(stops[jc] - front, STOP_CAP), STOP_CAP)
        if len(stops)
        else np.full_like(s, STOP_CAP)
    )
    if lights is not None and len(stops):
        offsets = lights.offsets[geometry.stop_k]
        states = lights.timing.colour(t, offsets, geometry.stop_axis)  # per stop line
        state_ahead = np.where(ahead, states[jc], GREEN)
        red_ahead = (state_ahead == RED).astype(np.float64)
        margin = np.where(state_ahead != GREEN, distance, STOP_CAP)
        passed = (ego.front_before[:, None] < stops) & (stops <= front[:, None]) & (states == RED)
        crossed = passed.any(axis=1).astype(np.float64)
    else:
        red_ahead, crossed, margin = np.zeros_like(s), np.zeros_like(s), np.full_like(s, STOP_CAP)
    signals = {
        "speed": ego.speed,
        "accel": ego.accel,
        "jerk": (ego.accel - ego.last_accel) / dt,
        "target_speed": ego.target_speed,
        "lane_speed_limit": limit,
        "speed_over_limit": ego.speed - limit,
        "lead_gap": gap,
        "lead_closing_rate": closing,
        "ttc": ttc,
        "light_red_ahead": red_ahead,
        "dist_to_stop_line": distance,
        "in_intersection": geometry.connector[ego.lane].astype(np.float64),
        "crossed_on_red": crossed,
        "red_stop_margin": margin,
    }
    if walker_distance is not None:
        nearest = walker_distance.min(axis=-1, initial=PED_CAP)
        signals["ped_clearance"] = np.minimum(nearest, PED_CAP)
    return signals


def worst_over_ticks(
    ticks: Sequence[dict[str, npt.NDArray[np.float64]]],
) -> dict[str, npt.NDArray[np.float64]]:
    """Each signal's worst case over a decision's ticks (see :data:`SIGNAL_UNITS`): the max,
    the min, the first tick value of largest magnitude, or the last tick's value."""
    names = list(ticks[0])
    values = np.array([[tick[name] for name in names] for tick in ticks])  # (ticks, names, n)
    highest, lowest, last = values.max(axis=0), values.min(axis=0), values[-1]
    largest = np.take_along_axis(values, np.abs(values).argmax(axis=0)[None], axis=0)[0]
    worst = {}
    for i, name in enumerate(names):
        if name in _MAX:
            worst[name] = highest[i]
        elif name in _MIN:
            worst[name] = lowest[i]
        elif name in _ABS:
            worst[name] = largest[i]
        else:
            worst[name] = last[i]
    return worst
