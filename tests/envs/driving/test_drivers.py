"""Driving-v0's keyword drivers on the env: the expert, the lapse driver and the LLM driver, and
the issue's driver bars (the drivers live in evoplan_gym/policies/driving_drivers.py)."""

from __future__ import annotations

from collections import Counter

import gymnasium as gym
import numpy as np
import pytest

import evoplan_gym  # noqa: F401  (registers the envs)
from evoplan_gym.envs.driving import DrivingEnv
from evoplan_gym.envs.driving.routes import EVENT_KINDS, NUM_ROUTES
from evoplan_gym.envs.driving.scoring import INFRACTIONS
from evoplan_gym.llm import LLMClient, LLMConfig, LLMNotConfiguredError
from evoplan_gym.policies.driving_drivers import ExpertDriver, LapseDriver, LLMDriver, drive_routes
from tests.helpers.driving_scenes import SINGLE

#: Every fifth eval route: spread over the split, two of each event kind (kinds cycle with the
#: route id), for the driver bars of the default run; the slow test drives all 40.
SPREAD_ROUTES = tuple(range(0, NUM_ROUTES, 5))


def _drive(env: gym.Env, driver, route_ids) -> tuple[int, Counter[str]]:
    """Successes and infraction counts of ``driver`` on ``route_ids``, each route reset with its
    id as seed as :func:`drive_routes` does (so a route's result is the same in both)."""
    successes, infractions = 0, Counter()
    for route_id in route_ids:
        obs, info = env.reset(seed=route_id, options={"route_id": route_id})
        driver.reset(seed=route_id)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(driver(obs, info))
            done = terminated or truncated
        successes += int(info["episode_metrics"]["success"])
        infractions.update({name: int(info["episode_metrics"][name]) for name in INFRACTIONS})
    return successes, infractions


def test_expert_finishes_one_route_of_each_event_without_infraction():
    env = gym.make("evoplan/Driving-v0", config=SINGLE)
    expert = ExpertDriver(env)
    for route_id in range(4):
        obs, info = env.reset(seed=route_id, options={"route_id": route_id})
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(expert(obs, info))
            done = terminated or truncated
        assert info["episode_metrics"]["success"], (route_id, info["episode_metrics"])


def test_lapse_driver_exposes_keyword_probabilities_and_is_seeded():
    env = DrivingEnv(config=SINGLE)
    obs, info = env.reset(seed=0, options={"route_id": 0})
    driver = LapseDriver(seed=5)
    probabilities = driver.keyword_probabilities(obs, info)
    assert probabilities.shape == (4,) and probabilities.sum() == pytest.approx(1.0)
    assert int(np.argmax(probabilities)) == driver(obs, info)


def test_llm_driver_needs_a_configured_server():
    with pytest.raises(LLMNotConfiguredError):
        LLMDriver(LLMClient(LLMConfig(base_url=None)))


def test_driver_bars_on_eval_routes_spread_over_every_event():
    """The issue's driver bars, scaled to :data:`SPREAD_ROUTES` of the single-intersection
    layout: the expert finishes >= 90% with no infraction; the lapse driver at default rates
    has >= 10 collisions and >= 10 red-light runs per 40 routes."""
    assert {route_id % len(EVENT_KINDS) for route_id in SPREAD_ROUTES} == {0, 1, 2, 3}
    env = gym.make("evoplan/Driving-v0", config=SINGLE)
    n = len(SPREAD_ROUTES)
    successes, _ = _drive(env, ExpertDriver(env), SPREAD_ROUTES)
    assert successes >= 0.9 * n
    _, infractions = _drive(env, LapseDriver(), SPREAD_ROUTES)
    assert infractions["collisions_vehicle"] >= 10 * n / NUM_ROUTES
    assert infractions["red_light"] >= 10 * n / NUM_ROUTES


@pytest.mark.slow
def test_driver_bars_on_the_40_eval_routes() -> None:
    """The issue's driver bars on the single-intersection layout (the grid's are measured by
    benchmarks/driving_drivers.py): the expert finishes >= 90% of eval routes with no
    infraction; the lapse driver at default rates has >= 10 collisions and >= 10 red-light runs."""
    env = gym.make("evoplan/Driving-v0", config=SINGLE)
    expert = drive_routes(env, ExpertDriver(env), NUM_ROUTES)
    assert expert.successes >= 36
    lapse = drive_routes(env, LapseDriver(), NUM_ROUTES)
    assert lapse.infractions["collisions_vehicle"] >= 10
    assert lapse.infractions["red_light"] >= 10
