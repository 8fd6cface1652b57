"""Driving-v0's signals are defined once: the env reports what its predictor predicts.

The env computes each tick's signals from its realised state, the predictor from its model's
state, with the same function (:func:`~evoplan_gym.envs.driving.signals.tick_signals`) and the
same worst-case reduction, so on states where the model's state *is* the realised one, a
decision's reported signals must equal the K=1 prediction for the keyword executed.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from highway_env.vehicle.kinematics import Vehicle

from evoplan_gym.envs.driving import SIGNAL_UNITS, DrivingEnv, Keyword
from evoplan_gym.envs.driving.lights import STOP_MARGIN
from evoplan_gym.envs.driving.signals import worst_over_ticks
from tests.helpers.driving_scenes import quiet_route

#: Signals that depend only on the ego's speed (integrated the same way by highway-env and the
#: model), the light schedule and the route lane, and so must agree bit for bit.
EXACT = (
    "speed",
    "accel",
    "jerk",
    "target_speed",
    "lane_speed_limit",
    "speed_over_limit",
    "light_red_ahead",
    "in_intersection",
    "crossed_on_red",
)
#: Signals that depend on positions: highway-env moves a vehicle by ``speed * (cos, sin) * dt``
#: and projects it back onto its lane, the model adds ``speed * dt`` along the route (and a
#: constant-velocity vehicle's ``speed * elapsed``), so they agree up to rounding.
POSITION_ATOL = 1e-9


def _random_state(rng: np.random.Generator) -> tuple[DrivingEnv, int]:
    """A random state on which the predictor's model is exact, and a keyword to execute.

    The model differs from the simulator by design in three places, which the states avoid:
    NPCs there are IDM drivers (in the model, constant velocity), so the only other vehicle is
    a bare highway-env ``Vehicle`` that really keeps its velocity, too far from its stop line to
    reach it within the decision (where the model would hold it at a red); the model's ego
    follows the lane centres, so the ego stays on its route's straight first road, where it
    starts on the centre line; and highway-env switches the ego's route lane when its front
    bumper passes a lane's end (the model when its centre does), so the decision ends before
    the front bumper reaches the first stop line. Within that: any layout, route, light
    offsets, pedestrians on (a zebra on even routes), any speed and target from a random
    keyword history, a lead at any gap and speed or none.
    """
    layout = ("single", "grid")[int(rng.integers(2))]
    config = {"layout": layout, "split": "eval", "traffic_density": 0.0, "pedestrians": True}
    env = DrivingEnv(config=config)
    route = quiet_route(env.routes[int(rng.integers(40))])
    cycle = env.config.lights.cycle_s
    offsets = tuple(float(x) for x in rng.uniform(0.0, cycle, len(route.light_offsets)))
    route = replace(route, light_offsets=offsets)
    env.reset(seed=int(rng.integers(1000)), options={"route": route})
    stop_line = float(env.geometry.stop_s[0])
    max_travel = env.config.ego.max_target_speed * env.config.decision_period * env.dt
    for _ in range(int(rng.integers(8))):  # a keyword history, while a decision stays clear
        if env.progress + env.ego.LENGTH / 2 + 2 * max_travel >= stop_line:
            break
        env.step(int(rng.integers(len(Keyword))))
    if rng.random() < 0.7:
        lane = env.layout.network.get_lane(env.geometry.lanes[0])
        s = route.start_m + env.progress + env.ego.LENGTH + rng.uniform(2.0, 60.0)
        speed = rng.uniform(0.0, 10.0)
        room = lane.length - s - Vehicle.LENGTH / 2 - STOP_MARGIN
        if room > speed * env.config.decision_period * env.dt + 1.0:
            lead = Vehicle(env.road, lane.position(s, 0.0), lane.heading_at(s), speed)
            env.road.vehicles.append(lead)
    return env, int(rng.integers(len(Keyword)))


def test_reported_signals_equal_the_k1_prediction_on_random_states():
    rng = np.random.default_rng(0)
    compared = []
    while len(compared) < 40:
        env, keyword = _random_state(rng)
        predicted = env.predict_signals(np.array([[keyword]]))
        if predicted["dist_to_stop_line"][0, 0] <= 0.0:
            continue  # the front bumper would reach the stop line (see _random_state)
        _, _, terminated, _, info = env.step(keyword)
        if terminated:
            continue  # touching the lead or a walker: highway-env then brakes the ego
        reported = info["signals"]
        assert list(reported) == list(env.signal_names)
        for name in env.signal_names:
            if name in EXACT:
                assert reported[name] == predicted[name][0, 0], name
            else:
                assert abs(reported[name] - predicted[name][0, 0]) <= POSITION_ATOL, name
        compared.append(reported)
    # The states cover what the signals respond to, not only their caps.
    assert any(signals["lead_gap"] < 100.0 for signals in compared)
    assert any(signals["ttc"] < 100.0 for signals in compared)
    assert any(signals["ped_clearance"] < 50.0 for signals in compared)
    assert any(signals["light_red_ahead"] == 1.0 for signals in compared)
    assert any(signals["red_stop_margin"] < 200.0 for signals in compared)
    assert len({signals["target_speed"] for signals in compared}) > 5


#: Each signal's worst case, as SIGNAL_UNITS documents it.
WORST = {
    **dict.fromkeys(("speed", "speed_over_limit", "lead_closing_rate"), "max"),
    **dict.fromkeys(("light_red_ahead", "in_intersection", "crossed_on_red"), "max"),
    **dict.fromkeys(("lane_speed_limit", "lead_gap", "ttc", "dist_to_stop_line"), "min"),
    **dict.fromkeys(("red_stop_margin", "ped_clearance"), "min"),
    **dict.fromkeys(("accel", "jerk"), "largest magnitude"),
    "target_speed": "last",
}


def test_worst_over_ticks_is_the_pairwise_worse_of_the_ticks():
    """Against a fold of the documented rule: max, min, the first of largest magnitude, last."""
    assert set(WORST) == set(SIGNAL_UNITS)
    rng = np.random.default_rng(1)
    ticks = [{name: rng.integers(-3, 4, size=5).astype(float) for name in WORST} for _ in range(7)]
    worst = worst_over_ticks(ticks)
    for name, rule in WORST.items():
        for row in range(5):
            values = [tick[name][row] for tick in ticks]
            folded = values[0]
            for value in values[1:]:
                if rule == "max":
                    folded = max(folded, value)
                elif rule == "min":
                    folded = min(folded, value)
                elif rule == "largest magnitude":
                    folded = folded if abs(folded) >= abs(value) else value
                else:
                    folded = value
            assert worst[name][row] == folded, name
