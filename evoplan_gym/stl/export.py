"""Formula text for other STL tools, so results can be cross-checked against them.

rtamt (the reference our robustness agrees with) writes ``always[a:b]``, ``eventually``, ``not``,
``and``, ``or`` and ``implies``; its discrete-time bounds count samples when the trace's time
column is ``0, 1, 2, ...``.
"""

from __future__ import annotations

from evoplan_gym.stl.syntax import Always, And, Atom, Eventually, Formula, Implies, Not, Or

__all__ = ["to_rtamt"]


def to_rtamt(formula: Formula) -> str:
    """rtamt 0.4.10 specification text for ``formula``, fully bracketed.

    >>> from evoplan_gym.stl import parse
    >>> to_rtamt(parse("G[0,3](x <= 1) -> !F(y > 0)"))
    '((always[0:3] (x <= 1.0)) implies (not (eventually (y > 0.0))))'
    """
    if isinstance(formula, Atom):
        return f"({formula.signal} {formula.op} {formula.threshold!r})"
    if isinstance(formula, Not):
        return f"(not {to_rtamt(formula.child)})"
    if isinstance(formula, And | Or):
        glue = " and " if isinstance(formula, And) else " or "
        return "(" + glue.join(to_rtamt(child) for child in formula.children_) + ")"
    if isinstance(formula, Implies):
        return f"({to_rtamt(formula.antecedent)} implies {to_rtamt(formula.consequent)})"
    if not isinstance(formula, Always | Eventually):
        raise TypeError(f"unknown formula node {type(formula).__name__}")
    name = "always" if isinstance(formula, Always) else "eventually"
    bounds = "" if formula.interval is None else f"[{formula.interval[0]}:{formula.interval[1]}]"
    return f"({name}{bounds} {to_rtamt(formula.child)})"
