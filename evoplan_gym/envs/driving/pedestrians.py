"""Pedestrian crossings of Driving-v0 (config ``pedestrians``): a zebra with scheduled walkers.

Some routes (:attr:`~.routes.Route.crossing`) have a zebra across their first road, an
intersection approach, a little before the stop line. Walkers cross it kerb to kerb at constant
speed on a fixed schedule and never stop, so where every walker is at any future time is exact:
the env's predictor reads it rather than guessing. One walker is timed to reach the ego's lane
when the ego arrives at cruise speed.

IDM vehicles yield: while a walker is on their half of the road (or within
:data:`_YIELD_REACH` of it), a non-collidable stop obstacle stands on both lanes of that half
just before the zebra (:attr:`~.roads.NearbyRoad.yield_obstacles`). An NPC that is
already too close to stop drives on; walkers and NPCs never collide (only the ego is scored).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pygame
from highway_env.road.graphics import WorldSurface
from highway_env.road.lane import AbstractLane

from evoplan_gym.envs.driving.lights import StopLineObstacle
from evoplan_gym.envs.driving.roads import (
    LANE_OFFSETS,
    LANE_WIDTH,
    LaneTable,
    NearbyRoad,
    RoadLayout,
)

__all__ = ["HALF_SPAN", "PED_RADIUS", "Crossing", "Crosswalk", "clearance"]

PED_RADIUS = 0.3  # m, a walker's footprint
_KERB = 1.0  # m, from the outer lane's edge to where walkers step off
_ZEBRA_WIDTH = 3.0  # m, along the road
_YIELD_REACH = 2.0  # m, how close to an NPC's half of the road a walker makes it yield
_YIELD_MARGIN = 1.5  # m, from the zebra's near edge to the yield obstacle
_WALKER_COLOUR = (250, 120, 0)
_ZEBRA_COLOUR = (235, 235, 235)


@dataclass(frozen=True)
class Crossing:
    """One zebra: the road it crosses, where, and its walkers' schedule.

    Walker ``i`` steps off at ``first_s + i * period_s``, from the far kerb (the opposite
    direction's side) when ``i`` is even, else from the near kerb.
    """

    road: tuple[str, str]  # the route road (from, to) it crosses
    s: float  # m along that road's lanes, the zebra's centre
    first_s: float  # s, when walker 0 steps off (may be negative: already walking)
    period_s: float = 9.0
    speed: float = 1.4  # m/s
    walkers: int = 5

    def __post_init__(self) -> None:
        if self.period_s <= 0 or self.speed <= 0 or self.walkers < 1:
            raise ValueError(
                "crossing: need period_s > 0, speed > 0 and walkers >= 1, got "
                f"{self.period_s}, {self.speed}, {self.walkers}"
            )


#: Kerb-to-centre distance (m): walkers cross from -HALF_SPAN to +HALF_SPAN across the road.
HALF_SPAN = LANE_OFFSETS[-1] + LANE_WIDTH / 2 + _KERB


class Crosswalk:
    """A :class:`Crossing` placed on a layout: walker positions, yielding NPCs, drawing.

    :param layout: the road layout.
    :param crossing: the zebra and its schedule.
    """

    def __init__(self, layout: RoadLayout, crossing: Crossing) -> None:
        self.crossing = crossing
        net = layout.network
        lane = net.get_lane((*crossing.road, 0))
        self.center = np.asarray(lane.position(crossing.s, -LANE_OFFSETS[0]), dtype=np.float64)
        heading = lane.heading_at(crossing.s)
        self.along = np.array([np.cos(heading), np.sin(heading)])
        self.across = np.array([-self.along[1], self.along[0]])  # the road's right-hand side
        c = crossing
        i = np.arange(c.walkers)
        self._start = c.first_s + i * c.period_s
        self._sign = np.where(i % 2 == 0, 1.0, -1.0)  # +1: from the far (left) kerb
        self._offset = np.where(i % 2 == 0, -0.6, 0.6)  # m along the zebra, keeps walkers apart
        # Both directions' roads at the zebra: the crossed one and the opposite one, each with
        # the side of the centre line its lanes are on and its lanes' yield points.
        self._halves: list[tuple[tuple[str, str], float, list[tuple[tuple[float, float], float]]]]
        self._halves = []
        for _from, targets in net.graph.items():
            for _to, lanes in targets.items():
                if not _is_at(lanes[0], self.center, self.along):
                    continue
                side = 1.0 if np.cos(lanes[0].heading_at(0.0) - heading) > 0 else -1.0
                points = []
                for road_lane in lanes:
                    s, _ = road_lane.local_coordinates(self.center)
                    s_stop = s - _ZEBRA_WIDTH / 2 - _YIELD_MARGIN
                    x, y = road_lane.position(s_stop, 0.0)
                    points.append(((float(x), float(y)), float(road_lane.heading_at(s_stop))))
                self._halves.append(((_from, _to), side, points))

    def positions(self, t: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
        """Every walker's position (shape ``(*t.shape, walkers, 2)``) and whether it is on the
        zebra (kerb to kerb) at time(s) ``t``."""
        c = self.crossing
        walked = c.speed * (np.asarray(t, dtype=np.float64)[..., None] - self._start)
        present = (walked >= 0.0) & (walked <= 2.0 * HALF_SPAN)
        lateral = self._sign * (walked - HALF_SPAN)
        points = self.center + lateral[..., None] * self.across + self._offset[:, None] * self.along
        return points, present

    def update(self, road: NearbyRoad, t: float) -> None:
        """Put yield obstacles before the zebra on each half of the road a walker is on."""
        points, present = self.positions(t)
        lateral = (points - self.center) @ self.across
        for key, side, stops in self._halves:
            if not (present & (side * lateral > -_YIELD_REACH)).any():
                road.yield_obstacles.pop(key, None)
            elif key not in road.yield_obstacles:
                road.yield_obstacles[key] = [
                    StopLineObstacle(road, point, heading, False) for point, heading in stops
                ]

    def draw(self, surface: WorldSurface, t: float) -> None:
        """Draw the zebra's stripes and the walkers on it on a highway-env world surface."""
        for lateral in np.arange(-HALF_SPAN + _KERB + 0.5, HALF_SPAN - _KERB, 1.5):
            a = self.center + self.across * lateral - self.along * _ZEBRA_WIDTH / 2
            b = a + self.along * _ZEBRA_WIDTH
            pygame.draw.line(
                surface, _ZEBRA_COLOUR, surface.vec2pix(a), surface.vec2pix(b), surface.pix(0.7)
            )
        points, present = self.positions(t)
        for point in points[present]:
            pygame.draw.circle(
                surface, _WALKER_COLOUR, surface.vec2pix(point), max(3, surface.pix(0.5))
            )


def _is_at(
    lane: AbstractLane, point: npt.NDArray[np.float64], along: npt.NDArray[np.float64]
) -> bool:
    """Whether a road's centre lane runs through ``point``'s cross-section, parallel to
    ``along`` (either way), within the road's width."""
    table = LaneTable([lane])
    s, r, heading = table.local(point)
    parallel = abs(np.dot([np.cos(heading[0]), np.sin(heading[0])], along)) > 0.99
    return bool(parallel and 0.0 <= s[0] <= table.lengths[0] and abs(r[0]) < 2 * LANE_WIDTH)


def clearance(
    ego_xy: npt.NDArray[np.float64],
    ego_heading: npt.NDArray[np.float64],
    half_length: float,
    half_width: float,
    walkers: npt.NDArray[np.float64],
    present: npt.NDArray[np.bool_],
) -> npt.NDArray[np.float64]:
    """Distance (m) from the ego's rectangle to each walker's footprint; 0 or less is a contact.

    :param ego_xy: ego centres, shape ``(..., 2)``; ``ego_heading`` shape ``(...)``.
    :param walkers: walker positions, shape ``(..., walkers, 2)`` (broadcast against the ego's);
        ``present`` masks those on the zebra (the others are at ``inf``).
    :returns: shape ``(..., walkers)``.
    """
    delta = walkers - ego_xy[..., None, :]
    c, s = np.cos(ego_heading)[..., None], np.sin(ego_heading)[..., None]
    along = np.abs(delta[..., 0] * c + delta[..., 1] * s) - half_length
    across = np.abs(-delta[..., 0] * s + delta[..., 1] * c) - half_width
    outside = np.hypot(np.maximum(along, 0.0), np.maximum(across, 0.0))
    inside = np.minimum(np.maximum(along, across), 0.0)
    return np.where(present, outside + inside - PED_RADIUS, np.inf)
