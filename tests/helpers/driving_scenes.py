"""Driving-v0 test scenes shared by the tests of tests/envs/driving/."""

from __future__ import annotations

from dataclasses import replace

from evoplan_gym.envs.driving.routes import Route, ScenarioEvent

SINGLE = {"layout": "single", "split": "eval"}
EMPTY = {**SINGLE, "traffic_density": 0.0}


def quiet_route(route: Route) -> Route:
    """``route`` with its scripted actors removed: its event becomes ``red_on_arrival`` (which
    spawns none) at the same trigger, and its light timing is kept."""
    return replace(route, event=ScenarioEvent("red_on_arrival", route.event.trigger_m))
