"""Tests for evoplan_gym.predictor: the SignalPredictor protocol, its lookup and its checker.

A small but real env implements the protocol; each contract defect is a subclass overriding one
thing, and the checker must reject it with a message naming the problem.
"""

from __future__ import annotations

import re
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

from evoplan_gym.predictor import (
    SignalPredictor,
    SignalPredictorError,
    check_signal_predictor,
    find_signal_predictor,
)
from tests.helpers.corridor import STOP, CorridorEnv

# --- one defect each -------------------------------------------------------------------------


class MutatesState(CorridorEnv):
    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        out = super().predict_signals(actions)
        self._obstacle += self._obstacle_v * self.DT  # moves the real obstacle
        return out


class ConsumesRng(CorridorEnv):
    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        out = super().predict_signals(actions)
        out["gap"] = out["gap"] + self.np_random.normal(0.0, 0.01, size=out["gap"].shape)
        return out


class WrongShape(CorridorEnv):
    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        return {name: value.T for name, value in super().predict_signals(actions).items()}


class MissingName(CorridorEnv):
    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        out = super().predict_signals(actions)
        del out["gap"]
        return out


class ExtraName(CorridorEnv):
    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        out = super().predict_signals(actions)
        return {**out, "heading": np.zeros_like(out["gap"])}


class NonFinite(CorridorEnv):
    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        out = super().predict_signals(actions)
        out["gap"] = np.where(out["gap"] > 3.0, np.inf, out["gap"])  # "out of sensor range"
        return out


class RowsCoupled(CorridorEnv):
    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        return super().predict_signals(np.broadcast_to(actions[:1], actions.shape))


class SafeActionOutside(CorridorEnv):
    safe_action = 3


class InfoMissingName(CorridorEnv):
    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = super().step(action)
        del info["signals"]["gap"]
        return observation, reward, terminated, truncated, info


class InfoNotFloat(CorridorEnv):
    def _signals(self) -> dict[str, Any]:
        return {name: np.array([value]) for name, value in super()._signals().items()}


class NonDeterministicPredict(CorridorEnv):
    def __init__(self) -> None:
        super().__init__()
        self._noise = np.random.default_rng()

    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        out = super().predict_signals(actions)
        out["gap"] = out["gap"] + self._noise.normal(0.0, 0.01, size=out["gap"].shape)
        return out


class NonDeterministicEnv(CorridorEnv):
    def __init__(self) -> None:
        super().__init__()
        self._unseeded = np.random.default_rng()

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._obstacle_v = float(self._unseeded.uniform(-0.1, 0.1))
        return super().step(action)


class NamesNotTuple(CorridorEnv):
    signal_names = ["speed", "gap"]  # type: ignore[assignment]  # noqa: RUF012


class IntegerDtype(CorridorEnv):
    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        return {name: v.astype(np.int64) for name, v in super().predict_signals(actions).items()}


class WritesActions(CorridorEnv):
    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        actions[:, 0] = STOP  # "the first step always brakes", written into the caller's array
        return super().predict_signals(actions)


class RejectsOneStep(CorridorEnv):
    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        if actions.shape[1] < 2:
            raise ValueError("need at least 2 steps")
        return super().predict_signals(actions)


class BoxActions(CorridorEnv):
    def __init__(self) -> None:
        super().__init__()
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)


DEFECTS = [
    (MutatesState, ["changed the env's trajectory", "observation"]),
    (ConsumesRng, ["drew from the env's random number generator", "np_random"]),
    (WrongShape, ["has shape (5, 3), expected (3, 5)", "'speed'"]),
    (MissingName, ["wrong signal names", "missing ['gap']", "extra []"]),
    (ExtraName, ["wrong signal names", "missing []", "extra ['heading']"]),
    (NonFinite, ["['gap']", "is non-finite", "inf"]),
    (RowsCoupled, ["rows are not independent", "row 1"]),
    (SafeActionOutside, ["safe_action=3 is not in env.action_space", "0..2"]),
    (InfoMissingName, ["info['signals'] after step 0", "missing ['gap']"]),
    (InfoNotFloat, ["info['signals']['speed'] after reset(seed=0)", "expected a float"]),
    (NonDeterministicPredict, ["predict_signals is not deterministic", "'gap'"]),
    (NonDeterministicEnv, ["env is not deterministic under reset(seed=...)"]),
    (NamesNotTuple, ["signal_names must be a tuple of str"]),
    (IntegerDtype, ["dtype int64", "expected a float dtype"]),
    (WritesActions, ["modified its `actions` argument in place"]),
    (RejectsOneStep, ["raised on a valid input", "shape (1, 1)", "ValueError: need at least 2"]),
    (BoxActions, ["Discrete", "Box"]),
]


# --- the valid env ---------------------------------------------------------------------------


def test_corridor_env_passes_gymnasium_check_env() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(CorridorEnv(), skip_render_check=True)


@pytest.mark.parametrize("seed", [0, 1, 12345])
def test_corridor_env_passes_check_signal_predictor(seed: int) -> None:
    check_signal_predictor(CorridorEnv(), seed=seed)


def test_check_signal_predictor_accepts_wrapped_env_and_resets_on_episode_end() -> None:
    seeds: list[int | None] = []

    class RecordsSeeds(CorridorEnv):
        def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
            seeds.append(seed)
            return super().reset(seed=seed, options=options)

    env = gym.wrappers.RecordEpisodeStatistics(
        gym.wrappers.TimeLimit(RecordsSeeds(), max_episode_steps=3)
    )
    check_signal_predictor(env, seed=0, num_steps=10)
    # Truncated after steps 2, 5 and 8: every run goes on from reset(seed=0 + 1 + t).
    assert {3, 6, 9} <= set(seeds)


def test_defect_is_caught_through_wrappers_and_early_episode_ends() -> None:
    env = gym.wrappers.TimeLimit(MutatesState(), max_episode_steps=2)
    with pytest.raises(SignalPredictorError, match="changed the env's trajectory"):
        check_signal_predictor(env, num_steps=6)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    horizon=st.integers(1, 8),
    num_steps=st.integers(1, 30),
    max_episode_steps=st.integers(1, 12),
)
def test_valid_env_passes_for_any_settings(
    seed: int, horizon: int, num_steps: int, max_episode_steps: int
) -> None:
    env = gym.wrappers.TimeLimit(CorridorEnv(), max_episode_steps=max_episode_steps)
    check_signal_predictor(env, seed=seed, horizon=horizon, num_steps=num_steps)


# --- the defects -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("env_class", "fragments"), DEFECTS, ids=[env_class.__name__ for env_class, _ in DEFECTS]
)
def test_checker_names_each_defect(env_class: type[CorridorEnv], fragments: list[str]) -> None:
    with pytest.raises(SignalPredictorError) as excinfo:
        check_signal_predictor(env_class())
    message = str(excinfo.value)
    for fragment in fragments:
        assert fragment in message
    assert "\nFix: " in message
    assert "Bring your own env" in message


def test_signal_predictor_error_is_an_assertion_error() -> None:
    assert issubclass(SignalPredictorError, AssertionError)


def test_checker_rejects_env_without_the_protocol() -> None:
    with pytest.raises(SignalPredictorError, match="does not implement the SignalPredictor"):
        check_signal_predictor(gym.make("CartPole-v1"))


@pytest.mark.parametrize(("horizon", "num_steps"), [(0, 10), (5, 0)])
def test_checker_rejects_bad_arguments(horizon: int, num_steps: int) -> None:
    with pytest.raises(ValueError, match="must be >= 1"):
        check_signal_predictor(CorridorEnv(), horizon=horizon, num_steps=num_steps)


# --- the protocol and its lookup -------------------------------------------------------------


class DuckPredictor:
    """Not an env at all: the protocol is structural."""

    signal_names = ("speed",)
    safe_action = 0

    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        return {"speed": np.zeros(actions.shape)}


def test_protocol_isinstance() -> None:
    assert isinstance(CorridorEnv(), SignalPredictor)
    assert isinstance(DuckPredictor(), SignalPredictor)
    assert not isinstance(gym.make("CartPole-v1").unwrapped, SignalPredictor)
    assert not isinstance(object(), SignalPredictor)


def test_find_signal_predictor_on_a_bare_env() -> None:
    env = CorridorEnv()
    assert find_signal_predictor(env) is env


def test_find_signal_predictor_through_wrappers() -> None:
    base = CorridorEnv()
    env = gym.wrappers.RecordEpisodeStatistics(
        gym.wrappers.TimeLimit(gym.wrappers.OrderEnforcing(base), max_episode_steps=5)
    )
    assert not hasattr(env, "predict_signals")  # Gymnasium 1.x wrappers don't forward it
    assert find_signal_predictor(env) is base


def test_find_signal_predictor_prefers_the_outermost_implementation() -> None:
    class PredictingWrapper(gym.Wrapper[np.ndarray, int, np.ndarray, int]):
        signal_names = ("speed",)
        safe_action = STOP

        def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
            return {"speed": np.zeros(actions.shape)}

    outer = PredictingWrapper(gym.wrappers.TimeLimit(CorridorEnv(), max_episode_steps=5))
    assert find_signal_predictor(gym.wrappers.RecordEpisodeStatistics(outer)) is outer


def test_find_signal_predictor_error_on_cartpole() -> None:
    with pytest.raises(TypeError) as excinfo:
        find_signal_predictor(gym.make("CartPole-v1"))
    message = str(excinfo.value)
    assert "CartPoleEnv does not implement the SignalPredictor protocol" in message
    assert "missing (or None): signal_names, safe_action, predict_signals." in message
    assert "evoplan_gym.predictor.SignalPredictor docstring" in message
    assert "Bring your own env" in message
    assert "TimeLimit" in message  # the searched wrapper stack


def test_find_signal_predictor_error_lists_only_the_missing_members() -> None:
    class NoPredict(CorridorEnv):
        predict_signals = None  # type: ignore[assignment]

    with pytest.raises(TypeError) as excinfo:
        find_signal_predictor(gym.wrappers.TimeLimit(NoPredict(), max_episode_steps=5))
    missing = re.search(r"missing \(or None\): ([^.]*)\.", str(excinfo.value))
    assert missing is not None
    assert missing.group(1) == "predict_signals"
