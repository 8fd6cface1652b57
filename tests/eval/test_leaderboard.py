"""`evoplan leaderboard`: the tables are `evoplan compare`'s numbers, every output is written,
and a bad submission is refused with the line and the field named."""

from __future__ import annotations

import copy
import csv
import dataclasses
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from evoplan_gym.cli import EXIT_BAD_INPUT, EXIT_OK, main
from evoplan_gym.eval.leaderboard import SubmissionError, build_leaderboard, check_submission
from evoplan_gym.eval.report import common_episodes, compare_runs, load_runs

ROOT = Path(__file__).parents[2]
RUNS = ROOT / "results" / "runs"
#: Two policies, each with its unshielded run, and one run whose baseline is absent.
PICKED = ["crowdnav_ppo_off", "crowdnav_ppo_pedestrian_mpc", "crowdnav_bc_pedestrian_stop"]


@pytest.fixture(scope="module")
def board(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("board")
    paths = [RUNS / f"{name}.jsonl" for name in PICKED]
    return out, build_leaderboard(paths, out, command="test")


def test_rows_are_evoplan_compares_numbers(board: tuple[Path, dict]) -> None:
    out, result = board
    (only,) = result["boards"]
    rows = {row["label"]: row for row in only["rows"]}
    runs, _ = common_episodes(load_runs([RUNS / f"{name}.jsonl" for name in PICKED[:2]]))
    compared = {row["label"]: row for row in compare_runs(runs)["runs"]}
    for label in PICKED[:2]:
        assert rows[label]["summary"] == compared[label]["summary"]
        assert rows[label]["deltas"] == compared[label]["deltas"]
    # the BC run's unshielded run is not among the files: no delta against another policy
    assert rows["crowdnav_bc_pedestrian_stop"]["deltas"] is None
    assert json.loads((out / "leaderboard.json").read_text()) == result


def test_every_output_is_written_with_provenance(board: tuple[Path, dict]) -> None:
    out, result = board
    with (out / "crowdnav.csv").open() as handle:
        table = list(csv.DictReader(handle))
    assert [row["run"] for row in table] == PICKED
    mpc = table[1]
    assert float(mpc["SR%"]) == result["boards"][0]["rows"][1]["summary"]["SR_pct"]
    record = json.loads((RUNS / f"{PICKED[1]}.jsonl").read_text().splitlines()[0])
    assert mpc["formula sha256"] == record["condition"]["shield"]["formula_sha256"]
    assert mpc["checkpoint sha256"] == record["condition"]["policy_sha256"]
    assert (out / "crowdnav.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    markdown = (out / "leaderboard.md").read_text()
    assert "| crowdnav_ppo_pedestrian_mpc | crowdnav-ppo | mpc |" in markdown
    page = (out / "index.html").read_text()
    assert "data:image/png;base64," in page
    assert not re.search(r"(src|href)=\"(https?:)?//", page)  # nothing fetched from elsewhere


def test_leaderboard_help_loads_no_machinery() -> None:
    code = (
        "import contextlib, io, sys\nfrom evoplan_gym.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n        main(['leaderboard', '--help'])\n    except SystemExit:\n        pass\n"
        "print(sorted(m for m in ('numpy', 'matplotlib', 'evoplan_gym.eval.leaderboard') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def _rewrite(source: Path, target: Path, edit) -> Path:
    lines = source.read_text().splitlines()
    record = json.loads(lines[1])
    edit(record)
    lines[1] = json.dumps(record)
    target.write_text("\n".join(lines[:5]) + "\n")
    return target


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda r: r["metrics"].update(success="yes"), "field 'metrics.success': expected bool"),
        (lambda r: r["provenance"].pop("package_version"), "'provenance.package_version' is miss"),
        (lambda r: r["condition"].update(policy_sha256="abc"), "'condition.policy_sha256': expec"),
        (lambda r: r["metrics"].pop("collision_cause"), "'metrics.collision_cause' is missing"),
        (lambda r: r["condition"].update(seed=7), "field 'condition' differs from record 1's"),
        (lambda r: r.update(shield=None), "field 'shield': a shielded run needs its counters"),
    ],
)
def test_check_names_the_bad_field(edit, message: str, tmp_path: Path, capsys) -> None:
    bad = _rewrite(RUNS / "crowdnav_ppo_pedestrian_mpc.jsonl", tmp_path / "bad.jsonl", edit)
    with pytest.raises(SubmissionError, match="record 2"):
        check_submission(bad)
    assert main(["leaderboard", "--check", str(bad)]) == EXIT_BAD_INPUT
    assert message in capsys.readouterr().err


def test_check_accepts_what_evoplan_eval_wrote(capsys) -> None:
    good = RUNS / "crowdnav_bc_off.jsonl"
    assert main(["leaderboard", "--check", str(good)]) == EXIT_OK
    assert "a valid submission (120 episodes)" in capsys.readouterr().out


def test_bad_command_lines(tmp_path: Path, capsys) -> None:
    assert main(["leaderboard", str(tmp_path / "none.jsonl"), "--out", str(tmp_path)]) == 2
    assert "no such run file or folder" in capsys.readouterr().err
    assert main(["leaderboard", str(RUNS)]) == EXIT_BAD_INPUT
    assert "--out DIR" in capsys.readouterr().err
    (tmp_path / "again").mkdir()
    again = tmp_path / "again" / "crowdnav_bc_off.jsonl"
    again.write_bytes((RUNS / "crowdnav_bc_off.jsonl").read_bytes())
    argv = ["leaderboard", str(RUNS / "crowdnav_bc_off.jsonl"), str(again), "--out", str(tmp_path)]
    assert main(argv) == EXIT_BAD_INPUT
    assert "a run named 'crowdnav_bc_off' is already in" in capsys.readouterr().err
    assert main(["leaderboard", "--check", str(tmp_path / "again")]) == EXIT_OK
    (tmp_path / "empty").mkdir()
    assert main(["leaderboard", str(tmp_path / "empty"), "--out", str(tmp_path)]) == 2
    assert "no .jsonl run file" in capsys.readouterr().err


def test_driving_board_beside_crowdnav(tmp_path: Path) -> None:
    """Runs of two benchmarks: a board each; Driving's is compare's DS table with ΔDS."""
    off, stop = tmp_path / "off.jsonl", tmp_path / "stop.jsonl"
    common = ["eval", "--env", "driving", "--policy", "driving-expert", "--episodes", "2"]
    assert main([*common, "--out", str(off)]) == EXIT_OK
    shield = ["--shield", str(ROOT / "configs/shield/driving.yaml"), "--shield-baseline", "stop"]
    assert main([*common, *shield, "--out", str(stop)]) == EXIT_OK
    out = tmp_path / "board"
    argv = ["leaderboard", str(stop), str(off), str(RUNS / "crowdnav_bc_off.jsonl"), "--out"]
    assert main([*argv, str(out)]) == EXIT_OK
    result = json.loads((out / "leaderboard.json").read_text())
    assert [b["benchmark"] for b in result["boards"]] == ["driving", "crowdnav"]
    compared = compare_runs(load_runs([off, stop], ["off", "stop"]))["runs"]
    driving = result["boards"][0]["rows"]
    assert [r["label"] for r in driving] == ["stop", "off"]  # the files' order
    assert driving[0]["deltas"] == compared[1]["deltas"] and driving[0]["control"] == "off"
    assert driving[1]["summary"] == compared[0]["summary"]
    with (out / "driving.csv").open() as handle:
        head = next(csv.reader(handle))
    assert head[5:12] == ["DS", "RC", "Coll", "RL", "Infr", "Vetoes", "Succ"]
    assert {"driving.png", "crowdnav.png", "crowdnav.csv", "index.html"} <= {
        p.name for p in out.iterdir()
    }


#: Two policies, each unshielded and under the MPC shield.
TWO_POLICIES = [
    "crowdnav_ppo_off",
    "crowdnav_ppo_pedestrian_mpc",
    "crowdnav_bc_off",
    "crowdnav_bc_pedestrian_mpc",
]


def test_two_policies_off_and_shielded_each_pair_with_their_own_off_run() -> None:
    names = TWO_POLICIES
    runs, _ = common_episodes(load_runs([RUNS / f"{name}.jsonl" for name in names]))
    control = {row["label"]: row["control"] for row in compare_runs(runs)["runs"]}
    assert control == {
        "crowdnav_ppo_off": None,
        "crowdnav_ppo_pedestrian_mpc": "crowdnav_ppo_off",
        "crowdnav_bc_off": None,  # BC's baseline row, not "BC vs PPO"
        "crowdnav_bc_pedestrian_mpc": "crowdnav_bc_off",
    }
    # two policies' off runs alone: the second compares against the first
    pair = compare_runs(load_runs([RUNS / f"{name}.jsonl" for name in names[::2]]))["runs"]
    assert [row["control"] for row in pair] == [None, "crowdnav_ppo_off"]


def _with_env_config(run, **overrides):  # type: ignore[no-untyped-def]
    """``run`` as if made with these ``--env-config`` overrides (another resolved config)."""
    records = [copy.deepcopy(r) for r in run.records]
    for record in records:
        record["condition"]["env_config"].update(overrides)
        record["condition"]["env_config_sha256"] = f"another config: {overrides}"
    return dataclasses.replace(run, records=records)


def test_a_shield_predicting_otherwise_pairs_with_the_same_world_unshielded() -> None:
    """A shielded run whose env config differs from its policy's unshielded run only in how the
    env predicts people (``human_prediction``: what the shield reads, not the world) is paired
    with that run; one that differs in the world (``num_humans``) is not."""
    runs, _ = common_episodes(load_runs([RUNS / f"{name}.jsonl" for name in TWO_POLICIES]))
    predicting = [
        _with_env_config(run, human_prediction="turn_back") if "mpc" in run.label else run
        for run in runs
    ]
    control = {row["label"]: row["control"] for row in compare_runs(predicting)["runs"]}
    assert control["crowdnav_bc_pedestrian_mpc"] == "crowdnav_bc_off"
    assert control["crowdnav_ppo_pedestrian_mpc"] == "crowdnav_ppo_off"
    other_world = [_with_env_config(run, num_humans=20) if run is runs[3] else run for run in runs]
    control = {row["label"]: row["control"] for row in compare_runs(other_world)["runs"]}
    assert control["crowdnav_bc_pedestrian_mpc"] == "crowdnav_ppo_off"  # no BC run of that world
