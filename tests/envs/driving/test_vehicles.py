"""Driving-v0's ego: the keyword latch and the clipped P-controller."""

from __future__ import annotations

import numpy as np
import pytest

from evoplan_gym.envs.driving import DrivingEnv, EgoConfig, Keyword
from evoplan_gym.envs.driving.vehicles import latch
from tests.helpers.driving_scenes import EMPTY, quiet_route


def test_latch_follows_the_documented_keyword_rules():
    ego = EgoConfig()
    targets = np.array([0.0, 3.0, 13.0, 14.0])
    for keyword in Keyword:
        target, brake = latch(np.full(len(targets), keyword), targets, ego)
        for before, after, limit in zip(targets, target, brake, strict=True):
            expected = {
                Keyword.ACCELERATE: min(before + ego.delta_v, ego.max_target_speed),
                Keyword.COAST: before,
                Keyword.BRAKE: before / 2.0,
                Keyword.EMERGENCY_STOP: 0.0,
            }[keyword]
            assert after == expected
            emergency = keyword is Keyword.EMERGENCY_STOP
            assert limit == (ego.emergency_brake if emergency else ego.comfort_brake)


def test_p_controller_tracks_target_within_0_05_m_s_and_respects_limits():
    env = DrivingEnv(config={**EMPTY, "traffic_lights": False, "decision_period": 10})
    env.reset(seed=0, options={"route": quiet_route(env.routes[0])})
    env.step(Keyword.ACCELERATE)
    _, _, _, _, info = env.step(Keyword.ACCELERATE)  # target 6 -> 10 m/s
    assert info["signals"]["accel"] <= 3.0 + 1e-9
    for _ in range(3):
        _, _, _, _, info = env.step(Keyword.COAST)
    assert info["signals"]["speed"] == pytest.approx(10.0, abs=0.05)  # 5 s after the change
    _, _, _, _, info = env.step(Keyword.BRAKE)
    assert info["signals"]["accel"] >= -4.0 - 1e-9
    _, _, _, _, info = env.step(Keyword.EMERGENCY_STOP)
    assert -8.0 - 1e-9 <= info["signals"]["accel"] < -4.0
