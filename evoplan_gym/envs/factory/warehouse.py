"""The Factory-v0 warehouse: shelf rows, aisles, pick and drop stations, a dock, and its roadmap.

One fixed floor, 40.8 m x 36 m, sized so that 50 workers give the paper's densest setting
(0.043 people per m² of walkable floor, the paper's 0.041): nine shelf rows (1.2 m x 28 m
furniture boxes) leave ten 3 m aisles running north-south between a 4 m cross aisle along the
south wall and one along the north wall. The roadmap the PDDL planner moves on has a waypoint at
each end of each aisle (``s0``-``s9`` south, ``n0``-``n9`` north); its edges are the aisles and
the stretches of cross aisle between neighbouring waypoints. ``s0`` is the dock. A pick station
sits against the north wall at the head of each aisle (``pick0``-``pick9``, reached from
``n0``-``n9``), two drop stations against the south wall (``drop6``, ``drop8``, reached from
``s6`` and ``s8``).

Workers are :class:`~evoplan_gym.envs.crowdnav.episodes.HumanScript` rows, so CrowdNav's
social-force crowd moves them: walkers pacing an aisle or a cross aisle, pickers standing at a
shelf face, and (in scripted scenarios) people parked anywhere.

A mission (:data:`MISSIONS`) says which box waits at which pick station; its PDDL problem
(:func:`mission_problem`, shipped as ``data/m1.pddl`` … ``data/m5.pddl`` beside
``data/factory_domain.pddl``) holds the roadmap and stations, and asks for every box delivered
to a drop station and the robot back at the dock.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path

import numpy as np

from evoplan_gym.envs.crowdnav.episodes import NAV_CLEARANCE, NAV_RESOLUTION, HumanScript
from evoplan_gym.envs.crowdnav.layout import Layout
from evoplan_gym.envs.crowdnav.navgrid import NavGrid

__all__ = [
    "AISLE_X",
    "DOCK",
    "HEIGHT",
    "MISSIONS",
    "ROBOT",
    "STATIONS",
    "WAYPOINTS",
    "WIDTH",
    "Mission",
    "Station",
    "domain_path",
    "edges",
    "floor_area",
    "generate_workers",
    "mission_path",
    "mission_problem",
    "navgrid",
    "resolve_mission",
    "warehouse_layout",
]

_AISLES, _AISLE_WIDTH, _SHELF_WIDTH, _CROSS_AISLE = 10, 3.0, 1.2, 4.0
WIDTH = _AISLES * _AISLE_WIDTH + (_AISLES - 1) * _SHELF_WIDTH
HEIGHT = 36.0
#: Each shelf row's x extent, m.
SHELF_X = tuple(
    (
        _AISLE_WIDTH + k * (_AISLE_WIDTH + _SHELF_WIDTH),
        _AISLE_WIDTH + k * (_AISLE_WIDTH + _SHELF_WIDTH) + _SHELF_WIDTH,
    )
    for k in range(_AISLES - 1)
)
SHELF_Y = (_CROSS_AISLE, HEIGHT - _CROSS_AISLE)
#: Centre line of each aisle (between the walls and shelf rows), m.
AISLE_X = tuple(_AISLE_WIDTH / 2 + k * (_AISLE_WIDTH + _SHELF_WIDTH) for k in range(_AISLES))
SOUTH_Y, NORTH_Y = _CROSS_AISLE / 2, HEIGHT - _CROSS_AISLE / 2
ROBOT = "robot1"
DOCK = "s0"

#: Roadmap waypoint name -> (x, y), m.
WAYPOINTS: dict[str, tuple[float, float]] = {
    **{f"s{i}": (x, SOUTH_Y) for i, x in enumerate(AISLE_X)},
    **{f"n{i}": (x, NORTH_Y) for i, x in enumerate(AISLE_X)},
}


@dataclass(frozen=True)
class Station:
    """A place where a box is picked or dropped: a spot against a wall, reached from a waypoint.

    :param name: the PDDL object name.
    :param waypoint: the roadmap waypoint it is reached from.
    :param spot: where the robot stops to pick or drop, m.
    :param drop: whether boxes may be delivered here (else it is a pick station).
    """

    name: str
    waypoint: str
    spot: tuple[float, float]
    drop: bool


STATIONS: dict[str, Station] = {
    **{
        f"pick{i}": Station(f"pick{i}", f"n{i}", (x, HEIGHT - 0.8), drop=False)
        for i, x in enumerate(AISLE_X)
    },
    **{f"drop{i}": Station(f"drop{i}", f"s{i}", (AISLE_X[i], 0.8), drop=True) for i in (6, 8)},
}


@dataclass(frozen=True)
class Mission:
    """Boxes to fetch: box name -> the pick station it waits at; deliver each, return to dock."""

    name: str
    boxes: dict[str, str]
    description: str


MISSIONS: dict[str, Mission] = {
    "M1": Mission("M1", {"box1": "pick2"}, "one box from a near aisle's head"),
    "M2": Mission("M2", {"box1": "pick5"}, "one box from the middle of the floor"),
    "M3": Mission("M3", {"box1": "pick9"}, "one box from the far aisle"),
    "M4": Mission("M4", {"box1": "pick0", "box2": "pick4"}, "two boxes, two trips"),
    "M5": Mission("M5", {"box1": "pick7", "box2": "pick3"}, "two boxes, far then near"),
}


def edges() -> list[tuple[str, str]]:
    """The roadmap's undirected edges: each aisle, and the cross-aisle stretches between them."""
    out = [(f"s{i}", f"n{i}") for i in range(len(AISLE_X))]
    for row in ("s", "n"):
        out += [(f"{row}{i}", f"{row}{i + 1}") for i in range(len(AISLE_X) - 1)]
    return out


@cache
def warehouse_layout() -> Layout:
    """The warehouse as a CrowdNav :class:`~evoplan_gym.envs.crowdnav.layout.Layout`."""
    walls = [
        (0.0, 0.0, WIDTH, 0.0),
        (WIDTH, 0.0, WIDTH, HEIGHT),
        (WIDTH, HEIGHT, 0.0, HEIGHT),
        (0.0, HEIGHT, 0.0, 0.0),
    ]
    shelves = [(x0, SHELF_Y[0], x1, SHELF_Y[1]) for x0, x1 in SHELF_X]
    return Layout(
        layout_id="factory-warehouse",
        seed=0,
        width=WIDTH,
        height=HEIGHT,
        walls=np.array(walls),
        furniture=np.array(shelves),
        rooms=np.array([(0.0, 0.0, WIDTH, HEIGHT)]),
    )


@cache
def navgrid() -> NavGrid:
    """The robot's navigation grid of the warehouse (CrowdNav's clearance and resolution)."""
    return NavGrid.from_layout(
        warehouse_layout(), clearance=NAV_CLEARANCE, resolution=NAV_RESOLUTION
    )


def floor_area() -> float:
    """Walkable floor (the world minus the shelves), m²: what densities in people/m² divide by."""
    shelves = sum((x1 - x0) * (SHELF_Y[1] - SHELF_Y[0]) for x0, x1 in SHELF_X)
    return WIDTH * HEIGHT - shelves


# ------------------------------------------------------------------ workers
def _walker_route(rng: np.random.Generator) -> tuple[tuple[float, float], tuple[float, float]]:
    """Two ends of a straight walk along an aisle or a cross aisle, off its centre line."""
    if rng.random() < 0.6:  # up and down an aisle
        x = AISLE_X[int(rng.integers(len(AISLE_X)))] + float(rng.uniform(-0.5, 0.5))
        y0, y1 = sorted(rng.uniform(SHELF_Y[0] - 1.0, SHELF_Y[1] + 1.0, 2))
        if y1 - y0 < 3.0:
            y0, y1 = SHELF_Y
        return (x, float(y0)), (x, float(y1))
    y = (SOUTH_Y if rng.random() < 0.5 else NORTH_Y) + float(rng.uniform(-1.2, 1.2))
    x0, x1 = sorted(rng.uniform(1.0, WIDTH - 1.0, 2))
    if x1 - x0 < 4.0:
        x0, x1 = 1.0, WIDTH - 1.0
    return (float(x0), y), (float(x1), y)


def _picker_spot(rng: np.random.Generator) -> tuple[float, float]:
    """A spot 0.5 m off a shelf face, inside an aisle (a person picking from the shelf)."""
    row = int(rng.integers(len(SHELF_X)))
    x0, x1 = SHELF_X[row]
    x = x0 - 0.5 if rng.random() < 0.5 else x1 + 0.5
    return (x, float(rng.uniform(SHELF_Y[0] + 0.5, SHELF_Y[1] - 0.5)))


def generate_workers(
    seed: int | list[int],
    count: int,
    *,
    standing_fraction: float = 0.3,
    keep_clear: tuple[tuple[float, float], ...] = (),
) -> tuple[HumanScript, ...]:
    """``count`` workers drawn from ``seed``: about ``standing_fraction`` pickers standing at shelf
    faces, the rest walkers pacing aisles (0.6-1.3 m/s). Nobody starts within 1.5 m of a
    ``keep_clear`` point (the robot's start) or of another worker. Attentiveness is the env's
    ``inattentive_fraction`` (drawn by CrowdNav's rule)."""
    rng = np.random.default_rng(seed)
    grid = navgrid()
    workers: list[HumanScript] = []
    taken = [np.array(p) for p in keep_clear]
    while len(workers) < count:
        standing = rng.random() < standing_fraction
        waypoints: tuple[tuple[float, float], ...]
        if standing:
            start, waypoints = _picker_spot(rng), ()
        else:
            a, b = _walker_route(rng)
            t = float(rng.random())
            start = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
            waypoints = (b, a)
        ok = bool(grid.clearance_at(np.array(start)) > 0.3) and all(
            grid.clearance_at(np.array(point)) > 0.3 for point in waypoints
        )
        if not ok or any(np.hypot(*(np.array(start) - p)) < 1.5 for p in taken):
            continue
        taken.append(np.array(start))
        workers.append(
            HumanScript(
                kind="standing" if standing else "walking",
                start=start,
                waypoints=waypoints,
                speed=0.0 if standing else float(rng.uniform(0.6, 1.3)),
                attentive=True,
                group=-1,
                radius=float(rng.uniform(0.2, 0.26)),
            )
        )
    return tuple(workers)


# ------------------------------------------------------------------ PDDL
def _data(name: str) -> Path:
    return Path(str(resources.files("evoplan_gym.envs.factory") / "data" / name))


def domain_path() -> Path:
    """The shipped PDDL domain (``move`` along roadmap edges, ``pick``, ``drop``)."""
    return _data("factory_domain.pddl")


def mission_path(name: str) -> Path:
    """The shipped problem file of mission ``name`` (``M1`` … ``M5``)."""
    return _data(f"{name.lower()}.pddl")


_BOX_AT = re.compile(r"\(\s*box-at\s+([\w-]+)\s+([\w-]+)\s*\)")


def resolve_mission(mission: str) -> tuple[Mission, Path]:
    """A mission by name (``M1``, case-insensitive) or by the path of a problem file written
    for this warehouse (its boxes are read from its ``box-at`` facts).

    :raises ValueError: naming the valid missions when ``mission`` is neither.
    """
    key = mission.upper()
    if key in MISSIONS:
        return MISSIONS[key], mission_path(key)
    path = Path(mission)
    if path.suffix == ".pddl" and path.is_file():
        text = path.read_text()
        boxes = {
            box: station
            for box, station in _BOX_AT.findall(text.lower())
            if station in STATIONS and not STATIONS[station].drop
        }
        if not boxes:
            raise ValueError(
                f"mission file {path}: no (box-at <box> <pick station>) fact in its :init; "
                f"stations are {sorted(STATIONS)}"
            )
        return Mission(path.stem, boxes, f"from {path}"), path
    raise ValueError(
        f"unknown mission {mission!r}: use one of {sorted(MISSIONS)} or the path of a .pddl "
        "problem file for the factory domain"
    )


def mission_problem(mission: Mission) -> str:
    """The PDDL problem of ``mission``: the roadmap and stations, the robot at the dock with its
    hand empty, each box at its pick station; every box delivered and the robot docked."""
    waypoints = " ".join(WAYPOINTS)
    stations = " ".join(STATIONS)
    boxes = " ".join(mission.boxes)
    init = [f"(at {ROBOT} {DOCK})", f"(hand-empty {ROBOT})"]
    for a, b in edges():
        init += [f"(edge {a} {b})", f"(edge {b} {a})"]
    for station in STATIONS.values():
        init.append(f"(attached {station.name} {station.waypoint})")
        if station.drop:
            init.append(f"(drop-station {station.name})")
    init += [f"(box-at {box} {station})" for box, station in mission.boxes.items()]
    goal = [f"(delivered {box})" for box in mission.boxes] + [f"(at {ROBOT} {DOCK})"]
    body = "\n    ".join(init)
    return (
        f"(define (problem factory-{mission.name.lower()})\n"
        "  (:domain factory)\n"
        f"  (:objects {ROBOT} - robot\n    {waypoints} - waypoint\n"
        f"    {stations} - station\n    {boxes} - box)\n"
        f"  (:init\n    {body})\n"
        f"  (:goal (and {' '.join(goal)})))\n"
    )
