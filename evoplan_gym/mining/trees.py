"""Formula tree rewriting shared by the miner's modules: rebuild a node, map its atoms."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from evoplan_gym.stl import Always, And, Atom, Eventually, Formula, Implies, Not, Or

__all__ = ["atoms", "map_atoms", "rebuild", "simplify"]


def rebuild(node: Formula, children: Sequence[Formula]) -> Formula:
    """``node`` with new children (same operator, same window)."""
    if isinstance(node, And | Or):
        return type(node)(tuple(children))
    if isinstance(node, Implies):
        return Implies(children[0], children[1])
    if isinstance(node, Not):
        return Not(children[0])
    if isinstance(node, Always | Eventually):
        return type(node)(children[0], node.interval)
    raise TypeError(f"cannot rebuild {type(node).__name__}")


def map_atoms(formula: Formula, function: Callable[[Atom], Formula]) -> Formula:
    """``formula`` with every atom replaced by ``function(atom)``."""
    if isinstance(formula, Atom):
        return function(formula)
    return rebuild(formula, [map_atoms(child, function) for child in formula.children()])


def atoms(formula: Formula) -> list[Atom]:
    """The atoms, left to right."""
    if isinstance(formula, Atom):
        return [formula]
    return [atom for child in formula.children() for atom in atoms(child)]


def simplify(formula: Formula) -> Formula:
    """Repeated children of ``&``/``|`` dropped (``a | b | b`` is ``a | b``): same robustness."""
    if isinstance(formula, Atom):
        return formula
    kids = [simplify(child) for child in formula.children()]
    if isinstance(formula, And | Or):
        unique = list(dict.fromkeys(kids))
        return unique[0] if len(unique) == 1 else type(formula)(tuple(unique))
    return rebuild(formula, kids)
