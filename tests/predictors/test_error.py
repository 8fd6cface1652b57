"""measure_prediction_error: zero for a snapshot, the true offset for a biased model."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401 (registers the highway-env ids)
import numpy as np
import pytest

from evoplan_gym.predictors import (
    SnapshotPredictor,
    highway_signals,
    measure_prediction_error,
)
from evoplan_gym.predictors.error import QUANTILES


class BiasedCorridor(gym.Env[Any, Any]):
    """A robot moving 0.25 m per FORWARD; its model predicts the gap 0.1 m too large."""

    signal_names, safe_action = ("gap",), 0
    action_space = gym.spaces.Discrete(2)
    observation_space = gym.spaces.Box(-10.0, 10.0, (1,))

    def reset(self, *, seed: int | None = None, options: Any = None) -> Any:
        super().reset(seed=seed)
        self.gap, self.t = 5.0, 0
        return np.array([self.gap], np.float32), {"signals": {"gap": self.gap}}

    def step(self, action: int) -> Any:
        self.gap -= 0.25 * action
        self.t += 1
        obs = np.array([self.gap], np.float32)
        return obs, 0.0, False, self.t >= 12, {"signals": {"gap": self.gap}}

    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        return {"gap": self.gap - 0.25 * np.cumsum(actions, axis=1) + 0.1}


def test_a_biased_model_measures_its_bias_at_every_step_and_quantile() -> None:
    report = measure_prediction_error(BiasedCorridor(), episodes=2, horizon=5, progress=False)
    assert np.allclose(report.quantiles["gap"], 0.1)
    assert len(report.quantiles["gap"]) == len(QUANTILES)
    # 12 steps per episode in blocks of 5: steps 1-2 of a block are reached 3 times, 3-5 twice.
    assert report.samples == [6, 6, 4, 4, 4]
    assert "| gap |" in report.table()


def test_policy_held_plans_and_the_plot(tmp_path: Any) -> None:
    report = measure_prediction_error(
        BiasedCorridor(), policy=lambda obs: 1, episodes=1, horizon=3, progress=False
    )
    assert np.allclose(report.quantiles["gap"], 0.1)
    assert report.plot(tmp_path / "error.png").stat().st_size > 0


def test_snapshot_on_highway_has_zero_error() -> None:
    env = SnapshotPredictor(gym.make("highway-fast-v0"), signals=highway_signals)
    report = measure_prediction_error(env, episodes=1, horizon=2, seed=4, progress=False)
    assert sum(report.samples) > 0
    assert all(np.all(np.asarray(q) == 0) for q in report.quantiles.values())


def test_bad_counts_are_refused() -> None:
    with pytest.raises(ValueError, match="episodes and horizon"):
        measure_prediction_error(BiasedCorridor(), episodes=0)
