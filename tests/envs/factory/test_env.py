"""Factory-v0: the warehouse, its shipped PDDL, determinism, the mission layer and its predictor."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import evoplan_gym  # noqa: F401  (registers the ids)
from evoplan_gym.envs.crowdnav.episodes import HumanScript
from evoplan_gym.envs.crowdnav.robot import Action, rollout
from evoplan_gym.envs.crowdnav.sensing import SIGNAL_NAMES
from evoplan_gym.envs.factory import navigation as nav
from evoplan_gym.envs.factory import warehouse as w
from evoplan_gym.envs.factory.env import FactoryEnv
from evoplan_gym.formula_file import as_formula
from evoplan_gym.planner.grounding import GroundedTask
from evoplan_gym.planner.pddl import load_problem
from evoplan_gym.stl import clause_robustness, parse


@pytest.mark.parametrize("name", sorted(w.MISSIONS))
def test_shipped_mission_files_are_what_the_generator_writes(name):
    mission, path = w.resolve_mission(name.lower())
    assert path.read_text() == w.mission_problem(mission)
    task = GroundedTask.from_problem(load_problem(w.domain_path(), path))
    assert not task.is_goal(task.initial_state)


def test_a_mission_is_found_by_path_and_a_bad_name_is_refused(tmp_path):
    path = tmp_path / "mine.pddl"
    path.write_text(w.mission_problem(w.Mission("mine", {"b7": "pick4"}, "")))
    mission, found = w.resolve_mission(str(path))
    assert (mission.boxes, found) == ({"b7": "pick4"}, path)
    with pytest.raises(ValueError, match=r"unknown mission 'M9'.*'M1'"):
        w.resolve_mission("M9")
    with pytest.raises(ValueError, match=r"pedestrians must be in 0\.\.50"):
        gym.make("evoplan/Factory-v0", config={"pedestrians": 51})


def test_roadmap_points_and_stations_are_free_and_every_aisle_is_connected():
    grid = w.navgrid()
    for point in [*w.WAYPOINTS.values(), *(s.spot for s in w.STATIONS.values())]:
        assert grid.is_free(np.array(point))
    field = grid.distance_field(w.WAYPOINTS[w.DOCK])
    assert all(np.isfinite(field.distance_at(np.array(p))) for p in w.WAYPOINTS.values())


def test_same_seed_same_episode_and_the_signals_are_crowdnavs():
    runs = []
    for _ in range(2):
        env = gym.make("evoplan/Factory-v0", config={"pedestrians": 15})
        obs, info = env.reset(seed=3)
        trace = [obs]
        for action in [1, 1, 2, 1, 3, 1, 0] * 4:
            obs, _, _, _, info = env.step(action)
            trace.append(obs)
        runs.append(np.array(trace))
        assert tuple(info["signals"]) == SIGNAL_NAMES
        assert len(env.unwrapped.humans_radius) == 15
    assert np.array_equal(runs[0], runs[1])


def test_stopping_at_the_stations_picks_and_delivers_and_docking_ends_the_mission():
    """Drive the mission with the navigation layer's legs; rewards and termination follow."""
    env = FactoryEnv({"mission": "M1", "pedestrians": 0})
    env.reset(seed=0)
    pick, drop = w.STATIONS["pick2"], w.STATIONS["drop6"]
    stops = [pick.spot, w.WAYPOINTS["n2"], w.WAYPOINTS["s2"], drop.spot, w.WAYPOINTS[w.DOCK]]
    events, terminated = [], False
    for goal in stops:
        region = nav.admissible_region(
            w.navgrid(),
            [(env.robot_position(), np.array(goal))],
            40.0,
            np.empty((0, 2)),
            np.empty(0),
            0.65,
            env.robot_position(),
        )
        route = nav.global_route(w.navgrid(), env.robot_position(), np.array(goal), region)
        assert route is not None
        actions = nav.plan_legs(env.limits, env.state, [nav.Leg(route, stop=True)], max_steps=900)
        assert actions is not None
        for action in actions:
            _, _, terminated, _, info = env.step(int(action))
            if info["mission"]["event"]:
                events.append(info["mission"]["event"])
    assert events == ["pick box1 pick2", "drop box1 drop6"]
    assert terminated and info["episode_metrics"]["success"] and env.mission_done
    assert info["episode_metrics"]["delivered"] == 1


def test_a_grounded_plan_is_what_the_physics_executes_bit_for_bit():
    """The local stage's time-stamped poses come from the robot's exact rollout."""
    env = FactoryEnv({"pedestrians": 0})
    env.reset(seed=0)
    a, b = np.array(w.WAYPOINTS["s0"]), np.array(w.WAYPOINTS["n0"])
    region = nav.admissible_region(
        w.navgrid(), [(a, b)], 1.6, np.empty((0, 2)), np.empty(0), 0.65, a
    )
    route = nav.global_route(w.navgrid(), env.robot_position(), b, region)
    formula = parse("G(ped_clearance >= 0.4)")
    plan, rho = nav.ground_legs(env, [nav.Leg(route, stop=True)], formula)
    assert plan is not None and rho >= 0 and plan.wait_steps == 0
    assert np.allclose(np.diff(plan.times), env.limits.step_s)
    for action in plan.actions:
        env.step(int(action))
    x, y, yaw = plan.poses[-1]
    assert (env.state.x[0], env.state.y[0], env.state.yaw[0]) == (x, y, yaw)
    assert np.hypot(x - b[0], y - b[1]) <= 0.3 and env.state.speed[0] < 0.05


def test_people_standing_across_an_aisle_leave_no_route_through_it():
    grid = w.navgrid()
    x = w.AISLE_X[3]
    a, b = np.array(w.WAYPOINTS["s3"]), np.array(w.WAYPOINTS["n3"])
    people = np.array([[x - 0.75, 18.0], [x + 0.75, 18.0]])
    region = nav.admissible_region(grid, [(a, b)], 1.6, people, np.full(2, 0.25), 0.65, a)
    assert nav.global_route(grid, a, b, region) is None
    clear = nav.admissible_region(grid, [(a, b)], 1.6, people[:1], np.full(1, 0.25), 0.65, a)
    route = nav.global_route(grid, a, b, clear)
    assert route is not None
    assert np.hypot(*(route - people[0]).T).min() >= 0.25 + 0.65 - grid.resolution
    assert np.abs(route[:, 0] - x).max() <= 1.6  # stayed in its aisle


def test_walkers_are_predicted_at_constant_velocity_then_dropped_standing_people_stay():
    positions = np.array([[0.0, 0.0], [5.0, 5.0]])
    velocities = np.array([[1.0, 0.0], [0.0, 0.0]])
    future, vel = nav.predict_people(positions, velocities, 8, 0.25, 1.0)
    assert np.allclose(future[3, 0], [1.0, 0.0]) and np.allclose(vel[3, 0], [1.0, 0.0])
    assert future[4, 0, 0] > 1e3 and np.all(vel[4:, 0] == 0)
    assert np.allclose(future[:, 1], [5.0, 5.0])


def test_a_plan_out_of_a_walkers_way_is_admissible_when_standing_still_is_worse():
    """A walker heading for the robot makes every trace violate the formula; a move out of the
    way (up the aisle) violates it less than staying stopped, clause by clause, and is
    admitted, while a move towards the walker (along the cross aisle) is refused."""
    env = FactoryEnv({"pedestrians": 0})
    walker = HumanScript("walking", (5.5, 2.0), ((0.8, 2.0),), 1.0, False, -1, 0.25)
    env.reset(seed=0, options={"workers": (walker,)})
    for _ in range(4):  # the walker gets going: a measured velocity to predict from
        env.step(int(Action.STOP))
    formula = as_formula("crowdnav_pedestrian")
    here = np.array(w.WAYPOINTS["s0"])

    def ground(to: str) -> tuple[nav.MotionPlan | None, float]:
        end = np.array(w.WAYPOINTS[to])
        region = nav.admissible_region(
            w.navgrid(), [(here, end)], 1.6, np.empty((0, 2)), np.empty(0), 0.7, here
        )
        route = nav.global_route(w.navgrid(), env.robot_position(), end, region)
        return nav.ground_legs(env, [nav.Leg(route, stop=True)], formula, max_wait_s=0)

    away, rho_away = ground("n0")
    # the reference: STOP held for as long, people predicted the same way
    positions, velocities = env.human_states()
    steps = len(away.actions) if away is not None else 0
    roll = rollout(env.limits, env.state, np.full((1, steps), int(Action.STOP)))
    future, future_vel = nav.predict_people(positions, velocities, steps, env.limits.step_s, 3.0)
    stay_signals = {k: v[0] for k, v in env.signals_along(roll, future, future_vel).items()}
    stay = np.atleast_1d(clause_robustness(formula, stay_signals, 0))
    assert away is not None and stay.min() < rho_away < 0  # violating, but less than standing
    assert np.all(np.atleast_1d(clause_robustness(formula, away.signals, 0)) >= stay)
    towards, rho_towards = ground("s1")
    assert towards is None and rho_towards <= stay.min()


def test_the_roadmap_trace_drives_the_points_at_cruise_speed_past_people_where_they_stand():
    """The planning-time trace: straight through the points from the robot at cruise speed,
    stopping where asked, every person predicted where observed; its clearance is the
    surface distance, checked against plain geometry."""
    worker = HumanScript("standing", (4.0, 3.0), (), 0.0, True, -1, 0.25)
    env = FactoryEnv({"pedestrians": 0, "human_motion": "static"})
    env.reset(seed=0, options={"workers": (worker,)})
    start = env.robot_position()  # the dock, s0
    points = [np.array(w.WAYPOINTS["s1"]), np.array(w.WAYPOINTS["s0"])]
    signals, reached = nav.roadmap_trace(env, points, [3, 0])
    stride = env.limits.cruise_speed * env.limits.step_s
    legs = [np.hypot(*(points[0] - start)), np.hypot(*(points[1] - points[0]))]
    first = int(np.ceil(legs[0] / stride))
    assert list(reached) == [first + 3 - 1, first + 3 + int(np.ceil(legs[1] / stride)) - 1]
    speed = signals["speed"]
    assert np.all(speed[:first] == env.limits.cruise_speed) and np.all(
        speed[first : first + 3] == 0
    )
    # the robot's positions along the trace, rebuilt by hand: the clearance to the worker
    t = np.arange(1, first + 1) / first
    path = start + t[:, None] * (points[0] - start)
    clearance = np.hypot(*(path - worker.start).T) - worker.radius - env.limits.radius
    assert np.allclose(signals["ped_clearance"][:first], clearance)
