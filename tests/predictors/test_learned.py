"""LearnedPredictor on CartPole: the contract, a held-out error well below the signal's spread,
and save/load."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from evoplan_gym.predictor import check_signal_predictor
from evoplan_gym.predictors import (
    LearnedPredictor,
    SignalModel,
    SnapshotPredictor,
    fit_signal_model,
)
from tests.predictors.test_snapshot import cartpole_signals


def cartpole_with_signals() -> SnapshotPredictor:
    # SnapshotPredictor only adds info["signals"] here; the LearnedPredictor above it predicts.
    return SnapshotPredictor(
        gym.make("CartPole-v1"), cartpole_signals, signal_names=("x", "theta"), safe_action=0
    )


def test_learned_cartpole_predictor(tmp_path: Path) -> None:
    env = cartpole_with_signals()
    model, held_out = fit_signal_model(
        env,
        signal_names=("x", "theta"),
        safe_action=0,
        episodes=30,
        horizon=3,
        hidden=32,
        epochs=200,
        progress=False,
    )
    # theta spans about +-0.2 rad in these episodes; the model is far better than a constant.
    assert held_out["theta"][0] < 0.01, held_out
    learned = LearnedPredictor(cartpole_with_signals(), model)
    check_signal_predictor(learned, horizon=3, num_steps=10)
    loaded = LearnedPredictor(
        cartpole_with_signals(), SignalModel.load(model.save(tmp_path / "m.pt"))
    )
    plans = np.random.default_rng(0).integers(0, 2, size=(8, 2))
    for wrapped in (learned, loaded):
        wrapped.reset(seed=9)
    a, b = learned.predict_signals(plans), loaded.predict_signals(plans)
    assert all(np.array_equal(a[name], b[name]) for name in ("x", "theta"))
