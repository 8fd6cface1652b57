"""Driving-v0: the Gymnasium contract, lights, scoring, the P-controller, predictor and drivers."""

from __future__ import annotations

import os
import pickle
import warnings
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import evoplan_gym  # noqa: F401  (registers the envs)
from evoplan_gym.config import ConfigError
from evoplan_gym.envs.driving.env import DrivingEnv, Keyword
from evoplan_gym.envs.driving.lights import RED
from evoplan_gym.envs.driving.routes import ScenarioEvent, with_red_on_arrival
from evoplan_gym.envs.driving.scoring import PENALTY_COEFFICIENTS, RouteScore
from evoplan_gym.llm import LLMClient, LLMConfig, LLMNotConfiguredError
from evoplan_gym.policies.driving_drivers import ExpertDriver, LapseDriver, LLMDriver, drive_routes
from evoplan_gym.predictor import check_signal_predictor

SINGLE = {"layout": "single", "split": "eval"}
EMPTY = {**SINGLE, "traffic_density": 0.0}


def _quiet_route(env: DrivingEnv, route_id: int):
    """Route ``route_id`` of ``env`` with its scripted actors removed (a red-light event)."""
    route = env.routes[route_id]
    return replace(route, event=ScenarioEvent("red_on_arrival", route.event.trigger_m))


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
    route = _quiet_route(env, 2)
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


def test_always_accelerate_through_n_reds_scores_0_7_to_the_n():
    quiet = {"split": "eval", "traffic_density": 0.0, "decision_period": 1, "max_decisions": 5000}
    env = DrivingEnv(config=quiet)
    route_id = max(range(40), key=lambda i: len(env.routes[i].intersections))
    route = _quiet_route(env, route_id)
    n = len(route.intersections)
    assert n >= 2
    # Dry run without lights: when does the ego's front reach each stop line?
    dry = DrivingEnv(config={**quiet, "traffic_lights": False})
    dry.reset(seed=0, options={"route": route})
    arrivals: list[float] = []
    while len(arrivals) < n:
        dry.step(Keyword.ACCELERATE)
        if dry.progress + dry.ego.LENGTH / 2 >= dry.geometry.stop_s[len(arrivals)]:
            arrivals.append(dry.time)
    for stop, t in enumerate(arrivals):
        route = with_red_on_arrival(route, env.layout, env.config.lights, stop, t)
    env.reset(seed=0, options={"route": route})
    terminated = truncated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(Keyword.ACCELERATE)
    metrics = info["episode_metrics"]
    assert metrics["red_light"] == n
    assert metrics["score_penalty"] == pytest.approx(0.7**n)
    assert metrics["collisions_vehicle"] == 0
    assert metrics["score_route"] == pytest.approx(100.0)


def test_rear_end_is_a_vehicle_collision_with_0_6():
    env = DrivingEnv(config=EMPTY)
    route = _quiet_route(env, 0)
    env.reset(seed=0, options={"route": route})
    parked = env.add_vehicle(env.geometry.lanes[0], route.start_m + 40.0, 0.0)
    parked.forced_acceleration = 0.0
    terminated = False
    for _ in range(30):
        _, _, terminated, _, info = env.step(Keyword.ACCELERATE)
        if terminated:
            break
    assert terminated
    metrics = info["episode_metrics"]
    assert metrics["collisions_vehicle"] == 1
    assert metrics["score_penalty"] == pytest.approx(0.6)
    assert not metrics["success"]


def test_p_controller_tracks_target_within_0_05_m_s_and_respects_limits():
    env = DrivingEnv(config={**EMPTY, "traffic_lights": False, "decision_period": 10})
    env.reset(seed=0, options={"route": _quiet_route(env, 0)})
    env.step(Keyword.ACCELERATE)
    _, _, _, _, info = env.step(Keyword.ACCELERATE)  # target 6 -> 10 m/s
    assert info["signals"]["accel"] <= 3.0 + 1e-9
    for _ in range(3):
        _, _, _, _, info = env.step(Keyword.COAST)
    assert info["signals"]["speed"] == pytest.approx(10.0, abs=0.05)  # 5 s after the change
    _, _, _, _, info = env.step(Keyword.BRAKE)
    assert info["signals"]["accel"] >= -4.0 - 1e-9
    _, _, _, _, info = env.step(Keyword.EMERGENCY_STOP)
    assert -8.0 - 1e-9 <= info["signals"]["accel"] < -4.0


def test_signal_predictor_contract():
    check_signal_predictor(DrivingEnv(config=SINGLE))


def test_prediction_of_coasting_on_an_empty_road_matches_the_env():
    env = DrivingEnv(config={**EMPTY, "traffic_lights": False})
    env.reset(seed=0, options={"route": _quiet_route(env, 1)})
    plan = np.array([[0, 1, 2]])
    predicted = env.predict_signals(plan)
    for k, action in enumerate(plan[0]):
        _, _, _, _, info = env.step(action)
        assert info["signals"]["speed"] == pytest.approx(predicted["speed"][0, k], abs=1e-6)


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


def test_route_score_multiplies_coefficients():
    score = RouteScore(route_length=100.0)
    score.record("red_light")
    score.record("collisions_vehicle")
    metrics = score.metrics(50.0)
    expected = PENALTY_COEFFICIENTS["red_light"] * PENALTY_COEFFICIENTS["collisions_vehicle"]
    assert metrics["score_penalty"] == pytest.approx(expected)
    assert metrics["score_composed"] == pytest.approx(50.0 * expected)


def test_driver_bars_on_the_40_eval_routes() -> None:
    """The issue's driver bars on the single-intersection layout (the grid's are measured by
    benchmarks/driving_drivers.py): the expert finishes >= 90% of eval routes with no
    infraction; the lapse driver at default rates has >= 10 collisions and >= 10 red-light runs."""
    env = gym.make("evoplan/Driving-v0", config={"layout": "single", "split": "eval"})
    expert = drive_routes(env, ExpertDriver(env), 40)
    assert expert.successes >= 36
    lapse = drive_routes(env, LapseDriver(), 40)
    assert lapse.infractions["collisions_vehicle"] >= 10
    assert lapse.infractions["red_light"] >= 10
