"""The numba kernels of sensing and pedestrians against the numpy code they replaced."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from evoplan_gym.envs.crowdnav.crowd import Crowd, SocialForceParams
from evoplan_gym.envs.crowdnav.sensing import (
    KINEMATIC_SIGNALS,
    SIGNAL_NAMES,
    SensorConfig,
    StaticScene,
)
from tests.helpers.crowd_reference import ReferenceCrowd
from tests.helpers.sensing_reference import ReferenceScene

TOL = dict(rtol=1e-12, atol=1e-12)
WORLD = [name for name in SIGNAL_NAMES if name not in KINEMATIC_SIGNALS]


def scenes(segments: np.ndarray, sensing: SensorConfig) -> tuple[StaticScene, ReferenceScene]:
    kwargs = dict(wall_radius=0.05, robot_radius=0.25, sensing=sensing)
    return StaticScene(segments, **kwargs), ReferenceScene(segments, **kwargs)


def random_world(rng: np.random.Generator, m: int, h: int, s: int = 40) -> tuple:
    """Segments in a 12 m square, M poses, and H humans per pose, some touching the robot."""
    segments = rng.uniform(0.0, 12.0, (s, 4))
    pos = rng.uniform(0.0, 12.0, (m, 2))
    yaw = rng.uniform(-10.0, 10.0, m)  # unwrapped headings, as integration leaves them
    speed = np.where(rng.random(m) < 0.2, 0.0, rng.uniform(0.0, 1.2, m))
    humans = pos[:, None] + rng.normal(0.0, 3.0, (m, h, 2))
    humans[:, : h // 5] = pos[:, None] + rng.normal(
        0.0, 0.3, (m, h // 5, 2)
    )  # close or overlapping
    vel = rng.normal(0.0, 0.8, (m, h, 2))
    radius = rng.uniform(0.2, 0.3, h)
    return segments, pos, yaw, speed, humans, vel, radius


def assert_signals_equal(scene: StaticScene, ref: ReferenceScene, *args: np.ndarray) -> None:
    got, want = scene.signals(*args), ref.signals(*args)
    assert list(got) == WORLD
    for name in WORLD:
        np.testing.assert_allclose(got[name], want[name], **TOL, err_msg=name)
        assert got[name].shape == (len(args[0]),) and np.isfinite(got[name]).all()


@pytest.mark.parametrize(("seed", "m", "h"), [(0, 1, 30), (1, 20, 30), (2, 7, 1), (3, 5, 0)])
def test_signals_equal_the_numpy_reference(seed: int, m: int, h: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(20):
        segments, *args = random_world(rng, m, h)
        assert_signals_equal(*scenes(segments, SensorConfig()), *args)


def test_signals_edge_cases_equal_the_reference() -> None:
    # Axis-aligned walls at yaw 0 and π/4: rays and wedge boundaries exactly parallel to them.
    box = np.array(
        [[0, 0, 10, 0], [10, 0, 10, 8], [10, 8, 0, 8], [0, 8, 0, 0], [4, 3, 6, 3]], float
    )
    sc, ref = scenes(box, SensorConfig())
    pos = np.array([[2.0, 4.0], [5.0, 3.2], [0.1, 4.0], [9.0, 7.0], [5.0, 3.0], [3.0, 3.0]])
    for yaw0 in (0.0, np.pi / 4, np.pi / 2):
        yaw = np.full(len(pos), yaw0)
        speed = np.array([0.0, 1.0, 0.5, 1e-12, 0.3, 1.0])
        humans = pos[:, None] + np.array([[1.0, 0.0], [0.0, 0.3], [-2.0, 2.0]])  # one touching
        vel = np.zeros_like(humans)
        assert_signals_equal(sc, ref, pos, yaw, speed, humans, vel, np.full(3, 0.25))
    out = sc.signals(pos, yaw, speed, humans, vel, np.full(3, 0.25))
    assert (out["ttc"][[1, 2, 4]] == 0.0).all() and (out["min_clearance"][[1, 2, 4]] <= 0).all()
    # Nothing in range reads the caps; no humans and no poses are fine.
    far, far_ref = scenes(np.array([[100.0, 100.0, 101.0, 100.0]]), SensorConfig())
    none = np.zeros((1, 0, 2))
    args = (np.zeros((1, 2)), np.zeros(1), np.ones(1), none, none, np.zeros(0))
    assert_signals_equal(far, far_ref, *args)
    assert far.signals(*args)["ttc"][0] == 10.0
    empty = far.signals(np.zeros((0, 2)), np.zeros(0), np.zeros(0), none[:0], none[:0], np.zeros(0))
    assert all(value.shape == (0,) for value in empty.values())


def test_a_scene_without_segments_reads_the_caps() -> None:
    sc = StaticScene(np.zeros((0, 4)), wall_radius=0.05, robot_radius=0.25, sensing=SensorConfig())
    none = np.zeros((1, 0, 2))
    out = sc.signals(np.zeros((1, 2)), np.zeros(1), np.ones(1), none, none, np.zeros(0))
    assert out["min_clearance"][0] == 5.0 and out["ttc"][0] == 10.0
    walls, humans = sc.rays(np.zeros(2), 0.0, np.zeros((0, 2)), np.zeros(0))
    assert (walls == 5.0).all() and (humans == 5.0).all()


def test_strided_and_broadcast_inputs_give_the_contiguous_results() -> None:
    # The env passes views of pymunk's (H + 1, 4) buffer and broadcasts of the humans.
    rng = np.random.default_rng(5)
    segments, pos, yaw, speed, humans, vel, radius = random_world(rng, 1, 12)
    sc, _ = scenes(segments, SensorConfig())
    bodies = np.concatenate([np.concatenate([humans[0], vel[0]], axis=1), np.zeros((1, 4))])
    views = sc.signals(pos, yaw, speed, bodies[None, :-1, :2], bodies[None, :-1, 2:], radius)
    plain = sc.signals(pos, yaw, speed, humans, vel, radius)
    wide = np.broadcast_to(vel, (3, 12, 2))
    many = sc.signals(np.repeat(pos, 3, 0), np.repeat(yaw, 3), np.repeat(speed, 3),
                      np.repeat(humans, 3, 0), wide, radius)  # fmt: skip
    for name in WORLD:
        assert views[name][0] == plain[name][0] == many[name][2], name
    with pytest.raises(ValueError, match="signals needs"):
        sc.signals(pos, yaw, speed, humans, vel, radius[:-1])
    with pytest.raises(ValueError, match="rays needs"):
        sc.rays(pos[0], 0.0, humans[0], radius[:-1])


@pytest.mark.parametrize(("seed", "num_rays", "h"), [(0, 32, 30), (1, 7, 0), (2, 1, 5)])
def test_rays_equal_the_numpy_reference(seed: int, num_rays: int, h: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(20):
        segments, pos, yaw, _, humans, _, radius = random_world(rng, 1, h)
        sc, ref = scenes(segments, SensorConfig(num_rays=num_rays))
        for got, want in zip(
            sc.rays(pos[0], float(yaw[0]), humans[0], radius),
            ref.rays(pos[0], float(yaw[0]), humans[0], radius),
            strict=True,
        ):
            np.testing.assert_allclose(got, want, **TOL)
    box = np.array([[0, 0, 10, 0], [10, 0, 10, 8], [10, 8, 0, 8], [0, 8, 0, 0]], float)
    sc, ref = scenes(box, SensorConfig())  # ray 0 at yaw 0 is parallel to two walls
    for got, want in zip(
        sc.rays(np.array([2.0, 0.1]), 0.0, np.zeros((0, 2)), np.zeros(0)),
        ref.rays(np.array([2.0, 0.1]), 0.0, np.zeros((0, 2)), np.zeros(0)),
        strict=True,
    ):
        np.testing.assert_allclose(got, want, **TOL)


def crowd_pair(rng: np.random.Generator, h: int, **kwargs) -> tuple[Crowd, ReferenceCrowd]:
    """The same crowd twice: routes, groups, attentive and inattentive humans, walls and a post."""
    spec = dict(
        start=rng.uniform(0, 8, (h, 2)),
        waypoints=[rng.uniform(0, 8, (rng.integers(0, 4), 2)) for _ in range(h)],
        speed=rng.uniform(0.3, 1.4, h),
        attentive=rng.random(h) < 0.6,
        radius=rng.uniform(0.2, 0.3, h),
        group=rng.choice([-1, 3, 7, 40], h),
        segments=np.vstack([rng.uniform(-1, 9, (10, 4)), [[4.0, 4.0, 4.0, 4.0]]]),
        **kwargs,
    )
    return Crowd(**spec), ReferenceCrowd(**spec)


@pytest.mark.parametrize(
    ("seed", "h", "robots", "params"),
    [
        (0, 30, 1, SocialForceParams()),
        (1, 12, 3, SocialForceParams(group_cohesion=0.0, sidestep=0.0)),
        (2, 5, 0, SocialForceParams(human_strength=0.0, anisotropy=1.0)),
        (3, 1, 2, SocialForceParams(robot_strength=0.0, wall_strength=0.0)),
    ],
)
def test_desired_velocities_equal_the_numpy_reference(
    seed: int, h: int, robots: int, params: SocialForceParams
) -> None:
    """Both integrate the reference's trajectory for 60 s: routes advance identically too."""
    rng = np.random.default_rng(seed)
    crowd, ref = crowd_pair(rng, h, params=params)
    radius = rng.uniform(0.2, 0.4, robots)
    for _ in range(240):
        robots_pos, robots_vel = rng.uniform(0, 8, (robots, 2)), rng.normal(0, 0.8, (robots, 2))
        args = (ref.positions, ref.velocities, robots_pos, robots_vel, radius)
        got = crowd.desired_velocities(*args, dt=0.25)
        want = ref.desired_velocities(*args, dt=0.25)
        np.testing.assert_allclose(got, want, **TOL)
        np.testing.assert_array_equal(crowd.targets, ref.targets)
        np.testing.assert_array_equal(crowd.legs_completed, ref.legs_completed)
        ref.velocities = want
        ref.positions = ref.positions + 0.25 * want
    if h == 30:
        assert crowd.legs_completed.sum() > 10  # walkers did move on along their routes


def test_scene_and_crowd_pickle() -> None:
    rng = np.random.default_rng(9)
    segments, *args = random_world(rng, 2, 4)
    sc = pickle.loads(pickle.dumps(scenes(segments, SensorConfig())[0]))
    assert_signals_equal(sc, ReferenceScene(segments, wall_radius=0.05, robot_radius=0.25,
                                            sensing=SensorConfig()), *args)  # fmt: skip
    crowd = pickle.loads(pickle.dumps(crowd_pair(rng, 4)[0]))
    crowd.step(0.25, [[1.0, 1.0]], [[0.5, 0.0]])
    assert np.isfinite(crowd.positions).all()


def test_observation_vectors_of_many_poses_equal_the_reference_rays_and_header() -> None:
    """Each row: the goal header, then the numpy reference's rays of that pose among every disc
    but its own, / range, in float32; the single-pose rays() give the same readings."""
    rng = np.random.default_rng(11)
    blinded = 0
    for _ in range(10):
        segments, pos, yaw, speed, humans, _, radius = random_world(rng, 5, 12)
        sc, ref = scenes(segments, SensorConfig(num_rays=16))
        discs = np.concatenate([humans[0], pos])  # 12 humans, then the 5 robots' own discs
        radii = np.concatenate([radius, np.full(5, 0.25)])
        goals = rng.uniform(0.0, 12.0, (5, 2))
        yaw_rate = rng.uniform(-2.0, 2.0, 5)
        own = 12 + np.arange(5)
        own[0] = 0  # pose 0 is blind to human 0, which stands close to it
        got = sc.observation_vectors(
            pos, yaw, speed, yaw_rate, goals, discs, radii, own,
            goal_scale=20.0, cruise_speed=1.0, turn_rate=1.5,
        )  # fmt: skip
        assert got.shape == (5, 5 + 32) and got.dtype == np.float32
        for m in range(5):
            keep = np.arange(len(discs)) != own[m]
            walls, peds = ref.rays(pos[m], float(yaw[m]), discs[keep], radii[keep])
            to_goal = goals[m] - pos[m]
            bearing = np.arctan2(to_goal[1], to_goal[0]) - yaw[m]
            header = [
                min(np.hypot(*to_goal) / 20.0, 1.0),
                np.cos(bearing),
                np.sin(bearing),
                min(speed[m] / 1.0, 1.0),
                np.clip(yaw_rate[m] / 1.5, -1.0, 1.0),
            ]
            np.testing.assert_allclose(got[m, :5], header, rtol=1e-6, atol=1e-7)
            np.testing.assert_allclose(got[m, 5:21], walls / 5.0, rtol=1e-6, atol=1e-7)
            np.testing.assert_allclose(got[m, 21:], peds / 5.0, rtol=1e-6, atol=1e-7)
            one = sc.rays(pos[m], float(yaw[m]), discs[keep], radii[keep])
            assert (got[m, 5:] == (np.concatenate(one).astype(np.float32) / 5.0)).all()
        seeing = sc.rays(pos[0], float(yaw[0]), discs, radii)[1].astype(np.float32) / 5.0
        blinded += bool((got[0, 21:] != seeing).any())
    assert blinded  # human 0 was in some ray's way: the skipped disc is not seen
    with pytest.raises(ValueError, match="observation_vectors needs"):
        sc.observation_vectors(
            pos, yaw, speed, yaw_rate, goals[:-1], discs, radii, own,
            goal_scale=20.0, cruise_speed=1.0, turn_rate=1.5,
        )  # fmt: skip
