"""LearnedPredictor: the contract, a held-out error well below holding the signal, save/load,
the same window online as in training, rollout files, ``evoplan fit-predictor``, and the
per-signal conformal bounds (their coverage on fresh episodes, the safe sides of a formula,
rollouts collected under a shield)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from evoplan_gym.cli import main
from evoplan_gym.predictor import check_signal_predictor
from evoplan_gym.predictors import (
    LearnedPredictor,
    SignalBounds,
    SignalModel,
    SnapshotPredictor,
    calibrate_bounds,
    collect_rollouts,
    fit_signal_model,
    load_rollouts,
    safe_directions,
    save_rollouts,
)
from evoplan_gym.predictors.learned import _windows
from evoplan_gym.stl import parse
from evoplan_gym.traces import TraceFileError
from evoplan_gym.wrappers import ShieldWrapper
from tests.predictors.test_snapshot import cartpole_signals

NAMES = ("x", "theta")


def cartpole_with_signals() -> SnapshotPredictor:
    # SnapshotPredictor only adds info["signals"] here; the LearnedPredictor above it predicts.
    return SnapshotPredictor(
        gym.make("CartPole-v1"), cartpole_signals, signal_names=NAMES, safe_action=0
    )


@pytest.fixture(scope="module")
def fitted() -> tuple[SignalModel, object]:
    return fit_signal_model(
        cartpole_with_signals(),
        signal_names=NAMES,
        safe_action=0,
        episodes=30,
        horizon=3,
        window=2,
        obs_window=2,
        hidden=32,
        epochs=40,
        progress=False,
    )


def test_learned_cartpole_predictor_beats_holding_and_round_trips(fitted, tmp_path: Path) -> None:
    model, report = fitted
    # theta changes by ~0.02 rad over 3 steps; the model is much closer than holding it constant.
    assert report.median["theta"][2] < 0.5 * report.hold_median["theta"][2], report.table()
    learned = LearnedPredictor(cartpole_with_signals(), model)
    check_signal_predictor(learned, horizon=3, num_steps=10)
    loaded = LearnedPredictor(
        cartpole_with_signals(), SignalModel.load(model.save(tmp_path / "m.pt"))
    )
    plans = np.random.default_rng(0).integers(0, 2, size=(8, 2))
    for wrapped in (learned, loaded):
        wrapped.reset(seed=9)
        wrapped.step(1)
    a, b = learned.predict_signals(plans), loaded.predict_signals(plans)
    assert all(np.array_equal(a[name], b[name]) for name in NAMES)


def test_online_window_is_the_one_trained_on(fitted) -> None:
    """What LearnedPredictor feeds the model at step t equals the training sample of step t."""
    model, _ = fitted
    env = LearnedPredictor(cartpole_with_signals(), model)
    obs, info = env.reset(seed=3)
    signals, seen, online = [cartpole_signals(env, obs, info)], [obs], []
    plan = np.array([[1, 0, 1]])
    for action in (0, 1, 1, 0, 1):
        online.append(env.predict_signals(plan)["theta"][0])
        obs, _, _, _, info = env.step(action)
        signals.append(info["signals"])
        seen.append(obs)
    history = _windows(np.array([[s[n] for n in NAMES] for s in signals]), model.window)
    observed = _windows(np.array(seen, np.float64), model.obs_window)
    for t, predicted in enumerate(online):
        offline = model.predict(history[t], observed[t], plan)[0, :, 1]
        np.testing.assert_array_equal(predicted, offline)


def test_fit_from_a_rollout_file_equals_the_fit_from_memory(tmp_path: Path) -> None:
    env = cartpole_with_signals()
    rollouts = collect_rollouts(env, NAMES, 6, seed=1, progress=False)
    settings = {"signal_names": NAMES, "safe_action": 0, "n_actions": 2, "horizon": 2}
    settings |= {"hidden": 8, "epochs": 2, "progress": False}
    for suffix in (".npz", ".csv"):
        path = save_rollouts(tmp_path / f"r{suffix}", rollouts, NAMES)
        loaded = load_rollouts(path, NAMES)
        assert [r.episode_id for r in loaded] == [r.episode_id for r in rollouts]
        for a, b in zip(loaded, rollouts, strict=True):
            np.testing.assert_array_equal(a.signals, b.signals)
            np.testing.assert_array_equal(a.obs, b.obs)
            np.testing.assert_array_equal(a.actions, b.actions)
    (m1, r1), (m2, r2) = (fit_signal_model(x, **settings) for x in (rollouts, loaded))
    assert m1.window == 4  # the default
    state = np.zeros((m1.window, 2)), np.zeros((1, 4))
    np.testing.assert_array_equal(m1.predict(*state, np.ones((1, 2), np.int64)),
                                  m2.predict(*state, np.ones((1, 2), np.int64)))  # fmt: skip
    assert r1 == r2


def test_a_rollout_file_without_actions_is_refused_naming_the_column(tmp_path: Path) -> None:
    path = tmp_path / "no_action.csv"
    path.write_text("trace_id,x,theta\na,0,0\na,1,1\n")
    with pytest.raises(TraceFileError, match="'action'"):
        load_rollouts(path, NAMES)
    path.write_text("trace_id,x,theta,action\na,0,0,0.5\na,1,1,-1\n")
    with pytest.raises(TraceFileError, match="action indices"):
        load_rollouts(path, NAMES)


def test_plans_longer_than_the_model_are_refused(fitted) -> None:
    env = LearnedPredictor(cartpole_with_signals(), fitted[0])
    env.reset(seed=0)
    with pytest.raises(ValueError, match="horizon"):
        env.predict_signals(np.zeros((1, 4), np.int64))


def test_fit_predictor_cli_fits_crowdnav_from_a_config(tmp_path: Path, capsys) -> None:
    config = tmp_path / "fit.yaml"
    config.write_text(
        f"env: crowdnav\nout: {tmp_path / 'm.pt'}\nepisodes: 6\npolicy: crowdnav-greedy\n"
        "explore: 0.5\nhidden: 16\nepochs: 1\nwindow: 2\n"
    )
    data = tmp_path / "rollouts.npz"
    assert main(["fit-predictor", "--config", str(config), "--save-data", str(data)]) == 0
    out = capsys.readouterr().out
    assert "| ped_clearance |" in out and "held out 1" in out
    model = SignalModel.load(tmp_path / "m.pt")
    assert model.window == 2 and model.obs_dim == 69 and "ped_clearance" in model.names
    # the saved rollouts refit to the same model
    args = ["fit-predictor", "--config", str(config), "--data", str(data)]
    assert main([*args, "--out", str(tmp_path / "again.pt")]) == 0
    again = SignalModel.load(tmp_path / "again.pt")
    assert all(np.array_equal(np.asarray(again.state[k]), np.asarray(v))
               for k, v in model.state.items())  # fmt: skip


def test_fit_predictor_cli_bad_config_names_the_key(tmp_path: Path, capsys) -> None:
    config = tmp_path / "fit.yaml"
    config.write_text(f"env: crowdnav\nout: {tmp_path / 'm.pt'}\nwindows: 3\n")
    assert main(["fit-predictor", "--config", str(config)]) == 2
    assert "windows" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["fit-predictor", "--help"])
    assert "--window" in capsys.readouterr().out


def _online(env: LearnedPredictor, seeds: range, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Predicted and realised theta ``(M, K)``: at each step, the plan the episode then takes."""
    predicted, realised = [], []
    for seed in seeds:
        actions = np.random.default_rng(seed).integers(0, 2, size=500)
        env.reset(seed=seed)
        thetas, made = [], []
        for t, action in enumerate(actions):
            made.append(env.predict_signals(actions[None, t : t + horizon])["theta"][0])
            _, _, terminated, truncated, info = env.step(int(action))
            thetas.append(info["signals"]["theta"])
            if terminated or truncated:
                break
        for t in range(len(thetas) - horizon + 1):
            predicted.append(made[t])
            realised.append(thetas[t : t + horizon])
    return np.array(predicted), np.array(realised)


def test_signal_bounds_cover_fresh_episodes_in_every_band(fitted, tmp_path: Path) -> None:
    """Calibrated on some episodes, the lower bound on theta holds on others at >= 1 - delta of
    the steps, in each band of predicted value, where the raw model's prediction holds at
    about half; the file round-trips; -1 bounds the other side."""
    model, _ = fitted
    rollouts = collect_rollouts(cartpole_with_signals(), NAMES, 60, seed=100, progress=False)
    bounds = calibrate_bounds(model, rollouts, {"theta": 1}, delta=0.1, bands=3)
    assert len(bounds.edges["theta"][0]) == 2 and bounds.samples > 500
    loaded = SignalBounds.load(bounds.save(tmp_path / "b.json"))
    assert loaded == bounds
    raw, real = _online(LearnedPredictor(cartpole_with_signals(), model), range(300, 340), 3)
    bounded, again = _online(
        LearnedPredictor(cartpole_with_signals(), model, tmp_path / "b.json"), range(300, 340), 3
    )
    np.testing.assert_array_equal(real, again)
    assert (real >= raw).mean() < 0.7
    assert (real >= bounded).mean() >= 0.88
    for k in range(3):
        band = np.searchsorted(bounds.edges["theta"][k], raw[:, k], side="right")
        for b in range(3):  # ~200 samples a band and step, correlated within an episode
            held = (real[band == b, k] >= bounded[band == b, k]).mean()
            assert held >= 0.8, (k, b, held)
    upper = calibrate_bounds(model, rollouts, {"theta": -1}, delta=0.1, bands=1)
    shifted = upper.apply(np.zeros((1, 3, 2)))
    assert np.all(shifted[..., 1] >= 0) and np.all(shifted[..., 0] == 0)  # x is left alone


def test_bounds_of_another_model_and_bad_directions_are_refused(fitted, tmp_path: Path) -> None:
    model, _ = fitted
    rollouts = collect_rollouts(cartpole_with_signals(), NAMES, 4, seed=5, progress=False)
    with pytest.raises(ValueError, match=r"\['speed'\]"):
        calibrate_bounds(model, rollouts, {"speed": 1})
    with pytest.raises(ValueError, match=r"\+1 or -1"):
        calibrate_bounds(model, rollouts, {"theta": 0.5})
    bounds = calibrate_bounds(model, rollouts, {"theta": 1})
    other = SignalBounds(("theta",), 3, 0.1, {}, {}, {}, 1)
    with pytest.raises(ValueError, match="recalibrate"):
        LearnedPredictor(cartpole_with_signals(), model, other)
    (tmp_path / "bad.json").write_text('{"delta": 0.1}')
    with pytest.raises(ValueError, match="not a SignalBounds file"):
        LearnedPredictor(cartpole_with_signals(), model, tmp_path / "bad.json")
    assert LearnedPredictor(cartpole_with_signals(), model, bounds).bounds is bounds


def test_safe_directions_follow_the_atoms_through_negation_and_implication() -> None:
    formula = parse(
        "G(gap >= 1) & G(speed <= 3) & G(!(jerk >= 2)) & G(light >= 0.5 -> stop <= 1) & "
        "G(lane >= -1) & G(lane <= 1)"
    )
    assert safe_directions(formula) == {
        "gap": 1.0, "speed": -1.0, "jerk": -1.0, "light": -1.0, "stop": -1.0,
    }  # fmt: skip
    assert safe_directions(formula, gate=("gap", "clear")) == {
        "clear": 1.0, "gap": 1.0, "speed": -1.0, "jerk": -1.0, "light": -1.0, "stop": -1.0,
    }  # fmt: skip
    assert "speed" not in safe_directions(formula, gate=("speed",))  # both sides now


def test_rollouts_under_a_shield_record_the_executed_actions() -> None:
    """Replaying a shielded rollout's actions on the bare env gives back its signals."""
    shielded = ShieldWrapper(cartpole_with_signals(), "G(x <= 0.02)", horizon=2)
    (rollout,) = collect_rollouts(shielded, NAMES, [{"seed": 4}], explore=1.0, seed=3,
                                  progress=False)  # fmt: skip
    bare = cartpole_with_signals()
    _, info = bare.reset(seed=4)
    replayed = [[info["signals"][n] for n in NAMES]]
    for action in rollout.actions:
        info = bare.step(int(action))[4]
        replayed.append([info["signals"][n] for n in NAMES])
    np.testing.assert_array_equal(rollout.signals, np.array(replayed))
    random = collect_rollouts(cartpole_with_signals(), NAMES, [{"seed": 4}], seed=3,
                              progress=False)[0]  # fmt: skip
    assert not np.array_equal(random.actions[: len(rollout.actions)], rollout.actions)
