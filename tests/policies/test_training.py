"""Training on tiny budgets: deterministic given the seed, save/load bit-exact, the pretraining
input is what PPO sees, and the shipped PPO evaluates from a fresh clone."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack

import evoplan_gym  # noqa: F401
from evoplan_gym.config import ConfigError, load_config
from evoplan_gym.policies import load_policy
from evoplan_gym.policies.bc import BCMeta, BCPolicy, mlp
from evoplan_gym.policies.demos import Demos, collect
from evoplan_gym.policies.episodes import make_env, starts
from evoplan_gym.policies.features import HINT_SIZE, RouteHint, route_hint
from evoplan_gym.policies.sb3_policy import SB3Policy
from evoplan_gym.policies.train import (
    BCTrainConfig,
    PPOHyper,
    PPOTrainConfig,
    PretrainConfig,
    evaluate,
    stack_frames,
    train_bc,
    train_ppo,
)

CONFIGS = Path(__file__).resolve().parents[2] / "configs" / "train"


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> Path:
    """Expert demonstrations of 2 train episodes, cached where the tiny runs look for them."""
    folder = tmp_path_factory.mktemp("demos")
    plan = starts("crowdnav", "train", 2)
    collect("crowdnav", "crowdnav-expert", plan, progress=False).save(
        folder / "crowdnav_crowdnav-expert_r0_c000.npz"
    )
    return folder


def tiny_ppo(out: Path, demos: Path) -> PPOTrainConfig:
    return PPOTrainConfig(
        env="crowdnav",
        timesteps=64,
        n_envs=1,
        frame_stack=2,
        out_dir=out,
        checkpoint_every=64,
        eval_every=0,
        ppo=PPOHyper(n_steps=32, batch_size=16, n_epochs=1, net_arch=[16, 16]),
        pretrain=PretrainConfig(episodes=2, epochs=1, value_epochs=1, demos_dir=demos),
    )


def parameters(path: Path) -> dict[str, torch.Tensor]:
    return SB3Policy.load(path).model.policy.state_dict()


def test_ppo_training_is_deterministic_given_the_seed(tmp_path, demos):
    runs = [train_ppo(tiny_ppo(tmp_path / f"run{i}", demos), progress=False) for i in range(2)]
    first, second = (parameters(p) for p in runs)
    assert first.keys() == second.keys()
    for name in first:
        assert torch.equal(first[name], second[name]), name
    pretrained = parameters(tmp_path / "run0" / "pretrained.zip")
    assert any(not torch.equal(pretrained[n], first[n]) for n in first)  # PPO did update


def test_ppo_resumes_from_its_checkpoint(tmp_path, demos):
    config = tiny_ppo(tmp_path / "run", demos)
    latest = train_ppo(config, progress=False)
    resumed = train_ppo(config, timesteps=128, progress=False)
    assert resumed == latest
    assert SB3Policy.load(latest).model.num_timesteps == 128


def test_bc_save_load_round_trip_is_bit_exact(tmp_path):
    torch.manual_seed(0)
    meta = BCMeta(env="crowdnav", inputs=74, n_actions=4, route_hint=True, teacher="t", seed=3)
    policy = BCPolicy(mlp(74, 4), meta)
    policy.save(tmp_path / "p.pt")
    loaded = BCPolicy.load(tmp_path / "p.pt")
    assert loaded.meta == meta
    for (name, a), (_, b) in zip(
        policy.network.state_dict().items(), loaded.network.state_dict().items(), strict=True
    ):
        assert torch.equal(a, b), name
    obs = np.random.default_rng(0).uniform(-1, 1, (8, 74)).astype(np.float32)
    np.testing.assert_array_equal(
        policy.action_probabilities(obs), loaded.action_probabilities(obs)
    )


def test_bc_is_deterministic_and_learns_its_teacher(tmp_path, demos):
    config = BCTrainConfig(
        env="crowdnav",
        episodes=2,
        epochs=30,
        batch_size=32,
        out=tmp_path / "a.pt",
        demos_dir=demos,
    )
    first = train_bc(config, progress=False)
    second = train_bc(dataclasses.replace(config, out=tmp_path / "b.pt"), progress=False)
    for a, b in zip(
        first.network.state_dict().values(), second.network.state_dict().values(), strict=True
    ):
        assert torch.equal(a, b)
    labels = Demos.load(demos / "crowdnav_crowdnav-expert_r0_c000.npz").actions
    majority = np.bincount(labels).max() / len(labels)
    assert first.meta.training["train_agreement"] > majority + 0.05  # more than the usual action


def test_stacked_demonstrations_are_what_vec_frame_stack_gives_ppo():
    plan = starts("crowdnav", "train", 2)
    demos = collect("crowdnav", "crowdnav-greedy", plan, progress=False)
    env = make_env("crowdnav", {"split": "train"})
    greedy = load_policy("crowdnav-greedy", env)
    vec = VecFrameStack(DummyVecEnv([lambda: env]), 3)
    rows = []
    for start in plan:
        vec.set_options(start.options)  # SB3's way to pass reset options
        obs = vec.reset()
        greedy.reset()
        while True:
            rows.append(obs[0])
            action, _ = greedy.predict(obs[0])  # privileged: it reads the env, not the obs
            obs, _, done, _ = vec.step(np.array([int(action)]))
            if done[0]:
                break
    np.testing.assert_array_equal(np.stack(rows), stack_frames(demos, 3))


def test_route_hint_wrapper_appends_the_hint_and_leaves_the_env_alone():
    plain = gym.make("evoplan/CrowdNav-v0")
    wrapped = RouteHint(gym.make("evoplan/CrowdNav-v0"))
    a, _ = plain.reset(seed=5)
    b, _ = wrapped.reset(seed=5)
    assert b.shape == (a.shape[0] + HINT_SIZE,) and wrapped.observation_space.contains(b)
    np.testing.assert_array_equal(b[: a.shape[0]], a)
    hint = route_hint(wrapped.unwrapped)
    np.testing.assert_array_equal(b[a.shape[0] :], hint)
    assert hint[0] ** 2 + hint[1] ** 2 == pytest.approx(1.0, abs=1e-6)
    base = wrapped.unwrapped
    geodesic = float(base.distance_field.distance_at(base.robot_position()))
    assert hint[4] == pytest.approx(min(geodesic / 20.0, 1.0), abs=1e-6)


def test_driving_lapse_reads_signals_without_changing_the_env():
    from evoplan_gym.policies.driving_signals import DrivingSignals

    env = gym.make("evoplan/Driving-v0", config={"layout": "single"})
    twin = gym.make("evoplan/Driving-v0", config={"layout": "single"})
    _, info = env.reset(seed=1, options={"route_id": 1})
    twin.reset(seed=1, options={"route_id": 1})
    reader = DrivingSignals(env)
    assert reader.current() == info["signals"]  # at reset both are the current tick
    for _ in range(3):
        reader.current()
        a = env.step(0)
        b = twin.step(0)
        np.testing.assert_array_equal(a[0], b[0])
        assert a[4]["signals"] == b[4]["signals"]


def test_shipped_crowdnav_ppo_evaluates_twenty_episodes():
    outcomes = evaluate(
        "crowdnav-ppo", "crowdnav", starts("crowdnav", "val_unseen", 20), progress=False
    )
    assert len(outcomes) == 20 and len({o["episode_id"] for o in outcomes}) == 20
    assert all(isinstance(o["success"], bool) for o in outcomes)


def test_shipped_configs_load_strictly(tmp_path):
    for name in ("crowdnav_ppo", "driving_ppo"):
        config = load_config(CONFIGS / f"{name}.yaml", PPOTrainConfig)
        assert config.env == name.split("_")[0]
    for name in ("crowdnav_bc", "driving_bc"):
        assert load_config(CONFIGS / f"{name}.yaml", BCTrainConfig).env == name.split("_")[0]
    bad = tmp_path / "bad.yaml"
    bad.write_text("env: crowdnav\nppo:\n  learning_rat: 1e-4\n")
    with pytest.raises(ConfigError, match=r"ppo\.learning_rat"):
        load_config(bad, PPOTrainConfig)


def test_demos_round_trip(tmp_path):
    demos = Demos(
        np.zeros((3, 2), np.float32),
        np.array([0, 1, 2]),
        np.zeros(3),
        np.array([0, 0, 1]),
        np.array([True, False]),
    )
    demos.save(tmp_path / "d.npz")
    back = Demos.load(tmp_path / "d.npz")
    for name in Demos.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(back, name), getattr(demos, name))
