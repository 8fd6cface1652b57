"""`evoplan eval` / `evoplan compare`: fast help, clear bad-input errors, the paired table."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from evoplan_gym.cli import EXIT_BAD_INPUT, EXIT_OK, main
from evoplan_gym.eval.report import common_episodes, compare_runs, load_runs

ROOT = Path(__file__).parents[2]


def test_help_does_not_import_the_evaluation_machinery() -> None:
    code = (
        "import sys\nfrom evoplan_gym.cli import build_parser\nbuild_parser()\n"
        "print(sorted(m for m in ('gymnasium', 'matplotlib', 'evoplan_gym.eval.runner') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--env", "crowdnav"], "--policy, --out required"),
        (["--env", "nowhere-v9", "--policy", "p", "--out", "x.jsonl"], "is not registered"),
        (
            ["--env", "crowdnav", "--policy", "p", "--out", "x.jsonl", "--alpha", "0.1"],
            "pass --shield F with them",
        ),
        (
            ["--env", "crowdnav", "--policy", "crowdnav-expert", "--out", "x.jsonl",
             "--shield", "configs/shield/crowdnav.yaml", "--profile", "typo"],
            "profiles: no gate profile 'typo'",
        ),
        (
            ["--env", "crowdnav", "--policy", "crowdnav-expert", "--out", "x.jsonl",
             "--subset", "val_unseen_9"],
            "unknown subset 'val_unseen_9'; shipped: val_unseen_60",
        ),
    ],
)  # fmt: skip
def test_bad_input_names_the_flag(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    argv = [str(tmp_path / a) if a == "x.jsonl" else a for a in argv]
    assert main(["eval", *argv]) == EXIT_BAD_INPUT
    assert message in capsys.readouterr().err


def test_config_file_with_flag_overrides(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / "run.yaml"
    config.write_text(
        "env: crowdnav\npolicy: crowdnav-greedy\nsubset: val_unseen_60\n"
        f"out: {tmp_path / 'from_file.jsonl'}\n"
    )
    out = tmp_path / "flag.jsonl"
    assert main(["eval", "--config", str(config), "--episodes", "2", "--out", str(out)]) == 0
    assert "2 of 2 episodes recorded (2 run now, 0 already there)" in capsys.readouterr().out
    config.write_text("env: crowdnav\npolicy: crowdnav-greedy\nepisodes: '2'\nout: x\n")
    assert main(["eval", "--config", str(config)]) == EXIT_BAD_INPUT
    assert "episodes: expected int or null, got str '2'" in capsys.readouterr().err


def test_compare_prints_and_writes_the_paired_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    off, stop = tmp_path / "off.jsonl", tmp_path / "stop.jsonl"
    common = ["--env", "crowdnav", "--policy", "crowdnav-greedy", "--episodes"]
    assert main(["eval", *common, "3", "--out", str(off)]) == EXIT_OK
    shield = ["--shield", str(ROOT / "configs/shield/crowdnav.yaml"), "--profile", "default"]
    shield += ["--formula", str(ROOT / "configs/formulas/paper_scand.stl")]
    shield += ["--env-config", '{"max_episode_steps": 60}']
    assert main(["eval", *common, "2", *shield, "--out", str(stop)]) == EXIT_OK
    capsys.readouterr()
    md, js, png = tmp_path / "t.md", tmp_path / "t.json", tmp_path / "f.png"
    argv = ["compare", str(stop), str(off), "--markdown", str(md), "--json", str(js)]
    assert main([*argv, "--figure", str(png)]) == EXIT_OK
    printed = capsys.readouterr().out
    # stratified(2) is within stratified(3): the runs pair on 2 episodes.
    assert "2 episodes common to all runs (off -1)" in printed
    assert "ΔSR pp [95% CI]" in printed and "per cause:" in printed
    table = json.loads(js.read_text())
    stop_row = table["runs"][0]
    # The step limits differ, so "stop" has no unshielded twin; as the first file it is the
    # reference the other runs are compared with.
    assert stop_row["control"] is None and table["runs"][1]["control"] == "stop"
    assert "| run | n | SR% |" in md.read_text()
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # --paper adds the paper's HA-VLN-CE rows, marked as quoted, as its tables print them.
    assert main([*argv, "--paper"]) == EXIT_OK
    quoted = md.read_text()
    assert "the paper (quoted, not measured here" in quoted
    assert "| PointNav (DD-PPO) | on, alpha 0.05 | 57.6 | 18.5 | -1.1 [-2.9, +0.7] ns |" in quoted
    assert "| -19.6 [-22.0, -17.2] | -51% | 241 → 44 (-82%) | 455 → 297 (-35%) |" in quoted
    assert "209 → 14 (-93%)" in quoted and "+0.6 [-0.7, +2.0] ns" in quoted
    assert json.loads(js.read_text())["paper"]["quoted"] is True
    runs, dropped = common_episodes(load_runs([off, off], ["a", "b"]))
    twin = compare_runs(runs)["runs"][1]["deltas"]
    assert twin["dSR"]["delta_pp"] == 0 and dropped == {"a": 0, "b": 0}
