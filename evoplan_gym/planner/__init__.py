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

from evoplan_gym._lazy import lazy_exports

# Each name loads its module (and unified-planning) on first access only, so that the CLI and
# `import evoplan_gym.planner.blocksworld` do not pay for the whole planner.
_EXPORTS = {
    "Cascade": "cascade",
    "CascadeResult": "cascade",
    "STLStage": "cascade",
    "EvolutionConfig": "budget",
    "EvolutionResult": "evolution",
    "evolve": "evolution",
    "SUPPORTED_REQUIREMENTS": "pddl",
    "PDDLError": "pddl",
    "PlanStep": "pddl",
    "load_problem": "pddl",
    "PlanningRun": "solve",
    "solve_files": "solve",
    "solve_problem": "solve",
    "shorten_plan": "shorten",
    "SymbolicProposer": "symbolic_proposer",
    "prove_unsolvable": "unsolvable",
    "ValidationReport": "validator",
    "validate": "validator",
    "PredicateMap": "vocabulary",
    "align_goal": "vocabulary",
    "load_aligned": "vocabulary",
}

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

__getattr__, __dir__ = lazy_exports(
    __name__, {name: f"{__name__}.{module}" for name, module in _EXPORTS.items()}
)
