"""Navigation grid and geodesic distance fields over a layout's static segments (numpy only).

:class:`NavGrid` rasterises a world into square cells; a cell is *free* when a disc of radius
``clearance`` centred on it touches no segment (each a capsule of radius
:data:`~evoplan_gym.envs.crowdnav.layout.WALL_RADIUS`). :meth:`NavGrid.distance_field` then gives
the geodesic distance from every cell to a goal, which is what episode generation (start-goal
distances), progress rewards and a privileged expert (:meth:`DistanceField.direction_at`) need.

The field is an exact 8-connected Dijkstra (steps of 1 and sqrt(2) cells), run as a vectorised
bucket wavefront: all cells whose distance lies in ``[t, t + 1)`` cells are settled at once,
which is exact because no step is shorter than one cell. 8-connected distances overestimate the
Euclidean length by up to 8 % on paths at 22.5 degrees to the axes; that is fine for ranking,
progress and expert guidance. Cells that are not free but lie within the clearance band beside
free space (where a body smaller than ``clearance`` can still be) get the distance of their
nearest free cell plus the step to it, so a robot pressed against a wall still reads a finite
distance and a direction back into free space.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba as nb
import numpy as np
import numpy.typing as npt

from evoplan_gym.envs.crowdnav.layout import WALL_RADIUS, Layout

__all__ = ["DistanceField", "DistanceFields", "NavGrid", "segment_distances"]

_SQRT2 = math.sqrt(2.0)
# (dy, dx, length in cells) of the 8 neighbour steps.
_STEPS = (
    (0, 1, 1.0),
    (0, -1, 1.0),
    (1, 0, 1.0),
    (-1, 0, 1.0),
    (1, 1, _SQRT2),
    (1, -1, _SQRT2),
    (-1, 1, _SQRT2),
    (-1, -1, _SQRT2),
)


def segment_distances(points: npt.ArrayLike, segments: npt.ArrayLike) -> np.ndarray:
    """Distance from each point ``(..., 2)`` to the nearest segment centreline ``(S, 4)``.

    Compiled (rasterising a new layout tests every cell against every segment); the arithmetic
    is that of the vectorised numpy version (``tests/helpers/segment_reference.py``) bit for
    bit. Returns ``(...)``, inf when there are no segments.
    """
    p = np.asarray(points, dtype=np.float64)
    flat = np.ascontiguousarray(p.reshape(-1, 2))
    best = np.full(len(flat), np.inf)
    _nearest_squared(flat, np.ascontiguousarray(segments, dtype=np.float64).reshape(-1, 4), best)
    return np.sqrt(best).reshape(p.shape[:-1])


@nb.njit(cache=True)
def _nearest_squared(points: np.ndarray, segments: np.ndarray, best: np.ndarray) -> None:
    for s in range(len(segments)):
        x1, y1, x2, y2 = segments[s, 0], segments[s, 1], segments[s, 2], segments[s, 3]
        dx, dy = x2 - x1, y2 - y1
        norm = max(dx * dx + dy * dy, 1e-12)
        for i in range(len(points)):
            px, py = points[i, 0], points[i, 1]
            t = min(max(((px - x1) * dx + (py - y1) * dy) / norm, 0.0), 1.0)
            ex, ey = px - x1 - t * dx, py - y1 - t * dy
            squared = ex * ex + ey * ey
            if squared < best[i]:
                best[i] = squared


@nb.njit(cache=True)
def _cell_free(free: np.ndarray, resolution: float, x: float, y: float) -> bool:
    """`NavGrid.is_free` of one point: its cell (as `NavGrid.cell_of` finds it) is free."""
    u, v = x / resolution, y / resolution
    if not (math.isfinite(u) and math.isfinite(v)):
        return False
    ix, iy = math.floor(u), math.floor(v)
    return 0 <= ix < free.shape[1] and 0 <= iy < free.shape[0] and free[iy, ix]


@nb.njit(cache=True)
def _free_at(free: np.ndarray, resolution: float, points: np.ndarray, out: np.ndarray) -> None:
    for i in range(len(points)):
        out[i] = _cell_free(free, resolution, points[i, 0], points[i, 1])


def _readonly(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class NavGrid:
    """Occupancy of a layout for a disc of radius ``clearance``, in cells of ``resolution`` m.

    Cell ``[iy, ix]`` has its centre at ``((ix + 0.5) * resolution, (iy + 0.5) * resolution)``.

    :param surface_distance: ``(ny, nx)`` distance from each cell centre to the nearest segment
        surface (centreline distance minus ``WALL_RADIUS``), m; 0 inside furniture boxes.
    :param free: ``(ny, nx)`` whether a disc of radius ``clearance`` fits at the centre.
    """

    clearance: float
    resolution: float
    width: float
    height: float
    surface_distance: np.ndarray
    free: np.ndarray

    @classmethod
    def from_layout(cls, layout: Layout, *, clearance: float, resolution: float = 0.1) -> NavGrid:
        """Rasterise ``layout`` for a body of radius ``clearance`` m at ``resolution`` m."""
        if clearance < 0 or resolution <= 0:
            raise ValueError(
                f"NavGrid: clearance must be >= 0 and resolution > 0, got {clearance}, {resolution}"
            )
        nx = math.ceil(layout.width / resolution - 1e-9)
        ny = math.ceil(layout.height / resolution - 1e-9)
        xs = (np.arange(nx) + 0.5) * resolution
        ys = (np.arange(ny) + 0.5) * resolution
        centres = np.stack(np.meshgrid(xs, ys), axis=-1)
        surface = segment_distances(centres, layout.segments) - WALL_RADIUS
        for x0, y0, x1, y1 in layout.furniture:  # a box's inside is solid, not free space
            surface[np.ix_((ys > y0) & (ys < y1), (xs > x0) & (xs < x1))] = 0.0
        inside = (centres[..., 0] < layout.width) & (centres[..., 1] < layout.height)
        free = inside & (surface >= clearance)
        return cls(clearance, resolution, layout.width, layout.height, _readonly(surface), free)

    def __post_init__(self) -> None:
        self.free.setflags(write=False)

    @property
    def shape(self) -> tuple[int, int]:
        """``(ny, nx)``."""
        return (int(self.free.shape[0]), int(self.free.shape[1]))

    def cell_of(self, xy: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(iy, ix, inside)`` of the cells holding points ``(..., 2)``; indices are clipped
        into the grid, ``inside`` says which points really are in it."""
        p = np.asarray(xy, dtype=np.float64)
        ix = np.floor(p[..., 0] / self.resolution).astype(np.intp)
        iy = np.floor(p[..., 1] / self.resolution).astype(np.intp)
        ny, nx = self.shape
        inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        return np.clip(iy, 0, ny - 1), np.clip(ix, 0, nx - 1), inside

    def cell_centres(self, iy: npt.ArrayLike, ix: npt.ArrayLike) -> np.ndarray:
        """``(..., 2)`` centres of cells ``[iy, ix]``."""
        return np.stack(
            [(np.asarray(ix) + 0.5) * self.resolution, (np.asarray(iy) + 0.5) * self.resolution],
            axis=-1,
        )

    def is_free(self, xy: npt.ArrayLike) -> np.ndarray:
        """Whether the cell of each point ``(..., 2)`` is free (False outside the grid).

        Compiled: human sampling asks it thousands of times for a few points each."""
        p = np.asarray(xy, dtype=np.float64)
        flat = np.ascontiguousarray(p.reshape(-1, 2))
        out = np.empty(len(flat), dtype=np.bool_)
        _free_at(self.free, float(self.resolution), flat, out)
        return out.reshape(p.shape[:-1])

    def clearance_at(self, xy: npt.ArrayLike) -> np.ndarray:
        """Distance from the centre of each point's cell to the nearest segment surface, m
        (0 outside the grid)."""
        iy, ix, inside = self.cell_of(xy)
        return np.where(inside, self.surface_distance[iy, ix], 0.0)

    def distance_field(self, goal_xy: npt.ArrayLike) -> DistanceField:
        """Geodesic distance from every cell to ``goal_xy`` (whose cell must be free).

        About 10 ms for a 20 m x 16 m layout at 0.1 m.
        """
        goal = np.asarray(goal_xy, dtype=np.float64).reshape(2)
        if not bool(self.is_free(goal)):
            raise ValueError(
                f"distance_field: goal {goal.tolist()} is not in free space for clearance "
                f"{self.clearance} m; pick a goal with NavGrid.is_free(goal) True"
            )
        iy, ix, _ = self.cell_of(goal)
        ny, nx = self.shape
        # One blocked cell of padding all round, so neighbour indices never wrap.
        pad_free = np.zeros((ny + 2, nx + 2), dtype=bool)
        pad_free[1:-1, 1:-1] = self.free
        # Cells a body can be in at all (their centre is outside every segment's thickness,
        # widened by half a cell so no diagonal step crosses a wall).
        pad_open = np.zeros_like(pad_free)
        pad_open[1:-1, 1:-1] = self.surface_distance > 0.5 * self.resolution
        dist, parent = _wavefront(pad_free, int((iy + 1) * (nx + 2) + ix + 1))
        fringe_steps = math.ceil(self.clearance / self.resolution) + 1
        _extend(dist, parent, pad_open & ~pad_free, fringe_steps, nx + 2)
        return DistanceField(
            grid=self,
            goal=goal,
            _padded_distances=_readonly(dist * self.resolution),
            _parent=parent,
        )


def _offsets(row: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat index offsets and lengths (cells) of the 8 steps in a padded grid of ``row`` cols."""
    offsets = np.array([dy * row + dx for dy, dx, _ in _STEPS], dtype=np.intp)
    return offsets, np.array([length for _, _, length in _STEPS], dtype=np.float64)


def _wavefront(pad_free: np.ndarray, goal: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact 8-connected Dijkstra from flat index ``goal`` over ``pad_free``, settling a whole
    one-cell-wide distance bucket per iteration. Returns flat (distance in cells, parent).

    Compiled (a reset computes one field per goal); within a bucket every candidate is tested
    against the distances at the bucket's start and ties go to the last candidate, in
    (settled cell, step) order, so fields are those of the vectorised wavefront bit for bit."""
    offsets, lengths = _offsets(pad_free.shape[1])
    return _bucket_dijkstra(pad_free.ravel(), goal, offsets, lengths)


@nb.njit(cache=True)
def _bucket_dijkstra(
    free: np.ndarray, goal: int, offsets: np.ndarray, lengths: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    n = free.size
    k8 = len(offsets)
    # Blocked cells hold -inf while the wave runs, so "candidate < dist" alone rejects them.
    dist = np.where(free, np.inf, -np.inf)
    parent = np.full(n, -1, dtype=np.intp)
    dist[goal], parent[goal] = 0.0, goal
    queued = np.zeros(n, dtype=np.bool_)  # keeps every cell at most once in the frontier
    frontier = np.empty(n, dtype=np.intp)
    waiting = np.empty(n, dtype=np.intp)
    frontier[0], size = goal, 1
    while size:
        d = dist[frontier[:size]]  # a copy: the bucket's start
        limit = d.min() + 1.0
        settle = d < limit
        current, start = frontier[:size][settle], d[settle]
        rest = frontier[:size][~settle]
        waiting[: len(rest)] = rest
        count = len(current)
        target = np.empty(count * k8, dtype=np.intp)
        value = np.empty(count * k8)
        source = np.empty(count * k8, dtype=np.intp)
        m = 0
        for i in range(count):
            for k in range(k8):
                j = current[i] + offsets[k]
                candidate = start[i] + lengths[k]
                if candidate < dist[j]:
                    target[m], value[m], source[m] = j, candidate, current[i]
                    m += 1
        for q in range(m):
            dist[target[q]] = min(dist[target[q]], value[q])
        won = np.empty(m, dtype=np.intp)
        w = 0
        for q in range(m):
            if dist[target[q]] == value[q]:
                parent[target[q]] = source[q]
                won[w] = target[q]
                w += 1
        for i in range(count):
            queued[current[i]] = False
        size = len(rest)
        frontier[:size] = waiting[:size]
        last = -1
        for f in np.sort(won[:w]):  # new frontier cells in index order, once each
            if f != last and not queued[f]:
                queued[f] = True
                frontier[size] = f
                size += 1
            last = f
    for i in range(n):
        if not free[i]:
            dist[i] = np.inf
    return dist, parent


def _extend(dist: np.ndarray, parent: np.ndarray, band: np.ndarray, steps: int, row: int) -> None:
    """Give the ``band`` cells within ``steps`` steps of reached cells a distance and parent
    (in place): nearest reached neighbour plus the step (first step on a tie), relaxed
    ``steps`` times, each pass reading the distances as they were at its start."""
    offsets, lengths = _offsets(row)
    _relax(dist, parent, np.flatnonzero(band.ravel()), steps, offsets, lengths)


@nb.njit(cache=True)
def _relax(
    dist: np.ndarray,
    parent: np.ndarray,
    targets: np.ndarray,
    steps: int,
    offsets: np.ndarray,
    lengths: np.ndarray,
) -> None:
    value = np.empty(len(targets))
    best = np.empty(len(targets), dtype=np.intp)
    for _ in range(steps):
        for i in range(len(targets)):
            value[i], best[i] = dist[targets[i] - offsets[0]] + lengths[0], 0
            for k in range(1, len(offsets)):
                candidate = dist[targets[i] - offsets[k]] + lengths[k]
                if candidate < value[i]:
                    value[i], best[i] = candidate, k
        for i in range(len(targets)):
            if value[i] < dist[targets[i]]:
                dist[targets[i]] = value[i]
                parent[targets[i]] = targets[i] - offsets[best[i]]


@nb.njit(cache=True)
def _bilinear(
    distances: np.ndarray, resolution: float, points: np.ndarray, out: np.ndarray
) -> None:
    """Bilinear interpolation of `distances` over the reachable (finite) corners only."""
    ny, nx = distances.shape
    for p in range(len(points)):
        u = points[p, 0] / resolution - 0.5
        v = points[p, 1] / resolution - 0.5
        x0, y0 = math.floor(u), math.floor(v)
        fx, fy = u - x0, v - y0
        total = weight = 0.0
        for dy in range(2):
            for dx in range(2):
                cy, cx = int(y0) + dy, int(x0) + dx
                if 0 <= cx < nx and 0 <= cy < ny and math.isfinite(distances[cy, cx]):
                    w = (fx if dx else 1.0 - fx) * (fy if dy else 1.0 - fy)
                    total += w * distances[cy, cx]
                    weight += w
        out[p] = total / weight if weight > 1e-12 else math.inf


@nb.njit(cache=True)
def _bilinear_each(
    stack: np.ndarray, resolution: float, which: np.ndarray, points: np.ndarray, out: np.ndarray
) -> None:
    """`_bilinear` of field `which[n]` of `stack` (F, ny, nx) at `points[n]`, for each n."""
    for n in range(points.shape[0]):
        _bilinear(stack[which[n]], resolution, points[n : n + 1], out[n : n + 1])


@dataclass(frozen=True, eq=False)
class DistanceField:
    """Geodesic distance to ``goal`` over a :class:`NavGrid`, from :meth:`NavGrid.distance_field`.

    Its arrays are flat over the grid padded by one blocked cell all round (as the wavefront
    ran); :attr:`distances` is the unpadded view.
    """

    grid: NavGrid
    goal: np.ndarray
    _padded_distances: np.ndarray
    _parent: np.ndarray

    @property
    def distances(self) -> np.ndarray:
        """``(ny, nx)`` metres per cell; ``inf`` where the goal cannot be reached."""
        ny, nx = self.grid.shape
        return self._padded_distances.reshape(ny + 2, nx + 2)[1:-1, 1:-1]

    def _padded(self, iy: np.ndarray, ix: np.ndarray) -> np.ndarray:
        return (iy + 1) * (self.grid.shape[1] + 2) + ix + 1

    def _unpad(self, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        iy, ix = np.divmod(flat, self.grid.shape[1] + 2)
        return iy - 1, ix - 1

    def distance_at(self, xy: npt.ArrayLike) -> np.ndarray:
        """Geodesic distance, m, at points ``(..., 2)``: bilinear between the four nearest cell
        centres, using the reachable ones only; ``inf`` where none is reachable or outside.

        Compiled, because an env asks it every step for its progress reward."""
        p = np.asarray(xy, dtype=np.float64)
        flat = np.ascontiguousarray(p.reshape(-1, 2))
        out = np.empty(len(flat))
        _bilinear(self.distances, float(self.grid.resolution), flat, out)
        return out.reshape(p.shape[:-1])

    def direction_at(self, xy: npt.ArrayLike, *, lookahead: float = 0.5) -> np.ndarray:
        """Unit vectors ``(..., 2)`` from each point towards the geodesic path ``lookahead`` m
        ahead of its cell (the goal itself when closer): steepest descent, smoothed so an expert
        following it does not zig-zag between the 8 grid directions (a point inside a wall's
        thickness points out of it). Zero where unreachable or at the goal."""
        p = np.asarray(xy, dtype=np.float64)
        iy, ix, inside = self.grid.cell_of(p)
        flat = self._padded(iy, ix)
        # A point inside a wall's thickness (where no body fits) starts from its best neighbour,
        # so it is led back out rather than left without a direction.
        offsets = _offsets(self.grid.shape[1] + 2)[0]
        around = flat[..., None] + offsets
        best = np.take_along_axis(
            around, self._padded_distances[around].argmin(axis=-1)[..., None], axis=-1
        )[..., 0]
        flat = np.where(np.isfinite(self._padded_distances[flat]), flat, best)
        reachable = inside & np.isfinite(self._padded_distances[flat])
        for _ in range(max(1, round(lookahead / self.grid.resolution))):
            flat = np.where(reachable, self._parent[flat], flat)
        target = self.grid.cell_centres(*self._unpad(flat))
        goal_cell = self._padded(*self.grid.cell_of(self.goal)[:2])
        target = np.where((flat == goal_cell)[..., None], self.goal, target)
        step = target - p
        norm = np.linalg.norm(step, axis=-1, keepdims=True)
        ok = reachable[..., None] & (norm > 1e-9)
        return np.where(ok, step / np.where(ok, norm, 1.0), 0.0)

    def path(self, start_xy: npt.ArrayLike) -> np.ndarray:
        """``(P, 2)`` cell centres along the geodesic from ``start_xy``'s cell to the goal's
        (distances strictly decrease along it). Raises ValueError where the goal is not
        reachable from ``start_xy``."""
        iy, ix, inside = self.grid.cell_of(np.asarray(start_xy, dtype=np.float64).reshape(2))
        if not (bool(inside) and math.isfinite(float(self.distances[iy, ix]))):
            raise ValueError(
                f"path: the goal {self.goal.tolist()} is not reachable from "
                f"{np.asarray(start_xy).tolist()} for clearance {self.grid.clearance} m"
            )
        cells = [int(self._padded(iy, ix))]
        while self._parent[cells[-1]] != cells[-1]:
            cells.append(int(self._parent[cells[-1]]))
        return self.grid.cell_centres(*self._unpad(np.array(cells, dtype=np.intp)))


@dataclass(frozen=True, eq=False)
class DistanceFields:
    """Several goals' :class:`DistanceField` on one grid, stacked, so that each of several
    robots (one goal each) gets its own field's distance in one compiled call."""

    resolution: float
    stack: np.ndarray  # (F, ny, nx): each field's `distances`

    @classmethod
    def of(cls, fields: Sequence[DistanceField]) -> DistanceFields:
        """The fields, all of one grid (the same layout), in order."""
        if len({(f.grid.shape, f.grid.resolution) for f in fields}) != 1:
            raise ValueError("DistanceFields needs one or more fields on the same grid")
        return cls(float(fields[0].grid.resolution), np.stack([f.distances for f in fields]))

    def distance_at(self, which: npt.ArrayLike, points: npt.ArrayLike) -> np.ndarray:
        """Field ``which[n]``'s :meth:`DistanceField.distance_at` of ``points[n]`` (N, 2): (N,)."""
        which = np.asarray(which, dtype=np.int64)
        flat = np.ascontiguousarray(points, dtype=np.float64).reshape(len(which), 2)
        out = np.empty(len(which))
        _bilinear_each(self.stack, self.resolution, which, flat, out)
        return out
