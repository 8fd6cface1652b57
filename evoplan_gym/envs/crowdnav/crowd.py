"""A social-force crowd model (Helbing & Molnár 1995; Helbing et al. 2000), for N robots.

One numba kernel over humans and bodies (numpy spent its time dispatching small array
operations), no env: the CrowdNav world feeds it the positions it reads back from pymunk, and
tests or env-free users let it integrate positions itself. Every human ``i`` (position ``x_i``,
velocity ``v_i``, radius ``r_i``, preferred speed ``u_i``) feels, per unit mass (m/s²):

* **Goal attraction** ``(u_i e_i − v_i) / tau`` with ``e_i`` the unit vector to its current
  target. A *walker* visits its route ping-pong: start, waypoint 1, …, waypoint n, …, waypoint 1,
  start, … (the start counts as the route's first point) and moves on once within
  ``arrival_radius`` of its target. A *standing* human (no waypoints) targets its start and slows
  down inside ``stand_slowdown`` of it: ``u_i`` is scaled by ``min(1, distance / stand_slowdown)``,
  so it stands still, can be pushed, and walks back.
* **Repulsion** from every other body ``j`` (another human, a robot, the closest point of a wall
  segment) at centre distance ``d_ij`` along the unit vector ``n_ij`` pointing from ``j`` to ``i``:
  ``A_j exp((r_i + r_j − d_ij) / B_j) (w_ij n_ij + s_ij t_i)``. For humans and robots the
  anisotropy ``w_ij = λ + (1 − λ)(1 + cos φ_ij) / 2`` with ``cos φ_ij = −n_ij · e_i`` weighs bodies
  ahead more than those behind, and ``s_ij = sidestep · max(0, cos φ_ij)`` pushes towards
  ``t_i``, the right of ``e_i``: two walkers meeting head-on both step to their right and pass
  instead of dead-locking. Walls are isotropic (``w = 1, s = 0``). A robot is seen where it will
  be ``robot_lookahead`` seconds later at its current velocity, and only by *attentive* humans.
* **Group cohesion** ``group_cohesion (c_g − x_i)`` towards the centroid ``c_g`` of the human's
  group, for humans with a group id ≥ 0.

The new velocity ``v_i + dt · Σ forces`` is clipped to ``max_speed_factor · u_i``. There is no
randomness in the model: episode scripts own all of it.

>>> crowd = Crowd(start=[[0.0, 0.0]], waypoints=[[[4.0, 0.0]]], speed=[1.0],
...               attentive=[True], radius=[0.25])
>>> for _ in range(40):  # 10 s
...     crowd.step(0.25)
>>> int(crowd.legs_completed[0])  # reached the waypoint, then came back to the start
2
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numba as nb
import numpy as np
import numpy.typing as npt

__all__ = ["Crowd", "SocialForceParams"]

FloatArray = npt.NDArray[np.float64]

_EPS = 1e-9  # m; floor of distances we divide by (coincident bodies get no direction)
_NO_SLOWDOWN = 1e9  # 1/m; a walker's "slowdown" factor, so min(1, d · it) = 1 for any d > 0


@dataclass(frozen=True)
class SocialForceParams:
    """Constants of the social-force model; forces are per unit mass (m/s²).

    The defaults give walkers who pass each other head-on in a 2 m corridor without contact,
    drift clear of a wall they walk along, and (if attentive) pass a robot standing in their
    path with ~0.6 m of clearance; tests/envs/crowdnav/test_crowd.py holds each of these.
    """

    tau: float = 0.5
    """Relaxation time towards the desired velocity (s)."""
    human_strength: float = 3.0
    """Human–human repulsion at contact, ``A`` (m/s²)."""
    human_range: float = 0.5
    """Human–human repulsion decay length, ``B`` (m)."""
    anisotropy: float = 0.35
    """Weight ``λ`` of a body right behind relative to one right ahead (0–1; 1 is isotropic)."""
    sidestep: float = 1.0
    """Rightward push for a human or robot ahead, as a fraction of its repulsion (≥ 0)."""
    wall_strength: float = 5.0
    """Wall repulsion at contact (m/s²)."""
    wall_range: float = 0.15
    """Wall repulsion decay length (m)."""
    robot_strength: float = 5.0
    """Robot repulsion at contact, felt by attentive humans only (m/s²)."""
    robot_range: float = 0.6
    """Robot repulsion decay length (m)."""
    robot_lookahead: float = 0.5
    """How far ahead a human extrapolates a robot's position at its current velocity (s)."""
    group_cohesion: float = 0.5
    """Spring constant pulling a group member towards its group's centroid (1/s²)."""
    max_speed_factor: float = 1.3
    """Speed cap as a multiple of the human's preferred speed (≥ 1)."""
    arrival_radius: float = 0.3
    """Distance at which a walker counts a waypoint as reached (m)."""
    stand_slowdown: float = 0.5
    """Distance from its spot inside which a standing human slows down (m)."""

    def __post_init__(self) -> None:
        for field in fields(self):
            value = getattr(self, field.name)
            if not math.isfinite(value):
                raise ValueError(f"SocialForceParams.{field.name} must be finite, got {value}")
        positive = ("tau", "human_range", "wall_range", "robot_range", "arrival_radius")
        for name in (*positive, "stand_slowdown"):
            if getattr(self, name) <= 0:
                raise ValueError(f"SocialForceParams.{name} must be > 0, got {getattr(self, name)}")
        for name in ("human_strength", "wall_strength", "robot_strength", "sidestep"):
            if getattr(self, name) < 0:
                raise ValueError(f"SocialForceParams.{name} must be ≥ 0, got {getattr(self, name)}")
        if self.robot_lookahead < 0 or self.group_cohesion < 0:
            raise ValueError("SocialForceParams.robot_lookahead and group_cohesion must be ≥ 0")
        if not 0.0 <= self.anisotropy <= 1.0:
            raise ValueError(
                f"SocialForceParams.anisotropy must be in [0, 1], got {self.anisotropy}"
            )
        if self.max_speed_factor < 1.0:
            raise ValueError(
                f"SocialForceParams.max_speed_factor must be ≥ 1, got {self.max_speed_factor}"
            )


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


class Crowd:
    """H humans under the social-force model, among static wall segments.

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
        self._route = np.zeros((len(cycles), int(self._period.max(initial=1)), 2))  # (H, P, 2)
        for i, c in enumerate(cycles):
            self._route[i, : len(c)] = c
        self._phase = (self._period > 1).astype(np.int64)
        self._target = self._route[np.arange(len(cycles)), self._phase]  # (H, 2)
        walking = self.waypoint_counts > 0
        # A standing human never "arrives" (its threshold is negative) and slows near its spot.
        self._arrival = np.where(walking, self.params.arrival_radius, -1.0)
        self._inv_slowdown = np.where(walking, _NO_SLOWDOWN, 1.0 / self.params.stand_slowdown)

    def _build_constants(self) -> None:
        """Pack what the kernel reads: per-human and per-wall columns, the model's constants."""
        p = self.params
        seg = self.segments
        d = seg[:, 2:] - seg[:, :2]
        length2 = (d**2).sum(axis=1, keepdims=True)
        # d / |d|², so (p − a) · dn is the closest point's fraction along the segment (posts: 0).
        dn = d * np.divide(1.0, length2, out=np.zeros_like(length2), where=length2 > 0)
        self._walls = np.concatenate((seg[:, :2], d, dn), axis=1)  # (S, 6): a, d, dn
        columns = (self.speed, self.radius, p.max_speed_factor * self.speed, self._arrival)
        self._humans = np.stack((*columns, self._inv_slowdown, self.attentive), axis=1)
        grouped = self.group >= 0
        dense = np.unique(self.group[grouped], return_inverse=True)[1]
        self._group_index = np.full(len(self.group), -1, np.int64)  # groups as 0 … G−1
        self._group_index[grouped] = dense
        self._model = np.array(
            [
                p.tau,
                _log(p.human_strength),
                1.0 / p.human_range,
                _log(p.robot_strength),
                1.0 / p.robot_range,
                _log(p.wall_strength),
                1.0 / p.wall_range,
                # w = λ + (1 − λ)(1 + cos φ)/2 = c0 + c1 (n·e), as n·e = −cos φ.
                (1.0 + p.anisotropy) / 2.0,
                -(1.0 - p.anisotropy) / 2.0,
                p.sidestep,
                p.robot_lookahead,
                p.group_cohesion,
                self.wall_radius,
            ]
        )

    @property
    def targets(self) -> FloatArray:
        """``(H, 2)`` the point each human is heading for (its spot, for a standing human)."""
        return self._target.copy()

    def forecast(self) -> Crowd:
        """A copy with its own route progress (targets, phases, legs), for looking ahead: its
        :meth:`desired_velocities` over several steps leaves this crowd as it is."""
        other = copy.copy(self)
        other._phase, other._target = self._phase.copy(), self._target.copy()
        other.legs_completed = self.legs_completed.copy()
        return other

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
        robots = _checked(robots_pos, "robots_pos", None)
        n_robots = len(robots)
        radii = np.asarray(robot_radius, dtype=np.float64)
        if radii.ndim == 0:
            radii = np.full(n_robots, radii)
        if radii.shape != (n_robots,):
            raise ValueError(f"robot_radius must be one radius ≥ 0 or ({n_robots},) of them")
        return _social_velocities(
            _checked(pos, "pos", h),
            _checked(vel, "vel", h),
            robots,
            _checked(robots_vel, "robots_vel", n_robots),
            radii,
            float(dt),
            self._humans,
            self._group_index,
            self._walls,
            self._model,
            self._route,
            self._period,
            self._phase,
            self.legs_completed,
            self._target,
        )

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


def _checked(value: npt.ArrayLike, name: str, rows: int | None) -> FloatArray:
    """A ``(rows, 2)`` float64 array (any row count if ``rows`` is None), cheaply checked."""
    array = np.asarray(value, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 2 or (rows is not None and array.shape[0] != rows):
        wanted = f"({'R' if rows is None else rows}, 2)"
        raise ValueError(f"{name} must have shape {wanted}, got {array.shape}")
    return array


_F1 = nb.types.Array(nb.float64, 1, "A", readonly=True)
_F2 = nb.types.Array(nb.float64, 2, "A", readonly=True)
_F3 = nb.types.Array(nb.float64, 3, "A", readonly=True)
_I1 = nb.types.Array(nb.int64, 1, "A", readonly=True)
_I1_OUT = nb.types.Array(nb.int64, 1, "C")
_F2_OUT = nb.types.Array(nb.float64, 2, "C")


@nb.njit(cache=True)
def _body_push(ox, oy, ex, ey, inv_d, magnitude, c0, c1):
    """Anisotropic repulsion ``magnitude · w · n`` from a human or robot at offset ``o``, and
    ``min(0, n·e) · magnitude``, the sidestep's share (it points along the right of ``e``)."""
    along = (ox * ex + oy * ey) * inv_d  # n · e = −cos φ
    weight = (c1 * along + c0) * magnitude * inv_d
    return ox * weight, oy * weight, min(along, 0.0) * magnitude


@nb.njit(
    (_F2, _F2, _F2, _F2, _F1, nb.float64, _F2, _I1, _F2, _F1, _F3, _I1, _I1_OUT, _I1_OUT, _F2_OUT),
    cache=True,
)
def _social_velocities(
    pos,
    vel,
    robots,
    robots_vel,
    robots_radius,
    dt,
    humans,
    group,
    walls,
    model,
    route,
    period,
    phase,
    legs,
    target,
):
    """`Crowd.desired_velocities`: advance arrived walkers (``phase``, ``legs``, ``target`` in
    place), then sum every force per human; each human pair is evaluated once for both."""
    (
        tau,
        log_ah,
        inv_bh,
        log_ar,
        inv_br,
        log_aw,
        inv_bw,
        c0,
        c1,
        sidestep,
        lookahead,
        cohesion,
        wall_r,
    ) = model
    h_count = pos.shape[0]
    for k in range(robots.shape[0]):
        if not robots_radius[k] >= 0.0:
            raise ValueError("robot_radius must be one radius ≥ 0 or (R,) of them")
    e = np.empty((h_count, 2))
    force = np.empty((h_count, 2))
    side = np.zeros(h_count)
    centroid = np.zeros((group.max() + 1 if h_count else 0, 3))  # Σx, Σy, count per group
    for i in range(h_count):
        speed, arrival, inv_slowdown = humans[i, 0], humans[i, 3], humans[i, 4]
        x, y = pos[i, 0], pos[i, 1]
        gx, gy = target[i, 0] - x, target[i, 1] - y
        dist = math.sqrt(gx * gx + gy * gy)
        if dist < arrival:
            phase[i] = (phase[i] + 1) % period[i]
            legs[i] += 1
            target[i, 0], target[i, 1] = route[i, phase[i], 0], route[i, phase[i], 1]
            gx, gy = target[i, 0] - x, target[i, 1] - y
            dist = math.sqrt(gx * gx + gy * gy)
        e[i, 0], e[i, 1] = gx / max(dist, _EPS), gy / max(dist, _EPS)
        u = speed * min(1.0, dist * inv_slowdown)
        force[i, 0] = (e[i, 0] * u - vel[i, 0]) / tau
        force[i, 1] = (e[i, 1] * u - vel[i, 1]) / tau
        if group[i] >= 0:
            centroid[group[i], 0] += x
            centroid[group[i], 1] += y
            centroid[group[i], 2] += 1.0

    for i in range(h_count):  # human pairs: same distance and magnitude both ways
        for j in range(i + 1, h_count):
            ox, oy = pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1]
            d = math.sqrt(max(ox * ox + oy * oy, _EPS * _EPS))
            magnitude = math.exp(log_ah + (humans[i, 1] + humans[j, 1] - d) * inv_bh)
            fx, fy, s = _body_push(ox, oy, e[i, 0], e[i, 1], 1.0 / d, magnitude, c0, c1)
            force[i, 0] += fx
            force[i, 1] += fy
            side[i] += s
            fx, fy, s = _body_push(-ox, -oy, e[j, 0], e[j, 1], 1.0 / d, magnitude, c0, c1)
            force[j, 0] += fx
            force[j, 1] += fy
            side[j] += s

    out = np.empty((h_count, 2))
    for i in range(h_count):
        radius, vmax, attentive = humans[i, 1], humans[i, 2], humans[i, 5]
        x, y = pos[i, 0], pos[i, 1]
        fx, fy = force[i, 0], force[i, 1]
        for k in range(robots.shape[0] if attentive else 0):  # seen `lookahead` s ahead
            ox = x - (robots[k, 0] + lookahead * robots_vel[k, 0])
            oy = y - (robots[k, 1] + lookahead * robots_vel[k, 1])
            d = math.sqrt(max(ox * ox + oy * oy, _EPS * _EPS))
            magnitude = math.exp(log_ar + (radius + robots_radius[k] - d) * inv_br)
            px, py, s = _body_push(ox, oy, e[i, 0], e[i, 1], 1.0 / d, magnitude, c0, c1)
            fx, fy = fx + px, fy + py
            side[i] += s
        for w in range(walls.shape[0]):  # isotropic, from the closest point of the segment
            ox, oy = x - walls[w, 0], y - walls[w, 1]
            t = min(max(ox * walls[w, 4] + oy * walls[w, 5], 0.0), 1.0)
            ox, oy = ox - t * walls[w, 2], oy - t * walls[w, 3]
            d = math.sqrt(max(ox * ox + oy * oy, _EPS * _EPS))
            weight = math.exp(log_aw + (radius + wall_r - d) * inv_bw) / d
            fx, fy = fx + ox * weight, fy + oy * weight
        push = -sidestep * side[i]  # towards the right of e, (e_y, −e_x)
        fx, fy = fx + e[i, 1] * push, fy - e[i, 0] * push
        g = group[i]
        if g >= 0 and cohesion > 0.0:
            fx += cohesion * (centroid[g, 0] / centroid[g, 2] - x)
            fy += cohesion * (centroid[g, 1] / centroid[g, 2] - y)
        vx, vy = vel[i, 0] + dt * fx, vel[i, 1] + dt * fy
        scale = min(1.0, vmax / max(math.sqrt(vx * vx + vy * vy), _EPS))
        out[i, 0], out[i, 1] = vx * scale, vy * scale
    return out
