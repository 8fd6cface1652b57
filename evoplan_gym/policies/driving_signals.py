"""The signals of Driving-v0's current tick, for drivers that decide from ``info["signals"]``.

SB3's ``predict(obs)`` carries no ``info``, so the registered ``driving-lapse`` policy reads the
signals from the env it is bound to instead. These are the *current tick's* values, where
``env.step`` reports the worst case over the decision's ticks; at the decision boundary the two
agree on everything the rule driver reads except a gap that closed and reopened within the
decision. Reading them changes nothing in the env (its jerk bookkeeping is restored).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from evoplan_gym.envs.driving.env import DrivingEnv

__all__ = ["DrivingSignals", "driving_env"]


def driving_env(env: gym.Env[Any, Any]) -> DrivingEnv:
    """The Driving-v0 env under any wrappers, or a TypeError naming what was given."""
    base = env.unwrapped
    if not isinstance(base, DrivingEnv):
        raise TypeError(f"needs an evoplan/Driving-v0 env, got {type(base).__name__}")
    return base


class DrivingSignals:
    """``current()``: the signals of the env's current tick (see the module docstring)."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        self.env = driving_env(env)

    def current(self) -> dict[str, float]:
        return self.env.current_signals()
