"""The compiled geometry behind layouts and human sampling gives the numpy versions' results bit
for bit, so faster resets (new layouts, resized crowds) change no episode."""

from __future__ import annotations

import numpy as np
import pytest

from evoplan_gym.envs.crowdnav import env as env_module
from evoplan_gym.envs.crowdnav import episode_generation as generation
from evoplan_gym.envs.crowdnav.episodes import load_split, world
from evoplan_gym.envs.crowdnav.navgrid import segment_distances
from tests.helpers import sampling_reference as reference

CONSTANTS = (
    generation._HUMAN_START_AWAY,
    generation._HUMAN_GOAL_AWAY,
    generation._STAND_CLEARANCE,
    generation._IDLE_GOAL_AWAY,
)

CROSSING = (generation._HUMAN_START_AWAY, generation._HUMAN_GOAL_AWAY, generation._HUMAN_SPACING)


def grids() -> list:
    episodes = load_split("val_unseen")
    picked = [episodes[i] for i in episodes.ids[:: len(episodes.ids) // 4][:4]]
    return [(e, *world(e.layout_id, e.layout_seed)) for e in picked]


@pytest.mark.parametrize("seed", [0, 1])
def test_segment_distances_and_free_cells(seed):
    rng = np.random.default_rng(seed)
    for _, layout, grid in grids():
        # points anywhere, on cell centres and on rounded cell edges (the ties of floor)
        points = np.concatenate(
            [
                rng.uniform(-1.0, layout.width + 1.0, size=(2000, 2)),
                np.round(rng.integers(0, 200, size=(500, 2)) * grid.resolution, 2),
            ]
        )
        got = segment_distances(points, layout.segments)
        np.testing.assert_array_equal(got, reference.segment_distances(points, layout.segments))
        np.testing.assert_array_equal(grid.is_free(points), reference.is_free(grid, points))
    assert segment_distances(np.zeros((3, 4, 2)), [[0.0, 1.0, 2.0, 3.0]]).shape == (3, 4)
    assert np.isinf(segment_distances([1.0, 2.0], np.zeros((0, 4))))


def test_legs_spacing_and_start_cells():
    rng = np.random.default_rng(2)
    for episode, layout, grid in grids():
        a = np.round(rng.uniform(0.0, layout.width, size=(400, 2)), 2)
        b = np.round(a + rng.uniform(-8.0, 8.0, size=a.shape), 2)
        b[:20] = a[:20]  # zero-length legs
        np.testing.assert_array_equal(
            generation._visible(grid, a, b), reference.visible(grid, a, b)
        )
        others = [tuple(p) for p in np.round(rng.uniform(0.0, layout.width, size=(30, 2)), 2)]
        for spacing in (0.8, 0.7):
            np.testing.assert_array_equal(
                generation._away(a, others, spacing), reference.away(a, others, spacing)
            )
        np.testing.assert_array_equal(generation._away(a, [], 0.8), reference.away(a, [], 0.8))
        start, goal = np.array(episode.start[:2]), np.array(episode.goal)
        for k in range(0, 400, 16):  # 25 draws of 16 candidates, as the sampler makes them
            for reach in ((1.5, 4.0), (2.0, 8.0)):
                got = generation._first_leg(grid.free, grid.resolution, a[k], b[k : k + 16], *reach)
                assert got == reference.first_leg(grid, a[k], b[k : k + 16], reach)
            starts, ends = a[k : k + 16], b[k : k + 16]
            for crowd in ([], others):
                got = generation._first_crossing(
                    grid.free,
                    grid.resolution,
                    starts,
                    ends,
                    start,
                    goal,
                    np.array(crowd, dtype=np.float64).reshape(-1, 2),
                )
                assert got == reference.first_crossing(
                    grid, starts, ends, start, goal, crowd, CROSSING
                )
        centres, clearance = generation._free_cells(grid)
        walk, idle = generation._walk_and_idle(centres, clearance, start, goal)
        want_walk, want_idle = reference.start_cells(grid, start, goal, CONSTANTS)
        np.testing.assert_array_equal(centres[walk], want_walk)
        np.testing.assert_array_equal(centres[idle], want_idle)


def test_resized_crowd_on_the_envs_cached_path_is_resize_humans():
    episodes = load_split("train")
    for episode_id in episodes.ids[:: len(episodes.ids) // 3][:3]:
        episode = episodes[episode_id]
        for count in (3, 30):
            assert env_module._resized_humans(episode, count) == generation.resize_humans(
                episode, count
            )
