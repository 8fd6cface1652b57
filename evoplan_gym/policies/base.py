"""The one interface every acting thing has: SB3's ``predict``, probabilities and ``reset``.

A :class:`Policy` is what :func:`~evoplan_gym.policies.load_policy` returns, whatever is behind
it (a privileged expert, a baseline, a BC MLP, an SB3 model), so the shield's α prior, the SB3
glue and the benchmarks take any of them:

- ``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)`` as
  SB3's: one observation gives a 0-d action array, a batch ``(N, ...)`` gives ``(N,)``. A policy
  with memory returns its state; called without ``state`` it keeps its own, which
  :meth:`Policy.reset` clears.
- ``action_probabilities(obs) -> (N, n_actions)``: ``pi(b | obs)`` (one-hot for deterministic
  experts). It does not advance a policy's memory: call it before ``predict`` on the same obs.
- ``reset()``: call at every episode start, after ``env.reset`` (a policy may be made before
  the env's first reset).

Privileged policies read the env they are bound to, so they act in one env (a batch of one).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

__all__ = ["BasePolicy", "CallablePolicy", "Policy", "RandomPolicy"]

State = Any


@runtime_checkable
class Policy(Protocol):
    """What :func:`~evoplan_gym.policies.load_policy` returns (see the module docstring)."""

    n_actions: int

    def predict(
        self,
        observation: Any,
        state: State | None = None,
        episode_start: npt.ArrayLike | None = None,
        deterministic: bool = True,
    ) -> tuple[npt.NDArray[np.int64], State | None]: ...

    def action_probabilities(self, observation: Any) -> npt.NDArray[np.float64]: ...

    def reset(self) -> None: ...


def batch(observation: Any) -> tuple[npt.NDArray[np.float32], bool]:
    """``observation`` as a float32 ``(N, D)`` batch, and whether it was one already."""
    array = np.asarray(observation, dtype=np.float32)
    if array.ndim == 1:
        return array[None], False
    if array.ndim == 2:
        return array, True
    raise ValueError(f"observation must be (D,) or (N, D), got shape {array.shape}")


def unbatch(actions: npt.NDArray[np.int64], batched: bool) -> npt.NDArray[np.int64]:
    """SB3's convention: ``(N,)`` for a batch, a 0-d array for one observation."""
    return actions if batched else actions.reshape(())


class BasePolicy(ABC):
    """A stateless policy given by its probabilities; subclasses implement :meth:`_probs`."""

    n_actions: int

    @abstractmethod
    def _probs(self, observations: npt.NDArray[np.float32]) -> npt.NDArray[np.float64]:
        """``(N, n_actions)`` probabilities of a ``(N, D)`` batch."""

    def action_probabilities(self, observation: Any) -> npt.NDArray[np.float64]:
        return self._probs(batch(observation)[0])

    def predict(
        self,
        observation: Any,
        state: State | None = None,
        episode_start: npt.ArrayLike | None = None,
        deterministic: bool = True,
    ) -> tuple[npt.NDArray[np.int64], State | None]:
        observations, batched = batch(observation)
        probs = self._probs(observations)
        actions = probs.argmax(axis=1) if deterministic else self._sample(probs)
        return unbatch(actions.astype(np.int64), batched), state

    def _sample(self, probs: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
        rng = getattr(self, "rng", None)
        if rng is None:
            self.rng = rng = np.random.default_rng(0)
        cumulative = probs.cumsum(axis=1)
        draws = rng.random((len(probs), 1)) * cumulative[:, -1:]
        return (draws >= cumulative).sum(axis=1).astype(np.int64)

    def reset(self) -> None:  # noqa: B027 (a no-op is the right default: no memory)
        """Nothing to clear: the policy is stateless."""


class RandomPolicy(BasePolicy):
    """Uniformly random actions from a seeded generator (``deterministic`` is ignored)."""

    def __init__(self, n_actions: int, seed: int = 0) -> None:
        self.n_actions = n_actions
        self.rng = np.random.default_rng(seed)

    def _probs(self, observations: npt.NDArray[np.float32]) -> npt.NDArray[np.float64]:
        return np.full((len(observations), self.n_actions), 1.0 / self.n_actions)

    def predict(
        self,
        observation: Any,
        state: State | None = None,
        episode_start: npt.ArrayLike | None = None,
        deterministic: bool = True,
    ) -> tuple[npt.NDArray[np.int64], State | None]:
        observations, batched = batch(observation)
        actions = self.rng.integers(self.n_actions, size=len(observations)).astype(np.int64)
        return unbatch(actions, batched), state


class CallablePolicy(BasePolicy):
    """A privileged ``decide() -> action`` (an expert reading its env) as a :class:`Policy`.

    :param decide: returns the action for the env's current state (the observation is unused:
        the expert reads the env itself).
    :param probabilities: optional ``() -> (n_actions,)`` distribution; one-hot on the decided
        action when omitted.
    :param reset: called by :meth:`reset` at each episode start.
    :param moment: ``() -> key`` of the env's current step; the decision (and distribution) is
        computed once per key, so asking for probabilities and then predicting does not step a
        stateful expert's plan twice.
    """

    def __init__(
        self,
        n_actions: int,
        decide: Callable[[], int],
        probabilities: Callable[[], npt.NDArray[np.float64]] | None = None,
        reset: Callable[[], None] | None = None,
        moment: Callable[[], object] | None = None,
    ) -> None:
        self.n_actions = n_actions
        self._decider = decide
        self._probabilities = probabilities
        self._reset = reset
        self._moment = moment
        self._cache: tuple[object, int, npt.NDArray[np.float64] | None] | None = None

    def _decision(self) -> tuple[int, npt.NDArray[np.float64] | None]:
        key = self._moment() if self._moment is not None else object()
        if self._cache is None or self._cache[0] != key:
            action = self._decider()
            probs = None if self._probabilities is None else self._probabilities()
            self._cache = (key, action, probs)
        return self._cache[1], self._cache[2]

    def _decide(self) -> int:
        return self._decision()[0]

    def _probs(self, observations: npt.NDArray[np.float32]) -> npt.NDArray[np.float64]:
        if len(observations) != 1:
            raise ValueError(
                f"a privileged policy acts in the one env it reads, got a batch of "
                f"{len(observations)} observations"
            )
        action, given = self._decision()
        if given is not None:
            return np.asarray(given, dtype=np.float64).reshape(1, -1)
        probs = np.zeros((1, self.n_actions))
        probs[0, action] = 1.0
        return probs

    def predict(
        self,
        observation: Any,
        state: State | None = None,
        episode_start: npt.ArrayLike | None = None,
        deterministic: bool = True,
    ) -> tuple[npt.NDArray[np.int64], State | None]:
        observations, batched = batch(observation)
        if len(observations) != 1:
            raise ValueError(
                f"a privileged policy acts in the one env it reads, got a batch of "
                f"{len(observations)} observations"
            )
        action = np.array([self._decide()], dtype=np.int64)
        return unbatch(action, batched), state

    def reset(self) -> None:
        self._cache = None
        if self._reset is not None:
            self._reset()
