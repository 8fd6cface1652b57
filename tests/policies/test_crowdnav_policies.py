"""CrowdNav-v0 reference policies on scripted episodes: the expert keeps its distance, the
forward-greedy policy does not."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from evoplan_gym.envs.crowdnav.env import CrowdNavEnv
from evoplan_gym.envs.crowdnav.episodes import HumanScript
from evoplan_gym.policies.crowdnav_experts import CrowdNavExpert, ForwardGreedyPolicy
from tests.helpers.crowdnav_scenarios import on_line, open_corridor, person


def play(policy_class: type, *humans: HumanScript) -> tuple[dict, list[int], np.ndarray]:
    """The episode's metrics, actions and robot positions (T, 2) under the policy, with only
    `humans` in the world."""
    episode = open_corridor()
    env = CrowdNavEnv(config={"split": "val_unseen", "max_episode_steps": 200})
    policy = policy_class(env)
    observation, _ = env.reset(options={"episode": dataclasses.replace(episode, humans=humans)})
    actions, positions = [], []
    while True:
        actions.append(policy(observation))
        observation, _, terminated, truncated, info = env.step(actions[-1])
        positions.append(env.robot_position())
        if terminated or truncated:
            return info["episode_metrics"], actions, np.array(positions)


def greedy_route(metres: float) -> tuple[float, float]:
    """Where the forward-greedy policy is after `metres` of travel in the empty episode."""
    positions = play(ForwardGreedyPolicy)[2]
    travelled = np.cumsum(np.hypot(*np.diff(positions, axis=0).T))
    x, y = positions[1 + int(np.searchsorted(travelled, metres))]
    return (round(float(x), 2), round(float(y), 2))


def test_expert_reaches_the_goal_of_an_empty_episode() -> None:
    metrics, *_ = play(CrowdNavExpert)
    assert metrics["success"] and not metrics["collision"]
    assert metrics["time"] < 20.0


def test_expert_goes_round_a_standing_human_the_greedy_policy_walks_into() -> None:
    blocker = person(greedy_route(3.0))
    greedy, *_ = play(ForwardGreedyPolicy, blocker)
    assert greedy["collision_cause"] == "avoidable"
    expert, *_ = play(CrowdNavExpert, blocker)
    assert expert["success"] and not expert["collision"]
    assert expert["min_clearance"] > 0.05


def test_expert_gets_out_of_the_way_of_an_inattentive_walker_head_on() -> None:
    walker = person(on_line(5.5), [on_line(0.0)], speed=1.2)  # right at the robot
    greedy, *_ = play(ForwardGreedyPolicy, walker)
    assert greedy["collision"]
    expert, *_ = play(CrowdNavExpert, walker)
    assert expert["success"] and not expert["collision"]
    assert expert["min_clearance"] > 0.2


def test_expert_is_deterministic() -> None:
    humans = (person(on_line(3.0)), person(on_line(6.0), [on_line(0.5)], 1.0))
    assert play(CrowdNavExpert, *humans)[1] == play(CrowdNavExpert, *humans)[1]


def test_policies_refuse_other_envs() -> None:
    import gymnasium as gym

    with pytest.raises(TypeError, match="CrowdNav-v0"):
        CrowdNavExpert(gym.make("CartPole-v1"))
