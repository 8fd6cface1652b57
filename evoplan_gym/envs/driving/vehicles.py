"""Driving-v0's vehicles: the keyword-driven ego and the NPCs that scenario events script.

The ego's longitudinal loop is defined once here, vectorised, for the env (one row) and the
predictor (one row per plan): :func:`latch` turns a keyword into a target speed and brake limit,
:func:`p_control` turns the target into the tick's acceleration.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Any

import numpy as np
import numpy.typing as npt
from highway_env.road.road import LaneIndex, Road
from highway_env.vehicle.controller import ControlledVehicle

from evoplan_gym.envs.driving.config import EgoConfig
from evoplan_gym.envs.driving.lights import SignalAwareIDMVehicle

__all__ = ["EgoVehicle", "Keyword", "ScenarioVehicle", "latch", "p_control"]


class Keyword(IntEnum):
    """The driver's four keywords, the env's actions."""

    ACCELERATE = 0
    COAST = 1
    BRAKE = 2
    EMERGENCY_STOP = 3


def latch(
    keyword: npt.NDArray[np.integer[Any]], target_speed: npt.NDArray[np.float64], ego: EgoConfig
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The target speed (m/s) and brake limit (m/s²) after each keyword, element-wise.

    ACCELERATE adds ``delta_v`` up to ``max_target_speed``, COAST keeps, BRAKE halves and
    EMERGENCY_STOP sets 0, the only keyword whose brake limit is ``emergency_brake``.
    """
    target = np.where(
        keyword == Keyword.ACCELERATE,
        np.minimum(target_speed + ego.delta_v, ego.max_target_speed),
        np.where(
            keyword == Keyword.BRAKE,
            target_speed / 2.0,
            np.where(keyword == Keyword.EMERGENCY_STOP, 0.0, target_speed),
        ),
    )
    brake = np.where(keyword == Keyword.EMERGENCY_STOP, ego.emergency_brake, ego.comfort_brake)
    return target, brake


def p_control(
    target_speed: npt.NDArray[np.float64] | float,
    speed: npt.NDArray[np.float64] | float,
    brake_limit: npt.NDArray[np.float64] | float,
    ego: EgoConfig,
) -> npt.NDArray[np.float64]:
    """The P-controller's acceleration (m/s²): ``gain * (target - speed)`` clipped to
    ``[-brake_limit, max_accel]``, element-wise."""
    accel: npt.NDArray[np.float64] = np.clip(
        ego.gain * (target_speed - speed), -brake_limit, ego.max_accel
    )
    return accel


class EgoVehicle(ControlledVehicle):
    """highway-env's route-following vehicle with a clipped P-controller on a latched target.

    Steering is highway-env's lane-following controller; the longitudinal command is
    :func:`p_control` of the latched ``target_speed`` with the current ``brake_limit``.
    """

    def __init__(self, road: Road, lane_index: LaneIndex, longitudinal: float, ego: EgoConfig):
        lane = road.network.get_lane(lane_index)
        super().__init__(
            road,
            lane.position(longitudinal, 0.0),
            lane.heading_at(longitudinal),
            ego.initial_speed,
            target_lane_index=lane_index,
            target_speed=ego.initial_speed,
        )
        self.target_speed = ego.initial_speed
        self.ego_config = ego
        self.brake_limit = ego.comfort_brake
        self.color = (60, 200, 60)

    def speed_control(self, target_speed: float) -> float:
        """The P-controller, clipped to the comfort (or emergency) limits."""
        return float(p_control(target_speed, self.speed, self.brake_limit, self.ego_config))


class ScenarioVehicle(SignalAwareIDMVehicle):
    """An NPC that a scenario event can override: a forced acceleration (m/s²) while set."""

    forced_acceleration: float | None = None

    def act(self, action: dict[str, Any] | str | None = None) -> None:
        """IDM and MOBIL, then the forced acceleration if an event set one."""
        super().act(action)
        if self.forced_acceleration is not None and not self.crashed:
            self.action["acceleration"] = self.forced_acceleration
