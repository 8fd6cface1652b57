"""Split-conformal thresholds: loosen a formula by one margin so it covers new demonstrations.

In negation normal form (negations on atoms only, folded into their comparison) every atom
enters the robustness with a plus sign through mins and maxes, so loosening every atom by ``m``
shifts the formula's robustness by exactly ``m``. With ``n`` calibration positives the search
never saw, ``m`` is the ``ceil((n + 1)(1 - delta))``-th smallest violation ``max(0, -rho)``; a
new demonstration from the same distribution then satisfies the loosened formula with
probability at least ``1 - delta`` (split conformal prediction, exchangeability only).

One margin for every atom lets the loosest clause set it: a jerk bound with a long tail then
loosens a clearance floor by as much, in scaled units, and the floor stops meaning anything.
:func:`clause_margins` gives each clause ``i`` its own margin ``m * w_i`` instead (normalised
split conformal): the score of a calibration positive is ``max_i max(0, -rho_i) / w_i``, ``m``
its order statistic as above, and the weights ``w_i`` come from the *search* positives only
(:func:`tail_weights`: how spread out clause ``i``'s robustness is in its lower tail, where a new
demonstration's violation comes from, within a factor ``1 / floor`` of the widest). Since the
weights do not depend on the calibration positives, a new demonstration still satisfies every
clause loosened by ``m * w_i`` with probability at least ``1 - delta``.

>>> from evoplan_gym.stl import parse
>>> str(loosen(parse("G(a >= 1) & !(F(b > 2))"), 0.5, {"a": 1.0, "b": 2.0}))
'G(a >= 0.5) & G(b <= 3.0)'
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from evoplan_gym.mining.trees import map_atoms
from evoplan_gym.stl import Always, And, Atom, Eventually, Formula, Implies, Not, Or

__all__ = [
    "clause_margins",
    "conformal_margin",
    "loosen",
    "negation_normal_form",
    "tail_weights",
]

_NEGATED = {">=": "<", ">": "<=", "<=": ">", "<": ">="}


def negation_normal_form(formula: Formula, negate: bool = False) -> Formula:
    """The same robustness at every sample, with negations folded into the atoms."""
    if isinstance(formula, Atom):
        if not negate:
            return formula
        return Atom(formula.signal, _NEGATED[formula.op], formula.threshold)  # type: ignore[arg-type]
    if isinstance(formula, Not):
        return negation_normal_form(formula.child, not negate)
    if isinstance(formula, Implies):
        return negation_normal_form(Or((Not(formula.antecedent), formula.consequent)), negate)
    if isinstance(formula, And | Or):
        children = tuple(negation_normal_form(child, negate) for child in formula.children_)
        return (Or if isinstance(formula, And) == negate else And)(children)
    if isinstance(formula, Always | Eventually):
        child = negation_normal_form(formula.child, negate)
        kind = (Eventually if isinstance(formula, Always) else Always) if negate else type(formula)
        return kind(child, formula.interval)
    raise TypeError(f"unknown formula node {type(formula).__name__}")


def loosen(formula: Formula, margin: float, scales: Mapping[str, float] | None = None) -> Formula:
    """Every atom of ``formula`` (put in NNF) loosened by ``margin`` scaled units (each atom's
    signal's scale times ``margin`` in its own units; scale 1 where none is given)."""
    scales = scales or {}

    def widen(atom: Atom) -> Formula:
        step = margin * scales.get(atom.signal, 1.0)
        return Atom(atom.signal, atom.op, atom.threshold - atom.sign * step)

    return map_atoms(negation_normal_form(formula), widen)


def conformal_margin(robustness: np.typing.ArrayLike, delta: float) -> float:
    """The split-conformal margin of calibration robustness values (see the module docs).

    :raises ValueError: fewer than ``1/delta - 1`` calibration values (no finite guarantee).
    """
    values = np.asarray(robustness, dtype=np.float64).ravel()
    if not 0 < delta < 1:
        raise ValueError(f"delta must be in (0, 1), got {delta}")
    n = len(values)
    rank = math.ceil((n + 1) * (1 - delta))
    if rank > n:
        need = math.ceil(1 / delta - 1)
        raise ValueError(
            f"conformal margin at delta={delta} needs at least {need} calibration positives, "
            f"got {n}: collect more demonstrations or raise delta"
        )
    violations = np.sort(np.maximum(0.0, -values))
    return float(violations[rank - 1])


def tail_weights(
    robustness: np.typing.ArrayLike,
    *,
    lower: float = 0.005,
    upper: float = 0.05,
    floor: float = 0.25,
) -> np.ndarray:
    """Per-clause weights from search positives' robustness ``(n_clauses, n)``: the gap between
    the ``upper`` and ``lower`` quantiles of each clause's robustness, divided by the largest
    gap and kept at least ``floor``. The floor bounds how far the weights may trust the search
    positives' tail: one calibration positive that breaks a clause the search saw as tight
    (a rare way of moving) raises ``m`` by at most ``1 / floor`` times its violation."""
    values = np.atleast_2d(np.asarray(robustness, dtype=np.float64))
    gaps = np.quantile(values, upper, axis=1) - np.quantile(values, lower, axis=1)
    top = float(gaps.max())
    if top <= 0:
        return np.ones(len(gaps))
    return np.maximum(gaps / top, floor)


def clause_margins(
    robustness: np.typing.ArrayLike, weights: np.typing.ArrayLike, delta: float
) -> tuple[float, np.ndarray]:
    """The normalised conformal margin ``m`` of calibration robustness ``(n_clauses, n)`` and
    each clause's own margin ``m * w_i`` (see the module docs).

    >>> m, per_clause = clause_margins([[-1.0] * 99, [-0.1] * 99], [1.0, 0.1], 0.01)
    >>> m, per_clause.tolist()
    (1.0, [1.0, 0.1])
    """
    values = np.atleast_2d(np.asarray(robustness, dtype=np.float64))
    w = np.asarray(weights, dtype=np.float64).ravel()
    if w.shape != (values.shape[0],) or not np.all(w > 0):
        raise ValueError(f"clause_margins: need one positive weight per clause, got {w.tolist()}")
    scores = np.max(np.maximum(0.0, -values) / w[:, None], axis=0)
    margin = conformal_margin(-scores, delta)
    return margin, margin * w
