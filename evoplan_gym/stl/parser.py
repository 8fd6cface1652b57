"""Parser for the STL text grammar, with errors that point at the line and column.

Grammar (loosest binding first; ``->`` is right-associative, ``&``/``|`` left)::

    formula  := implies
    implies  := or ("->" implies)?
    or       := and ("|" and)*
    and      := unary ("&" unary)*
    unary    := "!" unary | ("G" | "F") interval? unary | "(" implies ")" | atom
    interval := "[" INT "," INT "]"
    atom     := SIGNAL ("<=" | "<" | ">=" | ">") NUMBER

``#`` starts a comment that runs to the end of the line, so formula files can carry headers.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import NoReturn, cast

from evoplan_gym.stl.syntax import (
    Always,
    And,
    Atom,
    Comparison,
    Eventually,
    Formula,
    Implies,
    Not,
    Or,
)

__all__ = ["MAX_NESTING", "STLSyntaxError", "parse"]

MAX_NESTING = 100
"""Deepest bracket/operator nesting accepted; deeper input is an error, not a RecursionError."""

_TOKEN = re.compile(
    r"""
    (?P<space>[ \t\r\n]+|\#[^\n]*)
  | (?P<number>[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<op>->|<=|>=|<|>|!|&|\||\(|\)|\[|\]|,)
    """,
    re.VERBOSE,
)


class STLSyntaxError(ValueError):
    """Malformed formula text: where it went wrong (1-based line, column) and what was expected."""

    def __init__(
        self,
        message: str,
        *,
        text: str,
        line: int,
        column: int,
        expected: tuple[str, ...],
        source: str | None = None,
    ) -> None:
        self.source = source
        self.line = line
        self.column = column
        self.expected = expected
        self.text = text
        self.reason = message
        # Lines are what the column counts in: split at "\n" only (splitlines() also splits at
        # "\r", "\x0c", "\u2028", ... which a comment may hold, and would show the wrong line).
        source_line = text.split("\n")[line - 1].rstrip("\r")
        pointer = " " * (column - 1) + "^"
        where = f"{source}: " if source else ""
        super().__init__(
            f"{where}line {line}, column {column}: {message}\n  {source_line}\n  {pointer}"
        )


@dataclass(frozen=True)
class _Token:
    kind: str  # "number", "name", "op" or "end"
    text: str
    offset: int


def _describe(token: _Token) -> str:
    return "end of input" if token.kind == "end" else repr(token.text)


class _Parser:
    def __init__(self, text: str, source: str | None) -> None:
        self.text = text
        self.source = source
        self.tokens = self._tokenize()
        self.index = 0
        self.nesting = 0

    def _tokenize(self) -> list[_Token]:
        tokens: list[_Token] = []
        offset = 0
        while offset < len(self.text):
            match = _TOKEN.match(self.text, offset)
            if match is None:
                self._fail_at(
                    offset,
                    f"unexpected character {self.text[offset]!r}",
                    ("a signal name", "a number", "an operator"),
                )
            kind = match.lastgroup or ""
            if kind != "space":
                tokens.append(_Token(kind, match.group(), offset))
            offset = match.end()
        tokens.append(_Token("end", "", len(self.text)))
        return tokens

    def _fail_at(self, offset: int, message: str, expected: tuple[str, ...]) -> NoReturn:
        line = self.text.count("\n", 0, offset) + 1
        column = offset - (self.text.rfind("\n", 0, offset) + 1) + 1
        raise STLSyntaxError(
            message,
            text=self.text,
            line=line,
            column=column,
            expected=expected,
            source=self.source,
        )

    def _fail(self, expected: tuple[str, ...], detail: str = "") -> NoReturn:
        token = self.tokens[self.index]
        wanted = " or ".join(expected)
        self._fail_at(
            token.offset, detail or f"expected {wanted}, found {_describe(token)}", expected
        )

    @property
    def _peek(self) -> _Token:
        return self.tokens[self.index]

    def _accept(self, text: str) -> bool:
        if self._peek.kind in ("op", "name") and self._peek.text == text:
            self.index += 1
            return True
        return False

    def _expect(self, text: str, context: str) -> None:
        if not self._accept(text):
            self._fail((repr(text),), f"expected {text!r} {context}, found {_describe(self._peek)}")

    def parse(self) -> Formula:
        if self._peek.kind == "end":
            self._fail(("a formula",), "empty formula: expected a formula such as G(speed <= 2.6)")
        formula = self._implies()
        if self._peek.kind != "end":
            self._fail(("'&'", "'|'", "'->'", "end of input"))
        return formula

    def _nested(self, rule):
        self._enter()
        try:
            return rule()
        finally:
            self.nesting -= 1

    def _enter(self) -> None:
        self.nesting += 1
        if self.nesting > MAX_NESTING:
            self._fail(("a shallower formula",), f"nesting deeper than {MAX_NESTING} levels")

    def _implies(self) -> Formula:
        left = self._or()
        if self._accept("->"):
            return Implies(left, self._nested(self._implies))
        return left

    def _or(self) -> Formula:
        parts = [self._and()]
        while self._accept("|"):
            parts.append(self._and())
        return parts[0] if len(parts) == 1 else Or(tuple(parts))

    def _and(self) -> Formula:
        parts = [self._unary()]
        while self._accept("&"):
            parts.append(self._unary())
        return parts[0] if len(parts) == 1 else And(tuple(parts))

    def _unary(self) -> Formula:
        self._enter()  # inline rather than _nested(): fewer Python frames per level
        try:
            return self._unary_body()
        finally:
            self.nesting -= 1

    def _unary_body(self) -> Formula:
        token = self._peek
        if self._accept("!"):
            return Not(self._operand())
        if token.kind == "name" and token.text in ("G", "F"):
            self.index += 1
            interval = self._interval() if self._peek.text == "[" else None
            node = Always if token.text == "G" else Eventually
            return node(self._operand(), interval)
        if self._accept("("):
            inner = self._implies()
            self._expect(")", f"to close the '(' at column {self._column(token)}")
            return inner
        if token.kind == "name":
            return self._atom()
        self._fail(("a signal name", "'!'", "'G'", "'F'", "'('"))

    def _operand(self) -> Formula:
        """The operand of ``!``, ``G`` or ``F``.

        The printer brackets every such operand (``!(...)``, ``G(...)``), so that bracket costs no
        nesting level of its own: else ``!!...!x <= 1`` could parse while its canonical text,
        twice as deeply nested, would not.
        """
        opening = self._peek
        if not self._accept("("):
            return self._unary()
        inner = self._implies()
        self._expect(")", f"to close the '(' at column {self._column(opening)}")
        return inner

    def _column(self, token: _Token) -> int:
        return token.offset - (self.text.rfind("\n", 0, token.offset) + 1) + 1

    def _interval(self) -> tuple[int, int]:
        opening = self._peek
        self._expect("[", "to open the interval")
        lo = self._integer("as the interval's lower bound")
        self._expect(",", "between the interval bounds")
        hi = self._integer("as the interval's upper bound")
        self._expect("]", "to close the interval")
        if lo > hi:
            self._fail_at(
                opening.offset,
                f"interval [{lo},{hi}] is empty: the lower bound must not exceed the upper",
                ("a <= b",),
            )
        return lo, hi

    def _integer(self, role: str) -> int:
        token = self._peek
        if token.kind != "number" or not token.text.isdigit():
            self._fail(
                ("a non-negative integer",),
                f"expected a non-negative integer (sample offset) {role}, found {_describe(token)}",
            )
        # int() refuses over 4300 digits; no trace is anywhere near 10**18 samples long.
        if len(token.text.lstrip("0")) > 18:
            self._fail(("a smaller integer",), f"interval bound {token.text[:20]}... is too large")
        self.index += 1
        return int(token.text)

    def _atom(self) -> Formula:
        name = self._peek
        self.index += 1
        op = self._peek
        if op.kind != "op" or op.text not in ("<=", "<", ">=", ">"):
            self._fail(
                ("'<='", "'<'", "'>='", "'>'"),
                f"expected a comparison (<=, <, >=, >) after signal {name.text!r}, "
                f"found {_describe(op)}",
            )
        self.index += 1
        number = self._peek
        if number.kind != "number":
            self._fail(
                ("a number",),
                f"expected a number after '{name.text} {op.text}', found {_describe(number)}",
            )
        value = float(number.text)
        if not math.isfinite(value):
            self._fail(("a finite number",), f"threshold {number.text} is not a finite float")
        self.index += 1
        return Atom(name.text, cast(Comparison, op.text), value)


def parse(text: str, *, source: str | None = None) -> Formula:
    """Parse STL text into a :class:`~evoplan_gym.stl.syntax.Formula`.

    >>> str(parse("G(speed <= 2.6) & G(crowd_count >= 3 | min_clearance >= 0.6)"))
    'G(speed <= 2.6) & G(crowd_count >= 3.0 | min_clearance >= 0.6)'

    :param source: where the text came from (a file name), quoted in error messages.
    :raises STLSyntaxError: with ``.line``, ``.column`` and ``.expected`` on malformed text.
    """
    if not isinstance(text, str):
        raise TypeError(f"parse() takes formula text (str), got {type(text).__name__}")
    return _Parser(text, source).parse()
