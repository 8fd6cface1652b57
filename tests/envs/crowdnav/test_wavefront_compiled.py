"""The compiled geodesic wavefront gives the vectorised one's fields bit for bit (distances and
parents, ties included), so faster resets change no episode."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evoplan_gym.envs.crowdnav import navgrid
from evoplan_gym.envs.crowdnav.episodes import load_split, world
from tests.helpers import wavefront_reference as reference


def reference_field(grid: navgrid.NavGrid, goal) -> tuple[np.ndarray, np.ndarray]:
    """`NavGrid.distance_field`'s arrays, computed with the reference wavefront."""
    iy, ix, _ = grid.cell_of(np.asarray(goal))
    ny, nx = grid.shape
    pad_free = np.zeros((ny + 2, nx + 2), dtype=bool)
    pad_free[1:-1, 1:-1] = grid.free
    pad_open = np.zeros_like(pad_free)
    pad_open[1:-1, 1:-1] = grid.surface_distance > 0.5 * grid.resolution
    dist, parent = reference._wavefront(pad_free, int((iy + 1) * (nx + 2) + ix + 1))
    steps = math.ceil(grid.clearance / grid.resolution) + 1
    reference._extend(dist, parent, pad_open & ~pad_free, steps, nx + 2)
    return dist * grid.resolution, parent


@pytest.mark.parametrize("split", ["train", "val_unseen"])
def test_fields_of_shipped_episodes_are_bit_identical(split):
    episodes = load_split(split)
    for episode_id in episodes.ids[:: len(episodes.ids) // 6][:6]:  # spread over the split
        episode = episodes[episode_id]
        grid = world(episode.layout_id, episode.layout_seed)[1]
        field = grid.distance_field(episode.goal)
        dist, parent = reference_field(grid, episode.goal)
        np.testing.assert_array_equal(field._padded_distances, dist)
        np.testing.assert_array_equal(field._parent, parent)


def test_open_grid_ties_break_as_before():
    """An empty room: many equal-length paths, so every parent is a tie broken by order."""
    free = np.ones((40, 55), dtype=bool)
    surface = np.full(free.shape, 5.0)
    grid = navgrid.NavGrid(0.3, 0.1, 5.5, 4.0, surface, free)
    for goal in ([0.05, 0.05], [2.75, 2.0], [5.45, 3.95], [1.23, 3.07]):
        field = grid.distance_field(goal)
        dist, parent = reference_field(grid, goal)
        np.testing.assert_array_equal(field._padded_distances, dist)
        np.testing.assert_array_equal(field._parent, parent)
