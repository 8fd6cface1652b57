"""Range rays and STL signals of disc robots among wall segments and disc-shaped humans.

One computation serves the env's step (one pose) and its predictive model (every pose of every
candidate rollout at once), so what the shield predicts is computed by the same code as what the
env then reports. The hot paths are numba kernels, plain loops over poses, segments, humans and
rays (a few microseconds where numpy spent most of its time dispatching small array operations);
the module knows nothing of pymunk or Gymnasium, and handles any number of robots.

Geometry conventions: clearances are body surface to body surface (the robot disc, a segment's
half-thickness, a human's disc); a clearance with nothing in range is the sensor range, a time to
collision with nothing closing is the ttc cap, so every signal is finite. The four sectors are the
±45° wedges around forward, left, rear and right of the robot's heading, each closed on its
clockwise edge (front is [-45°, 45°)); a wall counts in a sector by the part of it inside the
wedge (exact), a human by the bearing of its centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numba as nb
import numpy as np

from evoplan_gym.envs.crowdnav.robot import DiffDriveLimits

__all__ = [
    "KINEMATIC_SIGNALS",
    "SIGNAL_NAMES",
    "WORLD_SIGNALS",
    "SensorConfig",
    "StaticScene",
    "kinematic_signals",
]

#: Signals of the robot's own motion (they do not depend on the world around it).
KINEMATIC_SIGNALS = ("speed", "yaw_rate", "accel", "jerk", "lat_accel", "cmd_steer")
#: Every signal a crowd world reports, in the order of `info["signals"]`.
SIGNAL_NAMES = (
    *KINEMATIC_SIGNALS,
    "min_clearance",
    "front_clearance",
    "left_clearance",
    "right_clearance",
    "rear_clearance",
    "front_obstacle_clearance",
    "ttc",
    "ped_approach_rate",
    "ped_clearance",
    "front_ped_clearance",
    "ped_ttc",
    "crowd_count",
)
#: The signals of the world around the robot (every signal but its own motion's), in the order
#: of `_world_signals`' output rows.
WORLD_SIGNALS = SIGNAL_NAMES[len(KINEMATIC_SIGNALS) :]

# One compiled signature per kernel: read-only any-layout arrays accept every caller's views
# (strided slices of pymunk's buffer, broadcasts) without copies or extra specialisations.
_F1 = nb.types.Array(nb.float64, 1, "A", readonly=True)
_F2 = nb.types.Array(nb.float64, 2, "A", readonly=True)
_F3 = nb.types.Array(nb.float64, 3, "A", readonly=True)
_I1 = nb.types.Array(nb.int64, 1, "A", readonly=True)


@nb.njit(cache=True)
def _sector(x: float, y: float, cm: float, cp: float) -> int:
    """Sector of the offset (x, y) seen at heading (cos, sin): 0 front, 1 left, 2 rear, 3 right.

    `cm`, `cp` are cos − sin and cos + sin; `u`, `w` are the offset's components along the +45°
    and −45° boundaries (times √2), so no arctan is needed. The origin counts as front.
    """
    u = x * cm + y * cp
    w = x * cp - y * cm
    if w > 0.0:
        return 0 if u >= 0.0 else 3
    if u > 0.0:
        return 1
    if w < 0.0:
        return 2
    return 3 if u < 0.0 else 0


@nb.njit((_F2, _F1, _F1, _F3, _F3, _F1, _F2, _F1, nb.int64), cache=True)
def _world_signals(
    pos, yaw, speed, humans_pos, humans_vel, humans_radius, geometry, constants, people
):
    """Rows of `WORLD_SIGNALS` (12, M) for each pose; see `StaticScene.signals` (the first
    `people` humans are counted in `crowd_count`).

    Walls per sector are exact: the nearest point of a segment inside a wedge is its foot point,
    one of its end points, or where it crosses a wedge boundary. A segment whose foot point is
    out of range adds nothing to the clearances (they are capped), so only its ttc is computed.
    """
    m_count, h_count = humans_pos.shape[0], humans_pos.shape[1]
    if not (
        pos.shape == (m_count, 2)
        and yaw.shape == speed.shape == (m_count,)
        and humans_vel.shape == humans_pos.shape
        and humans_pos.shape[2] == 2
        and humans_radius.shape == (h_count,)
        and 0 <= people <= h_count
    ):
        raise ValueError(
            "signals needs pos (M, 2), yaw and speed (M,), humans_pos and humans_vel (M, H, 2)"
            " and humans_radius (H,), and 0 <= people <= H"
        )
    robot_radius, _, offset, cap, ttc_cap, crowd_radius = constants
    far2 = (cap + offset) ** 2
    out = np.empty((12, m_count))
    walls, humans, boundary = np.empty(5), np.empty(5), np.empty(4)
    for m in range(m_count):
        px, py, v = pos[m, 0], pos[m, 1], speed[m]
        cos, sin = math.cos(yaw[m]), math.sin(yaw[m])
        cm, cp = cos - sin, cos + sin
        # Boundaries -45° and +45°; those at +135° and -135° are the same lines backwards.
        b0x, b0y = math.cos(yaw[m] - 0.25 * np.pi), math.sin(yaw[m] - 0.25 * np.pi)
        b1x, b1y = math.cos(yaw[m] + 0.25 * np.pi), math.sin(yaw[m] + 0.25 * np.pi)
        walls[:] = cap
        boundary[:] = np.inf
        s_min = np.inf  # along the heading, to the first capsule of radius `offset` it enters
        for s in range(geometry.shape[1]):
            rx, ry = geometry[0, s] - px, geometry[1, s] - py
            dx, dy, length, inv_length2 = (
                geometry[2, s],
                geometry[3, s],
                geometry[4, s],
                geometry[5, s],
            )
            ex, ey = geometry[6, s], geometry[7, s]
            along, side = -(rx * ex + ry * ey), -(rx * -ey + ry * ex)
            u_along, u_side = cos * ex + sin * ey, cos * -ey + sin * ex
            if u_side != 0.0:  # the flat sides
                s_side = (math.copysign(offset, side) - side) / u_side
                foot = along + s_side * u_along
                if s_side >= 0.0 and 0.0 <= foot <= length:
                    s_min = min(s_min, s_side)
            side2 = side * side - offset * offset
            for cap_along in (along, along - length):  # the round caps
                wu = cap_along * u_along + side * u_side
                disc = wu * wu - cap_along * cap_along - side2
                if disc >= 0.0:
                    hit = -wu - math.sqrt(disc)
                    if hit >= 0.0:
                        s_min = min(s_min, hit)

            t = min(max(-(rx * dx + ry * dy) * inv_length2, 0.0), 1.0)
            fx, fy = rx + t * dx, ry + t * dy
            if fx * fx + fy * fy >= far2:
                continue
            for cx, cy in ((fx, fy), (rx, ry), (rx + dx, ry + dy)):
                d = math.sqrt(cx * cx + cy * cy) - offset
                k = 1 + _sector(cx, cy, cm, cp)
                walls[0] = min(walls[0], d)
                walls[k] = min(walls[k], d)
            numerator = rx * dy - ry * dx
            for k, ux, uy in ((0, b0x, b0y), (1, b1x, b1y)):
                denom = ux * dy - uy * dx
                if denom != 0.0:
                    hit, u = numerator / denom, (rx * uy - ry * ux) / denom
                    if 0.0 <= u <= 1.0:
                        if hit >= 0.0:
                            boundary[k] = min(boundary[k], hit)
                        if hit <= 0.0:
                            boundary[k + 2] = min(boundary[k + 2], -hit)
        for k in range(4):  # sector k lies between boundaries k and k + 1
            edge = min(boundary[k], boundary[(k + 1) % 4]) - offset
            walls[k + 1] = min(walls[k + 1], edge)
        wall_ttc = min(s_min / v, ttc_cap) if v > 1e-9 else ttc_cap
        if walls[0] <= 0.0:
            wall_ttc = 0.0

        humans[:] = cap
        ped_ttc, approach, count = ttc_cap, 0.0, 0
        for h in range(h_count):
            hx, hy = humans_pos[m, h, 0] - px, humans_pos[m, h, 1] - py
            centre = math.sqrt(hx * hx + hy * hy)
            reach = humans_radius[h] + robot_radius
            clear = centre - reach
            k = 1 + _sector(hx, hy, cm, cp)
            humans[0] = min(humans[0], clear)
            humans[k] = min(humans[k], clear)
            # Motion relative to the robot; closing = -(d|rel|/dt) * |rel|.
            rvx, rvy = humans_vel[m, h, 0] - v * cos, humans_vel[m, h, 1] - v * sin
            closing = -(hx * rvx + hy * rvy)
            if clear < cap:
                approach = max(approach, closing / max(centre, 1e-9))
            count += clear < crowd_radius and h < people
            gap2 = centre * centre - reach * reach
            if gap2 <= 0.0:
                ped_ttc = 0.0
            elif closing > 0.0:
                rel_speed2 = rvx * rvx + rvy * rvy
                disc = closing * closing - rel_speed2 * gap2
                if disc >= 0.0:
                    ped_ttc = min(ped_ttc, (closing - math.sqrt(disc)) / rel_speed2)

        out[0, m] = min(walls[0], humans[0])
        out[1, m] = min(walls[1], humans[1])
        out[2, m] = min(walls[2], humans[2])
        out[3, m] = min(walls[4], humans[4])
        out[4, m] = min(walls[3], humans[3])
        out[5, m] = walls[1]
        out[6, m] = min(wall_ttc, ped_ttc)
        out[7, m] = approach
        out[8, m] = humans[0]
        out[9, m] = humans[1]
        out[10, m] = ped_ttc
        out[11, m] = count
    return out


@nb.njit(cache=True)
def _pose_rays(out, px, py, yaw, humans_pos, humans_radius, own, geometry, ray_angles, constants):
    """Readings (walls, humans) of one pose into `out` (2, R), skipping disc `own` (-1: none).

    Segments and humans that cannot come within range of the robot's surface are skipped.
    """
    robot_radius, wall_radius, offset, cap, _, _ = constants
    n = ray_angles.shape[0]
    ux, uy = np.empty(n), np.empty(n)
    for r in range(n):
        ux[r], uy[r] = math.cos(yaw + ray_angles[r]), math.sin(yaw + ray_angles[r])
    out[:] = np.inf
    far2 = (cap + offset) ** 2
    for s in range(geometry.shape[1]):
        rx, ry, dx, dy = geometry[0, s] - px, geometry[1, s] - py, geometry[2, s], geometry[3, s]
        inv_length2 = geometry[5, s]
        t = min(max(-(rx * dx + ry * dy) * inv_length2, 0.0), 1.0)
        if (rx + t * dx) ** 2 + (ry + t * dy) ** 2 >= far2:
            continue
        numerator = rx * dy - ry * dx
        for r in range(n):
            denom = ux[r] * dy - uy[r] * dx  # cross(u, d)
            if denom != 0.0:
                hit, u = numerator / denom, (rx * uy[r] - ry * ux[r]) / denom
                if hit >= 0.0 and 0.0 <= u <= 1.0:
                    out[0, r] = min(out[0, r], hit)
    for h in range(humans_pos.shape[0]):
        if h == own:
            continue
        hx, hy = humans_pos[h, 0] - px, humans_pos[h, 1] - py
        centre2, radius = hx * hx + hy * hy, humans_radius[h]
        if centre2 >= (cap + robot_radius + radius) ** 2:
            continue
        for r in range(n):
            proj = ux[r] * hx + uy[r] * hy
            half = radius * radius - (centre2 - proj * proj)
            if half >= 0.0 and proj > 0.0:
                out[1, r] = min(out[1, r], proj - math.sqrt(half))
    for r in range(n):
        out[0, r] = min(max(out[0, r] - wall_radius - robot_radius, 0.0), cap)
        out[1, r] = min(max(out[1, r] - robot_radius, 0.0), cap)


@nb.njit((_F1, nb.float64, _F2, _F1, _F2, _F1, _F1), cache=True)
def _range_rays(pos, yaw, humans_pos, humans_radius, geometry, ray_angles, constants):
    """Rows (walls, humans) of readings (2, R); see `StaticScene.rays`."""
    if not (
        pos.shape == (2,)
        and humans_pos.shape[1] == 2
        and humans_radius.shape == (humans_pos.shape[0],)
    ):
        raise ValueError("rays needs pos (2,), humans_pos (H, 2) and humans_radius (H,)")
    out = np.empty((2, ray_angles.shape[0]))
    _pose_rays(out, pos[0], pos[1], yaw, humans_pos, humans_radius, -1, geometry, ray_angles,
               constants)  # fmt: skip
    return out


@nb.njit((_F2, _F1, _F1, _F1, _F2, _F2, _F1, _I1, _F2, _F1, _F1, _F1), cache=True)
def _observation_vectors(
    pos, yaw, speed, yaw_rate, goals, discs_pos, discs_radius, own, geometry, ray_angles,
    constants, scales,
):  # fmt: skip
    """CrowdNav-v0's vector (M, 5 + 2R) of M poses; see `StaticScene.observation_vectors`."""
    m_count, n = pos.shape[0], ray_angles.shape[0]
    if not (
        pos.shape[1] == 2
        and goals.shape == pos.shape
        and yaw.shape == speed.shape == yaw_rate.shape == own.shape == (m_count,)
        and discs_pos.shape[1] == 2
        and discs_radius.shape == (discs_pos.shape[0],)
        and scales.shape == (3,)
    ):
        raise ValueError(
            "observation_vectors needs pos and goals (M, 2), yaw, speed, yaw_rate and own (M,),"
            " discs_pos (D, 2) and discs_radius (D,)"
        )
    goal_scale, cruise_speed, turn_rate = scales
    cap = np.float32(constants[3])
    out = np.empty((m_count, 5 + 2 * n), dtype=np.float32)
    rays = np.empty((2, n))
    for m in range(m_count):
        _pose_rays(rays, pos[m, 0], pos[m, 1], yaw[m], discs_pos, discs_radius, own[m],
                   geometry, ray_angles, constants)  # fmt: skip
        dx, dy = goals[m, 0] - pos[m, 0], goals[m, 1] - pos[m, 1]
        bearing = math.atan2(dy, dx) - yaw[m]
        out[m, 0] = min(np.hypot(dx, dy) / goal_scale, 1.0)
        out[m, 1] = math.cos(bearing)
        out[m, 2] = math.sin(bearing)
        out[m, 3] = min(speed[m] / cruise_speed, 1.0)
        out[m, 4] = min(max(yaw_rate[m] / turn_rate, -1.0), 1.0)
        for r in range(n):  # readings rounded to float32, then scaled in float32
            out[m, 5 + r] = np.float32(rays[0, r]) / cap
            out[m, 5 + n + r] = np.float32(rays[1, r]) / cap
    return out


@lru_cache(maxsize=8)
def _ray_angles(num_rays: int) -> np.ndarray:
    """Shared read-only ray directions: scenes are built per reset, the angles never change."""
    angles = np.arange(num_rays) * (2 * np.pi / num_rays)
    angles.setflags(write=False)
    return angles


@dataclass(frozen=True)
class SensorConfig:
    """Ranges and caps of the robot's sensing."""

    sensor_range: float = 5.0  # m, ray length and the cap of every clearance
    ttc_cap: float = 10.0  # s, time to collision when nothing is closing
    crowd_radius: float = 3.6  # m, clearance within which a human counts in crowd_count
    num_rays: int = 32  # range readings per channel, evenly spaced, the first straight ahead

    def __post_init__(self) -> None:
        for name in ("sensor_range", "ttc_cap", "crowd_radius"):
            if not getattr(self, name) > 0:
                raise ValueError(f"sensing.{name} must be > 0, got {getattr(self, name)!r}")
        if not (isinstance(self.num_rays, int) and self.num_rays >= 1):
            raise ValueError(f"sensing.num_rays must be an int >= 1, got {self.num_rays!r}")


def kinematic_signals(
    limits: DiffDriveLimits,
    speed: np.ndarray,
    yaw_rate: np.ndarray,
    accel: np.ndarray,
    jerk: np.ndarray,
    cmd_yaw_rate: np.ndarray,
) -> dict[str, np.ndarray]:
    """The robot-only signals from its kinematic state (any matching shapes)."""
    return {
        "speed": speed,
        "yaw_rate": np.abs(yaw_rate),
        "accel": np.abs(accel),
        "jerk": np.abs(jerk),
        "lat_accel": np.abs(speed * yaw_rate),
        "cmd_steer": np.abs(cmd_yaw_rate) / limits.turn_rate,
    }


class StaticScene:
    """Wall and furniture segments with what every query needs precomputed once."""

    def __init__(
        self,
        segments: np.ndarray,
        *,
        wall_radius: float,
        robot_radius: float,
        sensing: SensorConfig,
    ) -> None:
        segments = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        self.sensing = sensing
        self.robot_radius = float(robot_radius)
        self.wall_radius = float(wall_radius)
        self.segments = segments
        self.offset = self.wall_radius + self.robot_radius
        # Rows ax, ay, dx, dy, length, 1 / length², ex, ey (unit direction), a column a segment.
        geometry = np.empty((8, len(segments)))
        geometry[:2] = segments[:, :2].T
        np.subtract(segments[:, 2:].T, geometry[:2], out=geometry[2:4])
        np.hypot(geometry[2], geometry[3], out=geometry[4])
        if not geometry[4].min(initial=np.inf) > 0:
            raise ValueError("every wall segment must have two distinct end points")
        np.divide(1.0, geometry[4] ** 2, out=geometry[5])
        np.divide(geometry[2:4], geometry[4], out=geometry[6:8])
        self._geometry = geometry
        self.ax, self.ay, self.dx, self.dy, self.length = geometry[:5]
        self._constants = np.array(
            [
                self.robot_radius,
                self.wall_radius,
                self.offset,
                sensing.sensor_range,
                sensing.ttc_cap,
                sensing.crowd_radius,
            ]
        )
        self.ray_angles = _ray_angles(sensing.num_rays)
        """Ray directions relative to the heading, counter-clockwise from straight ahead."""

    # ----------------------------------------------------------------- signals of the world
    def signals(self, *arrays: np.ndarray, people: int | None = None) -> dict[str, np.ndarray]:
        """:meth:`signal_rows` (the same arguments) by name: each of `WORLD_SIGNALS`, (M,)."""
        return dict(zip(WORLD_SIGNALS, self.signal_rows(*arrays, people=people), strict=True))

    def signal_rows(
        self,
        pos: np.ndarray,
        yaw: np.ndarray,
        speed: np.ndarray,
        humans_pos: np.ndarray,
        humans_vel: np.ndarray,
        humans_radius: np.ndarray,
        *,
        people: int | None = None,
    ) -> np.ndarray:
        """World signals of M robot poses: `pos` (M, 2), `yaw`/`speed` (M,), humans (M, H, 2),
        as one (len(WORLD_SIGNALS), M) array, rows in that order (a batch reshapes it at once).

        Each pose sees its own copy of the humans (the predictor moves them per future tick).
        Every signal is a minimum (distances, times) or maximum (approach rate) over the
        humans, so columns that are other hypotheses of the same people give each signal's
        worst over them; ``crowd_count`` counts the first ``people`` columns only (default:
        all), so that the people hypothesised twice are counted once.
        """
        return _world_signals(
            pos,
            yaw,
            speed,
            humans_pos,
            humans_vel,
            humans_radius,
            self._geometry,
            self._constants,
            humans_pos.shape[1] if people is None else people,
        )

    # ----------------------------------------------------------------- range rays
    def rays(
        self,
        pos: np.ndarray,
        yaw: float,
        humans_pos: np.ndarray,
        humans_radius: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Range readings from the robot's surface: (walls and furniture, humans), each (num_rays,).

        Readings are clipped to [0, sensor_range]; a ray that hits nothing reads the range.
        """
        walls, humans = _range_rays(
            pos, yaw, humans_pos, humans_radius, self._geometry, self.ray_angles, self._constants
        )
        return walls, humans

    def observation_vectors(
        self,
        pos: np.ndarray,
        yaw: np.ndarray,
        speed: np.ndarray,
        yaw_rate: np.ndarray,
        goals: np.ndarray,
        discs_pos: np.ndarray,
        discs_radius: np.ndarray,
        own: np.ndarray,
        *,
        goal_scale: float,
        cruise_speed: float,
        turn_rate: float,
    ) -> np.ndarray:
        """CrowdNav-v0's ``"vector"`` observation of M robots (M, 5 + 2 num_rays), float32:
        goal distance / ``goal_scale`` (clipped to 1), cos and sin of the goal's bearing, speed
        / ``cruise_speed`` (clipped to 1), yaw rate / ``turn_rate`` (clipped to ±1), then the
        wall and disc rays of each pose (:meth:`rays`, blind to its own disc ``own[m]``, -1:
        none) / sensor range. One compiled call for every
        robot: the single-robot env's observation is the row of its one pose."""
        return _observation_vectors(
            pos,
            yaw,
            speed,
            yaw_rate,
            goals,
            discs_pos,
            discs_radius,
            np.asarray(own, dtype=np.int64),
            self._geometry,
            self.ray_angles,
            self._constants,
            np.array([goal_scale, cruise_speed, turn_rate], dtype=np.float64),
        )
