"""Seeded layouts and the navigation grid: determinism, reachability, exact geodesics."""

import pickle
import time

import numpy as np
import pytest

from evoplan_gym.envs.crowdnav.layout import SEGMENT_BUDGET, WALL_RADIUS, Layout, generate_layout
from evoplan_gym.envs.crowdnav.navgrid import DistanceFields, NavGrid, segment_distances

SEEDS = range(40)
CLEARANCE = 0.3


@pytest.fixture(scope="module")
def layouts() -> list[Layout]:
    return [generate_layout(seed, f"test-{seed:04d}") for seed in SEEDS]


@pytest.fixture(scope="module")
def grids(layouts: list[Layout]) -> list[NavGrid]:
    return [NavGrid.from_layout(layout, clearance=CLEARANCE) for layout in layouts]


def _open_room(width: float = 10.0, height: float = 8.0) -> Layout:
    walls = [
        [0, 0, width, 0],
        [width, 0, width, height],
        [width, height, 0, height],
        [0, height, 0, 0],
    ]
    return Layout(
        "open",
        0,
        width,
        height,
        np.array(walls),
        np.zeros((0, 4)),
        np.array([[0, 0, width, height]]),
    )


def test_deterministic_per_seed(layouts: list[Layout]) -> None:
    for seed, layout in zip(SEEDS[:10], layouts, strict=False):
        again = generate_layout(seed, layout.layout_id)
        assert again == layout
        np.testing.assert_array_equal(again.segments, layout.segments)
    assert len({layout.geometry_hash() for layout in layouts}) == len(layouts)


def test_shape_and_budget(layouts: list[Layout]) -> None:
    for layout in layouts:
        assert 12.0 <= layout.width <= 20.0 and 10.0 <= layout.height <= 16.0
        assert 3 <= len(layout.rooms) <= 8
        sides = layout.rooms[:, 2:] - layout.rooms[:, :2]
        assert np.isclose(sides.prod(axis=1).sum(), layout.width * layout.height)  # they tile
        assert len(layout.segments) == len(layout.walls) + 4 * len(layout.furniture)
        assert len(layout.segments) <= SEGMENT_BUDGET
        box = layout.furniture[:, 2:] - layout.furniture[:, :2]
        assert ((box >= 0.4 - 1e-9) & (box <= 1.5 + 1e-9)).all()
    corridors = sum(
        bool((np.sort(r[:, 2:] - r[:, :2], axis=1)[:, 0] < 3.0).any())
        for r in (lay.rooms for lay in layouts)
    )
    assert corridors >= 5  # the corridor style occurs


def test_readonly_pickle_and_hash(layouts: list[Layout]) -> None:
    layout = layouts[3]
    for array in (layout.walls, layout.furniture, layout.rooms, layout.segments):
        assert not array.flags.writeable
    clone = pickle.loads(pickle.dumps(layout))
    assert clone == layout and hash(clone) == hash(layout)
    assert {layout: 1}[clone] == 1
    assert clone.geometry_hash() == layout.geometry_hash()


def test_every_room_reachable_and_furniture_never_disconnects(
    layouts: list[Layout], grids: list[NavGrid]
) -> None:
    for layout, grid in zip(layouts, grids, strict=True):
        free = np.argwhere(grid.free)
        field = grid.distance_field(grid.cell_centres(*free[len(free) // 2]))
        assert np.isfinite(field.distances[grid.free]).all(), layout.layout_id  # one component
        for x0, y0, x1, y1 in layout.rooms:
            xs = np.arange(x0 + 0.05, x1, 0.1)
            ys = np.arange(y0 + 0.05, y1, 0.1)
            points = np.stack(np.meshgrid(xs, ys), axis=-1)
            assert grid.is_free(points).any(), (layout.layout_id, (x0, y0, x1, y1))


def test_free_cells_respect_clearance(layouts: list[Layout], grids: list[NavGrid]) -> None:
    layout, grid = layouts[5], grids[5]
    centres = grid.cell_centres(*np.nonzero(grid.free))
    assert (segment_distances(centres, layout.segments) >= CLEARANCE + WALL_RADIUS - 1e-9).all()
    for x0, y0, x1, y1 in layout.furniture:  # nothing free inside a box
        inside = (
            (centres[:, 0] > x0)
            & (centres[:, 0] < x1)
            & (centres[:, 1] > y0)
            & (centres[:, 1] < y1)
        )
        assert not inside.any()
    assert not grid.is_free(np.array([[-1.0, 1.0], [layout.width + 1, 1.0]])).any()


def test_geodesic_is_exact_octile_distance_in_an_open_room() -> None:
    grid = NavGrid.from_layout(_open_room(), clearance=0.25)
    field = grid.distance_field([5.05, 4.05])
    iy, ix = np.nonzero(grid.free)
    dx, dy = np.abs(ix - 50), np.abs(iy - 40)
    octile = (np.maximum(dx, dy) + (np.sqrt(2) - 1) * np.minimum(dx, dy)) * 0.1
    np.testing.assert_allclose(field.distances[iy, ix], octile, atol=1e-9)
    assert field.distance_at(np.array([5.05, 4.05])) == pytest.approx(0.0)
    assert np.isinf(field.distance_at(np.array([-3.0, 4.0])))


def test_path_is_monotone_and_direction_leads_to_goal(
    layouts: list[Layout], grids: list[NavGrid]
) -> None:
    rng = np.random.default_rng(0)
    for grid in grids[:12]:
        free = np.argwhere(grid.free)
        goal = grid.cell_centres(*free[rng.integers(len(free))])
        field = grid.distance_field(goal)
        starts = grid.cell_centres(*free[rng.integers(len(free), size=30)].T)
        path = field.path(starts[0])
        along = field.distance_at(path)
        assert (np.diff(along) < 0).all() and along[-1] == pytest.approx(0.0, abs=1e-9)
        assert np.linalg.norm(path[-1] - goal) < 0.1
        # A privileged expert stepping 5 cm along direction_at reaches the goal from anywhere.
        position = starts.copy()
        budget = int(field.distance_at(starts).max() / 0.05 * 1.3) + 20
        for _ in range(budget):
            position = position + 0.05 * field.direction_at(position)
        assert (np.linalg.norm(position - goal, axis=1) < 0.1).all()
        unit = np.linalg.norm(field.direction_at(starts), axis=1)
        np.testing.assert_allclose(unit[np.linalg.norm(starts - goal, axis=1) > 0.1], 1.0)


def test_band_beside_walls_has_a_finite_distance_and_a_way_back(grids: list[NavGrid]) -> None:
    """A robot pressed against a wall (centre 0.25-0.3 m from it) still gets guidance."""
    grid = NavGrid.from_layout(_open_room(), clearance=CLEARANCE)
    field = grid.distance_field([5.05, 4.05])
    near_wall = np.array([[0.32, 4.0], [9.7, 0.31]]) - [0.04, -0.02]
    assert not grid.is_free(near_wall).any()
    assert np.isfinite(field.distance_at(near_wall)).all()
    step = field.direction_at(near_wall)
    assert (np.einsum("ij,ij->i", step, np.array([5.05, 4.05]) - near_wall) > 0).all()


def test_errors_and_unreachable(grids: list[NavGrid]) -> None:
    grid = grids[0]
    with pytest.raises(ValueError, match="not in free space"):
        grid.distance_field([0.01, 0.01])
    with pytest.raises(ValueError, match="clearance must be"):
        NavGrid.from_layout(_open_room(), clearance=-1.0)
    field = grid.distance_field(grid.cell_centres(*np.argwhere(grid.free)[0]))
    with pytest.raises(ValueError, match="not reachable"):
        field.path([-5.0, -5.0])
    assert (field.direction_at(np.array([[-5.0, -5.0]])) == 0).all()


def test_distance_field_is_fast(grids: list[NavGrid]) -> None:
    grid = max(grids, key=lambda g: g.free.sum())
    goal = grid.cell_centres(*np.argwhere(grid.free)[0])
    grid.distance_field(goal)
    timings = []
    for _ in range(5):
        begin = time.perf_counter()
        grid.distance_field(goal)
        timings.append(time.perf_counter() - begin)
    assert min(timings) < 0.06  # ~10 ms on a laptop core; generous for loaded CI machines


def test_stacked_fields_give_each_fields_own_distance(grids: list[NavGrid]) -> None:
    """DistanceFields: field which[n] at points[n], as that DistanceField says, inf included."""
    grid = grids[2]
    free = np.argwhere(grid.free)
    rng = np.random.default_rng(0)
    goals = [grid.cell_centres(*free[i]) for i in rng.choice(len(free), 3, replace=False)]
    fields = [grid.distance_field(goal) for goal in goals]
    stacked = DistanceFields.of(fields)
    points = rng.uniform(-1.0, max(grid.shape) * grid.resolution + 1.0, (40, 2))  # some outside
    which = rng.integers(0, 3, 40)
    want = [float(fields[w].distance_at(point)) for w, point in zip(which, points, strict=True)]
    assert stacked.distance_at(which, points).tolist() == want
    assert not np.isfinite(want).all()  # points off the grid read inf on both paths
    with pytest.raises(ValueError, match="one or more fields on the same grid"):
        DistanceFields.of([])
