"""Heuristic search and the IPC domains: the FF evaluation agrees with the layered relaxed
planner, and classical IPC problems (committed under benchmarks/ipc) are solved with plans
unified-planning's validator accepts, with no domain-specific code."""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from evoplan_gym.planner.grounding import GroundedTask
from evoplan_gym.planner.pddl import load_problem
from evoplan_gym.planner.planbench import find_instances
from evoplan_gym.planner.relaxed import RelaxedPlanner
from evoplan_gym.planner.search import applicable_actions
from evoplan_gym.planner.solve import solve_files
from evoplan_gym.planner.validator import reference_verdict
from tests.helpers.planner_domains import LOGISTICS_DOMAIN, logistics_problem, write_pair

IPC = Path(__file__).resolve().parents[2] / "benchmarks" / "ipc"


def test_ff_evaluation_agrees_with_the_layered_relaxed_planner(tmp_path):
    rng = random.Random(4)
    problem = load_problem(*write_pair(tmp_path, LOGISTICS_DOMAIN, logistics_problem(rng)))
    task = GroundedTask.from_problem(problem)
    relaxed = RelaxedPlanner(task)
    state = task.initial_state
    for _ in range(60):
        h, helpful = relaxed.evaluate(state)
        assert (h == float("inf")) == (relaxed.distance(state) == float("inf"))
        applicable = set(applicable_actions(task, state))
        assert set(helpful) <= applicable and (h == 0) == task.is_goal(state)
        state = task.apply(state, task.actions[rng.choice(sorted(applicable))])


@pytest.mark.parametrize("domain", ["gripper", "logistics00", "depot", "satellite", "grid"])
def test_first_ipc_problem_of_each_domain_is_solved_and_validated(domain):
    pairs = find_instances(IPC / domain)
    assert len(pairs) == 5
    domain_file, problem_file = pairs[0]
    run = solve_files(domain_file, problem_file)
    assert run.solved and run.result is not None
    assert reference_verdict(run.problem, run.result.best.result.steps)


def test_finds_domain_problem_pairs_as_ipc_collections_ship_them(tmp_path):
    for name in ("p01", "p02"):
        (tmp_path / f"domain-{name}.pddl").write_text(LOGISTICS_DOMAIN)
        (tmp_path / f"{name}.pddl").write_text(logistics_problem(random.Random(name)))
    pairs = find_instances(tmp_path)
    assert [(d.name, p.name) for d, p in pairs] == [
        ("domain-p01.pddl", "p01.pddl"),
        ("domain-p02.pddl", "p02.pddl"),
    ]
