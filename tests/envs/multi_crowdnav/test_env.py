"""multi_crowdnav_v0: PettingZoo's API tests, the per-agent model, termination and metrics."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

from evoplan_gym.envs import multi_crowdnav_v0
from evoplan_gym.envs.crowdnav.sensing import SIGNAL_NAMES
from evoplan_gym.envs.multi_crowdnav.env import SIGNAL_NAMES_MULTI, robot_signals
from tests.helpers.multi_scenarios import convoy, crossing, head_on

SMALL = {"num_humans": 5, "max_episode_steps": 30}
ROOT = Path(__file__).parents[3]


def test_parallel_api_test_passes():
    parallel_api_test(multi_crowdnav_v0.parallel_env(3, SMALL), num_cycles=40)


def test_parallel_seed_test_passes():
    parallel_seed_test(lambda: multi_crowdnav_v0.parallel_env(3, SMALL))


def test_aec_api_test_passes():
    api_test(multi_crowdnav_v0.env(3, SMALL), num_cycles=40)


def test_every_argument_has_a_default_and_spaces_are_crowdnavs():
    import gymnasium as gym

    env = multi_crowdnav_v0.parallel_env()
    single = gym.make("evoplan/CrowdNav-v0")
    assert env.possible_agents == [f"robot_{i}" for i in range(4)]
    for agent in env.possible_agents:
        assert env.observation_space(agent) == single.observation_space
        assert env.action_space(agent) == single.action_space
    assert env.signal_names[: len(SIGNAL_NAMES)] == SIGNAL_NAMES


def test_import_of_the_package_does_not_load_pettingzoo():
    code = (
        "import sys, json, evoplan_gym, evoplan_gym.envs\n"
        "before = 'pettingzoo' in sys.modules\n"
        "from evoplan_gym.envs import multi_crowdnav_v0\n"
        "print(json.dumps([before, 'pettingzoo' in sys.modules]))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert json.loads(result.stdout.splitlines()[-1]) == [False, True]


def test_same_seed_same_episode_bit_for_bit():
    def roll() -> list[np.ndarray]:
        env = multi_crowdnav_v0.parallel_env(3, {"num_humans": 10})
        observations, _ = env.reset(seed=7)
        out = [np.concatenate(list(observations.values()))]
        rng = np.random.default_rng(0)
        for _ in range(20):
            if not env.agents:
                break
            observations, *_ = env.step({a: int(rng.integers(4)) for a in env.agents})
            out.append(np.concatenate(list(observations.values())))
        return out

    first, second = roll(), roll()
    assert len(first) == len(second)
    assert all(np.array_equal(a, b) for a, b in zip(first, second, strict=True))


def test_robots_start_apart_with_goals_in_range():
    env = multi_crowdnav_v0.parallel_env(4, {"split": "val_unseen", "num_humans": 20})
    for episode_id in env.episode_ids[::400]:
        env.reset(options={"episode_id": episode_id})
        assert env.episode is not None
        starts = np.array(env.episode.starts)[:, :2]
        gaps = np.linalg.norm(starts[:, None] - starts[None], axis=-1)
        assert gaps[~np.eye(4, dtype=bool)].min() >= 1.5
        for field, start in zip(env.fields, starts, strict=True):
            assert 5.0 <= float(field.distance_at(start)) <= 20.0 + 0.2


def test_prediction_is_what_the_env_then_reports():
    """Static humans and a robot standing still: the model is exact, robot-robot included."""
    env = multi_crowdnav_v0.parallel_env(2, {"human_motion": "static"})
    env.reset(options={"episode": crossing()})
    plan = np.array([[1, 1, 2, 1]])
    predicted = env.predict_signals("robot_0", plan)
    for k, action in enumerate(plan[0]):
        _, _, _, _, infos = env.step({"robot_0": int(action), "robot_1": 0})
        for name in SIGNAL_NAMES_MULTI:
            assert predicted[name][0, k] == pytest.approx(
                infos["robot_0"]["signals"][name], abs=1e-9
            )


def test_known_plans_predict_the_other_robot_exactly():
    """Robot 1's prediction with robot 0's plan matches the stepped world; at constant
    velocity (robot 0 at rest) it does not."""
    env = multi_crowdnav_v0.parallel_env(2, {"human_motion": "static"})
    env.reset(options={"episode": crossing()})
    plan = [1, 1, 1, 1, 1]
    mine = np.array([[1, 1, 1, 1, 1]])
    known = env.predict_signals("robot_1", mine, {"robot_0": plan})
    blind = env.predict_signals("robot_1", mine)
    measured = []
    for action in plan:
        _, _, _, _, infos = env.step({"robot_0": action, "robot_1": 1})
        measured.append(infos["robot_1"]["signals"]["robot_clearance"])
    np.testing.assert_allclose(known["robot_clearance"][0], measured, atol=1e-9)
    assert blind["robot_clearance"][0, -1] > measured[-1] + 0.1


def test_predictions_slide_along_walls_as_the_physics_does():
    """Forward-biased plans with no humans run both robots into walls again and again; robot
    0's prediction, robot 1's plan known, lands where the physics puts both: exactly against
    one wall (pymunk's solver, as CrowdNav-v0's predictor reproduces it), within 1 cm once a
    robot is in a corner."""
    env = multi_crowdnav_v0.parallel_env(2, {"num_humans": 0, "split": "val_unseen"})
    touching, compared = 0, 0
    for seed in range(3):
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        for t in range(200):
            if t % 5 == 0:
                plans = rng.choice(4, size=(2, 5), p=[0.05, 0.8, 0.075, 0.075])
                predicted = env.predict_signals("robot_0", plans[:1], {"robot_1": plans[1]})
                corner = False
            k = t % 5
            _, _, terminations, truncations, infos = env.step(
                {"robot_0": int(plans[0, k]), "robot_1": int(plans[1, k])}
            )
            if any(terminations.values()) or any(truncations.values()):
                break  # a robot-robot contact is physics the model does not simulate
            corner = corner or bool(env._touching_walls.max() > 1)
            signals = infos["robot_0"]["signals"]
            for name in (
                "speed",
                "accel",
                "min_clearance",
                "front_obstacle_clearance",
                "robot_clearance",
            ):
                assert predicted[name][0, k] == pytest.approx(
                    signals[name], abs=1e-2 if corner else 1e-9
                ), name
            touching += bool(env._touching_walls.any())
            compared += 1
    assert compared >= 100 and touching > compared / 3  # the walls were in play


def test_reactive_humans_follow_the_crowd_the_env_then_steps():
    """With the humans stepped by the crowd's social force towards the robots where the
    prediction puts them (robot 0 at rest, robot 1's plan known), robot 0's predicted
    clearances are the stepped world's to 1 mm (pymunk's contacts between humans aside), where
    constant velocity is off by decimetres; the prediction changes nothing, the walkers' route
    progress included."""
    env = multi_crowdnav_v0.parallel_env(2, {"num_humans": 20, "split": "val_unseen"})
    worst_constant = 0.0
    for seed in range(4):
        env.reset(seed=seed)
        for _ in range(12):  # the crowd gets going
            env.step({"robot_0": 0, "robot_1": 1})
        bodies, targets = env.bodies.copy(), env.crowd.targets
        legs = env.crowd.legs_completed.copy()
        plan = [1, 1, 2, 1, 1]
        still = np.zeros((1, 5), np.int64)
        reactive = env.predict_signals("robot_0", still, {"robot_1": plan}, reactive=True)
        constant = env.predict_signals("robot_0", still, {"robot_1": plan})
        assert (env.bodies == bodies).all() and (env.crowd.targets == targets).all()
        assert (env.crowd.legs_completed == legs).all()
        for k, action in enumerate(plan):
            _, _, _, _, infos = env.step({"robot_0": 0, "robot_1": action})
            measured = infos["robot_0"]["signals"]["ped_clearance"]
            assert reactive["ped_clearance"][0, k] == pytest.approx(measured, abs=1e-3)
            worst_constant = max(worst_constant, abs(constant["ped_clearance"][0, k] - measured))
    assert worst_constant > 0.1


def test_robot_signals_match_a_sampled_reference():
    rng = np.random.default_rng(3)
    pos, vel = rng.uniform(-3, 3, (50, 2)), rng.uniform(-1, 1, (50, 2))
    others, others_vel = rng.uniform(-3, 3, (50, 3, 2)), rng.uniform(-1, 1, (50, 3, 2))
    out = robot_signals(pos, vel, others, others_vel, 0.25, 5.0, 10.0)
    times = np.linspace(0.0, 10.0, 100_001)
    for m in range(50):
        d = others[m] - pos[m]
        centre = np.linalg.norm(d, axis=-1)
        assert out["robot_clearance"][m] == pytest.approx(min((centre - 0.5).min(), 5.0))
        rel = others_vel[m] - vel[m]
        gaps = np.linalg.norm(d[None] + times[:, None, None] * rel[None], axis=-1) - 0.5
        touching = np.flatnonzero((gaps <= 0).any(axis=1))
        expected = times[touching[0]] if len(touching) else 10.0
        assert out["robot_ttc"][m] == pytest.approx(expected, abs=2e-4)


def test_head_on_robots_collide_and_leave_the_agents():
    env = multi_crowdnav_v0.parallel_env(2)
    env.reset(options={"episode": head_on()})
    for _ in range(40):
        _, rewards, terminations, _, infos = env.step({a: 1 for a in env.agents})
        if any(terminations.values()):
            break
    assert terminations == {"robot_0": True, "robot_1": True}
    assert env.agents == []
    for agent in ("robot_0", "robot_1"):
        metrics = infos[agent]["episode_metrics"]
        assert metrics["robot_collision"] and not metrics["human_collision"]
        assert metrics["collision_with"] == "robot" and not metrics["success"]
        assert metrics["min_robot_clearance"] <= 0.05
        assert rewards[agent] < -9  # the collision term


def test_a_finished_robot_blocks_no_one():
    """Robot 0 reaches its goal on robot 1's way and leaves the floor: robot 1 drives through."""
    env = multi_crowdnav_v0.parallel_env(2)
    env.reset(options={"episode": convoy()})
    done: dict[str, dict[str, object]] = {}
    while env.agents:
        gone = "robot_0" in done  # before this step: nobody else on the floor
        _, _, terminations, truncations, infos = env.step({a: 1 for a in env.agents})
        for agent in terminations:
            if terminations[agent] or truncations[agent]:
                done[agent] = infos[agent]["episode_metrics"]
        if gone:
            assert infos["robot_1"]["signals"]["robot_clearance"] == 5.0
    assert done["robot_0"]["success"] and done["robot_1"]["success"]
    assert not done["robot_1"]["collision"]
    assert done["robot_0"]["time"] < done["robot_1"]["time"]


def test_bad_actions_and_options_name_the_fix():
    env = multi_crowdnav_v0.parallel_env(2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions\['robot_0'\] must be an int in 0..3"):
        env.step({"robot_0": 7, "robot_1": 0})
    with pytest.raises(ValueError, match="no action for live agent 'robot_1'"):
        env.step({"robot_0": 0})
    with pytest.raises(ValueError, match="num_robots=2"):
        env.reset(options={"episode": crossing().__class__(crossing().episode, (), ())})
    with pytest.raises(ValueError, match="observation: expected one of 'vector', 'dict'"):
        multi_crowdnav_v0.parallel_env(2, {"observation": "pixels"})


def test_step_profiles_are_each_robots_step_profile_and_at_rest_fields_are_separate():
    from evoplan_gym.envs.crowdnav.robot import (
        DiffDriveLimits,
        RobotState,
        step_profile,
        step_profiles,
    )

    limits = DiffDriveLimits()
    rng = np.random.default_rng(3)
    speed, yaw_rate = rng.uniform(0.0, 1.2, 6), rng.uniform(-1.5, 1.5, 6)
    actions = np.array([0, 1, 2, 3, 1, 2])
    got = step_profiles(limits, speed, yaw_rate, actions)
    for n in range(6):
        want = np.stack(step_profile(limits, speed[n], yaw_rate[n], int(actions[n])))
        assert (got[n] == want).all()
    state = RobotState.at_rest(np.zeros((3, 3)))
    state.speed[0] = 1.0
    assert state.yaw_rate[0] == 0.0 and state.accel[0] == 0.0


def test_dict_observations_are_crowdnavs_dict_around_the_vector():
    """observation: "dict": PettingZoo's API test passes; each robot's dict holds the vector
    the vector mode gives, its own pose and goal, and the humans."""
    parallel_api_test(
        multi_crowdnav_v0.parallel_env(2, {**SMALL, "observation": "dict"}), num_cycles=10
    )
    plain = multi_crowdnav_v0.parallel_env(3, SMALL)
    rich = multi_crowdnav_v0.parallel_env(3, {**SMALL, "observation": "dict"})
    vectors, _ = plain.reset(seed=4)
    dicts, _ = rich.reset(seed=4)
    for _ in range(5):
        for agent, obs in dicts.items():
            assert rich.observation_space(agent).contains(obs)
            assert (obs["vector"] == vectors[agent]).all()
            i = rich.possible_agents.index(agent)
            assert obs["robot"][:3].tolist() == [
                rich.state.x[i],
                rich.state.y[i],
                rich.state.yaw[i],
            ]
            assert (obs["goal"] == rich.goals[i]).all() and obs["humans_mask"].sum() == 5
            assert (obs["humans"][:5, :2] == rich.bodies[:5, :2]).all()
        actions = {a: 1 for a in plain.agents}
        vectors, *_ = plain.step(actions)
        dicts, *_ = rich.step(actions)
