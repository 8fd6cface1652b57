"""From PDDL files to a validated plan: load, ground, prove unsolvable or evolve a plan."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import unified_planning.model as up_model

from evoplan_gym.planner.cascade import Cascade
from evoplan_gym.planner.evolution import EvolutionConfig, EvolutionResult, evolve, prefix_progress
from evoplan_gym.planner.grounding import GroundedTask
from evoplan_gym.planner.pddl import load_problem
from evoplan_gym.planner.proposer import Proposer
from evoplan_gym.planner.relaxed import RelaxedPlanner
from evoplan_gym.planner.symbolic_proposer import SymbolicProposer
from evoplan_gym.planner.unsolvable import prove_unsolvable

__all__ = ["PlanningRun", "solve_files", "solve_problem"]


@dataclass(frozen=True)
class PlanningRun:
    """A solved, given-up or proven-unsolvable problem.

    :param result: the loop's result; ``None`` when the task was proven unsolvable before it.
    :param unsolvable: why no plan exists, when that was proven (before the loop, or after
        the loop spent its budget); ``None`` otherwise.
    """

    problem: up_model.Problem
    task: GroundedTask
    result: EvolutionResult | None
    unsolvable: str | None = None

    @property
    def solved(self) -> bool:
        return self.result is not None and self.result.solved


def solve_problem(
    problem: up_model.Problem,
    *,
    config: EvolutionConfig | None = None,
    proposer: Proposer | None = None,
    trace_path: str | os.PathLike[str] | None = None,
) -> PlanningRun:
    """Ground ``problem``, try the cheap unsolvability proofs, then run the evolutionary loop.

    A loop that spends its budget is followed by a larger exhaustive search, so "unsolvable"
    and "budget exhausted" are told apart where the state space is small enough.

    :param proposer: defaults to the :class:`SymbolicProposer` seeded with ``config.seed``.
    """
    config = config or EvolutionConfig()
    task = GroundedTask.from_problem(problem)
    relaxed = RelaxedPlanner(task)
    reason = prove_unsolvable(task, relaxed, max_states=2_000, time_limit_s=0.5)
    if reason is not None:
        return PlanningRun(problem, task, None, reason)
    if proposer is None:
        symbolic = SymbolicProposer(task, seed=config.seed, relaxed=relaxed)
        symbolic.deadline = time.perf_counter() + config.time_limit_s
        proposer = symbolic
    result = evolve(
        Cascade(task), proposer, config=config, rank=prefix_progress(relaxed), trace_path=trace_path
    )
    if not result.solved:
        reason = prove_unsolvable(task, relaxed, max_states=50_000, time_limit_s=10.0)
    return PlanningRun(problem, task, result, reason)


def solve_files(
    domain: str | os.PathLike[str],
    problem: str | os.PathLike[str],
    *,
    config: EvolutionConfig | None = None,
    trace_path: str | os.PathLike[str] | None = None,
) -> PlanningRun:
    """:func:`load_problem` then :func:`solve_problem` with the symbolic proposer."""
    return solve_problem(load_problem(domain, problem), config=config, trace_path=trace_path)
