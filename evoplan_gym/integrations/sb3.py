"""Stable-Baselines3 glue for the shield: the policy prior from the main process, and the buffer.

- :class:`ShieldedPolicy` wraps an SB3 model (or any policy object) with SB3's ``predict``
  signature; each call computes the policy's action probabilities in the main process and hands
  them to every sub-env's :class:`~evoplan_gym.wrappers.ShieldWrapper` for its next step. A prior
  pickled into SubprocVecEnv workers would go stale as the policy trains; this one cannot.
- :class:`ShieldBufferCallback` makes SB3 store the *executed* action (the default) or the
  proposed one in its rollout/replay buffer, and recomputes PPO/A2C log-probabilities to match.
- :func:`action_probabilities`: ``pi(b | obs)`` of an SB3 model (Categorical policies), of an
  object with an ``action_probabilities(obs)`` method (e.g. a BC MLP), or ``None`` for a policy
  without probabilities, which the shield then treats as one-hot on its proposed action.

Discrete actions only, like the shield.
"""

from __future__ import annotations

from typing import Any, Literal

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from evoplan_gym.extras import require

require("torch", "sb3", __name__)
require("stable_baselines3", "sb3", __name__)

import torch as th  # noqa: E402 (after the check that names the extra)
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.vec_env import VecEnv  # noqa: E402

__all__ = ["ShieldBufferCallback", "ShieldedPolicy", "action_probabilities"]


def action_probabilities(policy: Any, observation: Any) -> npt.NDArray[np.float64] | None:
    """``pi(b | obs)`` per env, shape ``(n_envs, n_actions)``, or ``None`` if it has none.

    :param policy: an SB3 model (its ``policy.get_distribution`` must give a Categorical), or any
        object with ``action_probabilities(observation) -> array``.
    :param observation: one observation or a batch, as for SB3's ``predict``.
    """
    own = getattr(policy, "action_probabilities", None)
    if callable(own):
        return np.atleast_2d(np.asarray(own(observation), dtype=np.float64))
    sb3_policy = getattr(policy, "policy", None)
    if sb3_policy is None or not hasattr(sb3_policy, "get_distribution"):
        return None  # e.g. DQN: no probabilities, counts as one-hot
    obs_tensor, _ = sb3_policy.obs_to_tensor(observation)
    with th.no_grad():
        distribution = sb3_policy.get_distribution(obs_tensor).distribution
    probs = getattr(distribution, "probs", None)
    if probs is None:
        return None
    return np.atleast_2d(probs.cpu().numpy().astype(np.float64))


class ShieldedPolicy:
    """An SB3-style policy whose probabilities reach the shield of each env it acts in.

    >>> # policy = ShieldedPolicy(PPO.load("ppo.zip"), vec_env)
    >>> # actions, state = policy.predict(obs, deterministic=True)
    >>> # obs, rewards, dones, infos = vec_env.step(actions)   # the shields use pi(b | obs)

    :param model: an SB3 model, or any object with SB3's ``predict`` (and optionally
        ``action_probabilities(obs)``).
    :param env: the SB3 ``VecEnv`` or Gymnasium env the actions go to; each sub-env holds a
        :class:`~evoplan_gym.wrappers.ShieldWrapper` somewhere in its wrapper stack.
    """

    def __init__(self, model: Any, env: VecEnv | gym.Env[Any, Any]) -> None:
        self.model = model
        self.env = env

    def predict(
        self,
        observation: Any,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """SB3's ``predict``; also sends ``pi(b | obs)`` to the shields for their next step."""
        actions, state = self.model.predict(
            observation, state=state, episode_start=episode_start, deterministic=deterministic
        )
        probabilities = action_probabilities(self.model, observation)
        if probabilities is not None:
            if isinstance(self.env, VecEnv):
                for index, row in enumerate(probabilities):
                    self.env.env_method("set_action_probabilities", row, indices=index)
            else:
                self.env.get_wrapper_attr("set_action_probabilities")(probabilities[0])
        return actions, state


class ShieldBufferCallback(BaseCallback):
    """Make SB3 store the shield's executed (default) or proposed action in its buffer.

    SB3 stores the action its policy sampled, which is the *proposed* one; with
    ``record="executed"`` this callback overwrites it with ``info["shield"]["executed"]`` after
    each env step (and, for PPO/A2C, the stored log-probability with the executed action's), so
    the learner is credited with what actually happened. Envs without a shield are left alone.

    :param record: ``"executed"`` or ``"proposed"`` (SB3's own behaviour; the callback is then a
        no-op, kept so the choice is explicit in a training script).
    """

    def __init__(self, record: Literal["executed", "proposed"] = "executed") -> None:
        super().__init__()
        if record not in ("executed", "proposed"):
            raise ValueError(f"record must be 'executed' or 'proposed', got {record!r}")
        self.record = record

    def _on_step(self) -> bool:
        if self.record == "proposed":
            return True
        infos = self.locals["infos"]
        shielded = [i for i, info in enumerate(infos) if "shield" in info]
        if not shielded:
            return True
        executed = np.array([infos[i]["shield"]["executed"] for i in shielded])
        for key in ("actions", "buffer_actions"):  # on-policy, off-policy algorithms
            stored = self.locals.get(key)
            if isinstance(stored, np.ndarray):
                stored.reshape(len(infos), -1)[shielded, 0] = executed
        log_probs, obs_tensor = self.locals.get("log_probs"), self.locals.get("obs_tensor")
        if isinstance(log_probs, th.Tensor) and obs_tensor is not None:
            actions = th.as_tensor(self.locals["actions"].reshape(-1), device=log_probs.device)
            policy: Any = self.model.policy  # an ActorCriticPolicy when log_probs exist
            with th.no_grad():
                _, fresh, _ = policy.evaluate_actions(obs_tensor, actions)
            log_probs.copy_(fresh.reshape(log_probs.shape))
        return True
