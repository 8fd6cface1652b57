"""Signal Temporal Logic: the formula language the shield, the miner and the planner share.

>>> from evoplan_gym.stl import parse
>>> import numpy as np
>>> phi = parse("G(speed <= 3) & G(crowd_count >= 3 | min_clearance >= 0.5)")
>>> sorted(phi.signals)
['crowd_count', 'min_clearance', 'speed']
>>> trace = {"speed": [1.0, 2.5], "crowd_count": [0, 0], "min_clearance": [1.0, 0.75]}
>>> float(phi.robustness(trace))  # the binding sample: min_clearance 0.75 with a thin crowd
0.25

This package imports nothing else of evoplan-gym: it is the bottom layer.
"""

from evoplan_gym.stl.parser import MAX_NESTING, STLSyntaxError, parse
from evoplan_gym.stl.robustness import clause_robustness, robustness, robustness_trace
from evoplan_gym.stl.syntax import (
    COMPARISONS,
    Always,
    And,
    Atom,
    Comparison,
    Eventually,
    Formula,
    Implies,
    Interval,
    MissingSignalError,
    Not,
    Or,
    conjuncts,
)

__all__ = [
    "COMPARISONS",
    "MAX_NESTING",
    "Always",
    "And",
    "Atom",
    "Comparison",
    "Eventually",
    "Formula",
    "Implies",
    "Interval",
    "MissingSignalError",
    "Not",
    "Or",
    "STLSyntaxError",
    "clause_robustness",
    "conjuncts",
    "parse",
    "robustness",
    "robustness_trace",
]
