"""The vectorised numpy social-force crowd of `evoplan_gym.envs.pedestrians`, as a test reference.

The package computes the same velocities with one numba kernel; tests/test_kernels.py holds the
two to each other on random crowds. This is the numpy code as it was before the port.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from evoplan_gym.envs.pedestrians import SocialForceParams

__all__ = ["ReferenceCrowd"]

FloatArray = npt.NDArray[np.float64]

_EPS = 1e-9  # m; floor of distances we divide by (coincident bodies get no direction)
_NO_SLOWDOWN = 1e9  # 1/m; a walker's "slowdown" factor, so min(1, d · it) = 1 for any d > 0
_RIGHT = np.array([[1.0], [-1.0]])  # e[::-1] * _RIGHT = (e_y, −e_x), the right of heading e


def _array(name: str, value: npt.ArrayLike, shape: tuple[int, ...]) -> FloatArray:
    """``value`` as a finite float64 array of ``shape`` (-1 = any length), or a clear error."""
    array = np.asarray(value, dtype=np.float64)
    if array.ndim != len(shape) or any(
        s not in (-1, a) for s, a in zip(shape, array.shape, strict=False)
    ):
        parts = ["N" if s == -1 else str(s) for s in shape]
        wanted = f"({parts[0]},)" if len(parts) == 1 else f"({', '.join(parts)})"
        raise ValueError(f"{name} must have shape {wanted}, got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite")
    return array


def _log(strength: float) -> float:
    """``log(A)`` so that ``A exp(x) = exp(log A + x)``; a zero strength switches the term off."""
    return math.log(strength) if strength > 0 else -math.inf


class ReferenceCrowd:
    """H humans under the social-force model, among static wall segments (numpy reference).

    :param start: ``(H, 2)`` start positions (m); a standing human's spot.
    :param waypoints: H sequences of ``(W_i, 2)`` points (m), possibly empty (a standing human).
        Stored padded as :attr:`waypoints` ``(H, W_max, 2)`` (zeros past each count) with
        :attr:`waypoint_counts` ``(H,)``.
    :param speed: ``(H,)`` preferred speeds (m/s, > 0); a standing human walks back at it.
    :param attentive: ``(H,)`` whether each human sees and avoids robots.
    :param radius: ``(H,)`` body radii (m, > 0).
    :param group: ``(H,)`` group ids, -1 for none (default: nobody in a group).
    :param segments: ``(S, 4)`` wall segments ``[x1, y1, x2, y2]`` (m); zero-length ones are posts.
    :param wall_radius: half-thickness of the walls (m).
    :param params: the model's constants.

    State: :attr:`positions` and :attr:`velocities` ``(H, 2)``, integrated by :meth:`step` only
    (an env that integrates positions itself calls :meth:`desired_velocities` with its own), and
    each walker's place on its route (:attr:`targets`, :attr:`legs_completed`).
    """

    def __init__(
        self,
        *,
        start: npt.ArrayLike,
        waypoints: Sequence[npt.ArrayLike],
        speed: npt.ArrayLike,
        attentive: npt.ArrayLike,
        radius: npt.ArrayLike,
        group: npt.ArrayLike | None = None,
        segments: npt.ArrayLike | None = None,
        wall_radius: float = 0.05,
        params: SocialForceParams | None = None,
    ) -> None:
        self.params = params if params is not None else SocialForceParams()
        self.start = _array("start", start, (-1, 2))
        count = len(self.start)
        self.speed = _array("speed", speed, (count,))
        self.radius = _array("radius", radius, (count,))
        self.attentive = np.asarray(attentive, dtype=bool)
        if self.attentive.shape != (count,):
            raise ValueError(f"attentive must have shape ({count},), got {self.attentive.shape}")
        self.group = np.full(count, -1, np.int64) if group is None else np.asarray(group)
        if self.group.shape != (count,) or self.group.dtype.kind not in "iu":
            raise ValueError(
                f"group must be ({count},) integers, got {self.group.dtype} {self.group.shape}"
            )
        if (self.group < -1).any():
            raise ValueError("group ids must be ≥ 0, or -1 for no group")
        if (self.speed <= 0).any() or (self.radius <= 0).any():
            raise ValueError("speed and radius must be > 0 for every human")
        if not (math.isfinite(wall_radius) and wall_radius >= 0):
            raise ValueError(f"wall_radius must be finite and ≥ 0, got {wall_radius}")
        self.wall_radius = float(wall_radius)
        self.segments = _array(
            "segments", np.empty((0, 4)) if segments is None else segments, (-1, 4)
        )
        if len(waypoints) != count:
            raise ValueError(
                f"waypoints must hold one (W, 2) array per human ({count}), got {len(waypoints)}"
            )
        routes = [
            _array(f"waypoints[{i}]", np.empty((0, 2)) if np.size(w) == 0 else w, (-1, 2))
            for i, w in enumerate(waypoints)
        ]
        self.waypoint_counts = np.array([len(w) for w in routes], dtype=np.int64)
        self.waypoints = np.zeros((count, int(self.waypoint_counts.max(initial=0)), 2))
        for i, w in enumerate(routes):
            self.waypoints[i, : len(w)] = w

        self.positions = self.start.copy()
        self.velocities = np.zeros((count, 2))
        self.legs_completed = np.zeros(count, dtype=np.int64)
        self._build_routes(routes)
        self._build_constants()

    def _build_routes(self, routes: list[FloatArray]) -> None:
        """Unroll each ping-pong route into one cycle, so moving on is ``phase + 1 mod period``."""
        cycles = [
            np.concatenate((start[None], w, w[-2::-1])) if len(w) else start[None]
            for start, w in zip(self.start, routes, strict=True)
        ]
        self._period = np.array([len(c) for c in cycles], dtype=np.int64)
        self._route = np.zeros((2, len(cycles), int(self._period.max(initial=1))))  # (2, H, P)
        for i, c in enumerate(cycles):
            self._route[:, i, : len(c)] = c.T
        self._index = np.arange(len(cycles))
        self._advance(np.zeros(len(cycles), dtype=np.int64) + (self._period > 1))
        walking = self.waypoint_counts > 0
        # A standing human never "arrives" (its threshold is negative) and slows near its spot.
        self._arrival = np.where(walking, self.params.arrival_radius, -1.0)
        self._inv_slowdown = np.where(walking, _NO_SLOWDOWN, 1.0 / self.params.stand_slowdown)

    def _build_constants(self) -> None:
        """Precompute what does not depend on the robots: wall geometry, group averaging."""
        p = self.params
        seg = self.segments
        self._seg_a = seg[:, :2].T.copy()  # (2, S) starts
        self._seg_d = (seg[:, 2:] - seg[:, :2]).T.copy()  # (2, S) start-to-end vectors
        length2 = (self._seg_d**2).sum(axis=0)
        # d / |d|², so (p − a) · dn is the closest point's fraction along the segment (posts: 0).
        self._seg_dn = self._seg_d * np.divide(
            1.0, length2, out=np.zeros_like(length2), where=length2 > 0
        )
        self._vmax = p.max_speed_factor * self.speed
        grouped = self.group >= 0
        same = (self.group[:, None] == self.group[None, :]) & grouped[:, None]
        self._group_mean: FloatArray | None = None
        self._grouped = grouped.astype(np.float64)
        if grouped.any() and p.group_cohesion > 0:
            self._group_mean = (same / np.maximum(same.sum(axis=1, keepdims=True), 1)).T
        self._workspace: _Workspace | None = None

    def _workspace_for(self, radii: FloatArray, n_robots: int) -> _Workspace:
        """The pair constants and buffers for these robots, rebuilt only when their radii change."""
        key = (n_robots, radii.tobytes())
        ws = self._workspace
        if ws is not None and ws.key == key:
            return ws
        if radii.shape not in ((), (n_robots,)) or not (radii >= 0).all():
            raise ValueError(f"robot_radius must be one radius ≥ 0 or ({n_robots},) of them")
        robot_radius = np.broadcast_to(radii, (n_robots,))
        p = self.params
        r = self.radius[:, None]
        h, n_robots, n_walls = len(r), len(robot_radius), len(self.segments)
        # Pair constant C = log A + (r_i + r_j) / B, so that repulsion = exp(C − d / B).
        humans = _log(p.human_strength) + (r + self.radius) / p.human_range
        np.fill_diagonal(humans, -np.inf)
        robots = _log(p.robot_strength) + (r + robot_radius) / p.robot_range
        robots[~self.attentive] = -np.inf
        walls = np.broadcast_to(
            _log(p.wall_strength) + (r + self.wall_radius) / p.wall_range, (h, n_walls)
        )
        kinds = np.repeat([0, 1, 2], [h, n_robots, n_walls])  # humans | robots | walls
        bodies = kinds < 2
        # Per-column constants are stored full-size (H, K): same-shape ufuncs are the fastest.
        full = (h, len(kinds))
        ws = _Workspace(
            key=key,
            pair=np.ascontiguousarray(np.concatenate((humans, robots, walls), axis=1)),
            inv_range=np.broadcast_to(
                np.array([1.0 / p.human_range, 1.0 / p.robot_range, 1.0 / p.wall_range])[kinds],
                full,
            ).copy(),
            # w = λ + (1 − λ)(1 + cos φ)/2 = c0 + c1 (n·e), as n·e = −cos φ; walls: w = 1.
            c0=np.broadcast_to(np.where(bodies, (1.0 + p.anisotropy) / 2.0, 1.0), full).copy(),
            c1=np.broadcast_to(np.where(bodies, -(1.0 - p.anisotropy) / 2.0, 0.0), full).copy(),
            # sidestep · max(0, cos φ) = −sidestep · min(0, n·e); walls: none.
            side=np.where(bodies, -p.sidestep, 0.0),
            offsets=np.empty((2, *full)),
        )
        self._workspace = ws
        return ws

    @property
    def targets(self) -> FloatArray:
        """``(H, 2)`` the point each human is heading for (its spot, for a standing human)."""
        return self._target.T.copy()

    def _advance(self, phase: npt.NDArray[np.int64]) -> None:
        """Set each human's place on its route cycle and cache its target ``(2, H)``."""
        self._phase = phase
        self._target = self._route[:, self._index, phase]

    def _goal(self, P: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Vector ``(2, H)`` and distance ``(H,)`` from each human to its target."""
        to_goal = self._target - P
        return to_goal, np.sqrt(to_goal[0] * to_goal[0] + to_goal[1] * to_goal[1])

    def desired_velocities(
        self,
        pos: npt.ArrayLike,
        vel: npt.ArrayLike,
        robots_pos: npt.ArrayLike,
        robots_vel: npt.ArrayLike,
        robot_radius: float | npt.ArrayLike,
        *,
        dt: float = 0.25,
    ) -> FloatArray:
        """The humans' velocities ``(H, 2)`` after ``dt`` seconds of social force.

        Walkers within ``arrival_radius`` of their target move on to the next one first. This
        writes no positions or velocities: an env integrates them itself (pymunk) and passes what
        it reads back.

        :param pos: ``(H, 2)`` human positions (m).
        :param vel: ``(H, 2)`` human velocities (m/s).
        :param robots_pos: ``(R, 2)`` robot positions (m); R may be 0.
        :param robots_vel: ``(R, 2)`` robot velocities (m/s).
        :param robot_radius: the robots' radius (m), one for all or ``(R,)``.
        :param dt: the time step (s).
        """
        h = len(self.radius)
        P = np.ascontiguousarray(_checked(pos, "pos", h).T)  # (2, H): rows x and y
        V = _checked(vel, "vel", h).T
        robots = _checked(robots_pos, "robots_pos", None)
        n_robots = len(robots)
        robots_v = _checked(robots_vel, "robots_vel", n_robots)
        ws = self._workspace_for(np.asarray(robot_radius, dtype=np.float64), n_robots)
        p = self.params

        to_goal, dist = self._goal(P)
        arrived = dist < self._arrival
        if arrived.any():
            self._advance((self._phase + arrived) % self._period)
            self.legs_completed += arrived
            to_goal, dist = self._goal(P)
        e = to_goal / np.maximum(dist, _EPS)
        force = (e * (self.speed * np.minimum(1.0, dist * self._inv_slowdown)) - V) / p.tau

        # Offsets x_i − y_k (2, H, K) to each human from every body: humans | robots | walls,
        # where a wall's y_k is its closest point (computed from the segment's start, in place).
        seen = (robots + p.robot_lookahead * robots_v).T
        offsets = ws.offsets
        np.subtract(
            P[:, :, None], np.concatenate((P, seen, self._seg_a), axis=1)[:, None], out=offsets
        )
        walls = offsets[:, :, h + n_robots :]
        t = np.einsum("cis,cs->is", walls, self._seg_dn)
        np.minimum(np.maximum(t, 0.0, out=t), 1.0, out=t)
        walls -= np.einsum("is,cs->cis", t, self._seg_d)

        d = np.einsum("cik,cik->ik", offsets, offsets)
        np.maximum(d, _EPS * _EPS, out=d)
        np.sqrt(d, out=d)
        inv_d = 1.0 / d
        magnitude = d * ws.inv_range
        np.subtract(ws.pair, magnitude, out=magnitude)
        np.exp(magnitude, out=magnitude)
        along = np.einsum("cik,ci->ik", offsets, e)
        along *= inv_d  # n_ik · e_i = −cos φ_ik
        weight = ws.c1 * along
        weight += ws.c0
        weight *= magnitude
        weight *= inv_d
        np.minimum(along, 0.0, out=along)
        along *= magnitude
        force += np.einsum("cik,ik->ci", offsets, weight)
        force += e[::-1] * _RIGHT * (along @ ws.side)  # the right of e is (e_y, −e_x)
        if self._group_mean is not None:
            force += p.group_cohesion * (P @ self._group_mean - P * self._grouped)

        new = V + dt * force
        speed = np.sqrt(new[0] * new[0] + new[1] * new[1])
        new *= np.minimum(1.0, self._vmax / np.maximum(speed, _EPS))
        return np.ascontiguousarray(new.T)

    def step(
        self,
        dt: float,
        robots_pos: npt.ArrayLike | None = None,
        robots_vel: npt.ArrayLike | None = None,
        robot_radius: float | npt.ArrayLike = 0.25,
    ) -> None:
        """Advance :attr:`positions` and :attr:`velocities` by ``dt`` (semi-implicit Euler).

        For tests and env-free use: without ``robots_pos`` there are no robots, and without
        ``robots_vel`` they stand still.
        """
        if robots_pos is None:
            robots_pos = np.empty((0, 2))
        if robots_vel is None:
            robots_vel = np.zeros(np.shape(robots_pos))
        self.velocities = self.desired_velocities(
            self.positions, self.velocities, robots_pos, robots_vel, robot_radius, dt=dt
        )
        self.positions = self.positions + dt * self.velocities


@dataclass
class _Workspace:
    """Per-column constants of the repulsion (humans | robots | walls) and the offsets buffer."""

    key: tuple[int, bytes]  # the robot count and radii it was built for
    pair: FloatArray  # (H, K) log A + (r_i + r_k) / B; −inf where a pair does not interact
    inv_range: FloatArray  # (H, K) 1 / B
    c0: FloatArray  # (H, K) anisotropy weight w = c0 + c1 (n · e)
    c1: FloatArray  # (H, K)
    side: FloatArray  # (K,) sidestep factor on min(0, n · e)
    offsets: FloatArray  # (2, H, K) buffer of x_i − y_k


def _checked(value: npt.ArrayLike, name: str, rows: int | None) -> FloatArray:
    """A ``(rows, 2)`` float64 array (any row count if ``rows`` is None), cheaply checked."""
    array = np.asarray(value, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 2 or (rows is not None and array.shape[0] != rows):
        wanted = f"({'R' if rows is None else rows}, 2)"
        raise ValueError(f"{name} must have shape {wanted}, got {array.shape}")
    return array
