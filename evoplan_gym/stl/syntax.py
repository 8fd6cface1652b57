"""The STL formula tree: immutable, hashable nodes with a canonical printer.

Nodes compare and hash structurally, so the miner can de-duplicate candidates with a ``set``.
``&`` and ``|`` are n-ary and flattened on construction (``(a & b) & c`` *is* ``a & b & c``), which
makes the printed text canonical: ``parse(str(f)) == f`` for every formula ``f``.

Temporal intervals are integer *sample* offsets: ``G[a,b] phi`` holds at sample ``t`` when ``phi``
holds at every sample ``t+a .. t+b``. ``G`` and ``F`` without an interval reach the trace end.
"""

from __future__ import annotations

import difflib
import math
import numbers
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, ClassVar, Literal

if TYPE_CHECKING:
    import numpy as np

__all__ = [
    "COMPARISONS",
    "Always",
    "And",
    "Atom",
    "Comparison",
    "Eventually",
    "Formula",
    "Implies",
    "Interval",
    "MissingSignalError",
    "Not",
    "Or",
    "conjuncts",
]

Comparison = Literal["<=", "<", ">=", ">"]
COMPARISONS: tuple[Comparison, ...] = ("<=", "<", ">=", ">")
Interval = tuple[int, int]

_SIGNAL_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")  # what the parser reads as a name
# Binding strength, loosest first; used to print only the parentheses the grammar needs.
_IMPLIES, _OR, _AND, _UNARY = 1, 2, 3, 4


class MissingSignalError(KeyError):
    """A formula reads a signal that the trace (or env) does not provide.

    A near miss between a missing name and an unused given one is named in the message: as the
    formula's fix (``did you mean``) when the given names are ``fixed`` (an env's signals), or
    as a pair either side of which may be misspelt when they are not (a trace file's header,
    which a user wrote as much as the formula).
    """

    def __init__(
        self,
        missing: Iterable[str],
        available: Iterable[str],
        *,
        where: str,
        used: Iterable[str] = (),
        fixed: bool = True,
    ) -> None:
        self.missing = tuple(sorted(missing))
        self.available = tuple(sorted(available))
        # Suggest only names the formula does not already read: those may be misspellings.
        unused = sorted(set(self.available) - set(used))
        hints, pairs = [], []
        for name in self.missing:
            close = difflib.get_close_matches(name, unused, n=1)
            if close and fixed:
                hints.append(f"{name!r} (did you mean {close[0]!r}?)")
            else:
                hints.append(repr(name))
                pairs += [f"{name!r} vs {close[0]!r}"] if close else []
        given = ", ".join(self.available) or "none"
        self.message = f"formula reads {', '.join(hints)}, not in {where}; given: {given}"
        if pairs:
            which = "one of the two is" if len(pairs) == 1 else "one of each pair is"
            self.message += f" ({', '.join(pairs)}: {which} misspelt)"
        super().__init__(self.message)

    def __str__(self) -> str:
        return self.message


class Formula:
    """Base class of STL formulas. Build them with :func:`evoplan_gym.stl.parse` or the nodes.

    ``f & g``, ``f | g`` and ``~f`` build conjunctions, disjunctions and negations.
    """

    __slots__ = ()
    _precedence: ClassVar[int] = _UNARY

    def children(self) -> tuple[Formula, ...]:
        """The direct sub-formulas, left to right."""
        raise NotImplementedError

    @cached_property
    def signals(self) -> frozenset[str]:
        """The set of signal names the formula reads."""
        return frozenset().union(*(child.signals for child in self.children()))

    @cached_property
    def complexity(self) -> int:
        """Node count, counting an n-ary ``&``/``|`` as its n-1 binary connectives.

        So ``a & b & c`` counts 5, whichever way it is bracketed: the miner's complexity penalty
        does not depend on how a formula happens to be associated.
        """
        kids = self.children()
        return max(1, len(kids) - 1) + sum(child.complexity for child in kids)

    @cached_property
    def depth(self) -> int:
        """Height of the tree (an atom has depth 1)."""
        return 1 + max((child.depth for child in self.children()), default=0)

    def require_signals(
        self, available: Iterable[str], *, where: str = "the given signals", fixed: bool = True
    ) -> None:
        """Raise :class:`MissingSignalError` unless every signal the formula reads is available.

        ``fixed=False`` says the available names may be misspelt too (a trace file's header), so
        that a near miss is not proposed as the formula's fix.
        """
        available = set(available)
        missing = self.signals - available
        if missing:
            raise MissingSignalError(
                missing, available, where=where, used=self.signals, fixed=fixed
            )

    def robustness(self, signals: Mapping[str, np.typing.ArrayLike], t: int = 0) -> np.ndarray:
        """Robustness at sample ``t`` for each trace of a batch.

        :param signals: each signal name mapped to an array of shape ``(..., T)``; all the same
            shape, any leading batch shape. Extra signals are ignored.
        :param t: the sample to evaluate at; negative values count from the trace end.
        :returns: an array of the batch shape (0-d for a single trace).
        """
        from evoplan_gym.stl.robustness import robustness

        return robustness(self, signals, t)

    def robustness_trace(self, signals: Mapping[str, np.typing.ArrayLike]) -> np.ndarray:
        """Robustness at every sample: an array of shape ``(..., T)``."""
        from evoplan_gym.stl.robustness import robustness_trace

        return robustness_trace(self, signals)

    def __and__(self, other: Formula) -> And:
        return And((self, other))

    def __or__(self, other: Formula) -> Or:
        return Or((self, other))

    def __invert__(self) -> Not:
        return Not(self)

    def __str__(self) -> str:
        return self._text()

    def _text(self) -> str:
        raise NotImplementedError

    def _operand(self, child: Formula, tighter_than: int) -> str:
        text = child._text()
        return f"({text})" if child._precedence < tighter_than else text


def _require_formulas(node: Formula, *children: object) -> None:
    for child in children:
        if not isinstance(child, Formula):
            raise TypeError(f"{type(node).__name__} takes formulas, got {child!r}")


@dataclass(frozen=True, repr=False)  # structural eq/hash; no slots, so cached_property works
class Atom(Formula):
    """``signal OP threshold``; robustness ``x - c`` for ``>=``/``>``, ``c - x`` for ``<=``/``<``.

    As in rtamt's quantitative semantics, strict and non-strict comparisons share one robustness.
    """

    signal: str
    op: Comparison
    threshold: float

    def __post_init__(self) -> None:
        if not isinstance(self.signal, str) or not _SIGNAL_NAME.fullmatch(self.signal):
            raise ValueError(
                f"Atom.signal must be an ASCII identifier ([A-Za-z_][A-Za-z0-9_]*), "
                f"got {self.signal!r}"
            )
        if self.signal in ("G", "F"):
            raise ValueError("Atom.signal cannot be 'G' or 'F': they are the temporal operators")
        if self.op not in COMPARISONS:
            raise ValueError(f"Atom.op must be one of {', '.join(COMPARISONS)}, got {self.op!r}")
        if isinstance(self.threshold, bool) or not isinstance(self.threshold, numbers.Real):
            raise TypeError(f"Atom.threshold must be a real number, got {self.threshold!r}")
        threshold = float(self.threshold)
        if not math.isfinite(threshold):
            raise ValueError(f"Atom.threshold must be finite, got {self.threshold!r}")
        object.__setattr__(self, "threshold", threshold)

    @property
    def sign(self) -> float:
        """+1 when larger signal values are safer (``>=``, ``>``), else -1."""
        return 1.0 if self.op in (">=", ">") else -1.0

    def children(self) -> tuple[Formula, ...]:
        return ()

    @cached_property
    def signals(self) -> frozenset[str]:
        return frozenset((self.signal,))

    def _text(self) -> str:
        return f"{self.signal} {self.op} {self.threshold!r}"

    def __repr__(self) -> str:
        return f"Atom({self.signal!r}, {self.op!r}, {self.threshold!r})"


@dataclass(frozen=True, repr=False)
class Not(Formula):
    """``!phi``: robustness ``-rho(phi)``."""

    child: Formula

    def __post_init__(self) -> None:
        _require_formulas(self, self.child)

    def children(self) -> tuple[Formula, ...]:
        return (self.child,)

    def _text(self) -> str:
        return f"!({self.child._text()})"

    def __repr__(self) -> str:
        return f"Not({self.child!r})"


class _Junction(Formula):
    """Shared shape of the n-ary ``&`` and ``|``: at least two children, nested ones flattened."""

    __slots__ = ()
    symbol: ClassVar[str]
    children_: tuple[Formula, ...]

    def __post_init__(self) -> None:
        _require_formulas(self, *self.children_)
        flat: list[Formula] = []
        for child in self.children_:
            flat.extend(child.children_ if type(child) is type(self) else (child,))
        if len(flat) < 2:
            raise ValueError(f"{type(self).__name__} needs at least two children, got {len(flat)}")
        object.__setattr__(self, "children_", tuple(flat))

    def children(self) -> tuple[Formula, ...]:
        return self.children_

    def _text(self) -> str:
        # Children of a flattened junction are never the same junction, so "tighter than or equal"
        # decides the brackets: '|' inside '&' needs them, '&' inside '|' does not.
        glue = f" {self.symbol} "
        return glue.join(self._operand(child, self._precedence + 1) for child in self.children_)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.children_!r})"


@dataclass(frozen=True, repr=False)
class And(_Junction):
    """``phi & psi & ...``: robustness is the minimum over the children."""

    children_: tuple[Formula, ...]
    symbol: ClassVar[str] = "&"
    _precedence: ClassVar[int] = _AND


@dataclass(frozen=True, repr=False)
class Or(_Junction):
    """``phi | psi | ...``: robustness is the maximum over the children."""

    children_: tuple[Formula, ...]
    symbol: ClassVar[str] = "|"
    _precedence: ClassVar[int] = _OR


@dataclass(frozen=True, repr=False)
class Implies(Formula):
    """``phi -> psi`` (right-associative): robustness ``max(-rho(phi), rho(psi))``."""

    antecedent: Formula
    consequent: Formula
    _precedence: ClassVar[int] = _IMPLIES

    def __post_init__(self) -> None:
        _require_formulas(self, self.antecedent, self.consequent)

    def children(self) -> tuple[Formula, ...]:
        return (self.antecedent, self.consequent)

    def _text(self) -> str:
        left = self._operand(self.antecedent, _IMPLIES + 1)
        return f"{left} -> {self._operand(self.consequent, _IMPLIES)}"

    def __repr__(self) -> str:
        return f"Implies({self.antecedent!r}, {self.consequent!r})"


class _Temporal(Formula):
    """Shared shape of ``G`` and ``F``: a child and an optional interval of sample offsets."""

    __slots__ = ()
    symbol: ClassVar[str]
    child: Formula
    interval: Interval | None

    def __post_init__(self) -> None:
        _require_formulas(self, self.child)
        if self.interval is not None:
            lo, hi = self.interval
            if not all(isinstance(v, int) and not isinstance(v, bool) for v in (lo, hi)):
                raise TypeError(f"{self.symbol} interval must be two ints, got {self.interval!r}")
            if not 0 <= lo <= hi:
                raise ValueError(
                    f"{self.symbol}[{lo},{hi}]: need 0 <= a <= b (sample offsets into the future)"
                )
            object.__setattr__(self, "interval", (lo, hi))

    def children(self) -> tuple[Formula, ...]:
        return (self.child,)

    def _text(self) -> str:
        bounds = "" if self.interval is None else f"[{self.interval[0]},{self.interval[1]}]"
        return f"{self.symbol}{bounds}({self.child._text()})"

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.child!r}, interval={self.interval!r})"


@dataclass(frozen=True, repr=False)
class Always(_Temporal):
    """``G phi`` / ``G[a,b] phi``: minimum of ``rho(phi)`` over the window (+inf when empty)."""

    child: Formula
    interval: Interval | None = None
    symbol: ClassVar[str] = "G"


@dataclass(frozen=True, repr=False)
class Eventually(_Temporal):
    """``F phi`` / ``F[a,b] phi``: maximum of ``rho(phi)`` over the window (-inf when empty)."""

    child: Formula
    interval: Interval | None = None
    symbol: ClassVar[str] = "F"


def conjuncts(formula: Formula) -> tuple[Formula, ...]:
    """The top-level clauses of a conjunction (the formula itself when it is not one).

    The binding clause of a violation is the conjunct with the least robustness.
    """
    return formula.children() if isinstance(formula, And) else (formula,)
