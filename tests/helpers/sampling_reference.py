"""The numpy versions of CrowdNav's geometry kernels before they were compiled: the references
that `navgrid.segment_distances`, `NavGrid.is_free` and the human sampler's `_visible`, `_away`
and start-cell masks must match bit for bit (so faster resets change no episode)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from evoplan_gym.envs.crowdnav.navgrid import NavGrid


def segment_distances(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    px, py = p[..., 0], p[..., 1]
    best = np.full(p.shape[:-1], np.inf)
    for x1, y1, x2, y2 in np.asarray(segments, dtype=np.float64).reshape(-1, 4):
        dx, dy = x2 - x1, y2 - y1
        t = np.clip(((px - x1) * dx + (py - y1) * dy) / max(dx * dx + dy * dy, 1e-12), 0.0, 1.0)
        np.minimum(best, (px - x1 - t * dx) ** 2 + (py - y1 - t * dy) ** 2, out=best)
    return np.sqrt(best)


def is_free(grid: NavGrid, xy: np.ndarray) -> np.ndarray:
    iy, ix, inside = grid.cell_of(xy)
    return np.asarray(grid.free[iy, ix] & inside)


def visible(grid: NavGrid, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(b - a, axis=-1)
    steps = np.ceil(length / (0.5 * grid.resolution)).astype(np.intp)[:, None]
    j = np.arange(int(steps.max(initial=0)) + 1)[None, :]
    t = (np.minimum(j, steps) / np.maximum(steps, 1))[..., None]
    return np.asarray(is_free(grid, a[:, None, :] + t * (b - a)[:, None, :]).all(axis=1))


def away(points: np.ndarray, others: Sequence[tuple[float, float]], spacing: float) -> np.ndarray:
    if not others:
        return np.ones(len(points), dtype=bool)
    gap = np.linalg.norm(points[:, None, :] - np.asarray(others)[None, :, :], axis=-1)
    return np.asarray(gap.min(axis=1) >= spacing)


def start_cells(
    grid: NavGrid, start: np.ndarray, goal: np.ndarray, constants: tuple[float, float, float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """The sampler's walk and idle cells: (start away, goal away, stand clearance, idle away)."""
    start_away, goal_away, stand_clearance, idle_away = constants
    centres = np.round(grid.cell_centres(*np.nonzero(grid.free)), 2)
    ok = (np.linalg.norm(centres - start, axis=1) >= start_away) & (
        np.linalg.norm(centres - goal, axis=1) >= goal_away
    )
    walk = centres[ok]
    roomy = grid.clearance_at(walk) >= stand_clearance
    idle = np.linalg.norm(walk - goal, axis=1) >= idle_away
    return walk, walk[roomy & idle]


def first_leg(grid: NavGrid, origin: np.ndarray, candidates: np.ndarray, reach) -> int:
    """The index `_HumanSampler._legs` picked: the first candidate in reach and visible."""
    length = np.linalg.norm(candidates - origin, axis=1)
    index = np.flatnonzero((length >= reach[0]) & (length <= reach[1]))
    ok = np.flatnonzero(visible(grid, np.broadcast_to(origin, (len(index), 2)), candidates[index]))
    return int(index[ok[0]]) if ok.size else -1


def first_crossing(
    grid: NavGrid,
    starts: np.ndarray,
    ends: np.ndarray,
    robot_start: np.ndarray,
    goal: np.ndarray,
    others: Sequence[tuple[float, float]],
    constants: tuple[float, float, float],
) -> int:
    """The index `_HumanSampler.crossing` picked: (start away, goal away, spacing)."""
    start_away, goal_away, spacing = constants
    ok = (
        is_free(grid, starts)
        & is_free(grid, ends)
        & (np.linalg.norm(starts - robot_start, axis=1) >= start_away)
        & (np.linalg.norm(starts - goal, axis=1) >= goal_away)
        & away(starts, others, spacing)
        & visible(grid, starts, ends)
    )
    hits = np.flatnonzero(ok)
    return int(hits[0]) if hits.size else -1
