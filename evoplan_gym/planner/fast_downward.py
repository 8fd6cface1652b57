"""Fast Downward (``lama-first``) through ``up-fast-downward``: the symbolic upper bound.

PlanBench reports Fast Downward at 100% on Blocksworld; the benchmarks run it on the same
instances, in the same process and timed the same way as the evolutionary planner.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass

import unified_planning.model as up_model
from unified_planning.engines import PlanGenerationResultStatus
from unified_planning.exceptions import UPException
from unified_planning.plans import SequentialPlan
from unified_planning.shortcuts import OneshotPlanner, get_environment

from evoplan_gym.planner.pddl import PlanStep, from_sequential_plan

__all__ = ["FastDownwardResult", "solve_with_fast_downward"]

_SOLVED = {
    PlanGenerationResultStatus.SOLVED_SATISFICING,
    PlanGenerationResultStatus.SOLVED_OPTIMALLY,
}


@dataclass(frozen=True)
class FastDownwardResult:
    """Fast Downward's status name and, when solved, its plan."""

    status: str
    steps: tuple[PlanStep, ...] | None

    @property
    def solved(self) -> bool:
        return self.steps is not None


def solve_with_fast_downward(
    problem: up_model.Problem, *, alias: str = "lama-first", timeout_s: float | None = None
) -> FastDownwardResult:
    """Run Fast Downward with ``alias`` on ``problem`` (it writes PDDL and runs a subprocess).

    Run in a private working directory: Fast Downward's driver writes its translated task to
    ``output.sas`` there, and two runs sharing one directory would plan each other's tasks.
    A failure to read its plan back comes back as status ``ERROR: ...``, not an exception.
    """
    get_environment().credits_stream = None
    here = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="evoplan-fd-") as scratch:
        os.chdir(scratch)
        try:
            with OneshotPlanner(
                name="fast-downward", params={"fast_downward_alias": alias}
            ) as planner:
                result = planner.solve(problem, timeout=timeout_s)
        except UPException as error:
            return FastDownwardResult(f"ERROR: {error}", None)
        finally:
            os.chdir(here)
    plan = result.plan
    if result.status in _SOLVED and isinstance(plan, SequentialPlan):
        return FastDownwardResult(result.status.name, tuple(from_sequential_plan(plan)))
    return FastDownwardResult(result.status.name, None)
