"""Driving-v0 with ``pedestrians`` on: the zebra's walkers, their signal, scoring and yielding."""

from __future__ import annotations

import os

import numpy as np
import pytest

from evoplan_gym.envs.driving import SIGNAL_NAMES, DrivingEnv, Keyword
from evoplan_gym.envs.driving.pedestrians import HALF_SPAN
from tests.helpers.driving_scenes import quiet_route

PEDESTRIANS = {
    "layout": "single",
    "split": "eval",
    "traffic_density": 0.0,
    "traffic_lights": False,
    "pedestrians": True,
}


def _env(route_id: int = 0, **config: object) -> DrivingEnv:
    """The empty single intersection on even route ``route_id`` (it has a zebra), no actors."""
    env = DrivingEnv(config={**PEDESTRIANS, **config})
    route = env.routes[route_id]
    assert route.crossing is not None
    env.reset(seed=0, options={"route": quiet_route(route)})
    return env


def test_ped_clearance_is_a_signal_only_with_pedestrians_on():
    assert "ped_clearance" not in DrivingEnv(config={"layout": "single"}).signal_names
    env = _env()
    assert env.signal_names == (*SIGNAL_NAMES, "ped_clearance")
    _, _, _, _, info = env.step(Keyword.COAST)
    assert set(info["signals"]) == set(env.signal_names)
    assert [r.crossing is not None for r in env.routes[:4]] == [True, False, True, False]


def test_walkers_cross_at_constant_speed_kerb_to_kerb():
    env = _env()
    crossing = env.route.crossing
    t = crossing.first_s + np.array([0.0, 5.0, 2 * HALF_SPAN / crossing.speed])
    points, present = env.crosswalk.positions(t)
    walker0 = points[:, 0]
    assert present[:, 0].all()
    assert np.linalg.norm(walker0[1] - walker0[0]) == pytest.approx(5.0 * crossing.speed)
    assert np.linalg.norm(walker0[2] - walker0[0]) == pytest.approx(2 * HALF_SPAN)
    assert not env.crosswalk.positions(t[-1] + 0.1)[1][0]


def test_stopping_on_the_zebra_is_a_pedestrian_collision_with_0_5():
    env = _env(decision_period=1, max_decisions=600)
    zebra = env.route.crossing.s - env.route.start_m  # route distance of its centre: stop on it
    terminated = truncated = False
    while not (terminated or truncated):
        keyword = Keyword.COAST if env.progress < zebra - 4.0 else Keyword.EMERGENCY_STOP
        _, _, terminated, truncated, info = env.step(keyword)
    metrics = info["episode_metrics"]
    assert terminated and info["signals"]["ped_clearance"] <= 0.0
    assert metrics["collisions_pedestrian"] == 1
    assert metrics["score_penalty"] == pytest.approx(0.5)


def test_predicted_ped_clearance_matches_the_env_on_a_straight_approach():
    env = _env()
    plan = [Keyword.ACCELERATE, Keyword.COAST, Keyword.COAST, Keyword.BRAKE, Keyword.COAST]
    predicted = env.predict_signals(np.array([plan]))["ped_clearance"][0]
    reported = [env.step(keyword)[4]["signals"]["ped_clearance"] for keyword in plan]
    assert min(reported) < 50.0  # the walkers came within range
    np.testing.assert_allclose(predicted, reported, atol=1e-3)


def test_npcs_yield_to_walkers():
    env = _env(terminate_on_collision=False)
    crossing, crosswalk = env.route.crossing, env.crosswalk
    lane_index = (*crossing.road, 1 - env.route.lane)  # the lane beside the ego's
    npc = env.add_vehicle(lane_index, crossing.s - 45.0, 10.0)
    env.ego.target_speed = 0.0
    closest = np.inf
    stopped = False
    for _ in range(25):
        env.step(Keyword.EMERGENCY_STOP)
        points, present = crosswalk.positions(env.time)
        if present.any():
            closest = min(closest, np.linalg.norm(points[present] - npc.position, axis=1).min())
        stopped |= abs(npc.speed) < 0.1
    assert stopped
    assert closest > npc.LENGTH / 2  # it never drove into a walker


def test_rgb_render_draws_the_zebra():
    os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
    env = DrivingEnv(config=PEDESTRIANS, render_mode="rgb_array")
    env.reset(seed=0, options={"route_id": 0})
    frame = env.render()
    env.close()
    assert frame is not None and (frame == (250, 120, 0)).all(axis=2).any()  # a walker
