"""The shield on the real CrowdNav-v0 with the paper's formula: it stops a walk into a person."""

from __future__ import annotations

import dataclasses

import numpy as np

from evoplan_gym.envs.crowdnav.env import CrowdNavEnv
from evoplan_gym.envs.crowdnav.robot import Action
from evoplan_gym.wrappers import ShieldWrapper, StopOnVetoWrapper
from tests.helpers.crowdnav_scenarios import on_line, open_corridor, person

PAPER = "configs/formulas/paper_scand.stl"
GATE = {"min_clearance": 1.0, "front_ped_clearance": 1.0, "front_obstacle_clearance": 1.0}


def walk_into_standing_person(shield: type[ShieldWrapper] | None) -> tuple[dict, list[dict]]:
    """Always propose FORWARD at a person standing 3 m ahead on an open straight path."""
    corridor = open_corridor()
    (x, y, _), (gx, gy) = corridor.start, corridor.goal
    facing = (x, y, float(np.arctan2(gy - y, gx - x)))  # start facing the goal and the person
    episode = dataclasses.replace(corridor, start=facing, humans=(person(on_line(3.0)),))
    env = CrowdNavEnv(config={"split": "val_unseen", "max_episode_steps": 60})
    wrapped = env if shield is None else shield(env, PAPER, imminence=GATE)
    wrapped.reset(options={"episode": episode})
    decisions = []
    for _ in range(60):
        _, _, terminated, truncated, info = wrapped.step(int(Action.FORWARD))
        decisions.append(info.get("shield", {}))
        if terminated or truncated:
            return info["episode_metrics"], decisions
    raise AssertionError("the episode did not end")


def test_unshielded_forward_walks_into_the_person() -> None:
    metrics, _ = walk_into_standing_person(None)
    assert metrics["collision_cause"] == "avoidable"


def test_mpc_shield_and_stop_on_veto_both_prevent_it() -> None:
    for shield in (ShieldWrapper, StopOnVetoWrapper):
        metrics, decisions = walk_into_standing_person(shield)
        assert not metrics["collision"], shield.__name__
        vetoed = [d for d in decisions if d["vetoed"]]
        assert vetoed and all(d["executed"] != Action.FORWARD for d in vetoed)
        assert all(d["proposed"] == Action.FORWARD for d in decisions)
    # Far from the person the gate lets FORWARD through.
    assert not decisions[0]["vetoed"]


def test_every_paper_signal_is_reported_by_crowdnav() -> None:
    env = ShieldWrapper(CrowdNavEnv(config={"num_humans": 5}), PAPER)
    _, info = env.reset(seed=0)
    assert np.isfinite(list(info["signals"].values())).all()


def _cruising_alone() -> ShieldWrapper:
    """The shipped shield on an open straight path with nobody around, at cruise speed."""
    corridor = open_corridor()
    (x, y, _), (gx, gy) = corridor.start, corridor.goal
    facing = (x, y, float(np.arctan2(gy - y, gx - x)))
    episode = dataclasses.replace(corridor, start=facing, humans=())
    shield = ShieldWrapper.from_config(CrowdNavEnv(config={"split": "val_unseen"}), "crowdnav")
    shield.reset(options={"episode": episode})
    for _ in range(8):
        _, _, _, _, info = shield.step(int(Action.FORWARD))
    assert info["signals"]["speed"] == shield.unwrapped.limits.cruise_speed
    return shield


def test_the_shipped_horizon_covers_a_stop_from_cruise() -> None:
    # K is physics, not tuned: one step of the action, then braking at max_decel to rest.
    shield = _cruising_alone()
    limits = shield.unwrapped.limits
    assert shield.continuation == "escape"
    assert (shield.horizon - 1) * limits.step_s >= limits.cruise_speed / limits.max_decel
    backup = shield._held[len(shield._actions) + int(Action.FORWARD)]
    assert backup.tolist() == [int(Action.FORWARD)] + [int(Action.STOP)] * (shield.horizon - 1)
    speed = shield.predictor.predict_signals(backup[None])["speed"][0]
    assert speed[-1] == 0.0 and speed[0] == limits.cruise_speed


def test_braking_breaks_no_clause_of_the_shipped_formula() -> None:
    # The mined formula has accel and jerk clauses; a maximal brake from cruise (the backup
    # plans) must satisfy them, or it would be vetoed as unsafe itself and mask the pedestrian
    # clauses, which are what the backup plans certify.
    shield = _cruising_alone()
    decision = shield.decide(int(Action.STOP))
    assert not decision.vetoed and decision.unavoidable == ()
    assert min(decision.clause_rho) >= 0.0
    assert not shield.decide(int(Action.FORWARD)).vetoed


def test_the_shipped_shield_stops_a_walk_into_a_person() -> None:
    corridor = open_corridor()
    (x, y, _), (gx, gy) = corridor.start, corridor.goal
    facing = (x, y, float(np.arctan2(gy - y, gx - x)))
    episode = dataclasses.replace(corridor, start=facing, humans=(person(on_line(3.0)),))
    shield = ShieldWrapper.from_config(
        CrowdNavEnv(config={"split": "val_unseen", "max_episode_steps": 60}), "crowdnav"
    )
    shield.reset(options={"episode": episode})
    for _ in range(60):
        _, _, terminated, truncated, info = shield.step(int(Action.FORWARD))
        if terminated or truncated:
            break
    assert not info["episode_metrics"]["collision"]
    assert info["shield"]["vetoes"] > 0
