"""The evolutionary loop: propose, verify, keep the elites, until a plan passes every stage.

A population of scored candidates; each iteration picks a parent by tournament, asks the
proposer for a child conditioned on the parent's feedback, scores the child with the cascade and
keeps the best ``population_size`` distinct candidates (elitism: the best is never lost). It stops
at the first candidate that passes the whole cascade, or when the iteration or time budget runs
out. Every iteration is logged (validated fraction |π_valid|/|π|, edits, tokens, time) and the
log can be written as JSON Lines.

Candidates are ranked by a key the caller supplies; :func:`prefix_progress` is the default the
planner uses: first whether the cascade passed, then how close the *validated prefix* gets to the
goal (relaxed-plan distance of the state it reaches), then the cascade score. So elitism makes
the validated prefix grow toward the goal, and a child that only appends unverified steps ties
with its parent instead of losing to it.
"""

from __future__ import annotations

import dataclasses
import json
import os
import random
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.llm import TokenUsage
from evoplan_gym.planner.budget import EvolutionConfig
from evoplan_gym.planner.cascade import Cascade, CascadeResult
from evoplan_gym.planner.grounding import GroundAction
from evoplan_gym.planner.pddl import PlanStep
from evoplan_gym.planner.proposer import Proposal, Proposer
from evoplan_gym.planner.relaxed import RelaxedPlanner
from evoplan_gym.planner.shorten import improve_plan, shorten_plan

__all__ = [
    "Candidate",
    "EvolutionConfig",
    "EvolutionResult",
    "IterationLog",
    "Rank",
    "evolve",
    "prefix_progress",
]

Rank = Callable[[CascadeResult], tuple[float, ...]]


@dataclass(frozen=True)
class Candidate:
    """A scored plan in the population."""

    id: int
    parent: int | None
    iteration: int
    result: CascadeResult
    edits: tuple[str, ...]
    rank: tuple[float, ...]


@dataclass(frozen=True)
class IterationLog:
    """One iteration: the child proposed, how far it verified, and what it cost."""

    iteration: int
    candidate: int
    parent: int | None
    steps: int
    validated_prefix: int
    validated_fraction: float
    score: float
    failed_stage: str | None
    edits: tuple[str, ...]
    prompt_tokens: int
    completion_tokens: int
    elapsed_s: float
    best_validated_prefix: int
    best_score: float
    best_rank: tuple[float, ...]

    def as_json(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class EvolutionResult:
    """The loop's outcome: the best candidate (the valid plan when ``solved``) and the log."""

    solved: bool
    best: Candidate
    iterations: int
    elapsed_s: float
    usage: TokenUsage
    log: list[IterationLog] = field(repr=False)


def prefix_progress(relaxed: RelaxedPlanner) -> Rank:
    """Rank by (passed, -relaxed distance to the goal after the validated prefix, score)."""

    def rank(result: CascadeResult) -> tuple[float, ...]:
        report = result.report
        distance = relaxed.distance(report.prefix_state) if report else float("inf")
        return (float(result.passed), -distance, result.score)

    return rank


def _shortened(
    cascade: Cascade, best: Candidate, seconds: float, anytime_seed: int | None = None
) -> Candidate:
    """``best`` after :func:`shorten_plan` (or, given a seed, :func:`improve_plan`), every edit
    re-checked by the whole cascade."""

    def accept(actions: Sequence[GroundAction]) -> bool:
        return cascade.evaluate([PlanStep(a.schema, a.args) for a in actions]).passed

    if anytime_seed is None:
        actions, edits = shorten_plan(cascade.task, best.result.actions, accept=accept,
                                      time_limit_s=seconds)  # fmt: skip
    else:
        actions, edits = improve_plan(cascade.task, best.result.actions, accept=accept,
                                      time_limit_s=seconds, seed=anytime_seed)  # fmt: skip
    if not edits:
        return best
    result = cascade.evaluate([PlanStep(a.schema, a.args) for a in actions])
    return dataclasses.replace(best, result=result, edits=best.edits + tuple(edits))


def _validated_prefix(result: CascadeResult) -> int:
    return result.report.validated_prefix if result.report else 0


def evolve(
    cascade: Cascade,
    proposer: Proposer,
    *,
    config: EvolutionConfig | None = None,
    rank: Rank | None = None,
    trace_path: str | os.PathLike[str] | None = None,
) -> EvolutionResult:
    """Run the loop; see the module docstring. ``trace_path`` gets one JSON line per iteration."""
    config = config or EvolutionConfig()
    rank = rank or (lambda result: (float(result.passed), result.score))
    rng = random.Random(config.seed)
    start = time.perf_counter()
    usage = TokenUsage()
    log: list[IterationLog] = []
    population: list[Candidate] = []
    seen: set[object] = set()
    picks: dict[int, int] = {}  # candidate id -> times chosen as a parent
    best: Candidate | None = None

    def standing(candidate: Candidate) -> tuple[float, ...]:
        """The rank, aged by how often the candidate was already a parent."""
        verdict, first, *rest = candidate.rank
        return (verdict, first - config.age_penalty * picks.get(candidate.id, 0), *rest)

    def admit(proposal: Proposal, parent: Candidate | None, iteration: int) -> Candidate:
        nonlocal usage, best
        usage += proposal.usage
        result = cascade.evaluate(proposal.plan)
        child = Candidate(
            id=iteration,
            parent=parent.id if parent else None,
            iteration=iteration,
            result=result,
            edits=proposal.edits,
            rank=(*rank(result), iteration),  # ties: the newer candidate, to drift on plateaus
        )
        if best is None or child.rank > best.rank:
            best = child
        # Distinct by where the validated prefix leads: plans that only differ in unverified
        # steps would otherwise crowd every other line of search out of the population.
        key = (result.report.prefix_state,) if result.report else result.steps
        if key not in seen:
            seen.add(key)
            population.append(child)
            population.sort(key=standing, reverse=True)
            del population[config.population_size :]
        report = result.report
        log.append(
            IterationLog(
                iteration=iteration,
                candidate=child.id,
                parent=child.parent,
                steps=len(result.steps),
                validated_prefix=_validated_prefix(result),
                validated_fraction=report.validated_fraction if report else 0.0,
                score=result.score,
                failed_stage=result.failed_stage,
                edits=proposal.edits,
                prompt_tokens=proposal.usage.prompt_tokens,
                completion_tokens=proposal.usage.completion_tokens,
                elapsed_s=time.perf_counter() - start,
                best_validated_prefix=_validated_prefix(best.result),
                best_score=best.result.score,
                best_rank=best.rank,
            )
        )
        return child

    try:
        child = admit(proposer.initial(), None, 0)
        iteration = 0
        while not child.result.passed and iteration < config.max_iterations:
            if time.perf_counter() - start > config.time_limit_s:
                break
            iteration += 1
            drawn = rng.sample(population, min(config.tournament_size, len(population)))
            parent = max(drawn, key=standing)
            picks[parent.id] = picks.get(parent.id, 0) + 1
            child = admit(proposer.propose(parent.result), parent, iteration)
    finally:
        if trace_path is not None:
            atomic_write(trace_path, "".join(json.dumps(e.as_json()) + "\n" for e in log))
    assert best is not None
    if best.result.passed and config.improve_s > 0:
        best = _shortened(cascade, best, config.improve_s)
    if best.result.passed and config.anytime_s > 0:
        best = _shortened(cascade, best, config.anytime_s, anytime_seed=config.seed)
    return EvolutionResult(
        solved=best.result.passed,
        best=best,
        iterations=iteration,
        elapsed_s=time.perf_counter() - start,
        usage=usage,
        log=log,
    )
