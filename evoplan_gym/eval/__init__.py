"""Paired evaluation: run conditions into resumable per-episode records, compare them honestly.

- :mod:`~evoplan_gym.eval.runner`: :func:`run_eval` runs one condition (env, policy, shield) on
  episodes chosen by ID into a JSON-lines run file that resumes, in parallel processes.
- :mod:`~evoplan_gym.eval.episodes`: the split's catalogue, stratified draws, shipped subsets.
- :mod:`~evoplan_gym.eval.records`: the record schema, durable appends, torn-line recovery.
- :mod:`~evoplan_gym.eval.stats`: SR, CT, McNemar paired CIs, per-cause collisions, Driving's
  DS / RC / Coll / RL / Infr / Vetoes / Succ with a paired bootstrap on ΔDS.
- :mod:`~evoplan_gym.eval.report` and :mod:`~evoplan_gym.eval.figures`: tables and figures.
- :mod:`~evoplan_gym.eval.cli`: ``evoplan eval`` and ``evoplan compare``.

Names are imported lazily, so ``evoplan --help`` does not load gymnasium.
"""

from evoplan_gym._lazy import lazy_exports

__all__ = [
    "Condition",
    "EvalConfig",
    "compare_runs",
    "mcnemar_delta",
    "paired_bootstrap",
    "read_records",
    "run_eval",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "Condition": "evoplan_gym.eval.runner",
        "EvalConfig": "evoplan_gym.eval.runner",
        "run_eval": "evoplan_gym.eval.runner",
        "compare_runs": "evoplan_gym.eval.report",
        "mcnemar_delta": "evoplan_gym.eval.stats",
        "paired_bootstrap": "evoplan_gym.eval.stats",
        "read_records": "evoplan_gym.eval.records",
    },
)
