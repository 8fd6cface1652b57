"""Driving-v0's CARLA leaderboard scoring: coefficients, red lights, collisions, blocking."""

from __future__ import annotations

import numpy as np
import pytest
from highway_env.vehicle.kinematics import Vehicle

from evoplan_gym.envs.driving import DrivingEnv, Keyword
from evoplan_gym.envs.driving.routes import with_red_on_arrival
from evoplan_gym.envs.driving.scoring import PENALTY_COEFFICIENTS, InfractionMonitor, RouteScore
from tests.helpers.driving_scenes import EMPTY, quiet_route


def test_route_score_multiplies_coefficients():
    score = RouteScore(route_length=100.0)
    score.record("red_light")
    score.record("collisions_vehicle")
    metrics = score.metrics(50.0)
    expected = PENALTY_COEFFICIENTS["red_light"] * PENALTY_COEFFICIENTS["collisions_vehicle"]
    assert metrics["score_penalty"] == pytest.approx(expected)
    assert metrics["score_composed"] == pytest.approx(50.0 * expected)


def test_always_accelerate_through_n_reds_scores_0_7_to_the_n():
    quiet = {"split": "eval", "traffic_density": 0.0, "decision_period": 1, "max_decisions": 5000}
    env = DrivingEnv(config=quiet)
    route_id = max(range(40), key=lambda i: len(env.routes[i].intersections))
    route = quiet_route(env.routes[route_id])
    n = len(route.intersections)
    assert n >= 2
    # Dry run without lights: when does the ego's front reach each stop line?
    dry = DrivingEnv(config={**quiet, "traffic_lights": False})
    dry.reset(seed=0, options={"route": route})
    arrivals: list[float] = []
    while len(arrivals) < n:
        dry.step(Keyword.ACCELERATE)
        if dry.progress + dry.ego.LENGTH / 2 >= dry.geometry.stop_s[len(arrivals)]:
            arrivals.append(dry.time)
    for stop, t in enumerate(arrivals):
        route = with_red_on_arrival(route, env.layout, env.config.lights, stop, t)
    env.reset(seed=0, options={"route": route})
    terminated = truncated = False
    crossed = 0
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(Keyword.ACCELERATE)
        crossed += int(info["signals"]["crossed_on_red"])
        assert (info["rewards"]["red_light"] < 0) == bool(info["signals"]["crossed_on_red"])
    metrics = info["episode_metrics"]
    assert metrics["red_light"] == n == crossed
    assert metrics["score_penalty"] == pytest.approx(0.7**n)
    assert metrics["collisions_vehicle"] == 0
    assert metrics["score_route"] == pytest.approx(100.0)


def test_rear_end_is_a_vehicle_collision_with_0_6():
    env = DrivingEnv(config=EMPTY)
    route = quiet_route(env.routes[0])
    env.reset(seed=0, options={"route": route})
    parked = env.add_vehicle(env.geometry.lanes[0], route.start_m + 40.0, 0.0)
    parked.forced_acceleration = 0.0
    terminated = False
    for _ in range(30):
        _, _, terminated, _, info = env.step(Keyword.ACCELERATE)
        if terminated:
            break
    assert terminated
    metrics = info["episode_metrics"]
    assert metrics["collisions_vehicle"] == 1
    assert metrics["score_penalty"] == pytest.approx(0.6)
    assert not metrics["success"]


def test_standing_still_is_blocked_after_blocked_s_unless_waiting_at_a_light():
    def stand(seconds: float, waiting: bool) -> dict[str, int]:
        monitor = InfractionMonitor(
            RouteScore(100.0),
            blocked_s=90.0,
            timeout_s=1e9,
            outside_lateral=6.0,
            deviation_lateral=30.0,
        )
        ego = Vehicle(None, np.zeros(2), 0.0, 0.0)
        for tick in range(round(seconds / 0.1)):
            monitor.tick(
                ego,
                [ego],
                time=0.1 * (tick + 1),
                dt=0.1,
                lateral=0.0,
                crossed_on_red=False,
                walkers_hit=set(),
                waiting_at_light=waiting,
            )
        return monitor.score.counts

    assert stand(89.0, waiting=False)["vehicle_blocked"] == 0
    assert stand(91.0, waiting=False)["vehicle_blocked"] == 1
    assert stand(200.0, waiting=False)["vehicle_blocked"] == 1  # it ends the route: once
    assert stand(200.0, waiting=True)["vehicle_blocked"] == 0
