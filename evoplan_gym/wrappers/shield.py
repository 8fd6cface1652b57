"""STL safety shields: veto a discrete action whose predicted rollout violates a formula.

Wrappers in this module (the paper's appendix "Shield mechanism"):

- :class:`ShieldWrapper`: on veto, substitute the action that maximises predicted robustness
  plus an optional policy prior (``alpha``), by single-step MPC or by a beam search over action
  sequences (``beam_width``). The prior ranks the certified candidates only: it keeps a stateful
  policy on its own track among safe choices, but never trades a predicted violation for the
  policy's preference (with the paper's unbounded trade, a scaled formula's small robustness
  gaps lost to ``-4.6 alpha`` and α = 0.05 executed the vetoed action: PPO's agent-initiated
  CT cut fell from 64% to 18% on val_unseen_120).
- :class:`StopOnVetoWrapper`: the same veto, but always substitute the env's ``safe_action``; the
  baseline every figure reports beside the MPC shield, so its benefit over merely stopping shows.

**Clause-aware decisions** (the default, ``decision="clause"``). Robustness is computed per
top-level clause for every candidate. A clause that no candidate satisfies at this step (a wall
closer than a clearance floor, whatever the robot does; a person already inside a pedestrian
floor) is *unavoidable* now: it cannot mask an avoidable clause, but it still must not be made
worse. The decision enforces the avoidable clauses absolutely and the unavoidable ones relative
to the safe action: the proposed action is vetoed when it violates an avoidable clause, or when
it drives an unavoidable clause deeper than ``safe_action`` would leave it (walking on into a
person already too close, pushing further into a wall); the substitute is the best by the
avoidable clauses among the candidates that do neither (ties broken by the unavoidable
clauses). Candidates that share the unavoidable clauses' values are therefore ranked exactly as
if those clauses were absent. When no clause is avoidable, every clause is enforced: the
least-violating candidate wins. Without unavoidable clauses this is exactly the paper's pure
min-robustness rule, ``decision="min"``, kept so it can be reported beside it.

The env must implement :class:`~evoplan_gym.predictor.SignalPredictor`; the shield never steps
the real env to look ahead and never touches its RNG. A predictor that raises or returns the
wrong shape or non-finite values is a *fault*: the shield executes ``safe_action`` and reports
the reason (``on_fault="raise"`` raises :class:`ShieldFault` instead, for debugging). Only
``Discrete`` action spaces are supported: continuous actions are out of scope for now (wrap them
in a few Discrete motion primitives first).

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
>>> info["shield"]["proposed"], info["shield"]["executed"], info["shield"]["veto_clause"]
(1, 0, 'G(gap >= 0.5)')
"""

from __future__ import annotations

import difflib
import json
import math
import numbers
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar, Literal, SupportsFloat, TypeVar

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from evoplan_gym.config import ConfigError, load_config
from evoplan_gym.data import is_name, shipped_path
from evoplan_gym.formula_file import as_formula, formula_hash, read_formula_file
from evoplan_gym.predictor import SignalPredictor, find_signal_predictor
from evoplan_gym.stl import (
    Always,
    And,
    Atom,
    Eventually,
    Formula,
    Implies,
    Not,
    Or,
    clause_robustness,
    conjuncts,
)

__all__ = [
    "Continuation",
    "Decision",
    "OnFault",
    "PriorFn",
    "ShieldConfig",
    "ShieldDecision",
    "ShieldFault",
    "ShieldWrapper",
    "StopOnVetoWrapper",
    "Substitute",
    "formula_and_scales",
    "prior_bonus",
    "read_margin",
    "rescale",
    "resolve_config_path",
    "shield_config_path",
]

ObsType = TypeVar("ObsType")
#: ``obs -> probabilities``: the policy's ``pi(b | obs)`` for every action ``b`` of the space.
PriorFn = Callable[[Any], npt.ArrayLike]
#: ``"clause"``: clause-aware (the default); ``"min"``: the paper's min rule.
Decision = Literal["clause", "min"]
#: What a predictor fault does: execute ``safe_action`` and report it, or raise.
OnFault = Literal["safe_action", "raise"]
#: What each candidate plan does after its first step: ``hold`` the action, take the env's
#: ``safe`` action (a backup plan: "b now, and we can still stop after"), or ``escape``: the
#: backup plans, and the held ones too when no backup plan is certified.
Continuation = Literal["hold", "safe", "escape"]
#: Which candidate replaces a vetoed action: the ``robust``-est (the paper's MPC), or the
#: certified one ``nearest`` the proposed action in the action order (least intrusive).
Substitute = Literal["robust", "nearest"]
_IntArray = npt.NDArray[np.int64]
_FloatArray = npt.NDArray[np.float64]


def prior_bonus(
    probabilities: npt.ArrayLike, alpha: float, epsilon: float = 0.01
) -> npt.NDArray[np.float64]:
    """``alpha * log(max(epsilon, p))``: the policy-prior term of the MPC score.

    The floor bounds the term to ``[alpha * log(epsilon), 0]`` (about ``-4.6 alpha`` at the
    default epsilon), so the prior can break near-ties in robustness but never override a large
    safety margin.
    """
    return float(alpha) * np.log(np.maximum(epsilon, np.asarray(probabilities, np.float64)))


def rescale(formula: Formula, scales: Mapping[str, float]) -> Formula:
    """``formula`` over signals divided by their scale: each atom ``x OP c`` becomes
    ``x / s OP c / s``.

    Its robustness on the rescaled signals is the original atoms' robustness divided by ``s``
    (the scales are positive, so min, max and negation commute with the division): clauses in
    metres, seconds and m/s³ become comparable, and changing one signal's unit together with its
    scale changes no decision.
    """
    if isinstance(formula, Atom):
        scale = scales.get(formula.signal)
        return (
            formula
            if scale is None
            else Atom(formula.signal, formula.op, formula.threshold / scale)
        )
    if isinstance(formula, And | Or):
        return type(formula)(tuple(rescale(child, scales) for child in formula.children()))
    if isinstance(formula, Not):
        return Not(rescale(formula.child, scales))
    if isinstance(formula, Implies):
        return Implies(rescale(formula.antecedent, scales), rescale(formula.consequent, scales))
    if isinstance(formula, Always | Eventually):
        return type(formula)(rescale(formula.child, scales), formula.interval)
    raise TypeError(f"rescale: unsupported formula node {type(formula).__name__}")


@dataclass(frozen=True)
class ShieldDecision:
    """One step's decision, reported as ``info["shield"]`` (see :meth:`ShieldWrapper.decide`).

    Robustness here is over the *enforced* clauses (every clause under ``decision="min"``; the
    avoidable ones under ``"clause"``), in the scaled units, less the conformal ``margin``.

    :param proposed: the policy's action.
    :param executed: the action sent to the env.
    :param vetoed: whether ``proposed`` was replaced (``rho_proposed < 0`` and imminent, or a
        fault).
    :param rho_proposed: predicted robustness of ``proposed`` held for K steps (NaN on a fault).
    :param rho_executed: predicted robustness of the plan ``executed`` was chosen by (equal to
        ``rho_proposed`` without a veto).
    :param imminence: ``min`` over the gate signals of (their minimum over the K predicted ticks
        of ``proposed`` minus the threshold); negative means imminent. ``None`` without a gate.
    :param imminent: ``imminence < 0``, or ``True`` without a gate.
    :param plan: the K-step action sequence ``executed`` starts (``executed`` held for MPC).
    :param veto_clause: on a veto, the text of the clause that decided it: the enforced clause
        ``proposed`` violated most, or the unavoidable clause it drove deepest past the safe
        action's value.
    :param unavoidable: the texts of the clauses no candidate satisfied at this step.
    :param enforced: the indices (into ``conjuncts(formula)``) of the clauses enforced
        absolutely (all, or the avoidable ones; the unavoidable ones are enforced relative to
        the safe action): what a conformal margin is calibrated on.
    :param clause_rho: the predicted robustness of each clause for ``plan`` (scaled, before the
        margin).
    :param fault: why the prediction could not be used (the shield then executed
        ``safe_action``), else ``None``.
    """

    proposed: int
    executed: int
    vetoed: bool
    rho_proposed: float
    rho_executed: float
    imminence: float | None
    imminent: bool
    plan: tuple[int, ...]
    veto_clause: str | None = None
    unavoidable: tuple[str, ...] = ()
    enforced: tuple[int, ...] = ()
    clause_rho: tuple[float, ...] = ()
    fault: str | None = None

    def as_info(self) -> dict[str, Any]:
        """A plain dict for ``info["shield"]``: shallow, since every field is immutable
        (``dataclasses.asdict`` deep-copies each float of ``clause_rho``, every step)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


class ShieldFault(RuntimeError):
    """The predictor failed (raised, wrong shape, non-finite values): ``on_fault="raise"``."""


class _PredictionError(Exception):
    """A prediction the shield cannot use; the message is the reported fault."""


@dataclass(frozen=True)
class ShieldConfig:
    """A shield's settings, as written in ``configs/shield/*.yaml`` and read by
    :func:`evoplan_gym.config.load_config` (strictly: an unknown key fails, naming it).

    :param formula: an ``.stl`` path (relative to the config file) or formula text.
    :param horizon: K, the predicted steps per candidate.
    :param alpha: weight of the policy prior among certified candidates (0: pure robustness
        argmax).
    :param epsilon: floor of ``pi(b)`` inside the log.
    :param beam_width: ``null``: single-step MPC; B: beam search over K-step sequences.
    :param decision: ``clause`` (clause-aware, the default) or ``min`` (the paper's rule);
        see :mod:`evoplan_gym.wrappers.shield`.
    :param scales: signal -> scale its robustness is divided by (added to the formula file's
        ``# scales:`` header, overriding it per signal).
    :param margin: conformal robustness margin q (see
        :func:`~evoplan_gym.wrappers.calibration.calibrate_shield`), or the path of a saved
        calibration file (relative to the config file).
    :param on_fault: ``safe_action`` or ``raise`` on a predictor fault.
    :param continuation: ``hold``, ``safe`` or ``escape``: what a candidate plan does after its
        first step.
    :param substitute: ``robust`` or ``nearest``: which candidate replaces a vetoed action.
    :param profiles: gate profile name -> imminence gate (signal -> threshold in its units), or
        ``null`` for no gate; :meth:`ShieldWrapper.from_config` picks one by name.
    """

    formula: str
    horizon: int = 5
    alpha: float = 0.0
    epsilon: float = 0.01
    beam_width: int | None = None
    decision: Decision = "clause"
    scales: dict[str, float] = field(default_factory=dict)
    margin: float | str = 0.0
    on_fault: OnFault = "safe_action"
    continuation: Continuation = "hold"
    substitute: Substitute = "robust"
    profiles: dict[str, dict[str, float] | None] = field(default_factory=lambda: {"default": None})

    def __post_init__(self) -> None:
        if not self.profiles:
            raise ValueError("profiles: give at least one, e.g. 'profiles: {default: null}'")
        for name, gate in self.profiles.items():
            if gate is not None and not gate:
                raise ValueError(f"profile {name!r}: an empty gate; write null for no gate")

    def gate(self, profile: str) -> dict[str, float] | None:
        """The imminence gate of ``profile``, failing with the known names on a typo."""
        if profile not in self.profiles:
            close = difflib.get_close_matches(profile, list(self.profiles), n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise KeyError(
                f"no gate profile {profile!r}; {hint}profiles: {', '.join(self.profiles)}"
            )
        return self.profiles[profile]


def shield_config_path(spec: str | os.PathLike[str]) -> Path:
    """A shield config given as a path or as a shipped config's name (``"crowdnav"``).

    :raises FileNotFoundError: a name that is neither a file nor shipped (listing the shipped).
    """
    text = os.fspath(spec)
    if os.path.isfile(text) or not is_name(text):
        return Path(text)
    return shipped_path("shield", text)


def resolve_config_path(config: str | os.PathLike[str], value: str) -> str:
    """A file a shield config names (``.stl``, ``.json``), relative to the config file;
    formula text is returned unchanged."""
    if value.strip().endswith((".stl", ".json")):
        return str(Path(config).parent / value)
    return value


def read_margin(path: str | os.PathLike[str], formula: Formula | None = None) -> float:
    """The margin q of a calibration file written by ``calibrate_shield(..., out=path)``.

    :param formula: if given, the file must have been calibrated for it (by content hash).
    :raises ValueError: the file is not a calibration, or was made for another formula.
    """
    try:
        record = json.loads(Path(path).read_text(encoding="utf-8"))
        margin = float(record["margin"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(
            f"{path}: not a shield calibration file ({exc}); make one with calibrate_shield(..., "
            "out=path)"
        ) from exc
    if formula is not None and record.get("formula_sha256") not in (None, formula_hash(formula)):
        raise ValueError(
            f"{path}: calibrated for another formula (sha256 {record['formula_sha256']}); "
            "recalibrate for this one with calibrate_shield"
        )
    return margin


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


def formula_and_scales(
    spec: Formula | str | os.PathLike[str],
) -> tuple[Formula, dict[str, str]]:
    """The formula ``spec`` names (see :func:`~evoplan_gym.formula_file.as_formula`), and the
    ``# scales:`` header of its file, a shipped formula's too (text ``name=value`` pairs;
    empty for a formula given as text)."""
    if isinstance(spec, str) and is_name(spec.strip()):
        spec = shipped_path("formulas", spec.strip())
    if isinstance(spec, os.PathLike) or (
        isinstance(spec, str) and (spec.strip().endswith(".stl") or os.path.isfile(spec.strip()))
    ):
        record = read_formula_file(spec if isinstance(spec, os.PathLike) else spec.strip())
        header = record.extra.get("scales", "")
        pairs = {}
        for item in filter(None, (part.strip() for part in header.split(","))):
            name, equals, value = item.partition("=")
            if not equals:
                raise ValueError(
                    f"{os.fspath(spec)}: header 'scales': expected 'signal=value, ...', found "
                    f"{item!r}"
                )
            pairs[name.strip()] = value.strip()
        return record.formula, pairs
    return as_formula(spec), {}


class _ClauseTable:
    """Per-clause robustness at the first sample of a batch of traces, fast for the common case.

    Clauses of the form ``G(x OP c)`` (unbounded, the bulk of mined formulas) are evaluated
    together: one min (for ``>=``) or max (for ``<=``) per clause over the stacked traces, then
    one vectorised subtraction; ``G(phi)`` with ``phi`` free of temporal operators (such as
    ``G(crowd_count >= 3 | min_clearance >= 0.6)``) as the min over time of ``phi``'s pointwise
    robustness. Every other clause goes through
    :func:`~evoplan_gym.stl.clause_robustness`. The result is bit for bit that of
    ``clause_robustness(formula, ...)``: a constant shift commutes exactly with min and max.
    """

    def __init__(self, formula: Formula, names: tuple[str, ...]) -> None:
        clauses = conjuncts(formula)
        atoms = {
            i: clause.child
            for i, clause in enumerate(clauses)
            if isinstance(clause, Always)
            and clause.interval is None
            and isinstance(clause.child, Atom)
        }
        lower = [i for i, atom in atoms.items() if atom.sign > 0]  # x >= c: min(x) - c
        upper = [i for i, atom in atoms.items() if atom.sign < 0]  # x <= c: c - max(x)
        self.count = len(clauses)
        self.lower, self.upper = np.array(lower, np.int64), np.array(upper, np.int64)
        self.lower_rows = np.array([names.index(atoms[i].signal) for i in lower], np.int64)
        self.upper_rows = np.array([names.index(atoms[i].signal) for i in upper], np.int64)
        self.lower_c = np.array([atoms[i].threshold for i in lower])[:, None]
        self.upper_c = np.array([atoms[i].threshold for i in upper])[:, None]
        pointwise = {
            i: clause.child
            for i, clause in enumerate(clauses)
            if i not in atoms
            and isinstance(clause, Always)
            and clause.interval is None
            and _is_pointwise(clause.child)
        }
        self.pointwise = list(pointwise.items())
        fast = atoms.keys() | pointwise.keys()
        self.other = np.array([i for i in range(self.count) if i not in fast], np.int64)
        others = [clauses[i] for i in self.other]
        self.rest: Formula | None = (
            None if not others else others[0] if len(others) == 1 else And(tuple(others))
        )
        self.names = names

    def __call__(self, stacked: _FloatArray) -> _FloatArray:
        """``(n_clauses, N)`` from signals stacked as ``(len(names), N, K)``."""
        out = np.empty((self.count, stacked.shape[1]))
        if len(self.lower):
            out[self.lower] = stacked[self.lower_rows].min(axis=-1) - self.lower_c
        if len(self.upper):
            out[self.upper] = self.upper_c - stacked[self.upper_rows].max(axis=-1)
        for i, child in self.pointwise:
            out[i] = _pointwise(child, stacked, self.names).min(axis=-1)
        if self.rest is not None:
            traces = dict(zip(self.names, stacked, strict=True))
            out[self.other] = clause_robustness(self.rest, traces)
        return out


def _is_pointwise(node: Formula) -> bool:
    """Whether ``node`` has no temporal operator (its robustness is a function of one tick)."""
    if isinstance(node, Atom):
        return True
    return isinstance(node, And | Or | Not | Implies) and all(map(_is_pointwise, node.children()))


def _pointwise(node: Formula, stacked: _FloatArray, names: tuple[str, ...]) -> _FloatArray:
    """The robustness at every tick of a temporal-free ``node``, ``(N, K)``: the same
    elementary operations (``x - c``, min, max, negation) as the STL evaluator, so bit for bit
    its values."""
    if isinstance(node, Atom):
        x = stacked[names.index(node.signal)]
        return x - node.threshold if node.sign > 0 else node.threshold - x
    if isinstance(node, Not):
        return -_pointwise(node.child, stacked, names)
    if isinstance(node, Implies):
        return np.maximum(
            -_pointwise(node.antecedent, stacked, names),
            _pointwise(node.consequent, stacked, names),
        )
    fold = np.minimum if isinstance(node, And) else np.maximum
    children = [_pointwise(child, stacked, names) for child in node.children()]
    result = children[0]
    for child in children[1:]:
        result = fold(result, child)
    return result


class ShieldWrapper(gym.Wrapper[ObsType, np.int64, ObsType, np.int64]):
    """Veto actions whose predicted K-step rollout violates ``formula``; substitute by MPC.

    Every step, each action ``b`` of the space is held for ``horizon`` steps (or, with
    ``continuation="safe"``, followed by the env's safe action) and its signals are predicted in
    one batched :meth:`~evoplan_gym.predictor.SignalPredictor.predict_signals` call; the
    robustness of every top-level clause of every rollout, taken at its first predicted tick,
    is one batched STL evaluation. Which clauses decide depends on ``decision`` (see the module
    docstring). The proposed action is vetoed when its robustness over those clauses, less
    ``margin``, is negative and, with an ``imminence`` gate, some gate signal's predicted
    minimum falls below its threshold. The substitute maximises
    ``rho_b + alpha * log(max(epsilon, pi(b)))`` over the certified candidates (``rho_b`` over
    all when none is), or, with ``beam_width``, the first action of the best sequence found by
    a beam search.

    :param env: a Discrete-action env implementing the SignalPredictor protocol (possibly
        wrapped; found with :func:`~evoplan_gym.predictor.find_signal_predictor`).
    :param formula: a :class:`~evoplan_gym.stl.Formula`, its text, or an ``.stl`` file path.
    :param horizon: K, the predicted steps per candidate.
    :param alpha: weight of the policy prior among certified candidates (0: pure robustness
        argmax).
    :param epsilon: floor of ``pi(b)`` inside the log, bounding the prior's penalty.
    :param imminence: gate signal -> threshold (e.g. ``{"min_clearance": 0.3}``, in the
        signal's units); ``None`` vetoes every predicted violation. Gate profiles per env are
        in ``configs/shield/`` (:meth:`from_config`). A gate only changes decisions when its
        threshold sits *below* the floors the formula puts on the same signal.
    :param beam_width: B; ``None`` substitutes by single-step MPC, an int by a beam search over
        action sequences of length K that keeps the B best prefixes by robustness at each depth.
    :param prior: ``obs -> probabilities`` of the wrapped policy. Without it (and without
        :meth:`set_action_probabilities`) the policy counts as one-hot on its proposed action.
        It is pickled with the wrapper, so for SubprocVecEnv training use
        :class:`~evoplan_gym.integrations.sb3.ShieldedPolicy` instead, which computes
        probabilities in the main process.
    :param decision: ``"clause"`` (clause-aware) or ``"min"`` (the paper's rule); see the
        module docstring.
    :param scales: signal -> positive scale; an atom's robustness is divided by its signal's
        scale (see :func:`rescale`). A formula file's ``# scales: name=value, ...`` header is
        read too; these override it per signal.
    :param margin: conformal robustness margin q >= 0: a plan is certified only when its
        predicted robustness is at least q; or the path of a calibration file.
    :param on_fault: ``"safe_action"`` (execute it, report ``info["shield"]["fault"]``) or
        ``"raise"`` (:class:`ShieldFault`).
    :param continuation: ``"hold"`` (each candidate repeats its action for K steps),
        ``"safe"`` (its action, then ``safe_action`` for the other K - 1): a backup-plan
        certificate, so an action is vetoed only when the safe action could no longer rescue
        it. Where the action is a latched command (Driving's keywords), holding ACCELERATE for
        K steps overshoots any speed limit and holding COAST runs any red light ahead, so every
        forward keyword looks unsafe and the substitute (the most robust, the slowest) stalls.
        ``"escape"``: both plans of every action are predicted (one batched call); each action
        is judged by its backup plan, as with ``safe``, unless no action's backup plan is
        certified (stopping cannot avoid someone walking at the robot), and then by the better
        of its two plans (the decision's keys): the robot may get out of the way instead of
        freezing. From rest, one step and then a stop moves it a few centimetres, so ``safe``
        alone pins a robot that a person is walking into.
    :param substitute: ``"robust"`` (the most robust candidate, the paper's MPC) or
        ``"nearest"``: among the certified candidates (decision robustness >= 0), the one whose
        first action is nearest the proposed one in the action order, ties broken as
        ``robust`` does; with none certified, the most robust. For action spaces ordered by
        intensity (Driving's ACCELERATE, COAST, BRAKE, EMERGENCY_STOP): a vetoed COAST becomes
        BRAKE when braking suffices, not always the emergency stop, which with
        ``continuation="safe"`` is certified whenever anything is and the most robust.
    :raises TypeError: the env does not implement SignalPredictor, or its actions are not
        Discrete.
    :raises MissingSignalError: the formula names a signal the env does not provide.
    """

    #: ShieldConfig keys :meth:`from_config` does not pass (StopOnVeto has no substitute to tune).
    _unused_config_keys: ClassVar[tuple[str, ...]] = ()

    def __init__(
        self,
        env: gym.Env[ObsType, np.int64],
        formula: Formula | str | os.PathLike[str],
        *,
        horizon: int = 5,
        alpha: float = 0.0,
        epsilon: float = 0.01,
        imminence: Mapping[str, float] | None = None,
        beam_width: int | None = None,
        prior: PriorFn | None = None,
        decision: Decision = "clause",
        scales: Mapping[str, float] | None = None,
        margin: float | str | os.PathLike[str] = 0.0,
        on_fault: OnFault = "safe_action",
        continuation: Continuation = "hold",
        substitute: Substitute = "robust",
    ) -> None:
        super().__init__(env)
        self.predictor: SignalPredictor = find_signal_predictor(env)
        space = env.action_space
        if not isinstance(space, gym.spaces.Discrete):
            raise TypeError(
                f"ShieldWrapper: env.action_space is {space!r}; the shield supports only "
                "gymnasium.spaces.Discrete (continuous actions are out of scope for now)"
            )
        self.formula, header_scales = formula_and_scales(formula)
        available = tuple(self.predictor.signal_names)
        self.formula.require_signals(
            available, where=f"the signal_names of {type(self.predictor).__name__}"
        )
        self.horizon = _positive_int("horizon", horizon)
        self.beam_width = None if beam_width is None else _positive_int("beam_width", beam_width)
        if not (math.isfinite(alpha) and alpha >= 0):
            raise ValueError(f"ShieldWrapper: alpha must be a finite number >= 0, got {alpha!r}")
        if not 0 < epsilon <= 1:
            raise ValueError(f"ShieldWrapper: epsilon must be in (0, 1], got {epsilon!r}")
        if decision not in ("clause", "min"):
            raise ValueError(f"ShieldWrapper: decision must be 'clause' or 'min', got {decision!r}")
        if on_fault not in ("safe_action", "raise"):
            raise ValueError(
                f"ShieldWrapper: on_fault must be 'safe_action' or 'raise', got {on_fault!r}"
            )
        if continuation not in ("hold", "safe", "escape"):
            raise ValueError(
                "ShieldWrapper: continuation must be 'hold', 'safe' or 'escape', got "
                f"{continuation!r}"
            )
        if substitute not in ("robust", "nearest"):
            raise ValueError(
                f"ShieldWrapper: substitute must be 'robust' or 'nearest', got {substitute!r}"
            )
        self.alpha, self.epsilon = float(alpha), float(epsilon)
        self.substitute: Substitute = substitute
        self.continuation: Continuation = continuation
        self.decision: Decision = decision
        self.on_fault: OnFault = on_fault
        self.imminence = self._check_imminence(imminence, available)
        self.scales = self._check_scales({**header_scales, **dict(scales or {})})
        self.margin = self._check_margin(margin)
        self.prior = prior
        self.clauses = conjuncts(self.formula)
        self._clause_texts = tuple(str(clause) for clause in self.clauses)
        self._scored = rescale(self.formula, self.scales) if self.scales else self.formula
        self._space = space
        self._actions: _IntArray = np.arange(space.n, dtype=np.int64) + int(space.start)
        self._safe = _action_index(self.predictor.safe_action, space)
        #: The candidate plans, one per action (held, or continued by the safe action), or two
        #: per action for ``escape`` (the held ones first: row ``_safe`` is the held safe action).
        held: _IntArray = np.repeat(self._actions[:, None], self.horizon, axis=1)
        backup = held.copy()
        backup[:, 1:] = self._actions[self._safe]
        self._held: _IntArray = {
            "hold": held,
            "safe": backup,
            "escape": np.concatenate([held, backup]),
        }[continuation]
        self._names = tuple(sorted(self.formula.signals | set(self.imminence or ())))
        self._table = _ClauseTable(self._scored, self._names)
        self._all = np.ones(len(self.clauses), dtype=bool)
        self._all_indices = tuple(range(len(self.clauses)))
        gate = self.imminence or {}
        self._gate_rows = (
            np.array([self._names.index(name) for name in gate], np.int64) if gate else None
        )
        self._gate_c = np.array(list(gate.values())) if gate else None
        self._scale_rows = (
            np.array([self.scales.get(name, 1.0) for name in self._names])[:, None, None]
            if self.scales
            else None
        )
        self._pending: npt.NDArray[np.float64] | None = None
        self._last_obs: Any = None
        self._needs_reset = True
        #: The decision of the latest :meth:`step` (``None`` before the first of an episode).
        self.last_decision: ShieldDecision | None = None
        self._steps = self._vetoes = self._faults = 0

    @classmethod
    def from_config(
        cls,
        env: gym.Env[ObsType, np.int64],
        path: str | os.PathLike[str],
        *,
        profile: str = "default",
        **overrides: Any,
    ) -> ShieldWrapper[ObsType]:
        """Build the shield a ``configs/shield/*.yaml`` file describes, with gate ``profile``.

        ``path`` may also name a shipped config (``"crowdnav"``, ``"driving"``). The config's
        ``formula`` (and a ``margin`` given as a file) is resolved relative to the config file.
        ``overrides`` are keyword arguments of the constructor that replace the file's values
        (``alpha=0.3``, ``prior=...``, ``formula=...``).

        :raises ConfigError: the file does not fit :class:`ShieldConfig` (naming key and line).
        :raises KeyError: ``profile`` is not one of the file's ``profiles``.
        """
        path = shield_config_path(path)
        config = load_config(path, ShieldConfig)

        def resolve(value: str) -> str:
            return resolve_config_path(path, value)

        settings: dict[str, Any] = {
            "formula": resolve(config.formula),
            "horizon": config.horizon,
            "alpha": config.alpha,
            "epsilon": config.epsilon,
            "beam_width": config.beam_width,
            "decision": config.decision,
            "scales": config.scales,
            "margin": resolve(config.margin) if isinstance(config.margin, str) else config.margin,
            "on_fault": config.on_fault,
            "continuation": config.continuation,
            "substitute": config.substitute,
            "imminence": config.gate(profile),
        }
        for key in cls._unused_config_keys:
            settings.pop(key)
        settings.update(overrides)
        formula = settings.pop("formula")
        try:
            return cls(env, formula, **settings)
        except FileNotFoundError as exc:
            raise ConfigError(
                str(exc), "formula", "write the path relative to the config file", os.fspath(path)
            ) from exc

    @staticmethod
    def _check_imminence(
        imminence: Mapping[str, float] | None, available: tuple[str, ...]
    ) -> dict[str, float] | None:
        if imminence is None:
            return None
        if not isinstance(imminence, Mapping) or not imminence:
            raise ValueError(
                "ShieldWrapper: imminence must be a non-empty dict signal -> threshold "
                f"(e.g. {{'min_clearance': 0.3}}) or None to disable the gate, got {imminence!r}"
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

    def _check_scales(self, scales: Mapping[str, Any]) -> dict[str, float]:
        checked: dict[str, float] = {}
        for name, value in scales.items():
            if name not in self.formula.signals:
                close = difflib.get_close_matches(name, sorted(self.formula.signals), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise ValueError(
                    f"ShieldWrapper: scales names {name!r}{hint}, which the formula does not "
                    f"read; it reads {sorted(self.formula.signals)}"
                )
            try:
                scale = float(value)
            except (TypeError, ValueError):
                scale = math.nan
            if not (math.isfinite(scale) and scale > 0):
                raise ValueError(
                    f"ShieldWrapper: scales[{name!r}] must be a positive number, got {value!r}"
                )
            checked[name] = scale
        return checked

    def _check_margin(self, margin: float | str | os.PathLike[str]) -> float:
        if isinstance(margin, str | os.PathLike):
            return read_margin(margin, self.formula)
        if isinstance(margin, bool) or not isinstance(margin, numbers.Real):
            raise TypeError(f"ShieldWrapper: margin must be a number or a file, got {margin!r}")
        if not (math.isfinite(margin) and margin >= 0):
            raise ValueError(f"ShieldWrapper: margin must be a finite number >= 0, got {margin!r}")
        return float(margin)

    # --- prediction and robustness ----------------------------------------------------------

    def _predict(self, plans: _IntArray) -> tuple[_FloatArray, _FloatArray]:
        """Per-clause robustness ``(n_clauses, N)`` of every plan ``(N, L)`` at its first
        predicted tick, in one batched call, and the checked prediction stacked in
        ``self._names`` order, ``(signals, N, L)``.

        :raises _PredictionError: the predictor raised or returned something unusable.
        """
        try:
            raw = self.predictor.predict_signals(plans)
        except Exception as exc:  # any predictor bug is a fault, never a crashed episode
            raise _PredictionError(f"predict_signals raised {type(exc).__name__}: {exc}") from exc
        if not isinstance(raw, Mapping):
            raise _PredictionError(
                f"predict_signals returned {type(raw).__name__}, not a dict of arrays"
            )
        try:
            stacked = np.array([raw[name] for name in self._names], dtype=np.float64)
        except (KeyError, TypeError, ValueError):
            stacked = None
        if stacked is None or stacked.shape != (len(self._names), *plans.shape):
            raise _PredictionError(self._diagnose(raw, plans.shape))
        if not np.isfinite(stacked).all():
            bad = [
                name
                for name, row in zip(self._names, stacked, strict=True)
                if not np.isfinite(row).all()
            ]
            raise _PredictionError(f"predict_signals returned non-finite values for {bad[0]!r}")
        scaled = stacked if self._scale_rows is None else stacked / self._scale_rows
        return self._table(scaled), stacked

    def _diagnose(self, raw: Mapping[str, Any], shape: tuple[int, ...]) -> str:
        """Say what is wrong with a prediction that did not stack to ``(signals, N, K)``."""
        for name in self._names:
            if name not in raw:
                return f"predict_signals returned no {name!r}"
            try:
                values = np.asarray(raw[name], dtype=np.float64)
            except (TypeError, ValueError):
                return f"predict_signals returned non-numeric values for {name!r}"
            if values.shape != shape:
                return (
                    f"predict_signals returned shape {values.shape} for {name!r}, expected {shape}"
                )
        return "predict_signals returned arrays that do not stack"

    def _imminence(self, stacked: _FloatArray, row: int) -> float | None:
        if self._gate_rows is None:
            return None
        return float((stacked[self._gate_rows, row].min(axis=-1) - self._gate_c).min())

    def _view(self, per_clause: _FloatArray) -> _View:
        """How this step's decision reads the clauses, from the held candidates' robustness."""
        best = per_clause.max(axis=1)
        avoidable = best >= 0  # as predicted: a margin makes certifying harder, not clauses fewer
        if self.decision == "min" or avoidable.all() or not avoidable.any():
            return _View("min", self._all, best, best)  # no unavoidable clause, or none avoidable
        return _View(self.decision, avoidable, best, per_clause[:, self._safe])

    def _keys(self, per_clause: _FloatArray, view: _View) -> tuple[_FloatArray, list[_FloatArray]]:
        """The decision's robustness of each candidate (veto when negative) and its ranking
        keys, most significant first; the policy prior is added to ``keys[0]``.

        - ``min``: the min over every clause, less the margin.
        - ``clause``: that over the avoidable clauses; for a candidate that drives an unavoidable
          clause deeper than the safe action, at most minus that excess (so it is vetoed and
          ranked after every candidate that does not); ties broken by the unavoidable clauses.
        """
        if view.rule == "min":
            rho = per_clause.min(axis=0)
            rho = rho - self.margin if self.margin else rho
            return rho, [rho]
        avoidable = per_clause[view.avoidable].min(axis=0) - self.margin
        unavoidable = per_clause[~view.avoidable]
        deeper = (view.reference[~view.avoidable, None] - unavoidable).max(axis=0)
        rho = np.where(deeper > 0, np.minimum(avoidable, -deeper), avoidable)
        return rho, [rho, unavoidable.min(axis=0)]

    def realised_robustness(
        self, signals: Sequence[Mapping[str, float]], decision: ShieldDecision
    ) -> float:
        """The robustness of ``decision``'s enforced clauses over observed signals (one
        ``info["signals"]`` per step after it), in the same scaled units as its prediction
        ``min(decision.clause_rho[i] for i in decision.enforced)``: what
        :mod:`~evoplan_gym.wrappers.calibration` compares."""
        stacked = np.array([[[row[name] for row in signals]] for name in self._names], np.float64)
        if self._scale_rows is not None:
            stacked = stacked / self._scale_rows
        per_clause = self._table(stacked)[:, 0]
        return float(per_clause[list(decision.enforced)].min())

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

        :raises ShieldFault: with ``on_fault="raise"``, when the predictor fails.
        """
        index = _action_index(proposed, self._space)
        try:
            return self._decide(index)
        except _PredictionError as fault:
            if self.on_fault == "raise":
                raise ShieldFault(f"ShieldWrapper: {fault}") from fault.__cause__
            return ShieldDecision(
                int(self._actions[index]),
                int(self._actions[self._safe]),
                index != self._safe,
                math.nan,
                math.nan,
                None,
                True,
                tuple(self._held[self._safe].tolist()),
                fault=str(fault),
            )

    def _decide(self, index: int) -> ShieldDecision:
        per_clause, stacked = self._predict(self._held)
        view = self._view(per_clause)
        plans = self._held
        if len(plans) > len(self._actions):  # "escape": which plan judges each action
            rows = self._escape_plans(per_clause, view)
            plans, per_clause, stacked = plans[rows], per_clause[:, rows], stacked[:, rows]
        rho, _ = self._keys(per_clause, view)
        unavoidable = tuple(self._clause_texts[i] for i in np.flatnonzero(view.best < 0))
        enforced = (
            self._all_indices
            if view.avoidable is self._all
            else tuple(np.flatnonzero(view.avoidable).tolist())
        )
        imminence = self._imminence(stacked, index)
        imminent = imminence is None or imminence < 0
        rho_proposed = float(rho[index])
        if rho_proposed >= 0 or not imminent:
            return ShieldDecision(
                int(self._actions[index]),
                int(self._actions[index]),
                False,
                rho_proposed,
                rho_proposed,
                imminence,
                imminent,
                tuple(plans[index].tolist()),
                unavoidable=unavoidable,
                enforced=enforced,
                clause_rho=tuple(per_clause[:, index].tolist()),
            )
        # Each clause's part in the veto: an avoidable one by its robustness less the margin, an
        # unavoidable one by how far below the safe action's value it is driven.
        judged = np.where(
            view.avoidable,
            per_clause[:, index] - self.margin,
            per_clause[:, index] - view.reference,
        )
        chosen, rho_chosen, clause_rho = self._substitute(index, plans, per_clause, view)
        return ShieldDecision(
            int(self._actions[index]),
            int(chosen[0]),
            True,
            rho_proposed,
            rho_chosen,
            imminence,
            imminent,
            tuple(chosen.tolist()),
            veto_clause=self._clause_texts[int(np.argmin(judged))],
            unavoidable=unavoidable,
            enforced=enforced,
            clause_rho=tuple(clause_rho.tolist()),
        )

    def _escape_plans(self, per_clause: _FloatArray, view: _View) -> _IntArray:
        """For ``continuation="escape"``: the row of the plan that judges each action: its
        backup plan while some backup plan is certified, else the better of its held and
        backup plans by the decision's keys and the leximin tie-break."""
        rho, keys = self._keys(per_clause, view)
        n = len(self._actions)
        if (rho[n:] >= 0).any():
            return np.arange(n) + n
        keys += _leximin(per_clause, view)
        backup, tied = np.zeros(n, dtype=bool), np.ones(n, dtype=bool)
        for key in keys:  # lexicographic: the backup plan wins only where strictly better
            backup |= tied & (key[n:] > key[:n])
            tied &= key[n:] == key[:n]
            if not tied.any():
                break
        return np.arange(n) + n * backup

    def _substitute(
        self, proposed: int, plans: _IntArray, per_clause: _FloatArray, view: _View
    ) -> tuple[_IntArray, float, _FloatArray]:
        """Pick the plan to start on a veto, from the held plans (and the beam's).

        :param proposed: index of the vetoed action.
        :param per_clause: per-clause robustness of ``plans``, ``(n_clauses, N)``.
        :returns: the chosen plan (its first action is executed), its decision robustness and
            its per-clause robustness.
        """
        if self.beam_width is not None:
            beam, beam_clauses = self._beam(view)
            plans = np.concatenate([plans, beam])
            per_clause = np.concatenate([per_clause, beam_clauses], axis=1)
        rho, keys = self._keys(per_clause, view)
        keys += _leximin(per_clause, view)
        certified = rho >= 0
        nearest = self.substitute == "nearest"
        if certified.any() and (self.alpha > 0 or nearest):  # certified plans first, then:
            front = [certified.astype(np.float64)]
            if nearest:  # the first action nearest the proposed one
                front.append(-np.abs(plans[:, 0] - self._actions[proposed]).astype(np.float64))
            if self.alpha > 0:  # the prior ranks certified plans only
                prior = prior_bonus(self._probabilities(proposed), self.alpha, self.epsilon)
                keys[0] = keys[0] + prior[plans[:, 0] - int(self._space.start)]
            keys = [*front, *keys]
        best = _lexicographic_argmax(keys)
        return plans[best], float(rho[best]), per_clause[:, best]

    def _beam(self, view: _View) -> tuple[_IntArray, _FloatArray]:
        """Beam search over K-step sequences, keeping the B best prefixes by the decision's
        ranking keys (this step's view of the clauses).

        One batched prediction and robustness call per depth; the B survivors are returned
        with their per-clause robustness.
        """
        assert self.beam_width is not None
        n = len(self._actions)
        prefixes: _IntArray = np.empty((1, 0), dtype=np.int64)
        per_clause = np.zeros((len(self.clauses), 1))
        for _ in range(self.horizon):
            plans = np.concatenate(
                [np.repeat(prefixes, n, axis=0), np.tile(self._actions, len(prefixes))[:, None]],
                axis=1,
            )
            per_clause, _ = self._predict(plans)
            _, keys = self._keys(per_clause, view)
            keys += _leximin(per_clause, view)
            keep = np.lexsort([-key for key in reversed(keys)])[: self.beam_width]
            prefixes, per_clause = plans[keep], per_clause[:, keep]
        return prefixes, per_clause

    # --- gymnasium API ----------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        """Reset the env, the shield's episode counters and :attr:`last_decision` (a decision
        of the previous episode must not be read as this one's)."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._last_obs, self._pending, self._needs_reset = obs, None, False
        self.last_decision = None
        self._steps = self._vetoes = self._faults = 0
        return obs, info

    def step(self, action: np.int64) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        """Execute ``action`` or its substitute; add ``info["shield"]`` (a ShieldDecision dict).

        At the episode's end ``info["shield"]`` also holds ``vetoes``, ``veto_rate`` and
        ``faults`` (the steps whose prediction faulted).
        """
        if self._needs_reset:
            raise gym.error.ResetNeeded("ShieldWrapper: call reset() before step()")
        decision = self.last_decision = self.decide(action)
        obs, reward, terminated, truncated, info = self.env.step(np.int64(decision.executed))
        self._last_obs, self._pending = obs, None
        self._steps += 1
        self._vetoes += decision.vetoed
        self._faults += decision.fault is not None
        report = decision.as_info()
        if terminated or truncated:
            report.update(
                vetoes=self._vetoes, veto_rate=self._vetoes / self._steps, faults=self._faults
            )
        return obs, reward, terminated, truncated, {**info, "shield": report}


def _leximin(per_clause: _FloatArray, view: _View) -> list[_FloatArray]:
    """Tie-breaks after the decision's keys: the enforced clauses' robustness in increasing
    order from the second-worst on (leximin), so candidates tied on their worst clause (a clause
    every candidate meets exactly, such as ``lat_accel <= 0`` while going straight) are ranked
    by the next one instead of by their order in the action space."""
    rows = per_clause if view.rule == "min" else per_clause[view.avoidable]
    return list(np.sort(rows, axis=0)[1:])


def _lexicographic_argmax(keys: list[_FloatArray]) -> int:
    """The first index maximising ``keys[0]``, ties broken by ``keys[1]``, and so on."""
    candidates = np.arange(len(keys[0]))
    for key in keys:
        if len(candidates) == 1:
            break  # the later keys only break ties
        values = key[candidates]
        candidates = candidates[values == values.max()]
    return int(candidates[0])


@dataclass(frozen=True)
class _View:
    """How one step's decision reads the clauses: the rule in force (``min`` also where no
    clause is unavoidable, or none avoidable), which clauses are avoidable (some held
    candidate certifies them), each clause's best robustness over the held candidates, and its
    robustness under the held safe action (what an unavoidable clause must not fall below)."""

    rule: Literal["min", "clause"]
    avoidable: npt.NDArray[np.bool_]
    best: _FloatArray
    reference: _FloatArray


class StopOnVetoWrapper(ShieldWrapper[ObsType]):
    """The STOP-on-veto baseline: :class:`ShieldWrapper`'s veto, substituting ``safe_action``.

    Same prediction, robustness, decision rule and gate as the MPC shield; only the substitute
    differs, so a figure comparing the two isolates what MPC substitution adds over stopping.
    """

    def __init__(
        self,
        env: gym.Env[ObsType, np.int64],
        formula: Formula | str | os.PathLike[str],
        *,
        horizon: int = 5,
        imminence: Mapping[str, float] | None = None,
        decision: Decision = "clause",
        scales: Mapping[str, float] | None = None,
        margin: float | str | os.PathLike[str] = 0.0,
        on_fault: OnFault = "safe_action",
        continuation: Continuation = "hold",
    ) -> None:
        super().__init__(
            env,
            formula,
            horizon=horizon,
            imminence=imminence,
            decision=decision,
            scales=scales,
            margin=margin,
            on_fault=on_fault,
            continuation=continuation,
        )

    _unused_config_keys: ClassVar[tuple[str, ...]] = (
        "alpha",
        "epsilon",
        "beam_width",
        "substitute",
    )

    def _substitute(
        self, proposed: int, plans: _IntArray, per_clause: _FloatArray, view: _View
    ) -> tuple[_IntArray, float, _FloatArray]:
        rho, _ = self._keys(per_clause, view)
        return plans[self._safe], float(rho[self._safe]), per_clause[:, self._safe]
