"""Signal traces on disk: ``.npz`` and ``.csv`` files of named signals.

* ``.npz``: one array per signal, shape ``(T,)`` for one trace or ``(N, T)`` for N traces; an
  optional ``trace_id`` array of N names.
* ``.csv``: a header row of signal names, one row per sample; an optional ``trace_id`` column
  splits the rows into traces (consecutive rows with the same id), and an optional ``time`` column
  is ignored (samples are taken in row order). Lines starting with ``#`` are comments.

Both load to a list of :class:`Trace`; each trace's signals are arrays of shape ``(T,)``.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["ID_COLUMN", "TIME_COLUMN", "Trace", "TraceFileError", "load_traces"]

ID_COLUMN = "trace_id"
TIME_COLUMN = "time"


class TraceFileError(ValueError):
    """A trace file that cannot be read as named signals."""


@dataclass(frozen=True)
class Trace:
    """One trace: its id and each signal's samples, shape ``(T,)``."""

    trace_id: str
    signals: dict[str, np.ndarray]

    @property
    def length(self) -> int:
        return len(next(iter(self.signals.values())))


def load_traces(path: str | os.PathLike[str]) -> list[Trace]:
    """Read every trace in an ``.npz`` or ``.csv`` file (see the module docs for the layout)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"trace file {str(path)!r} does not exist")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        return _load_npz(path)
    if suffix == ".csv":
        return _load_csv(path)
    raise TraceFileError(f"{path}: unknown trace format {suffix!r}; use .npz or .csv")


def _load_npz(path: Path) -> list[Trace]:
    with np.load(path, allow_pickle=False) as data:
        arrays = {name: data[name] for name in data.files}
    ids = arrays.pop(ID_COLUMN, None)
    if not arrays:
        raise TraceFileError(f"{path}: holds no signal arrays")
    shapes = {name: values.shape for name, values in arrays.items()}
    first = next(iter(shapes.values()))
    if any(shape != first for shape in shapes.values()) or len(first) not in (1, 2):
        listing = ", ".join(f"{name} {shape}" for name, shape in shapes.items())
        raise TraceFileError(f"{path}: signals must all be (T,) or all (N, T) alike; got {listing}")
    signals = {name: np.atleast_2d(values.astype(np.float64)) for name, values in arrays.items()}
    for name, values in signals.items():
        if np.isnan(values).any():
            row = int(np.argwhere(np.isnan(values))[0, 0])
            raise TraceFileError(f"{path}: signal {name!r} is NaN in trace {row}; fill or drop it")
    count = next(iter(signals.values())).shape[0]
    if ids is None:
        names = [str(i) for i in range(count)]
    elif ids.shape != (count,):
        raise TraceFileError(f"{path}: '{ID_COLUMN}' has shape {ids.shape}, expected ({count},)")
    else:
        names = [str(name) for name in ids]
    return [
        Trace(name, {signal: values[row] for signal, values in signals.items()})
        for row, name in enumerate(names)
    ]


def _load_csv(path: Path) -> list[Trace]:
    with path.open(newline="", encoding="utf-8") as handle:
        # Comment lines are blanked rather than dropped, so reported line numbers stay true.
        rows = enumerate(csv.reader("\n" if line.startswith("#") else line for line in handle), 1)
        header = next((row for _, row in rows if row), None)
        if header is None:
            raise TraceFileError(f"{path}: empty file; expected a header row of signal names")
        header = [name.strip() for name in header]
        signal_columns = [
            i for i, name in enumerate(header) if name not in (ID_COLUMN, TIME_COLUMN)
        ]
        if not signal_columns:
            raise TraceFileError(f"{path}: the header names no signal columns")
        id_column = header.index(ID_COLUMN) if ID_COLUMN in header else None
        groups: list[tuple[str, list[list[float]]]] = []
        for line, row in rows:
            if not row:
                continue
            if len(row) != len(header):
                raise TraceFileError(
                    f"{path}:{line}: {len(row)} fields, but the header has {len(header)}"
                )
            trace_id = row[id_column].strip() if id_column is not None else "0"
            if not groups or groups[-1][0] != trace_id:
                groups.append((trace_id, []))
            groups[-1][1].append([_number(path, line, header[i], row[i]) for i in signal_columns])
    if not groups:
        raise TraceFileError(f"{path}: no samples below the header")
    names = [header[i] for i in signal_columns]
    traces = []
    for trace_id, group in groups:
        samples = np.array(group, dtype=np.float64)
        traces.append(Trace(trace_id, {name: samples[:, i] for i, name in enumerate(names)}))
    return traces


def _number(path: Path, line: int, column: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise TraceFileError(
            f"{path}:{line}: column {column!r}: {text!r} is not a number"
        ) from None
    if math.isnan(value):
        raise TraceFileError(f"{path}:{line}: column {column!r} is NaN; fill or drop the sample")
    return value
