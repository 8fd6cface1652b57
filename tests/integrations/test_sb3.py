"""Tests for evoplan_gym.integrations.sb3: the shield inside SB3 VecEnvs and training.

The policy prior must be computed in the main process (ShieldedPolicy) and the executed action
must reach SB3's buffer (ShieldBufferCallback), both checked on the corridor of test_predictor.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from evoplan_gym.integrations.sb3 import (
    ShieldBufferCallback,
    ShieldedPolicy,
    action_probabilities,
)
from evoplan_gym.wrappers import ShieldWrapper
from tests.helpers.corridor import CorridorEnv

FORMULA = "G(gap >= 0.6)"


def _shielded(alpha: float = 0.0, formula: str = FORMULA) -> ShieldWrapper[np.ndarray]:
    return ShieldWrapper(CorridorEnv(), formula, alpha=alpha)


def _vec(kind: type[VecEnv], alpha: float = 0.0, formula: str = FORMULA) -> VecEnv:
    fns = [lambda: Monitor(_shielded(alpha, formula)) for _ in range(2)]
    return SubprocVecEnv(fns, start_method="fork") if kind is SubprocVecEnv else DummyVecEnv(fns)


@pytest.mark.parametrize("kind", [DummyVecEnv, SubprocVecEnv])
def test_shielded_policy_sends_main_process_probabilities(kind: type[VecEnv]) -> None:
    venv = _vec(kind, alpha=0.5)
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=8, seed=0, device="cpu")
    policy = ShieldedPolicy(model, venv)
    obs = venv.reset()
    probabilities = action_probabilities(model, obs)
    assert probabilities is not None and probabilities.shape == (2, 3)
    assert np.allclose(probabilities.sum(axis=1), 1.0)
    for _ in range(40):
        actions, _ = policy.predict(obs, deterministic=True)
        pending = venv.env_method("_probabilities", 0)  # what each shield would use now
        assert np.allclose(np.array(pending), action_probabilities(model, obs))
        obs, _, _, infos = venv.step(actions)
        assert all("shield" in info for info in infos)
    venv.close()


def test_a_policy_without_probabilities_is_none_so_one_hot() -> None:
    venv = _vec(DummyVecEnv)
    model = DQN("MlpPolicy", venv, learning_starts=0, seed=0, device="cpu")
    assert action_probabilities(model, venv.reset()) is None
    ShieldedPolicy(model, venv).predict(venv.reset())
    venv.close()


class _Recorder(ShieldBufferCallback):
    """Checks, after the buffer callback ran, that SB3's locals hold the executed actions."""

    seen: list[tuple[Any, Any]]
    log_prob_errors: list[float]

    def _on_step(self) -> bool:
        result = super()._on_step()
        executed = [info["shield"]["executed"] for info in self.locals["infos"]]
        self.seen.append((self.locals["actions"].reshape(-1).tolist(), executed))
        return result

    def _on_rollout_end(self) -> None:
        # Before the update, the stored log-probabilities must be those of the stored actions.
        buffer, policy = self.model.rollout_buffer, self.model.policy
        with th.no_grad():
            _, log_prob, _ = policy.evaluate_actions(  # type: ignore[operator]
                th.as_tensor(buffer.observations.reshape(-1, 4)),
                th.as_tensor(buffer.actions.reshape(-1)),
            )
        error = np.abs(log_prob.numpy() - buffer.log_probs.reshape(-1)).max()
        self.log_prob_errors.append(float(error))


@pytest.mark.parametrize("record", ["executed", "proposed"])
def test_the_buffer_stores_the_executed_action_by_default(record: Any) -> None:
    venv = _vec(DummyVecEnv, formula="G(speed <= 0.5)")  # vetoes every move: many vetoes
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=32, seed=0, device="cpu")
    callback = _Recorder(record=record)
    callback.seen, callback.log_prob_errors = [], []
    model.learn(64, callback=callback)
    matches = [actions == executed for actions, executed in callback.seen]
    if record == "executed":
        assert all(matches)
        assert max(callback.log_prob_errors) < 1e-5
    else:
        assert not all(matches)  # some vetoes happened, and SB3 kept the proposed actions
    venv.close()


def test_shielded_policy_on_a_single_gym_env() -> None:
    env = Monitor(_shielded(alpha=1.0))
    model = PPO("MlpPolicy", DummyVecEnv([_shielded]), n_steps=8, batch_size=8, device="cpu")
    obs, _ = env.reset(seed=0)
    action, _ = ShieldedPolicy(model, env).predict(obs)
    assert env.get_wrapper_attr("_pending") is not None
    env.step(int(action))
    assert env.get_wrapper_attr("_pending") is None
