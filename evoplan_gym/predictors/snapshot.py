"""SnapshotPredictor: shield any env whose state can be copied, by stepping a copy of it.

Writing an analytic ``predict_signals`` is the price of shielding an env; for a simulator that can
be copied (most pure-Python ones: highway-env's own tree-search agents deep-copy the env) the
exact answer is cheaper to get: copy the current state, step the *real* simulator along each
candidate plan and read the signals. The live env is never stepped, so its state and RNG stay
untouched and a shielded episode is the same, bit for bit, as it would be without predictions.

**Cost.** A decision over N plans of K steps costs at most N x K simulator steps plus N - 1
copies; plans sharing a prefix share its steps (each distinct prefix is simulated once). The
shield's single-step MPC asks every action held for K steps, so N = number of actions. Measured
on highway-fast-v0 (``benchmarks/predictors_highway.py``, ``results/predictors_highway.json``):
one deep copy is about 1 ms, one step 20-30 ms on this machine, so about 0.5 s per decision at
K = 5 with 5 actions.

**What is simulated.** The copy is of ``env.unwrapped`` (or the state your ``get_state`` /
``set_state`` save and restore): wrappers between this one and the base env are not simulated, so
the extractor sees the base env's observation during prediction. Extractors that read the
simulator's state (as :func:`~evoplan_gym.predictors.highway_signals` does) are unaffected.
When a predicted episode ends (terminated or truncated) before K steps, the signals of its last
step are held for the rest of the plan.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from typing import Any, Protocol, SupportsFloat, runtime_checkable

import gymnasium as gym
import numpy as np
import numpy.typing as npt

__all__ = ["SignalExtractor", "SnapshotPredictor"]

#: ``(env, obs, info) -> {name: value}``: reads the signals after a reset or a step.
ExtractFn = Callable[[gym.Env[Any, Any], Any, Mapping[str, Any]], Mapping[str, SupportsFloat]]
#: The safe action, or a function of the env giving it (when it depends on the env's config).
SafeAction = int | Callable[[gym.Env[Any, Any]], int]
_Float = npt.NDArray[np.float64]


@runtime_checkable
class SignalExtractor(Protocol):
    """Reads named signals from an env: the shield's view of a simulator that has none.

    ``names`` are the signals it returns, ``safe_action`` the action the STOP baseline takes
    (or a function of the env returning it), and calling it with ``(env, obs, info)`` after a
    reset or a step returns ``{name: float}`` for every name. ``env`` is the base env
    (``env.unwrapped``, or a copy of it during prediction).
    """

    names: tuple[str, ...]
    safe_action: SafeAction

    def __call__(
        self, env: gym.Env[Any, Any], obs: Any, info: Mapping[str, Any]
    ) -> Mapping[str, SupportsFloat]:
        """Return every signal of ``names`` after the reset or step that gave ``obs, info``."""
        ...


def _own_signals(
    env: gym.Env[Any, Any], obs: Any, info: Mapping[str, Any]
) -> Mapping[str, SupportsFloat]:
    """The env's own ``info["signals"]`` (used when no extractor is given)."""
    signals = info.get("signals")
    if not isinstance(signals, Mapping):
        raise KeyError(
            f"SnapshotPredictor: {type(env).__name__} returned no info['signals'] dict; pass "
            "signals=<extractor> (e.g. evoplan_gym.predictors.highway_signals) to read them"
        )
    return signals


class SnapshotPredictor(gym.Wrapper[Any, Any, Any, Any]):
    """Make an env shieldable: ``info["signals"]`` on every reset and step, and an exact
    ``predict_signals`` that steps a copy of the simulator along each candidate plan.

    >>> import gymnasium as gym, highway_env
    >>> from evoplan_gym.predictors import SnapshotPredictor, highway_signals
    >>> from evoplan_gym.wrappers import ShieldWrapper
    >>> env = ShieldWrapper(
    ...     SnapshotPredictor(gym.make("highway-fast-v0"), signals=highway_signals),
    ...     "G(ttc >= 1.5) & G(lead_gap >= 5)",
    ... )
    >>> type(env.predictor).__name__, env.predictor.safe_action  # SLOWER
    ('SnapshotPredictor', 4)

    :param env: the env to make shieldable; its ``action_space`` must be ``Discrete`` for the
        shield, and it must be deterministic under ``reset(seed=...)``.
    :param signals: a :class:`SignalExtractor`, or a plain ``(env, obs, info) -> dict`` function
        together with ``signal_names=`` and ``safe_action=``; ``None`` reads the env's own
        ``info["signals"]`` (then ``signal_names`` and ``safe_action`` default to the base env's
        attributes of those names).
    :param signal_names: overrides the extractor's ``names``.
    :param safe_action: overrides the extractor's ``safe_action``.
    :param get_state: ``base_env -> state``: saves the simulator's state, for envs that cannot be
        deep-copied; give ``set_state`` with it. The base env's ``np_random`` is saved and
        restored around each prediction as well.
    :param set_state: ``(base_env, state) -> None``: restores a state ``get_state`` returned.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        signals: SignalExtractor | ExtractFn | None = None,
        *,
        signal_names: tuple[str, ...] | None = None,
        safe_action: SafeAction | None = None,
        get_state: Callable[[gym.Env[Any, Any]], Any] | None = None,
        set_state: Callable[[gym.Env[Any, Any], Any], None] | None = None,
    ) -> None:
        super().__init__(env)
        if (get_state is None) != (set_state is None):
            raise ValueError(
                "SnapshotPredictor: give get_state and set_state together (or neither, to "
                "deep-copy env.unwrapped)"
            )
        source: object = env.unwrapped if signals is None else signals
        names = signal_names if signal_names is not None else getattr(source, "names", None)
        if signals is None and names is None:
            names = getattr(source, "signal_names", None)
        if not names or not isinstance(names, tuple | list):
            raise ValueError(
                f"SnapshotPredictor: no signal names for {type(source).__name__}; pass "
                "signal_names=('speed', ...) or an extractor with a `names` tuple"
            )
        safe = safe_action if safe_action is not None else getattr(source, "safe_action", None)
        if safe is None:
            raise ValueError(
                f"SnapshotPredictor: no safe_action for {type(source).__name__}; pass "
                "safe_action=<the action that brakes or stops>"
            )
        self.signal_names: tuple[str, ...] = tuple(names)
        self.safe_action: int = int(safe(env) if callable(safe) else safe)
        self._extract: ExtractFn = _own_signals if signals is None else signals
        self._get_state = get_state
        self._set_state = set_state

    def _read(self, base: gym.Env[Any, Any], obs: Any, info: Mapping[str, Any]) -> dict[str, float]:
        """The signals after a reset or step of ``base``, as plain floats."""
        values = self._extract(base, obs, info)
        missing = [name for name in self.signal_names if name not in values]
        if missing:
            raise KeyError(
                f"SnapshotPredictor: the extractor returned no {missing} (signal_names is "
                f"{self.signal_names}); return every name it declares"
            )
        return {name: float(values[name]) for name in self.signal_names}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env and add ``info["signals"]``."""
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, {**info, "signals": self._read(self.env.unwrapped, obs, info)}

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env and add ``info["signals"]``."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        signals = self._read(self.env.unwrapped, obs, info)
        return obs, reward, terminated, truncated, {**info, "signals": signals}

    def predict_signals(self, actions: npt.NDArray[np.integer[Any]]) -> dict[str, _Float]:
        """Step a copy of the simulator along each plan and read the signals after each step.

        :param actions: integer array ``(N, K)``; row ``i`` is one plan.
        :returns: ``{name: (N, K) float array}``, exactly what stepping would report.
        """
        plans = np.asarray(actions)
        if plans.ndim != 2 or plans.shape[0] < 1 or plans.shape[1] < 1:
            raise ValueError(
                f"SnapshotPredictor.predict_signals: actions must have shape (N, K) with "
                f"N, K >= 1, got {plans.shape}"
            )
        out = {name: np.empty(plans.shape, np.float64) for name in self.signal_names}
        rows = np.arange(plans.shape[0])
        base = self.env.unwrapped
        if self._get_state is None:
            self._expand(copy.deepcopy(base), plans, rows, 0, out)
            return out
        assert self._set_state is not None
        saved, rng = self._get_state(base), copy.deepcopy(base.np_random.bit_generator.state)
        try:
            self._expand(base, plans, rows, 0, out)
        finally:
            self._set_state(base, saved)
            base.np_random.bit_generator.state = rng
        return out

    def _save(self, sim: gym.Env[Any, Any]) -> Any:
        """A state of ``sim`` to branch from: a pristine copy, or the user's saved state."""
        return copy.deepcopy(sim) if self._get_state is None else self._get_state(sim)

    def _restore(self, sim: gym.Env[Any, Any], saved: Any, last: bool) -> gym.Env[Any, Any]:
        """A simulator in the ``saved`` state (the saved copy itself on the last branch)."""
        if self._set_state is None:
            return saved if last else copy.deepcopy(saved)
        self._set_state(sim, saved)
        return sim

    def _expand(
        self,
        sim: gym.Env[Any, Any],
        plans: npt.NDArray[np.integer[Any]],
        rows: npt.NDArray[np.intp],
        depth: int,
        out: dict[str, _Float],
    ) -> None:
        """Simulate the plans ``rows`` (which share their first ``depth`` actions) from ``sim``.

        Each distinct next action is stepped once; its plans recurse from the resulting state.
        """
        column = plans[rows, depth]
        choices = list(dict.fromkeys(column.tolist()))
        saved = self._save(sim) if len(choices) > 1 else None
        for j, action in enumerate(choices):
            child = sim if j == 0 else self._restore(sim, saved, j == len(choices) - 1)
            members = rows[column == action]
            obs, _, terminated, truncated, info = child.step(action)
            values = self._read(child, obs, info)
            ended = terminated or truncated
            for name, value in values.items():
                # An ended episode holds its last signals for the rest of the plan.
                out[name][members, depth : None if ended else depth + 1] = value
            if not ended and depth + 1 < plans.shape[1]:
                self._expand(child, plans, members, depth + 1, out)
