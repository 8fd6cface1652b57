"""Split-conformal thresholds: loosen a formula by one margin so it covers new demonstrations.

In negation normal form (negations on atoms only, folded into their comparison) every atom
enters the robustness with a plus sign through mins and maxes, so loosening every atom by ``m``
shifts the formula's robustness by exactly ``m``. With ``n`` calibration positives the search
never saw, ``m`` is the ``ceil((n + 1)(1 - delta))``-th smallest violation ``max(0, -rho)``; a
new demonstration from the same distribution then satisfies the loosened formula with
probability at least ``1 - delta`` (split conformal prediction, exchangeability only).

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

__all__ = ["conformal_margin", "loosen", "negation_normal_form"]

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
