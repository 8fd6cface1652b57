"""Hypothesis strategies for STL formulas and traces, and the shipped paper formula's path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import strategies as st

from evoplan_gym.stl import (
    COMPARISONS,
    Always,
    And,
    Atom,
    Eventually,
    Formula,
    Implies,
    Not,
    Or,
)

PAPER_FORMULA = Path(__file__).parents[2] / "configs" / "formulas" / "paper_scand.stl"
SIGNALS = ("x", "y", "z")

thresholds = st.floats(-3, 3, allow_nan=False).map(lambda v: round(v, 3))
atoms = st.builds(Atom, st.sampled_from(SIGNALS), st.sampled_from(COMPARISONS), thresholds)
# Offsets reach past the short traces below, so empty and cut windows are common.
intervals = st.none() | st.tuples(st.integers(0, 9), st.integers(0, 9)).map(
    lambda ab: (min(ab), max(ab))
)


def _extend(children: st.SearchStrategy[Formula]) -> st.SearchStrategy[Formula]:
    pairs = st.tuples(children, children)
    return st.one_of(
        children.map(Not),
        pairs.map(And),
        pairs.map(Or),
        pairs.map(lambda ab: Implies(*ab)),
        st.builds(Always, children, intervals),
        st.builds(Eventually, children, intervals),
    )


formulas: st.SearchStrategy[Formula] = st.recursive(atoms, _extend, max_leaves=6)


ANY_LENGTH = st.integers(1, 10)


@st.composite
def traces(draw, length: st.SearchStrategy[int] = ANY_LENGTH, batch: int = 1):
    """Signal dicts of shape (batch, T); values on a coarse grid, so ties are common."""
    n = draw(length)
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    return {name: np.round(rng.uniform(-3, 3, (batch, n)), 1) for name in SIGNALS}
