"""Robustness agrees with rtamt 0.4.10 (the reference), in batch, at every sample."""

from __future__ import annotations

import numpy as np
import pytest
import rtamt
from hypothesis import given, settings
from hypothesis import strategies as st

from evoplan_gym.stl import (
    MissingSignalError,
    clause_robustness,
    parse,
    robustness,
    robustness_trace,
)
from evoplan_gym.stl.export import to_rtamt
from tests.helpers.stl_strategies import SIGNALS, formulas, traces


def rtamt_trace(formula, signals: dict[str, np.ndarray]) -> np.ndarray:
    """rtamt's discrete-time offline robustness of one trace (shape (T,)), parsed fresh."""
    spec = rtamt.StlDiscreteTimeSpecification()
    for name in SIGNALS:
        spec.declare_var(name, "float")
    spec.spec = to_rtamt(formula)
    spec.parse()
    length = len(signals[SIGNALS[0]])
    dataset = {"time": list(range(length))}
    dataset.update({name: [float(v) for v in values] for name, values in signals.items()})
    return np.array([value for _, value in spec.evaluate(dataset)], dtype=float)


def assert_close(ours: np.ndarray, reference: np.ndarray) -> None:
    """Equal to 1e-9, with infinities matching exactly."""
    assert ours.shape == reference.shape
    assert np.array_equal(np.isposinf(ours), np.isposinf(reference))
    assert np.array_equal(np.isneginf(ours), np.isneginf(reference))
    finite = np.isfinite(reference)
    np.testing.assert_allclose(ours[finite], reference[finite], rtol=0, atol=1e-9)


@settings(max_examples=250, deadline=None)
@given(formula=formulas, signals=traces(st.integers(2, 10), batch=3))  # rtamt fails on T=1
def test_agrees_with_rtamt_on_random_formulas(formula, signals):
    ours = robustness_trace(formula, signals)
    for row in range(3):
        reference = rtamt_trace(formula, {name: values[row] for name, values in signals.items()})
        assert_close(ours[row], reference)
        points = np.array([robustness(formula, signals, t)[row] for t in range(len(reference))])
        assert_close(points, reference)


@pytest.mark.parametrize(
    "text",
    [
        "G[2,4](x <= 1) -> F[0,3](y > 0)",
        "!(G(x >= 0 | y < 1) & F[1,1](z <= 0.5))",
        "G(F[0,2](x > 0) -> G[1,3](y <= 2))",
        "F[3,9](x >= 0) & G[7,20](y <= 0)",  # windows cut at, then past, the trace end
        "G[10,12](x <= 0) | F[9,15](y >= 0) | z > 1",  # empty at every sample: +inf, -inf
        "!G[12,14](x <= 0) -> F[0,20](G[11,11](z >= 0))",
        "G(x <= 1) & G(x >= -1) & G(y <= 1 | z >= 0) & !F(z > 2)",
    ],
)
def test_agrees_with_rtamt_on_nested_examples(text):
    formula = parse(text)
    rng = np.random.default_rng(7)
    signals = {name: rng.uniform(-2, 2, 9) for name in SIGNALS}
    reference = rtamt_trace(formula, signals)
    assert_close(robustness_trace(formula, signals), reference)
    assert_close(np.array([robustness(formula, signals, t) for t in range(9)]), reference)


@settings(max_examples=100, deadline=None)
@given(formula=formulas, signals=traces(batch=6), t=st.integers(0, 9))
def test_point_robustness_equals_trace_column(formula, signals, t):
    """The pushed-down single-sample evaluator and the full-trace evaluator agree exactly."""
    length = signals["x"].shape[-1]
    t = min(t, length - 1)
    np.testing.assert_array_equal(
        robustness(formula, signals, t), robustness_trace(formula, signals)[:, t]
    )


def test_large_batches_take_the_unstacked_path_with_the_same_result():
    formula = parse("G(x <= 1) & G(y >= -1 | z >= 0) & F[2,5](z <= 0) & G[0,3](!(x > 0.5))")
    rng = np.random.default_rng(0)
    signals = {name: rng.normal(size=(3000, 40)) for name in SIGNALS}
    expected = robustness_trace(formula, signals)
    np.testing.assert_array_equal(robustness(formula, signals), expected[:, 0])
    np.testing.assert_array_equal(robustness(formula, signals, t=30), expected[:, 30])
    small = {name: values[:5] for name, values in signals.items()}
    np.testing.assert_array_equal(robustness(formula, small, t=30), expected[:5, 30])


def test_any_leading_batch_shape():
    formula = parse("G[0,2](x <= 0.5) | F(y > 1)")
    rng = np.random.default_rng(1)
    signals = {name: rng.normal(size=(2, 3, 4, 10)) for name in SIGNALS}
    trace = formula.robustness_trace(signals)
    assert trace.shape == (2, 3, 4, 10)
    rho = formula.robustness(signals, t=-3)
    assert rho.shape == (2, 3, 4)
    np.testing.assert_array_equal(rho, trace[..., 7])
    flat = {name: values.reshape(-1, 10) for name, values in signals.items()}
    np.testing.assert_array_equal(formula.robustness_trace(flat).reshape(trace.shape), trace)


def test_single_trace_gives_a_scalar_array_and_accepts_lists():
    rho = parse("G(speed <= 2)").robustness({"speed": [0.5, 1.5, 1.0]})
    assert rho.shape == ()
    assert float(rho) == 0.5


def test_empty_windows_follow_rtamt():
    signals = {"x": np.array([1.0, 2.0, 3.0])}
    assert float(parse("G[5,9](x <= 0)").robustness(signals)) == np.inf
    assert float(parse("F[5,9](x >= 0)").robustness(signals)) == -np.inf
    assert float(parse("!G[5,9](x <= 0)").robustness(signals)) == -np.inf


def test_missing_signal_names_it_and_the_given_ones():
    formula = parse("G(speed <= 2) & G(min_clearance >= 0.5)")
    with pytest.raises(MissingSignalError) as error:
        formula.robustness({"speed": [1.0], "min_clearence": [1.0], "jerk": [0.0]})
    message = str(error.value)
    assert "'min_clearance'" in message
    assert "did you mean 'min_clearence'" in message
    assert "jerk, min_clearence, speed" in message
    assert error.value.missing == ("min_clearance",)


def test_extra_signals_are_ignored_and_shapes_must_agree():
    formula = parse("x <= 1 & y >= 0")
    rho = formula.robustness({"x": [0.0], "y": [2.0], "unused": [[1, 2], [3, 4]]})
    assert float(rho) == 1.0
    with pytest.raises(ValueError, match=r"shape \(3,\) but 'x' has \(2,\)"):
        formula.robustness({"x": [0.0, 1.0], "y": [0.0, 1.0, 2.0]})
    with pytest.raises(ValueError, match="time axis"):
        formula.robustness({"x": 1.0, "y": 2.0})
    with pytest.raises(ValueError, match="outside the trace of 2 samples"):
        formula.robustness({"x": [0.0, 1.0], "y": [0.0, 1.0]}, t=2)
    with pytest.raises(TypeError, match="integer sample index"):
        formula.robustness({"x": [0.0, 1.0], "y": [0.0, 1.0]}, t=0.5)


def test_nan_propagates():
    rho = parse("G(x <= 1)").robustness({"x": [0.0, np.nan, 0.0]})
    assert np.isnan(rho)


def test_clause_robustness_finds_the_binding_clause():
    formula = parse("G(speed <= 2.6) & G(crowd_count >= 3 | min_clearance >= 0.6) & G(ttc >= 1)")
    signals = {
        "speed": np.array([[1.0, 1.0], [2.0, 2.5]]),
        "crowd_count": np.zeros((2, 2)),
        "min_clearance": np.array([[2.0, 0.5], [1.0, 1.0]]),
        "ttc": np.array([[5.0, 5.0], [1.2, 1.05]]),
    }
    per_clause = clause_robustness(formula, signals)
    assert per_clause.shape == (3, 2)
    np.testing.assert_allclose(per_clause[:, 0], [1.6, -0.1, 4.0])
    assert list(per_clause.argmin(axis=0)) == [1, 2]
    np.testing.assert_array_equal(per_clause.min(axis=0), formula.robustness(signals))
