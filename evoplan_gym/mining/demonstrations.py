"""Demonstrations: named signals of variable-length episodes, in one padded batch.

Episodes are stored as ``(N, T_max)`` arrays padded by repeating each episode's last sample, with
the true lengths alongside. For every formula whose temporal windows start at offset 0 (``G``,
``F``, ``G[0,b]``, ``F[0,b]`` -- the miner's whole grammar), robustness at sample 0 of a padded
row equals robustness of the unpadded episode exactly: from its last sample on, a padded episode
is constant, so any such formula's value is constant there and equal to its value at the last
true sample, which every window reaching the padding already contains. Formulas with a window
``[a, b]``, ``a > 0``, are evaluated per length group instead, so :meth:`Demonstrations.robustness`
is exact for every formula.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from evoplan_gym.stl import Formula
from evoplan_gym.stl.syntax import Always, Eventually
from evoplan_gym.traces import Trace, load_trace_metadata, load_traces, save_traces

__all__ = ["Demonstrations", "DemonstrationsError", "as_demonstrations"]

_RESERVED_META = ("sample_period_s", "units", "content_hash")


class DemonstrationsError(ValueError):
    """Demonstrations with a missing, mis-sized or non-finite signal."""


@dataclass(frozen=True, eq=False)
class Demonstrations:
    """Episodes of named signals; build with :meth:`from_episodes`, :meth:`from_arrays` or
    :meth:`load`.

    :param signals: name -> ``(N, T_max)`` float array, each row edge-padded past its length.
    :param lengths: ``(N,)`` samples per episode (each ``>= 1``).
    :param episode_ids: one id per episode.
    :param sample_period_s: seconds per sample (the unit of window bounds), if known.
    :param units: signal -> unit, where known.
    :param metadata: free-form ``key -> value`` lines (policy, split, counts...).
    """

    signals: Mapping[str, np.ndarray]
    lengths: np.ndarray
    episode_ids: tuple[str, ...]
    sample_period_s: float | None = None
    units: Mapping[str, str] = field(default_factory=dict)
    metadata: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.signals:
            raise DemonstrationsError("demonstrations need at least one signal")
        lengths = np.asarray(self.lengths, dtype=np.int64)
        count = len(lengths)
        if count == 0:
            raise DemonstrationsError("demonstrations need at least one episode")
        if len(self.episode_ids) != count:
            raise DemonstrationsError(
                f"{len(self.episode_ids)} episode ids for {count} episodes; give one id each"
            )
        width = None
        for name, values in self.signals.items():
            if values.ndim != 2 or values.shape[0] != count:
                raise DemonstrationsError(
                    f"signal {name!r} has shape {values.shape}; expected ({count}, T)"
                )
            width = values.shape[1] if width is None else width
            if values.shape[1] != width:
                raise DemonstrationsError(
                    f"signal {name!r} has {values.shape[1]} samples per row, others {width}"
                )
        assert width is not None
        if (lengths < 1).any() or (lengths > width).any():
            row = int(np.flatnonzero((lengths < 1) | (lengths > width))[0])
            raise DemonstrationsError(
                f"episode {self.episode_ids[row]!r} has length {lengths[row]}, outside 1..{width}"
            )
        for name, values in self.signals.items():
            bad = ~np.isfinite(values) & self.valid
            if bad.any():
                row, sample = (int(v) for v in np.argwhere(bad)[0])
                raise DemonstrationsError(
                    f"signal {name!r} is {values[row, sample]} in episode "
                    f"{self.episode_ids[row]!r} at sample {sample}; every sample must be finite "
                    "(fill or drop it)"
                )
        object.__setattr__(self, "lengths", lengths)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_episodes(
        cls,
        episodes: Sequence[Mapping[str, np.typing.ArrayLike]],
        episode_ids: Sequence[str] | None = None,
        *,
        sample_period_s: float | None = None,
        units: Mapping[str, str] | None = None,
        metadata: Mapping[str, str] | None = None,
    ) -> Demonstrations:
        """Episodes given as signal name -> 1-D array of that episode's samples."""
        if not episodes:
            raise DemonstrationsError("demonstrations need at least one episode")
        ids = [str(i) for i in range(len(episodes))] if episode_ids is None else list(episode_ids)
        if len(ids) != len(episodes):
            raise DemonstrationsError(f"{len(ids)} episode ids for {len(episodes)} episodes")
        names = sorted(set().union(*(episode.keys() for episode in episodes)))
        lengths = np.empty(len(episodes), dtype=np.int64)
        rows: list[dict[str, np.ndarray]] = []
        for index, episode in enumerate(episodes):
            missing = [name for name in names if name not in episode]
            if missing:
                raise DemonstrationsError(
                    f"episode {ids[index]!r} lacks signal(s) {missing}; every episode needs "
                    f"every signal ({', '.join(names)})"
                )
            arrays = {name: np.asarray(episode[name], dtype=np.float64) for name in names}
            sizes = {name: a.shape for name, a in arrays.items()}
            if any(a.ndim != 1 for a in arrays.values()) or len(set(sizes.values())) != 1:
                listing = ", ".join(f"{n} {s}" for n, s in sizes.items())
                raise DemonstrationsError(
                    f"episode {ids[index]!r}: signals must be 1-D of one length; got {listing}"
                )
            lengths[index] = len(arrays[names[0]])
            if lengths[index] == 0:
                raise DemonstrationsError(f"episode {ids[index]!r} has no samples")
            rows.append(arrays)
        width = int(lengths.max())
        signals = {}
        for name in names:
            padded = np.empty((len(episodes), width))
            for index, arrays in enumerate(rows):
                values = arrays[name]
                padded[index, : len(values)] = values
                padded[index, len(values) :] = values[-1]
            signals[name] = padded
        return cls(
            signals, lengths, tuple(ids), sample_period_s, dict(units or {}), dict(metadata or {})
        )

    @classmethod
    def from_arrays(
        cls,
        signals: Mapping[str, np.typing.ArrayLike],
        lengths: np.typing.ArrayLike | None = None,
        **kwargs: object,
    ) -> Demonstrations:
        """Signal name -> ``(N, T)`` arrays (the shape ``Formula.robustness`` takes); ``lengths``
        marks the samples of row ``i`` past ``lengths[i]`` as padding (default: none)."""
        if not isinstance(signals, Mapping) or not signals:
            raise DemonstrationsError("signals must map names to (N, T) arrays")
        arrays = {name: np.asarray(v, dtype=np.float64) for name, v in signals.items()}
        shapes = {name: a.shape for name, a in arrays.items()}
        first = next(iter(shapes.values()))
        if len(first) != 2 or any(shape != first for shape in shapes.values()):
            listing = ", ".join(f"{name} {shape}" for name, shape in shapes.items())
            raise DemonstrationsError(f"signals must all have one shape (N, T); got {listing}")
        count, width = first
        cut = np.full(count, width) if lengths is None else np.asarray(lengths)
        if cut.shape != (count,):
            raise DemonstrationsError(f"lengths has shape {cut.shape}, expected ({count},)")
        ids = kwargs.pop("episode_ids", None) or [str(i) for i in range(count)]
        episodes = [{n: a[i, : int(cut[i])] for n, a in arrays.items()} for i in range(count)]
        return cls.from_episodes(episodes, [str(i) for i in ids], **kwargs)  # type: ignore

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Demonstrations:
        """Read an ``.npz`` or ``.csv`` trace file (see :mod:`evoplan_gym.traces`)."""
        traces = load_traces(path)
        meta = load_trace_metadata(path)
        period = meta.pop("sample_period_s", None)
        units_text = meta.pop("units", "")
        meta.pop("content_hash", None)
        units = dict(item.strip().split("=", 1) for item in units_text.split(",") if "=" in item)
        return cls.from_episodes(
            [t.signals for t in traces],
            [t.trace_id for t in traces],
            sample_period_s=None if period is None else float(period),
            units=units,
            metadata=meta,
        )

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write as ``.npz`` or ``.csv`` (atomically), with the metadata and content hash."""
        meta = {key: value for key, value in self.metadata.items() if key not in _RESERVED_META}
        if self.sample_period_s is not None:
            meta["sample_period_s"] = repr(float(self.sample_period_s))
        if self.units:
            meta["units"] = ", ".join(f"{k}={v}" for k, v in self.units.items())
        meta["content_hash"] = self.content_hash
        traces = [Trace(eid, self.episode(i)) for i, eid in enumerate(self.episode_ids)]
        return save_traces(path, traces, metadata=meta)

    # ------------------------------------------------------------------ views
    def __len__(self) -> int:
        return len(self.lengths)

    @property
    def names(self) -> tuple[str, ...]:
        """The signal names, sorted."""
        return tuple(sorted(self.signals))

    @property
    def width(self) -> int:
        """Samples per padded row (the longest episode)."""
        return next(iter(self.signals.values())).shape[1]

    @cached_property
    def valid(self) -> np.ndarray:
        """``(N, T_max)`` mask of the true (not padding) samples."""
        return np.arange(self.width)[None, :] < np.asarray(self.lengths)[:, None]

    def episode(self, index: int) -> dict[str, np.ndarray]:
        """Signal name -> the samples of episode ``index`` (no padding)."""
        n = int(self.lengths[index])
        return {name: values[index, :n].copy() for name, values in self.signals.items()}

    def subset(self, indices: np.typing.ArrayLike) -> Demonstrations:
        """The episodes at ``indices`` (trimmed to their own longest)."""
        rows = np.asarray(indices, dtype=np.int64)
        if rows.size == 0:
            raise DemonstrationsError("subset of no episodes")
        width = int(self.lengths[rows].max())
        return Demonstrations(
            {name: values[rows, :width] for name, values in self.signals.items()},
            self.lengths[rows],
            tuple(self.episode_ids[i] for i in rows),
            self.sample_period_s,
            self.units,
            self.metadata,
        )

    def with_signals(self, signals: Mapping[str, np.ndarray], **changes: object) -> Demonstrations:
        """The same episodes with other (edited) signal arrays; padding is redone."""
        padded = {}
        last = np.asarray(self.lengths) - 1
        for name, values in signals.items():
            values = np.array(values, dtype=np.float64)
            tail = values[np.arange(len(values)), last][:, None]
            padded[name] = np.where(self.valid, values, tail)
        fields = {
            "signals": padded,
            "lengths": self.lengths,
            "episode_ids": self.episode_ids,
            "sample_period_s": self.sample_period_s,
            "units": self.units,
            "metadata": self.metadata,
        }
        fields.update(changes)
        return Demonstrations(**fields)  # type: ignore[arg-type]

    @staticmethod
    def concatenate(parts: Sequence[Demonstrations]) -> Demonstrations:
        """Stack demonstrations with the same signals (metadata of the first)."""
        if not parts:
            raise DemonstrationsError("nothing to concatenate")
        names = parts[0].names
        for part in parts:
            if part.names != names:
                raise DemonstrationsError(
                    f"cannot concatenate signals {list(part.names)} with {list(names)}"
                )
        width = max(part.width for part in parts)
        signals = {}
        for name in names:
            rows = []
            for part in parts:
                values = part.signals[name]
                pad = np.repeat(values[:, -1:], width - part.width, axis=1)
                rows.append(np.concatenate([values, pad], axis=1))
            signals[name] = np.concatenate(rows)
        first = parts[0]
        return Demonstrations(
            signals,
            np.concatenate([part.lengths for part in parts]),
            tuple(eid for part in parts for eid in part.episode_ids),
            first.sample_period_s,
            first.units,
            first.metadata,
        )

    # ------------------------------------------------------------------ statistics
    def signal_range(self, name: str) -> tuple[float, float]:
        """Smallest and largest true sample of a signal."""
        values = self.signals[name][self.valid]
        return float(values.min()), float(values.max())

    @cached_property
    def content_hash(self) -> str:
        """SHA-256 of the ids, lengths and every true sample: what a mined formula records."""
        digest = hashlib.sha256()
        digest.update("\n".join(self.episode_ids).encode())
        digest.update(np.ascontiguousarray(self.lengths, dtype="<i8").tobytes())
        for name in self.names:
            digest.update(name.encode())
            digest.update(np.ascontiguousarray(self.signals[name][self.valid], "<f8").tobytes())
        return digest.hexdigest()

    # ------------------------------------------------------------------ robustness
    def robustness(self, formula: Formula) -> np.ndarray:
        """Robustness at sample 0 of every episode, ``(N,)``: exact, padding never counts."""
        formula.require_signals(self.signals.keys(), where="the demonstrations")
        if _starts_at_zero(formula):
            return formula.robustness(self.signals)
        out = np.empty(len(self))
        for length in np.unique(self.lengths):
            rows = np.flatnonzero(self.lengths == length)
            window = {n: self.signals[n][rows, :length] for n in formula.signals}
            out[rows] = formula.robustness(window)
        return out


def _starts_at_zero(formula: Formula) -> bool:
    windowed = isinstance(formula, Always | Eventually) and formula.interval is not None
    if windowed and formula.interval[0] != 0:  # type: ignore[attr-defined]
        return False
    return all(_starts_at_zero(child) for child in formula.children())


def as_demonstrations(
    data: Demonstrations | Mapping[str, np.typing.ArrayLike], *, what: str = "positives"
) -> Demonstrations:
    """Accept a :class:`Demonstrations` or a mapping of ``(N, T)`` arrays."""
    if isinstance(data, Demonstrations):
        return data
    if isinstance(data, Mapping):
        try:
            return Demonstrations.from_arrays(data)
        except DemonstrationsError as error:
            raise DemonstrationsError(f"{what}: {error}") from None
    raise TypeError(
        f"{what} must be Demonstrations or a mapping signal -> (N, T) array, "
        f"got {type(data).__name__}"
    )
