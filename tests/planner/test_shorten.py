"""Plan post-optimisation: undo pairs, redundant actions and detours removed, each edit
re-validated, and the result accepted by unified-planning's validator."""

from __future__ import annotations

from pathlib import Path

import pytest

from evoplan_gym.planner.blocksworld import PLAIN, render_domain, write_instances
from evoplan_gym.planner.cascade import Cascade
from evoplan_gym.planner.evolution import EvolutionConfig
from evoplan_gym.planner.grounding import GroundedTask
from evoplan_gym.planner.pddl import load_problem, parse_plan_text
from evoplan_gym.planner.shorten import improve_plan, shorten_plan
from evoplan_gym.planner.solve import solve_files, solve_problem
from evoplan_gym.planner.validator import reference_verdict, resolve_steps
from tests.helpers.planner_domains import write_pair

FIVE = """(define (problem five)
(:domain blocksworld-4ops)
(:objects a b c d e)
(:init (handempty) (ontable e) (on a e) (clear a) (ontable b) (clear b) (ontable c) (clear c)
       (ontable d) (clear d))
(:goal (and (on b c) (on a e))))
"""
# (unstack a e) (put-down a) ... (pick-up a) (stack a e) is an undo pair around the real work,
# and (pick-up d) (put-down d) a detour that changes nothing.
VERBOSE = """(unstack a e)
(put-down a)
(pick-up d)
(put-down d)
(pick-up b)
(stack b c)
(pick-up a)
(stack a e)"""


@pytest.fixture
def problem(tmp_path):
    return load_problem(*write_pair(tmp_path, render_domain(PLAIN), FIVE))


def test_undo_pairs_and_detours_are_removed(problem):
    task = GroundedTask.from_problem(problem)
    plan = resolve_steps(task, parse_plan_text(VERBOSE))
    short, edits = shorten_plan(task, plan)
    steps = _steps(short)
    assert [a.text for a in short] == ["(pick-up b)", "(stack b c)"]
    assert edits and reference_verdict(problem, steps)


def test_every_edit_is_checked_by_the_acceptance_test(problem):
    task = GroundedTask.from_problem(problem)
    plan = resolve_steps(task, parse_plan_text(VERBOSE))
    cascade = Cascade(task)
    checked: list[int] = []

    def accept(actions) -> bool:  # e.g. an STL stage that forbids ever putting d down
        checked.append(len(actions))
        keeps_d = any(a.text == "(pick-up d)" for a in actions)
        return keeps_d and cascade.evaluate(_steps(actions)).passed

    short, _ = shorten_plan(task, plan, accept=accept)
    assert checked and any(a.text == "(pick-up d)" for a in short)
    assert len(short) < len(plan)


def _steps(actions):
    return parse_plan_text("\n".join(a.text for a in actions))


def test_the_loop_returns_shorter_plans_with_improvement_on(tmp_path):
    paths = write_instances(tmp_path / "bw", "plain", [9], count=2, seed=5)
    domain = tmp_path / "bw" / "domain.pddl"
    lengths = []
    for path in paths:
        raw = solve_files(domain, path, config=EvolutionConfig(improve_s=0))
        short = solve_files(domain, path, config=EvolutionConfig(improve_s=2.0))
        assert raw.result is not None and short.result is not None
        assert raw.solved and short.solved
        raw_steps, short_steps = raw.result.best.result.steps, short.result.best.result.steps
        assert len(short_steps) <= len(raw_steps)
        assert reference_verdict(short.problem, short_steps)
        lengths.append((len(raw_steps), len(short_steps)))
    assert sum(s for _, s in lengths) < sum(r for r, _ in lengths), lengths


def test_anytime_restarts_find_shorter_completions_deterministically():
    ipc = Path(__file__).resolve().parents[2] / "benchmarks" / "ipc" / "gripper"
    problem = load_problem(ipc / "domain.pddl", ipc / "prob03.pddl")
    task = GroundedTask.from_problem(problem)
    first = solve_problem(problem)
    assert first.result is not None and first.solved
    plan = first.result.best.result.actions
    improved, edits = improve_plan(task, plan, max_rounds=50, time_limit_s=60.0, seed=0)
    again, _ = improve_plan(task, plan, max_rounds=50, time_limit_s=60.0, seed=0)
    assert len(improved) < len(plan) and improved == again
    assert any(e.startswith("restart search after step") for e in edits)
    assert reference_verdict(problem, _steps(improved))
