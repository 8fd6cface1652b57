"""Per-episode evaluation records: one JSON line per episode, appended durably, read back safely.

A run file (``results/runs/<name>.jsonl``) holds one condition: every line is a record of
schema :data:`SCHEMA` with the episode's ID and seed, the condition (env, policy, shield) with
its hash, the provenance (package, env and gymnasium versions, formula and policy hashes), the
episode metrics and the shield counters. Lines are appended with one ``write`` each and
fsync'd, so an interrupted run loses at most the line being written; :func:`read_records` drops
such a torn last line, and :meth:`RecordWriter.open` cuts it off before appending, so rerunning
the command resumes with no episode lost or doubled.

Example::

    with RecordWriter.open("results/runs/expert_off.jsonl") as writer:
        done = writer.episode_ids  # already recorded: skip them
        writer.append({"schema": SCHEMA, "episode_id": "val_unseen-00007", ...})
    records = read_records("results/runs/expert_off.jsonl")
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

__all__ = [
    "SCHEMA",
    "RecordFileError",
    "RecordWriter",
    "canonical_sha256",
    "check_condition",
    "condition_identity",
    "episode_record",
    "file_sha256",
    "plain",
    "read_records",
]

#: Name and version of the record layout; bump the version when a field changes meaning.
SCHEMA = "evoplan-eval-record/1"


class RecordFileError(ValueError):
    """A run file that cannot be read or resumed: a corrupt line, a duplicate, another schema."""


def plain(value: Any) -> Any:
    """``value`` as strict-JSON data: numpy scalars and arrays become Python ones, and
    non-finite floats ``None`` (CrowdNav's ``min_clearance`` is ``inf`` with no humans)."""
    if isinstance(value, Mapping):
        return {str(key): plain(item) for key, item in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [plain(item) for item in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise TypeError(f"cannot write {type(value).__name__} {value!r} into a JSON record")


def canonical_sha256(data: Any) -> str:
    """SHA-256 of ``data``'s canonical JSON (sorted keys, no spaces): equal settings, equal hash."""
    text = json.dumps(plain(data), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def file_sha256(path: str | os.PathLike[str]) -> str:
    """SHA-256 of a file's bytes (a checkpoint, a config file)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def episode_record(
    *,
    episode_id: str,
    seed: int,
    stratum: str,
    condition: Mapping[str, Any],
    condition_sha256: str,
    provenance: Mapping[str, Any],
    result: Mapping[str, Any],
) -> dict[str, Any]:
    """One record of schema :data:`SCHEMA`: the episode, its condition and provenance, and
    ``result``, what the episode decided (``metrics``, ``shield``, timings), in that order."""
    return {
        "schema": SCHEMA,
        "episode_id": episode_id,
        "seed": seed,
        "stratum": stratum,
        "condition_sha256": condition_sha256,
        "condition": condition,
        "provenance": provenance,
        **result,
    }


# Where a condition's shield file and formula came from (a repository path, an install path, a
# shipped name) is provenance; what they are is their hashes, which the identity keeps.
_SOURCE_LABELS = ("config", "formula_source")


def condition_identity(condition: Mapping[str, Any]) -> str:
    """The hash that decides whether two records ran the same condition: the condition's
    canonical hash without the shield's source labels, so a run file resumes from another
    checkout or install, and files written before shipped shields were recorded by name
    (``configs/shield/crowdnav.yaml`` vs ``crowdnav``, same bytes) still resume."""
    shield = condition.get("shield")
    if isinstance(shield, Mapping):
        shield = {k: v for k, v in shield.items() if k not in _SOURCE_LABELS}
        condition = {**condition, "shield": shield}
    return canonical_sha256(condition)


def check_condition(
    path: Path, records: Sequence[Mapping[str, Any]], current: Mapping[str, Any]
) -> None:
    """Refuse to resume ``path`` when its ``records`` hold another condition than ``current``
    (by :func:`condition_identity`), naming the fields that differ."""
    identity = condition_identity(current)
    for record in records:
        theirs = record.get("condition", {})
        if condition_identity(theirs) != identity:
            keys = sorted(k for k in current if theirs.get(k) != current[k]) or ["(schema)"]
            raise RecordFileError(
                f"{path} holds episodes of another condition (differs in {', '.join(keys)}; "
                f"episode {record['episode_id']!r}): write to another --out, or delete the file "
                "to start over"
            )


def _parse(path: Path) -> tuple[list[dict[str, Any]], int]:
    """The complete records of ``path`` and the byte length they span (a torn tail excluded)."""
    data = path.read_bytes()
    records: list[dict[str, Any]] = []
    seen: set[str] = set()
    good = 0
    lines = data.split(b"\n")
    for number, line in enumerate(lines[:-1], start=1):  # the last piece has no newline
        if line.strip():
            try:
                record = json.loads(line)
            except ValueError as error:
                raise RecordFileError(
                    f"{path}:{number}: not a JSON record ({error}); the file was edited or two "
                    "runs wrote to it at once: move the line out, or write to another --out"
                ) from None
            if not isinstance(record, dict) or record.get("schema") != SCHEMA:
                found = record.get("schema") if isinstance(record, dict) else type(record).__name__
                raise RecordFileError(
                    f"{path}:{number}: expected a record of schema {SCHEMA!r}, found {found!r}; "
                    "write this run to another --out"
                )
            episode = record.get("episode_id")
            if not isinstance(episode, str):
                raise RecordFileError(f"{path}:{number}: the record has no string 'episode_id'")
            if episode in seen:
                raise RecordFileError(
                    f"{path}:{number}: episode {episode!r} is recorded twice; two runs wrote to "
                    "this file at once: rerun into a fresh --out"
                )
            seen.add(episode)
            records.append(record)
        good += len(line) + 1
    return records, good


def read_records(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Every complete record of a run file, in file order; a torn last line is ignored.

    :raises FileNotFoundError: no such file.
    :raises RecordFileError: a corrupt line before the last, another schema, a duplicate ID.
    """
    return _parse(Path(path))[0]


class RecordWriter:
    """Appends records to a run file, one fsync'd line each; use :meth:`open`."""

    def __init__(self, path: Path, fd: int, records: list[dict[str, Any]]) -> None:
        self.path = path
        self._fd = fd
        self.records = records
        self.episode_ids = {record["episode_id"] for record in records}

    @classmethod
    def open(cls, path: str | os.PathLike[str]) -> RecordWriter:
        """Open ``path`` for appending (folders created), reading what it holds and cutting a
        torn last line off, so the next record starts on a line of its own."""
        target = Path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        records: list[dict[str, Any]] = []
        if target.exists():
            records, good = _parse(target)
            if good < target.stat().st_size:
                os.truncate(target, good)
        fd = os.open(target, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        return cls(target, fd, records)

    def append(self, record: Mapping[str, Any]) -> None:
        """Write one record as one line and fsync it; refuses an episode already recorded."""
        episode = record["episode_id"]
        if episode in self.episode_ids:
            raise RecordFileError(f"{self.path}: episode {episode!r} is already recorded")
        line = json.dumps(plain(record), separators=(",", ":"), allow_nan=False) + "\n"
        data = line.encode("utf-8")
        while data:  # os.write may write less than asked; a crash here leaves a torn tail
            data = data[os.write(self._fd, data) :]
        os.fsync(self._fd)
        self.episode_ids.add(episode)
        self.records.append(dict(record))

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> RecordWriter:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        self.close()
