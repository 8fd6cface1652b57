"""``substitute``: the most robust candidate vs. the certified one nearest the proposed action."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from evoplan_gym.wrappers.shield import ShieldWrapper, StopOnVetoWrapper

FORMULA = "G(gap >= 0.5)"
FAST, SLOW, STOP, REVERSE = 0, 1, 2, 3  # ordered by intensity, as Driving's keywords are


class Line(gym.Env[np.ndarray, np.int64]):
    """A car on a line towards a still obstacle; its four actions command 1, 0.5, 0, -1 m/s."""

    signal_names, safe_action = ("gap",), STOP
    action_space = gym.spaces.Discrete(4)
    observation_space = gym.spaces.Box(-10.0, 10.0, (1,))
    VELOCITY = np.array([1.0, 0.5, 0.0, -1.0])
    DT = 0.1

    def __init__(self, gap: float) -> None:
        self.gap = gap

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        super().reset(seed=seed)
        return np.array([self.gap], np.float32), {"signals": {"gap": self.gap}}

    def step(self, action: np.int64) -> Any:
        self.gap -= self.DT * self.VELOCITY[int(action)]
        return np.array([self.gap], np.float32), 0.0, False, False, {"signals": {"gap": self.gap}}

    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        return {"gap": self.gap - self.DT * np.cumsum(self.VELOCITY[actions], axis=1)}


def _shield(gap: float, **kwargs: Any) -> ShieldWrapper[Any]:
    env = Line(gap)
    shield = ShieldWrapper(env, FORMULA, horizon=5, **kwargs)
    shield.reset(seed=0)
    return shield


def test_nearest_takes_the_certified_action_closest_to_the_vetoed_one():
    # From 0.8 m, FAST x 5 ends at 0.3 m (vetoed); SLOW at 0.55, STOP at 0.8, REVERSE at 1.3.
    robust = _shield(0.8).decide(FAST)
    nearest = _shield(0.8, substitute="nearest").decide(FAST)
    assert robust.vetoed and robust.executed == REVERSE  # the most robust
    assert nearest.vetoed and nearest.executed == SLOW
    assert nearest.rho_executed == pytest.approx(0.55 - 0.5)
    # The substitute is certified on its own: proposed, it would pass.
    assert not _shield(0.8, substitute="nearest").decide(SLOW).vetoed
    # One step closer only STOP and REVERSE are certified: the nearest of them is STOP.
    assert _shield(0.7, substitute="nearest").decide(FAST).executed == STOP


def test_with_nothing_certified_nearest_falls_back_to_the_most_robust():
    # From 0.3 m every plan is inside 0.5 m at its first step (REVERSE: 0.4 m).
    robust = _shield(0.3).decide(FAST)
    nearest = _shield(0.3, substitute="nearest").decide(FAST)
    assert robust.rho_executed < 0 and robust.executed == REVERSE
    assert (nearest.executed, nearest.rho_executed) == (robust.executed, robust.rho_executed)


def test_unvetoed_actions_and_the_config_key(tmp_path):
    assert _shield(3.0, substitute="nearest").decide(FAST).executed == FAST
    config = tmp_path / "shield.yaml"
    config.write_text(f"formula: '{FORMULA}'\nsubstitute: nearest\n")
    assert ShieldWrapper.from_config(Line(0.8), config).substitute == "nearest"
    stop = StopOnVetoWrapper.from_config(Line(0.8), config)  # the baseline always stops
    stop.reset(seed=0)
    assert stop.decide(FAST).executed == STOP
    with pytest.raises(ValueError, match="substitute must be 'robust' or 'nearest'"):
        ShieldWrapper(Line(0.8), FORMULA, substitute="gentle")  # type: ignore[arg-type]
