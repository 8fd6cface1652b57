"""Driving-v0's env loop: the Gymnasium contract, determinism, vector envs, NPCs at lights, bad
input and rendering."""

from __future__ import annotations

import os
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import evoplan_gym  # noqa: F401  (registers the envs)
from evoplan_gym.config import ConfigError
from evoplan_gym.envs.driving import DrivingEnv, Keyword
from evoplan_gym.envs.driving.lights import RED
from evoplan_gym.envs.driving.routes import with_red_on_arrival
from tests.helpers.driving_scenes import EMPTY, SINGLE, quiet_route


def test_package_exports_resolve_to_the_registered_env_and_its_parts():
    import evoplan_gym.envs.driving as driving

    for name in driving.__all__:
        assert getattr(driving, name) is not None, name
    assert gym.spec("evoplan/Driving-v0").entry_point == "evoplan_gym.envs.driving.env:DrivingEnv"
    assert gym.make("evoplan/Driving-v0", config=SINGLE).unwrapped.__class__ is driving.DrivingEnv
    assert driving.DrivingEnv.signal_names == driving.SIGNAL_NAMES


def test_check_env_passes_without_warnings():
    env = DrivingEnv(config=SINGLE)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    assert [str(w.message) for w in caught] == []


def test_same_seed_same_episode():
    def run() -> list[tuple[bytes, float]]:
        env = gym.make("evoplan/Driving-v0", config=SINGLE)
        obs, _ = env.reset(seed=3)
        out = [(obs.tobytes(), 0.0)]
        for t in range(12):
            obs, reward, terminated, truncated, _ = env.step(t % 3)
            out.append((obs.tobytes(), reward))
            if terminated or truncated:
                break
        return out

    assert run() == run()


def test_make_vec_and_sb3_vec_envs():
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    vec = gym.make_vec("evoplan/Driving-v0", num_envs=2, config=SINGLE)
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (2, *vec.single_observation_space.shape)
    vec.step(np.array([0, 1]))
    vec.close()

    def factory():
        return gym.make("evoplan_gym:evoplan/Driving-v0", config=SINGLE)

    for cls in (DummyVecEnv, SubprocVecEnv):
        venv = cls([factory, factory])
        venv.seed(0)
        assert venv.reset().shape[0] == 2
        venv.step(np.array([0, 2]))
        venv.close()


def test_pickle_round_trip_continues_identically():
    env = DrivingEnv(config=SINGLE)
    env.reset(seed=1)
    for _ in range(3):
        env.step(Keyword.ACCELERATE)
    clone = pickle.loads(pickle.dumps(env))
    a = env.step(Keyword.COAST)
    b = clone.step(Keyword.COAST)
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1:4] == b[1:4]


def test_npc_stops_for_red_within_1m_behind_the_line():
    env = DrivingEnv(config=EMPTY)
    route = quiet_route(env.routes[2])
    k, arm = route.intersections[0]
    npc_arm = (arm + 2) % 4  # the opposite approach: same axis, so red at the same time
    route = with_red_on_arrival(route, env.layout, env.config.lights, 0, 10.0)
    env.reset(seed=0, options={"route": route})
    feeder = next(
        a for a, targets in env.layout.network.graph.items() if f"{k}:in{npc_arm}" in targets
    )
    lane_index = (feeder, f"{k}:in{npc_arm}", 0)
    lane = env.layout.network.get_lane(lane_index)
    npc = env.add_vehicle(lane_index, lane.length - 60.0, 10.0)
    for _ in range(14):
        env.step(Keyword.EMERGENCY_STOP)
        assert env.lights.state(k, npc_arm, env.time)[0] == RED
    s, _ = lane.local_coordinates(npc.position)
    behind = lane.length - (s + npc.LENGTH / 2)
    assert 0.0 <= behind <= 1.0
    assert abs(npc.speed) < 0.1


@pytest.mark.parametrize(
    ("config", "name"),
    [({"trafic_density": 1.0}, "trafic_density"), ({"ego": {"gian": 1.0}}, "ego.gian")],
)
def test_bad_config_keys_are_rejected_by_name(config, name):
    with pytest.raises(ConfigError, match=name.replace(".", r"\.")):
        gym.make("evoplan/Driving-v0", config=config)


def test_bad_route_id_is_rejected():
    env = DrivingEnv(config=SINGLE)
    with pytest.raises(ValueError, match="route_id"):
        env.reset(options={"route_id": 40})


def test_rgb_render_headless():
    os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
    env = gym.make("evoplan/Driving-v0", config=SINGLE, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (600, 600, 3) and frame.dtype == np.uint8
    assert frame.std() > 5.0  # lanes, vehicles and lights drawn, not a blank frame
    env.close()


def test_overlay_names_the_keyword_speed_and_light_timer():
    os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
    env = gym.make("evoplan/Driving-v0", render_mode="rgb_array", overlay=True)
    plain = gym.make("evoplan/Driving-v0")
    env.reset(seed=0, options={"route_id": 3})
    plain.reset(seed=0, options={"route_id": 3})
    base = env.unwrapped
    assert base.overlay_lines()[0] == "decision 0  t = 0.0 s"
    for _ in range(3):
        a = env.step(1)
        b = plain.step(1)
        env.render()
        assert np.array_equal(a[0], b[0]) and a[1] == b[1]  # rendering changes nothing
    lines = base.overlay_lines()
    assert lines[:3] == [
        f"decision 3  t = {base.time:.1f} s",
        f"keyword {Keyword(1).name}",
        f"speed {base.ego.speed:.1f} m/s",
    ]
    state, left, distance = base._light_ahead()
    colour = ("GREEN", "YELLOW", "RED")[state]
    assert lines[3] == f"light ahead {colour}, {left:.1f} s left, {distance:.0f} m"
    assert env.render().shape == (600, 600, 3)
    env.close()
