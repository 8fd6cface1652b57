"""Differential-drive kinematics: limits, continuity, and agreement with pymunk's integration."""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pytest

from evoplan_gym.envs.crowdnav.robot import (
    Action,
    DiffDriveLimits,
    RobotState,
    rollout,
    step_profile,
)

LIMITS = DiffDriveLimits()


def pymunk_rollout(actions: list[int], limits: DiffDriveLimits = LIMITS) -> list[tuple[float, ...]]:
    """The same motion stepped in pymunk, velocity set before each sub-step (as the env does)."""
    space = pymunk.Space()
    space.damping = 1.0
    body = pymunk.Body(50.0, math.inf)
    body.position = (1.0, 2.0)
    body.angle = 0.3
    space.add(body, pymunk.Circle(body, limits.radius))
    speed, yaw_rate = 0.0, 0.0
    ends = []
    for action in actions:
        speeds, yaw_rates = step_profile(limits, speed, yaw_rate, action)
        for v, w in zip(speeds.tolist(), yaw_rates.tolist(), strict=True):
            body.velocity = (v * math.cos(body.angle), v * math.sin(body.angle))
            body.angular_velocity = w
            space.step(limits.dt)
        speed, yaw_rate = speeds[-1], yaw_rates[-1]
        ends.append((body.position.x, body.position.y, body.angle))
    return ends


def test_rollout_reproduces_pymunk_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 4, size=(3, 12))
    roll = rollout(LIMITS, RobotState.at_rest(np.tile([1.0, 2.0, 0.3], (3, 1))), actions)
    for i in range(3):
        stepped = np.array(pymunk_rollout(actions[i].tolist()))
        np.testing.assert_array_equal(roll["x"][i], stepped[:, 0])
        np.testing.assert_array_equal(roll["y"][i], stepped[:, 1])
        np.testing.assert_array_equal(roll["yaw"][i], stepped[:, 2])


def test_forward_cruises_at_the_limit_and_stop_brakes_at_the_deceleration_limit() -> None:
    actions = np.array([[Action.FORWARD] * 8 + [Action.STOP] * 8])
    roll = rollout(LIMITS, RobotState.at_rest(np.zeros((1, 3))), actions)
    speed = roll["speed"][0]
    up = np.minimum(LIMITS.max_accel * LIMITS.step_s * np.arange(1, 9), LIMITS.cruise_speed)
    down = np.maximum(LIMITS.cruise_speed - LIMITS.max_decel * LIMITS.step_s * np.arange(1, 9), 0)
    np.testing.assert_allclose(speed, np.concatenate([up, down]), atol=1e-12)
    assert speed[7] == pytest.approx(1.0) and speed[-1] == 0.0
    # ~0.25 m a step at cruise
    assert roll["x"][0, 7] - roll["x"][0, 6] == pytest.approx(0.25)


def test_no_action_sequence_leaves_the_papers_kinematic_envelope() -> None:
    """accel <= 3.213 m/s² and jerk <= 5.862 m/s³ (the mined SCAND formula) by construction."""
    rng = np.random.default_rng(2)
    roll = rollout(LIMITS, RobotState.at_rest(np.zeros((64, 3))), rng.integers(0, 4, (64, 40)))
    assert np.abs(roll["accel"]).max() <= 3.213
    assert np.abs(roll["jerk"]).max() <= 5.862


def test_turns_are_about_fifteen_degrees_a_step_in_place() -> None:
    roll = rollout(LIMITS, RobotState.at_rest(np.zeros((1, 3))), np.array([[Action.LEFT] * 3]))
    per_step = np.diff(np.concatenate([[0.0], roll["yaw"][0]]))
    assert math.degrees(per_step[-1]) == pytest.approx(15.0)
    assert 10.0 < math.degrees(per_step[0]) <= 15.0
    assert np.allclose(roll["x"][0], 0.0) and np.allclose(roll["speed"][0], 0.0)
    right = rollout(LIMITS, RobotState.at_rest(np.zeros((1, 3))), np.array([[Action.RIGHT] * 3]))
    np.testing.assert_allclose(right["yaw"][0], -roll["yaw"][0])


def test_state_carries_over_between_rollouts() -> None:
    """Splitting a sequence in two gives the same end state: the robot never restarts from rest."""
    rng = np.random.default_rng(1)
    actions = rng.integers(0, 4, size=(4, 10))
    whole = rollout(LIMITS, RobotState.at_rest(np.zeros((4, 3))), actions)
    first = rollout(LIMITS, RobotState.at_rest(np.zeros((4, 3))), actions[:, :6])
    middle = RobotState(
        *(first[key][:, -1] for key in ("x", "y", "yaw", "speed", "yaw_rate", "accel"))
    )
    second = rollout(LIMITS, middle, actions[:, 6:])
    for key in ("speed", "yaw_rate", "accel", "jerk"):
        np.testing.assert_allclose(whole[key][:, 6:], second[key], atol=1e-12)
    np.testing.assert_allclose(whole["x"][:, 6:], second["x"], atol=1e-9)


def test_bad_limits_name_the_field() -> None:
    with pytest.raises(ValueError, match=r"robot\.cruise_speed"):
        DiffDriveLimits(cruise_speed=0.0)
    with pytest.raises(ValueError, match=r"robot\.substeps"):
        DiffDriveLimits(substeps=0)
