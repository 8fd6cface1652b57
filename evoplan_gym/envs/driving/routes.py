"""The fixed routes of Driving-v0: 40 train and 40 eval per layout, each with a scenario event.

Like Bench2Drive's routes, each one is a fixed path through at least one signalised intersection
with one scripted event, cycled over the route ids:

- ``lead_brake``: a lead vehicle in the ego's lane brakes hard to a stop, then drives on;
- ``cut_in``: a vehicle in the next lane changes into the ego's lane just ahead of it;
- ``red_on_arrival``: the first light is timed to be red when the ego arrives at cruise speed;
- ``cross_traffic``: as ``red_on_arrival``, with a platoon crossing on green for the other axis,
  so running the red meets it.

Every even route also has a pedestrian crossing on its first road
(:mod:`.pedestrians`), live only with the env's ``pedestrians`` config on.

Routes are generated once from fixed seeds (train and eval differ), so they are data: the env
reads them, and ``reset(options={"route_id": i})`` picks one.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Literal

import numpy as np
import numpy.typing as npt

from evoplan_gym.envs.driving.lights import LightTiming
from evoplan_gym.envs.driving.pedestrians import HALF_SPAN, Crossing
from evoplan_gym.envs.driving.roads import (
    KERB_LANE,
    LANE_OFFSETS,
    LaneTable,
    RoadLayout,
    build_grid,
    build_single,
    exits,
    lane_route,
    turn_to,
)

__all__ = [
    "CRUISE_SPEED",
    "EVENT_KINDS",
    "NUM_ROUTES",
    "Route",
    "RouteGeometry",
    "ScenarioEvent",
    "build_layout",
    "route_set",
    "with_red_on_arrival",
]

NUM_ROUTES = 40
CRUISE_SPEED = 9.0  # m/s, the speed light timings assume for arrival
EventKind = Literal["lead_brake", "cut_in", "red_on_arrival", "cross_traffic"]
EVENT_KINDS: tuple[EventKind, ...] = ("lead_brake", "cut_in", "red_on_arrival", "cross_traffic")
_SPLIT_SEEDS = {"train": 1_000, "eval": 2_000}
_MAX_INTERSECTIONS = 3
_ZEBRA_BEFORE_STOP = 20.0  # m, from a crossing's centre to the first stop line


@dataclass(frozen=True)
class ScenarioEvent:
    """One scripted event: what happens, and at which distance along the route (m) it fires."""

    kind: EventKind
    trigger_m: float


@dataclass(frozen=True)
class Route:
    """A fixed route: its node path, the ego's lane and start, light offsets and event."""

    route_id: int
    split: str
    nodes: tuple[str, ...]  # src, in, out, (in, out, ...), sink
    lane: int  # the ego's lane on its first road (0 centre, 1 kerb); kept, but right turns
    # are made from and lead into the kerb lane
    start_m: float  # m, the ego's start along the first road
    light_offsets: tuple[float, ...]  # s, one per intersection of the layout
    event: ScenarioEvent
    crossing: Crossing | None = None  # a zebra on the first road (used with ``pedestrians``)

    @property
    def roads(self) -> tuple[tuple[str, str], ...]:
        """The (from, to) roads driven, in order."""
        return tuple(zip(self.nodes[:-1], self.nodes[1:], strict=True))

    @property
    def intersections(self) -> tuple[tuple[int, int], ...]:
        """(intersection, entry arm) of each signalised stop line crossed, in order."""
        return tuple(
            (int(node.split(":")[0]), int(node.split(":")[1][2:]))
            for node in self.nodes
            if ":in" in node
        )


class RouteGeometry:
    """The route as a 1-D road: lane lengths, limits, stop lines and intersections by distance.

    Route distance ``s`` (m) is 0 at the ego's start; the env's progress, its signals and the
    predictor's ego all live on this axis.
    """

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


@lru_cache(maxsize=4)
def build_layout(layout: str) -> RoadLayout:
    """The road layout ``"grid"`` or ``"single"`` (cached: roads are immutable once built)."""
    if layout == "grid":
        return build_grid()
    if layout == "single":
        return build_single()
    raise ValueError(f"layout must be 'grid' or 'single', got {layout!r}")


def _path(layout: RoadLayout, lane: int, rng: np.random.Generator) -> tuple[str, ...]:
    """A node path from a boundary entry to a sink, through 1 to 3 intersections, taking the
    turns ``lane`` allows (:func:`~.roads.exits`)."""
    entries = [
        (node.index, arm)
        for node in layout.intersections
        for arm, neighbour in enumerate(node.neighbours)
        if neighbour is None
    ]
    while True:
        k, arm = entries[int(rng.integers(len(entries)))]
        nodes, current = [f"{k}:src{arm}"], lane
        for _ in range(_MAX_INTERSECTIONS):
            turns = exits(current)
            turn = turns[int(rng.integers(len(turns)))]
            exit_arm = turn_to(arm, turn)
            current = KERB_LANE if turn == "right" else current
            nodes += [f"{k}:in{arm}", f"{k}:out{exit_arm}"]
            neighbour = layout.intersections[k].neighbours[exit_arm]
            if neighbour is None:
                return (*nodes, f"{k}:sink{exit_arm}")
            k, arm = neighbour, (exit_arm + 2) % 4


def with_red_on_arrival(
    route: Route, layout: RoadLayout, timing: LightTiming, stop: int, arrival_s: float
) -> Route:
    """``route`` with the light at its ``stop``-th stop line mid-red at time ``arrival_s``."""
    k, arm = route.intersections[stop]
    offsets = list(route.light_offsets)
    offsets[k] = timing.offset_for_red(arrival_s, arm % 2)
    return replace(route, light_offsets=tuple(offsets))


def _first_stop_distance(route: Route, layout: RoadLayout) -> float:
    """Route distance (m) from the ego's start to its first stop line."""
    first = layout.network.get_lane((*route.roads[0], route.lane))
    return float(first.length - route.start_m)


def _crossing(route: Route, layout: RoadLayout) -> Crossing:
    """A zebra on the route's first road, its first walker timed to reach the ego's lane as the
    ego arrives at cruise speed."""
    distance = _first_stop_distance(route, layout) - _ZEBRA_BEFORE_STOP
    walk_in = (HALF_SPAN + LANE_OFFSETS[route.lane]) / Crossing.speed  # far kerb to ego's lane
    s = route.start_m + distance
    return Crossing(route.roads[0], s, distance / CRUISE_SPEED - walk_in)


@lru_cache(maxsize=8)
def route_set(layout_name: str, split: str, timing: LightTiming) -> tuple[Route, ...]:
    """The 40 fixed routes of a layout and split (``"train"`` or ``"eval"``)."""
    if split not in _SPLIT_SEEDS:
        raise ValueError(f"split must be 'train' or 'eval', got {split!r}")
    layout = build_layout(layout_name)
    rng = np.random.default_rng(_SPLIT_SEEDS[split] + (0 if layout_name == "grid" else 500))
    routes = []
    for route_id in range(NUM_ROUTES):
        kind = EVENT_KINDS[route_id % len(EVENT_KINDS)]
        lane = int(rng.integers(2))
        nodes = _path(layout, lane, rng)
        start = float(rng.uniform(5.0, 25.0))
        cycle = timing.cycle_s
        offsets = tuple(float(x) for x in rng.uniform(0.0, cycle, len(layout.intersections)))
        event = ScenarioEvent(kind, float(rng.uniform(15.0, 35.0)))
        route = Route(route_id, split, nodes, lane, start, offsets, event)
        if kind in ("red_on_arrival", "cross_traffic"):
            eta = _first_stop_distance(route, layout) / CRUISE_SPEED
            route = with_red_on_arrival(route, layout, timing, 0, eta)
        if route_id % 2 == 0:
            route = replace(route, crossing=_crossing(route, layout))
        routes.append(route)
    return tuple(routes)
