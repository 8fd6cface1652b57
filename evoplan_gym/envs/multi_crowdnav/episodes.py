"""Multi-robot episodes: a shipped CrowdNav episode plus seeded starts and goals for more robots.

Robot 0 keeps the CrowdNav episode's own start and goal (and its humans, so the crossing humans
are still timed for it); robots 1..N-1 get starts and goals drawn from the episode's seed on the
same navigation grid, by the rules the CrowdNav episodes follow: cell centres at least 0.6 m
from every wall surface, goals 5-20 m away along the grid, starts 1.5 m apart and 1.55 m from
every human's start, goals 1 m apart and 1 m from every human's start. Nothing is shipped: the
draw is a pure function of (episode, number of robots, humans), so the list of a split is its
CrowdNav list, episode for episode.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from evoplan_gym.envs.crowdnav.episodes import Episode, HumanScript, world

__all__ = ["MultiEpisode", "multi_episode"]

_SALT = 19  # keeps the robots' draws apart from every other use of the episode seed
_WALL_CLEARANCE = 0.6  # m, start and goal cells from any segment surface (as CrowdNav)
_GEODESIC_RANGE = (5.0, 20.0)  # m, start to goal along the grid (as CrowdNav)
_START_SPACING = 1.5  # m, between robot starts, centre to centre
_HUMAN_AWAY = 1.55  # m, a robot start to any human start (as CrowdNav)
_GOAL_SPACING = 1.0  # m, between goals, and a goal to any human start or robot start
_ATTEMPTS = 64


@dataclass(frozen=True)
class MultiEpisode:
    """One multi-robot task: the CrowdNav ``episode`` (layout, humans, robot 0) and every
    robot's ``starts`` ``(x, y, yaw)`` and ``goals`` ``(x, y)``."""

    episode: Episode
    starts: tuple[tuple[float, float, float], ...]
    goals: tuple[tuple[float, float], ...]

    @property
    def episode_id(self) -> str:
        return self.episode.episode_id


def _far(points: np.ndarray, others: Sequence[Sequence[float]], spacing: float) -> np.ndarray:
    if not others:
        return np.ones(len(points), dtype=bool)
    gap = np.linalg.norm(points[:, None, :] - np.asarray(others)[None, :, :2], axis=-1)
    return np.asarray(gap.min(axis=1) >= spacing)


@functools.lru_cache(maxsize=512)
def multi_episode(
    episode: Episode, num_robots: int, humans: tuple[HumanScript, ...]
) -> MultiEpisode:
    """The starts and goals of ``num_robots`` robots on ``episode`` with these ``humans``.

    :raises ValueError: the layout has no room for that many robots (after 64 draws each).
    """
    if num_robots < 1:
        raise ValueError(f"num_robots must be >= 1, got {num_robots}")
    rng = np.random.default_rng([episode.seed, _SALT, num_robots])
    grid = world(episode.layout_id, episode.layout_seed)[1]
    roomy = grid.free & (grid.surface_distance >= _WALL_CLEARANCE)
    cells = np.round(grid.cell_centres(*np.nonzero(roomy)), 2)
    people = [h.start for h in humans]
    starts: list[tuple[float, float, float]] = [episode.start]
    goals: list[tuple[float, float]] = [episode.goal]
    lo, hi = _GEODESIC_RANGE
    for robot in range(1, num_robots):
        for _ in range(_ATTEMPTS):
            ok = (
                _far(cells, [s[:2] for s in starts], _START_SPACING)
                & _far(cells, people, _HUMAN_AWAY)
                & _far(cells, list(goals), _GOAL_SPACING)
            )
            if not ok.any():
                break
            start = cells[np.flatnonzero(ok)[rng.integers(ok.sum())]]
            distances = grid.distance_field(start).distance_at(cells)
            fit = (
                (distances >= lo)
                & (distances <= hi)
                & _far(cells, list(goals), _GOAL_SPACING)
                & _far(cells, people, _GOAL_SPACING)
                & _far(cells, [s[:2] for s in starts], _GOAL_SPACING)
            )
            if fit.any():
                goal = cells[np.flatnonzero(fit)[rng.integers(fit.sum())]]
                yaw = round(float(rng.uniform(-math.pi, math.pi)), 3)
                starts.append((float(start[0]), float(start[1]), yaw))
                goals.append((float(goal[0]), float(goal[1])))
                break
        else:
            raise ValueError(
                f"{episode.episode_id}: found no start and goal for robot {robot} of "
                f"{num_robots}; use fewer robots (num_robots) or fewer humans (num_humans)"
            )
        if len(starts) <= robot:
            raise ValueError(
                f"{episode.episode_id}: no room for robot {robot} of {num_robots}; use fewer "
                "robots (num_robots) or fewer humans (num_humans)"
            )
    return MultiEpisode(episode, tuple(starts), tuple(goals))
