"""The policy an evaluation runs, behind one interface: SB3-style ``predict``.

Every policy the runner meets has ``predict(obs, state=None, episode_start=None,
deterministic=True) -> (action, state)``, ``action_probabilities(obs)`` (``pi(b | obs)`` for
every action, the shield's alpha prior) and ``reset()`` (called after each ``env.reset``).
:func:`resolve_policy` is the runner's only way to get one, so the source of policies can change
in one place.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym

from evoplan_gym.eval.records import file_sha256
from evoplan_gym.policies import Policy, load_policy
from evoplan_gym.policies.registry import CHECKPOINTS, checkpoint_path, code_policy_sha256

__all__ = ["PolicySource", "resolve_policy"]


@dataclass(frozen=True)
class PolicySource:
    """Where a policy came from, for the records.

    :param policy_id: the name or path given.
    :param sha256: of the checkpoint file for a learned policy or a path; of the sources that
        define a code policy (an expert; :func:`.code_policy_sha256`), so editing it changes it.
    """

    policy_id: str
    sha256: str


def resolve_policy(name_or_path: str, env: gym.Env[Any, Any]) -> tuple[Policy, PolicySource]:
    """The policy ``name_or_path`` for ``env`` (:func:`~evoplan_gym.policies.load_policy`), and
    its source for the records.

    :raises ValueError: unknown name, or a policy that does not fit the env.
    """
    try:
        policy = load_policy(name_or_path, env=env)
    except (TypeError, ValueError) as error:  # e.g. an expert of another env
        raise ValueError(f"--policy {name_or_path}: {error}") from None
    torch = sys.modules.get("torch")
    if torch is not None:
        # One step of a small network at a time: torch's intra-op threads only contend with the
        # other workers (measured: 15x the CPU time per PPO episode with 2 threads on 2 cores).
        torch.set_num_threads(1)
    if name_or_path in CHECKPOINTS:
        sha = file_sha256(checkpoint_path(name_or_path))
    elif Path(name_or_path).is_file():
        sha = file_sha256(name_or_path)
    else:  # a code policy (an expert): editing its sources changes the hash
        sha = code_policy_sha256(name_or_path)
    return policy, PolicySource(name_or_path, sha)
