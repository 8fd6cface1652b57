"""SB3 parameter sharing on multi_crowdnav_v0 through SuperSuit: trains, reproduces, acts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO

from evoplan_gym.envs import multi_crowdnav_v0
from evoplan_gym.eval.multi import MultiPolicy
from evoplan_gym.integrations.multi_sb3 import sb3_vec_env

SMALL = {"num_humans": 5, "max_episode_steps": 20}


def _train() -> PPO:
    venv = sb3_vec_env(multi_crowdnav_v0.parallel_env(2, SMALL))
    assert venv.num_envs == 2  # one slot per robot
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    return model.learn(48)  # past an episode end: finished robots keep their slot until reset


def test_shared_policy_trains_reproducibly_and_drives_every_robot(tmp_path: Path):
    first, second = _train(), _train()
    assert first.num_timesteps == second.num_timesteps == 64
    for a, b in zip(first.policy.parameters(), second.policy.parameters(), strict=True):
        assert torch.equal(a, b)
    first.save(tmp_path / "shared.zip")
    env = multi_crowdnav_v0.parallel_env(3, SMALL)
    policy = MultiPolicy(str(tmp_path / "shared.zip"), env)
    observations, _ = env.reset(seed=1)
    policy.reset()
    actions = policy.act(observations)
    assert set(actions) == set(env.agents)
    expected, _ = first.predict(np.stack(list(observations.values())), deterministic=True)
    assert [int(a) for a in actions.values()] == expected.tolist()
