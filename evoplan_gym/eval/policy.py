"""The policy an evaluation runs, behind one interface: SB3-style ``predict``.

Every policy the runner meets has ``predict(obs, state=None, episode_start=None,
deterministic=True) -> (action, state)``, ``action_probabilities(obs)`` (``pi(b | obs)`` for
every action, the shield's alpha prior) and ``reset()`` (called after each ``env.reset``).
:func:`resolve_policy` is the runner's only way to get one, so the source of policies can change
in one place.
"""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from evoplan_gym.eval.records import file_sha256

__all__ = ["EvalPolicy", "PolicySource", "resolve_policy"]


class EvalPolicy(Protocol):
    """What the runner calls (the interface of ``evoplan_gym.policies.load_policy``)."""

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Any, Any]: ...

    def action_probabilities(self, observation: Any) -> npt.NDArray[np.float64]: ...

    def reset(self) -> None: ...


@dataclass(frozen=True)
class PolicySource:
    """Where a policy came from, for the records.

    :param policy_id: the name or path given.
    :param sha256: of the checkpoint file for a path; of the implementing module's source for a
        code policy (an expert), so editing the expert changes the hash.
    """

    policy_id: str
    sha256: str


# ==== MERGE POINT ================================================================================
# Until evoplan_gym.policies.load_policy lands, the reference policies are adapted here. At merge,
# replace _load_policy's body by ``return load_policy(name_or_path, env=env)`` and delete the
# _ReferenceAdapter and _EXPERTS; resolve_policy and the runner stay as they are.


class _ReferenceAdapter:
    """A reference policy (``policy(obs) -> int``, or ``driver(obs, info)``) through the
    EvalPolicy interface; a fresh instance per episode.

    They are deterministic, so ``action_probabilities`` is one-hot on the action taken for that
    observation (computed once: the CrowdNav expert keeps a plan between calls).
    """

    def __init__(self, implementation: type, env: gym.Env[Any, Any], takes_info: bool) -> None:
        self.implementation = implementation
        self._env, self._takes_info = env, takes_info
        space = env.action_space
        assert isinstance(space, gym.spaces.Discrete)
        self._n = int(space.n)
        self.reset()

    def reset(self) -> None:
        self._act = self.implementation(self._env)
        self._last: tuple[Any, int] | None = None

    def _action(self, observation: Any) -> int:
        if self._last is None or self._last[0] is not observation:
            # The driving expert plans with the env's predictor and reads no info.
            args = (observation, {}) if self._takes_info else (observation,)
            self._last = (observation, int(self._act(*args)))
        return self._last[1]

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Any, Any]:
        return np.int64(self._action(observation)), state

    def action_probabilities(self, observation: Any) -> npt.NDArray[np.float64]:
        return np.eye(self._n)[self._action(observation)]


# name -> (module, class, called with info)
_EXPERTS: dict[str, tuple[str, str, bool]] = {
    "crowdnav-expert": ("evoplan_gym.policies.crowdnav_experts", "CrowdNavExpert", False),
    "crowdnav-forward-greedy": (
        "evoplan_gym.policies.crowdnav_experts",
        "ForwardGreedyPolicy",
        False,
    ),
    "driving-expert": ("evoplan_gym.policies.driving_drivers", "ExpertDriver", True),
}


def _load_policy(name_or_path: str, env: gym.Env[Any, Any]) -> EvalPolicy:
    if name_or_path not in _EXPERTS:
        raise ValueError(
            f"--policy: unknown policy {name_or_path!r}; available: {', '.join(_EXPERTS)}"
        )
    module, name, takes_info = _EXPERTS[name_or_path]
    if not isinstance(env.action_space, gym.spaces.Discrete):
        raise ValueError(f"--policy {name_or_path} needs a Discrete action space")
    try:
        return _ReferenceAdapter(getattr(importlib.import_module(module), name), env, takes_info)
    except TypeError as error:  # an expert of another env: "needs a CrowdNav-v0 env, ..."
        raise ValueError(f"--policy {name_or_path}: {error}") from None


# ==== END MERGE POINT ============================================================================


def resolve_policy(name_or_path: str, env: gym.Env[Any, Any]) -> tuple[EvalPolicy, PolicySource]:
    """The policy ``name_or_path`` for ``env``, and its source for the records.

    :raises ValueError: unknown name, or a policy that does not fit the env.
    """
    policy = _load_policy(name_or_path, env)
    if Path(name_or_path).is_file():
        sha = file_sha256(name_or_path)
    else:
        implementation = getattr(policy, "implementation", type(policy))
        source = inspect.getsourcefile(implementation)
        if source is None:
            raise ValueError(f"--policy {name_or_path}: cannot locate its source to hash it")
        sha = file_sha256(source)
    return policy, PolicySource(name_or_path, sha)
