"""Signal traces on disk: ``.npz`` and ``.csv`` files of named signals.

* ``.npz``: one array per signal, shape ``(T,)`` for one trace or ``(N, T)`` for N traces; an
  optional ``trace_id`` array of N names, an optional ``trace_length`` array of N sample counts
  (traces of different lengths: row ``i`` holds ``trace_length[i]`` samples, the rest is padding
  and is dropped on load) and an optional 0-d ``metadata`` string of ``key: value`` lines.
* ``.csv``: a header row of signal names, one row per sample; an optional ``trace_id`` column
  splits the rows into traces (consecutive rows with the same id), and an optional ``time`` column
  is ignored (samples are taken in row order). Lines starting with ``#`` are comments; those
  before the header of the form ``# key: value`` are the file's metadata.

Both load to a list of :class:`Trace` (:func:`load_traces`); each trace's signals are arrays of
shape ``(T,)``, and traces may differ in length. :func:`save_traces` writes either format and
:func:`load_trace_metadata` reads the metadata back.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evoplan_gym.atomic_io import atomic_open, atomic_write

__all__ = [
    "ID_COLUMN",
    "LENGTH_COLUMN",
    "METADATA_KEY",
    "TIME_COLUMN",
    "Trace",
    "TraceFileError",
    "load_trace_metadata",
    "load_traces",
    "save_traces",
]

ID_COLUMN = "trace_id"
TIME_COLUMN = "time"
LENGTH_COLUMN = "trace_length"
METADATA_KEY = "metadata"
_META_LINE = re.compile(r"#\s*([A-Za-z_][\w-]*)\s*:\s*(.*?)\s*$")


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
    lengths = arrays.pop(LENGTH_COLUMN, None)
    arrays.pop(METADATA_KEY, None)
    if not arrays:
        raise TraceFileError(f"{path}: holds no signal arrays")
    shapes = {name: values.shape for name, values in arrays.items()}
    first = next(iter(shapes.values()))
    if any(shape != first for shape in shapes.values()) or len(first) not in (1, 2):
        listing = ", ".join(f"{name} {shape}" for name, shape in shapes.items())
        raise TraceFileError(f"{path}: signals must all be (T,) or all (N, T) alike; got {listing}")
    signals = {name: np.atleast_2d(values.astype(np.float64)) for name, values in arrays.items()}
    count, width = next(iter(signals.values())).shape
    if lengths is None:
        cut = np.full(count, width)
    elif lengths.shape != (count,) or not np.issubdtype(lengths.dtype, np.integer):
        raise TraceFileError(
            f"{path}: '{LENGTH_COLUMN}' must be {count} integers, got {lengths.dtype} "
            f"{lengths.shape}"
        )
    elif ((lengths < 1) | (lengths > width)).any():
        row = int(np.flatnonzero((lengths < 1) | (lengths > width))[0])
        raise TraceFileError(
            f"{path}: '{LENGTH_COLUMN}'[{row}] = {int(lengths[row])} is outside 1..{width}"
        )
    else:
        cut = lengths.astype(np.int64)
    if ids is None:
        names = [str(i) for i in range(count)]
    elif ids.shape != (count,):
        raise TraceFileError(f"{path}: '{ID_COLUMN}' has shape {ids.shape}, expected ({count},)")
    else:
        names = [str(name) for name in ids]
    valid = np.arange(width) < cut[:, None]
    for name, values in signals.items():
        if np.isnan(values[valid]).any():
            row = int(np.argwhere(np.isnan(values) & valid)[0, 0])
            raise TraceFileError(f"{path}: signal {name!r} is NaN in trace {row}; fill or drop it")
    return [
        Trace(name, {signal: values[row, : cut[row]] for signal, values in signals.items()})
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


def load_trace_metadata(path: str | os.PathLike[str]) -> dict[str, str]:
    """The ``key: value`` metadata of a trace file (empty when it has none)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"trace file {str(path)!r} does not exist")
    if path.suffix.lower() == ".npz":
        with np.load(path, allow_pickle=False) as data:
            text = str(data[METADATA_KEY]) if METADATA_KEY in data.files else ""
        lines = [f"# {line}" for line in text.split("\n") if line]
    else:
        lines = []
        with path.open(encoding="utf-8") as handle:
            for line in handle:
                if not line.startswith("#"):
                    break
                lines.append(line)
    return {m.group(1): m.group(2) for m in map(_META_LINE.match, lines) if m}


def save_traces(
    path: str | os.PathLike[str],
    traces: Sequence[Trace],
    *,
    metadata: Mapping[str, str] | None = None,
) -> Path:
    """Write traces (of any lengths, the same signals) as ``.npz`` or ``.csv``, atomically.

    ``.npz`` rows are padded to the longest trace by repeating each trace's last sample and cut
    back on load by ``trace_length``; :func:`load_traces` returns exactly what was saved.
    """
    path = Path(path)
    if not traces:
        raise ValueError("save_traces: no traces to write")
    names = list(traces[0].signals)
    for trace in traces:
        if sorted(trace.signals) != sorted(names):
            raise ValueError(
                f"save_traces: trace {trace.trace_id!r} has signals {sorted(trace.signals)}, "
                f"the first has {sorted(names)}; every trace needs the same signals"
            )
    meta = dict(metadata or {})
    for key, value in meta.items():
        if not re.fullmatch(r"[A-Za-z_][\w-]*", key) or "\n" in value or value != value.strip():
            raise ValueError(f"metadata {key!r}: keys are identifiers, values one unpadded line")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        lengths = np.array([trace.length for trace in traces], dtype=np.int64)
        width = int(lengths.max())
        arrays: dict[str, np.ndarray] = {}
        for name in names:
            rows = np.empty((len(traces), width))
            for row, trace in enumerate(traces):
                values = np.asarray(trace.signals[name], dtype=np.float64)
                rows[row, : len(values)] = values
                rows[row, len(values) :] = values[-1]
            arrays[name] = rows
        arrays[ID_COLUMN] = np.array([trace.trace_id for trace in traces])
        arrays[LENGTH_COLUMN] = lengths
        arrays[METADATA_KEY] = np.array("\n".join(f"{k}: {v}" for k, v in meta.items()))
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)  # type: ignore[arg-type]
        return atomic_write(path, buffer.getvalue())
    if suffix == ".csv":
        with atomic_open(path, "w", newline="") as handle:
            for key, value in meta.items():
                handle.write(f"# {key}: {value}\n")
            writer = csv.writer(handle)
            writer.writerow([ID_COLUMN, *names])
            for trace in traces:
                columns = [np.asarray(trace.signals[name], dtype=np.float64) for name in names]
                for sample in range(trace.length):
                    writer.writerow([trace.trace_id, *(repr(float(c[sample])) for c in columns)])
        return path
    raise TraceFileError(f"{path}: unknown trace format {suffix!r}; use .npz or .csv")
