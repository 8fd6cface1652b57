"""The evolutionary loop: stops at the first valid plan or the budget, keeps its elites,
logs every iteration to JSON Lines, and is deterministic given a seed."""

from __future__ import annotations

import json

import pytest

from evoplan_gym.planner.blocksworld import PLAIN, render_domain, write_instances
from evoplan_gym.planner.cascade import Cascade
from evoplan_gym.planner.evolution import EvolutionConfig, evolve, prefix_progress
from evoplan_gym.planner.grounding import GroundedTask
from evoplan_gym.planner.pddl import load_problem
from evoplan_gym.planner.relaxed import RelaxedPlanner
from evoplan_gym.planner.solve import solve_files
from evoplan_gym.planner.symbolic_proposer import SymbolicProposer
from tests.helpers.planner_domains import write_pair

IMPOSSIBLE = """(define (problem nope)
(:domain blocksworld-4ops)
(:objects a b)
(:init (handempty) (ontable a) (ontable b) (clear a) (clear b))
(:goal (and (on a b) (on b a))))
"""


@pytest.fixture(scope="module")
def instance(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bw")
    paths = write_instances(folder, "plain", [9], count=1, seed=3)
    return folder / "domain.pddl", paths[0]


def test_trace_logs_every_iteration(instance, tmp_path):
    trace = tmp_path / "trace.jsonl"
    run = solve_files(*instance, trace_path=trace)
    lines = [json.loads(line) for line in trace.read_text().splitlines()]
    assert run.result.solved and len(lines) == run.result.iterations + 1 == len(run.result.log)
    assert {"iteration", "validated_fraction", "edits", "prompt_tokens", "completion_tokens",
            "elapsed_s", "best_validated_prefix"} <= set(lines[0])  # fmt: skip
    assert lines[-1]["validated_fraction"] == 1.0 and lines[-1]["failed_stage"] is None
    assert all(0.0 <= line["validated_fraction"] <= 1.0 for line in lines)
    assert [line["elapsed_s"] for line in lines] == sorted(line["elapsed_s"] for line in lines)
    assert all(line["edits"] for line in lines[1:])  # every child says what it changed


def test_same_seed_same_plan_other_seed_other_search(instance):
    first, again = (solve_files(*instance, config=EvolutionConfig(seed=4)) for _ in range(2))
    other = solve_files(*instance, config=EvolutionConfig(seed=5))
    assert first.result.best.result.steps == again.result.best.result.steps
    assert [e.edits for e in first.result.log] == [e.edits for e in again.result.log]
    assert [e.edits for e in first.result.log] != [e.edits for e in other.result.log]


def test_elitism_never_loses_the_best(instance):
    log = solve_files(*instance, config=EvolutionConfig(seed=1)).result.log
    best = [entry.best_rank for entry in log]
    assert best == sorted(best) and best[-1][0] == 1.0  # never worse, ends valid


def test_stops_at_the_budget_with_the_best_candidate(tmp_path):
    task = GroundedTask.from_problem(
        load_problem(*write_pair(tmp_path, render_domain(PLAIN), IMPOSSIBLE))
    )
    relaxed = RelaxedPlanner(task)
    result = evolve(
        Cascade(task),
        SymbolicProposer(task, seed=0, relaxed=relaxed),
        config=EvolutionConfig(max_iterations=40),
        rank=prefix_progress(relaxed),
    )
    assert not result.solved and result.iterations == 40 and len(result.log) == 41
    assert result.best.result.failed_stage in {"simulation", "goal"}
    assert result.best.rank == max(c.rank for c in [result.best])


@pytest.mark.parametrize(
    ("field", "value"), [("population_size", 0), ("max_iterations", 0), ("time_limit_s", 0.0)]
)
def test_config_rejects_empty_budgets(field, value):
    with pytest.raises(ValueError, match=field):
        EvolutionConfig(**{field: value})
