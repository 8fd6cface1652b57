"""STLMonitor: record an episode's signals and audit them against an STL formula.

The monitor only reads ``info["signals"]``: it needs no predictor and vetoes nothing, so it audits
any policy, shielded or not (put it outside a :class:`~evoplan_gym.wrappers.ShieldWrapper` to
audit what was actually executed).

>>> import gymnasium as gym, numpy as np
>>> class Countdown(gym.Env):
...     action_space = gym.spaces.Discrete(1)
...     observation_space = gym.spaces.Box(-10.0, 10.0, (1,))
...     def reset(self, *, seed=None, options=None):
...         self.gap = 1.0
...         return np.array([self.gap], np.float32), {"signals": {"gap": self.gap}}
...     def step(self, action):
...         self.gap -= 0.5
...         obs = np.array([self.gap], np.float32)
...         return obs, 0.0, self.gap <= 0, False, {"signals": {"gap": self.gap}}
>>> env = STLMonitor(Countdown(), "G(gap >= 0.25)")
>>> _ = env.reset()
>>> _, _, _, _, info = env.step(0)
>>> info["stl"]["robustness"], info["stl"]["satisfied"]
(0.25, True)
>>> _, _, terminated, _, info = env.step(0)
>>> terminated, info["stl"]["robustness"], info["stl"]["first_violation"]
(True, -0.25, 2)
>>> info["stl"]["robustness_trace"].tolist()
[-0.25, -0.25, -0.25]
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any, SupportsFloat, TypeVar

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from evoplan_gym.formula_file import as_formula
from evoplan_gym.stl import Formula, clause_robustness, conjuncts, robustness_trace

__all__ = ["STLMonitor"]

ObsType = TypeVar("ObsType")
ActType = TypeVar("ActType")


class STLMonitor(gym.Wrapper[ObsType, ActType, ObsType, ActType]):
    """Record ``info["signals"]`` every tick and add ``info["stl"]``, the episode's verdict so far.

    ``info["stl"]`` after every reset and step: ``robustness`` (of the episode so far, at its
    first tick), ``satisfied``, ``binding_clause`` (the text of the top-level conjunct with the
    least robustness, the one a violation is blamed on) and ``binding_index``. At the episode's
    end it adds ``robustness_trace`` (robustness at every tick, shape ``(T,)``) and
    ``first_violation`` (the first tick after which the episode so far violates the formula,
    else ``None``; for ``G(x >= c)`` the first tick with ``x < c``).
    :attr:`signals` holds the recorded episode for offline audits.

    :param env: any env reporting the formula's signals in ``info["signals"]``.
    :param formula: a :class:`~evoplan_gym.stl.Formula`, its text, or an ``.stl`` file path.
    :raises MissingSignalError: the env declares ``signal_names`` and the formula reads a
        signal not among them (with a did-you-mean), at construction rather than at ``reset``.
    """

    def __init__(
        self, env: gym.Env[ObsType, ActType], formula: Formula | str | os.PathLike[str]
    ) -> None:
        super().__init__(env)
        self.formula = as_formula(formula)
        try:
            declared = env.get_wrapper_attr("signal_names")
        except AttributeError:
            declared = None  # the env only reports info["signals"]: checked at reset()
        if declared is not None:
            self.formula.require_signals(declared, where=f"the signal_names of {env.unwrapped}")
        self._clauses = conjuncts(self.formula)
        self._names = tuple(sorted(self.formula.signals))
        self._buffer = np.zeros((len(self._names), 64))
        self._length = 0
        self._first_violation: int | None = None

    @property
    def signals(self) -> dict[str, npt.NDArray[np.float64]]:
        """The signals recorded this episode: name -> array ``(T,)`` (copies)."""
        return {
            name: row[: self._length].copy()
            for name, row in zip(self._names, self._buffer, strict=True)
        }

    def robustness_trace(self) -> npt.NDArray[np.float64]:
        """Robustness of the formula at every recorded tick, shape ``(T,)``."""
        return robustness_trace(self.formula, self._views())

    def _views(self) -> dict[str, npt.NDArray[np.float64]]:
        return {
            name: row[: self._length] for name, row in zip(self._names, self._buffer, strict=True)
        }

    def _record(self, info: Mapping[str, Any], where: str) -> dict[str, Any]:
        signals = info.get("signals") if isinstance(info, Mapping) else None
        if not isinstance(signals, Mapping):
            raise KeyError(
                f"STLMonitor: info['signals'] is missing after {where}; the env must report "
                "{name: float} for the formula's signals on every reset() and step()"
            )
        missing = [name for name in self._names if name not in signals]
        if missing:
            raise KeyError(
                f"STLMonitor: info['signals'] after {where} lacks {missing}, which the formula "
                f"reads; report them, or monitor a formula over {sorted(signals)}"
            )
        if self._length == self._buffer.shape[1]:
            self._buffer = np.concatenate([self._buffer, np.zeros_like(self._buffer)], axis=1)
        self._buffer[:, self._length] = [float(signals[name]) for name in self._names]
        self._length += 1
        per_clause = clause_robustness(self.formula, self._views())
        binding = int(np.argmin(per_clause))
        rho = float(per_clause[binding])
        if rho < 0 and self._first_violation is None:
            self._first_violation = self._length - 1
        return {
            "robustness": rho,
            "satisfied": rho >= 0,
            "binding_clause": str(self._clauses[binding]),
            "binding_index": binding,
        }

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        """Reset the env and start recording a new episode."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._length, self._first_violation = 0, None
        return obs, {**info, "stl": self._record(info, "reset()")}

    def step(self, action: ActType) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env, record its signals and add ``info["stl"]``."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        report = self._record(info, "step()")
        if terminated or truncated:
            report["robustness_trace"] = self.robustness_trace()
            report["first_violation"] = self._first_violation
        return obs, reward, terminated, truncated, {**info, "stl": report}
