"""How the shipped CrowdNav episodes are made: human scripts, episodes, splits, the data files.

Kept apart from :mod:`evoplan_gym.envs.crowdnav.episodes` (the data model and the verified
loader), which is all an env needs to run the shipped splits. :func:`resize_humans` lives here
because adding humans to an episode samples new scripts the way generation does. Rebuild or check
the files with ``python -m evoplan_gym.envs.crowdnav.episodes --regenerate`` (or ``--check``).
"""

from __future__ import annotations

import argparse
import functools
import gzip
import json
import math
from collections.abc import Iterator, Sequence
from dataclasses import replace
from typing import Any, get_args

import numba as nb
import numpy as np
import numpy.typing as npt

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.envs.crowdnav.episodes import (
    FORMAT,
    MAX_HUMANS,
    NAV_CLEARANCE,
    NAV_RESOLUTION,
    ROBOT_RADIUS,
    SPLITS,
    VERSION,
    Episode,
    HumanKind,
    HumanScript,
    Split,
    _canonical_sha256,
    _episode_row,
    data_path,
    world,
)
from evoplan_gym.envs.crowdnav.layout import Layout, generate_layout
from evoplan_gym.envs.crowdnav.navgrid import NavGrid, _cell_free

__all__ = ["generate_episode", "generate_humans", "generate_split", "main", "resize_humans"]

_START_GOAL_CLEARANCE = 0.6  # from any segment surface
_GEODESIC_RANGE = (5.0, 20.0)
_HUMAN_COUNT_RANGE = (5, 25)
_HUMAN_START_AWAY = 1.55  # human centre to the robot's start (> 1.5 m)
_HUMAN_GOAL_AWAY = 1.0  # any human's start to the goal
_IDLE_GOAL_AWAY = 1.5  # standing and slow humans' every point to the goal
_HUMAN_SPACING = 0.8  # between human starts, centre to centre
_GROUP_SPACING = 0.7
_STAND_CLEARANCE = 1.1  # standing humans stay out of doorways and narrow corridors
_KINDS: tuple[HumanKind, ...] = get_args(HumanKind)
_KIND_WEIGHTS = np.array([0.2, 0.15, 0.3, 0.2, 0.15])
_INATTENTIVE_PROBABILITY = 0.25
_CANDIDATES = 48  # points drawn at once in rejection sampling
_ATTEMPTS = 8
_ROBOT_SPEED = 1.0  # crossing humans are timed for a robot at this speed, m/s


# --- humans -----------------------------------------------------------------------------------


def _cm(value: float | np.floating[Any]) -> float:
    return round(float(value), 2)


def _point(xy: npt.ArrayLike) -> tuple[float, float]:
    x, y = np.asarray(xy, dtype=np.float64)
    return (_cm(x), _cm(y))


def _visible(grid: NavGrid, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether each straight leg ``a[k] -> b[k]`` (``(K, 2)``) stays in free space, sampled
    every half cell along the leg (the same samples whatever else is in the batch).

    Compiled, like the sampler's other tests (generating an episode or resizing a crowd tests
    thousands of legs and spots); the arithmetic is that of the vectorised numpy versions
    (``tests/helpers/sampling_reference.py``) bit for bit."""
    out = np.empty(len(a), dtype=np.bool_)
    a = np.ascontiguousarray(a, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    _visible_legs(grid.free, float(grid.resolution), a, b, out)
    return out


@nb.njit(cache=True)
def _leg_visible(
    free: np.ndarray, resolution: float, ax: float, ay: float, bx: float, by: float
) -> bool:
    """The samples ``a + t * (b - a)``, ``t = min(j, steps) / steps``, every half cell."""
    dx, dy = bx - ax, by - ay
    steps = math.ceil(math.sqrt(dx * dx + dy * dy) / (0.5 * resolution))
    for j in range(steps + 1):
        t = j / max(steps, 1)
        if not _cell_free(free, resolution, ax + t * dx, ay + t * dy):
            return False
    return True


@nb.njit(cache=True)
def _visible_legs(
    free: np.ndarray, resolution: float, a: np.ndarray, b: np.ndarray, out: np.ndarray
) -> None:
    for k in range(len(a)):
        out[k] = _leg_visible(free, resolution, a[k, 0], a[k, 1], b[k, 0], b[k, 1])


@nb.njit(cache=True)
def _first_leg(
    free: np.ndarray,
    resolution: float,
    origin: np.ndarray,
    candidates: np.ndarray,
    reach_min: float,
    reach_max: float,
) -> int:
    """The first candidate within reach of ``origin`` and visible from it, or -1."""
    for i in range(len(candidates)):
        dx, dy = candidates[i, 0] - origin[0], candidates[i, 1] - origin[1]
        length = math.sqrt(dx * dx + dy * dy)
        if reach_min <= length <= reach_max and _leg_visible(
            free, resolution, origin[0], origin[1], candidates[i, 0], candidates[i, 1]
        ):
            return i
    return -1


@nb.njit(cache=True)
def _first_crossing(
    free: np.ndarray,
    resolution: float,
    starts: np.ndarray,
    ends: np.ndarray,
    robot_start: np.ndarray,
    goal: np.ndarray,
    others: np.ndarray,
) -> int:
    """The first crossing whose start and end are free, whose start keeps away from the robot's
    start, the goal and the other humans, and whose leg is visible; or -1."""
    for k in range(len(starts)):
        x, y = starts[k, 0], starts[k, 1]
        sx, sy = x - robot_start[0], y - robot_start[1]
        gx, gy = x - goal[0], y - goal[1]
        if not (
            _cell_free(free, resolution, x, y)
            and _cell_free(free, resolution, ends[k, 0], ends[k, 1])
            and math.sqrt(sx * sx + sy * sy) >= _HUMAN_START_AWAY
            and math.sqrt(gx * gx + gy * gy) >= _HUMAN_GOAL_AWAY
        ):
            continue
        away = True
        for o in range(len(others)):
            dx, dy = x - others[o, 0], y - others[o, 1]
            if math.sqrt(dx * dx + dy * dy) < _HUMAN_SPACING:
                away = False
                break
        if away and _leg_visible(free, resolution, x, y, ends[k, 0], ends[k, 1]):
            return k
    return -1


def _away(points: np.ndarray, others: Sequence[tuple[float, float]], spacing: float) -> np.ndarray:
    """Whether each point ``(K, 2)`` is at least ``spacing`` from every one of ``others``."""
    out = np.ones(len(points), dtype=np.bool_)
    if others:
        _away_from(np.ascontiguousarray(points, dtype=np.float64), np.array(others), spacing, out)
    return out


@nb.njit(cache=True)
def _away_from(points: np.ndarray, others: np.ndarray, spacing: float, out: np.ndarray) -> None:
    for k in range(len(points)):
        for o in range(len(others)):
            dx, dy = points[k, 0] - others[o, 0], points[k, 1] - others[o, 1]
            if math.sqrt(dx * dx + dy * dy) < spacing:
                out[k] = False
                break


@nb.njit(cache=True)
def _walk_and_idle(
    centres: np.ndarray, clearance: np.ndarray, start: np.ndarray, goal: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Which free cells a walker may start in (away from the robot's start and the goal), and
    which of those suit a standing or slow human (roomy, further from the goal)."""
    walk = np.empty(len(centres), dtype=np.bool_)
    idle = np.empty(len(centres), dtype=np.bool_)
    for i in range(len(centres)):
        sx, sy = centres[i, 0] - start[0], centres[i, 1] - start[1]
        gx, gy = centres[i, 0] - goal[0], centres[i, 1] - goal[1]
        to_goal = math.sqrt(gx * gx + gy * gy)
        walk[i] = math.sqrt(sx * sx + sy * sy) >= _HUMAN_START_AWAY and to_goal >= _HUMAN_GOAL_AWAY
        idle[i] = walk[i] and clearance[i] >= _STAND_CLEARANCE and to_goal >= _IDLE_GOAL_AWAY
    return walk, idle


@functools.lru_cache(maxsize=64)
def _free_cells(grid: NavGrid) -> tuple[np.ndarray, np.ndarray]:
    """Centres of the grid's free cells, rounded as stored (so a check on the shipped values
    repeats the one made here), and their clearance; cached per grid, as every episode and
    every resized crowd on a layout starts from them."""
    centres = np.round(grid.cell_centres(*np.nonzero(grid.free)), 2)
    clearance = grid.clearance_at(centres)
    centres.setflags(write=False)
    clearance.setflags(write=False)
    return centres, clearance


class _HumanSampler:
    """Rejection sampling of human scripts on one layout, for one robot start and goal."""

    def __init__(
        self,
        rng: np.random.Generator,
        grid: NavGrid,
        start: np.ndarray,
        goal: np.ndarray,
        path: np.ndarray,
        occupied: list[tuple[float, float]],
    ) -> None:
        self.rng, self.grid, self.start, self.goal, self.path = rng, grid, start, goal, path
        self.occupied = occupied
        self.resolution = float(grid.resolution)
        centres, clearance = _free_cells(grid)
        walk, idle = _walk_and_idle(centres, clearance, start, goal)
        self.walk_cells, self.idle_cells = centres[walk], centres[idle]
        self.arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])

    def _draw(self, cells: np.ndarray) -> np.ndarray:
        return cells[self.rng.integers(0, len(cells), _CANDIDATES)]

    def _spot(self, cells: np.ndarray) -> np.ndarray | None:
        """A start position among ``cells`` away from the humans placed so far."""
        if len(cells) == 0:
            return None
        points = self._draw(cells)
        ok = np.flatnonzero(_away(points, self.occupied, _HUMAN_SPACING))
        return points[ok[0]] if ok.size else None

    def _legs(
        self, origin: np.ndarray, cells: np.ndarray, count: int, reach: tuple[float, float]
    ) -> list[np.ndarray]:
        """Up to ``count`` waypoints, each ``reach`` m from and visible from the previous one."""
        points = [origin]
        for _ in range(count):
            candidates = self._draw(cells)
            first = _first_leg(
                self.grid.free, self.resolution, points[-1], candidates, reach[0], reach[1]
            )
            if first < 0:
                break
            points.append(candidates[first])
        return points[1:]

    def _human(
        self,
        kind: HumanKind,
        start: npt.ArrayLike,
        waypoints: Sequence[npt.ArrayLike],
        speed: float,
        *,
        group: int = -1,
        start_delay_s: float = 0.0,
    ) -> HumanScript:
        """The script, rounded as stored; draws attentiveness and radius."""
        attentive = bool(self.rng.random() >= _INATTENTIVE_PROBABILITY)
        return HumanScript(
            kind=kind,
            start=_point(start),
            waypoints=tuple(_point(w) for w in waypoints),
            speed=_cm(speed),
            attentive=attentive,
            group=group,
            radius=_cm(self.rng.uniform(0.2, 0.3)),
            start_delay_s=start_delay_s,
        )

    def make(self, kind: HumanKind, group_id: int) -> list[HumanScript]:
        """The humans of one draw of ``kind`` (several for a group), or [] when it found no room."""
        if kind == "group":
            return self.group(group_id)
        single = {"standing": self.standing, "slow": self.slow, "walking": self.walking}
        return single.get(kind, self.crossing)()

    def standing(self) -> list[HumanScript]:
        """One human standing in a roomy spot (never in a doorway)."""
        spot = self._spot(self.idle_cells)
        return [] if spot is None else [self._human("standing", spot, (), 0.0)]

    def slow(self) -> list[HumanScript]:
        """One human strolling between close roomy spots."""
        spot = self._spot(self.idle_cells)
        if spot is None:
            return []
        legs = self._legs(spot, self.idle_cells, int(self.rng.integers(1, 3)), (1.5, 4.0))
        speed = self.rng.uniform(0.2, 0.5)
        return [self._human("slow", spot, legs, speed)] if legs else []

    def walking(self) -> list[HumanScript]:
        """One walker with 1-3 waypoints anywhere the robot can go."""
        spot = self._spot(self.walk_cells)
        if spot is None:
            return []
        legs = self._legs(spot, self.walk_cells, int(self.rng.integers(1, 4)), (2.0, 8.0))
        speed = self.rng.uniform(0.8, 1.4)
        return [self._human("walking", spot, legs, speed)] if legs else []

    def crossing(self) -> list[HumanScript]:
        """Beside the robot's path at arc length s, walking across it so as to reach it about
        when a robot at 1 m/s would (any wait is ``start_delay_s``)."""
        length = float(self.arc[-1])
        if length < 4.0:
            return []
        s = self.rng.uniform(2.0, length - 1.5)
        k = int(np.searchsorted(self.arc, s))
        meet = self.path[k]
        tangent = self.path[min(k + 3, len(self.path) - 1)] - self.path[max(k - 3, 0)]
        normal = np.array([-tangent[1], tangent[0]]) / max(float(np.linalg.norm(tangent)), 1e-9)
        sides = self.rng.choice([-1.0, 1.0]) * np.array([1.0, -1.0])  # a random side first
        speed = self.rng.uniform(0.8, 1.4)
        arrive = s / _ROBOT_SPEED
        near = np.tile(np.clip(np.linspace(speed * arrive, 1.0, 8), 1.0, 4.0), 2)
        far = self.rng.uniform(1.0, 3.5)
        side = np.repeat(sides, 8)[:, None] * normal
        starts = np.round(meet + near[:, None] * side, 2)
        ends = np.round(meet - far * side, 2)
        others = np.array(self.occupied, dtype=np.float64).reshape(-1, 2)
        k = _first_crossing(
            self.grid.free, self.resolution, starts, ends, self.start, self.goal, others
        )
        if k < 0:
            return []
        delay = _cm(max(0.0, arrive - near[k] / speed))
        return [self._human("crossing", starts[k], [ends[k]], speed, start_delay_s=delay)]

    def group(self, group_id: int) -> list[HumanScript]:
        """2-3 walkers side by side, with offset copies of one route."""
        spot = self._spot(self.walk_cells)
        if spot is None:
            return []
        legs = self._legs(spot, self.walk_cells, int(self.rng.integers(1, 3)), (3.0, 8.0))
        if not legs:
            return []
        route = np.array([spot, *legs])
        heading = route[1] - route[0]
        side = np.array([-heading[1], heading[0]]) / np.linalg.norm(heading)
        size = int(self.rng.integers(2, 4))
        offsets = (np.arange(size) - (size - 1) / 2)[:, None, None] * _GROUP_SPACING * side
        routes = np.round(route[None] + offsets, 2)  # (size, points, 2)
        starts = routes[:, 0]
        legs_ok = _visible(self.grid, routes[:, :-1].reshape(-1, 2), routes[:, 1:].reshape(-1, 2))
        if not (
            legs_ok.all()
            and self.grid.is_free(routes).all()
            and (np.linalg.norm(starts - self.start, axis=1) >= _HUMAN_START_AWAY).all()
            and (np.linalg.norm(starts - self.goal, axis=1) >= _HUMAN_GOAL_AWAY).all()
            and _away(starts, self.occupied, _HUMAN_SPACING).all()
        ):
            return []
        speed = self.rng.uniform(0.8, 1.2)
        return [self._human("group", r[0], r[1:], speed, group=group_id) for r in routes]


def _lone_members_walk(humans: Sequence[HumanScript]) -> tuple[HumanScript, ...]:
    """A group cut down to one member (by a count limit) is just a walker."""
    sizes: dict[int, int] = {}
    for h in humans:
        sizes[h.group] = sizes.get(h.group, 0) + 1
    return tuple(
        replace(h, kind="walking", group=-1) if h.group >= 0 and sizes[h.group] == 1 else h
        for h in humans
    )


def generate_humans(
    rng_or_seed: np.random.Generator | int | Sequence[int],
    layout: Layout,
    navgrid: NavGrid,
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    count: int,
    *,
    existing: Sequence[HumanScript] = (),
    path: np.ndarray | None = None,
) -> tuple[HumanScript, ...]:
    """``count`` human scripts of mixed kinds for a robot going from ``start`` to ``goal``.

    Humans are drawn one kind at a time (a group adds 2-3), so the first k humans do not
    depend on ``count`` beyond k, except that a group cut short by ``count`` loses members (a
    single survivor walks alone). Starts keep 0.8 m from each other and from ``existing``
    humans, more than 1.5 m from the robot's start and 1 m from the goal; standing and slow
    humans keep 1.5 m from the goal and out of doorways.

    :param rng_or_seed: a generator (consumed) or a seed for ``np.random.default_rng``.
    :param layout: the world (its id is only used in error messages).
    :param navgrid: the layout's grid at :data:`NAV_CLEARANCE`; humans go where the robot can.
    :param start: robot start ``(x, y[, yaw])``.
    :param existing: humans already there; new groups get ids after theirs.
    :param path: the robot's ``(P, 2)`` start-to-goal path, if already known.
    """
    rng = np.random.default_rng(rng_or_seed)
    start_xy = np.asarray(start, dtype=np.float64)[:2]
    goal_xy = np.asarray(goal, dtype=np.float64)
    if path is None:
        path = navgrid.distance_field(goal_xy).path(start_xy)
    occupied = [h.start for h in existing]
    sampler = _HumanSampler(rng, navgrid, start_xy, goal_xy, path, occupied)
    next_group = 1 + max((h.group for h in existing), default=-1)
    humans: list[HumanScript] = []
    failures = 0
    while len(humans) < count:
        kind = _KINDS[int(rng.choice(len(_KINDS), p=_KIND_WEIGHTS))]
        made: list[HumanScript] = []
        for _ in range(_ATTEMPTS):
            made = sampler.make(kind, next_group)
            if made:
                break
        if not made:
            failures += 1
            if failures > 50:
                raise RuntimeError(
                    f"generate_humans: no room for {count} humans in layout {layout.layout_id}"
                )
            continue
        next_group += kind == "group"
        humans += made
        occupied += [h.start for h in made]
    return _lone_members_walk(humans[:count])


def resize_humans(
    episode: Episode, num_humans: int, *, path: np.ndarray | None = None
) -> tuple[HumanScript, ...]:
    """The episode's humans, resized to ``num_humans`` (0-50), deterministically.

    Always relative to the episode's own script, so the result depends only on
    ``(episode, num_humans)``. Removing: the humans are grouped into units (a group, or one
    person) ranked by a permutation seeded with ``[episode.seed, 1]``; the first units are kept
    whole while they fit, and only the unit at the cut may lose members. So fewer humans are
    always a subset of more, and at most one group is split. Adding: every scripted human stays
    and :func:`generate_humans` adds the rest from a generator seeded with
    ``[episode.seed, 2]``, so the first added humans are the same whatever the total.

    :param path: the robot's geodesic path from the start to the goal (what
        ``DistanceField.path`` of the goal's field gives), when the caller already has it.
    """
    if not 0 <= num_humans <= MAX_HUMANS:
        raise ValueError(f"resize_humans: num_humans must be in 0..{MAX_HUMANS}, got {num_humans}")
    humans = episode.humans
    if num_humans > len(humans):
        layout, grid = world(episode.layout_id, episode.layout_seed)
        extra = generate_humans(
            [episode.seed, 2],
            layout,
            grid,
            episode.start,
            episode.goal,
            num_humans - len(humans),
            existing=humans,
            path=path,
        )
        return humans + extra
    units: dict[object, list[int]] = {}
    for index, human in enumerate(humans):
        units.setdefault(human.group if human.group >= 0 else ("solo", index), []).append(index)
    ranked = list(units.values())
    keep: list[int] = []
    for unit in np.random.default_rng([episode.seed, 1]).permutation(len(ranked)):
        keep += ranked[unit][: num_humans - len(keep)]
    return _lone_members_walk([humans[i] for i in sorted(keep)])


# --- episodes and splits ----------------------------------------------------------------------


def generate_episode(
    episode_id: str, split: Split, layout: Layout, navgrid: NavGrid, seed: int
) -> Episode:
    """The episode of ``seed`` on ``layout`` (deterministic; values rounded as stored).

    Start and goal are cell centres at least 0.6 m from every segment surface, 5-20 m apart
    along ``navgrid``; the episode has 5-25 humans.
    """
    rng = np.random.default_rng(seed)
    count = int(rng.integers(_HUMAN_COUNT_RANGE[0], _HUMAN_COUNT_RANGE[1] + 1))
    roomy = navgrid.free & (navgrid.surface_distance >= _START_GOAL_CLEARANCE)
    cells = np.argwhere(roomy)
    lo, hi = _GEODESIC_RANGE
    while True:
        start = np.round(navgrid.cell_centres(*cells[rng.integers(len(cells))]), 2)
        field = navgrid.distance_field(start)
        d = field.distances[roomy]
        choices = np.flatnonzero((d >= lo + 0.01) & (d <= hi - 0.01))
        if choices.size:
            break
    goal = np.round(navgrid.cell_centres(*cells[choices[rng.integers(choices.size)]]), 2)
    path = field.path(goal)[::-1]
    yaw = round(float(rng.uniform(-math.pi, math.pi)), 3)
    humans = generate_humans(rng, layout, navgrid, start, goal, count, path=path)
    return Episode(
        episode_id=episode_id,
        split=split,
        layout_id=layout.layout_id,
        layout_seed=layout.seed,
        seed=seed,
        start=(*_point(start), yaw),
        goal=_point(goal),
        humans=humans,
        geodesic_distance=_cm(float(field.distance_at(goal))),
    )


def _episode_plan(split: Split) -> Iterator[tuple[str, str, int, int]]:
    """``(episode_id, layout_id, layout_seed, episode_seed)`` of every episode of ``split``:
    episodes spread evenly over the pool (the first layouts get one more when uneven); an
    episode's seed is ``layout_seed * 1000 + its index on the layout``."""
    spec = SPLITS[split]
    per_layout, extra = divmod(spec.episodes, spec.layouts)
    index = 0
    for k, (layout_id, layout_seed) in enumerate(spec.layout_seeds()):
        for j in range(per_layout + (k < extra)):
            yield f"{split}-{index:05d}", layout_id, layout_seed, layout_seed * 1000 + j
            index += 1


def generate_split(split: Split, *, progress: bool = False) -> list[Episode]:
    """Every episode of ``split``, from scratch (about a minute for train)."""
    plan = list(_episode_plan(split))
    if progress:
        from tqdm import tqdm

        plan = tqdm(plan, desc=split, unit="episode")
    episodes = []
    for episode_id, layout_id, layout_seed, seed in plan:
        layout, grid = world(layout_id, layout_seed)
        episodes.append(generate_episode(episode_id, split, layout, grid, seed))
    return episodes


def _encode(split: Split, episodes: list[Episode]) -> bytes:
    """The data file's bytes: compact JSON, gzip without a timestamp (reproducible)."""
    layouts = {
        layout_id: {
            "seed": seed,
            "geometry_sha256": generate_layout(seed, layout_id).geometry_hash(),
        }
        for layout_id, seed in SPLITS[split].layout_seeds()
    }
    rows = [_episode_row(e) for e in episodes]
    spec = SPLITS[split]
    document = {
        "format": FORMAT,
        "version": VERSION,
        "split": split,
        "generator": {
            "layout_seed_offset": spec.layout_seed_offset,
            "layouts": spec.layouts,
            "episodes": spec.episodes,
            "episode_seed": "layout_seed * 1000 + index on layout",
            "robot_radius": ROBOT_RADIUS,
            "nav_clearance": NAV_CLEARANCE,
            "nav_resolution": NAV_RESOLUTION,
            "start_goal_clearance": _START_GOAL_CLEARANCE,
            "geodesic_range": list(_GEODESIC_RANGE),
            "human_count_range": list(_HUMAN_COUNT_RANGE),
        },
        "layouts": layouts,
        "episodes": rows,
        "sha256": _canonical_sha256(layouts, rows),
    }
    text = json.dumps(document, separators=(",", ":"))
    return gzip.compress(text.encode(), compresslevel=6, mtime=0)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: rebuild (or check) the shipped episode files."""
    parser = argparse.ArgumentParser(
        prog="python -m evoplan_gym.envs.crowdnav.episodes",
        description="Rebuild the CrowdNav episode data files from the layout and episode "
        "generators (deterministic: identical bytes while the code is unchanged).",
    )
    action = parser.add_mutually_exclusive_group(required=True)
    action.add_argument(
        "--regenerate", action="store_true", help="rewrite the data files (atomically)"
    )
    action.add_argument(
        "--check", action="store_true", help="regenerate in memory and compare with the files"
    )
    parser.add_argument(
        "--split", choices=list(SPLITS), action="append", help="only this split (repeatable)"
    )
    args = parser.parse_args(argv)
    status = 0
    for split in args.split or list(SPLITS):
        data = _encode(split, generate_split(split, progress=True))
        path = data_path(split)
        if args.regenerate:
            atomic_write(path, data)
            print(f"wrote {path} ({len(data):,} bytes)")
        elif not path.exists() or path.read_bytes() != data:
            print(f"{path}: differs from what the generator makes now")
            status = 1
        else:
            print(f"{path}: up to date")
    return status
