"""VAL-style plan validation with repair advice, on the grounded task.

The feedback is worded the way VAL's ``Validate -v`` words it, because that is the text LLM
planners (and PlanBench's prompts) are conditioned on::

    (attack orange) has an unsatisfied precondition at time 4
    (Set (harmony) to true)

and, when the plan runs but misses the goal::

    The goal is not satisfied
    (Follow each of:
        (Set (craves a b) to true)
        and (Set (craves b c) to true)
    )

Time is the 1-based plan step. Besides the verdict a report gives the validated prefix (how many
steps execute before the first failure) and a score in [0, 1]: ``0.5 * prefix / steps`` for a
plan that fails to execute, ``0.5 + 0.5 * goal_fraction`` for one that executes (goal fraction
measured in its final state), and 1 exactly for a valid plan.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import unified_planning.model as up_model
from unified_planning.engines import ValidationResultStatus
from unified_planning.shortcuts import PlanValidator

from evoplan_gym.planner.grounding import GroundAction, GroundedTask
from evoplan_gym.planner.pddl import PlanStep, to_sequential_plan

__all__ = [
    "PlanResolutionError",
    "StepFailure",
    "ValidationReport",
    "reference_verdict",
    "resolve_steps",
    "set_advice",
    "validate",
]

Fact = tuple[str, bool]  # fact text and the value it needs, e.g. ("(harmony)", True)


class PlanResolutionError(ValueError):
    """A plan step that names no ground action of the task; says which step and the fix."""

    def __init__(self, number: int, step: PlanStep, problem: str, expected: str) -> None:
        self.number, self.step, self.expected = number, step, expected
        super().__init__(f"step {number} {step}: {problem} (expected {expected})")


def set_advice(facts: Sequence[Fact]) -> str:
    """VAL's advice for making ``facts`` hold: one ``(Set ...)`` line per fact."""
    lines = [f"(Set {fact} to {'true' if value else 'false'})" for fact, value in facts]
    if len(lines) == 1:
        return lines[0]
    body = "\n".join(f"    {'and ' if i else ''}{line}" for i, line in enumerate(lines))
    return f"(Follow each of:\n{body}\n)"


@dataclass(frozen=True)
class StepFailure:
    """A step whose preconditions do not hold: 1-based time, the action, what was false."""

    time: int
    action: str
    unsatisfied: tuple[Fact, ...]

    @property
    def advice(self) -> str:
        return f"{self.action} has an unsatisfied precondition at time {self.time}\n" + set_advice(
            self.unsatisfied
        )


@dataclass(frozen=True)
class ValidationReport:
    """The outcome of simulating a plan from the initial state and checking the goal.

    :param steps: plan length.
    :param validated_prefix: steps that execute before the first failure (all when executable).
    :param failures: the first failing step, or with ``every_failure`` every one.
    :param unmet_goals: goal facts false after the plan (checked only for an executable plan).
    :param goal_fraction: fraction of goal facts true after the validated prefix.
    :param prefix_state: the state after the validated prefix, as the task's bitset.
    """

    steps: int
    validated_prefix: int
    failures: tuple[StepFailure, ...]
    unmet_goals: tuple[Fact, ...]
    goal_fraction: float
    prefix_state: int

    @property
    def executable(self) -> bool:
        return not self.failures

    @property
    def valid(self) -> bool:
        return not self.failures and not self.unmet_goals

    @property
    def validated_fraction(self) -> float:
        """|π_valid| / |π| (1 for the empty plan)."""
        return self.validated_prefix / self.steps if self.steps else 1.0

    @property
    def score(self) -> float:
        if not self.executable:
            return 0.5 * self.validated_fraction
        return 1.0 if self.valid else 0.5 + 0.5 * min(self.goal_fraction, 0.999)

    @property
    def advice(self) -> str:
        """VAL's "Plan Repair Advice" lines ("" for a valid plan)."""
        if self.failures:
            return "\n\n".join(failure.advice for failure in self.failures)
        if self.unmet_goals:
            return "The goal is not satisfied\n" + set_advice(self.unmet_goals)
        return ""

    @property
    def text(self) -> str:
        """The whole report as ``Validate -v`` prints it."""
        if self.failures:
            first = self.failures[0]
            head = (
                "Plan failed because of unsatisfied precondition in:\n"
                f"{first.action} at time {first.time}\n\nPlan failed to execute"
            )
        elif self.unmet_goals:
            head = "Plan executed successfully - checking goal\nGoal not satisfied"
        else:
            return (
                f"Plan executed successfully - checking goal\nPlan valid\nFinal value: {self.steps}"
            )
        return f"{head}\n\nPlan Repair Advice:\n\n{self.advice}"


def resolve_steps(task: GroundedTask, steps: Sequence[PlanStep]) -> list[GroundAction]:
    """The ground action of each step; the first unknown name, arity or type is an error.

    :raises PlanResolutionError: naming the step and what would be valid there.
    """
    resolved = []
    for number, step in enumerate(steps, start=1):
        if not task.has_schema(step.action):
            known = ", ".join(sorted(task.schema_actions))
            raise PlanResolutionError(number, step, f"no action {step.action!r}", f"one of {known}")
        arity = task.schema_arity(step.action)
        if len(step.args) != arity:
            raise PlanResolutionError(
                number, step, f"{len(step.args)} arguments", f"{arity} for {step.action}"
            )
        for position, obj in enumerate(step.args):
            if not task.has_object(obj):
                raise PlanResolutionError(
                    number, step, f"no object {obj!r}", "an object of the problem"
                )
            if not task.parameter_allows(step.action, position, obj):
                raise PlanResolutionError(
                    number,
                    step,
                    f"{obj!r} has the wrong type for argument {position + 1}",
                    "an object of the parameter's type",
                )
        resolved.append(task.lookup(step.action, step.args))
    return resolved


def validate(
    task: GroundedTask, actions: Sequence[GroundAction], *, every_failure: bool = False
) -> ValidationReport:
    """Simulate ``actions`` from the initial state; report the first failure (or each one).

    With ``every_failure`` a failing step is applied anyway, as VAL does when told to continue,
    so later failures are reported too; the validated prefix still ends at the first.
    """
    state = task.initial_state
    failures: list[StepFailure] = []
    prefix_state = state
    prefix = len(actions)
    for time, action in enumerate(actions, start=1):
        if not task.applicable(state, action):
            failures.append(StepFailure(time, action.text, tuple(task.unsatisfied(state, action))))
            if len(failures) == 1:
                prefix, prefix_state = time - 1, state
            if not every_failure:
                break
        state = task.apply(state, action)
    if not failures:
        prefix_state = state
    goals = (task.goal_pos | task.goal_neg).bit_count()
    missing = task.unmet_goals(prefix_state)
    return ValidationReport(
        steps=len(actions),
        validated_prefix=prefix,
        failures=tuple(failures),
        unmet_goals=() if failures else tuple(missing),
        goal_fraction=1.0 - len(missing) / goals if goals else 1.0,
        prefix_state=prefix_state,
    )


def reference_verdict(problem: up_model.Problem, steps: Sequence[PlanStep]) -> bool:
    """unified-planning's ``SequentialPlanValidator`` verdict: the reference ours is tested on."""
    plan = to_sequential_plan(problem, steps)
    with PlanValidator(name="sequential_plan_validator") as validator:
        return validator.validate(problem, plan).status is ValidationResultStatus.VALID
