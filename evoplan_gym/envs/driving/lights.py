"""Traffic lights of Driving-v0: deterministic phases, stop lines, and red-light obstacles.

highway-env has no traffic lights. Each intersection here runs a fixed two-axis cycle (east-west
green, yellow, all-red, then north-south), shifted by a per-intersection offset, so the state of
every light at every future time is exact: the env's predictor reads it rather than guessing.

NPC vehicles (highway-env's IDM) obey the lights through highway-env's own neighbour search:
while an approach is red or yellow, a non-collidable :class:`StopLineObstacle` stands on each of
its lanes' stop line (registered with :class:`~.roads.NearbyRoad`'s neighbour search
only, so collision checks never loop over it), and :class:`SignalAwareIDMVehicle` keeps a short
jam distance to it, so it stops with its front bumper just behind the line; on yellow it drives
on if it could not stop comfortably.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pygame
from highway_env.road.graphics import WorldSurface
from highway_env.road.road import Road
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Obstacle

from evoplan_gym.envs.driving.roads import NearbyRoad

__all__ = [
    "GREEN",
    "RED",
    "STOP_MARGIN",
    "YELLOW",
    "YELLOW_COMMIT_DECEL",
    "LightTiming",
    "SignalAwareIDMVehicle",
    "StopLineObstacle",
    "TrafficLights",
]

GREEN, YELLOW, RED = 0, 1, 2  # in phase order: LightTiming bins the cycle's phase into them
_COLOURS = {GREEN: (40, 200, 40), YELLOW: (230, 200, 0), RED: (230, 30, 30)}
STOP_MARGIN = 0.5  # m, where a stopped NPC's front bumper rests behind the stop line
YELLOW_COMMIT_DECEL = 4.0  # m/s², an NPC that would need more than this drives through yellow


@dataclass(frozen=True)
class LightTiming:
    """Phase durations of one axis (s); a full cycle serves both axes."""

    green_s: float = 12.0
    yellow_s: float = 3.0
    all_red_s: float = 3.0

    def __post_init__(self) -> None:
        if min(self.green_s, self.yellow_s) <= 0 or self.all_red_s < 0:
            raise ValueError(
                "lights: green_s and yellow_s must be > 0 and all_red_s >= 0, got "
                f"{self.green_s}, {self.yellow_s}, {self.all_red_s}"
            )

    @property
    def half_cycle_s(self) -> float:
        """How long one axis's green + yellow + all-red lasts (s)."""
        return self.green_s + self.yellow_s + self.all_red_s

    @property
    def cycle_s(self) -> float:
        """One full cycle (s)."""
        return 2.0 * self.half_cycle_s

    def state(
        self, t: npt.ArrayLike, offset: npt.ArrayLike, axis: npt.ArrayLike
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        """Light state (GREEN/YELLOW/RED) and time left in it (s), element-wise.

        :param t: simulated time (s).
        :param offset: the intersection's cycle offset (s).
        :param axis: 0 for arms 0/2 (east-west), 1 for arms 1/3.
        """
        phase = self._phase(t, offset, axis)
        green_end = self.green_s
        yellow_end = green_end + self.yellow_s
        left = np.where(
            phase < green_end,
            green_end - phase,
            np.where(phase < yellow_end, yellow_end - phase, self.cycle_s - phase),
        )
        return self._colour(phase), left.astype(np.float64)

    def colour(
        self, t: npt.ArrayLike, offset: npt.ArrayLike, axis: npt.ArrayLike
    ) -> npt.NDArray[np.int64]:
        """The state of :meth:`state` alone (every tick's signals need no time left)."""
        return self._colour(self._phase(t, offset, axis))

    def _phase(
        self, t: npt.ArrayLike, offset: npt.ArrayLike, axis: npt.ArrayLike
    ) -> npt.NDArray[np.float64]:
        """Time (s) into the cycle as the axis sees it: green from 0, then yellow, then red."""
        shifted = np.asarray(t, np.float64) + np.asarray(offset, np.float64)
        return np.mod(shifted - np.asarray(axis, np.float64) * self.half_cycle_s, self.cycle_s)

    def _colour(self, phase: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
        """GREEN before ``green_s``, then YELLOW before its end, then RED (bins 0, 1, 2)."""
        bins = np.array((self.green_s, self.green_s + self.yellow_s))
        return bins.searchsorted(phase, side="right").astype(np.int64, copy=False)

    def offset_for_red(self, t: float, axis: int) -> float:
        """A cycle offset that puts ``axis`` in the middle of its red at time ``t``."""
        red_middle = (self.green_s + self.yellow_s + self.cycle_s) / 2.0
        return float(np.mod(red_middle - t + axis * self.half_cycle_s, self.cycle_s))


class StopLineObstacle(Obstacle):
    """An invisible, non-collidable obstacle on a stop line that IDM vehicles stop behind."""

    LENGTH = 0.1
    WIDTH = 0.1

    def __init__(self, road: Road, position: Sequence[float], heading: float, yellow: bool):
        super().__init__(road, position, heading, 0.0)
        self.collidable = False
        self.check_collisions = False
        self.yellow = yellow


class SignalAwareIDMVehicle(IDMVehicle):
    """highway-env's IDM vehicle that stops at a red stop line (and at yellow when it can)."""

    def acceleration(
        self,
        ego_vehicle: Any,
        front_vehicle: Any = None,
        rear_vehicle: Any = None,
    ) -> float:
        """IDM, except that a yellow line is ignored when stopping would take a hard brake."""
        if (
            ego_vehicle is not None
            and isinstance(front_vehicle, StopLineObstacle)
            and front_vehicle.yellow
        ):
            gap = ego_vehicle.lane_distance_to(front_vehicle) - ego_vehicle.LENGTH / 2
            if ego_vehicle.speed**2 > 2.0 * YELLOW_COMMIT_DECEL * max(gap, 0.01):
                front_vehicle = None
        return float(super().acceleration(ego_vehicle, front_vehicle, rear_vehicle))

    def desired_gap(
        self, ego_vehicle: Vehicle, front_vehicle: Vehicle | None = None, projected: bool = True
    ) -> float:
        """IDM's gap, with the jam distance to a stop line cut to half a car plus a margin."""
        gap = float(super().desired_gap(ego_vehicle, front_vehicle, projected))
        if isinstance(front_vehicle, StopLineObstacle):
            gap -= self.DISTANCE_WANTED - (ego_vehicle.LENGTH / 2 + STOP_MARGIN)
        return gap


@dataclass(frozen=True)
class StopLine:
    """One approach's stop line: its intersection, arm, and lanes' stop points (m) and heading."""

    intersection: int
    arm: int
    road: tuple[str, str]  # the road (from, to) whose lanes end at this stop line
    points: tuple[tuple[float, float], ...]
    heading: float


class TrafficLights:
    """Every light of a layout, with the obstacles that make NPCs obey them.

    :param timing: phase durations shared by all intersections.
    :param offsets: each intersection's cycle offset (s).
    :param stop_lines: every approach's stop line.
    """

    def __init__(
        self, timing: LightTiming, offsets: Sequence[float], stop_lines: Sequence[StopLine]
    ) -> None:
        self.timing = timing
        self.offsets = np.asarray(offsets, dtype=np.float64)
        self.stop_lines = tuple(stop_lines)
        self._line_offsets = self.offsets[[line.intersection for line in self.stop_lines]]
        self._line_axes = np.array([line.arm % 2 for line in self.stop_lines])
        self._states = np.full(len(self.stop_lines), -1, dtype=np.int64)
        self._next_change = -np.inf  # s, no light changes before this time

    def state(self, intersection: int, arm: int, t: float) -> tuple[int, float]:
        """State and time left (s) of the light facing entry arm ``arm`` of ``intersection``.

        Scalar arithmetic, the same as :meth:`LightTiming.state` (called every tick).
        """
        timing = self.timing
        offset = float(self.offsets[intersection])
        phase = (t + offset - (arm % 2) * timing.half_cycle_s) % timing.cycle_s
        yellow_end = timing.green_s + timing.yellow_s
        if phase < timing.green_s:
            return GREEN, timing.green_s - phase
        if phase < yellow_end:
            return YELLOW, yellow_end - phase
        return RED, timing.cycle_s - phase

    def update(self, road: NearbyRoad, t: float) -> None:
        """Put the stop-line obstacles of red and yellow approaches on ``road`` at time ``t``."""
        if t < self._next_change:
            return
        states, left = self.timing.state(t, self._line_offsets, self._line_axes)
        self._next_change = t + float(left.min())
        for i in np.flatnonzero(states != self._states):
            line = self.stop_lines[i]
            if states[i] == GREEN:
                road.stop_obstacles.pop(line.road, None)
            else:
                yellow = bool(states[i] == YELLOW)
                road.stop_obstacles[line.road] = [
                    StopLineObstacle(road, point, line.heading, yellow) for point in line.points
                ]
        self._states = states

    def draw(self, surface: WorldSurface, t: float) -> None:
        """Draw each stop line in its light's colour on a highway-env world surface."""
        states, _ = self.timing.state(t, self._line_offsets, self._line_axes)
        half = 2.0
        for line, state in zip(self.stop_lines, states, strict=True):
            across = np.array([-np.sin(line.heading), np.cos(line.heading)])
            for x, y in line.points:
                a = np.array([x, y]) - across * half
                b = np.array([x, y]) + across * half
                pygame.draw.line(
                    surface,
                    _COLOURS[int(state)],
                    surface.vec2pix(a),
                    surface.vec2pix(b),
                    max(2, surface.pix(0.8)),
                )
