"""SnapshotPredictor on real Gymnasium envs: the contract, exactness and no side effects."""

from __future__ import annotations

import copy
from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401 (registers the highway-env ids)
import numpy as np
import pytest

import evoplan_gym  # noqa: F401 (registers the evoplan ids)
from evoplan_gym.predictor import check_signal_predictor
from evoplan_gym.predictors import SnapshotPredictor, highway_signals
from evoplan_gym.wrappers import ShieldWrapper


def cartpole_signals(env: gym.Env[Any, Any], obs: Any, info: Any) -> dict[str, float]:
    """The pole's angle and the cart's position, read from CartPole's state."""
    x, _, theta, _ = env.unwrapped.state  # type: ignore[attr-defined]
    return {"x": float(x), "theta": float(theta)}


def cartpole() -> SnapshotPredictor:
    return SnapshotPredictor(
        gym.make("CartPole-v1"), cartpole_signals, signal_names=("x", "theta"), safe_action=0
    )


def test_cartpole_passes_the_contract_check() -> None:
    check_signal_predictor(cartpole(), horizon=4, num_steps=30)


def test_user_state_functions_give_the_deep_copy_predictions() -> None:
    def get_state(env: Any) -> Any:
        return (env.state, env.steps_beyond_terminated)

    def set_state(env: Any, state: Any) -> None:
        env.state, env.steps_beyond_terminated = state

    with_state = SnapshotPredictor(
        gym.make("CartPole-v1"),
        cartpole_signals,
        signal_names=("x", "theta"),
        safe_action=0,
        get_state=get_state,
        set_state=set_state,
    )
    check_signal_predictor(with_state, horizon=4, num_steps=30)
    deep = cartpole()
    plans = np.random.default_rng(0).integers(0, 2, size=(16, 6))
    for env in (with_state, deep):
        env.reset(seed=5)
        env.step(1)
    a, b = with_state.predict_signals(plans), deep.predict_signals(plans)
    assert all(np.array_equal(a[name], b[name]) for name in ("x", "theta"))


def test_predictions_are_what_stepping_reports_and_ended_plans_hold() -> None:
    env = cartpole()
    env.reset(seed=1)
    plan = np.ones((1, 40), np.int64)  # pushing right topples the pole well before 40 steps
    predicted = env.predict_signals(plan)
    for k in range(40):
        _, _, terminated, _, info = env.step(1)
        assert predicted["theta"][0, k] == info["signals"]["theta"]
        if terminated:
            break
    assert terminated and k < 39
    assert np.all(predicted["theta"][0, k:] == predicted["theta"][0, k])


def _highway_episode(predict: bool) -> list[Any]:
    env = SnapshotPredictor(gym.make("highway-fast-v0"), signals=highway_signals)
    obs, info = env.reset(seed=3)
    trace: list[Any] = [obs, info["signals"]]
    plans = np.random.default_rng(0).integers(0, 5, size=(6, 2))
    for action in (3, 3, 0, 4):
        if predict:
            env.predict_signals(plans)
        obs, reward, terminated, truncated, info = env.step(action)
        trace += [obs, reward, terminated, truncated, info["signals"], info["rewards"]]
    trace.append(copy.deepcopy(env.unwrapped.np_random.bit_generator.state))
    return trace


def test_predicting_leaves_a_seeded_highway_episode_bit_identical() -> None:
    plain, probed = _highway_episode(False), _highway_episode(True)
    assert len(plain) == len(probed)
    for a, b in zip(plain, probed, strict=True):
        if isinstance(a, dict):
            assert a.keys() == b.keys()
            assert all(np.array_equal(a[key], b[key]) for key in a), (a, b)
        else:
            assert np.array_equal(a, b), (a, b)


def test_highway_passes_the_contract_check() -> None:
    env = SnapshotPredictor(gym.make("highway-fast-v0"), signals=highway_signals)
    assert env.safe_action == 4  # SLOWER on highway-v0's meta-actions
    check_signal_predictor(env, horizon=1, num_steps=2)


def test_highway_signals_on_intersection_use_its_slower_action() -> None:
    env = SnapshotPredictor(gym.make("intersection-v2"), signals=highway_signals)
    _, info = env.reset(seed=0)
    assert env.safe_action == 0  # intersection-v2's longitudinal actions start with SLOWER
    assert set(info["signals"]) == set(highway_signals.names)
    assert all(np.isfinite(v) for v in info["signals"].values())


def test_shield_vetoes_faster_into_a_slower_lead_on_highway() -> None:
    """Seed 0: always-FASTER closes on the lead; the shield brakes before ttc falls below 1.5 s."""
    env = ShieldWrapper(
        SnapshotPredictor(gym.make("highway-fast-v0"), signals=highway_signals),
        "G(ttc >= 1.5) & G(lead_gap >= 5)",
        horizon=2,
    )
    env.reset(seed=0)
    executed = []
    for _ in range(6):
        _, _, terminated, _, info = env.step(3)
        executed.append(info["shield"]["executed"])
        assert not info["crashed"] and not terminated
    assert any(action != 3 for action in executed)


def test_crowdnav_snapshot_equals_its_own_stepping() -> None:
    """Exact by construction (the contract check on CrowdNav-v0, ~20 s, runs in
    benchmarks/predictors_error.py)."""
    env = SnapshotPredictor(gym.make("evoplan/CrowdNav-v0"))
    env.reset(seed=3)
    plan = np.array([[1, 2, 3]])
    predicted = env.predict_signals(plan)
    for k in range(3):
        _, _, _, _, info = env.step(int(plan[0, k]))
        for name in env.signal_names:
            assert predicted[name][0, k] == info["signals"][name], name


def test_bad_arguments_name_the_fix() -> None:
    with pytest.raises(ValueError, match="signal_names="):
        SnapshotPredictor(gym.make("CartPole-v1"), cartpole_signals, safe_action=0)
    with pytest.raises(ValueError, match="safe_action="):
        SnapshotPredictor(gym.make("CartPole-v1"), cartpole_signals, signal_names=("x",))
    with pytest.raises(ValueError, match="get_state and set_state together"):
        SnapshotPredictor(gym.make("CartPole-v1"), highway_signals, get_state=lambda env: None)
    with pytest.raises(ValueError, match="DiscreteMetaAction"):
        SnapshotPredictor(
            gym.make("highway-fast-v0", config={"action": {"type": "ContinuousAction"}}),
            signals=highway_signals,
        )
