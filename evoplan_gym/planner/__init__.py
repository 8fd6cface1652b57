"""The evolutionary PDDL planner: a proposer edits plans, a verification cascade scores them.

Modules, in the order data flows through them:

* :mod:`~evoplan_gym.planner.pddl`: domain and problem through unified-planning's reader, with
  file/line errors and the requirement check; plan files one ``(action arg ...)`` per line;
* :mod:`~evoplan_gym.planner.grounding`: the task grounded into bitsets for fast simulation;
* :mod:`~evoplan_gym.planner.validator`: VAL-style validation with repair advice;
* :mod:`~evoplan_gym.planner.cascade`: syntax, simulation, goal (and STL) stages;
* :mod:`~evoplan_gym.planner.relaxed`: relaxed plans (goal regression) read from D and P;
* :mod:`~evoplan_gym.planner.search`: bounded FF-guided search, the symbolic proposer's strongest
  edit; :mod:`~evoplan_gym.planner.shorten`: plan post-optimisation;
  :mod:`~evoplan_gym.planner.unsolvable`: cheap proofs that no plan exists;
* :mod:`~evoplan_gym.planner.vocabulary`: goal-vocabulary misalignment (the predicate map μ);
* :mod:`~evoplan_gym.planner.symbolic_proposer` and :mod:`~evoplan_gym.planner.llm_proposer`;
* :mod:`~evoplan_gym.planner.evolution`: the loop; :mod:`~evoplan_gym.planner.solve`: files in,
  plan out;
* :mod:`~evoplan_gym.planner.blocksworld`, :mod:`~evoplan_gym.planner.fast_downward` and
  :mod:`~evoplan_gym.planner.planbench`: the PlanBench benchmark.
"""

from evoplan_gym.planner.cascade import Cascade, CascadeResult, STLStage
from evoplan_gym.planner.evolution import EvolutionConfig, EvolutionResult, evolve
from evoplan_gym.planner.pddl import SUPPORTED_REQUIREMENTS, PDDLError, PlanStep, load_problem
from evoplan_gym.planner.shorten import shorten_plan
from evoplan_gym.planner.solve import PlanningRun, solve_files, solve_problem
from evoplan_gym.planner.symbolic_proposer import SymbolicProposer
from evoplan_gym.planner.unsolvable import prove_unsolvable
from evoplan_gym.planner.validator import ValidationReport, validate
from evoplan_gym.planner.vocabulary import PredicateMap, align_goal, load_aligned

__all__ = [
    "SUPPORTED_REQUIREMENTS",
    "Cascade",
    "CascadeResult",
    "EvolutionConfig",
    "EvolutionResult",
    "PDDLError",
    "PlanStep",
    "PlanningRun",
    "PredicateMap",
    "STLStage",
    "SymbolicProposer",
    "ValidationReport",
    "align_goal",
    "evolve",
    "load_aligned",
    "load_problem",
    "prove_unsolvable",
    "shorten_plan",
    "solve_files",
    "solve_problem",
    "validate",
]
