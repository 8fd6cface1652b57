"""Mining Φ_mob from demonstrations (the paper's first contribution).

One module per box of the pipeline: :mod:`~.demonstrations` (D+, variable-length episodes),
:mod:`~.collect` (D+ from the envs' experts), :mod:`~.negatives` (counterfactual D-),
:mod:`~.fitting` (evolutionary search), :mod:`~.conformal` (split-conformal thresholds),
:mod:`~.miner` (``mine()``: all of it, with the acceptance report), :mod:`~.run` and
:mod:`~.cli` (``evoplan collect`` and ``evoplan mine``).

Example::

    from evoplan_gym.mining import Demonstrations, MinerConfig, mine
    positives = Demonstrations.load("demos/crowd.npz")
    result = mine(positives, config=MinerConfig(seed=0))
    print(result.formula, result.report["test"])
"""

from evoplan_gym._lazy import lazy_exports

__all__ = [
    "Demonstrations",
    "MinerConfig",
    "MiningResult",
    "NegativeSet",
    "generate_negatives",
    "mine",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "Demonstrations": "evoplan_gym.mining.demonstrations",
        "MinerConfig": "evoplan_gym.mining.miner",
        "MiningResult": "evoplan_gym.mining.miner",
        "mine": "evoplan_gym.mining.miner",
        "NegativeSet": "evoplan_gym.mining.negatives",
        "generate_negatives": "evoplan_gym.mining.negatives",
    },
)
