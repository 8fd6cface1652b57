"""Conformal thresholds: NNF keeps robustness, loosening shifts it by m, coverage holds."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings

from evoplan_gym.mining.conformal import (
    clause_margins,
    conformal_margin,
    loosen,
    negation_normal_form,
    tail_weights,
)
from evoplan_gym.mining.demonstrations import Demonstrations
from evoplan_gym.stl import Not, parse
from tests.helpers.stl_strategies import formulas, traces


@settings(max_examples=200)
@given(formulas, traces(batch=3))
def test_negation_normal_form_keeps_robustness_at_every_sample(formula, signals) -> None:
    nnf = negation_normal_form(formula)
    assert "!" not in str(nnf) and "->" not in str(nnf)
    np.testing.assert_array_equal(nnf.robustness_trace(signals), formula.robustness_trace(signals))
    np.testing.assert_array_equal(
        negation_normal_form(Not(formula)).robustness_trace(signals),
        -formula.robustness_trace(signals),
    )


@settings(max_examples=200)
@given(formulas, traces(batch=3))
def test_loosening_shifts_scaled_robustness_by_exactly_the_margin(formula, signals) -> None:
    margin = 0.5
    shifted = loosen(formula, margin).robustness_trace(signals)
    expected = formula.robustness_trace(signals) + margin
    # Exact up to the rounding of (c + m) - x against (c - x) + m; inf stays inf.
    np.testing.assert_allclose(shifted, expected, rtol=0, atol=1e-12)


def test_loosening_uses_each_signals_scale() -> None:
    phi = parse("G(speed <= 2) & G(gap >= 10 | count >= 3)")
    out = loosen(phi, 0.25, {"speed": 2.0, "gap": 8.0, "count": 4.0})
    assert str(out) == "G(speed <= 2.5) & G(gap >= 8.0 | count >= 2.0)"


def test_margin_is_the_conformal_order_statistic() -> None:
    rho = -np.arange(99.0)  # violations 0, 1, ..., 98
    assert conformal_margin(rho, 0.01) == 98.0  # ceil(100 * 0.99) = 99th smallest
    assert conformal_margin(rho, 0.1) == 89.0  # ceil(100 * 0.9) = 90th smallest
    assert conformal_margin(np.ones(99), 0.01) == 0.0
    with pytest.raises(ValueError, match="needs at least 99 calibration positives, got 98"):
        conformal_margin(np.zeros(98), 0.01)


def test_coverage_on_fresh_positives_is_at_least_one_minus_delta() -> None:
    """Resampled calibration splits for a fixed formula: mean coverage >= 1 - delta (3 sigma)."""
    rng = np.random.default_rng(0)
    phi = parse("G(x <= 1.0) & G(F[0,3](y <= 0.5))")
    delta, n_cal, n_fresh, splits = 0.05, 99, 400, 200

    def draw(count: int) -> Demonstrations:
        lengths = rng.integers(10, 30, count)
        episodes = [{"x": rng.normal(0, 0.5, n), "y": rng.normal(0.2, 0.3, n)} for n in lengths]
        return Demonstrations.from_episodes(episodes)

    pool = draw(n_cal * splits + n_fresh * splits)
    rho = pool.robustness(phi)
    coverages = []
    for split in range(splits):
        cal = rho[split * n_cal : (split + 1) * n_cal]
        fresh_start = n_cal * splits + split * n_fresh
        fresh = rho[fresh_start : fresh_start + n_fresh]
        margin = conformal_margin(cal, delta)
        coverages.append(np.mean(fresh + margin >= 0))
    mean = float(np.mean(coverages))
    sigma = np.sqrt(delta * (1 - delta) / (n_fresh * splits)) + np.std(coverages) / np.sqrt(splits)
    assert mean >= 1 - delta - 3 * sigma
    assert np.mean(rho >= 0) < 0.9  # the formula alone does not cover: the margin matters


def test_per_clause_margins_cover_fresh_positives_and_spare_the_tight_clause() -> None:
    """Normalised split conformal over resampled calibration splits: coverage >= 1 - delta
    (3 sigma), and a clause with a short tail gets a margin a fraction of the long-tailed one's
    (one margin for both would loosen it as much)."""
    rng = np.random.default_rng(1)
    clauses = [parse("G(x <= 0.0)"), parse("G(y >= 0.0)")]
    delta, n_search, n_cal, n_fresh, splits = 0.05, 400, 99, 300, 150

    def draw(count: int) -> np.ndarray:
        lengths = rng.integers(10, 30, count)
        episodes = [
            {"x": rng.standard_t(3, n) * 0.5, "y": 1.0 + rng.normal(0, 0.05, n)} for n in lengths
        ]
        demos = Demonstrations.from_episodes(episodes)
        return np.stack([demos.robustness(c) for c in clauses])

    weights = tail_weights(draw(n_search), floor=0.05)
    assert weights[1] < 0.2 * weights[0]
    assert tail_weights(draw(n_search)).tolist() == [1.0, 0.25]  # the default floor
    pool = draw(splits * (n_cal + n_fresh))
    coverages, ratios = [], []
    for split in range(splits):
        cal = pool[:, split * n_cal : (split + 1) * n_cal]
        start = splits * n_cal + split * n_fresh
        fresh = pool[:, start : start + n_fresh]
        _, per_clause = clause_margins(cal, weights, delta)
        coverages.append(np.mean(np.all(fresh + per_clause[:, None] >= 0, axis=0)))
        ratios.append(per_clause[1] / max(per_clause[0], 1e-12))
    sigma = np.sqrt(delta * (1 - delta) / n_fresh / splits)
    assert np.mean(coverages) >= 1 - delta - 3 * sigma
    assert np.median(ratios) < 0.2


def test_clause_margins_refuse_a_weight_per_clause_mismatch() -> None:
    with pytest.raises(ValueError, match="one positive weight per clause"):
        clause_margins(np.zeros((2, 99)), [1.0], 0.01)
