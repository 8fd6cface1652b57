"""The vectorised numpy signals and rays of `evoplan_gym.envs.crowdnav.sensing`, a test reference.

The package computes the same signals and rays with numba loops;
tests/envs/crowdnav/test_kernels.py holds the two to each other on random scenes.
`ReferenceScene` inherits the scene (checks, segment
geometry, ray angles) from `StaticScene` and computes its queries with the numpy code as it was
before the port.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from evoplan_gym.envs.crowdnav.sensing import StaticScene

_SECTOR_IDS = np.arange(4)[None, :, None]
_NOT_IN_SECTOR = 1e9
# Sector boundaries at -45°, +45°, +135°, -135° from the heading (front, left, rear, right).
_BOUNDARY_ANGLES = np.array([-0.25, 0.25, 0.75, -0.75]) * np.pi


def _sector_minima(dist: np.ndarray, bearing: np.ndarray, cap: float) -> np.ndarray:
    """Minimum of `dist` (M, C) overall and per sector of `bearing` (rad from heading): (M, 5).

    Columns: overall, front, left, rear, right; empty ones read `cap`. One masked reduction for
    all four sectors instead of one per sector.
    """
    sector = np.floor((bearing + np.pi / 4) * (2 / np.pi)).astype(np.int64) % 4
    penalised = dist[:, None, :] + (sector[:, None, :] != _SECTOR_IDS) * _NOT_IN_SECTOR
    out = np.empty((len(dist), 5))
    out[:, 0] = dist.min(axis=1, initial=cap)
    out[:, 1:] = penalised.min(axis=2, initial=cap)
    return np.minimum(out, cap)


class ReferenceScene(StaticScene):
    """`StaticScene` with its numba kernels replaced by the numpy code they were ported from."""

    @cached_property
    def _frame(self) -> tuple[np.ndarray, ...]:
        """Per segment: unit direction (ex, ey), left normal (nx, ny) and 1 / length², each (S,)."""
        ex, ey = self.dx / self.length, self.dy / self.length
        return ex, ey, -ey, ex, 1.0 / self.length**2

    def signals(self, pos, yaw, speed, humans_pos, humans_vel, humans_radius):
        """`StaticScene.signals` in numpy: every pose against every segment and human at once."""
        cfg = self.sensing
        cap = cfg.sensor_range
        px, py = pos[:, 0:1], pos[:, 1:2]
        yaw_col = yaw[:, None]
        cos, sin = np.cos(yaw_col), np.sin(yaw_col)
        rx, ry = self.ax - px, self.ay - py  # (M, S): segment starts seen from the robot
        walls = self._wall_clearances(rx, ry, yaw_col)
        touching = walls[:, 0] <= 0

        hx, hy = humans_pos[..., 0] - px, humans_pos[..., 1] - py  # (M, H)
        centre = np.hypot(hx, hy)
        reach = humans_radius + self.robot_radius
        clear = centre - reach
        humans = _sector_minima(clear, np.arctan2(hy, hx) - yaw_col, cap)  # (M, 5)
        best = np.minimum(walls, humans)

        # Motion of each human relative to the robot.
        rvx = humans_vel[..., 0] - speed[:, None] * cos
        rvy = humans_vel[..., 1] - speed[:, None] * sin
        closing = -(hx * rvx + hy * rvy)  # -(d|rel|/dt) * |rel|
        rate = (closing / np.maximum(centre, 1e-9)) * (clear < cap)
        rel_speed2 = rvx * rvx + rvy * rvy
        gap2 = centre * centre - reach * reach
        disc = closing * closing - rel_speed2 * gap2
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (closing - np.sqrt(disc)) / rel_speed2
        t = np.where((closing > 0) & (disc >= 0), t, cfg.ttc_cap)
        t[gap2 <= 0] = 0.0
        ped_ttc = np.minimum(t.min(axis=1, initial=cfg.ttc_cap), cfg.ttc_cap)
        wall_ttc = self._wall_ttc(rx, ry, cos, sin, speed)
        wall_ttc[touching] = 0.0
        return {
            "min_clearance": best[:, 0],
            "front_clearance": best[:, 1],
            "left_clearance": best[:, 2],
            "right_clearance": best[:, 4],
            "rear_clearance": best[:, 3],
            "front_obstacle_clearance": walls[:, 1],
            "ttc": np.minimum(wall_ttc, ped_ttc),
            "ped_approach_rate": np.maximum(rate.max(axis=1, initial=0.0), 0.0),
            "ped_clearance": humans[:, 0],
            "front_ped_clearance": humans[:, 1],
            "ped_ttc": ped_ttc,
            "crowd_count": np.count_nonzero(clear < cfg.crowd_radius, axis=1).astype(np.float64),
        }

    def _wall_clearances(self, rx: np.ndarray, ry: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        """Nearest segment surface overall and per sector (front, left, rear, right): (M, 5).

        Exact: the nearest point of a segment inside a wedge is its foot point, one of its end
        points, or where it crosses a wedge boundary, so these candidates are all that is needed.
        """
        cap = self.sensing.sensor_range
        dx, dy, inv_length2 = self.dx, self.dy, self._frame[4]
        t = np.minimum(np.maximum(-(rx * dx + ry * dy) * inv_length2, 0.0), 1.0)
        cx = np.concatenate([rx + t * dx, rx, rx + dx], axis=1)  # foot, start, end points
        cy = np.concatenate([ry + t * dy, ry, ry + dy], axis=1)
        dist = np.hypot(cx, cy) - self.offset
        out = _sector_minima(dist, np.arctan2(cy, cx) - yaw, cap)
        # The four wedge boundaries (-45°, +45°, +135°, -135°) cast as rays against every segment.
        angles = yaw + _BOUNDARY_ANGLES  # (M, 4)
        ux, uy = np.cos(angles)[:, :, None], np.sin(angles)[:, :, None]
        denom = ux * dy - uy * dx  # (M, 4, S)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (rx * dy - ry * dx)[:, None, :] / denom
            u = (rx[:, None, :] * uy - ry[:, None, :] * ux) / denom
        hit = (s >= 0) & (u >= 0) & (u <= 1)
        boundary = np.where(hit, s, np.inf).min(axis=2) - self.offset  # (M, 4)
        # front = boundaries 0, 1; left = 1, 2; rear = 2, 3; right = 3, 0.
        by_sector = np.minimum(boundary, boundary[:, [1, 2, 3, 0]])
        out[:, 1:] = np.minimum(out[:, 1:], by_sector)
        return np.minimum(out, cap)

    def _wall_ttc(
        self, rx: np.ndarray, ry: np.ndarray, cos: np.ndarray, sin: np.ndarray, speed: np.ndarray
    ) -> np.ndarray:
        """Time until the robot disc, going straight on at its speed, touches a segment: (M,).

        The disc meets a segment when its centre enters the capsule of radius robot + wall
        around it: two flat sides and two round caps.
        """
        reach = self.offset
        ex, ey, nx, ny, _ = self._frame
        along, side = -(rx * ex + ry * ey), -(rx * nx + ry * ny)
        u_along, u_side = cos * ex + sin * ey, cos * nx + sin * ny
        with np.errstate(divide="ignore", invalid="ignore"):
            s_side = (np.copysign(reach, side) - side) / u_side
            foot = along + s_side * u_along
            s_min = np.where((s_side >= 0) & (foot >= 0) & (foot <= self.length), s_side, np.inf)
            side2 = side * side - reach * reach
            for cap_along in (along, along - self.length):
                wu = cap_along * u_along + side * u_side
                disc = wu * wu - cap_along * cap_along - side2
                s = -wu - np.sqrt(disc)
                s_min = np.minimum(s_min, np.where((disc >= 0) & (s >= 0), s, np.inf))
            t = s_min.min(axis=1) / speed
        return np.where(speed > 1e-9, np.minimum(t, self.sensing.ttc_cap), self.sensing.ttc_cap)

    def rays(self, pos, yaw, humans_pos, humans_radius):
        """`StaticScene.rays` in numpy: every ray against every segment and human at once."""
        cap = self.sensing.sensor_range
        angles = yaw + self.ray_angles
        ux, uy = np.cos(angles), np.sin(angles)  # (R,)
        rx, ry = self.ax - pos[0], self.ay - pos[1]  # (S,)
        denom = ux[:, None] * self.dy - uy[:, None] * self.dx  # cross(u, d), (R, S)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (rx * self.dy - ry * self.dx) / denom
            t = (rx * uy[:, None] - ry * ux[:, None]) / denom
        hit = (s >= 0) & (t >= 0) & (t <= 1)
        walls = np.where(hit, s, np.inf).min(axis=1, initial=np.inf) - self.wall_radius
        hrel = humans_pos - pos  # (H, 2)
        proj = ux[:, None] * hrel[:, 0] + uy[:, None] * hrel[:, 1]  # (R, H)
        miss2 = (hrel**2).sum(axis=1) - proj**2
        half = humans_radius**2 - miss2
        s_h = proj - np.sqrt(np.maximum(half, 0.0))
        humans = np.where((half >= 0) & (proj > 0), s_h, np.inf).min(axis=1, initial=np.inf)
        offset = self.robot_radius
        return (
            np.clip(walls - offset, 0.0, cap),
            np.clip(humans - offset, 0.0, cap),
        )
