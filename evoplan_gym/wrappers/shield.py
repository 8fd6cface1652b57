"""STL safety shields: veto a discrete action whose predicted rollout violates a formula.

Wrappers in this module (the paper's appendix "Shield mechanism"):

- :class:`ShieldWrapper`: on veto, substitute the action that maximises predicted robustness
  plus an optional policy prior (``alpha``), by single-step MPC or by a beam search over action
  sequences (``beam_width``).
- :class:`StopOnVetoWrapper`: the same veto, but always substitute the env's ``safe_action``; the
  baseline every figure reports beside the MPC shield, so its benefit over merely stopping shows.

The env must implement :class:`~evoplan_gym.predictor.SignalPredictor`; the shield never steps
the real env to look ahead and never touches its RNG. Only ``Discrete`` action spaces are
supported: continuous actions are out of scope for now (wrap them in a few Discrete motion
primitives first).

**Which action does a learner see?** The env executes ``info["shield"]["executed"]``; a training
loop should store that one (the default of
:class:`~evoplan_gym.integrations.sb3.ShieldBufferCallback` for SB3), or the proposed one
(``info["shield"]["proposed"]``) to learn from its own choices.

Example (a 1-D corridor whose obstacle approaches; FORWARD would hit it, so the shield stops):

>>> import gymnasium as gym, numpy as np
>>> class Corridor(gym.Env):
...     signal_names, safe_action = ("gap",), 0      # actions: 0 STOP, 1 FORWARD
...     action_space = gym.spaces.Discrete(2)
...     observation_space = gym.spaces.Box(-10.0, 10.0, (1,))
...     def reset(self, *, seed=None, options=None):
...         super().reset(seed=seed)
...         self.gap = 1.0
...         return np.array([self.gap], np.float32), {"signals": {"gap": self.gap}}
...     def step(self, action):
...         self.gap -= 0.25 * action
...         obs = np.array([self.gap], np.float32)
...         return obs, 0.0, False, False, {"signals": {"gap": self.gap}}
...     def predict_signals(self, actions):          # exact model: (N, K) -> {name: (N, K)}
...         return {"gap": self.gap - 0.25 * np.cumsum(actions, axis=1)}
>>> env = ShieldWrapper(Corridor(), "G(gap >= 0.5)", horizon=3)
>>> _ = env.reset(seed=0)
>>> _, _, _, _, info = env.step(1)   # FORWARD x 3 would end at gap 0.25 < 0.5: vetoed
>>> info["shield"]["proposed"], info["shield"]["executed"], info["shield"]["vetoed"]
(1, 0, True)
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any, SupportsFloat, TypeVar

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from evoplan_gym.formula_file import as_formula
from evoplan_gym.predictor import SignalPredictor, find_signal_predictor
from evoplan_gym.stl import Formula, robustness

__all__ = [
    "PriorFn",
    "ShieldDecision",
    "ShieldWrapper",
    "StopOnVetoWrapper",
    "prior_bonus",
]

ObsType = TypeVar("ObsType")
#: ``obs -> probabilities``: the policy's ``pi(b | obs)`` for every action ``b`` of the space.
PriorFn = Callable[[Any], npt.ArrayLike]
_IntArray = npt.NDArray[np.int64]


def prior_bonus(
    probabilities: npt.ArrayLike, alpha: float, epsilon: float = 0.01
) -> npt.NDArray[np.float64]:
    """``alpha * log(max(epsilon, p))``: the policy-prior term of the MPC score.

    The floor bounds the term to ``[alpha * log(epsilon), 0]`` (about ``-4.6 alpha`` at the
    default epsilon), so the prior can break near-ties in robustness but never override a large
    safety margin.
    """
    return float(alpha) * np.log(np.maximum(epsilon, np.asarray(probabilities, np.float64)))


@dataclass(frozen=True)
class ShieldDecision:
    """One step's decision, reported as ``info["shield"]`` (see :meth:`ShieldWrapper.decide`).

    :param proposed: the policy's action.
    :param executed: the action sent to the env.
    :param vetoed: whether ``proposed`` was replaced (``rho_proposed < 0`` and imminent).
    :param rho_proposed: predicted robustness of ``proposed`` held for K steps.
    :param rho_executed: predicted robustness of the plan ``executed`` was chosen by (equal to
        ``rho_proposed`` without a veto).
    :param imminence: ``min`` over the gate signals of (their minimum over the K predicted ticks
        of ``proposed`` minus the threshold); negative means imminent. ``None`` without a gate.
    :param imminent: ``imminence < 0``, or ``True`` without a gate.
    :param plan: the K-step action sequence ``executed`` starts (``executed`` held for MPC).
    """

    proposed: int
    executed: int
    vetoed: bool
    rho_proposed: float
    rho_executed: float
    imminence: float | None
    imminent: bool
    plan: tuple[int, ...]

    def as_info(self) -> dict[str, Any]:
        """A plain dict for ``info["shield"]``."""
        return asdict(self)


def _positive_int(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or int(value) < 1:
        raise ValueError(f"ShieldWrapper: {name} must be an integer >= 1, got {value!r}")
    return int(value)


def _action_index(action: object, space: gym.spaces.Discrete) -> int:
    """The 0-based index of a Discrete action given as an int, numpy integer or 1-element array."""
    value = np.asarray(action)
    if value.size != 1 or value.dtype.kind not in "iu":
        raise TypeError(
            f"ShieldWrapper: the action must be one integer of {space}, got {action!r}; the "
            "shield supports Discrete actions only (continuous actions are out of scope)"
        )
    index = int(value.reshape(())) - int(space.start)
    if not 0 <= index < int(space.n):
        raise ValueError(f"ShieldWrapper: action {int(value.reshape(()))} is not in {space}")
    return index


class ShieldWrapper(gym.Wrapper[ObsType, np.int64, ObsType, np.int64]):
    """Veto actions whose predicted K-step rollout violates ``formula``; substitute by MPC.

    Every step, each action ``b`` of the space is held for ``horizon`` steps and its signals are
    predicted in one batched :meth:`~evoplan_gym.predictor.SignalPredictor.predict_signals` call;
    the robustness of all rollouts (the last ``window`` observed ticks followed by the
    prediction, taken at the first predicted tick, so a past violation does not poison every
    candidate) is one batched STL evaluation. The proposed action is vetoed when its robustness
    is negative and, with an ``imminence`` gate, some gate signal's predicted minimum falls below
    its threshold. The substitute maximises ``rho_b + alpha * log(max(epsilon, pi(b)))``, or, with
    ``beam_width``, the first action of the best sequence found by a beam search.

    :param env: a Discrete-action env implementing the SignalPredictor protocol (possibly
        wrapped; found with :func:`~evoplan_gym.predictor.find_signal_predictor`).
    :param formula: a :class:`~evoplan_gym.stl.Formula`, its text, or an ``.stl`` file path.
    :param horizon: K, the predicted steps per candidate.
    :param window: W, the observed ticks kept before the prediction.
    :param alpha: weight of the policy prior (0: pure robustness argmax).
    :param epsilon: floor of ``pi(b)`` inside the log, bounding the prior's penalty.
    :param imminence: gate signal -> threshold (e.g. ``{"min_clearance": 1.0}``, in the
        signal's units); ``None`` vetoes every predicted violation. Recommended values per env
        are in ``configs/shield/``.
    :param beam_width: B; ``None`` substitutes by single-step MPC, an int by a beam search over
        action sequences of length K that keeps the B best prefixes by robustness at each depth.
    :param prior: ``obs -> probabilities`` of the wrapped policy. Without it (and without
        :meth:`set_action_probabilities`) the policy counts as one-hot on its proposed action.
        It is pickled with the wrapper, so for SubprocVecEnv training use
        :class:`~evoplan_gym.integrations.sb3.ShieldedPolicy` instead, which computes
        probabilities in the main process.
    :raises TypeError: the env does not implement SignalPredictor, or its actions are not
        Discrete.
    :raises MissingSignalError: the formula names a signal the env does not provide.
    """

    def __init__(
        self,
        env: gym.Env[ObsType, np.int64],
        formula: Formula | str | os.PathLike[str],
        *,
        horizon: int = 5,
        window: int = 10,
        alpha: float = 0.0,
        epsilon: float = 0.01,
        imminence: Mapping[str, float] | None = None,
        beam_width: int | None = None,
        prior: PriorFn | None = None,
    ) -> None:
        super().__init__(env)
        self.predictor: SignalPredictor = find_signal_predictor(env)
        space = env.action_space
        if not isinstance(space, gym.spaces.Discrete):
            raise TypeError(
                f"ShieldWrapper: env.action_space is {space!r}; the shield supports only "
                "gymnasium.spaces.Discrete (continuous actions are out of scope for now)"
            )
        self.formula = as_formula(formula)
        available = tuple(self.predictor.signal_names)
        self.formula.require_signals(
            available, where=f"the signal_names of {type(self.predictor).__name__}"
        )
        self.horizon = _positive_int("horizon", horizon)
        self.window = _positive_int("window", window)
        self.beam_width = None if beam_width is None else _positive_int("beam_width", beam_width)
        if not (math.isfinite(alpha) and alpha >= 0):
            raise ValueError(f"ShieldWrapper: alpha must be a finite number >= 0, got {alpha!r}")
        if not 0 < epsilon <= 1:
            raise ValueError(f"ShieldWrapper: epsilon must be in (0, 1], got {epsilon!r}")
        self.alpha, self.epsilon = float(alpha), float(epsilon)
        self.imminence = self._check_imminence(imminence, available)
        self.prior = prior
        self._space = space
        self._actions: _IntArray = np.arange(space.n, dtype=np.int64) + int(space.start)
        self._held: _IntArray = np.repeat(self._actions[:, None], self.horizon, axis=1)
        self._names = tuple(sorted(self.formula.signals))
        self._history = np.zeros((len(self._names), self.window))
        self._filled = 0
        self._pending: npt.NDArray[np.float64] | None = None
        self._last_obs: Any = None
        self._steps = self._vetoes = 0

    @staticmethod
    def _check_imminence(
        imminence: Mapping[str, float] | None, available: tuple[str, ...]
    ) -> dict[str, float] | None:
        if imminence is None:
            return None
        if not isinstance(imminence, Mapping) or not imminence:
            raise ValueError(
                "ShieldWrapper: imminence must be a non-empty dict signal -> threshold "
                f"(e.g. {{'min_clearance': 1.0}}) or None to disable the gate, got {imminence!r}"
            )
        unknown = sorted(set(imminence) - set(available))
        if unknown:
            raise ValueError(
                f"ShieldWrapper: imminence names signals {unknown} the env does not provide; "
                f"choose among its signal_names {available}"
            )
        gate = {name: float(value) for name, value in imminence.items()}
        bad = [name for name, value in gate.items() if not math.isfinite(value)]
        if bad:
            raise ValueError(f"ShieldWrapper: imminence thresholds of {bad} must be finite")
        return gate

    # --- the window of observed ticks -------------------------------------------------------

    def _observe(self, info: Mapping[str, Any], where: str) -> None:
        """Append the formula's signals from ``info["signals"]`` to the rolling window."""
        signals = info.get("signals") if isinstance(info, Mapping) else None
        if not isinstance(signals, Mapping):
            raise KeyError(
                f"ShieldWrapper: info['signals'] is missing after {where}; the env must report "
                "{name: float} for every name in signal_names on every reset() and step()"
            )
        try:
            values = [float(signals[name]) for name in self._names]
        except KeyError as exc:
            raise KeyError(
                f"ShieldWrapper: info['signals'] after {where} lacks {exc.args[0]!r}, which the "
                "formula reads; report every name of signal_names on every reset() and step()"
            ) from None
        if self._filled < self.window:
            self._history[:, self._filled] = values
            self._filled += 1
        else:
            self._history[:, :-1] = self._history[:, 1:]
            self._history[:, -1] = values

    # --- prediction and robustness ----------------------------------------------------------

    def _predict(
        self, plans: _IntArray
    ) -> tuple[npt.NDArray[np.float64], dict[str, npt.NDArray[np.floating[Any]]]]:
        """Robustness of every plan ``(N, L)`` at its first predicted tick, in one batched call.

        :returns: ``rho`` of shape ``(N,)`` and the raw prediction.
        """
        predicted = self.predictor.predict_signals(plans)
        w = self._filled
        traces = np.empty((len(self._names), len(plans), w + plans.shape[1]))
        traces[:, :, :w] = self._history[:, None, :w]
        for row, name in zip(traces, self._names, strict=True):
            row[:, w:] = predicted[name]
        rho = robustness(self.formula, dict(zip(self._names, traces, strict=True)), t=w)
        return rho, predicted

    def _imminence(
        self, predicted: Mapping[str, npt.NDArray[np.floating[Any]]], row: int
    ) -> float | None:
        if self.imminence is None:
            return None
        return min(float(predicted[name][row].min()) - t for name, t in self.imminence.items())

    # --- the decision -----------------------------------------------------------------------

    def set_action_probabilities(self, probabilities: npt.ArrayLike) -> None:
        """Give ``pi(b)`` for the next step only (what ShieldedPolicy calls from the main process).

        It takes precedence over ``prior`` for that step.
        """
        self._pending = self._check_probabilities(probabilities, "set_action_probabilities")

    def _check_probabilities(self, probabilities: npt.ArrayLike, where: str) -> np.ndarray:
        p = np.asarray(probabilities, dtype=np.float64).reshape(-1)
        if p.shape != (len(self._actions),) or not np.all(np.isfinite(p)) or np.any(p < 0):
            raise ValueError(
                f"ShieldWrapper: {where} must give one finite probability >= 0 per action "
                f"({len(self._actions)} for {self._space}), got {probabilities!r}"
            )
        return p

    def _probabilities(self, proposed: int) -> np.ndarray:
        """``pi(b)``: set for this step, else from ``prior(obs)``, else one-hot on ``proposed``."""
        if self._pending is not None:
            return self._pending
        if self.prior is not None:
            return self._check_probabilities(self.prior(self._last_obs), "prior(obs)")
        return np.eye(len(self._actions))[proposed]

    def decide(self, proposed: int | np.integer[Any]) -> ShieldDecision:
        """Decide what to execute for ``proposed`` (an action of the space) in the current state.

        Pure: it neither steps the env nor changes the shield's state, so it can be timed or
        called for inspection.
        """
        index = _action_index(proposed, self._space)
        rho, predicted = self._predict(self._held)
        imminence = self._imminence(predicted, index)
        imminent = imminence is None or imminence < 0
        rho_proposed = float(rho[index])
        if rho_proposed >= 0 or not imminent:
            plan = tuple(self._held[index].tolist())
            return ShieldDecision(
                int(self._actions[index]),
                int(self._actions[index]),
                False,
                rho_proposed,
                rho_proposed,
                imminence,
                imminent,
                plan,
            )
        chosen, rho_chosen = self._substitute(index, self._held, rho)
        return ShieldDecision(
            int(self._actions[index]),
            int(chosen[0]),
            True,
            rho_proposed,
            rho_chosen,
            imminence,
            imminent,
            tuple(chosen.tolist()),
        )

    def _substitute(
        self, proposed: int, plans: _IntArray, rho: np.ndarray
    ) -> tuple[_IntArray, float]:
        """Pick the plan to start on a veto, from the held plans and their robustness.

        :param proposed: index of the vetoed action.
        :returns: the chosen plan (its first action is executed) and its robustness.
        """
        if self.beam_width is not None:
            beam, beam_rho = self._beam()
            plans, rho = np.concatenate([plans, beam]), np.concatenate([rho, beam_rho])
        score = rho
        if self.alpha > 0:
            prior = prior_bonus(self._probabilities(proposed), self.alpha, self.epsilon)
            score = rho + prior[plans[:, 0] - int(self._space.start)]
        best = int(np.argmax(score))
        return plans[best], float(rho[best])

    def _beam(self) -> tuple[_IntArray, np.ndarray]:
        """Beam search over K-step sequences, keeping the B best prefixes by robustness.

        One batched prediction and robustness call per depth; the B survivors are returned.
        """
        assert self.beam_width is not None
        n = len(self._actions)
        prefixes: _IntArray = np.empty((1, 0), dtype=np.int64)
        rho = np.zeros(1)
        for _ in range(self.horizon):
            plans = np.concatenate(
                [np.repeat(prefixes, n, axis=0), np.tile(self._actions, len(prefixes))[:, None]],
                axis=1,
            )
            rho, _ = self._predict(plans)
            keep = np.argsort(-rho, kind="stable")[: self.beam_width]
            prefixes, rho = plans[keep], rho[keep]
        return prefixes, rho

    # --- gymnasium API ----------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        """Reset the env and the shield's window and episode counters."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._filled = 0
        self._observe(info, "reset()")
        self._last_obs, self._pending = obs, None
        self._steps = self._vetoes = 0
        return obs, info

    def step(self, action: np.int64) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        """Execute ``action`` or its substitute; add ``info["shield"]`` (a ShieldDecision dict).

        At the episode's end ``info["shield"]`` also holds ``vetoes`` and ``veto_rate``.
        """
        if self._filled == 0:
            raise gym.error.ResetNeeded("ShieldWrapper: call reset() before step()")
        decision = self.decide(action)
        obs, reward, terminated, truncated, info = self.env.step(np.int64(decision.executed))
        self._observe(info, f"step({decision.executed})")
        self._last_obs, self._pending = obs, None
        self._steps += 1
        self._vetoes += decision.vetoed
        report = decision.as_info()
        if terminated or truncated:
            report.update(vetoes=self._vetoes, veto_rate=self._vetoes / self._steps)
        return obs, reward, terminated, truncated, {**info, "shield": report}


class StopOnVetoWrapper(ShieldWrapper[ObsType]):
    """The STOP-on-veto baseline: :class:`ShieldWrapper`'s veto, substituting ``safe_action``.

    Same prediction, robustness and gate as the MPC shield; only the substitute differs, so a
    figure comparing the two isolates what MPC substitution adds over merely stopping.
    """

    def __init__(
        self,
        env: gym.Env[ObsType, np.int64],
        formula: Formula | str | os.PathLike[str],
        *,
        horizon: int = 5,
        window: int = 10,
        imminence: Mapping[str, float] | None = None,
    ) -> None:
        super().__init__(env, formula, horizon=horizon, window=window, imminence=imminence)
        self._safe = _action_index(self.predictor.safe_action, self._space)

    def _substitute(
        self, proposed: int, plans: _IntArray, rho: np.ndarray
    ) -> tuple[_IntArray, float]:
        return plans[self._safe], float(rho[self._safe])
