"""The route hint the shipped CrowdNav policies see beside CrowdNav-v0's observation.

CrowdNav-v0's observation has the straight-line goal bearing but no hint of the route, so a
stateless policy walks into the dead ends of the maze-like layouts (HA-VLN agents follow an
instruction that describes the route; PointNav agents have memory). The shipped learned
policies therefore also see where the geodesic path goes, as an HA-VLN instruction would say it:

======  ===============================================================================
index   meaning (appended after the env's own vector)
======  ===============================================================================
0, 1    cos and sin of the bearing, from the heading, of the geodesic path 0.5 m ahead
2, 3    the same 2 m ahead (where the path turns next)
4       geodesic distance to the goal / ``goal_distance_scale``, clipped to 1
======  ===============================================================================

The hint is computed from the env a policy is given (``load_policy(name, env)``), never by the
env, so CrowdNav-v0's default observation is unchanged bit for bit; training wraps the env in
:class:`RouteHint`, which appends the same numbers.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from evoplan_gym.envs.crowdnav.env import CrowdNavEnv

__all__ = ["HINT_SIZE", "RouteHint", "crowdnav_env", "route_hint"]

HINT_SIZE = 5
_LOOKAHEADS = (0.5, 2.0)  # m along the geodesic path


def crowdnav_env(env: gym.Env[Any, Any]) -> CrowdNavEnv:
    """The CrowdNav-v0 env under any wrappers, or a TypeError naming what was given."""
    base = env.unwrapped
    if not isinstance(base, CrowdNavEnv):
        raise TypeError(f"needs an evoplan/CrowdNav-v0 env, got {type(base).__name__}")
    return base


def route_hint(env: CrowdNavEnv) -> npt.NDArray[np.float32]:
    """The :data:`HINT_SIZE` route-hint values of the env's current state (see the module)."""
    if env.episode is None:
        raise RuntimeError("route_hint: call env.reset() first")
    position = env.robot_position()
    yaw = float(env.state.yaw[0])
    hint = np.empty(HINT_SIZE, dtype=np.float32)
    for i, lookahead in enumerate(_LOOKAHEADS):
        direction = env.distance_field.direction_at(position, lookahead=lookahead)
        if not direction.any():  # at the goal or off the grid: straight at the goal
            direction = env.goal - position
        bearing = float(np.arctan2(direction[1], direction[0])) - yaw
        hint[2 * i] = np.cos(bearing)
        hint[2 * i + 1] = np.sin(bearing)
    geodesic = float(env.distance_field.distance_at(position))
    scale = env.config.goal_distance_scale
    hint[4] = min(geodesic / scale, 1.0) if np.isfinite(geodesic) else 1.0
    return hint


class RouteHint(gym.ObservationWrapper[npt.NDArray[np.float32], np.int64, Any]):
    """CrowdNav-v0 with the route hint appended to its vector observation (for training)."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self._base = crowdnav_env(env)
        if self._base.config.observation != "vector":
            raise ValueError("RouteHint needs observation: 'vector' (the default)")
        space = env.observation_space
        assert isinstance(space, spaces.Box)
        low = np.concatenate([space.low, np.full(HINT_SIZE, -1.0, np.float32)])
        low[-1] = 0.0
        self.observation_space = spaces.Box(low, np.ones_like(low), dtype=np.float32)

    def observation(self, observation: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        return np.concatenate([observation, route_hint(self._base)])


def with_hint(
    observations: npt.NDArray[np.float32], env: CrowdNavEnv | None, width: int
) -> npt.NDArray[np.float32]:
    """A ``(N, D)`` batch of CrowdNav-v0 observations with the route hint appended, from
    ``env`` (a batch of one), or the batch unchanged when it already has the hint (``width``)."""
    if observations.shape[1] == width:
        return observations
    if observations.shape[1] + HINT_SIZE != width:
        raise ValueError(
            f"observation has {observations.shape[1]} values; this policy takes CrowdNav-v0's "
            f"{width - HINT_SIZE} (its default sensing) or {width} with the route hint"
        )
    if env is None:
        raise ValueError(
            "this policy sees the route hint, computed from the env it acts in: load it with "
            "load_policy(name, env) or wrap the env in evoplan_gym.policies.features.RouteHint"
        )
    if len(observations) != 1:
        raise ValueError(
            "the route hint comes from the one env the policy is bound to; for a vector env wrap "
            "each sub-env in evoplan_gym.policies.features.RouteHint"
        )
    return np.concatenate([observations, route_hint(env)[None]], axis=1)
