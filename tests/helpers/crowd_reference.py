"""The vectorised numpy social force of `evoplan_gym.envs.crowdnav.crowd`, as a test reference.

The package computes the velocities with one numba kernel;
tests/envs/crowdnav/test_kernels.py holds the two to each other on random crowds.
`ReferenceCrowd` inherits all but the forces from `Crowd` (input
checks, routes, state, `step`) and computes them with the numpy code as it was before the port:
every human against every body at once, as ``(2, H, K)`` offsets to humans | robots | walls.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from evoplan_gym.envs.crowdnav.crowd import _EPS, Crowd, _checked, _log

__all__ = ["ReferenceCrowd"]

FloatArray = npt.NDArray[np.float64]

_RIGHT = np.array([[1.0], [-1.0]])  # e[::-1] * _RIGHT = (e_y, −e_x), the right of heading e


class ReferenceCrowd(Crowd):
    """`Crowd` with its numba kernel replaced by the numpy algorithm it was ported from."""

    def _build_constants(self) -> None:
        """Precompute what does not depend on the robots: wall geometry, group averaging."""
        seg = self.segments
        self._seg_a = seg[:, :2].T.copy()  # (2, S) starts
        self._seg_d = (seg[:, 2:] - seg[:, :2]).T.copy()  # (2, S) start-to-end vectors
        length2 = (self._seg_d**2).sum(axis=0)
        # d / |d|², so (p − a) · dn is the closest point's fraction along the segment (posts: 0).
        self._seg_dn = self._seg_d * np.divide(
            1.0, length2, out=np.zeros_like(length2), where=length2 > 0
        )
        grouped = self.group >= 0
        same = (self.group[:, None] == self.group[None, :]) & grouped[:, None]
        self._grouped = grouped.astype(np.float64)
        self._group_mean: FloatArray | None = None
        if grouped.any() and self.params.group_cohesion > 0:
            self._group_mean = (same / np.maximum(same.sum(axis=1, keepdims=True), 1)).T

    def _columns(self, robot_radius: FloatArray, n_robots: int) -> tuple[FloatArray, ...]:
        """Per-column constants of the repulsion from humans | robots | walls: the pair constant
        ``C = log A + (r_i + r_k) / B`` (H, K), so that repulsion = ``exp(C − d / B)``, and the
        (K,) rows ``1 / B``, anisotropy weight ``w = c0 + c1 (n · e)`` and sidestep factor."""
        p = self.params
        r = self.radius[:, None]
        h, n_walls = len(r), len(self.segments)
        humans = _log(p.human_strength) + (r + self.radius) / p.human_range
        np.fill_diagonal(humans, -np.inf)
        radii = np.broadcast_to(robot_radius, (n_robots,))
        robots = _log(p.robot_strength) + (r + radii) / p.robot_range
        robots[~self.attentive] = -np.inf
        walls = np.broadcast_to(
            _log(p.wall_strength) + (r + self.wall_radius) / p.wall_range, (h, n_walls)
        )
        kinds = np.repeat([0, 1, 2], [h, n_robots, n_walls])
        bodies = kinds < 2
        inv_range = np.array([1.0 / p.human_range, 1.0 / p.robot_range, 1.0 / p.wall_range])
        return (
            np.concatenate((humans, robots, walls), axis=1),
            inv_range[kinds],
            # w = λ + (1 − λ)(1 + cos φ)/2 = c0 + c1 (n·e), as n·e = −cos φ; walls: w = 1.
            np.where(bodies, (1.0 + p.anisotropy) / 2.0, 1.0),
            np.where(bodies, -(1.0 - p.anisotropy) / 2.0, 0.0),
            # sidestep · max(0, cos φ) = −sidestep · min(0, n·e); walls: none.
            np.where(bodies, -p.sidestep, 0.0),
        )

    def _goal(self, P: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Vector ``(2, H)`` and distance ``(H,)`` from each human to its target."""
        to_goal = self._target.T - P
        return to_goal, np.sqrt(to_goal[0] * to_goal[0] + to_goal[1] * to_goal[1])

    def desired_velocities(self, pos, vel, robots_pos, robots_vel, robot_radius, *, dt=0.25):
        """`Crowd.desired_velocities` in numpy: arrived walkers move on, then all forces act."""
        h = len(self.radius)
        P = _checked(pos, "pos", h).T  # (2, H): rows x and y
        V = _checked(vel, "vel", h).T
        robots = _checked(robots_pos, "robots_pos", None)
        n_robots = len(robots)
        robots_v = _checked(robots_vel, "robots_vel", n_robots)
        radii = np.asarray(robot_radius, dtype=np.float64)
        pair, inv_range, c0, c1, side = self._columns(radii, n_robots)
        p = self.params

        to_goal, dist = self._goal(P)
        arrived = dist < self._arrival
        if arrived.any():
            self._phase = (self._phase + arrived) % self._period
            self._target = self._route[np.arange(h), self._phase]
            self.legs_completed += arrived
            to_goal, dist = self._goal(P)
        e = to_goal / np.maximum(dist, _EPS)
        force = (e * (self.speed * np.minimum(1.0, dist * self._inv_slowdown)) - V) / p.tau

        # Offsets x_i − y_k (2, H, K) to each human from every body: humans | robots | walls,
        # where a wall's y_k is its closest point (computed from the segment's start, in place).
        seen = (robots + p.robot_lookahead * robots_v).T
        offsets = P[:, :, None] - np.concatenate((P, seen, self._seg_a), axis=1)[:, None]
        walls = offsets[:, :, h + n_robots :]
        t = np.clip(np.einsum("cis,cs->is", walls, self._seg_dn), 0.0, 1.0)
        walls -= np.einsum("is,cs->cis", t, self._seg_d)

        d = np.sqrt(np.maximum(np.einsum("cik,cik->ik", offsets, offsets), _EPS * _EPS))
        inv_d = 1.0 / d
        magnitude = np.exp(pair - d * inv_range)
        along = np.einsum("cik,ci->ik", offsets, e) * inv_d  # n_ik · e_i = −cos φ_ik
        weight = (c1 * along + c0) * magnitude * inv_d
        force += np.einsum("cik,ik->ci", offsets, weight)
        sidestep = (np.minimum(along, 0.0) * magnitude) @ side
        force += e[::-1] * _RIGHT * sidestep  # the right of e is (e_y, −e_x)
        if self._group_mean is not None:
            force += p.group_cohesion * (P @ self._group_mean - P * self._grouped)

        new = V + dt * force
        speed = np.sqrt(new[0] * new[0] + new[1] * new[1])
        new *= np.minimum(1.0, self.params.max_speed_factor * self.speed / np.maximum(speed, _EPS))
        return np.ascontiguousarray(new.T)
