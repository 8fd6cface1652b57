"""The cascade: stages in order, short-circuiting, each with a verdict, a score and feedback."""

from __future__ import annotations

import random
from collections.abc import Sequence

import numpy as np
import pytest

from evoplan_gym.planner.blocksworld import PLAIN, generate_problem, render_domain
from evoplan_gym.planner.cascade import Cascade, PlanContext, StageResult, STLStage
from evoplan_gym.planner.grounding import GroundedTask
from evoplan_gym.planner.pddl import PlanStep, load_problem
from tests.helpers.planner_domains import write_pair

PROBLEM = """(define (problem two)
(:domain blocksworld-4ops)
(:objects a b)
(:init (handempty) (ontable a) (ontable b) (clear a) (clear b))
(:goal (and (on a b))))
"""
SOLUTION = "(pick-up a)\n(stack a b)"


@pytest.fixture
def task(tmp_path) -> GroundedTask:
    return GroundedTask.from_problem(
        load_problem(*write_pair(tmp_path, render_domain(PLAIN), PROBLEM))
    )


def test_valid_plan_passes_every_stage(task):
    result = Cascade(task).evaluate(SOLUTION)
    assert result.passed and result.score == 1.0 and result.feedback == ""
    assert [s.stage for s in result.stages] == ["syntax", "simulation", "goal"]
    assert result.steps == (PlanStep("pick-up", ("a",)), PlanStep("stack", ("a", "b")))


@pytest.mark.parametrize(
    ("plan", "stage", "feedback"),
    [
        ("(pick-up a)\n(fly a)", "syntax", "step 2 (fly a): no action 'fly'"),
        ("pick-up a", "syntax", "cannot read 'pick-up a'"),
        ("(stack a b)", "simulation", "(stack a b) has an unsatisfied precondition at time 1"),
        ("(pick-up a)", "goal", "The goal is not satisfied\n(Set (on a b) to true)"),
    ],
)
def test_stops_at_the_first_failing_stage(task, plan, stage, feedback):
    result = Cascade(task).evaluate(plan)
    assert not result.passed and result.failed_stage == stage
    assert result.stages[-1].stage == stage and len(result.stages) == 1 + [
        "syntax",
        "simulation",
        "goal",
    ].index(stage)
    assert feedback in result.feedback


def test_score_grows_down_the_cascade(task):
    scores = [
        Cascade(task).evaluate(p).score for p in ["(fly a)", "(stack a b)", "(pick-up a)", SOLUTION]
    ]
    assert scores == sorted(scores) and len(set(scores)) == 4
    assert all(0.0 <= s <= 1.0 for s in scores)


def _height_trace(steps: Sequence[PlanStep]) -> dict[str, np.ndarray]:
    """A made-up continuous signal: the gripper's height, raised by each stack."""
    height = np.cumsum([1.0 if s.action == "stack" else 0.2 for s in steps] or [0.0])
    return {"height": height}


def test_stl_stage_runs_last_and_names_the_binding_clause(task):
    calls: list[int] = []

    def trace_of(steps: Sequence[PlanStep]) -> dict[str, np.ndarray]:
        calls.append(len(steps))
        return _height_trace(steps)

    strict = Cascade(task, extra_stages=[STLStage(trace_of, "G(height <= 1) & F(height >= 0)")])
    result = strict.evaluate(SOLUTION)
    assert not result.passed and result.failed_stage == "stl"
    assert "binding clause [0] G(height <= 1.0)" in result.feedback
    assert result.stages[-1].score == pytest.approx(1 / (1 + 0.2))
    assert strict.evaluate("(stack a b)").failed_stage == "simulation"
    assert calls == [2]  # never called for a plan that failed earlier

    loose = Cascade(task, extra_stages=[STLStage(trace_of, "G(height <= 5)")])
    assert loose.evaluate(SOLUTION).passed


def test_custom_stage_order(task):
    class Always:
        name = "always"

        def __call__(self, context: PlanContext) -> StageResult:
            return StageResult(self.name, False, 0.25, "nope")

    result = Cascade(task, stages=[Always()]).evaluate(SOLUTION)
    assert result.failed_stage == "always" and result.score == 0.25 and result.feedback == "nope"


def test_generated_instances_give_a_report(tmp_path):
    domain, problem = write_pair(
        tmp_path, render_domain(PLAIN), generate_problem(6, random.Random(0), PLAIN, name="g")
    )
    result = Cascade(GroundedTask.from_problem(load_problem(domain, problem))).evaluate("")
    assert result.failed_stage == "goal" and result.report is not None
    assert result.report.validated_prefix == 0 and result.report.goal_fraction < 1
