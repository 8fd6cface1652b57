"""``.stl`` formula files: the formula text under ``# key: value`` header lines.

A mined formula travels with what a reader needs to trust and use it: the sample period its
temporal bounds count in, each signal's unit, where it was mined from, and a content hash::

    # evoplan-formula: 1
    # name: paper_scand
    # source: SCAND teleoperation
    # sample_period_s: 0.25
    # units: speed=m/s, min_clearance=m
    # sha256: 3f1c...
    G(speed <= 2.603) &
    G(min_clearance >= 0.483)

The hash is of the formula's canonical text (``str(formula)``), so re-wrapping lines keeps it
valid while changing a threshold by hand is caught on load. Header lines are ``#`` comments to the
STL parser, so the body keeps its line numbers in syntax errors.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.data import is_name, shipped_path
from evoplan_gym.stl import Formula, Implies, Or, conjuncts, parse

__all__ = [
    "FORMAT_VERSION",
    "FormulaFile",
    "FormulaFileError",
    "as_formula",
    "formula_hash",
    "load_formula",
    "read_formula_file",
    "save_formula",
]

FORMAT_VERSION = 1
_HEADER = re.compile(r"#\s*([A-Za-z_][\w-]*)\s*:\s*(.*?)\s*$")
_KNOWN_KEYS = ("evoplan-formula", "name", "source", "sample_period_s", "units", "sha256")


class FormulaFileError(ValueError):
    """A formula file whose header is malformed or whose hash does not match its formula."""


@dataclass(frozen=True)
class FormulaFile:
    """A formula with the metadata of its file.

    :param formula: the formula.
    :param name: a short identifier, e.g. ``paper_scand``.
    :param source: where it was mined from (data set, run, paper section).
    :param sample_period_s: seconds per sample, the unit of ``G[a,b]``/``F[a,b]`` bounds.
    :param units: signal name -> unit (``"m/s"``; ``"1"`` for dimensionless).
    :param extra: any other header keys, kept verbatim.
    """

    formula: Formula
    name: str | None = None
    source: str | None = None
    sample_period_s: float | None = None
    units: Mapping[str, str] = field(default_factory=dict)
    extra: Mapping[str, str] = field(default_factory=dict)

    @property
    def sha256(self) -> str:
        """Content hash of the formula's canonical text."""
        return formula_hash(self.formula)


def formula_hash(formula: Formula) -> str:
    """SHA-256 of ``str(formula)``: equal formulas hash equal, whatever their layout."""
    return hashlib.sha256(str(formula).encode("utf-8")).hexdigest()


def read_formula_file(path: str | os.PathLike[str]) -> FormulaFile:
    """Read an ``.stl`` file: its formula and header metadata, checking the hash if present."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileNotFoundError(f"formula file {str(path)!r} does not exist") from None
    header: dict[str, tuple[int, str]] = {}
    # Split at "\n" only, as the parser counts lines (splitlines() also splits at "\x85", ...).
    for number, line in enumerate(text.split("\n"), start=1):
        match = _HEADER.match(line.strip())
        if match:
            header.setdefault(match.group(1), (number, match.group(2)))

    def fail(key: str, problem: str) -> FormulaFileError:
        return FormulaFileError(f"{path}:{header[key][0]}: header '{key}': {problem}")

    if "evoplan-formula" in header and header["evoplan-formula"][1] != str(FORMAT_VERSION):
        raise fail(
            "evoplan-formula",
            f"format version {header['evoplan-formula'][1]!r} is not supported (this is "
            f"version {FORMAT_VERSION}); upgrade evoplan-gym or re-save the file",
        )
    # Parsed after the version check: a newer format's body may not be this version's syntax.
    formula = parse(text, source=str(path))
    period = None
    if "sample_period_s" in header:
        try:
            period = float(header["sample_period_s"][1])
        except ValueError:
            period = None
        if period is None or not (math.isfinite(period) and period > 0):
            raise fail("sample_period_s", "expected a positive number of seconds, e.g. 0.25")
    units: dict[str, str] = {}
    if header.get("units", (0, ""))[1]:
        for item in header["units"][1].split(","):
            signal, equals, unit = item.partition("=")
            if not equals or not signal.strip() or not unit.strip():
                raise fail("units", f"expected 'signal=unit, ...', found {item.strip()!r}")
            units[signal.strip()] = unit.strip()
    loaded = FormulaFile(
        formula=formula,
        name=header["name"][1] if "name" in header else None,
        source=header["source"][1] if "source" in header else None,
        sample_period_s=period,
        units=units,
        extra={key: value for key, (_, value) in header.items() if key not in _KNOWN_KEYS},
    )
    if "sha256" in header and header["sha256"][1] != loaded.sha256:
        raise fail(
            "sha256",
            "does not match the formula (it was edited after it was saved): check the edit, "
            "then re-save with save_formula() or delete the sha256 line",
        )
    return loaded


def load_formula(path: str | os.PathLike[str]) -> Formula:
    """The formula of an ``.stl`` file (see :func:`read_formula_file` for its metadata)."""
    return read_formula_file(path).formula


def save_formula(
    path: str | os.PathLike[str],
    formula: Formula | FormulaFile,
    *,
    name: str | None = None,
    source: str | None = None,
    sample_period_s: float | None = None,
    units: Mapping[str, str] | None = None,
    extra: Mapping[str, str] | None = None,
) -> Path:
    """Write an ``.stl`` file atomically, one top-level clause per line, with a hash header.

    Keyword arguments override the metadata of a :class:`FormulaFile` passed as ``formula``.
    """
    base = formula if isinstance(formula, FormulaFile) else FormulaFile(formula)
    record = FormulaFile(
        formula=base.formula,
        name=base.name if name is None else name,
        source=base.source if source is None else source,
        sample_period_s=base.sample_period_s if sample_period_s is None else sample_period_s,
        units=base.units if units is None else units,
        extra=base.extra if extra is None else extra,
    )
    # Refuse what read_formula_file would reject or read back differently.
    if clash := sorted(set(record.extra) & set(_KNOWN_KEYS)):
        raise ValueError(f"extra keys {clash} are headers of their own: pass them as arguments")
    period = None if record.sample_period_s is None else float(record.sample_period_s)
    if period is not None and not (math.isfinite(period) and period > 0):
        raise ValueError(f"sample_period_s must be a positive number of seconds, got {period!r}")
    for signal, unit in record.units.items():
        bad = not signal or not unit or any(c in signal + unit for c in ",=")
        if bad or signal != signal.strip() or unit != unit.strip():
            raise ValueError(f"units: {signal!r}={unit!r} needs a name and a unit without ',' '='")
    header = {"evoplan-formula": str(FORMAT_VERSION)}
    if record.name is not None:
        header["name"] = record.name
    if record.source is not None:
        header["source"] = record.source
    if period is not None:
        header["sample_period_s"] = repr(period)
    if record.units:
        header["units"] = ", ".join(f"{signal}={unit}" for signal, unit in record.units.items())
    header.update(record.extra)
    header["sha256"] = record.sha256
    for key, value in header.items():
        if "\n" in value or "\r" in value or value != value.strip():
            raise ValueError(f"header {key!r}: values are one line of text, unpadded: {value!r}")
        if not re.fullmatch(r"[A-Za-z_][\w-]*", key):
            raise ValueError(f"header {key!r}: keys are identifiers")
    lines = [f"# {key}: {value}" for key, value in header.items()]
    lines.append(" &\n".join(_clause_text(clause) for clause in conjuncts(record.formula)))
    return atomic_write(path, "\n".join(lines) + "\n")


def _clause_text(clause: Formula) -> str:
    # Only '|' and '->' bind looser than '&': they need brackets to stay one conjunct.
    return f"({clause})" if isinstance(clause, Or | Implies) else str(clause)


def as_formula(spec: Formula | str | os.PathLike[str]) -> Formula:
    """Accept a formula, its text, the path of a formula file, or a shipped formula's name
    (``"paper_scand"``: what users pass around).

    A string is a path when it names an existing file or ends in ``.stl`` (so a mistyped file
    name is reported as missing, not as a syntax error); a bare name (letters, digits, ``_``,
    ``-``; never valid formula text) is a shipped formula; otherwise it is formula text.
    """
    if isinstance(spec, Formula):
        return spec
    if isinstance(spec, str):
        spec_path = spec.strip()
        if spec_path.endswith(".stl") or os.path.isfile(spec_path):
            return load_formula(spec_path)
        if is_name(spec_path):
            return load_formula(shipped_path("formulas", spec_path))
        return parse(spec)
    if isinstance(spec, os.PathLike):
        return load_formula(spec)
    raise TypeError(
        "expected a Formula, formula text, an .stl path or a shipped formula's name, got "
        f"{type(spec).__name__}"
    )
