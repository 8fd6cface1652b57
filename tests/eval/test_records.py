"""Run files: fsync'd appends, torn-tail recovery, and clear errors on corrupt or mixed files."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from evoplan_gym.eval.records import (
    SCHEMA,
    RecordFileError,
    RecordWriter,
    canonical_sha256,
    check_condition,
    condition_identity,
    read_records,
)


def _record(episode: str, **extra: object) -> dict:
    return {"schema": SCHEMA, "episode_id": episode, **extra}


def test_append_and_read_back_with_strict_json(tmp_path: Path) -> None:
    path = tmp_path / "deep" / "run.jsonl"  # parent folders are created
    with RecordWriter.open(path) as writer:
        writer.append(_record("a", value=np.float32(0.5), inf=math.inf, n=np.int64(3)))
        writer.append(_record("b", flags=np.array([True, False])))
        with pytest.raises(RecordFileError, match="already recorded"):
            writer.append(_record("a"))
    text = path.read_text()
    assert "Infinity" not in text and text.count("\n") == 2
    records = read_records(path)
    assert records[0] == _record("a", value=0.5, inf=None, n=3)
    assert records[1]["flags"] == [True, False]


def test_torn_last_line_is_dropped_and_cut_before_appending(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    with RecordWriter.open(path) as writer:
        writer.append(_record("a"))
        writer.append(_record("b"))
    whole = path.read_bytes()
    path.write_bytes(whole[:-7])  # a crash in the middle of writing "b"
    assert [r["episode_id"] for r in read_records(path)] == ["a"]
    with RecordWriter.open(path) as writer:
        assert writer.episode_ids == {"a"}
        writer.append(_record("b"))
    assert path.read_bytes() == whole  # nothing lost, nothing doubled, no glued line


def test_corrupt_middle_line_duplicate_and_schema_errors(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    good = json.dumps(_record("a"))
    path.write_text(good + "\n{oops\n" + json.dumps(_record("b")) + "\n")
    with pytest.raises(RecordFileError, match=r"run.jsonl:2: not a JSON record"):
        read_records(path)
    path.write_text(good + "\n" + good + "\n")
    with pytest.raises(RecordFileError, match="recorded twice"):
        read_records(path)
    path.write_text(json.dumps({"schema": "other/9", "episode_id": "a"}) + "\n")
    with pytest.raises(RecordFileError, match="expected a record of schema"):
        RecordWriter.open(path)


def test_canonical_hash_ignores_key_order() -> None:
    assert canonical_sha256({"a": 1, "b": [1, 2]}) == canonical_sha256({"b": [1, 2], "a": 1})
    assert canonical_sha256({"a": 1}) != canonical_sha256({"a": 2})


def test_a_condition_is_its_hashes_not_where_its_files_were(tmp_path: Path) -> None:
    shield = {
        "kind": "mpc",
        "config": "configs/shield/crowdnav.yaml",
        "config_sha256": "a" * 64,
        "formula_source": "configs/shield/../formulas/crowdnav_mined_delta05.stl",
        "formula_sha256": "b" * 64,
        "horizon": 5,
    }
    old = {"env_id": "evoplan/CrowdNav-v0", "policy": "crowdnav-ppo", "shield": shield, "seed": 0}
    by_name = {**old, "shield": {**shield, "config": "crowdnav", "formula_source": "x"}}
    records = [{"episode_id": "e0", "condition": old}]
    check_condition(tmp_path / "run.jsonl", records, by_name)  # same bytes: resumes
    assert condition_identity(old) == condition_identity(by_name)
    for changed in ({"config_sha256": "c" * 64}, {"formula_sha256": "c" * 64}, {"horizon": 8}):
        other = {**old, "shield": {**shield, **changed}}
        with pytest.raises(RecordFileError, match="differs in shield; episode 'e0'"):
            check_condition(tmp_path / "run.jsonl", records, other)
    with pytest.raises(RecordFileError, match="differs in seed"):
        check_condition(tmp_path / "run.jsonl", records, {**old, "seed": 1})
