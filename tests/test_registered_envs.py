"""Every registered ``evoplan/`` env passes gymnasium's ``check_env`` and the SignalPredictor check.

The ids come from gymnasium's registry, not from a list here, so an env registered in
``evoplan_gym.envs`` is checked from the day it lands (as highway-env's ``test_gym.py`` checks
each of its envs). Each env is made as a user makes it: ``gym.make(id)`` with its defaults.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env

import evoplan_gym  # noqa: F401  (registers the ids)
from evoplan_gym.envs import ENV_IDS
from evoplan_gym.predictor import check_signal_predictor

REGISTERED = sorted(env_id for env_id in gym.registry if env_id.startswith("evoplan/"))


def test_every_env_id_is_registered():
    assert sorted(ENV_IDS) == REGISTERED


@pytest.mark.parametrize("env_id", REGISTERED)
def test_check_env_passes_without_warnings(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    assert [str(w.message) for w in caught] == []
    env.close()


@pytest.mark.parametrize("env_id", REGISTERED)
def test_signal_predictor_contract_holds(env_id):
    env = gym.make(env_id)
    check_signal_predictor(env, seed=0, horizon=5, num_steps=10)
    env.close()
