"""Exact discrete-time STL robustness, in batch with numpy.

Semantics are Donzé–Maler's quantitative ones over samples, matching rtamt 0.4.10's discrete-time
offline evaluator: windows are cut at the trace end, an empty ``G`` window is +inf and an empty
``F`` window is -inf. Every operator is a min, a max or a negation, so results are exact (no
rounding beyond the atoms' ``x - c``) and independent of evaluation order.

Two evaluators share one semantics:

* :func:`robustness_trace` computes every node's trace, ``(B, T)``, bottom-up; bounded windows use
  a sparse table (``O(T log w)`` per node) and unbounded ones a reversed cumulative min/max.
* :func:`robustness` needs one sample, so it pushes the window reductions down to the signals
  first: ``G(speed <= c)`` at ``t`` is ``c - max(speed[t:])`` -- one reduction per (signal,
  window), no per-atom trace. ``min`` distributes over ``&`` and ``G``, ``max`` over ``|`` and
  ``F``; only where neither does (``G(a | b)``) is a sub-formula's trace built, on just the samples
  it can reach. The pushed-down plan is compiled once per formula and cached on it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from evoplan_gym.stl.syntax import (
    Always,
    And,
    Atom,
    Eventually,
    Formula,
    Implies,
    Not,
    Or,
    conjuncts,
)

__all__ = ["clause_robustness", "robustness", "robustness_trace"]

Agg = Literal["point", "min", "max"]
_FLIP: dict[Agg, Agg] = {"point": "point", "min": "max", "max": "min"}
_REDUCE = {"min": np.minimum.reduce, "max": np.maximum.reduce}
_FOLD = {"min": np.minimum, "max": np.maximum}
_IDENTITY = {"min": np.inf, "max": -np.inf}

# Below this many elements per (window, reduction) group, stacking the signals and reducing them
# in one call beats one call per signal (numpy's per-call overhead dominates small arrays, as in
# the shield's 4 candidates x 15 samples); above it, the stack's copy costs more than it saves.
_STACK_LIMIT = 1 << 16


def robustness_trace(formula: Formula, signals: Mapping[str, np.typing.ArrayLike]) -> np.ndarray:
    """Robustness of ``formula`` at every sample: an array of the signals' shape ``(..., T)``."""
    arrays, batch_shape, length = _prepare(formula, signals)
    return _trace(formula, arrays).reshape((*batch_shape, length))


def robustness(
    formula: Formula, signals: Mapping[str, np.typing.ArrayLike], t: int = 0
) -> np.ndarray:
    """Robustness of ``formula`` at sample ``t`` (negative counts from the end), per trace.

    :param signals: signal name -> array ``(..., T)``; every array has the same shape.
    :returns: an array of the batch shape ``...`` (0-d for one trace).
    """
    arrays, batch_shape, length = _prepare(formula, signals)
    t = _sample_index(t, length)
    return _plan(formula).evaluate(arrays, t, length).reshape(batch_shape)


def clause_robustness(
    formula: Formula, signals: Mapping[str, np.typing.ArrayLike], t: int = 0
) -> np.ndarray:
    """Robustness of each top-level conjunct at ``t``: shape ``(n_clauses, ...)``.

    The argmin over axis 0 is the *binding clause*, the one a violation is blamed on.
    """
    arrays, batch_shape, length = _prepare(formula, signals)
    t = _sample_index(t, length)
    rows = [_plan(clause).evaluate(arrays, t, length) for clause in conjuncts(formula)]
    return np.stack(rows).reshape((len(rows), *batch_shape))


def _sample_index(t: int, length: int) -> int:
    if isinstance(t, bool) or not isinstance(t, int | np.integer):
        raise TypeError(f"t must be an integer sample index, got {t!r}")
    if not -length <= t < length:
        raise ValueError(f"t={t} is outside the trace of {length} samples (use 0..{length - 1})")
    return int(t) % length


def _prepare(
    formula: Formula, signals: Mapping[str, np.typing.ArrayLike]
) -> tuple[dict[str, np.ndarray], tuple[int, ...], int]:
    """Check and view the signals the formula reads as float arrays ``(B, T)``."""
    if not isinstance(signals, Mapping):
        raise TypeError(f"signals must map names to arrays, got {type(signals).__name__}")
    names = _plan(formula).signal_names
    arrays: dict[str, np.ndarray] = {}
    shape: tuple[int, ...] | None = None
    for name in names:
        try:
            value = signals[name]
        except KeyError:
            formula.require_signals(signals.keys(), where="the signals given")
            raise
        x = np.asarray(value, dtype=np.float64)
        if shape is None:
            shape = x.shape
            if x.ndim == 0 or shape[-1] == 0:
                raise ValueError(
                    f"signal {name!r} has shape {shape}: signals need a time axis of at least "
                    "one sample, shape (..., T)"
                )
        elif x.shape != shape:
            raise ValueError(
                f"signal {name!r} has shape {x.shape} but {names[0]!r} has {shape}: all signals "
                "must share one shape (..., T)"
            )
        arrays[name] = x if x.ndim == 2 else x.reshape(-1, shape[-1])
    assert shape is not None  # every formula reads at least one signal
    return arrays, shape[:-1], shape[-1]


# --- full traces ---------------------------------------------------------------------------------


def _trace(node: Formula, arrays: Mapping[str, np.ndarray]) -> np.ndarray:
    if isinstance(node, Atom):
        x = arrays[node.signal]
        return x - node.threshold if node.sign > 0 else node.threshold - x
    if isinstance(node, Not):
        return -_trace(node.child, arrays)
    if isinstance(node, And | Or):
        fold = np.minimum if isinstance(node, And) else np.maximum
        traces = [_trace(child, arrays) for child in node.children_]
        out = traces[0]
        for other in traces[1:]:
            out = fold(out, other)
        return out
    if isinstance(node, Implies):
        return np.maximum(-_trace(node.antecedent, arrays), _trace(node.consequent, arrays))
    if isinstance(node, Always | Eventually):
        agg: Agg = "min" if isinstance(node, Always) else "max"
        return _sliding(_trace(node.child, arrays), node.interval, agg)
    raise TypeError(f"unknown formula node {type(node).__name__}")


def _sliding(r: np.ndarray, interval: tuple[int, int] | None, agg: Agg) -> np.ndarray:
    """``out[t] = agg(r[t+a .. min(t+b, T-1)])``, the identity where that window is empty."""
    fold, identity = _FOLD[agg], _IDENTITY[agg]
    length = r.shape[-1]
    if interval is None:
        return fold.accumulate(r[..., ::-1], axis=-1)[..., ::-1]
    lo, hi = interval
    if lo >= length:
        return np.full_like(r, identity)
    width = min(hi, length - 1) - lo + 1
    # s[i] = r[lo + i], padded with the identity so every window has `width` entries.
    s = np.full((*r.shape[:-1], length + width - 1), identity)
    s[..., : length - lo] = r[..., lo:]
    span = 1
    while 2 * span <= width:  # sparse table: s[i] becomes agg(s[i : i + 2 * span])
        s = fold(s[..., :-span], s[..., span:])
        span *= 2
    return fold(s[..., :length], s[..., width - span : width - span + length])


def _reach(node: Formula) -> int | None:
    """How many samples past ``t`` the value at ``t`` depends on (None: up to the trace end)."""
    deepest = 0
    for child in node.children():
        below = _reach(child)
        if below is None:
            return None
        deepest = max(deepest, below)
    if isinstance(node, Always | Eventually):
        return None if node.interval is None else node.interval[1] + deepest
    return deepest


# --- one sample: pushed-down reductions ----------------------------------------------------------


@dataclass
class _Group:
    """Signals reduced the same way over the same window ``[t + lo, t + hi]`` (hi None: to end)."""

    lo: int
    hi: int | None
    agg: Agg
    names: list[str] = field(default_factory=list)
    row: int = 0  # first row of R this group fills


@dataclass
class _Fallback:
    """``(-1 if negated) * agg`` over the window of a sub-formula's trace."""

    node: Formula
    agg: Agg
    lo: int
    hi: int | None
    negated: bool
    reach: int | None


@dataclass
class _Use:
    """One atom occurrence: ``sign * (R[row] - threshold)``."""

    row_key: tuple[int, int | None, Agg, str]
    sign: float
    threshold: float


@dataclass
class _Combine:
    """``min``/``max`` over atom values and sub-expressions.

    After compilation a combine's own atom values are the rows ``[first, stop)`` of one array.
    """

    agg: Agg
    uses: list[_Use] = field(default_factory=list)
    subs: list[_Combine | _Fallback] = field(default_factory=list)
    first: int = 0
    stop: int = 0

    def absorb(self, expr: _Combine | _Fallback) -> None:
        """Add a child; a child combine of the same kind (or a lone atom) merges into this one."""
        if isinstance(expr, _Combine) and (
            expr.agg == self.agg or len(expr.uses) + len(expr.subs) == 1
        ):
            self.uses.extend(expr.uses)
            self.subs.extend(expr.subs)
        else:
            self.subs.append(expr)


class _Plan:
    """A formula compiled to: reduce signals per window, then combine atom values by min/max."""

    def __init__(self, formula: Formula) -> None:
        self.signal_names = tuple(sorted(formula.signals))
        self.groups: dict[tuple[int, int | None, Agg], _Group] = {}
        root = _Combine("min")
        root.absorb(self._compile(formula, "point", 0, 0, False))
        self.root = root
        uses = self._number(root, [])
        rows: dict[tuple[int, int | None, Agg, str], int] = {}
        n_rows = 0
        for group in self.groups.values():
            group.row = n_rows
            for offset, name in enumerate(group.names):
                rows[(group.lo, group.hi, group.agg, name)] = n_rows + offset
            n_rows += len(group.names)
        self.n_rows = n_rows
        self.use_rows = np.array([rows[use.row_key] for use in uses], dtype=np.intp)
        self.thresholds = np.array([[use.threshold] for use in uses]).reshape(-1, 1)
        self.signs = np.array([[use.sign] for use in uses]).reshape(-1, 1)

    def _number(self, combine: _Combine, uses: list[_Use]) -> list[_Use]:
        """Lay every combine's atoms out contiguously, so each reads one slice of the values."""
        combine.first = len(uses)
        uses.extend(combine.uses)
        combine.stop = len(uses)
        for sub in combine.subs:
            if isinstance(sub, _Combine):
                self._number(sub, uses)
        return uses

    def _compile(
        self, node: Formula, agg: Agg, lo: int, hi: int | None, negated: bool
    ) -> _Combine | _Fallback:
        """Expression for ``(-1)^negated * agg_{s in [t+lo, t+hi]} rho(node, s)``."""
        if isinstance(node, Not):
            return self._compile(node.child, _FLIP[agg], lo, hi, not negated)
        if isinstance(node, Atom):  # a reduction of one atom is a reduction of its signal
            return _Combine("min", uses=[self._use(node, agg, lo, hi, negated)])
        if isinstance(node, And | Or | Implies):
            # A point, a min over &, a max over |: the reduction distributes over the children.
            junction: Agg = "min" if isinstance(node, And) else "max"
            if agg not in ("point", junction):
                return _Fallback(node, agg, lo, hi, negated, _reach(node))
            if isinstance(node, Implies):  # a -> b is !a | b
                children = [(node.antecedent, True), (node.consequent, False)]
            else:
                children = [(child, False) for child in node.children_]
            combine = _Combine(_FLIP[junction] if negated else junction)
            for child, flips in children:
                child_agg = _FLIP[agg] if flips else agg
                combine.absorb(self._compile(child, child_agg, lo, hi, negated ^ flips))
            return combine
        if isinstance(node, Always | Eventually):
            temporal: Agg = "min" if isinstance(node, Always) else "max"
            if agg not in ("point", temporal):
                return _Fallback(node, agg, lo, hi, negated, _reach(node))
            if node.interval is None:
                return self._compile(node.child, temporal, lo, None, negated)
            a, b = node.interval
            return self._compile(
                node.child, temporal, lo + a, None if hi is None else hi + b, negated
            )
        raise TypeError(f"unknown formula node {type(node).__name__}")

    def _use(self, atom: Atom, agg: Agg, lo: int, hi: int | None, negated: bool) -> _Use:
        # agg_s sign*(x_s - c) = sign*(agg'_s x_s - c), agg' flipped when sign < 0.
        signal_agg = agg if atom.sign > 0 else _FLIP[agg]
        group = self.groups.setdefault((lo, hi, signal_agg), _Group(lo, hi, signal_agg))
        if atom.signal not in group.names:
            group.names.append(atom.signal)
        sign = -atom.sign if negated else atom.sign
        return _Use((lo, hi, signal_agg, atom.signal), sign, atom.threshold)

    def evaluate(self, arrays: Mapping[str, np.ndarray], t: int, length: int) -> np.ndarray:
        batch = next(iter(arrays.values())).shape[0]
        reduced = np.empty((self.n_rows, batch))
        for group in self.groups.values():
            self._reduce(
                group, arrays, t, length, reduced[group.row : group.row + len(group.names)]
            )
        values = reduced[self.use_rows]
        values -= self.thresholds
        values *= self.signs
        return self._combine(self.root, values, arrays, t, length)

    @staticmethod
    def _reduce(
        group: _Group, arrays: Mapping[str, np.ndarray], t: int, length: int, out: np.ndarray
    ) -> None:
        if group.agg == "point":
            for row, name in enumerate(group.names):
                out[row] = arrays[name][:, t + group.lo]
            return
        start, stop = _window(group.lo, group.hi, t, length)
        if start >= stop:
            out[...] = _IDENTITY[group.agg]  # the signal's reduction over no samples
            return
        reduce = _REDUCE[group.agg]
        if len(group.names) * out.shape[1] * (stop - start) <= _STACK_LIMIT:
            window = np.array([arrays[name][:, start:stop] for name in group.names])
            reduce(window, axis=-1, out=out)
        else:
            for row, name in enumerate(group.names):
                reduce(arrays[name][:, start:stop], axis=-1, out=out[row])

    def _combine(
        self,
        expr: _Combine | _Fallback,
        values: np.ndarray,
        arrays: Mapping[str, np.ndarray],
        t: int,
        length: int,
    ) -> np.ndarray:
        if isinstance(expr, _Fallback):
            return _fallback(expr, arrays, t, length)
        fold = _FOLD[expr.agg]
        out = (
            _REDUCE[expr.agg](values[expr.first : expr.stop], axis=0)
            if expr.stop > expr.first
            else None
        )
        for sub in expr.subs:
            value = self._combine(sub, values, arrays, t, length)
            out = value if out is None else fold(out, value)
        assert out is not None  # a combine always has an atom or a sub-expression
        return out


def _fallback(expr: _Fallback, arrays: Mapping[str, np.ndarray], t: int, length: int) -> np.ndarray:
    batch = next(iter(arrays.values())).shape[0]
    start, stop = _window(expr.lo, expr.hi, t, length)
    if start >= stop:
        value = np.full(batch, _IDENTITY[expr.agg])
    else:
        # Future-time values on [start, stop) depend only on samples [start, stop + reach).
        end = length if expr.reach is None else min(stop + expr.reach, length)
        window = {name: arrays[name][:, start:end] for name in expr.node.signals}
        value = _REDUCE[expr.agg](_trace(expr.node, window)[:, : stop - start], axis=-1)
    return -value if expr.negated else value


def _window(lo: int, hi: int | None, t: int, length: int) -> tuple[int, int]:
    """Samples ``[start, stop)`` of the window ``[t + lo, t + hi]``, cut at the trace end."""
    return t + lo, length if hi is None else min(t + hi + 1, length)


def _plan(formula: Formula) -> _Plan:
    """The compiled plan, cached on the (immutable) formula the first time it is evaluated."""
    cache = vars(formula)
    plan = cache.get("_robustness_plan")
    if plan is None:
        plan = cache["_robustness_plan"] = _Plan(formula)
    return plan
