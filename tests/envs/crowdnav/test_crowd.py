"""The social-force crowd model: scripted behaviours, and the vectorisation against a plain loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evoplan_gym.envs.crowdnav.crowd import Crowd, SocialForceParams

DT = 0.25  # s, one env step
CORRIDOR = np.array([[0.0, 0.0, 12.0, 0.0], [0.0, 2.0, 12.0, 2.0]])  # 12 m long, 2 m wide


ONE_WALKER = dict(
    start=[[0.0, 0.0]], waypoints=[[[1.0, 0.0]]], speed=[1.2], attentive=[True], radius=[0.25]
)


def walker(start, waypoints, **overrides):
    """A one-human crowd from ``start`` along ``waypoints``; ``overrides`` replace the rest."""
    return Crowd(**{**ONE_WALKER, "start": [start], "waypoints": [waypoints], **overrides})


def test_head_on_walkers_in_a_corridor_pass_without_contact():
    crowd = Crowd(
        start=[[0.5, 1.0], [11.5, 1.0]],
        waypoints=[[[11.5, 1.0]], [[0.5, 1.0]]],
        speed=[1.2, 1.2],
        attentive=[True, True],
        radius=[0.25, 0.25],
        segments=CORRIDOR,
    )
    closest, wall_gap = math.inf, math.inf
    for _ in range(int(15.0 / DT)):
        crowd.step(DT)
        closest = min(closest, float(np.linalg.norm(crowd.positions[0] - crowd.positions[1])))
        y = crowd.positions[:, 1]
        wall_gap = min(wall_gap, float(np.minimum(y, 2.0 - y).min()) - 0.25 - crowd.wall_radius)
        if (crowd.legs_completed >= 1).all():
            break
    assert (crowd.legs_completed >= 1).all(), "not both at their goals after 15 s"
    assert closest > 0.5, f"walkers touched: min centre distance {closest:.3f} m"
    assert wall_gap > 0.0, "a walker touched a corridor wall"


def test_walker_ping_pongs_through_its_waypoints():
    crowd = walker([0.0, 0.0], [[3.0, 0.0], [3.0, 3.0]])
    visited = [tuple(crowd.targets[0])]
    for _ in range(int(30.0 / DT)):
        crowd.step(DT)
        if tuple(crowd.targets[0]) != visited[-1]:
            visited.append(tuple(crowd.targets[0]))
    # Start (0,0) → (3,0) → (3,3) → (3,0) → (0,0) → (3,0) …: in order, then back.
    cycle = [(3.0, 0.0), (3.0, 3.0), (3.0, 0.0), (0.0, 0.0)]
    assert len(visited) >= 6
    assert visited == [cycle[i % 4] for i in range(len(visited))]
    assert crowd.legs_completed[0] == len(visited) - 1


def test_wall_repulsion_keeps_a_walker_off_a_wall_it_walks_along():
    # Aimed 0.15 m off the wall's surface; the wall pushes it further out, never onto it.
    line = 0.25 + 0.05 + 0.15
    crowd = walker([0.0, line], [[10.0, line]], segments=[[-1.0, 0.0, 11.0, 0.0]])
    ys = []
    for _ in range(int(12.0 / DT)):
        crowd.step(DT)
        ys.append(crowd.positions[0, 1])
    assert min(ys) > line - 1e-9
    assert max(ys) > line + 0.05
    assert crowd.legs_completed[0] >= 1


@pytest.mark.parametrize("robot_vel", [(0.0, 0.0), (-0.5, 0.0)])
def test_attentive_humans_keep_their_distance_from_a_robot_inattentive_ones_do_not(robot_vel):
    robot, robot_radius = np.array([[5.0, 0.0]]), 0.25

    def closest_approach(attentive: bool) -> tuple[float, int]:
        crowd = walker([0.0, 0.0], [[10.0, 0.0]], attentive=[attentive])
        position, gaps = robot.copy(), []
        for _ in range(int(12.0 / DT)):
            crowd.step(DT, position, [robot_vel], robot_radius)
            position = position + DT * np.array([robot_vel])
            gaps.append(float(np.linalg.norm(crowd.positions[0] - position[0])) - 0.5)
        return min(gaps), int(crowd.legs_completed[0])

    attentive_gap, attentive_legs = closest_approach(True)
    inattentive_gap, _ = closest_approach(False)
    assert inattentive_gap < 0.05  # walks straight through (no physics in the bare model)
    assert attentive_gap > 0.3
    assert attentive_legs >= 1  # and gets round it rather than stopping in front of it


def test_standing_human_is_pushed_aside_and_returns_to_its_spot():
    crowd = Crowd(
        start=[[0.0, 0.0], [-4.0, 0.1]],
        waypoints=[[], [[20.0, 0.1]]],
        speed=[0.6, 1.2],
        attentive=[True, True],
        radius=[0.25, 0.25],
    )
    displacement = []
    for _ in range(int(20.0 / DT)):
        crowd.step(DT)
        displacement.append(float(np.linalg.norm(crowd.positions[0])))
    assert max(displacement) > 0.2  # the walker pushed it aside
    assert displacement[-1] < 0.05  # and it walked back
    assert np.linalg.norm(crowd.velocities[0]) < 0.05
    assert crowd.legs_completed[0] == 0


def reference_velocities(crowd, pos, vel, robots_pos, robots_vel, robot_radius, dt):
    """The model's documented formulas, one human and one body at a time."""
    p = crowd.params
    targets = crowd.targets
    out = np.zeros_like(pos)
    for i in range(len(pos)):
        x, v = pos[i], vel[i]
        to_goal = targets[i] - x
        dist = math.hypot(*to_goal)
        e = to_goal / dist if dist > 0 else np.zeros(2)
        right = np.array([e[1], -e[0]])
        u = crowd.speed[i]
        if crowd.waypoint_counts[i] == 0:
            u *= min(1.0, dist / p.stand_slowdown)
        force = (u * e - v) / p.tau
        bodies = [
            (pos[j], crowd.radius[j], p.human_strength, p.human_range, True)
            for j in range(len(pos))
            if j != i
        ]
        if crowd.attentive[i]:
            bodies += [
                (
                    robots_pos[k] + p.robot_lookahead * robots_vel[k],
                    robot_radius[k],
                    p.robot_strength,
                    p.robot_range,
                    True,
                )
                for k in range(len(robots_pos))
            ]
        for x1, y1, x2, y2 in crowd.segments:
            a, b = np.array([x1, y1]), np.array([x2, y2])
            length2 = float((b - a) @ (b - a))
            t = min(1.0, max(0.0, float((x - a) @ (b - a)) / length2)) if length2 > 0 else 0.0
            bodies.append(
                (a + t * (b - a), crowd.wall_radius, p.wall_strength, p.wall_range, False)
            )
        for y, r, strength, decay, anisotropic in bodies:
            d = math.hypot(*(x - y))
            n = (x - y) / d
            magnitude = strength * math.exp((crowd.radius[i] + r - d) / decay)
            if anisotropic:
                cos_phi = -float(n @ e)
                w = p.anisotropy + (1 - p.anisotropy) * (1 + cos_phi) / 2
                force += magnitude * (w * n + p.sidestep * max(0.0, cos_phi) * right)
            else:
                force += magnitude * n
        if crowd.group[i] >= 0:
            force += p.group_cohesion * (pos[crowd.group == crowd.group[i]].mean(axis=0) - x)
        new = v + dt * force
        cap = p.max_speed_factor * crowd.speed[i]
        speed = math.hypot(*new)
        out[i] = new * cap / speed if speed > cap else new
    return out


def random_crowd(rng, count=12, **kwargs):
    return Crowd(
        start=rng.uniform(0, 8, (count, 2)),
        waypoints=[rng.uniform(0, 8, (rng.integers(0, 4), 2)) for _ in range(count)],
        speed=rng.uniform(0.3, 1.4, count),
        attentive=rng.random(count) < 0.6,
        radius=rng.uniform(0.2, 0.3, count),
        group=rng.integers(-1, 3, count),
        segments=np.vstack([rng.uniform(-1, 9, (6, 4)), [[4.0, 4.0, 4.0, 4.0]]]),  # + a post
        **kwargs,
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_vectorised_forces_equal_a_per_human_loop(seed):
    rng = np.random.default_rng(seed)
    crowd = random_crowd(rng)
    pos = rng.uniform(0, 8, (12, 2))
    vel = rng.normal(0, 0.6, (12, 2))
    robots_pos, robots_vel = rng.uniform(0, 8, (2, 2)), rng.normal(0, 0.8, (2, 2))
    robot_radius = np.array([0.25, 0.4])
    near = np.linalg.norm(crowd.targets - pos, axis=1) < crowd.params.arrival_radius
    assume_no_arrival = ~(near & (crowd.waypoint_counts > 0))
    assert assume_no_arrival.all()  # so the loop's targets are those before the call
    expected = reference_velocities(crowd, pos, vel, robots_pos, robots_vel, robot_radius, DT)
    got = crowd.desired_velocities(pos, vel, robots_pos, robots_vel, robot_radius, dt=DT)
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-12)


def test_same_inputs_give_identical_trajectories():
    def run():
        crowd = random_crowd(np.random.default_rng(7))
        trace = []
        for k in range(40):
            crowd.step(DT, [[4.0 + 0.1 * k, 4.0]], [[0.4, 0.0]], 0.25)
            trace.append(crowd.positions.copy())
        return np.array(trace), crowd.legs_completed

    (a, legs_a), (b, legs_b) = run(), run()
    assert np.array_equal(a, b) and np.array_equal(legs_a, legs_b)
    assert np.isfinite(a).all()


def test_empty_crowd_no_walls_and_several_robots_work():
    empty = Crowd(start=np.empty((0, 2)), waypoints=[], speed=[], attentive=[], radius=[])
    assert empty.desired_velocities(
        np.empty((0, 2)), np.empty((0, 2)), [[0, 0]], [[0, 0]], 0.25
    ).shape == (0, 2)
    crowd = walker([0.0, 0.0], [[5.0, 0.0]])
    robots = [[2.0, 0.3], [2.0, -0.3], [3.0, 0.0]]
    velocities = crowd.desired_velocities(
        crowd.positions, crowd.velocities, robots, np.zeros((3, 2)), [0.2, 0.25, 0.3]
    )
    assert velocities.shape == (1, 2) and velocities.flags.c_contiguous


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"start": [0.0, 0.0]}, r"start must have shape \(N, 2\)"),
        ({"waypoints": [[[1.0, 0.0]], []]}, "one \\(W, 2\\) array per human"),
        ({"waypoints": [[1.0, 0.0]]}, r"waypoints\[0\] must have shape"),
        ({"speed": [0.0]}, "speed and radius must be > 0"),
        ({"radius": [0.2, 0.3]}, r"radius must have shape \(1,\)"),
        ({"attentive": [True, False]}, "attentive must have shape"),
        ({"group": [0.5]}, "group must be"),
        ({"group": [-2]}, "group ids must be"),
        ({"segments": [[0.0, 0.0, 1.0]]}, r"segments must have shape \(N, 4\)"),
        ({"segments": [[0.0, 0.0, 1.0, math.nan]]}, "segments must be finite"),
        ({"wall_radius": -0.1}, "wall_radius"),
    ],
)
def test_bad_construction_is_rejected_by_name(overrides, match):
    with pytest.raises(ValueError, match=match):
        Crowd(**{**ONE_WALKER, **overrides})


def test_bad_call_arguments_are_rejected_by_name():
    crowd = Crowd(**ONE_WALKER)
    good = dict(
        pos=[[0.0, 0.0]],
        vel=[[0.0, 0.0]],
        robots_pos=[[1.0, 1.0]],
        robots_vel=[[0.0, 0.0]],
        robot_radius=0.25,
    )
    for name, bad, match in [
        ("pos", [[0.0, 0.0], [1.0, 1.0]], r"pos must have shape \(1, 2\)"),
        ("vel", [0.0, 0.0], r"vel must have shape \(1, 2\)"),
        ("robots_pos", [1.0, 1.0], r"robots_pos must have shape \(R, 2\)"),
        ("robots_vel", np.zeros((2, 2)), r"robots_vel must have shape \(1, 2\)"),
        ("robot_radius", [0.2, 0.3], r"robot_radius must be one radius"),
        ("robot_radius", -0.1, r"robot_radius must be one radius"),
    ]:
        with pytest.raises(ValueError, match=match):
            crowd.desired_velocities(**{**good, name: bad})


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("tau", 0.0),
        ("human_range", -1.0),
        ("anisotropy", 1.5),
        ("sidestep", -0.1),
        ("max_speed_factor", 0.9),
        ("wall_strength", math.inf),
        ("robot_lookahead", -1.0),
    ],
)
def test_bad_params_are_rejected_by_name(field, value):
    with pytest.raises(ValueError, match=field):
        SocialForceParams(**{field: value})
