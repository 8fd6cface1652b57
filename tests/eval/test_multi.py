"""`evoplan eval --env multi_crowdnav`: records, resume, and the paired statistics."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from evoplan_gym.cli import EXIT_BAD_INPUT, EXIT_OK, main
from evoplan_gym.eval.multi import MULTI_OUTCOMES, multi_deltas, multi_summary
from evoplan_gym.eval.records import read_records
from evoplan_gym.eval.stats import mcnemar_delta

ROOT = Path(__file__).parents[2]
SMALL = json.dumps({"num_humans": 4, "max_episode_steps": 12})


def _eval(out: Path, *extra: str) -> int:
    argv = ["eval", "--env", "multi_crowdnav", "--num-robots", "2", "--policy", "random"]
    return main([*argv, "--env-config", SMALL, "--episodes", "3", "--out", str(out), *extra])


def test_runs_pair_resume_and_summarise(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    off, shielded = tmp_path / "off.jsonl", tmp_path / "priority.jsonl"
    shield = ["--shield", str(ROOT / "configs/shield/multi_crowdnav.yaml")]
    assert _eval(off) == EXIT_OK
    assert _eval(shielded, *shield, "--shield-mode", "priority") == EXIT_OK
    assert _eval(off) == EXIT_OK  # resumed: nothing to run
    assert "(0 run now, 3 already there)" in capsys.readouterr().out
    a, b = read_records(off), read_records(shielded)
    assert [r["episode_id"] for r in a] == [r["episode_id"] for r in b]
    assert len({r["stratum"] for r in a}) == 3  # spread over layouts
    assert a[0]["condition"]["shield"] is None
    assert b[0]["condition"]["shield"]["mode"] == "priority" and b[0]["shield"]["steps"] > 0
    for record in a:
        rows = list(record["metrics"]["agents"].values())
        assert len(rows) == 2
        assert record["metrics"]["collision"] == any(r["collision"] for r in rows)
        assert record["metrics"]["success_rate"] == np.mean([r["success"] for r in rows])
    summary = multi_summary(a)
    assert summary["robot_collision_rate_pct"] == pytest.approx(
        100 * np.mean([r["robot_collision"] for x in a for r in x["metrics"]["agents"].values()])
    )
    deltas = multi_deltas(b, a)
    for outcome in MULTI_OUTCOMES:
        expected = mcnemar_delta(
            [r["metrics"][outcome] for r in b], [r["metrics"][outcome] for r in a]
        )
        assert deltas[f"d_{outcome}_episode"] == expected.as_dict()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--shield-mode", "priority"], "pass --shield F with them"),
        (["--rounds", "2", "--reactive"], "--rounds, --reactive set the shield"),
        (["--alpha", "0.1"], "single-robot options"),
    ],
)
def test_bad_flags_name_the_fix(
    extra: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    assert _eval(tmp_path / "x.jsonl", *extra) == EXIT_BAD_INPUT
    assert message in capsys.readouterr().err


def test_multi_flags_are_refused_for_other_envs(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    argv = ["eval", "--env", "crowdnav", "--policy", "random", "--out", str(tmp_path / "x")]
    assert main([*argv, "--num-robots", "3"]) == EXIT_BAD_INPUT
    assert "--num-robots is for --env multi_crowdnav only" in capsys.readouterr().err


def test_shield_settings_enter_the_condition_hash_only_when_set():
    """Records of the default shield keep their hash; cautious and rounds change it."""
    from evoplan_gym.eval.multi import MultiCondition
    from evoplan_gym.eval.records import canonical_sha256

    shield = str(ROOT / "configs/shield/multi_crowdnav.yaml")
    base = MultiCondition(2, {"num_humans": 4}, "random", shield, "priority")
    plain = base.described()["shield"]
    assert "rounds" not in plain and "cautious" not in plain
    hashes = {
        canonical_sha256(MultiCondition(2, {"num_humans": 4}, "random", shield, **kw).described())
        for kw in ({}, {"rounds": 2}, {"cautious": True}, {"order": "rotating"}, {"reactive": True})
    }
    assert len(hashes) == 5
    assert MultiCondition(2, {}, "random", shield, rounds=2).described()["shield"]["rounds"] == 2
    env = MultiCondition(2, {"num_humans": 4}, "random", shield, rounds=2).make_env()
    assert env.rounds == 2 and env.joint


def test_shield_flags_reach_the_records(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    shield = ["--shield", str(ROOT / "configs/shield/multi_crowdnav.yaml")]
    out = tmp_path / "rounds.jsonl"
    assert _eval(out, *shield, "--rounds", "2", "--reactive", "--cautious") == EXIT_OK
    described = read_records(out)[0]["condition"]["shield"]
    assert described["rounds"] == 2 and described["reactive"] and described["cautious"]
    bad = tmp_path / "bad.jsonl"
    assert _eval(bad, *shield, "--shield-mode", "independent", "--rounds", "2") == EXIT_BAD_INPUT
    assert "rounds > 1 needs the priority shield" in capsys.readouterr().err
