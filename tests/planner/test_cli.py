"""``evoplan plan``, ``evoplan planbench`` and ``evoplan blocksworld generate``: exit codes,
output files and messages."""

from __future__ import annotations

import json

import pytest

from evoplan_gym.cli import EXIT_BAD_INPUT, EXIT_OK, EXIT_VIOLATED, main
from evoplan_gym.planner.blocksworld import PLAIN, render_domain, write_instances
from evoplan_gym.planner.budget import EvolutionConfig
from evoplan_gym.planner.pddl import load_problem, read_plan
from evoplan_gym.planner.validator import reference_verdict
from tests.helpers.planner_domains import write_pair

EXIT_UNSOLVED = EXIT_VIOLATED  # 1 in both command groups
EXIT_UNSOLVABLE = 3

IMPOSSIBLE = """(define (problem nope)
(:domain blocksworld-4ops)
(:objects a b)
(:init (handempty) (ontable a) (ontable b) (clear a) (clear b))
(:goal (and (on a b) (on b a))))
"""

TWO_ON_ONE = """(define (problem t) (:domain blocksworld-4ops) (:objects a b)
(:init (handempty) (ontable a) (on b a) (clear b))
(:goal (and (on a b))))
"""


@pytest.fixture
def generated(tmp_path):
    folder = tmp_path / "bw"
    assert main(["blocksworld", "generate", str(folder), "--blocks", "4-6", "--count", "3",
                 "--seed", "1"]) == EXIT_OK  # fmt: skip
    return folder


def test_plan_writes_a_valid_plan_and_a_trace(generated, tmp_path, capsys):
    out, trace = tmp_path / "plan.txt", tmp_path / "trace.jsonl"
    domain, problem = generated / "domain.pddl", generated / "instance-3.pddl"
    code = main(["plan", str(domain), str(problem), "--out", str(out), "--trace", str(trace)])
    assert code == EXIT_OK and "solved in" in capsys.readouterr().out
    assert reference_verdict(load_problem(domain, problem), read_plan(out))
    assert trace.read_text().count("\n") >= 1


def test_unsolvable_problem_exits_3_with_its_proof(tmp_path, capsys):
    domain, problem = write_pair(tmp_path, render_domain(PLAIN), IMPOSSIBLE)
    out = tmp_path / "plan.txt"
    code = main(["plan", str(domain), str(problem), "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == EXIT_UNSOLVABLE and not out.exists()
    assert "unsolvable: goal facts" in printed and "h² mutex" in printed


def test_budget_exhausted_exits_1_with_the_best_prefix(tmp_path, capsys):
    write_instances(tmp_path / "bw", "plain", [14], count=1, seed=3)
    out = tmp_path / "plan.txt"
    folder = tmp_path / "bw"
    code = main(["plan", str(folder / "domain.pddl"), str(folder / "instance-1.pddl"),
                 "--out", str(out), "--max-iterations", "1", "--seed", "2"])  # fmt: skip
    printed = capsys.readouterr().out
    assert code == EXIT_UNSOLVED and not out.exists()
    assert "budget exhausted" in printed and "best validated prefix" in printed


def test_budget_flag_defaults_come_from_evolution_config(capsys):
    with pytest.raises(SystemExit):
        main(["plan", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    defaults = EvolutionConfig()
    assert f"({defaults.max_iterations})" in text and f"({defaults.time_limit_s:g})" in text


def test_bad_pddl_exits_2_naming_the_file(generated, tmp_path, capsys):
    broken = tmp_path / "broken.pddl"
    broken.write_text((generated / "instance-1.pddl").read_text().replace("(:init", "(:init (", 1))
    code = main(["plan", str(generated / "domain.pddl"), str(broken), "--out", str(tmp_path / "p")])
    assert code == EXIT_BAD_INPUT and str(broken) in capsys.readouterr().err


def test_llm_without_a_server_is_bad_input(generated, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("OPENAI_BASE_URL", raising=False)
    code = main(["plan", str(generated / "domain.pddl"), str(generated / "instance-1.pddl"),
                 "--out", str(tmp_path / "p"), "--llm"])  # fmt: skip
    assert code == EXIT_BAD_INPUT and "OPENAI_BASE_URL" in capsys.readouterr().err


def test_planbench_reports_both_planners_on_the_same_instances(generated, tmp_path, capsys):
    report = tmp_path / "report.json"
    code = main(["planbench", "--variant", "plain", str(generated), "--json", str(report)])
    printed = capsys.readouterr().out
    assert code == EXIT_OK
    assert "evoplan" in printed and "fast-downward" in printed and "ratio" in printed
    results = json.loads(report.read_text())["results"]
    assert sorted((r["planner"], r["instance"]) for r in results) == sorted(
        (p, f"instance-{k}.pddl") for p in ("evoplan", "fast-downward") for k in (1, 2, 3)
    )
    assert all(r["solved"] and r["seconds"] > 0 for r in results)


def test_planbench_on_a_folder_without_instances_is_bad_input(tmp_path, capsys):
    code = main(["planbench", "--variant", "plain", str(tmp_path), "--no-fast-downward"])
    assert code == EXIT_BAD_INPUT and "domain.pddl" in capsys.readouterr().err


def test_generate_rejects_bad_sizes(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["blocksworld", "generate", str(tmp_path), "--blocks", "four"])
    assert "--blocks 'four'" in capsys.readouterr().err


@pytest.mark.parametrize("command", [["plan"], ["planbench"], ["blocksworld", "generate"]])
def test_help_explains_the_command(command, capsys):
    with pytest.raises(SystemExit) as caught:
        main([*command, "--help"])
    assert caught.value.code == 0
    assert "Exit status" in capsys.readouterr().out or command[0] == "blocksworld"


def test_plan_reports_the_predicate_map_it_used(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("EVOPLAN_CACHE_DIR", str(tmp_path / "cache"))
    paths = write_instances(tmp_path / "mis", "misalignment", [4], count=1, seed=8)
    out = tmp_path / "plan.txt"
    code = main(["plan", str(tmp_path / "mis" / "domain.pddl"), str(paths[0]), "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == EXIT_OK and "goal vocabulary mapped (structural): on -> " in printed


def test_plan_with_llm_talks_to_the_configured_server(server, tmp_path, capsys, monkeypatch):
    url, replay = server
    monkeypatch.setenv("OPENAI_BASE_URL", url)
    monkeypatch.setenv("EVOPLAN_LLM_MODEL", "replay")
    domain, problem = write_pair(tmp_path, render_domain(PLAIN), TWO_ON_ONE)
    replay.replies = [(200, "```\n(unstack b a)\n(put-down b)\n(pick-up a)\n(stack a b)\n```", 0.0)]
    out = tmp_path / "plan.txt"
    code = main(["plan", str(domain), str(problem), "--out", str(out), "--llm"])
    printed = capsys.readouterr().out
    assert code == EXIT_OK and f"{replay.usage_sent} LLM tokens" in printed
    assert [str(s) for s in read_plan(out)] == ["(unstack b a)", "(put-down b)", "(pick-up a)",
                                                "(stack a b)"]  # fmt: skip
