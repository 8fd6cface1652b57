"""The `evoplan` command line: stl check / show, exit codes, and messages on bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from evoplan_gym.cli import EXIT_BAD_INPUT, EXIT_BROKEN_PIPE, EXIT_OK, EXIT_VIOLATED, main
from evoplan_gym.formula_file import save_formula
from evoplan_gym.stl import parse
from evoplan_gym.traces import TraceFileError, load_traces
from tests.helpers.stl_strategies import PAPER_FORMULA

PHI = "G(speed <= 2.6) & G(crowd_count >= 3 | min_clearance >= 0.6)"


@pytest.fixture
def npz(tmp_path: Path) -> Path:
    path = tmp_path / "traces.npz"
    np.savez(
        path,
        speed=np.array([[1.0, 2.0, 1.5], [1.0, 2.9, 1.0]]),
        crowd_count=np.zeros((2, 3)),
        min_clearance=np.array([[2.0, 1.0, 0.7], [2.0, 2.0, 2.0]]),
        trace_id=np.array(["calm", "fast"]),
    )
    return path


def test_check_prints_robustness_and_binding_clause(npz, capsys):
    assert main(["stl", "check", PHI, str(npz)]) == EXIT_VIOLATED
    out = capsys.readouterr().out
    calm = next(line for line in out.splitlines() if line.startswith("calm"))
    fast = next(line for line in out.splitlines() if line.startswith("fast"))
    assert (
        "0.1" in calm
        and "ok" in calm
        and "[1] G(crowd_count >= 3.0 | min_clearance >= 0.6)" in calm
    )
    assert "VIOLATED" in fast and "[0] G(speed <= 2.6)" in fast
    assert "1 of 2 traces violate" in out


def test_check_json_matches_the_library(npz, capsys):
    assert main(["stl", "check", PHI, str(npz), "--json", "--at", "1"]) == EXIT_VIOLATED
    report = json.loads(capsys.readouterr().out)
    traces = load_traces(npz)
    expected = [float(parse(PHI).robustness(trace.signals, t=1)) for trace in traces]
    assert [row["robustness"] for row in report["traces"]] == expected
    assert [row["trace_id"] for row in report["traces"]] == ["calm", "fast"]
    assert report["at"] == 1


def test_check_reads_stl_files_and_csv_and_exits_zero_when_satisfied(tmp_path, capsys):
    formula = tmp_path / "rule.stl"
    save_formula(formula, parse("G(speed <= 3) & F[0,1](min_clearance >= 1)"), source="test")
    csv = tmp_path / "traces.csv"
    csv.write_text("trace_id,time,speed,min_clearance\na,0,1.0,2.0\na,1,1.5,0.7\nb,0,2.9,1.0\n")
    assert main(["stl", "check", str(formula), str(csv)]) == EXIT_OK
    out = capsys.readouterr().out
    assert "0 of 2 traces violate" in out


@pytest.mark.parametrize(
    ("formula", "message"),
    [
        ("G(speed <= )", "line 1, column 12: expected a number"),
        ("G(sped <= 1)", "given: crowd_count, min_clearance, speed ('sped' vs 'speed': one of"),
        ("missing.stl", "formula file 'missing.stl' does not exist"),
    ],
)
def test_bad_input_is_a_message_and_exit_two(npz, capsys, formula, message):
    assert main(["stl", "check", formula, str(npz)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith("evoplan: error: ") and message in err
    assert "Traceback" not in err


def test_misspelt_csv_column_is_not_proposed_as_the_formula_fix(tmp_path, capsys):
    csv = tmp_path / "walks.csv"
    csv.write_text("trace_id,sped,min_clearence\na,1.0,2.0\n")
    assert (
        main(["stl", "check", "G(speed <= 3) & G(min_clearance >= 1)", str(csv)]) == EXIT_BAD_INPUT
    )
    err = capsys.readouterr().err
    assert "did you mean" not in err
    assert err.rstrip().endswith(
        "formula reads 'min_clearance', 'speed', not in trace 'a' of "
        f"{csv}; given: min_clearence, sped "
        "('min_clearance' vs 'min_clearence', 'speed' vs 'sped': one of each pair is misspelt)"
    )


def test_json_into_a_closed_pipe_exits_quietly(tmp_path):
    """`evoplan stl check ... --json | head -1`: no BrokenPipeError traceback, exit 141."""
    many = tmp_path / "many.npz"  # ~600 kB of JSON: more than a pipe buffers
    np.savez(many, speed=np.ones((3000, 3)), crowd_count=np.zeros((3000, 3)))
    command = [sys.executable, "-m", "evoplan_gym.cli", "stl", "check", "G(speed <= 2)"]
    with subprocess.Popen(
        [*command, str(many), "--json"],
        cwd=Path(__file__).parents[1],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    ) as process:
        assert process.stdout is not None and process.stderr is not None
        assert process.stdout.readline() == "{\n"
        process.stdout.close()  # what `head -1` does after one line
        err = process.stderr.read()
        assert process.wait(timeout=60) == EXIT_BROKEN_PIPE
    assert err == ""


def test_sample_outside_a_trace_is_bad_input(npz, capsys):
    assert main(["stl", "check", PHI, str(npz), "--at", "3"]) == EXIT_BAD_INPUT
    assert "--at 3 is outside trace 'calm' (3 samples)" in capsys.readouterr().err


def test_shipped_example_traces_get_the_verdicts_their_comments_promise(capsys):
    example = PAPER_FORMULA.parents[1] / "traces" / "synthetic_walks.csv"
    assert main(["stl", "check", str(PAPER_FORMULA), str(example), "--json"]) == EXIT_VIOLATED
    report = {row["trace_id"]: row for row in json.loads(capsys.readouterr().out)["traces"]}
    assert {name: row["satisfied"] for name, row in report.items()} == {
        "calm": True,
        "rushing": False,
        "close_pass": False,
        "crowded": True,
    }
    assert report["rushing"]["binding_clause"] == "G(speed <= 2.603)"
    assert report["close_pass"]["robustness"] == pytest.approx(0.42 - 0.6)


def test_csv_comment_lines_keep_line_numbers(tmp_path):
    path = tmp_path / "c.csv"
    path.write_text("# a comment, with a comma\nspeed,gap\n# another\n1.0,2.0\n1.5,oops\n")
    with pytest.raises(TraceFileError, match=r"c\.csv:5: column 'gap': 'oops' is not a number"):
        load_traces(path)
    path.write_text("# comment\nspeed,gap\n# another\n1.0,2.0\n1.5,1.0\n")
    (trace,) = load_traces(path)
    np.testing.assert_array_equal(trace.signals["speed"], [1.0, 1.5])


def test_show_prints_canonical_form_and_clauses(capsys):
    assert main(["stl", "show", str(PAPER_FORMULA)]) == EXIT_OK
    out = capsys.readouterr().out
    assert "signals (17)" in out and "17 clauses" in out
    assert "[7] G(crowd_count >= 3.0 | min_clearance >= 0.6)" in out


def test_console_script_help_lists_subcommands():
    result = subprocess.run(
        [sys.executable, "-m", "evoplan_gym.cli", "stl", "--help"],
        cwd=Path(__file__).parents[1],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "check" in result.stdout and "show" in result.stdout


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        (
            "t.csv",
            "speed,min_clearance\n1.0,abc\n",
            "t.csv:2: column 'min_clearance': 'abc' is not a number",
        ),
        ("t.csv", "speed,min_clearance\n1.0\n", "t.csv:2: 1 fields, but the header has 2"),
        ("t.csv", "speed\n", "no samples below the header"),
        ("t.csv", "speed\nnan\n", "is NaN"),
        ("t.txt", "speed\n1\n", "unknown trace format '.txt'"),
    ],
)
def test_trace_file_errors_name_file_and_line(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(TraceFileError) as error:
        load_traces(path)
    assert message in str(error.value)


def test_npz_traces_single_and_batched(tmp_path):
    single = tmp_path / "one.npz"
    np.savez(single, speed=np.arange(4.0), gap=np.ones(4))
    (trace,) = load_traces(single)
    assert trace.trace_id == "0" and trace.length == 4
    np.testing.assert_array_equal(trace.signals["speed"], np.arange(4.0))
    ragged = tmp_path / "bad.npz"
    np.savez(ragged, speed=np.zeros((2, 4)), gap=np.zeros((2, 5)))
    with pytest.raises(TraceFileError, match=r"speed \(2, 4\), gap \(2, 5\)"):
        load_traces(ragged)
