"""Demonstrations: variable-length episodes are exact, files round-trip, bad input is named."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoplan_gym.mining.demonstrations import Demonstrations, DemonstrationsError
from evoplan_gym.traces import TraceFileError
from tests.helpers.stl_strategies import SIGNALS, formulas


def _episodes(seed: int, count: int = 6) -> list[dict[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        n = int(rng.integers(1, 12))
        out.append({name: np.round(rng.uniform(-3, 3, n), 1) for name in SIGNALS})
    return out


@settings(max_examples=150)
@given(formulas, st.integers(0, 2**32 - 1))
def test_padded_batch_robustness_equals_per_episode_evaluation(formula, seed) -> None:
    """Every formula, bounded windows with a > 0 included: padding never changes a value."""
    episodes = _episodes(seed)
    demos = Demonstrations.from_episodes(episodes)
    expected = [float(formula.robustness(ep)) for ep in episodes]
    np.testing.assert_array_equal(demos.robustness(formula), expected)


def test_padding_repeats_the_last_sample_and_lengths_are_kept() -> None:
    demos = Demonstrations.from_episodes([{"x": [1.0, 2.0, 3.0]}, {"x": [5.0]}])
    np.testing.assert_array_equal(demos.signals["x"], [[1, 2, 3], [5, 5, 5]])
    np.testing.assert_array_equal(demos.lengths, [3, 1])
    np.testing.assert_array_equal(demos.episode(1)["x"], [5.0])
    assert demos.signal_range("x") == (1.0, 5.0)


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_files_round_trip_exactly(tmp_path, suffix) -> None:
    demos = Demonstrations.from_episodes(
        _episodes(3),
        [f"ep{i}" for i in range(6)],
        sample_period_s=0.25,
        units={"x": "m", "y": "m/s"},
        metadata={"policy": "expert", "split": "train"},
    )
    path = demos.save(tmp_path / f"demos{suffix}")
    back = Demonstrations.load(path)
    assert back.episode_ids == demos.episode_ids
    np.testing.assert_array_equal(back.lengths, demos.lengths)
    for i in range(len(demos)):
        for name in SIGNALS:
            np.testing.assert_array_equal(back.episode(i)[name], demos.episode(i)[name])
    assert back.sample_period_s == 0.25
    assert back.units == {"x": "m", "y": "m/s"}
    assert back.metadata == {"policy": "expert", "split": "train"}
    assert back.content_hash == demos.content_hash


def test_content_hash_changes_with_any_sample() -> None:
    episodes = _episodes(4)
    before = Demonstrations.from_episodes(episodes).content_hash
    episodes[2]["y"] = episodes[2]["y"].copy()
    episodes[2]["y"][-1] += 0.1
    assert Demonstrations.from_episodes(episodes).content_hash != before


def test_a_signal_missing_from_one_episode_is_named() -> None:
    episodes = _episodes(5)
    del episodes[3]["z"]
    with pytest.raises(DemonstrationsError, match=r"episode '3' lacks signal\(s\) \['z'\]"):
        Demonstrations.from_episodes(episodes)


def test_non_finite_samples_are_named() -> None:
    episodes = _episodes(6)
    episodes[1]["y"] = episodes[1]["y"].copy()
    episodes[1]["y"][0] = np.nan
    with pytest.raises(DemonstrationsError, match=r"signal 'y' is nan in episode '1' at sample 0"):
        Demonstrations.from_episodes(episodes)
    with pytest.raises(DemonstrationsError, match="'x' is inf"):
        Demonstrations.from_arrays({"x": [[1.0, np.inf]], "y": [[0.0, 0.0]]})


def test_mis_sized_signals_are_named() -> None:
    with pytest.raises(DemonstrationsError, match=r"episode '0': signals must be 1-D of one"):
        Demonstrations.from_episodes([{"x": [1.0, 2.0], "y": [1.0]}])
    with pytest.raises(DemonstrationsError, match="one shape"):
        Demonstrations.from_arrays({"x": np.zeros((2, 3)), "y": np.zeros((2, 4))})


def test_from_arrays_ignores_padding_past_the_lengths() -> None:
    x = np.array([[0.0, 1.0, np.nan], [2.0, np.nan, np.nan]])
    demos = Demonstrations.from_arrays({"x": x}, lengths=[2, 1])
    np.testing.assert_array_equal(demos.lengths, [2, 1])
    np.testing.assert_array_equal(demos.signals["x"], [[0, 1], [2, 2]])


def test_npz_with_a_bad_length_column_is_refused(tmp_path) -> None:
    path = tmp_path / "bad.npz"
    np.savez(path, x=np.zeros((2, 3)), trace_length=np.array([3, 4]))
    with pytest.raises(TraceFileError, match=r"'trace_length'\[1\] = 4 is outside 1..3"):
        Demonstrations.load(path)
