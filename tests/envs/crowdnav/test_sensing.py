"""Signals and rays of `evoplan_gym.envs.crowdnav.sensing` against brute-force geometric
references."""

from __future__ import annotations

import numpy as np
import pytest

from evoplan_gym.envs.crowdnav.sensing import (
    KINEMATIC_SIGNALS,
    SIGNAL_NAMES,
    SensorConfig,
    StaticScene,
)

ROBOT_R, WALL_R = 0.25, 0.05
BOX = np.array([[0, 0, 10, 0], [10, 0, 10, 8], [10, 8, 0, 8], [0, 8, 0, 0], [4, 3, 6, 5]], float)


def scene(segments: np.ndarray = BOX) -> StaticScene:
    return StaticScene(segments, wall_radius=WALL_R, robot_radius=ROBOT_R, sensing=SensorConfig())


def dense_points(sc: StaticScene, n: int = 4001) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[None, :, None]
    start = np.stack([sc.ax, sc.ay], axis=1)[:, None, :]
    delta = np.stack([sc.dx, sc.dy], axis=1)[:, None, :]
    return (start + t * delta).reshape(-1, 2)


def segment_distance(points: np.ndarray, segments: np.ndarray = BOX) -> np.ndarray:
    """Distance of each point (P, 2) to the nearest segment centre line (closest-point formula)."""
    a, b = segments[:, None, :2], segments[:, None, 2:]
    d = b - a
    t = np.clip(((points[None] - a) * d).sum(-1) / (d * d).sum(-1), 0.0, 1.0)
    return np.hypot(*(points[None] - (a + t[..., None] * d)).transpose(2, 0, 1)).min(axis=0)


def random_scene(seed: int) -> tuple[np.ndarray, float, float, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    while True:
        pos = rng.uniform([0.6, 0.6], [9.4, 7.4])
        if segment_distance(pos[None])[0] > ROBOT_R + WALL_R + 0.05:
            break
    humans = rng.uniform([0.5, 0.5], [9.5, 7.5], size=(6, 2))
    vel = rng.normal(0.0, 0.8, size=(6, 2))
    radius = rng.uniform(0.2, 0.3, size=6)
    return pos, float(rng.uniform(-np.pi, np.pi)), float(rng.uniform(0.0, 1.2)), humans, vel, radius


def bearing(points: np.ndarray, pos: np.ndarray, yaw: float) -> np.ndarray:
    rel = points - pos
    return (np.arctan2(rel[:, 1], rel[:, 0]) - yaw + np.pi) % (2 * np.pi) - np.pi


SECTORS = {"front": (-45, 45), "left": (45, 135), "right": (-135, -45)}


@pytest.mark.parametrize("seed", range(12))
def test_wall_sector_clearances_match_dense_sampling(seed: int) -> None:
    sc = scene()
    pos, yaw, speed, *_ = random_scene(seed)
    none = np.zeros((1, 0, 2))
    out = sc.signals(pos[None], np.array([yaw]), np.array([speed]), none, none, np.zeros(0))
    pts = dense_points(sc)
    dist = np.hypot(*(pts - pos).T) - ROBOT_R - WALL_R
    ang = np.degrees(bearing(pts, pos, yaw))
    for name, (lo, hi) in SECTORS.items():
        inside = (ang >= lo) & (ang <= hi)
        ref = min(dist[inside].min(initial=5.0), 5.0)
        assert out[f"{name}_clearance"][0] == pytest.approx(ref, abs=5e-3), name
    rear = np.abs(ang) >= 135
    assert out["rear_clearance"][0] == pytest.approx(min(dist[rear].min(), 5.0), abs=5e-3)
    assert out["min_clearance"][0] == pytest.approx(min(dist.min(), 5.0), abs=1e-9 + 5e-3)
    assert out["front_obstacle_clearance"][0] == out["front_clearance"][0]


@pytest.mark.parametrize("seed", range(12))
def test_ttc_matches_marching_along_the_motion(seed: int) -> None:
    sc = scene()
    pos, yaw, speed, humans, vel, radius = random_scene(seed)
    speed = max(speed, 0.3)
    out = sc.signals(pos[None], np.array([yaw]), np.array([speed]), humans[None], vel[None], radius)
    heading = np.array([np.cos(yaw), np.sin(yaw)])
    times = np.linspace(0.0, 10.0, 4001)
    robot = pos + times[:, None] * speed * heading
    gap = segment_distance(robot) - ROBOT_R - WALL_R
    wall_ttc = times[np.argmax(gap <= 0)] if (gap <= 0).any() else 10.0
    moved = humans[None] + times[:, None, None] * vel[None]
    ped_gap = np.hypot(*(moved - robot[:, None]).transpose(2, 0, 1)) - radius - ROBOT_R
    hit = (ped_gap <= 0).any(axis=1)
    ped_ttc = times[np.argmax(hit)] if hit.any() else 10.0
    assert out["ped_ttc"][0] == pytest.approx(ped_ttc, abs=3e-3)
    assert out["ttc"][0] == pytest.approx(min(wall_ttc, ped_ttc), abs=1e-2)


def test_human_signals_by_hand() -> None:
    sc = scene()
    pos, yaw = np.array([[2.0, 4.0]]), np.array([0.0])
    humans = np.array([[[4.0, 4.0], [2.0, 6.0], [2.0, 1.0]]])  # ahead, left, right
    vel = np.array([[[-1.0, 0.0], [0.0, 0.0], [0.0, 0.0]]])
    radius = np.array([0.25, 0.25, 0.25])
    out = sc.signals(pos, yaw, np.array([1.0]), humans, vel, radius)
    assert out["front_ped_clearance"][0] == pytest.approx(2.0 - 0.5)
    assert out["ped_clearance"][0] == pytest.approx(1.5)
    assert out["left_clearance"][0] == pytest.approx(1.5)  # wall at y=8 is 3.7 m away
    assert out["right_clearance"][0] == pytest.approx(min(2.5, 4.0 - 0.3))
    assert out["crowd_count"][0] == 3.0
    assert out["ped_approach_rate"][0] == pytest.approx(2.0)  # 1 m/s each, head-on
    assert out["ped_ttc"][0] == pytest.approx(1.5 / 2.0)


def test_nothing_in_range_reads_the_caps() -> None:
    sc = scene(np.array([[100.0, 100.0, 101.0, 100.0]]))
    none = np.zeros((1, 0, 2))
    out = sc.signals(np.zeros((1, 2)), np.zeros(1), np.zeros(1), none, none, np.zeros(0))
    for name in SIGNAL_NAMES:
        if name in KINEMATIC_SIGNALS:
            continue
        value = out[name][0]
        assert np.isfinite(value), name
    assert out["min_clearance"][0] == 5.0 and out["ttc"][0] == 10.0 and out["crowd_count"][0] == 0


def test_rays_match_marching() -> None:
    sc = scene()
    pos, yaw, _, humans, _, radius = random_scene(3)
    walls, peds = sc.rays(pos, yaw, humans, radius)
    assert walls.shape == peds.shape == (32,)
    steps = np.linspace(0.0, 6.0, 6001)
    for i, angle in enumerate(yaw + sc.ray_angles):
        ray = pos + steps[:, None] * np.array([np.cos(angle), np.sin(angle)])
        # Readings treat a wall as its centre line moved towards the robot by its half-thickness.
        near = segment_distance(ray) <= 1e-3
        ref = steps[np.argmax(near)] - ROBOT_R - WALL_R if near.any() else 5.0
        assert walls[i] == pytest.approx(min(ref, 5.0), abs=5e-3)
        in_human = (np.hypot(*(humans[None] - ray[:, None]).transpose(2, 0, 1)) <= radius).any(1)
        ref = steps[np.argmax(in_human)] - ROBOT_R if in_human.any() else 5.0
        assert peds[i] == pytest.approx(np.clip(ref, 0.0, 5.0), abs=5e-3)


def test_batch_rows_equal_single_rows() -> None:
    sc = scene()
    rows = [random_scene(seed) for seed in range(5)]
    pos = np.stack([r[0] for r in rows])
    yaw = np.array([r[1] for r in rows])
    speed = np.array([r[2] for r in rows])
    humans = np.stack([r[3] for r in rows])
    vel = np.stack([r[4] for r in rows])
    radius = rows[0][5]
    batch = sc.signals(pos, yaw, speed, humans, vel, radius)
    for i in range(5):
        one = sc.signals(
            pos[i : i + 1],
            yaw[i : i + 1],
            speed[i : i + 1],
            humans[i : i + 1],
            vel[i : i + 1],
            radius,
        )
        for name, value in one.items():
            assert batch[name][i] == value[0], name


def test_degenerate_segment_is_rejected() -> None:
    with pytest.raises(ValueError, match="distinct end points"):
        scene(np.array([[1.0, 1.0, 1.0, 1.0]]))
