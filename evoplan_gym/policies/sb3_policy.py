"""An SB3 model behind the policy interface, with the frame-stack memory our PPO is trained with.

Our CrowdNav PPO sees the last ``frame_stack`` observations (with the route hint), stacked as
SB3's ``VecFrameStack`` stacks them (oldest first, zeros before the episode's first frame). The
stack is the policy's memory: :meth:`SB3Policy.predict` keeps it itself when no ``state`` is
given (cleared by :meth:`SB3Policy.reset` or ``episode_start``), or takes and returns it as
``state`` like a recurrent SB3 policy. Observations already stacked (an env under
``VecFrameStack``) go straight to the model.

What the policy needs besides its weights is saved in the SB3 zip as the model attribute
``evoplan_meta`` (``{"env", "frame_stack", "route_hint"}``); a user's zip without it acts on the
raw observation.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from evoplan_gym.extras import require
from evoplan_gym.policies.base import batch, unbatch
from evoplan_gym.policies.features import crowdnav_env, with_hint

__all__ = ["SB3Policy", "load_sb3_model"]

_ALGORITHMS = ("PPO", "A2C", "DQN")


def load_sb3_model(path: str | os.PathLike[str]) -> Any:
    """An SB3 zip as the algorithm it was saved by (PPO, A2C or DQN, read from the zip)."""
    sb3 = require("stable_baselines3", "sb3", "a learned policy")
    from stable_baselines3.common.save_util import load_from_zip_file

    data, _, _ = load_from_zip_file(Path(path), load_data=True, device="cpu")
    policy_class = str(getattr((data or {}).get("policy_class"), "__module__", ""))
    name = "DQN" if ".dqn." in policy_class else "PPO"
    errors = []
    for algorithm in (name, *(a for a in _ALGORITHMS if a != name)):
        try:
            return getattr(sb3, algorithm).load(Path(path), device="cpu")
        except (KeyError, ValueError, TypeError, AttributeError) as error:
            errors.append(f"{algorithm}: {error}")
    raise ValueError(f"{path}: not an SB3 PPO/A2C/DQN zip ({'; '.join(errors)})")


class SB3Policy:
    """An SB3 model with our interface; see the module docstring.

    :param model: the SB3 model (its ``policy`` gives probabilities for Categorical policies).
    :param env: the env it acts in (CrowdNav: where the route hint is read).
    """

    def __init__(self, model: Any, env: gym.Env[Any, Any] | None = None) -> None:
        self.model = model
        meta = dict(getattr(model, "evoplan_meta", None) or {})
        self.frame_stack = int(meta.get("frame_stack", 1))
        self.route_hint = bool(meta.get("route_hint", False))
        self.env_kind = meta.get("env")
        self.n_actions = int(model.action_space.n)
        shape = model.observation_space.shape
        self.width = int(shape[0]) // self.frame_stack  # one frame, as the model takes it
        self._env = crowdnav_env(env) if env is not None and self.route_hint else None
        self._stack: npt.NDArray[np.float32] | None = None

    @classmethod
    def load(cls, path: str | os.PathLike[str], env: gym.Env[Any, Any] | None = None) -> SB3Policy:
        return cls(load_sb3_model(path), env)

    # ------------------------------------------------------------------ memory
    def _frames(self, observations: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        if self.route_hint:
            return with_hint(observations, self._env, self.width)
        return observations

    def _advance(
        self,
        observations: npt.NDArray[np.float32],
        state: npt.NDArray[np.float32] | None,
        episode_start: npt.ArrayLike | None,
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32] | None]:
        """The model input for this step, and the stack after it (None: already stacked)."""
        full = self.width * self.frame_stack
        if self.frame_stack > 1 and observations.shape[1] == full:
            return observations, None
        frames = self._frames(observations)
        if self.frame_stack == 1:
            return frames, None
        n = len(frames)
        stack = np.zeros((n, full), np.float32) if state is None else np.array(state, np.float32)
        if stack.shape != (n, full):
            raise ValueError(f"state must be the ({n}, {full}) frame stack, got {stack.shape}")
        if episode_start is not None:
            stack[np.asarray(episode_start, dtype=bool).reshape(n)] = 0.0
        stack = np.concatenate([stack[:, self.width :], frames], axis=1)
        return stack, stack

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: npt.ArrayLike | None = None,
        deterministic: bool = True,
    ) -> tuple[npt.NDArray[np.int64], Any]:
        """SB3's ``predict``; the frame stack is the state (kept here when ``state`` is None)."""
        observations, batched = batch(observation)
        own = state is None
        if own and self._stack is not None and len(self._stack) != len(observations):
            self._stack = None
        inputs, stack = self._advance(observations, self._stack if own else state, episode_start)
        actions, _ = self.model.predict(inputs, deterministic=deterministic)
        if own:
            self._stack = stack
        return unbatch(np.asarray(actions, dtype=np.int64).reshape(-1), batched), stack

    def action_probabilities(self, observation: Any) -> npt.NDArray[np.float64]:
        """``pi(b | obs)`` for the next ``predict`` on this observation (memory not advanced)."""
        torch = require("torch", "sb3", "a learned policy")
        observations, _ = batch(observation)
        stack = (
            self._stack
            if self._stack is not None and len(self._stack) == len(observations)
            else None
        )
        inputs, _ = self._advance(observations, stack, None)
        policy = self.model.policy
        obs_tensor, _ = policy.obs_to_tensor(inputs)
        with torch.no_grad():
            if hasattr(policy, "get_distribution"):
                probs = policy.get_distribution(obs_tensor).distribution.probs
            else:  # DQN: greedy, one-hot
                q = policy.q_net(obs_tensor)
                probs = torch.nn.functional.one_hot(q.argmax(dim=1), self.n_actions)
        return np.asarray(probs.cpu().numpy(), dtype=np.float64)

    def reset(self) -> None:
        """Forget the frame stack (call at each episode start)."""
        self._stack = None
