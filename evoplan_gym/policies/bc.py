"""The behaviour-cloned MLP: stateless (the current observation only), torch, two 256 layers.

It is the paper's second navigation agent: a policy without memory, so the shield's substitutions
cannot disturb a hidden state. :class:`BCPolicy` outputs action probabilities (a softmax over
its logits) and saves to one ``.pt`` file holding the weights and what the policy needs to act
(which env, whether it sees the route hint, the teacher and seed it was trained with).

Example::

    policy = BCPolicy.load("crowdnav_bc.pt", env)
    action, _ = policy.predict(obs)
"""

from __future__ import annotations

import io
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.extras import require
from evoplan_gym.policies.base import BasePolicy
from evoplan_gym.policies.features import crowdnav_env, with_hint

__all__ = ["FORMAT", "BCMeta", "BCPolicy", "mlp"]

FORMAT = "evoplan-bc-mlp"
HIDDEN = (256, 256)
EnvKind = Literal["crowdnav", "driving"]


def mlp(inputs: int, outputs: int) -> Any:
    """Two hidden layers of 256 with ReLU: the paper's BC network (a ``torch.nn.Sequential``)."""
    nn = require("torch.nn", "sb3", "a learned policy")
    return nn.Sequential(
        nn.Linear(inputs, HIDDEN[0]),
        nn.ReLU(),
        nn.Linear(HIDDEN[0], HIDDEN[1]),
        nn.ReLU(),
        nn.Linear(HIDDEN[1], outputs),
    )


@dataclass(frozen=True)
class BCMeta:
    """What a BC file says about its network besides the weights."""

    env: EnvKind
    inputs: int  # observation width the network takes (with the route hint, if any)
    n_actions: int
    route_hint: bool  # CrowdNav: the network also sees features.route_hint
    teacher: str = ""
    seed: int = 0
    training: dict[str, Any] = field(default_factory=dict)  # steps, epochs, wall time, ...


class BCPolicy(BasePolicy):
    """A stateless MLP policy; see the module docstring.

    :param network: the torch module (``mlp(meta.inputs, meta.n_actions)``).
    :param env: the env it acts in; CrowdNav policies with the route hint read it from there.
    """

    def __init__(self, network: Any, meta: BCMeta, env: gym.Env[Any, Any] | None = None) -> None:
        self.network = network.eval()
        self.meta = meta
        self.n_actions = meta.n_actions
        self._env = crowdnav_env(env) if env is not None and meta.env == "crowdnav" else None

    def inputs(self, observations: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """The network's input for a batch of env observations (the route hint appended)."""
        if self.meta.route_hint:
            return with_hint(observations, self._env, self.meta.inputs)
        if observations.shape[1] != self.meta.inputs:
            raise ValueError(
                f"observation has {observations.shape[1]} values, the policy takes "
                f"{self.meta.inputs}"
            )
        return observations

    def logits(self, observations: npt.NDArray[np.float32]) -> npt.NDArray[np.float64]:
        torch = require("torch", "sb3", "a learned policy")
        with torch.no_grad():
            out = self.network(torch.as_tensor(self.inputs(observations)))
        return np.asarray(out.numpy(), dtype=np.float64)

    def _probs(self, observations: npt.NDArray[np.float32]) -> npt.NDArray[np.float64]:
        logits = self.logits(observations)
        exp = np.exp(logits - logits.max(axis=1, keepdims=True))
        return exp / exp.sum(axis=1, keepdims=True)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the weights and :class:`BCMeta` to ``path`` (atomically)."""
        torch = require("torch", "sb3", "a learned policy")
        buffer = io.BytesIO()
        torch.save(
            {
                "format": FORMAT,
                "version": 1,
                "meta": asdict(self.meta),
                "state_dict": self.network.state_dict(),
            },
            buffer,
        )
        return atomic_write(path, buffer.getvalue())

    @classmethod
    def load(cls, path: str | os.PathLike[str], env: gym.Env[Any, Any] | None = None) -> BCPolicy:
        """A policy saved by :meth:`save` (weights only: nothing in the file is executed)."""
        torch = require("torch", "sb3", "a learned policy")
        document = torch.load(Path(path), map_location="cpu", weights_only=True)
        if not isinstance(document, dict) or document.get("format") != FORMAT:
            raise ValueError(f"{path}: not a BC policy file (format {FORMAT!r} expected)")
        meta = BCMeta(**document["meta"])
        network = mlp(meta.inputs, meta.n_actions)
        network.load_state_dict(document["state_dict"])
        return cls(network, meta, env)
