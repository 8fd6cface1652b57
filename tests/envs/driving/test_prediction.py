"""Driving-v0's predictor against the env: constant-velocity traffic seen as the env sees it."""

from __future__ import annotations

import numpy as np
import pytest
from highway_env.vehicle.kinematics import Vehicle

from evoplan_gym.envs.driving import DrivingEnv, Keyword
from evoplan_gym.envs.driving.lights import STOP_MARGIN
from evoplan_gym.predictor import check_signal_predictor
from tests.helpers.driving_scenes import SINGLE, quiet_route

EMPTY = {"layout": "single", "split": "eval", "traffic_density": 0.0, "traffic_lights": False}
#: Tolerance of predicted vs reported lead_gap (m) and ttc (s) when the other vehicles really
#: keep their velocity: the model uses the env's definitions, so only rounding differs.
TOLERANCE = 1e-3
A, C, B, E = (int(k) for k in Keyword)


def _scene(kind: str) -> DrivingEnv:
    """An empty single intersection with one constant-velocity vehicle: a stopped lead 45 m
    ahead, or a car in the next lane 18 m ahead drifting into the ego's lane at 0.15 rad."""
    env = DrivingEnv(config=EMPTY)
    route = quiet_route(env.routes[0])
    env.reset(seed=0, options={"route": route})
    lane_index = env.geometry.lanes[0]
    if kind == "stopped_lead":
        parked = env.add_vehicle(lane_index, route.start_m + 45.0, 0.0)
        parked.forced_acceleration = 0.0
        return env
    net = env.layout.network
    own, other = net.get_lane(lane_index), net.get_lane((*lane_index[:2], 1 - lane_index[2]))
    s = route.start_m + 18.0
    start = other.position(s, 0.0)
    toward = (own.position(s, 0.0) - start) / np.linalg.norm(own.position(s, 0.0) - start)
    along = np.array([np.cos(own.heading), np.sin(own.heading)])
    direction = along * np.cos(0.15) + toward * np.sin(0.15)
    env.road.vehicles.append(  # highway-env's bare kinematic vehicle keeps its velocity
        Vehicle(env.road, start, float(np.arctan2(direction[1], direction[0])), 5.0)
    )
    return env


@pytest.mark.parametrize(
    ("kind", "plan", "lead_from"),
    [("stopped_lead", [A, C, B, E, E], 0), ("cut_in", [A, A, C, B, E], 2)],
)
def test_prediction_matches_the_env_under_constant_velocity_traffic(kind, plan, lead_from):
    env = _scene(kind)
    predicted = env.predict_signals(np.array([plan]))
    for k, action in enumerate(plan):
        _, _, terminated, _, info = env.step(action)
        if terminated:  # a collision cut the decision short: its worst case covers fewer ticks
            break
        for name in ("lead_gap", "ttc", "lead_closing_rate"):
            assert predicted[name][0, k] == pytest.approx(info["signals"][name], abs=TOLERANCE)
        assert (info["signals"]["lead_gap"] < 100.0) == (k >= lead_from)
    assert k >= 2


def test_cut_in_is_predicted_before_it_is_in_the_lane():
    env = _scene("cut_in")
    predicted = env.predict_signals(np.array([[C, C, C]]))
    assert env._signals(env._front(), None)["lead_gap"][0] == 100.0  # not in the ego's lane yet
    assert predicted["lead_gap"][0, :2].min() == 100.0
    assert predicted["lead_gap"][0, 2] < 15.0
    assert predicted["ttc"][0, 2] < 100.0


def test_signal_predictor_contract():
    check_signal_predictor(DrivingEnv(config=SINGLE))


def test_prediction_of_coasting_on_an_empty_road_matches_the_env():
    env = DrivingEnv(config={**EMPTY, "traffic_lights": False})
    env.reset(seed=0, options={"route": quiet_route(env.routes[1])})
    plan = np.array([[0, 1, 2]])
    predicted = env.predict_signals(plan)
    for k, action in enumerate(plan[0]):
        _, _, _, _, info = env.step(action)
        assert info["signals"]["speed"] == pytest.approx(predicted["speed"][0, k], abs=1e-6)


def test_signal_predictor_contract_with_traffic_and_pedestrians():
    env = DrivingEnv(config={"layout": "single", "pedestrians": True})
    env.reset(seed=0)
    assert env.crosswalk is not None  # the check's first episode has a zebra and walkers
    check_signal_predictor(env)


def test_a_lead_approaching_a_red_is_predicted_to_hold_at_its_stop_line():
    env = DrivingEnv(config={**EMPTY, "traffic_lights": True})
    route = env.routes[2]  # red on arrival (for the next 20 s); no scripted actor
    env.reset(seed=0, options={"route": route})
    lead = env.add_vehicle(env.geometry.lanes[0], route.start_m + 25.0, 8.0)
    plan = [E] * 12
    predicted = env.predict_signals(np.array([plan]))["lead_gap"][0]
    for action in plan:
        _, _, _, _, info = env.step(action)
    front = env.progress + env.ego.LENGTH / 2
    held = (
        float(env.geometry.stop_s[0]) - STOP_MARGIN - lead.LENGTH / 2 - front - env.ego.LENGTH / 2
    )
    # The model holds the lead 0.5 m behind the line; IDM stops it there (0-1 m behind it).
    assert predicted.max() == pytest.approx(held, abs=1e-6)
    assert info["signals"]["lead_gap"] == pytest.approx(predicted[-1], abs=0.5)


def test_a_follower_stays_behind_a_braking_ego():
    """A faster car behind the ego: at constant velocity it would pass through the stopping ego
    (and be a lead at a negative gap); the model keeps it behind, as the env's IDM does."""
    env = DrivingEnv(config=EMPTY)
    route = quiet_route(env.routes[0])
    env.reset(seed=0, options={"route": route})
    follower = env.add_vehicle(env.geometry.lanes[0], route.start_m - 14.0, 9.0)
    plan = [E] * 5
    predicted = env.predict_signals(np.array([plan]))
    passes_at = 14.0 / (follower.speed - 0.0)  # s, at constant velocity past a stopped ego
    assert passes_at < len(plan)  # so a constant-velocity follower would have come out ahead
    for k, action in enumerate(plan):
        _, _, terminated, _, info = env.step(action)
        assert not terminated  # IDM stops the follower behind the ego
        assert info["signals"]["lead_gap"] == predicted["lead_gap"][0, k] == 100.0
    heading = np.array([np.cos(env.ego.heading), np.sin(env.ego.heading)])
    assert np.dot(follower.position - env.ego.position, heading) < 0  # still behind


def test_a_braking_lead_is_predicted_to_keep_braking():
    """A lead braking hard (a ``lead_brake`` event brakes at 7 m/s², here 3): the model takes
    the deceleration it showed over the last tick on, and lands on the env's gaps; at constant
    velocity the gap two seconds on is metres too wide (a COAST into it looked safe)."""
    env = DrivingEnv(config=EMPTY)
    route = quiet_route(env.routes[0])
    env.reset(seed=0, options={"route": route})
    lead = env.add_vehicle(env.geometry.lanes[0], route.start_m + 40.0, 12.0)
    lead.forced_acceleration = -3.0
    env.step(C)  # one decision: the lead has shown its braking, 9 m/s now
    assert lead.action["acceleration"] == -3.0 and lead.speed > 8.0
    plan = np.array([[C, C]])  # it is still moving 2 s on
    predicted = env.predict_signals(plan)["lead_gap"][0]
    lead.action["acceleration"] = 0.0  # as if it had not braked: constant velocity
    constant = env.predict_signals(plan)["lead_gap"][0]
    lead.action["acceleration"] = -3.0
    gaps = []
    for action in plan[0]:
        _, _, terminated, _, info = env.step(action)
        assert not terminated
        gaps.append(info["signals"]["lead_gap"])
    np.testing.assert_allclose(predicted, gaps, atol=TOLERANCE)
    assert constant[1] - gaps[1] > 2.5  # 3.0 m here, at the decision's closest tick
