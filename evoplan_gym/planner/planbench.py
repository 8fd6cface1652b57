"""Run a directory of PDDL instances with the evolutionary planner and Fast Downward, side by side.

A directory holds ``domain.pddl`` and ``instance-N.pddl`` files (PlanBench's layout, and what
:func:`~evoplan_gym.planner.blocksworld.write_instances` writes). For each instance both planners
are timed the same way, in this process: from the PDDL files on disk to a plan in hand that
unified-planning's validator accepts. A plan the validator rejects counts as a failure.
"""

from __future__ import annotations

import os
import re
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import unified_planning.model as up_model
from tqdm import tqdm

from evoplan_gym.planner.evolution import EvolutionConfig
from evoplan_gym.planner.fast_downward import solve_with_fast_downward
from evoplan_gym.planner.pddl import PDDLError, PlanStep, load_problem
from evoplan_gym.planner.solve import solve_problem
from evoplan_gym.planner.validator import reference_verdict

__all__ = [
    "EVOPLAN",
    "FAST_DOWNWARD",
    "InstanceResult",
    "PlanbenchReport",
    "PlannerSummary",
    "find_instances",
    "run_planbench",
]

EVOPLAN, FAST_DOWNWARD = "evoplan", "fast-downward"
_INSTANCE = re.compile(r"instance-(\d+)\.pddl$")
#: A planner under test: problem -> (plan or None, iterations or None, why no plan).
Solver = Callable[[up_model.Problem], tuple[Sequence[PlanStep] | None, int | None, str | None]]


@dataclass(frozen=True)
class InstanceResult:
    """One planner on one instance.

    :param solved: a plan came back and unified-planning's validator accepts it.
    :param seconds: files on disk to validated plan (or to giving up).
    :param iterations: evolutionary iterations (``None`` for Fast Downward).
    :param error: why there is no plan (bad input, budget spent, planner status).
    """

    instance: str
    planner: str
    solved: bool
    seconds: float
    plan_length: int | None
    iterations: int | None
    error: str | None = None


@dataclass(frozen=True)
class PlannerSummary:
    """Success rate and medians of one planner over a run."""

    planner: str
    instances: int
    solved: int
    median_s: float
    median_iterations: float | None

    @property
    def success_rate(self) -> float:
        return self.solved / self.instances if self.instances else 0.0


@dataclass(frozen=True)
class PlanbenchReport:
    """Every result of a run, and its per-planner summaries."""

    variant: str
    directory: str
    results: list[InstanceResult] = field(default_factory=list)

    def summary(self, planner: str) -> PlannerSummary:
        rows = [r for r in self.results if r.planner == planner]
        iterations = [r.iterations for r in rows if r.iterations is not None]
        return PlannerSummary(
            planner=planner,
            instances=len(rows),
            solved=sum(r.solved for r in rows),
            median_s=statistics.median(r.seconds for r in rows) if rows else float("nan"),
            median_iterations=statistics.median(iterations) if iterations else None,
        )

    @property
    def planners(self) -> list[str]:
        return list(dict.fromkeys(r.planner for r in self.results))


def find_instances(
    directory: str | os.PathLike[str], variant: str | None = None
) -> tuple[Path, list[Path]]:
    """``directory``'s domain and instances in numeric order (``directory/variant`` if present).

    :raises FileNotFoundError: no ``domain.pddl`` or no ``instance-N.pddl`` there.
    """
    root = Path(directory)
    if variant is not None and (root / variant / "domain.pddl").is_file():
        root = root / variant
    domain = root / "domain.pddl"
    if not domain.is_file():
        raise FileNotFoundError(f"{root}: no domain.pddl (expected PlanBench's layout)")
    instances = sorted(
        (p for p in root.iterdir() if _INSTANCE.search(p.name)),
        key=lambda p: int(_INSTANCE.findall(p.name)[0]),
    )
    if not instances:
        raise FileNotFoundError(f"{root}: no instance-N.pddl files")
    return domain, instances


def _timed(
    planner: str,
    domain: Path,
    instance: Path,
    solve: Solver,
) -> InstanceResult:
    """Load, solve and validate with unified-planning's validator, all inside the clock."""
    start = time.perf_counter()
    try:
        problem = load_problem(domain, instance)
    except PDDLError as error:
        return InstanceResult(
            instance.name, planner, False, time.perf_counter() - start, None, None, str(error)
        )
    steps, iterations, why = solve(problem)
    solved = steps is not None and reference_verdict(problem, steps)
    if steps is not None and not solved:
        why = "plan rejected by unified-planning's validator"
    return InstanceResult(
        instance.name,
        planner,
        solved,
        time.perf_counter() - start,
        len(steps) if steps is not None else None,
        iterations,
        why,
    )


def run_planbench(
    directory: str | os.PathLike[str],
    *,
    variant: str,
    config: EvolutionConfig | None = None,
    fast_downward: bool = True,
    limit: int | None = None,
    progress: bool = True,
) -> PlanbenchReport:
    """Solve every instance with the evolutionary planner and (unless told not to) Fast Downward.

    :param variant: the report's label; also picks ``directory/variant`` when that exists.
    :param limit: only the first ``limit`` instances.
    """
    domain, instances = find_instances(directory, variant)
    instances = instances[:limit] if limit is not None else instances
    report = PlanbenchReport(variant=variant, directory=str(domain.parent))

    def ours(problem: up_model.Problem) -> tuple[Sequence[PlanStep] | None, int | None, str | None]:
        outcome = solve_problem(problem, config=config).result
        steps = outcome.best.result.steps if outcome.solved else None
        return steps, outcome.iterations, None if outcome.solved else "budget spent"

    def theirs(
        problem: up_model.Problem,
    ) -> tuple[Sequence[PlanStep] | None, int | None, str | None]:
        result = solve_with_fast_downward(problem)
        return result.steps, None, None if result.solved else result.status

    for instance in tqdm(instances, desc=f"planbench {variant}", disable=not progress):
        report.results.append(_timed(EVOPLAN, domain, instance, ours))
        if fast_downward:
            report.results.append(_timed(FAST_DOWNWARD, domain, instance, theirs))
    return report
