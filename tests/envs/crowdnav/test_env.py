"""CrowdNav-v0 as a Gymnasium env: API contract, determinism, prediction, metrics, causes."""

from __future__ import annotations

import dataclasses
import gc
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import evoplan_gym  # noqa: F401
from evoplan_gym.config import ConfigError
from evoplan_gym.envs.crowdnav.env import COLLISION_CAUSES, CrowdNavEnv
from evoplan_gym.envs.crowdnav.episodes import HumanScript
from evoplan_gym.envs.crowdnav.robot import Action
from evoplan_gym.envs.crowdnav.sensing import KINEMATIC_SIGNALS, SIGNAL_NAMES
from evoplan_gym.predictor import check_signal_predictor, find_signal_predictor
from tests.helpers.crowdnav_scenarios import person

ENV_ID = "evoplan/CrowdNav-v0"
METRIC_KEYS = {
    "success",
    "collision",
    "collision_cause",
    "wall_contacts",
    "path_length",
    "time",
    "min_clearance",
    "intimate_frac",
    "personal_frac",
    "social_frac",
    "p_int",
}


def make(**config: object) -> CrowdNavEnv:
    return CrowdNavEnv(config=dict(config))


def run(env: gym.Env, seed: int, steps: int, action_seed: int = 0) -> list:
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    frames = [(obs, info)]
    for _ in range(steps):
        out = env.step(int(rng.choice(4, p=[0.1, 0.6, 0.15, 0.15])))
        frames.append(out)
        if out[2] or out[3]:
            break
    return frames


def test_check_env_passes_without_warnings() -> None:
    for observation in ("vector", "dict"):
        env = make(observation=observation, num_humans=10)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env, skip_render_check=True)
        assert [str(w.message) for w in caught] == []


def test_registered_and_configurable_through_make() -> None:
    env = gym.make(ENV_ID, config={"split": "val_unseen", "num_humans": 3})
    obs, info = env.reset(seed=1)
    assert env.unwrapped.config.split == "val_unseen"
    assert info["episode_id"].startswith("val_unseen")
    assert len(env.unwrapped.humans_radius) == 3
    assert env.observation_space.contains(obs)


def test_same_seed_same_episode_bit_for_bit() -> None:
    a = run(make(num_humans=15), seed=7, steps=120)
    b = run(make(num_humans=15), seed=7, steps=120)
    assert len(a) == len(b)
    for fa, fb in zip(a, b, strict=True):
        for xa, xb in zip(fa, fb, strict=True):
            if isinstance(xa, np.ndarray):
                assert np.array_equal(xa, xb)
            else:
                assert xa == xb


def test_episode_id_option_picks_the_episode() -> None:
    env = make(split="val_unseen")
    _, info = env.reset(seed=0)
    chosen = info["episode_id"]
    _, again = make(split="val_unseen").reset(seed=123, options={"episode_id": chosen})
    assert again["episode_id"] == chosen
    with pytest.raises(KeyError):
        env.reset(options={"episode_id": "val_unseen-no-such"})
    with pytest.raises(ValueError, match="episode_id"):
        env.reset(options={"episod": 3})
    with pytest.raises(TypeError, match="Episode"):
        env.reset(options={"episode": 3})


def test_signals_every_step_finite_and_complete() -> None:
    for obs_info in run(make(num_humans=20), seed=3, steps=60):
        info = obs_info[-1]
        assert set(info["signals"]) == set(SIGNAL_NAMES)
        assert all(np.isfinite(v) for v in info["signals"].values())


@pytest.mark.parametrize("prediction", ["constant_velocity", "turn_back", "social_force"])
def test_the_predictor_protocol_holds(prediction: str) -> None:
    env = gym.make(ENV_ID, config={"num_humans": 12, "human_prediction": prediction})
    predictor = find_signal_predictor(env)
    assert predictor.safe_action == Action.STOP
    check_signal_predictor(env, seed=0, horizon=5, num_steps=10)
    assert env.get_wrapper_attr("predict_signals") is not None


def test_frozen_humans_one_step_prediction_equals_the_stepped_env() -> None:
    env = make(human_motion="static", num_humans=15)
    env.reset(seed=5)
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(40):
        action = int(rng.choice(4, p=[0.2, 0.5, 0.15, 0.15]))
        predicted = env.predict_signals(np.array([[action]]))
        touching = env._touching_walls > 0
        _, _, terminated, _, info = env.step(action)
        if touching or env._wall_touched or terminated:
            break  # contacts are physics the model does not simulate
        for name in SIGNAL_NAMES:
            assert predicted[name][0, 0] == pytest.approx(
                info["signals"][name], rel=1e-9, abs=1e-9
            ), name
        checked += 1
    assert checked >= 10


def test_social_force_prediction_follows_the_crowd_the_env_then_steps() -> None:
    """``human_prediction="social_force"``: with the robot at rest, the predicted clearances over
    K steps are the stepped world's to 1 mm (pymunk's contacts between humans aside), where
    constant velocity is off by decimetres; predicting changes nothing of the env, the walkers'
    route progress included."""
    worst_constant = 0.0
    for seed in range(4):
        env = make(num_humans=20, split="val_unseen", human_prediction="social_force")
        plain = make(num_humans=20, split="val_unseen")
        for e in (env, plain):
            e.reset(seed=seed)
            for _ in range(12):  # the crowd gets going; the robot stays at rest
                e.step(int(Action.STOP))
        bodies, targets = env.bodies.copy(), env.crowd.targets
        legs = env.crowd.legs_completed.copy()
        still = np.zeros((1, 5), np.int64)
        predicted = env.predict_signals(still)
        constant = plain.predict_signals(still)
        assert (env.bodies == bodies).all() and (env.crowd.targets == targets).all()
        assert (env.crowd.legs_completed == legs).all()
        for k in range(5):
            measured = env.step(int(Action.STOP))[4]["signals"]["ped_clearance"]
            assert predicted["ped_clearance"][0, k] == pytest.approx(measured, abs=1e-3)
            worst_constant = max(worst_constant, abs(constant["ped_clearance"][0, k] - measured))
    assert worst_constant > 0.1


def _optimism(env: CrowdNavEnv, steps: int, horizon: int = 7) -> list[float]:
    """For each of ``steps`` steps of a robot at rest: how far the predicted ``ped_clearance``
    of the next ``horizon`` steps exceeded the measured one at worst (> 0: optimistic)."""
    predicted, measured = [], []
    for _ in range(steps + horizon):
        predicted.append(env.predict_signals(np.zeros((1, horizon), np.int64))["ped_clearance"][0])
        measured.append(env.step(int(Action.STOP))[4]["signals"]["ped_clearance"])
    return [max(predicted[t][k] - measured[t + k] for k in range(horizon)) for t in range(steps)]


def test_turn_back_prediction_covers_a_walker_turning_round() -> None:
    """``human_prediction="turn_back"``: a walker leaving a robot at rest, turning round at its
    waypoint and at its start and coming back, is never predicted farther away than it then
    is, through both turns, where constant velocity is optimistic by metres (it turns back
    slowly: the remembered walking speed covers it re-accelerating)."""
    worst = {}
    for prediction in ("constant_velocity", "turn_back"):
        env = make(split="val_unseen", human_prediction=prediction)
        open_start(env)
        scripted(env, person(ahead(env, 1.2), [ahead(env, 2.6)], speed=1.0))
        worst[prediction] = max(_optimism(env, steps=17))
    assert worst["turn_back"] <= 0.01
    assert worst["constant_velocity"] > 1.0


def test_turn_back_prediction_is_never_bolder_than_constant_velocity() -> None:
    """Constant velocity is one of its hypotheses, so every distance and time it predicts is at
    most constant velocity's and the approach rate at least; the robot's own signals and the
    count of people around (each person once) are the same; with everyone standing still it is
    constant velocity exactly. On the crowd of real episodes it is optimistic at far fewer
    predicted ticks."""
    rng = np.random.default_rng(0)
    same = {*KINEMATIC_SIGNALS, "crowd_count"}
    for seed in range(3):
        turn_back = make(num_humans=20, split="val_unseen", human_prediction="turn_back")
        plain = make(num_humans=20, split="val_unseen")
        for env in (turn_back, plain):
            env.reset(seed=seed)
        for _ in range(40):
            plans = rng.integers(0, 4, size=(6, 7))
            bold, careful = plain.predict_signals(plans), turn_back.predict_signals(plans)
            for name in SIGNAL_NAMES:
                if name == "ped_approach_rate":
                    assert (careful[name] >= bold[name]).all(), name
                elif name in same:
                    assert (careful[name] == bold[name]).all(), name
                else:
                    assert (careful[name] <= bold[name]).all(), name
            action = int(rng.choice(4, p=[0.1, 0.6, 0.15, 0.15]))
            if any(env.step(action)[2] for env in (turn_back, plain)):
                break
    still = make(num_humans=20, split="val_unseen", human_motion="static")
    still_turn_back = make(
        num_humans=20, split="val_unseen", human_motion="static", human_prediction="turn_back"
    )
    for env in (still, still_turn_back):
        env.reset(seed=1)
        env.step(int(Action.FORWARD))
    plans = rng.integers(0, 4, size=(6, 7))
    for name, value in still.predict_signals(plans).items():
        assert (still_turn_back.predict_signals(plans)[name] == value).all(), name
    misses = {}
    for prediction in ("constant_velocity", "turn_back"):
        ticks = []
        for seed in range(4):
            env = make(num_humans=20, split="val_unseen", human_prediction=prediction)
            env.reset(seed=seed)
            ticks += _optimism(env, steps=40)
        misses[prediction] = np.mean(np.array(ticks) > 0.05)
    assert misses["turn_back"] < 0.5 * misses["constant_velocity"]


def test_signals_along_hypotheses_of_the_same_people_count_them_once() -> None:
    """Humans given twice (two identical hypotheses) give the signals of humans given once, the
    crowd count included; a shape that is not a multiple of the people is refused."""
    env = make(num_humans=20, split="val_unseen")
    env.reset(seed=2)
    for _ in range(6):
        env.step(int(Action.FORWARD))
    roll = env.predict_robot(np.tile(np.arange(4)[:, None], (1, 5)))
    humans = env.bodies[:-1]
    pos = humans[None, :, :2] + np.arange(1, 6)[:, None, None] * 0.25 * humans[None, :, 2:]
    vel = np.broadcast_to(humans[:, 2:], pos.shape)
    once = env.signals_along(roll, pos, vel)
    twice = env.signals_along(roll, np.concatenate([pos, pos], 1), np.concatenate([vel, vel], 1))
    assert once["crowd_count"].max() > 0
    for name in SIGNAL_NAMES:
        assert (twice[name] == once[name]).all(), name
    with pytest.raises(ValueError, match="humans_pos and humans_vel"):
        env.signals_along(roll, pos[:, :-1], vel[:, :-1])


def test_predicted_poses_slide_along_walls_as_the_physics_does() -> None:
    # Forward-biased plans with no humans run into walls again and again; each executed K-step
    # plan must land where the physics puts the robot, contacts included (single-wall contacts:
    # pymunk's solver is reproduced exactly; these seeds touch no corner).
    env = make(split="val_unseen", num_humans=0)
    touching, compared = 0, 0
    for seed in range(3):
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        for t in range(300):
            if t % 5 == 0:
                plan = rng.choice(4, size=5, p=[0.05, 0.8, 0.075, 0.075])
                predicted = env.predict_signals(plan[None])
                roll = env.predict_robot(plan[None])
            _, _, terminated, truncated, info = env.step(int(plan[t % 5]))
            k = t % 5
            assert roll["x"][0, k] == pytest.approx(env.state.x[0], abs=1e-9)
            assert roll["y"][0, k] == pytest.approx(env.state.y[0], abs=1e-9)
            for name in ("speed", "accel", "jerk", "min_clearance", "front_obstacle_clearance"):
                assert predicted[name][0, k] == pytest.approx(info["signals"][name], abs=1e-9)
            touching += env._touching_walls > 0
            compared += 1
            if terminated or truncated:
                break
    assert touching > compared / 2  # the walls were in play most of the time
    # Held against a wall, the prediction stays at the physics' contact depth instead of
    # passing through the wall (the former predictor went below -0.7 m here).
    assert env._touching_walls > 0
    ahead = env.predict_signals(np.full((1, 5), int(Action.FORWARD)))
    assert ahead["min_clearance"].min() > -0.2


def test_a_freed_space_of_an_earlier_episode_leaves_the_wall_count_alone() -> None:
    # pymunk calls `separate` when it frees a space; the garbage collector frees a finished
    # episode's space at some later step, which must not change the episode now running.
    env = make(split="val_unseen", num_humans=0)

    def into_wall() -> None:
        env.reset(seed=0)
        for _ in range(200):
            env.step(int(Action.FORWARD))
            if env._touching_walls:
                return
        raise AssertionError("never reached a wall")

    into_wall()
    old = env.space
    into_wall()
    count = env._touching_walls
    del old
    gc.collect()
    assert env._touching_walls == count


def test_episode_metrics_at_truncation_have_exactly_the_keys() -> None:
    env = make(max_episode_steps=5, num_humans=5)
    env.reset(seed=0)
    for _ in range(5):
        _, _, terminated, truncated, info = env.step(Action.STOP)
    assert truncated and not terminated
    metrics = info["episode_metrics"]
    assert set(metrics) == METRIC_KEYS
    assert metrics["time"] == pytest.approx(5 * 0.25)
    assert metrics["success"] is False and metrics["collision_cause"] is None
    assert (
        0.0 <= metrics["intimate_frac"] <= metrics["personal_frac"] <= metrics["social_frac"] <= 1
    )


def test_num_humans_override_is_deterministic() -> None:
    for count in (0, 1, 50):
        env = make(num_humans=count)
        env.reset(seed=2)
        assert len(env.humans_radius) == count
    a, b = make(num_humans=30), make(num_humans=30)
    a.reset(seed=4)
    b.reset(seed=4)
    assert np.array_equal(a.bodies, b.bodies)


def test_bad_config_is_rejected_by_name() -> None:
    with pytest.raises(ConfigError, match="num_humnas"):
        make(num_humnas=3)
    with pytest.raises(ConfigError, match=r"robot\.cruise_sped"):
        make(robot={"cruise_sped": 1.0})
    with pytest.raises(ConfigError, match="num_humans"):
        make(num_humans=51)
    with pytest.raises(ConfigError, match="split"):
        make(split="test")
    with pytest.raises(ValueError, match="action"):
        env = make()
        env.reset(seed=0)
        env.step(7)


def test_vector_envs_and_pickling() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    vec = gym.make_vec(ENV_ID, num_envs=2, config={"num_humans": 5})
    obs, _ = vec.reset(seed=0)
    assert obs.shape[0] == 2
    vec.step(np.array([1, 1]))
    vec.close()
    for cls in (DummyVecEnv, SubprocVecEnv):
        # "module:id" imports evoplan_gym in fresh worker processes too.
        venv = cls([lambda: gym.make(f"evoplan_gym:{ENV_ID}", config={"num_humans": 5})] * 2)
        venv.seed(0)
        venv.reset()
        venv.step(np.array([1, 2]))
        venv.close()
    env = make(num_humans=8)
    env.reset(seed=0)
    env.step(1)
    clone = pickle.loads(pickle.dumps(env))
    a, b = env.step(1), clone.step(1)
    assert np.array_equal(a[0], b[0]) and a[4]["signals"] == b[4]["signals"]


def test_rgb_array_render() -> None:
    env = make(num_humans=5)
    env = CrowdNavEnv(config={"num_humans": 5}, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.std() > 0


def test_fixed_frame_size_and_overlay_leave_the_episode_unchanged() -> None:
    """frame_size gives one frame size over layouts of different sizes; rendering (with the
    overlay) changes nothing the episode does."""
    plain = CrowdNavEnv(config={"split": "val_unseen"})
    drawn = CrowdNavEnv(
        config={"split": "val_unseen"}, render_mode="rgb_array", frame_size=(320, 240), overlay=True
    )
    ids = plain.episodes.ids
    episodes = [
        ids[0],
        next(i for i in ids if plain.episodes[i].layout_id != plain.episodes[ids[0]].layout_id),
    ]
    shapes, sizes = set(), set()
    for episode_id in episodes:
        a, _ = plain.reset(seed=1, options={"episode_id": episode_id})
        b, _ = drawn.reset(seed=1, options={"episode_id": episode_id})
        sizes.add((drawn.layout.width, drawn.layout.height))
        for action in (1, 1, 2, 1, 3, 0, 1):
            frame = drawn.render()
            shapes.add(frame.shape)
            a, ra, *_ = plain.step(action)
            b, rb, *_ = drawn.step(action)
            assert np.array_equal(a, b) and ra == rb
        assert drawn.overlay_lines() == [
            f"step 7  t = {7 * drawn.limits.step_s:.2f} s",
            "action FORWARD",
            f"speed {drawn.state.speed[0]:.2f} m/s",
        ]
    assert len(sizes) == 2 and shapes == {(240, 320, 3)}
    bare = CrowdNavEnv(
        config={"split": "val_unseen"}, render_mode="rgb_array", frame_size=(320, 240)
    )
    bare.reset(seed=1, options={"episode_id": episodes[-1]})
    drawn.reset(seed=1, options={"episode_id": episodes[-1]})
    assert not np.array_equal(bare.render(), drawn.render())  # the overlay is drawn


# ---------------------------------------------------------------- scripted collision causes
def open_start(env: CrowdNavEnv, clearance: float = 3.5) -> str:
    """A val_unseen episode whose robot starts with `clearance` m free ahead and around."""
    for seed in range(200):
        _, info = env.reset(seed=seed)
        s = info["signals"]
        if s["front_obstacle_clearance"] >= clearance and s["min_clearance"] >= 1.2:
            return info["episode_id"]
    raise AssertionError("no open start found")


def scripted(env: CrowdNavEnv, *humans: HumanScript) -> None:
    episode_id = open_start(env)
    episode = dataclasses.replace(env.episodes[episode_id], humans=tuple(humans))
    env.reset(options={"episode": episode})


def ahead(env: CrowdNavEnv, forward: float, left: float = 0.0) -> tuple[float, float]:
    yaw = float(env.state.yaw[0])
    x, y = env.robot_position()
    return (
        float(x + forward * np.cos(yaw) - left * np.sin(yaw)),
        float(y + forward * np.sin(yaw) + left * np.cos(yaw)),
    )


def drive(env: CrowdNavEnv, action: int, steps: int = 40) -> dict:
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return info
    raise AssertionError("no episode end")


def test_cause_avoidable_walking_into_a_standing_person() -> None:
    env = make(split="val_unseen")
    open_start(env)
    scripted(env, person(ahead(env, 1.6)))
    info = drive(env, Action.FORWARD)
    assert info["episode_metrics"]["collision_cause"] == "avoidable"
    assert info["episode_metrics"]["collision"] is True


def test_cause_human_into_static_robot() -> None:
    env = make(split="val_unseen")
    open_start(env)
    scripted(env, person(ahead(env, 3.0), [ahead(env, -3.0)], speed=1.2))
    info = drive(env, Action.STOP)
    assert info["episode_metrics"]["collision_cause"] == "human_into_static"


def test_cause_trajectory_crossing_from_the_side() -> None:
    env = make(split="val_unseen")
    open_start(env)
    scripted(env, person(ahead(env, 1.4, 2.2), [ahead(env, 1.4, -3.0)], speed=1.3))
    info = drive(env, Action.FORWARD)
    assert info["episode_metrics"]["collision_cause"] == "trajectory_crossing"
    assert set(COLLISION_CAUSES) >= {info["episode_metrics"]["collision_cause"]}
