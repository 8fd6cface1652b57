"""Seeded indoor layouts: rooms, corridors, doorways and furniture boxes as static segments.

A :class:`Layout` is pure geometry (numpy arrays, no physics engine), so the CrowdNav env, the
pedestrian model, the navigation grid and future envs (a Factory warehouse) all read the same
world. :func:`generate_layout` builds one from a seed, deterministically: the episode data files
store only each layout's seed and :meth:`Layout.geometry_hash`, and regenerate the geometry.

How a layout is made (all lengths on a 0.1 m lattice, so shared walls match exactly):

1. The world rectangle (12-20 m x 10-16 m) is partitioned into 3-8 rooms, either by
   recursive guillotine splits or as a long corridor (1.6-2.5 m wide) with rooms off both sides.
2. Every pair of rooms sharing a long enough wall is a candidate door; a random spanning tree of
   candidates (corridor doors preferred) gets doorways, so every room is reachable, and a few
   extra candidates get doorways too, making loops.
3. Walls are the room boundaries minus the doorway gaps, merged into as few segments as possible.
4. Furniture boxes (0.4-1.5 m sides) go against a wall (0.1 m gap) or at least 0.9 m from
   walls and other boxes, and never into the 1.2 m deep zone in front of a doorway, so every gap
   is either too narrow for any body or wide enough for the robot: furniture cannot disconnect
   the free space. Boxes stop at a budget of about 40 segments (the env's ray casting cost).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = ["SEGMENT_BUDGET", "WALL_RADIUS", "Layout", "generate_layout"]

WALL_RADIUS: float = 0.05
"""Half-thickness of every static segment (walls and furniture edges), m."""

SEGMENT_BUDGET = 40
"""Furniture is added only while walls plus furniture edges stay within this many segments."""

# Generation works in integer decimetres so that shared walls and door gaps compare exactly.
_DM = 0.1
_MIN_ROOM = 30  # shortest room side
_DOOR_MIN, _DOOR_MAX = 10, 18  # doorway gap
_DOOR_MARGIN = 4  # doorway end to the nearest perpendicular wall
_CORRIDOR_MIN, _CORRIDOR_MAX = 16, 25
_CORRIDOR_PROBABILITY = 0.4
_EXTRA_DOOR_PROBABILITY = 0.25
_BOX_MIN, _BOX_MAX = 4, 15
_BOX_WALL_GAP = 1  # a box "against a wall" leaves a gap no body fits into
_BOX_CLEAR_GAP = 9  # any other gap (to walls or boxes) lets the robot pass
_DOOR_KEEP_OUT_DEPTH, _DOOR_KEEP_OUT_SIDE = 12, 5
_BOX_ATTEMPTS = 20

_Rect = tuple[int, int, int, int]  # xmin, ymin, xmax, ymax in dm


def _readonly(values: object, columns: int) -> np.ndarray:
    array = np.array(values, dtype=np.float64).reshape(-1, columns)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Layout:
    """One indoor world: the rectangle ``[0, width] x [0, height]`` with its static geometry.

    :param layout_id: the name episodes refer to, e.g. ``"train-0007"`` or ``"val-0003"``.
    :param seed: the seed :func:`generate_layout` made it from.
    :param width: world size along x, m.
    :param height: world size along y, m.
    :param walls: ``(W, 4)`` segments ``[x1, y1, x2, y2]``, m, outer walls included, with gaps at
        doorways; each is a capsule of radius :data:`WALL_RADIUS`.
    :param furniture: ``(F, 4)`` axis-aligned boxes ``[xmin, ymin, xmax, ymax]``, m.
    :param rooms: ``(R, 4)`` room rectangles ``[xmin, ymin, xmax, ymax]``, m, corridors included;
        they tile the world.

    Layouts compare and hash by id, seed and geometry, so they can key caches; arrays are
    read-only.
    """

    layout_id: str
    seed: int
    width: float
    height: float
    walls: np.ndarray
    furniture: np.ndarray
    rooms: np.ndarray

    def __post_init__(self) -> None:
        for name in ("walls", "furniture", "rooms"):
            object.__setattr__(self, name, _readonly(getattr(self, name), 4))

    @cached_property
    def segments(self) -> np.ndarray:
        """``(S, 4)`` all static segments: the walls, then the 4 edges of each furniture box."""
        x0, y0, x1, y1 = self.furniture.T
        edges = np.stack(
            [
                np.stack([x0, y0, x1, y0], axis=1),
                np.stack([x1, y0, x1, y1], axis=1),
                np.stack([x1, y1, x0, y1], axis=1),
                np.stack([x0, y1, x0, y0], axis=1),
            ],
            axis=1,
        ).reshape(-1, 4)
        return _readonly(np.concatenate([self.walls, edges]), 4)

    def geometry_hash(self) -> str:
        """SHA-256 of the geometry rounded to mm, so a data file can tell whether this code still
        regenerates the layout its episodes were made on."""
        payload = {
            "size": [round(self.width, 3), round(self.height, 3)],
            **{
                name: (np.round(getattr(self, name), 3) + 0.0).tolist()
                for name in ("walls", "furniture", "rooms")
            },
        }
        text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def __hash__(self) -> int:
        return hash((self.layout_id, self.seed))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Layout):
            return NotImplemented
        return (self.layout_id, self.seed) == (other.layout_id, other.seed) and (
            self.geometry_hash() == other.geometry_hash()
        )

    def __getstate__(self) -> dict[str, object]:
        """Pickle the fields only; cached derived arrays are rebuilt on demand."""
        return {key: value for key, value in self.__dict__.items() if key != "segments"}


def generate_layout(seed: int, layout_id: str) -> Layout:
    """Build the layout of ``seed`` (deterministic: ``np.random.default_rng(seed)`` only).

    :param seed: any non-negative int; the train and val_unseen pools use disjoint ranges.
    :param layout_id: stored on the layout, e.g. ``"train-0007"``.

    >>> layout = generate_layout(7, "train-0007")
    >>> 12.0 <= layout.width <= 20.0 and 10.0 <= layout.height <= 16.0
    True
    >>> layout.geometry_hash() == generate_layout(7, "train-0007").geometry_hash()
    True
    """
    rng = np.random.default_rng(seed)
    width = int(rng.integers(120, 201))
    height = int(rng.integers(100, 161))
    while True:  # a partition whose door graph is disconnected is rare; draw another
        if rng.random() < _CORRIDOR_PROBABILITY:
            rooms, corridor = _corridor_partition(rng, width, height), 0
        else:
            rooms, corridor = _guillotine_partition(rng, width, height), -1
        candidates = _door_candidates(rooms)
        tree = _spanning_tree(rng, len(rooms), candidates, corridor)
        if tree is not None:
            break
    doors = _place_doors(rng, candidates, tree)
    walls = _walls(width, height, rooms, doors)
    budget = max(0, (SEGMENT_BUDGET - len(walls)) // 4)
    furniture = _place_furniture(rng, rooms, doors, corridor, budget)
    return Layout(
        layout_id=layout_id,
        seed=seed,
        width=width * _DM,
        height=height * _DM,
        walls=np.array(walls, dtype=np.float64).reshape(-1, 4) * _DM,
        furniture=np.array(furniture, dtype=np.float64).reshape(-1, 4) * _DM,
        rooms=np.array(rooms, dtype=np.float64).reshape(-1, 4) * _DM,
    )


def _split_lengths(rng: np.random.Generator, total: int, parts: int) -> list[int]:
    """``parts`` lengths >= the minimum room side summing to ``total``."""
    spare = total - parts * _MIN_ROOM
    cuts = np.sort(rng.integers(0, spare + 1, parts - 1))
    return [int(v) + _MIN_ROOM for v in np.diff(np.concatenate([[0], cuts, [spare]]))]


def _guillotine_partition(rng: np.random.Generator, width: int, height: int) -> list[_Rect]:
    """Split the largest-ish room in two until the drawn room count (3-8) is reached."""
    target = int(rng.integers(3, 9))
    rooms: list[_Rect] = [(0, 0, width, height)]
    while len(rooms) < target:
        sides = np.array([[r[2] - r[0], r[3] - r[1]] for r in rooms])
        splittable = np.flatnonzero(sides.max(axis=1) >= 2 * _MIN_ROOM)
        if splittable.size == 0:
            break
        areas = sides[splittable].prod(axis=1).astype(float)
        index = int(rng.choice(splittable, p=areas / areas.sum()))
        x0, y0, x1, y1 = rooms.pop(index)
        along_x = x1 - x0 >= 2 * _MIN_ROOM and (
            y1 - y0 < 2 * _MIN_ROOM or (x1 - x0) / (y1 - y0) > 1.25 or rng.random() < 0.5
        )
        if along_x:
            cut = int(rng.integers(x0 + _MIN_ROOM, x1 - _MIN_ROOM + 1))
            rooms += [(x0, y0, cut, y1), (cut, y0, x1, y1)]
        else:
            cut = int(rng.integers(y0 + _MIN_ROOM, y1 - _MIN_ROOM + 1))
            rooms += [(x0, y0, x1, cut), (x0, cut, x1, y1)]
    return rooms


def _corridor_partition(rng: np.random.Generator, width: int, height: int) -> list[_Rect]:
    """A corridor along x (room 0) with a row of rooms below and above it; deep rooms may be
    split once more, giving rooms reached through other rooms (at most 8 rooms in all)."""
    corridor_width = int(rng.integers(_CORRIDOR_MIN, _CORRIDOR_MAX + 1))
    y0 = int(rng.integers(_MIN_ROOM, height - _MIN_ROOM - corridor_width + 1))
    y1 = y0 + corridor_width
    rooms: list[_Rect] = [(0, y0, width, y1)]
    most = min(4, width // _MIN_ROOM)
    below = int(rng.integers(1, most + 1))
    above = int(rng.integers(1, min(most, 7 - below) + 1))
    for (lo, hi), parts in (((0, y0), below), ((y1, height), above)):
        x = 0
        for length in _split_lengths(rng, width, parts):
            rooms.append((x, lo, x + length, hi))
            x += length
    for index in range(1, len(rooms)):
        x0, lo, x1, hi = rooms[index]
        if len(rooms) < 8 and hi - lo >= 2 * _MIN_ROOM and rng.random() < 0.5:
            cut = int(rng.integers(lo + _MIN_ROOM, hi - _MIN_ROOM + 1))
            rooms[index] = (x0, lo, x1, cut)
            rooms.append((x0, cut, x1, hi))
    return rooms


# A door candidate: rooms i < j share the wall on line ``coord`` of ``axis`` (0: x = coord,
# 1: y = coord) over the interval [lo, hi].
_Shared = tuple[int, int, int, int, int, int]


def _door_candidates(rooms: list[_Rect]) -> list[_Shared]:
    """Every pair of rooms sharing a wall, with the shared interval (any length)."""
    shared: list[_Shared] = []
    for i, a in enumerate(rooms):
        for j in range(i + 1, len(rooms)):
            b = rooms[j]
            for axis in (0, 1):
                other = 1 - axis
                lo = max(a[other], b[other])
                hi = min(a[other + 2], b[other + 2])
                if hi <= lo:
                    continue
                if a[axis + 2] == b[axis]:
                    shared.append((i, j, axis, a[axis + 2], lo, hi))
                elif b[axis + 2] == a[axis]:
                    shared.append((i, j, axis, a[axis], lo, hi))
    return shared


def _door_fits(shared: _Shared) -> bool:
    return shared[5] - shared[4] >= _DOOR_MIN + 2 * _DOOR_MARGIN


def _spanning_tree(
    rng: np.random.Generator, n_rooms: int, shared: list[_Shared], corridor: int
) -> list[int] | None:
    """Indices into ``shared`` of a random spanning tree (Kruskal on random weights, corridor
    doors first), or ``None`` when the rooms cannot all be connected by doors."""
    weights = rng.random(len(shared)) - np.array([corridor in s[:2] for s in shared], dtype=float)
    parent = list(range(n_rooms))

    def root(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    tree = []
    for k in np.argsort(weights, kind="stable"):
        i, j = shared[k][:2]
        if _door_fits(shared[k]) and root(i) != root(j):
            parent[root(i)] = root(j)
            tree.append(int(k))
    return tree if len(tree) == n_rooms - 1 else None


# A doorway: the gap [lo, hi] on line ``coord`` of ``axis``.
_Door = tuple[int, int, int, int]


def _place_doors(rng: np.random.Generator, shared: list[_Shared], tree: list[int]) -> list[_Door]:
    """One doorway per tree edge, plus one on each other long enough wall with some chance."""
    extra = [
        s
        for k, s in enumerate(shared)
        if k not in tree and _door_fits(s) and rng.random() < _EXTRA_DOOR_PROBABILITY
    ]
    doors = []
    for _, _, axis, coord, lo, hi in [shared[k] for k in tree] + extra:
        size = min(int(rng.integers(_DOOR_MIN, _DOOR_MAX + 1)), hi - lo - 2 * _DOOR_MARGIN)
        start = int(rng.integers(lo + _DOOR_MARGIN, hi - _DOOR_MARGIN - size + 1))
        doors.append((axis, coord, start, start + size))
    return doors


def _walls(width: int, height: int, rooms: list[_Rect], doors: list[_Door]) -> list[_Rect]:
    """Outer walls plus every shared room boundary, doorway gaps cut out, collinear pieces
    merged (fewer segments means cheaper ray casting)."""
    lines: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for _, _, axis, coord, lo, hi in _door_candidates(rooms):
        lines.setdefault((axis, coord), []).append((lo, hi))
    gaps: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for axis, coord, lo, hi in doors:
        gaps.setdefault((axis, coord), []).append((lo, hi))
    walls: list[_Rect] = [
        (0, 0, width, 0),
        (width, 0, width, height),
        (width, height, 0, height),
        (0, height, 0, 0),
    ]
    for (axis, coord), intervals in sorted(lines.items()):
        for lo, hi in _subtract(_merge(intervals), sorted(gaps.get((axis, coord), []))):
            walls.append((coord, lo, coord, hi) if axis == 0 else (lo, coord, hi, coord))
    return walls


def _merge(intervals: list[tuple[int, int]]) -> list[tuple[int, int]]:
    merged: list[tuple[int, int]] = []
    for lo, hi in sorted(intervals):
        if merged and lo <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(hi, merged[-1][1]))
        else:
            merged.append((lo, hi))
    return merged


def _subtract(
    intervals: list[tuple[int, int]], gaps: list[tuple[int, int]]
) -> list[tuple[int, int]]:
    pieces = []
    for lo, hi in intervals:
        for gap_lo, gap_hi in gaps:
            if gap_lo < hi and gap_hi > lo:
                if gap_lo > lo:
                    pieces.append((lo, gap_lo))
                lo = max(lo, gap_hi)
        if hi > lo:
            pieces.append((lo, hi))
    return pieces


def _boxes_apart(a: _Rect, b: _Rect, gap: int) -> bool:
    """Whether boxes ``a`` and ``b`` are at least ``gap`` apart along x or along y."""
    return a[0] >= b[2] + gap or b[0] >= a[2] + gap or a[1] >= b[3] + gap or b[1] >= a[3] + gap


def _door_keep_out(door: _Door) -> _Rect:
    axis, coord, lo, hi = door
    lo, hi = lo - _DOOR_KEEP_OUT_SIDE, hi + _DOOR_KEEP_OUT_SIDE
    near, far = coord - _DOOR_KEEP_OUT_DEPTH, coord + _DOOR_KEEP_OUT_DEPTH
    return (near, lo, far, hi) if axis == 0 else (lo, near, hi, far)


def _place_furniture(
    rng: np.random.Generator, rooms: list[_Rect], doors: list[_Door], corridor: int, budget: int
) -> list[_Rect]:
    """Up to ``budget`` boxes, 0-2 per room (none in the corridor), by rejection sampling."""
    keep_out = [_door_keep_out(d) for d in doors]
    boxes: list[_Rect] = []
    for room_index in rng.permutation(len(rooms)):
        if room_index == corridor:
            continue
        x0, y0, x1, y1 = rooms[room_index]
        for _ in range(int(rng.integers(0, 3))):
            for _ in range(_BOX_ATTEMPTS):
                if len(boxes) >= budget:
                    return boxes
                w, h = (int(v) for v in rng.integers(_BOX_MIN, _BOX_MAX + 1, 2))
                lo_x, lo_y = x0 + _BOX_CLEAR_GAP, y0 + _BOX_CLEAR_GAP
                hi_x, hi_y = x1 - _BOX_CLEAR_GAP - w, y1 - _BOX_CLEAR_GAP - h
                if hi_x < lo_x or hi_y < lo_y:
                    break
                bx, by = int(rng.integers(lo_x, hi_x + 1)), int(rng.integers(lo_y, hi_y + 1))
                side = int(rng.integers(0, 5))  # 0-3: against that wall; 4: free-standing
                if side == 0:
                    bx = x0 + _BOX_WALL_GAP
                elif side == 1:
                    by = y0 + _BOX_WALL_GAP
                elif side == 2:
                    bx = x1 - _BOX_WALL_GAP - w
                elif side == 3:
                    by = y1 - _BOX_WALL_GAP - h
                box = (bx, by, bx + w, by + h)
                if all(_boxes_apart(box, k, 0) for k in keep_out) and all(
                    _boxes_apart(box, b, _BOX_CLEAR_GAP) for b in boxes
                ):
                    boxes.append(box)
                    break
    return boxes
