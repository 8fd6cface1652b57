"""The one policy interface: every registered name acts on a default-config env, the memory
policy's state, save/load round trips and the missing-extra error."""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np
import pytest

import evoplan_gym  # noqa: F401  (registers the env ids)
from evoplan_gym.policies import POLICY_NAMES, load_policy
from evoplan_gym.policies.registry import CHECKPOINTS, checkpoint_path

ENV_OF = {"crowdnav": "evoplan/CrowdNav-v0", "driving": "evoplan/Driving-v0"}
ONE_HOT = {"crowdnav-expert", "crowdnav-greedy", "driving-expert"}


@pytest.fixture(scope="module")
def envs():
    made = {kind: gym.make(env_id) for kind, env_id in ENV_OF.items()}  # the default config
    yield made
    for env in made.values():
        env.close()


def cases() -> list[tuple[str, str]]:
    return [
        (name, kind)
        for name in POLICY_NAMES
        for kind in ENV_OF
        if name == "random" or name.startswith(kind)
    ]


@pytest.mark.parametrize(("name", "kind"), cases())
def test_every_registered_policy_acts_on_the_default_env(name, kind, envs):
    env = envs[kind]
    policy = load_policy(name, env)  # before the env's first reset in this test's episode
    obs, _ = env.reset(seed=3)
    policy.reset()
    for _ in range(4):
        probs = policy.action_probabilities(obs)
        assert probs.shape == (1, policy.n_actions) == (1, 4)
        np.testing.assert_allclose(probs.sum(axis=1), 1.0, rtol=1e-6)
        action, _ = policy.predict(obs, deterministic=True)
        assert action.shape == () and env.action_space.contains(int(action))
        if name in ONE_HOT:
            assert probs[0, int(action)] == 1.0  # deterministic: one-hot on what it does
        elif name != "random":
            assert int(action) == int(probs.argmax())  # predicting did not step it twice
        obs, _, terminated, truncated, _ = env.step(int(action))
        if terminated or truncated:
            break


def test_checkpoints_ship_as_package_data():
    for name in CHECKPOINTS:
        path = checkpoint_path(name)
        assert path.is_file() and path.stat().st_size < 5_000_000, path


def test_unknown_name_suggests_the_closest():
    with pytest.raises(ValueError, match="did you mean 'crowdnav-bc'"):
        load_policy("crowdnav-bd")


def test_privileged_policy_needs_its_env():
    with pytest.raises(ValueError, match=r"load_policy\('crowdnav-expert', env\)"):
        load_policy("crowdnav-expert")


def test_route_hint_policy_without_env_says_how(envs):
    obs, _ = envs["crowdnav"].reset(seed=0)
    policy = load_policy("crowdnav-bc")
    with pytest.raises(ValueError, match="load_policy"):
        policy.predict(obs)


def test_memory_is_cleared_by_reset_and_matches_explicit_state(envs):
    env = envs["crowdnav"]
    policy = load_policy("crowdnav-ppo", env)
    obs, _ = env.reset(options={"episode_id": "train-00007"})
    policy.reset()
    first, state = policy.predict(obs)
    assert state is not None and state.shape == (1, policy.width * policy.frame_stack)
    for _ in range(5):  # fill the stack with other frames
        obs, *_ = env.step(int(policy.predict(obs)[0]))
    obs, _ = env.reset(options={"episode_id": "train-00007"})
    carried, _ = policy.predict(obs)  # without reset: the old frames are still stacked
    policy.reset()
    cleared, cleared_state = policy.predict(obs)
    assert int(cleared) == int(first)
    np.testing.assert_array_equal(cleared_state, state)
    # episode_start with an explicit state clears the same way
    explicit, explicit_state = policy.predict(obs, state=np.ones_like(state), episode_start=[True])
    np.testing.assert_array_equal(explicit_state, state)
    assert int(explicit) == int(first)
    assert carried.shape == ()


def test_missing_torch_names_the_extra(monkeypatch, envs):
    monkeypatch.setitem(sys.modules, "torch", None)  # what a missing package looks like
    with pytest.raises(ImportError, match=r"pip install 'evoplan-gym\[sb3\]'"):
        load_policy("crowdnav-bc", envs["crowdnav"])


def test_policies_plug_into_the_shield_prior_and_the_sb3_glue():
    from evoplan_gym.integrations.sb3 import ShieldedPolicy, action_probabilities
    from evoplan_gym.wrappers import ShieldWrapper

    base = gym.make("evoplan/CrowdNav-v0", config={"split": "val_unseen"})
    policy = load_policy("crowdnav-bc", base)
    env = ShieldWrapper(
        base, "G(min_clearance >= 0.2)", alpha=0.5, prior=policy.action_probabilities
    )
    obs, _ = env.reset(seed=2)
    policy.reset()
    shielded = ShieldedPolicy(policy, env)
    for _ in range(3):
        np.testing.assert_array_equal(
            action_probabilities(policy, obs), policy.action_probabilities(obs)
        )
        action, _ = shielded.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(int(action))
        assert info["shield"]["proposed"] == int(action)
        if terminated or truncated:
            break
