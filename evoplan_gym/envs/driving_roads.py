"""Road networks of Driving-v0: signalised 4-way intersections with two lanes per direction.

highway-env's ``IntersectionEnv`` hard-codes one intersection with one lane per approach, so this
module builds its own networks from highway-env's :class:`StraightLane` and :class:`CircularLane`:
a ``rows x cols`` grid of intersections (:func:`build_grid`) or a single one
(:func:`build_single`). Every road (graph edge) has two lanes, lane 0 next to the centre line and
lane 1 at the kerb, so a vehicle can cut in from the next lane.

Node names: intersection ``k`` has, on each arm ``d`` (0 east, 1 south, 2 west, 3 north in
highway-env's y-down frame), an entry node ``"k:in{d}"`` at its stop line and an exit node
``"k:out{d}"``. Connectors inside the box go from ``in{d}`` straight on or right; links join one
intersection's exit to its neighbour's entry, and boundary arms start at ``"k:src{d}"`` and end at
``"k:sink{d}"``. Left turns are not built: without protected phases an IDM vehicle turning left
would not yield to oncoming traffic.

:class:`IndexedRoadNetwork` answers highway-env's closest-lane query from a spatial hash of the
lanes, so a vehicle's lane lookup costs about the same on a grid as on one intersection.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass

import numpy as np
from highway_env.road.lane import AbstractLane, CircularLane, LineType, StraightLane
from highway_env.road.road import LaneIndex, RoadNetwork

__all__ = [
    "ARM_SPEED_LIMIT",
    "BOX_HALF_SIZE",
    "LANE_OFFSETS",
    "LANE_WIDTH",
    "TURN_SPEED_LIMIT",
    "IndexedRoadNetwork",
    "Intersection",
    "RoadLayout",
    "build_grid",
    "build_single",
    "turn_to",
]

LANE_WIDTH = 4.0  # m
LANE_OFFSETS = (2.0, 6.0)  # m, lane centres right of the road's centre line (lane 0, lane 1)
BOX_HALF_SIZE = 12.0  # m, from an intersection's centre to its stop lines
ARM_SPEED_LIMIT = 12.0  # m/s (43 km/h) on arms, links and straight connectors
TURN_SPEED_LIMIT = 7.0  # m/s on right-turn connectors
_CELL = 10.0  # m, side of a spatial-hash cell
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


class IndexedRoadNetwork(RoadNetwork):
    """A :class:`RoadNetwork` whose closest-lane lookup scans only the lanes near the position.

    highway-env calls ``get_closest_lane_index`` for every vehicle on every tick and scans every
    lane; here lanes are hashed once into ``_CELL``-metre cells (with a margin wider than a lane),
    so a query looks at the handful of lanes in one cell. Far from every lane it falls back to the
    full scan, so the answer is always highway-env's.
    """

    def __init__(self) -> None:
        super().__init__()
        self._cells: dict[tuple[int, int], list[tuple[LaneIndex, AbstractLane]]] = {}

    def build_index(self) -> None:
        """Hash every lane into the cells it passes within a lane width of (call after adding)."""
        cells: dict[tuple[int, int], list[tuple[LaneIndex, AbstractLane]]] = defaultdict(list)
        reach = LANE_WIDTH + AbstractLane.VEHICLE_LENGTH
        for _from, targets in self.graph.items():
            for _to, lanes in targets.items():
                for _id, lane in enumerate(lanes):
                    keys: set[tuple[int, int]] = set()
                    ds = np.arange(-reach, lane.length + reach + 1.0, 1.0)
                    for s in ds:
                        for lateral in (-reach, 0.0, reach):
                            x, y = lane.position(float(s), lateral)
                            keys.add((math.floor(x / _CELL), math.floor(y / _CELL)))
                    for key in keys:
                        cells[key].append(((_from, _to, _id), lane))
        self._cells = dict(cells)

    def get_closest_lane_index(
        self, position: np.ndarray, heading: float | None = None
    ) -> LaneIndex:
        """highway-env's closest lane (distance plus heading error), from the lanes nearby."""
        key = (math.floor(position[0] / _CELL), math.floor(position[1] / _CELL))
        candidates = self._cells.get(key)
        if not candidates:
            return super().get_closest_lane_index(position, heading)
        best, best_distance = candidates[0][0], math.inf
        for index, lane in candidates:
            distance = lane.distance_with_heading(position, heading)
            if distance < best_distance:
                best, best_distance = index, distance
        return best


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
        # Right turn: an arc about the box corner between this arm and the one on the right.
        corner = center + outward * h + right * h
        for offset in LANE_OFFSETS:
            radius = h - offset
            start_point = center + outward * h + right * offset
            start_phase = math.atan2(*(start_point - corner)[::-1])
            net.add_lane(
                entry,
                f"{node.index}:out{turn_to(arm, 'right')}",
                CircularLane(
                    corner,
                    radius,
                    start_phase,
                    start_phase + math.pi / 2,
                    clockwise=True,
                    width=LANE_WIDTH,
                    line_types=(n, n),
                    speed_limit=TURN_SPEED_LIMIT,
                ),
            )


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
                _add_road(net, f"{node.index}:src{arm}", f"{node.index}:in{arm}", far, edge, ARM_SPEED_LIMIT)
                _add_road(net, f"{node.index}:out{arm}", f"{node.index}:sink{arm}", edge, far, ARM_SPEED_LIMIT)
            else:
                other = np.array(nodes[neighbour].center) - outward * h
                back = (arm + 2) % _ARMS
                _add_road(
                    net, f"{node.index}:out{arm}", f"{neighbour}:in{back}", edge, other, ARM_SPEED_LIMIT
                )
    net.build_index()
    return RoadLayout(net, tuple(nodes), arm_length)


def build_grid(rows: int = 2, cols: int = 2, block: float = 110.0) -> RoadLayout:
    """A grid of signalised intersections (default 2 x 2, 110 m apart, 80 m boundary arms)."""
    return _build(rows, cols, block, arm_length=80.0)


def build_single() -> RoadLayout:
    """One signalised intersection with 100 m arms."""
    return _build(1, 1, 0.0, arm_length=100.0)
