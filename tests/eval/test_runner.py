"""run_eval: records with provenance, resume after a kill, workers, mismatched files, Driving."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import pytest

from evoplan_gym.eval.records import RecordFileError, read_records
from evoplan_gym.eval.runner import (
    Condition,
    EvalConfig,
    condition_from_config,
    load_eval_config,
    run_eval,
)
from evoplan_gym.eval.stats import driving_summary
from evoplan_gym.formula_file import formula_hash, load_formula

ROOT = Path(__file__).parents[2]
SHIELD, FORMULA = ROOT / "configs/shield/crowdnav.yaml", ROOT / "configs/formulas/paper_scand.stl"
GREEDY = Condition("evoplan/CrowdNav-v0", {"split": "val_unseen"}, "crowdnav-greedy")


def _stable(records: list[dict]) -> list[dict]:
    """Records without their wall-clock time, the one field allowed to differ between runs."""
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in records]


def test_records_carry_provenance_and_resume(tmp_path: Path) -> None:
    out = tmp_path / "runs" / "greedy.jsonl"
    first = run_eval(GREEDY, out, episodes=3, progress=False)
    assert (first.ran, first.resumed, first.selected) == (3, 0, 3)
    record = read_records(out)[0]
    assert record["schema"] == "evoplan-eval-record/1"
    assert record["seed"] == int(record["episode_id"].split("-")[1])  # base 0 + split index
    assert record["condition"]["policy"] == "crowdnav-greedy"
    assert len(record["condition"]["policy_sha256"]) == 64
    assert record["condition"]["shield"] is None
    assert {"package_version", "gymnasium_version", "env_version", "episodes_sha256"} <= set(
        record["provenance"]
    )
    assert {"success", "collision", "collision_cause", "min_clearance", "steps"} <= set(
        record["metrics"]
    )
    again = run_eval(GREEDY, out, episodes=3, progress=False)
    assert (again.ran, again.resumed) == (0, 3)
    assert _stable(again.records) == _stable(first.records)


def test_other_condition_in_the_file_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "run.jsonl"
    run_eval(GREEDY, out, episodes=1, progress=False)
    other = Condition(GREEDY.env_id, GREEDY.env_config, GREEDY.policy, seed=7)
    with pytest.raises(RecordFileError, match=r"another condition \(differs in seed"):
        run_eval(other, out, episodes=1, progress=False)


def test_shield_settings_in_the_record(tmp_path: Path) -> None:
    config = EvalConfig(
        env="crowdnav",
        policy="crowdnav-greedy",
        out=tmp_path / "stop.jsonl",
        shield=SHIELD,
        shield_baseline="stop",
        profile="default",
        formula=str(FORMULA),
    )
    condition = condition_from_config(config)
    record = run_eval(condition, config.out, episodes=1, progress=False).records[0]
    shield = record["condition"]["shield"]
    assert shield["kind"] == "stop" and shield["alpha"] is None
    assert shield["imminence"] == {"min_clearance": 0.3, "front_ped_clearance": 0.3}
    assert shield["formula_sha256"] == formula_hash(load_formula(config.formula))
    assert record["shield"]["steps"] == record["metrics"]["steps"]
    with pytest.raises(ValueError, match="no gate profile 'nope'"):
        condition_from_config(EvalConfig(**{**vars(config), "profile": "nope"}))


def test_a_shipped_shield_by_name_is_its_repo_file() -> None:
    by_name = EvalConfig(
        env="crowdnav", policy="crowdnav-greedy", out=Path("x"), shield=Path("crowdnav")
    )
    by_path = EvalConfig(**{**vars(by_name), "shield": SHIELD})
    stop = EvalConfig(**{**vars(by_name), "shield": None, "shield_baseline": "stop"})
    named, pathed, stopped = (condition_from_config(c).shield for c in (by_name, by_path, stop))
    assert named is not None and pathed is not None and stopped is not None
    assert named.config_sha256 == pathed.config_sha256 == stopped.config_sha256
    assert named.formula_sha256 == pathed.formula_sha256 and stopped.kind == "stop"
    # Recorded by name, not by where the package sits, so a run resumes from any checkout.
    assert named.config == pathed.config == stopped.config == "crowdnav"
    assert named.formula_source == pathed.formula_source == "crowdnav_mined_delta05"


def test_a_users_shield_file_is_recorded_by_its_path(tmp_path: Path) -> None:
    mine = tmp_path / "mine.yaml"
    mine.write_text(
        Path(SHIELD)
        .read_text()
        .replace("../formulas/", str(Path(SHIELD).parent.parent / "formulas") + "/")
    )
    config = EvalConfig(env="crowdnav", policy="crowdnav-greedy", out=Path("x"), shield=mine)
    spec = condition_from_config(config).shield
    assert spec is not None and spec.config == str(mine)
    assert spec.formula_source == "crowdnav_mined_delta05"  # the formula it names is shipped


def test_two_workers_write_the_same_records_as_one(tmp_path: Path) -> None:
    one = run_eval(GREEDY, tmp_path / "one.jsonl", episodes=3, progress=False)
    two = run_eval(GREEDY, tmp_path / "two.jsonl", episodes=3, workers=2, progress=False)
    assert _stable(read_records(tmp_path / "two.jsonl")) == _stable(one.records)
    assert _stable(two.records) == _stable(one.records)


def _cli(out: Path) -> list[str]:
    """A STOP-shielded run of 6 short episodes (truncated at 80 steps, ~0.3 s each)."""
    return [
        sys.executable, "-m", "evoplan_gym.cli", "eval", "--env", "crowdnav",
        "--env-config", '{"max_episode_steps": 80}', "--policy", "crowdnav-greedy",
        "--shield", str(SHIELD), "--shield-baseline", "stop", "--profile", "default",
        "--formula", str(FORMULA), "--episodes", "6", "--out", str(out),
    ]  # fmt: skip


def _interrupt(out: Path, how: signal.Signals, after: int) -> subprocess.CompletedProcess[bytes]:
    """Start the run, send ``how`` once ``after`` records are in, and wait for it to end."""
    proc = subprocess.Popen(_cli(out), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not (out.exists() and out.read_bytes().count(b"\n") >= after):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.02)
    os.kill(proc.pid, how)
    stdout, stderr = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


def test_killed_midway_the_rerun_resumes(tmp_path: Path) -> None:
    """kill -9 after the first record, Ctrl-C (exit 130) after the next: the identical command
    then finishes the run, and the file equals an uninterrupted run's, bar wall times."""
    out = tmp_path / "run.jsonl"
    _interrupt(out, signal.SIGKILL, after=1)
    killed = len(read_records(out))
    stopped = _interrupt(out, signal.SIGINT, after=killed + 1)
    assert stopped.returncode == 130, stopped.stderr
    assert b"rerun the same command to resume" in stopped.stdout
    done = len(read_records(out))
    assert 1 <= killed < done < 6, "the runs were not interrupted midway"
    rerun = subprocess.run(_cli(out), cwd=ROOT, capture_output=True, text=True, check=True)
    assert f"({6 - done} run now, {done} already there)" in rerun.stdout
    config = EvalConfig(
        env="crowdnav",
        policy="crowdnav-greedy",
        out=tmp_path / "straight.jsonl",
        env_config={"max_episode_steps": 80},
        shield=SHIELD,
        shield_baseline="stop",
        profile="default",
        formula=str(FORMULA),
    )
    straight = run_eval(condition_from_config(config), config.out, episodes=6, progress=False)
    assert _stable(read_records(out)) == _stable(straight.records)


def test_driving_expert_route(tmp_path: Path) -> None:
    condition = condition_from_config(
        EvalConfig(env="driving", policy="driving-expert", out=tmp_path / "d.jsonl")
    )
    assert condition.env_config == {"split": "eval"}
    result = run_eval(condition, tmp_path / "d.jsonl", episodes=1, progress=False)
    record = result.records[0]
    assert record["episode_id"].startswith("grid-eval-")
    summary = driving_summary(result.records)
    assert summary["DS"] == pytest.approx(record["metrics"]["score_composed"])
    assert summary["Coll"] == 0  # the expert keeps every rule


def test_expert_on_the_wrong_env_is_a_clear_error(tmp_path: Path) -> None:
    condition = condition_from_config(
        EvalConfig(env="driving", policy="crowdnav-expert", out=tmp_path / "x.jsonl")
    )
    expected = "--policy crowdnav-expert: needs an evoplan/CrowdNav-v0 env"
    with pytest.raises(ValueError, match=expected):
        run_eval(condition, tmp_path / "x.jsonl", episodes=1, progress=False)
    with pytest.raises(ValueError, match="unknown policy 'ppo'"):
        run_eval(
            Condition(GREEDY.env_id, GREEDY.env_config, "ppo"), tmp_path / "y.jsonl", episodes=1
        )


@pytest.mark.parametrize(
    "path", sorted((ROOT / "configs" / "eval").glob("*.yaml")), ids=lambda p: p.name
)
def test_every_shipped_eval_config_loads_and_names_a_condition(path: Path) -> None:
    """The strict loader reads each ``configs/eval`` file and its condition resolves (env,
    shield and formula files found): a user's ``evoplan eval --config`` starts."""
    config = load_eval_config(path, {})
    condition = condition_from_config(config)
    assert condition.env_id in gym.registry and condition.policy == config.policy
    assert str(config.out).startswith("results/")
