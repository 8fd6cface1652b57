"""Run a directory of PDDL instances with the evolutionary planner and Fast Downward, side by side.

A directory holds one ``domain.pddl`` beside problem files (PlanBench's layout, what
:func:`~evoplan_gym.planner.blocksworld.write_instances` writes, and most IPC domains), or
``domain-<problem>.pddl`` / ``<problem>.pddl`` pairs (some IPC collections). For each instance
both planners are timed the same way, in this process: from the PDDL files on disk to a plan in
hand that unified-planning's validator accepts. A plan the validator rejects counts as a
failure. The evolutionary planner first maps a misaligned goal vocabulary onto the domain
(:mod:`~evoplan_gym.planner.vocabulary`); Fast Downward gets the files as they are.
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

from evoplan_gym.planner.budget import EvolutionConfig
from evoplan_gym.planner.fast_downward import solve_with_fast_downward
from evoplan_gym.planner.pddl import PDDLError, PlanStep, load_problem
from evoplan_gym.planner.solve import solve_problem
from evoplan_gym.planner.validator import reference_verdict
from evoplan_gym.planner.vocabulary import load_aligned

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
_NUMBER = re.compile(r"(\d+)")
#: A planner under test: problem -> (plan or None, iterations or None, why no plan, tokens).
Outcome = tuple[Sequence[PlanStep] | None, int | None, str | None, int]
Solver = Callable[[up_model.Problem], Outcome]


@dataclass(frozen=True)
class InstanceResult:
    """One planner on one instance.

    :param solved: a plan came back and unified-planning's validator accepts it.
    :param seconds: files on disk to validated plan (or to giving up).
    :param iterations: evolutionary iterations (``None`` for Fast Downward).
    :param error: why there is no plan (bad input, budget spent, unsolvable, planner status).
    :param tokens: LLM tokens to the first valid plan (the whole budget's when unsolved).
    """

    instance: str
    planner: str
    solved: bool
    seconds: float
    plan_length: int | None
    iterations: int | None
    error: str | None = None
    tokens: int = 0


@dataclass(frozen=True)
class PlannerSummary:
    """Success rate and medians of one planner over a run."""

    planner: str
    instances: int
    solved: int
    median_s: float
    median_iterations: float | None
    median_length: float | None = None
    tokens: int = 0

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
        lengths = [r.plan_length for r in rows if r.solved and r.plan_length is not None]
        return PlannerSummary(
            planner=planner,
            instances=len(rows),
            solved=sum(r.solved for r in rows),
            median_s=statistics.median(r.seconds for r in rows) if rows else float("nan"),
            median_iterations=statistics.median(iterations) if iterations else None,
            median_length=statistics.median(lengths) if lengths else None,
            tokens=sum(r.tokens for r in rows),
        )

    def solved_by_both(self, a: str, b: str) -> list[str]:
        """Instances both planners solved (ratios are computed over these only)."""
        solved = {(r.planner, r.instance) for r in self.results if r.solved}
        names = dict.fromkeys(r.instance for r in self.results)
        return [n for n in names if (a, n) in solved and (b, n) in solved]

    def ratios(self, a: str, b: str) -> tuple[float, float]:
        """Median over the instances both solved of a/b time and of a/b plan length."""
        both = set(self.solved_by_both(a, b))
        rows = {(r.planner, r.instance): r for r in self.results if r.instance in both}
        times = [rows[a, n].seconds / rows[b, n].seconds for n in both]
        lengths = [
            (rows[a, n].plan_length or 0) / max(rows[b, n].plan_length or 1, 1) for n in both
        ]
        if not both:
            return float("nan"), float("nan")
        return statistics.median(times), statistics.median(lengths)

    @property
    def planners(self) -> list[str]:
        return list(dict.fromkeys(r.planner for r in self.results))


def find_instances(
    directory: str | os.PathLike[str], variant: str | None = None
) -> list[tuple[Path, Path]]:
    """``(domain, problem)`` pairs of ``directory`` (``directory/variant`` if it has a domain),
    in natural order of the problem names.

    :raises FileNotFoundError: no domain file, or no problem files, there.
    """
    root = Path(directory)
    if variant is not None and (root / variant / "domain.pddl").is_file():
        root = root / variant
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such directory")
    files = sorted(root.glob("*.pddl"), key=lambda p: _natural(p.name))
    shared = root / "domain.pddl"
    pairs = []
    for path in files:
        if path.name == "domain.pddl" or path.name.startswith("domain"):
            continue
        own = root / f"domain-{path.name}"
        own_stem = root / f"{path.stem}-domain.pddl"
        domain = own if own.is_file() else own_stem if own_stem.is_file() else shared
        if domain.is_file():
            pairs.append((domain, path))
    if not pairs:
        raise FileNotFoundError(
            f"{root}: no problems found (expected domain.pddl beside problem .pddl files, or "
            "domain-<problem>.pddl beside each <problem>.pddl)"
        )
    return pairs


def _natural(name: str) -> list[int | str]:
    return [int(t) if t.isdigit() else t for t in _NUMBER.split(name)]


def _timed(
    planner: str,
    domain: Path,
    instance: Path,
    solve: Solver,
    load: Callable[[Path, Path], up_model.Problem] = load_problem,
) -> InstanceResult:
    """Load, solve and validate with unified-planning's validator, all inside the clock."""
    start = time.perf_counter()
    try:
        problem = load(domain, instance)
    except PDDLError as error:
        return InstanceResult(
            instance.name, planner, False, time.perf_counter() - start, None, None, str(error)
        )
    steps, iterations, why, tokens = solve(problem)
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
        tokens,
    )


def run_planbench(
    directory: str | os.PathLike[str],
    *,
    variant: str | None = None,
    config: EvolutionConfig | None = None,
    fast_downward: bool = True,
    limit: int | None = None,
    progress: bool = True,
    cache_dir: str | os.PathLike[str] | None = None,
) -> PlanbenchReport:
    """Solve every instance with the evolutionary planner and (unless told not to) Fast Downward.

    :param variant: the report's label (default: the directory's name); also picks
        ``directory/variant`` when that holds a domain.
    :param limit: only the first ``limit`` instances.
    :param cache_dir: where predicate maps are cached (see :func:`align_goal`).
    """
    pairs = find_instances(directory, variant)
    pairs = pairs[:limit] if limit is not None else pairs
    label = variant or Path(directory).name
    report = PlanbenchReport(variant=label, directory=str(pairs[0][1].parent))

    def aligned(domain: Path, instance: Path) -> up_model.Problem:
        return load_aligned(domain, instance, cache_dir=cache_dir)[0]

    def ours(problem: up_model.Problem) -> Outcome:
        run = solve_problem(problem, config=config)
        outcome = run.result
        if outcome is None:
            return None, 0, f"unsolvable: {run.unsolvable}", 0
        steps = outcome.best.result.steps if outcome.solved else None
        why = None if outcome.solved else "budget spent"
        if not outcome.solved and run.unsolvable is not None:
            why = f"unsolvable: {run.unsolvable}"
        return steps, outcome.iterations, why, outcome.usage.total_tokens

    def theirs(problem: up_model.Problem) -> Outcome:
        result = solve_with_fast_downward(problem)
        return result.steps, None, None if result.solved else result.status, 0

    for domain, instance in tqdm(pairs, desc=f"planbench {label}", disable=not progress):
        report.results.append(_timed(EVOPLAN, domain, instance, ours, aligned))
        if fast_downward:
            report.results.append(_timed(FAST_DOWNWARD, domain, instance, theirs))
    return report
