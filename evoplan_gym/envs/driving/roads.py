"""Road networks of Driving-v0: signalised 4-way intersections with two lanes per direction.

highway-env's ``IntersectionEnv`` hard-codes one intersection with one lane per approach, so this
module builds its own networks from highway-env's :class:`StraightLane` and :class:`CircularLane`:
a ``rows x cols`` grid of intersections (:func:`build_grid`) or a single one
(:func:`build_single`). Every road (graph edge) has two lanes, lane 0 next to the centre line and
lane 1 at the kerb, so a vehicle can cut in from the next lane.

Node names: intersection ``k`` has, on each arm ``d`` (0 east, 1 south, 2 west, 3 north in
highway-env's y-down frame), an entry node ``"k:in{d}"`` at its stop line and an exit node
``"k:out{d}"``. Connectors inside the box go from ``in{d}`` straight on (two lanes) or right (one
lane, from the kerb lane, so that no turn crosses a straight path); links join one
intersection's exit to its neighbour's entry, and boundary arms start at ``"k:src{d}"`` and end at
``"k:sink{d}"``. Left turns are not built: without protected phases an IDM vehicle turning left
would not yield to oncoming traffic.

:class:`IndexedRoadNetwork` answers highway-env's closest-lane query from a spatial hash of the
lanes, so a vehicle's lane lookup costs about the same on a grid as on one intersection.
"""

from __future__ import annotations

import itertools
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from highway_env.road.lane import AbstractLane, CircularLane, LineType, StraightLane
from highway_env.road.road import LaneIndex, Road, RoadNetwork
from highway_env.vehicle.objects import RoadObject

__all__ = [
    "ARM_SPEED_LIMIT",
    "BOX_HALF_SIZE",
    "KERB_LANE",
    "LANE_OFFSETS",
    "LANE_WIDTH",
    "TURN_SPEED_LIMIT",
    "IndexedRoadNetwork",
    "Intersection",
    "LaneTable",
    "NearbyRoad",
    "RoadLayout",
    "build_grid",
    "build_single",
    "exits",
    "lane_route",
    "turn_to",
]

LANE_WIDTH = 4.0  # m
LANE_OFFSETS = (2.0, 6.0)  # m, lane centres right of the road's centre line (lane 0, lane 1)
KERB_LANE = 1  # the lane right turns are made from
BOX_HALF_SIZE = 12.0  # m, from an intersection's centre to its stop lines
ARM_SPEED_LIMIT = 12.0  # m/s (43 km/h) on arms, links and straight connectors
TURN_SPEED_LIMIT = 7.0  # m/s on right-turn connectors
_CELL = 10.0  # m, side of a spatial-hash cell
NEIGHBOUR_RANGE = 90.0  # m, beyond which IDM's interaction term is below 0.3 m/s² at 12 m/s
_ARMS = 4


def _unit(arm: int) -> np.ndarray:
    """Outward unit vector of arm ``arm`` (0 east, 1 south, 2 west, 3 north; y points down)."""
    angle = arm * math.pi / 2
    return np.array([round(math.cos(angle)), round(math.sin(angle))], dtype=np.float64)


def _rot90(v: np.ndarray) -> np.ndarray:
    """``v`` turned by +90°, i.e. highway-env's lateral direction (the driver's right)."""
    return np.array([-v[1], v[0]])


def turn_to(arm: int, turn: str) -> int:
    """The exit arm reached from entry arm ``arm`` by ``turn`` (``"straight"`` or ``"right"``)."""
    if turn == "straight":
        return (arm + 2) % _ARMS
    if turn == "right":
        return (arm + 3) % _ARMS
    raise ValueError(f"turn must be 'straight' or 'right', got {turn!r}")


@dataclass(frozen=True)
class Intersection:
    """One signalised intersection: its index, centre (m) and which arms have a neighbour."""

    index: int
    center: tuple[float, float]
    neighbours: tuple[int | None, int | None, int | None, int | None]  # per arm, or None


@dataclass(frozen=True)
class RoadLayout:
    """A built network and the intersections it holds."""

    network: IndexedRoadNetwork
    intersections: tuple[Intersection, ...]
    arm_length: float  # m, length of a boundary arm

    def stop_line(self, node: str) -> tuple[int, int]:
        """(intersection, arm) of an entry node ``"k:in{d}"``."""
        k, arm = node.split(":")
        return int(k), int(arm[2:])


class LaneTable:
    """Straight and circular lanes as arrays, so lane-frame queries run for many points at once.

    highway-env's ``local_coordinates`` and ``position`` work on one lane and one point; the lane
    index and the predictor ask about many of both per tick.
    """

    def __init__(self, lanes: Sequence[AbstractLane]) -> None:
        rows: list[tuple[float, ...]] = []  # kind, x0, y0, a, b, length, c (see local)
        for lane in lanes:
            if isinstance(lane, StraightLane):
                x0, y0 = lane.start
                dx, dy = lane.direction
                rows.append((0.0, x0, y0, dx, dy, lane.length, lane.heading))
            elif isinstance(lane, CircularLane):
                x0, y0 = lane.center
                row = (1.0, x0, y0, lane.radius, lane.start_phase, lane.length, lane.direction)
                rows.append(tuple(float(x) for x in row))
            else:
                raise TypeError(f"unsupported lane type {type(lane).__name__}")
        self._table = np.array(rows, dtype=np.float64).reshape(-1, 7)
        self.lengths = self._table[:, 5]

    def local(
        self, points: npt.ArrayLike, rows: npt.NDArray[np.int64] | None = None
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Longitudinal and lateral coordinates of ``points`` (shape ``(..., 2)``) on every lane
        (or lanes ``rows``), and the lane heading there: three arrays of shape ``(..., lanes)``,
        as highway-env's ``local_coordinates`` and ``heading_at``."""
        t = self._table if rows is None else self._table[rows]
        p = np.asarray(points, dtype=np.float64)
        x, y = p[..., 0, None] - t[:, 1], p[..., 1, None] - t[:, 2]
        straight = t[:, 0] == 0.0
        # Straight: (a, b) is the direction, c the heading.
        s_straight = x * t[:, 3] + y * t[:, 4]
        r_straight = -x * t[:, 4] + y * t[:, 3]
        # Circular: a is the radius, b the start phase, c the direction (+1 clockwise).
        phi = t[:, 4] + _wrap(np.arctan2(y, x) - t[:, 4])
        s_arc = t[:, 6] * (phi - t[:, 4]) * t[:, 3]
        r_arc = t[:, 6] * (t[:, 3] - np.hypot(x, y))
        heading = np.where(straight, t[:, 6], phi + np.pi / 2 * t[:, 6])
        return np.where(straight, s_straight, s_arc), np.where(straight, r_straight, r_arc), heading

    def position(
        self, rows: npt.NDArray[np.int64], s: npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Centre-line point (shape ``(..., 2)``) and heading at ``s`` on lane ``rows[...]``."""
        t = self._table[rows]
        straight = t[..., 0] == 0.0
        phi = t[..., 4] + t[..., 6] * s / np.where(straight, 1.0, t[..., 3])
        x = np.where(straight, t[..., 1] + s * t[..., 3], t[..., 1] + t[..., 3] * np.cos(phi))
        y = np.where(straight, t[..., 2] + s * t[..., 4], t[..., 2] + t[..., 3] * np.sin(phi))
        heading = np.where(straight, t[..., 6], phi + np.pi / 2 * t[..., 6])
        return np.stack([x, y], axis=-1), heading


class IndexedRoadNetwork(RoadNetwork):
    """A :class:`RoadNetwork` whose closest-lane lookup scans only the lanes near the position.

    highway-env calls ``get_closest_lane_index`` for every vehicle on every tick and scans every
    lane in Python. Here lanes are hashed once into ``_CELL``-metre cells (with a margin wider
    than a lane), and a query evaluates highway-env's distance (lateral offset, distance past
    either end, heading error) for the few lanes of its cell in one vectorised pass. Far from
    every lane it falls back to highway-env's full scan.
    """

    def __init__(self) -> None:
        super().__init__()
        self._cells: dict[tuple[int, int], npt.NDArray[np.int64]] = {}

    def build_index(self) -> None:
        """Tabulate every lane's geometry and hash it into cells (call after adding lanes)."""
        self._indexes: list[LaneIndex] = []
        cells: dict[tuple[int, int], list[int]] = defaultdict(list)
        reach = LANE_WIDTH + AbstractLane.VEHICLE_LENGTH
        lanes = []
        for _from, targets in self.graph.items():
            for _to, road_lanes in targets.items():
                for _id, lane in enumerate(road_lanes):
                    row = len(self._indexes)
                    self._indexes.append((_from, _to, _id))
                    lanes.append(lane)
                    keys: set[tuple[int, int]] = set()
                    for s in np.arange(-reach, lane.length + reach + 1.0, 1.0):
                        for lateral in (-reach, 0.0, reach):
                            x, y = lane.position(float(s), lateral)
                            keys.add((math.floor(x / _CELL), math.floor(y / _CELL)))
                    for key in keys:
                        cells[key].append(row)
        self._table = LaneTable(lanes)
        self._cells = {key: np.array(sorted(v), dtype=np.int64) for key, v in cells.items()}

    def _distances(
        self, rows: npt.NDArray[np.int64], position: np.ndarray, heading: float
    ) -> npt.NDArray[np.float64]:
        """highway-env's ``distance_with_heading`` of lanes ``rows``, vectorised."""
        s, r, lane_heading = self._table.local(position, rows)
        length = self._table.lengths[rows]
        distance = np.abs(r) + np.maximum(s - length, 0.0) + np.maximum(-s, 0.0)
        return distance + np.abs(_wrap(heading - lane_heading))

    def get_closest_lane_index(
        self, position: np.ndarray, heading: float | None = None
    ) -> LaneIndex:
        """highway-env's closest lane (distance plus heading error), from the lanes nearby."""
        key = (math.floor(position[0] / _CELL), math.floor(position[1] / _CELL))
        rows = self._cells.get(key)
        if rows is None or heading is None:
            return super().get_closest_lane_index(position, heading)
        return self._indexes[int(rows[np.argmin(self._distances(rows, position, heading))])]


def _wrap(angle: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Angles wrapped to [-pi, pi), as highway-env's ``wrap_to_pi``."""
    return np.mod(angle + np.pi, 2 * np.pi) - np.pi


class NearbyRoad(Road):
    """A highway-env :class:`Road` whose neighbour search only looks at what can matter.

    highway-env's ``neighbour_vehicles`` projects every vehicle and obstacle onto the lane for
    every vehicle, several times per tick. Positions are fixed while vehicles decide, so
    :meth:`act` records them once, and each search is handed the vehicles within
    :data:`NEIGHBOUR_RANGE` of the asking vehicle plus the virtual obstacles of the lane's own
    road (:attr:`stop_obstacles`, :attr:`yield_obstacles`; kept out of :attr:`objects` so
    collision checks and rendering never see them); the search itself is highway-env's.
    """

    vehicles: list[RoadObject]
    objects: list[RoadObject]
    _snapshot: tuple[list[RoadObject], npt.NDArray[np.float64]] | None = None
    #: Virtual obstacles per road ``(from, to)``, seen only by the neighbour search: red and
    #: yellow stop lines (the lights') and pedestrian crossings being walked (the crosswalks').
    stop_obstacles: dict[tuple[str, str], list[RoadObject]]
    yield_obstacles: dict[tuple[str, str], list[RoadObject]]

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.stop_obstacles = {}
        self.yield_obstacles = {}

    def act(self) -> None:
        """Record every object's position, then let every vehicle decide."""
        everything: list[RoadObject] = [*self.vehicles, *self.objects]
        positions = np.array([o.position for o in everything], dtype=np.float64).reshape(-1, 2)
        self._snapshot = (everything, positions)
        try:
            super().act()
        finally:
            self._snapshot = None

    def neighbour_vehicles(
        self, vehicle: RoadObject, lane_index: LaneIndex | None = None
    ) -> tuple[RoadObject | None, RoadObject | None]:
        """highway-env's preceding and following vehicle, among the objects within range."""
        lane_index = lane_index or vehicle.lane_index
        if self._snapshot is None or vehicle is None or not lane_index:
            return super().neighbour_vehicles(vehicle, lane_index)
        everything, positions = self._snapshot
        d2 = np.sum((positions - vehicle.position) ** 2, axis=1)
        near = [everything[i] for i in np.flatnonzero(d2 < NEIGHBOUR_RANGE**2)]
        near += self.stop_obstacles.get(lane_index[:2], [])
        near += self.yield_obstacles.get(lane_index[:2], [])
        vehicles, objects = self.vehicles, self.objects
        self.vehicles, self.objects = near, []
        try:
            return super().neighbour_vehicles(vehicle, lane_index)
        finally:
            self.vehicles, self.objects = vehicles, objects


def _add_road(
    net: RoadNetwork, _from: str, _to: str, start: np.ndarray, end: np.ndarray, limit: float
) -> None:
    """A straight two-lane road from ``start`` to ``end`` (centre line points)."""
    direction = (end - start) / np.linalg.norm(end - start)
    right = _rot90(direction)
    s, c, n = LineType.STRIPED, LineType.CONTINUOUS_LINE, LineType.NONE
    for lane_id, offset in enumerate(LANE_OFFSETS):
        lines = (c, s) if lane_id == 0 else (n, c)
        net.add_lane(
            _from,
            _to,
            StraightLane(
                start + right * offset,
                end + right * offset,
                width=LANE_WIDTH,
                line_types=lines,
                speed_limit=limit,
            ),
        )


def _add_connectors(net: RoadNetwork, node: Intersection) -> None:
    """Straight and right-turn connectors of one intersection, two lanes each."""
    center = np.array(node.center)
    h = BOX_HALF_SIZE
    n = LineType.NONE
    for arm in range(_ARMS):
        outward = _unit(arm)
        inward = -outward
        right = _rot90(inward)
        entry = f"{node.index}:in{arm}"
        _add_road(
            net,
            entry,
            f"{node.index}:out{turn_to(arm, 'straight')}",
            center + outward * h,
            center - outward * h,
            ARM_SPEED_LIMIT,
        )
        # Right turn, from the kerb lane only (a right turn from lane 0 would cross lane 1): an
        # arc about the box corner between this arm and the one on the right.
        corner = center + outward * h + right * h
        offset = LANE_OFFSETS[-1]
        start_phase = math.atan2(*(center + outward * h + right * offset - corner)[::-1])
        net.add_lane(
            entry,
            f"{node.index}:out{turn_to(arm, 'right')}",
            CircularLane(
                corner,
                h - offset,
                start_phase,
                start_phase + math.pi / 2,
                clockwise=True,
                width=LANE_WIDTH,
                line_types=(n, n),
                speed_limit=TURN_SPEED_LIMIT,
            ),
        )


def lane_route(network: RoadNetwork, nodes: Sequence[str], lane: int) -> list[LaneIndex]:
    """The lanes driven along a node path starting in ``lane``, keeping it where the road has
    two lanes; a right turn (one lane, from the kerb) leaves the vehicle in the kerb lane."""
    lanes: list[LaneIndex] = []
    for _from, _to in itertools.pairwise(nodes):
        if len(network.graph[_from][_to]) == 1:
            lanes.append((_from, _to, 0))
            lane = KERB_LANE
        else:
            lanes.append((_from, _to, lane))
    return lanes


def exits(lane: int) -> tuple[str, ...]:
    """The turns allowed at an intersection from ``lane``: straight, and right from the kerb."""
    if lane == KERB_LANE:
        return ("straight", "right")
    return ("straight",)


def _build(rows: int, cols: int, block: float, arm_length: float) -> RoadLayout:
    """A ``rows x cols`` grid, ``block`` m between centres, boundary arms ``arm_length`` long."""
    net = IndexedRoadNetwork()
    nodes: list[Intersection] = []
    for r in range(rows):
        for c in range(cols):
            k = r * cols + c
            east = k + 1 if c + 1 < cols else None
            south = k + cols if r + 1 < rows else None
            west = k - 1 if c > 0 else None
            north = k - cols if r > 0 else None
            nodes.append(Intersection(k, (c * block, r * block), (east, south, west, north)))
    h = BOX_HALF_SIZE
    for node in nodes:
        _add_connectors(net, node)
        center = np.array(node.center)
        for arm, neighbour in enumerate(node.neighbours):
            outward = _unit(arm)
            edge = center + outward * h
            if neighbour is None:
                far = center + outward * (h + arm_length)
                _add_road(
                    net,
                    f"{node.index}:src{arm}",
                    f"{node.index}:in{arm}",
                    far,
                    edge,
                    ARM_SPEED_LIMIT,
                )
                _add_road(
                    net,
                    f"{node.index}:out{arm}",
                    f"{node.index}:sink{arm}",
                    edge,
                    far,
                    ARM_SPEED_LIMIT,
                )
            else:
                other = np.array(nodes[neighbour].center) - outward * h
                back = (arm + 2) % _ARMS
                _add_road(
                    net,
                    f"{node.index}:out{arm}",
                    f"{neighbour}:in{back}",
                    edge,
                    other,
                    ARM_SPEED_LIMIT,
                )
    net.build_index()
    return RoadLayout(net, tuple(nodes), arm_length)


def build_grid(rows: int = 2, cols: int = 2, block: float = 110.0) -> RoadLayout:
    """A grid of signalised intersections (default 2 x 2, 110 m apart, 80 m boundary arms)."""
    return _build(rows, cols, block, arm_length=80.0)


def build_single() -> RoadLayout:
    """One signalised intersection with 100 m arms."""
    return _build(1, 1, 0.0, arm_length=100.0)
