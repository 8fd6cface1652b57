"""The VAL-style validator: VAL's repair-advice wording, the validated prefix, the score, and
verdicts cross-checked against unified-planning's SequentialPlanValidator on random plans."""

from __future__ import annotations

import random
from pathlib import Path

import pytest
from unified_planning.engines import ValidationResultStatus
from unified_planning.shortcuts import PlanValidator

from evoplan_gym.planner.blocksworld import MYSTERY, PLAIN, generate_problem, render_domain
from evoplan_gym.planner.grounding import GroundedTask
from evoplan_gym.planner.pddl import PlanStep, load_problem, parse_plan_text, to_sequential_plan
from evoplan_gym.planner.validator import (
    PlanResolutionError,
    resolve_steps,
    set_advice,
    validate,
)
from tests.helpers.planner_domains import (
    LAMPS_DOMAIN,
    LOGISTICS_DOMAIN,
    lamps_problem,
    logistics_problem,
    write_pair,
)

MYSTERY_PROBLEM = """(define (problem my)
(:domain mystery-4ops)
(:objects orange red)
(:init (harmony) (planet orange) (planet red) (province orange) (province red))
(:goal (and (craves orange red))))
"""


@pytest.fixture
def mystery(tmp_path: Path) -> GroundedTask:
    domain, problem = write_pair(tmp_path, render_domain(MYSTERY), MYSTERY_PROBLEM)
    return GroundedTask.from_problem(load_problem(domain, problem))


def check(task: GroundedTask, text: str, **kwargs: bool):
    return validate(task, resolve_steps(task, parse_plan_text(text)), **kwargs)


def test_unsatisfied_precondition_in_vals_words(mystery):
    # attack orange takes harmony; attacking red next lacks it at time 2
    report = check(mystery, "(attack orange)\n(attack red)")
    assert report.advice == (
        "(attack red) has an unsatisfied precondition at time 2\n(Set (harmony) to true)"
    )
    assert report.validated_prefix == 1 and not report.executable and not report.valid
    assert report.text.startswith(
        "Plan failed because of unsatisfied precondition in:\n(attack red) at time 2\n"
    )
    assert "Plan Repair Advice:" in report.text


def test_several_unsatisfied_preconditions_are_one_set_line_each(mystery):
    report = check(mystery, "(feast orange red)")
    assert report.advice == (
        "(feast orange red) has an unsatisfied precondition at time 1\n"
        "(Set (craves orange red) to true)"
    )
    report = check(mystery, "(attack orange)\n(feast red orange)")
    assert report.advice == (
        "(feast red orange) has an unsatisfied precondition at time 2\n"
        "(Follow each of:\n"
        "    (Set (craves red orange) to true)\n"
        "    and (Set (harmony) to true)\n"
        ")"
    )


def test_unmet_goal_in_vals_words(mystery):
    report = check(mystery, "(attack orange)\n(succumb orange)")
    assert report.executable and not report.valid
    assert report.advice == "The goal is not satisfied\n(Set (craves orange red) to true)"
    assert report.text.startswith("Plan executed successfully - checking goal\nGoal not satisfied")
    assert set_advice([("(a)", True), ("(b)", False)]).splitlines() == [
        "(Follow each of:",
        "    (Set (a) to true)",
        "    and (Set (b) to false)",
        ")",
    ]


def test_valid_plan_scores_one(mystery):
    report = check(mystery, "(attack orange)\n(overcome orange red)")
    assert report.valid and report.score == 1.0 and report.advice == ""
    assert report.validated_prefix == report.steps == 2


def test_every_failure_reports_each_failing_step(mystery):
    text = "(attack orange)\n(attack red)\n(attack orange)"
    first_only = check(mystery, text)
    every = check(mystery, text, every_failure=True)
    assert [f.time for f in first_only.failures] == [2]
    assert [f.time for f in every.failures] == [2, 3]
    assert every.validated_prefix == 1


def test_score_orders_failing_below_executable_below_valid(mystery):
    failing = check(mystery, "(attack orange)\n(attack red)")
    executable = check(mystery, "(attack orange)\n(succumb orange)")
    valid = check(mystery, "(attack orange)\n(overcome orange red)")
    assert 0 <= failing.score < 0.5 <= executable.score < 1.0 == valid.score
    assert failing.score == pytest.approx(0.5 * failing.validated_fraction)


def test_unknown_names_are_resolution_errors(mystery):
    with pytest.raises(PlanResolutionError, match=r"step 2 .*no action 'stack'"):
        resolve_steps(mystery, [PlanStep("attack", ("red",)), PlanStep("stack", ("a", "b"))])
    with pytest.raises(PlanResolutionError, match=r"1 arguments .*expected 2"):
        resolve_steps(mystery, [PlanStep("feast", ("red",))])
    with pytest.raises(PlanResolutionError, match="no object 'blue'"):
        resolve_steps(mystery, [PlanStep("attack", ("blue",))])


def _random_plan(task: GroundedTask, rng: random.Random, length: int) -> list[PlanStep]:
    """A random walk through applicable actions, then sometimes a corrupted step."""
    state, steps = task.initial_state, []
    for _ in range(length):
        options = [a for a in task.actions if task.applicable(state, a)]
        if not options:
            break
        action = rng.choice(options)
        state = task.apply(state, action)
        steps.append(PlanStep(action.schema, action.args))
    if steps and rng.random() < 0.6:
        action = rng.choice(task.actions)  # any ground action, usually inapplicable there
        steps.insert(rng.randrange(len(steps) + 1), PlanStep(action.schema, action.args))
    return steps


DOMAINS = {
    "blocksworld": (render_domain(PLAIN), lambda rng: generate_problem(5, rng, PLAIN, name="p")),
    "logistics": (LOGISTICS_DOMAIN, logistics_problem),
    "lamps": (LAMPS_DOMAIN, lamps_problem),
}


@pytest.mark.parametrize("name", sorted(DOMAINS))
def test_verdicts_agree_with_unified_planning(name, tmp_path):
    domain_text, generate = DOMAINS[name]
    rng = random.Random(7)
    agreed = {True: 0, False: 0}
    for k in range(6):
        domain, problem_path = write_pair(tmp_path / str(k), domain_text, generate(rng))
        problem = load_problem(domain, problem_path)
        task = GroundedTask.from_problem(problem)
        with PlanValidator(name="sequential_plan_validator") as reference:
            for _ in range(15):
                steps = _random_plan(task, rng, rng.randrange(0, 12))
                ours = validate(task, resolve_steps(task, steps))
                plan = to_sequential_plan(problem, steps)
                theirs = reference.validate(problem, plan)
                assert ours.valid == (theirs.status is ValidationResultStatus.VALID), steps
                if theirs.inapplicable_action is not None:
                    failing = next(
                        i for i, a in enumerate(plan.actions) if a is theirs.inapplicable_action
                    )
                    assert ours.failures[0].time == failing + 1
                    assert ours.validated_prefix == failing
                elif not ours.valid:
                    assert ours.executable and ours.unmet_goals
                agreed[ours.valid] += 1
    assert agreed[False] > 10  # the sample exercised rejections, and acceptances below
    if name != "logistics":  # random walks rarely deliver every package
        assert agreed[True] + agreed[False] == 90
