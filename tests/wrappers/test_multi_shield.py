"""The multi-robot shields: ShieldWrapper's decisions per robot; the priority shield sees the
plans of the robots before it, the independent shields do not."""

from __future__ import annotations

import numpy as np
import pytest

from evoplan_gym.envs import multi_crowdnav_v0
from evoplan_gym.wrappers.multi_shield import IndependentShields, PriorityShield
from evoplan_gym.wrappers.shield import ShieldDecision, ShieldWrapper
from tests.helpers.multi_scenarios import crossing, head_on

ROBOTS = "G(robot_clearance >= 0.4)"
CONFIG = "configs/shield/multi_crowdnav.yaml"


def _env(num_robots: int = 2, **config: object) -> object:
    return multi_crowdnav_v0.parallel_env(num_robots, {"human_motion": "static", **config})


def test_priority_shield_vetoes_a_move_into_the_path_of_a_robot_before_it():
    """crossing(): each robot is clear of the other standing still, so the independent shields
    let robot 1 go; with robot 0's plan known, robot 1 would cut in and is stopped."""
    actions = {"robot_0": 1, "robot_1": 1}
    independent = IndependentShields(_env(), ROBOTS)
    independent.reset(options={"episode": crossing()})
    loose = independent.decide(actions)
    priority = PriorityShield(_env(), ROBOTS)
    priority.reset(options={"episode": crossing()})
    joint = priority.decide(actions)
    assert not loose["robot_0"].vetoed and not loose["robot_1"].vetoed
    assert joint["robot_0"] == loose["robot_0"]  # the first robot's view is the same
    assert joint["robot_1"].vetoed and joint["robot_1"].executed != 1
    assert joint["robot_1"].rho_proposed < 0 <= loose["robot_1"].rho_proposed


def test_decisions_are_shieldwrappers_on_the_agents_view():
    """Each robot's decision is ShieldWrapper.decide on its view, and infos carry it."""
    env = PriorityShield(_env(), ROBOTS, horizon=4)
    env.reset(options={"episode": crossing()})
    actions = {"robot_0": 1, "robot_1": 1}
    decisions = env.decide(actions)
    view = env._views["robot_1"]
    view.plans = {"robot_0": decisions["robot_0"].plan}
    reference = ShieldWrapper(view, ROBOTS, horizon=4).decide(1)
    assert decisions["robot_1"] == reference
    _, _, _, _, infos = env.step(actions)
    for rank, agent in enumerate(("robot_0", "robot_1")):
        report = infos[agent]["shield"]
        assert report == {**decisions[agent].as_info(), "rank": rank}
        assert set(ShieldDecision.__dataclass_fields__) <= set(report)


def test_rotating_order_moves_the_first_place_on():
    env = PriorityShield(_env(3), ROBOTS, order="rotating")
    env.reset(seed=0)
    seen = []
    for _ in range(3):
        seen.append(env.priority())
        env.step({agent: 0 for agent in env.agents})
    assert seen == [
        ["robot_0", "robot_1", "robot_2"],
        ["robot_1", "robot_2", "robot_0"],
        ["robot_2", "robot_0", "robot_1"],
    ]
    fixed = PriorityShield(_env(3), ROBOTS)
    fixed.reset(seed=0)
    fixed.step({agent: 0 for agent in fixed.agents})
    assert fixed.priority() == ["robot_0", "robot_1", "robot_2"]


@pytest.mark.parametrize("kind", [IndependentShields, PriorityShield])
def test_shields_keep_head_on_robots_apart(kind: type) -> None:
    """Unshielded, two robots driving at each other collide; shielded (the shipped config),
    they do not, and the episode-end report counts the vetoes."""
    bare = _env()
    bare.reset(options={"episode": head_on()})
    hit = False
    while bare.agents:
        _, _, terminations, _, infos = bare.step({a: 1 for a in bare.agents})
        hit |= any(infos[a].get("collision_with") == "robot" for a in terminations)
    assert hit
    env = kind.from_config(_env(max_episode_steps=60), CONFIG)
    env.reset(options={"episode": head_on()})
    reports = {}
    while env.agents:
        _, _, terminations, truncations, infos = env.step({a: 1 for a in env.agents})
        for agent in terminations:
            assert infos[agent].get("collision_with") is None
            if terminations[agent] or truncations[agent]:
                reports[agent] = infos[agent]["shield"]
    assert set(reports) == {"robot_0", "robot_1"}
    assert all(r["vetoes"] > 0 and 0 < r["veto_rate"] <= 1 for r in reports.values())


def test_bad_settings_name_the_fix():
    with pytest.raises(ValueError, match="order must be 'fixed' or 'rotating'"):
        PriorityShield(_env(), ROBOTS, order="random")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="needs a multi_crowdnav_v0 parallel env"):
        PriorityShield(object(), ROBOTS)
    env = PriorityShield(_env(), ROBOTS)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="no action for live agent 'robot_1'"):
        env.step({"robot_0": np.int64(0)})


def test_cautious_priority_takes_the_worse_of_plan_and_constant_velocity():
    actions = {"robot_0": 1, "robot_1": 1}
    rho = {}
    for name, kind, cautious in (
        ("independent", IndependentShields, False),
        ("priority", PriorityShield, False),
        ("cautious", PriorityShield, True),
    ):
        env = kind(_env(), ROBOTS, cautious=cautious)
        env.reset(options={"episode": crossing()})
        rho[name] = env.decide(actions)["robot_1"].rho_proposed
    assert rho["cautious"] == min(rho["priority"], rho["independent"])


def test_a_second_round_decides_knowing_every_other_robots_latest_plan():
    """rounds=2: round 1 is the priority shield's; in round 2 robot 0 decides knowing robot 1's
    round-1 plan, then robot 1 knowing robot 0's round-2 plan (ShieldWrapper on each view)."""
    actions = {"robot_0": 1, "robot_1": 1}
    once = PriorityShield(_env(), ROBOTS)
    once.reset(options={"episode": crossing()})
    first = once.decide(actions)
    twice = PriorityShield(_env(), ROBOTS, rounds=2)
    twice.reset(options={"episode": crossing()})
    got = twice.decide(actions)
    views = twice._views
    views["robot_0"].plans = {"robot_1": first["robot_1"].plan}
    robot_0 = ShieldWrapper(views["robot_0"], ROBOTS).decide(1)
    views["robot_1"].plans = {"robot_0": robot_0.plan}
    assert got == {"robot_0": robot_0, "robot_1": ShieldWrapper(views["robot_1"], ROBOTS).decide(1)}
    assert got["robot_1"].vetoed  # still kept out of robot 0's way
    with pytest.raises(ValueError, match="rounds must be an int >= 1"):
        PriorityShield(_env(), ROBOTS, rounds=0)
    with pytest.raises(ValueError, match="rounds > 1 needs the priority shield"):
        IndependentShields(_env(), ROBOTS, rounds=2)


def test_reactive_shields_predict_with_the_crowd_reacting():
    """reactive=True: each robot's view predicts with the humans reacting (the env's
    ``reactive`` prediction, the plans before it known); the decisions are ShieldWrapper's on
    that view, and with a moving crowd they see other humans than constant velocity does."""
    formula = "G(ped_clearance >= 0.4) & G(robot_clearance >= 0.4)"
    reactive = PriorityShield(
        multi_crowdnav_v0.parallel_env(3, {"num_humans": 20}), formula, reactive=True
    )
    actions = {"robot_0": 1, "robot_1": 1, "robot_2": 1}
    reactive.reset(seed=4)
    for _ in range(10):
        reactive.step(actions)
    got = reactive.decide(actions)
    view = reactive._views["robot_2"]
    assert view.reactive and view.plans == {a: got[a].plan for a in ("robot_0", "robot_1")}
    plan = np.array([got["robot_2"].plan])
    predicted = view.predict_signals(plan)["ped_clearance"]
    np.testing.assert_array_equal(
        predicted, reactive.base.predict_signals("robot_2", plan, view.plans, True)["ped_clearance"]
    )
    assert got["robot_2"] == ShieldWrapper(view, formula).decide(1)
    blind = reactive.base.predict_signals("robot_2", plan, view.plans)["ped_clearance"]
    assert not np.array_equal(predicted, blind)
