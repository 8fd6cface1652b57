"""The verification cascade: ordered stages that score a plan and stop at the first failure.

Each stage returns a verdict, a score in [0, 1] and feedback text; the feedback of the stage that
failed is what the proposer is conditioned on next. The default stages are

1. ``syntax``: every line is ``(action arg ...)`` naming an action, objects and types of the task;
2. ``simulation``: every step's preconditions hold (VAL repair advice otherwise);
3. ``goal``: the final state satisfies the goal;

and :class:`STLStage` appends a check of a continuous trace predicted from the plan (the
Factory env provides that prediction) against an STL formula.

The cascade's score is ``(stages passed + score of the failing stage) / number of stages``, so any
candidate that gets further down the cascade outranks one that stops earlier.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from evoplan_gym.planner.grounding import GroundAction, GroundedTask
from evoplan_gym.planner.pddl import PlanStep, PlanSyntaxError, parse_plan_text
from evoplan_gym.planner.validator import (
    PlanResolutionError,
    ValidationReport,
    resolve_steps,
    validate,
)
from evoplan_gym.stl import Formula, clause_robustness, conjuncts, parse

__all__ = [
    "Cascade",
    "CascadeResult",
    "GoalStage",
    "PlanContext",
    "STLStage",
    "SimulationStage",
    "Stage",
    "StageResult",
    "SyntaxStage",
]


@dataclass(frozen=True)
class StageResult:
    """One stage's verdict on a candidate."""

    stage: str
    passed: bool
    score: float
    feedback: str


@dataclass
class PlanContext:
    """What the stages share about one candidate: earlier stages fill in what later ones read."""

    task: GroundedTask
    plan: str | Sequence[PlanStep]
    steps: list[PlanStep] = field(default_factory=list)
    actions: list[GroundAction] = field(default_factory=list)
    report: ValidationReport | None = None


class Stage(Protocol):
    """A cascade stage: reads the context, may add to it, returns its result."""

    name: str

    def __call__(self, context: PlanContext) -> StageResult: ...


class SyntaxStage:
    """Plan text to ground actions; fails on the first unreadable or unknown step."""

    name = "syntax"

    def __call__(self, context: PlanContext) -> StageResult:
        try:
            if isinstance(context.plan, str):
                context.steps = parse_plan_text(context.plan)
            else:
                context.steps = list(context.plan)
            context.actions = resolve_steps(context.task, context.steps)
        except PlanSyntaxError as error:
            return StageResult(self.name, False, 0.0, str(error))
        except PlanResolutionError as error:
            return StageResult(
                self.name, False, (error.number - 1) / len(context.steps), str(error)
            )
        return StageResult(self.name, True, 1.0, "")


class SimulationStage:
    """VAL-style execution from the initial state; score is the validated fraction."""

    name = "simulation"

    def __init__(self, every_failure: bool = False) -> None:
        self.every_failure = every_failure

    def __call__(self, context: PlanContext) -> StageResult:
        report = validate(context.task, context.actions, every_failure=self.every_failure)
        context.report = report
        feedback = "" if report.executable else report.text
        return StageResult(self.name, report.executable, report.validated_fraction, feedback)


class GoalStage:
    """Goal check on the final state; score is the fraction of goal facts reached."""

    name = "goal"

    def __call__(self, context: PlanContext) -> StageResult:
        report = context.report
        if report is None:
            raise RuntimeError("the goal stage needs the simulation stage before it")
        feedback = "" if report.valid else report.text
        return StageResult(self.name, report.valid, report.goal_fraction, feedback)


class STLStage:
    """The plan's predicted continuous trace must satisfy an STL formula at sample 0.

    :param trace_of: maps a plan's steps to its predicted signals, ``{name: (T,) array}``.
    :param formula: the constraint, as a formula or its text.

    Score: 1 when satisfied, else ``1 / (1 + |robustness|)``; the feedback names the binding
    clause, the one with the least robustness.
    """

    name = "stl"

    def __init__(
        self,
        trace_of: Callable[[Sequence[PlanStep]], Mapping[str, ArrayLike]],
        formula: Formula | str,
    ) -> None:
        self.trace_of = trace_of
        self.formula = parse(formula) if isinstance(formula, str) else formula

    def __call__(self, context: PlanContext) -> StageResult:
        signals = self.trace_of(context.steps)
        self.formula.require_signals(signals, where="the plan's predicted trace")
        per_clause = np.atleast_1d(clause_robustness(self.formula, signals, 0))
        rho = float(per_clause.min())
        if rho >= 0:
            return StageResult(self.name, True, 1.0, "")
        binding = int(np.argmin(per_clause))
        clause = conjuncts(self.formula)[binding]
        feedback = (
            f"The plan's predicted trace violates the STL constraint: robustness {rho:.4g}, "
            f"binding clause [{binding}] {clause}"
        )
        return StageResult(self.name, False, 1.0 / (1.0 + abs(rho)), feedback)


@dataclass(frozen=True)
class CascadeResult:
    """The cascade's verdict on a candidate: each stage run, and what they found."""

    stages: tuple[StageResult, ...]
    n_stages: int
    steps: tuple[PlanStep, ...]
    actions: tuple[GroundAction, ...]
    report: ValidationReport | None

    @property
    def passed(self) -> bool:
        return len(self.stages) == self.n_stages and all(s.passed for s in self.stages)

    @property
    def score(self) -> float:
        passed = sum(s.passed for s in self.stages)
        partial = 0.0 if self.passed else self.stages[-1].score
        return (passed + partial) / self.n_stages

    @property
    def failed_stage(self) -> str | None:
        return None if self.passed else self.stages[-1].stage

    @property
    def feedback(self) -> str:
        """The failing stage's feedback ("" when every stage passed)."""
        return "" if self.passed else self.stages[-1].feedback


class Cascade:
    """Ordered, short-circuiting stages; default syntax, simulation, goal.

    :param task: the grounded problem every candidate is checked against.
    :param stages: replaces the default stages (pass them all, in order).
    :param extra_stages: appended after the defaults, e.g. ``[STLStage(...)]``.
    """

    def __init__(
        self,
        task: GroundedTask,
        stages: Sequence[Stage] | None = None,
        extra_stages: Sequence[Stage] = (),
    ) -> None:
        self.task = task
        base: list[Stage] = (
            list(stages) if stages is not None else [SyntaxStage(), SimulationStage(), GoalStage()]
        )
        self.stages = base + list(extra_stages)

    def evaluate(self, plan: str | Sequence[PlanStep]) -> CascadeResult:
        """Run the stages on ``plan`` (text, or steps) until one fails."""
        context = PlanContext(self.task, plan)
        results = []
        for stage in self.stages:
            result = stage(context)
            results.append(result)
            if not result.passed:
                break
        return CascadeResult(
            stages=tuple(results),
            n_stages=len(self.stages),
            steps=tuple(context.steps),
            actions=tuple(context.actions),
            report=context.report,
        )
