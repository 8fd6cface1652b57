"""Unsolvability: cheap proofs, told apart from an exhausted budget, never for a solvable task."""

from __future__ import annotations

import random

import pytest

from evoplan_gym.planner.blocksworld import PLAIN, render_domain, write_instances
from evoplan_gym.planner.evolution import EvolutionConfig
from evoplan_gym.planner.grounding import GroundedTask
from evoplan_gym.planner.pddl import load_problem
from evoplan_gym.planner.relaxed import RelaxedPlanner
from evoplan_gym.planner.search import greedy_search
from evoplan_gym.planner.solve import solve_files
from evoplan_gym.planner.unsolvable import prove_unsolvable
from tests.helpers.planner_domains import LAMPS_DOMAIN, write_pair

BLOCKS = (
    "(:objects a b c)\n(:init (handempty) (ontable a) (ontable b) (ontable c) (clear a) (clear b)"
    " (clear c))"
)


def _blocks(goal: str) -> str:
    return f"(define (problem p)\n(:domain blocksworld-4ops)\n{BLOCKS}\n(:goal (and {goal})))\n"


@pytest.mark.parametrize(
    ("goal", "reason"),
    [
        ("(on a b) (on b a)", "h² mutex"),
        ("(holding a) (handempty)", "h² mutex"),
        ("(on a b) (on c b)", "h² mutex"),
    ],
)
def test_mutually_exclusive_goals_are_proven_at_once(tmp_path, goal, reason):
    run = solve_files(*write_pair(tmp_path, render_domain(PLAIN), _blocks(goal)))
    assert run.result is None and run.unsolvable is not None and reason in run.unsolvable


def test_a_goal_fact_no_action_adds(tmp_path):
    domain = render_domain(PLAIN).replace("(:predicates", "(:predicates (painted ?x)")
    run = solve_files(*write_pair(tmp_path, domain, _blocks("(on a b) (painted a)")))
    assert run.unsolvable == "goal fact (painted a) is false initially and no action adds it"


def test_exhaustive_search_proves_what_pairs_cannot(tmp_path):
    # three blocks in a cycle: every pair is reachable together, the triple never is
    run = solve_files(
        *write_pair(tmp_path, render_domain(PLAIN), _blocks("(on a b) (on b c) (on c a)"))
    )
    assert run.result is None and run.unsolvable is not None
    assert run.unsolvable.startswith("exhaustive search: all")


def test_no_proof_for_solvable_tasks(tmp_path):
    for path in write_instances(tmp_path / "bw", "plain", [3, 4, 6], count=6, seed=2):
        task = GroundedTask.from_problem(load_problem(tmp_path / "bw" / "domain.pddl", path))
        assert prove_unsolvable(task) is None, path.name


def test_exhausting_a_solvable_search_space_finds_the_goal(tmp_path):
    rng = random.Random(0)
    problem = """(define (problem lamps-1) (:domain lamps)
      (:objects l1 l2 l3 - lamp r1 r2 - room)
      (:init (at r1) (in l1 r1) (in l2 r2) (in l3 r2) (wired l2 l3))
      (:goal (and (lit l1) (lit l2) (lit l3) (at r1))))"""
    task = GroundedTask.from_problem(load_problem(*write_pair(tmp_path, LAMPS_DOMAIN, problem)))
    found = greedy_search(task, RelaxedPlanner(task), task.initial_state, max_expansions=10**4,
                          rng=rng)  # fmt: skip
    assert found.reached and not found.exhausted


def test_budget_exhausted_is_not_unsolvable(tmp_path):
    paths = write_instances(tmp_path / "bw", "plain", [14], count=1, seed=3)
    config = EvolutionConfig(max_iterations=1, seed=2, improve_s=0)
    run = solve_files(tmp_path / "bw" / "domain.pddl", paths[0], config=config)
    assert run.result is not None and not run.result.solved and run.unsolvable is None
