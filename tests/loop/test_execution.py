"""The execution loop on scripted floors: blocked aisles, parked workers, no plan at all.

Workers hold still (``human_motion: static``), so each scenario is exact. The executed actions are
replayed through the planner's own PDDL simulator, an independent check that the committed prefix
is never re-run and that every replan starts where the prefix left the robot.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from evoplan_gym.envs.crowdnav.crowd import SocialForceParams
from evoplan_gym.envs.crowdnav.episodes import HumanScript
from evoplan_gym.envs.crowdnav.robot import Action
from evoplan_gym.envs.factory import warehouse as w
from evoplan_gym.envs.factory.env import FactoryEnv
from evoplan_gym.loop.execution import ExecutionLoop, LoopConfig, plan_metres
from evoplan_gym.planner.grounding import GroundedTask
from evoplan_gym.planner.pddl import load_problem, parse_plan_text


def parked(x: float, y: float) -> HumanScript:
    return HumanScript("standing", (x, y), (), 0.0, True, -1, 0.25)


def blocked_aisle(k: int) -> tuple[HumanScript, ...]:
    """Two people side by side across the middle of aisle ``k``: no 0.4 m way past them."""
    x = w.AISLE_X[k]
    return (parked(x - 0.75, 18.0), parked(x + 0.75, 18.0))


def run(tmp_path, workers, mission="M1", **config):
    env = FactoryEnv({"mission": mission, "human_motion": "static"})
    log = tmp_path / "decisions.jsonl"
    report = ExecutionLoop(env, LoopConfig(**config), log_path=log).run(
        0, options={"workers": workers}
    )
    return report, [json.loads(line) for line in log.read_text().splitlines()]


def replay(mission_path, executed):
    """Apply the executed actions in the PDDL task; fails on any inapplicable (re-run) step."""
    task = GroundedTask.from_problem(load_problem(w.domain_path(), mission_path))
    state = task.initial_state
    for step in parse_plan_text("\n".join(executed)):
        action = task.lookup(step.action, step.args)
        assert task.applicable(state, action), f"{step} re-run or out of order"
        state = task.apply(state, action)
    return task, state


def test_a_blocked_aisle_yields_route_blocked_and_a_replan_through_another_aisle(tmp_path):
    workers = sum((blocked_aisle(k) for k in range(4)), ())  # aisles 0-3 blocked
    report, log = run(tmp_path, workers)
    rejected = [e for e in log if e["event"] == "reject"]
    assert rejected, "the first plan must try a blocked aisle"
    aisle = re.compile(r"\(route-blocked ([sn])(\d) ([sn])(\d)\)")
    blocked = {m.groups() for e in rejected for f in e["facts"] if (m := aisle.match(f))}
    assert any(a != b and i == j and int(i) < 4 for a, i, b, j in blocked)
    plans = [e for e in log if e["event"] == "plan" and e["solved"]]
    assert len(plans) >= 2 and "(route-blocked" in " ".join(plans[-1]["facts"])
    aisles_used = {
        int(step[-2])
        for step in report.executed
        if re.fullmatch(r"\(move robot1 [sn](\d) [sn]\1\)", step)
    }
    assert aisles_used and min(aisles_used) >= 4  # every aisle move went through a free aisle
    assert report.success and report.completed and report.collisions == 0
    task, state = replay(w.mission_path("M1"), report.executed)
    assert task.is_goal(state)


def test_a_worker_parked_at_a_drop_station_yields_no_safe_approach_and_another_station(
    tmp_path,
):
    report, log = run(tmp_path, (parked(*w.STATIONS["drop6"].spot),))
    assert "(no-safe-approach robot1 drop6)" in report.failure_facts
    drops = [step for step in report.executed if step.startswith("(drop")]
    assert drops == ["(drop robot1 box1 drop8 s8)"]
    assert report.success
    # the committed prefix (move, pick, moves) was not re-run after the replan
    task, state = replay(w.mission_path("M1"), report.executed)
    assert task.is_goal(state)
    commits = [e["action"] for e in log if e["event"] == "commit"]
    assert commits == report.executed and len(set(commits[:3])) == 3


def test_when_every_drop_station_is_taken_the_loop_waits_for_expiry_and_reports(tmp_path):
    workers = (parked(*w.STATIONS["drop6"].spot), parked(*w.STATIONS["drop8"].spot))
    report, log = run(tmp_path, workers, fact_ttl_s=60.0, max_time_s=300.0)
    assert not report.success and report.reason == "mission time limit 300 s reached"
    waits = [e for e in log if e["event"] == "wait"]
    assert waits and all(e["until"] > e["t"] for e in waits)
    assert any(e["event"] == "expire" for e in log)
    assert report.route_pct < 100 and log[-1]["event"] == "end"


def test_a_mission_with_no_admissible_plan_ends_with_the_proof(tmp_path):
    text = w.mission_problem(w.MISSIONS["M1"]).replace("(attached pick2 n2)", "")
    path = tmp_path / "unreachable.pddl"
    path.write_text(text)
    report, _ = run(tmp_path, (), mission=str(path))
    assert not report.success and report.reason.startswith("no admissible plan: ")
    assert "unreachable" in report.reason
    assert report.executed == [] and report.sim_time_s == 0.0


def test_a_pick_whose_way_back_a_walker_cuts_short_is_committed(tmp_path):
    """A walker coming along the north wall as the robot picks (inattentive: it keeps its line)
    makes the shield drive the robot on along the wall instead of turning back into the aisle
    (M2 seed 1's failure at 13 pedestrians). The box is in the robot: the pick is committed
    where the way back was cut, and the next move starts from there. Judged by the whole
    motion, the pick failed while the env held the box, and every later approach to the station
    "failed" (no-safe-approach, waits doubling) until the mission's time limit."""
    walker = HumanScript("walking", (20.0, 34.6), ((1.0, 34.6),), 0.9, False, -1, 0.25, 49.0)
    env = FactoryEnv({"mission": "M1"})
    log_path = tmp_path / "decisions.jsonl"
    report = ExecutionLoop(env, LoopConfig(), log_path=log_path).run(
        0, options={"workers": (walker,)}
    )
    log = [json.loads(line) for line in log_path.read_text().splitlines()]
    cut = [e for e in log if e["event"] == "way_back_cut"]
    assert report.success and report.failure_facts == []
    assert [e["action"] for e in cut] == ["(pick robot1 box1 pick2 n2)"]  # the scenario bites
    assert report.executed.count("(pick robot1 box1 pick2 n2)") == 1
    task, state = replay(w.mission_path("M1"), report.executed)
    assert task.is_goal(state)


def test_failure_facts_expire_sooner_when_only_a_passing_walker_caused_them():
    """The documented expiry rule: ``passing_ttl_s`` for a walker's fact, ``fact_ttl_s`` for a
    standing blockage, each doubled every time the same fact comes back."""
    env = FactoryEnv({"mission": "M1", "human_motion": "static"})
    loop = ExecutionLoop(env, LoopConfig(fact_ttl_s=30.0, passing_ttl_s=5.0))
    loop.run(0, options={"workers": ()})  # a finished mission: the loop's state is set up
    now, fact = loop.now, "(route-blocked s1 n1)"
    loop._add_fact(fact, True)
    assert loop.facts[fact] == now + 5.0
    loop._add_fact(fact, True)
    assert loop.facts[fact] == now + 10.0
    loop._add_fact("(route-blocked s2 n2)", False)
    assert loop.facts["(route-blocked s2 n2)"] == now + 30.0


def test_plan_metres_is_the_roadmap_length_of_the_moves_and_station_visits():
    steps = parse_plan_text("(move robot1 s0 s1)\n(move robot1 s1 n1)\n(pick robot1 box1 pick1 n1)")
    s0, s1, n1 = (w.WAYPOINTS[k] for k in ("s0", "s1", "n1"))
    spot = w.STATIONS["pick1"].spot
    expected = (
        math.hypot(s1[0] - s0[0], s1[1] - s0[1])
        + math.hypot(n1[0] - s1[0], n1[1] - s1[1])
        + 2 * math.hypot(spot[0] - n1[0], spot[1] - n1[1])
    )
    assert plan_metres(steps) == pytest.approx(expected)


def test_plans_are_weighed_by_their_predicted_trace_and_the_one_with_slack_is_taken(tmp_path):
    """A worker standing in aisle 2, off its centre line: the aisle stays passable (no failure
    fact is needed), but the planner's first plan drives up it past the worker. Weighed by
    the STL stage on the predicted roadmap trace, the loop takes an aisle beside it instead,
    a route exactly as long."""
    workers = (parked(w.AISLE_X[2] + 0.3, 18.0),)
    through_aisle_2 = {"(move robot1 s2 n2)", "(move robot1 n2 s2)"}
    first, _ = run(tmp_path, workers, slack_alternatives=0)
    assert through_aisle_2 & set(first.executed)  # the scenario bites: the first plan uses it
    weighed, log = run(tmp_path, workers)
    assert not through_aisle_2 & set(weighed.executed)
    assert weighed.success and weighed.failure_facts == []
    moves = [parse_plan_text(s)[0] for s in weighed.executed if s.startswith("(move")]
    free, _ = run(tmp_path, ())
    free_moves = [parse_plan_text(s)[0] for s in free.executed if s.startswith("(move")]
    assert plan_metres(moves) == pytest.approx(plan_metres(free_moves))
    assert weighed.metrics["min_clearance"] > first.metrics["min_clearance"] + 1.0
    plans = [e for e in log if e["event"] == "plan"]
    assert plans[0]["weighed"] >= 2 and plans[0]["shortfall"] == 0.0


@pytest.mark.parametrize(
    ("start", "goal", "speed", "gives_way"),
    [
        ((2.6, 2.0), (12.0, 2.0), 0.6, True),  # walking away ahead, 0.85 m: follow at the gap
        ((4.5, 2.0), (12.0, 2.0), 0.6, False),  # walking away ahead, far: drive on
        ((3.0, 2.0), (0.6, 2.0), 0.6, False),  # ahead, coming the other way: the shield's call
        ((1.5, 3.1), (12.0, 3.1), 1.2, True),  # beside, faster, the same way: let it overtake
    ],
)
def test_the_robot_gives_way_to_people_walking_its_way(start, goal, speed, gives_way):
    env = FactoryEnv({"mission": "M1"})
    loop = ExecutionLoop(env)
    walker = HumanScript("walking", start, (goal,), speed, False, -1, 0.25)  # inattentive
    env.reset(seed=0, options={"workers": (walker,)})
    for _ in range(2):  # the walker gets going; the robot stands at the dock facing east
        env.step(0)
    _, velocity = env.human_states()
    assert np.sign(velocity[0, 0]) == np.sign(goal[0] - start[0])  # walking as scripted
    forward = int(Action.FORWARD)
    assert loop._give_way(forward) == (int(Action.STOP) if gives_way else forward)
    assert loop._give_way(int(Action.LEFT)) == int(Action.LEFT)  # only driving on is held back


@pytest.mark.parametrize("make_room_s", [3.0, 0.0])
def test_a_robot_held_up_beside_a_stalled_worker_makes_room(tmp_path, make_room_s):
    """The deadlock of M4 seed 0 and M5 seed 8 at 9-15 pedestrians: the robot waits (here for
    a failure fact to expire) with a worker standing 0.75 m in front of it who waits for the
    robot. After ``make_room_s`` the robot steps aside, out of the worker's personal zone and
    off the line from them through it; without it (0) both stand there for the whole wait."""
    text = w.mission_problem(w.MISSIONS["M1"]).replace("(attached pick2 n2)", "")
    path = tmp_path / "unreachable.pddl"
    path.write_text(text)
    x, y = w.WAYPOINTS[w.DOCK]
    env = FactoryEnv({"mission": str(path), "human_motion": "static"})
    loop = ExecutionLoop(env, LoopConfig(make_room_s=make_room_s))
    loop.run(0, options={"workers": (parked(x + 1.25, y),)})  # no plan: the robot stays
    assert loop._latest["ped_clearance"] == pytest.approx(0.75)
    loop._hold_until(20.0)
    made = [e for e in loop.log if e["event"] == "make_room"]
    here = env.robot_position()
    if not make_room_s:
        assert made == [] and loop._latest["ped_clearance"] == pytest.approx(0.75)
        assert env.metrics()["personal_frac"] == 1.0
        return
    assert len(made) == 1 and made[0]["t"] == pytest.approx(3.25)
    assert loop._latest["ped_clearance"] >= loop.config.personal_zone_m
    assert abs(here[1] - y) > 1.0  # aside, not backed off along the worker's line
    assert env.metrics()["personal_frac"] < 0.4 and env.metrics()["collisions"] == 0


@pytest.mark.parametrize("held_up_s", [3.0, 0.0])
def test_a_robot_someone_keeps_up_with_right_behind_it_pulls_aside(tmp_path, held_up_s):
    """M4 seed 0 at 12 pedestrians: a faster worker walks 0.75 m behind the robot at its speed
    (along a wall, so it cannot step round it: here no sidestep), the shield vetoes every turn
    (slowing down with someone close behind) and the robot runs on ahead of them. After
    ``held_up_s`` of that the robot brakes and makes room off their line, and they pass; without
    it (0) they stay in its personal zone."""
    text = w.mission_problem(w.MISSIONS["M1"]).replace("(attached pick2 n2)", "")
    path = tmp_path / "unreachable.pddl"
    path.write_text(text)
    env = FactoryEnv({"mission": str(path), "social_force": SocialForceParams(sidestep=0.0)})
    loop = ExecutionLoop(env, LoopConfig(held_up_s=held_up_s))
    walker = HumanScript("walking", (0.5, 2.0), ((20.0, 2.0),), 1.2, True, -1, 0.25, 1.0)
    loop.run(0, options={"workers": (walker,)})  # no plan: the loop's state is set up
    forward, left, stop = int(Action.FORWARD), int(Action.LEFT), int(Action.STOP)
    while loop.now < 8.0 and not loop._held_up_long():
        assert loop._give_way(forward) == forward  # nobody ahead, nobody overtaking
        loop._step(forward)
    if not held_up_s:
        assert loop._latest["ped_clearance"] < 0.8  # still right behind after 8 s
        assert loop._make_room("test") is False
        return
    assert loop.now == pytest.approx(4.0)  # 3 s after the walker caught up
    assert loop._give_way(forward) == loop._give_way(left) == stop
    assert loop._make_room("test")
    for _ in range(16):
        loop._step(stop)
    (walker_x, _), (robot_x, robot_y) = env.human_states()[0][0], env.robot_position()
    assert walker_x > robot_x + 3.0 and abs(robot_y - 2.0) > 0.5  # aside, and passed
    assert env.metrics()["collisions"] == 0


def test_at_a_station_a_robot_makes_room_for_someone_walking_round_it_too():
    """M3 seed 5 at 12 pedestrians: a walker circles the robot, held at a station, 0.1-0.8 m
    away for 17 s. At a pick or drop, someone inside the personal zone of the robot standing
    still for ``make_room_s`` counts as stalled whatever their speed; on a move only someone
    standing does (a walker turning round beside it is about to walk off)."""
    loop = ExecutionLoop(FactoryEnv({"mission": "M1"}))
    window = round(loop.config.make_room_s / loop.env.limits.step_s)
    for speed, on_move, at_station in [(1.0, False, True), (0.0, True, True)]:
        loop._near = [(0.5, 39.4, 33.9, speed)] * (window + 1)  # the robot holds still
        assert loop._stalled() is on_move
        assert loop._stalled(station=True) is at_station
    loop._near = [(1.5, 39.4, 33.9, 1.0)] * (window + 1)  # outside the personal zone
    assert not loop._stalled(station=True)
