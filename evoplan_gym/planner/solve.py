"""From PDDL files to a validated plan: load, ground, evolve with the symbolic (or LLM) proposer."""

from __future__ import annotations

import os
from dataclasses import dataclass

import unified_planning.model as up_model

from evoplan_gym.planner.cascade import Cascade
from evoplan_gym.planner.evolution import EvolutionConfig, EvolutionResult, evolve, prefix_progress
from evoplan_gym.planner.grounding import GroundedTask
from evoplan_gym.planner.pddl import load_problem
from evoplan_gym.planner.proposer import Proposer
from evoplan_gym.planner.relaxed import RelaxedPlanner
from evoplan_gym.planner.symbolic_proposer import SymbolicProposer

__all__ = ["PlanningRun", "solve_files", "solve_problem"]


@dataclass(frozen=True)
class PlanningRun:
    """A solved (or given-up) problem: the parsed problem, its grounding and the loop's result."""

    problem: up_model.Problem
    task: GroundedTask
    result: EvolutionResult


def solve_problem(
    problem: up_model.Problem,
    *,
    config: EvolutionConfig | None = None,
    proposer: Proposer | None = None,
    trace_path: str | os.PathLike[str] | None = None,
) -> PlanningRun:
    """Ground ``problem`` and run the evolutionary loop on it.

    :param proposer: defaults to the :class:`SymbolicProposer` seeded with ``config.seed``.
    """
    config = config or EvolutionConfig()
    task = GroundedTask.from_problem(problem)
    relaxed = RelaxedPlanner(task)
    proposer = proposer or SymbolicProposer(task, seed=config.seed, relaxed=relaxed)
    result = evolve(
        Cascade(task), proposer, config=config, rank=prefix_progress(relaxed), trace_path=trace_path
    )
    return PlanningRun(problem, task, result)


def solve_files(
    domain: str | os.PathLike[str],
    problem: str | os.PathLike[str],
    *,
    config: EvolutionConfig | None = None,
    trace_path: str | os.PathLike[str] | None = None,
) -> PlanningRun:
    """:func:`load_problem` then :func:`solve_problem` with the symbolic proposer."""
    return solve_problem(load_problem(domain, problem), config=config, trace_path=trace_path)
