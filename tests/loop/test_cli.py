"""``evoplan loop`` and ``evoplan loop-sweep``: exit codes, outputs, bad input."""

from __future__ import annotations

import json

import pytest

from evoplan_gym.cli import main


def test_loop_succeeds_writes_its_decision_log_and_exits_0(tmp_path, capsys):
    log = tmp_path / "decisions.jsonl"
    status = main(["loop", "--mission", "M1", "--pedestrians", "0", "--log", str(log)])
    assert status == 0
    out = capsys.readouterr().out
    assert out.startswith("SUCCESS: mission M1, seed 0, 0 pedestrians: mission complete")
    events = [json.loads(line)["event"] for line in log.read_text().splitlines()]
    assert events[0] == "plan" and events[-1] == "end" and "dispatch" in events


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["loop", "--mission", "M9"], "unknown mission 'M9'"),
        (["loop", "--pedestrians", "80"], "--pedestrians must be in 0..50"),
        (["loop-sweep", "--pedestrians", "10-x"], "is not a count or a range"),
        (["loop", "--formula", "G(speed <= 1)"], "G(ped_clearance >= c)"),
    ],
)
def test_bad_input_exits_2_with_the_fix(argv, message, capsys):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_loop_sweep_writes_records_tables_and_the_density_figure(tmp_path):
    out = tmp_path / "sweep.jsonl"
    argv = [
        "loop-sweep",
        "--missions",
        "M1",
        "--pedestrians",
        "0",
        "--seeds",
        "1",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    records = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r["setting"] for r in records] == ["free", "0"]
    assert "| M1 | 0-0 | 1/1 |" in out.with_suffix(".md").read_text()
    assert out.with_suffix(".png").stat().st_size > 10_000
    assert main(argv) == 0  # resumed: nothing left to run, nothing doubled
    assert len(out.read_text().splitlines()) == 2
