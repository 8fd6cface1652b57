"""Tests for evoplan_gym.wrappers.monitor.STLMonitor: recording, verdicts and binding clauses."""

from __future__ import annotations

import doctest
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import evoplan_gym.wrappers.monitor as monitor_module
from evoplan_gym.stl import MissingSignalError, clause_robustness, parse, robustness_trace
from evoplan_gym.wrappers import ShieldWrapper, STLMonitor
from tests.helpers.corridor import FORWARD, CorridorEnv

FORMULA = "G(speed <= 0.5) & G(gap >= 1.0)"


def _episode(env: STLMonitor[np.ndarray, int], seed: int, steps: int = 80) -> list[dict]:
    _, info = env.reset(seed=seed)
    reports = [info["stl"]]
    actions = np.random.default_rng(seed).integers(0, 3, size=steps)
    for action in actions:
        _, _, terminated, truncated, info = env.step(int(action))
        reports.append(info["stl"])
        if terminated or truncated:
            break
    return reports


def test_the_documented_example_runs() -> None:
    result = doctest.testmod(monitor_module, raise_on_error=False)
    assert result.attempted > 0 and result.failed == 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reports_match_an_offline_evaluation_of_the_recorded_episode(seed: int) -> None:
    env = STLMonitor(CorridorEnv(), FORMULA)
    reports = _episode(env, seed)
    recorded = env.signals
    assert len(recorded["gap"]) == len(reports)
    phi = parse(FORMULA)
    for t, report in enumerate(reports):
        prefix = {name: values[: t + 1] for name, values in recorded.items()}
        per_clause = clause_robustness(phi, prefix)
        assert report["robustness"] == per_clause.min()
        assert report["satisfied"] == (per_clause.min() >= 0)
        assert report["binding_index"] == int(np.argmin(per_clause))
        assert report["binding_clause"] in ("G(speed <= 0.5)", "G(gap >= 1.0)")
    np.testing.assert_array_equal(env.robustness_trace(), robustness_trace(phi, recorded))
    verdicts = [report["satisfied"] for report in reports]
    first = verdicts.index(False) if False in verdicts else None
    if "first_violation" in reports[-1]:
        assert reports[-1]["first_violation"] == first
        np.testing.assert_array_equal(reports[-1]["robustness_trace"], env.robustness_trace())


def test_audits_what_a_shield_executed() -> None:
    env = STLMonitor(ShieldWrapper(CorridorEnv(), "G(gap >= 1.0)"), "G(gap >= 1.0)")
    env.reset(seed=0)
    _, _, _, _, info = env.step(FORWARD)
    assert "shield" in info and "stl" in info
    assert info["stl"]["binding_clause"] == "G(gap >= 1.0)"


def test_an_unknown_signal_fails_at_construction_with_a_did_you_mean() -> None:
    with pytest.raises(MissingSignalError, match=r"'gapp' \(did you mean 'gap'\?\)"):
        STLMonitor(CorridorEnv(), "G(gapp >= 1.0)")


def test_a_missing_signal_of_an_env_without_signal_names_is_named_at_reset() -> None:
    env = STLMonitor(_Bare(), "G(clearance >= 1.0)")
    with pytest.raises(KeyError, match=r"lacks \['clearance'\]"):
        env.reset(seed=0)


class _Bare(gym.Env[np.ndarray, int]):
    action_space = gym.spaces.Discrete(1)
    observation_space = gym.spaces.Box(-1.0, 1.0, (1,))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        return np.zeros(1, np.float32), {"signals": {"gap": 1.0}}


def test_long_episodes_grow_the_buffer() -> None:
    env = STLMonitor(CorridorEnv(), "G(speed <= 10) & G(gap >= -100)")
    env.reset(seed=0)
    for _ in range(200):
        env.step(0)  # STOP: the obstacle may bounce around, the episode goes on
    assert len(env.signals["speed"]) == 201 and np.all(env.signals["speed"] == 0)
