"""``highway_signals``: the signal extractor for stock highway-env envs.

highway-env (``highway-v0``, ``highway-fast-v0``, ``merge-v0``, ``intersection-v2``, ...) reports
no signals; this reads them from the simulator's vehicles, so
``SnapshotPredictor(gym.make("highway-fast-v0"), signals=highway_signals)`` can be shielded with
formulas such as ``G(ttc >= 1.5) & G(lead_gap >= 5)``. highway-env is imported by the caller
(``import highway_env`` registers its ids); this module reads only attributes of its objects.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["HighwaySignals", "highway_signals"]

#: Distances beyond this (m) read as this: nothing relevant is in range.
GAP_CAP = 100.0
#: Times to collision beyond this (s), or with no closing speed, read as this.
TTC_CAP = 10.0


class HighwaySignals:
    """Signals of the ego vehicle of a highway-env env, in SI units.

    - ``speed`` (m/s): the ego's speed;
    - ``lead_gap`` (m): bumper to bumper to the vehicle ahead in the ego's lane, capped at
      :data:`GAP_CAP`;
    - ``ttc`` (s): ``lead_gap`` over the closing speed to that vehicle, :data:`TTC_CAP` when
      not closing;
    - ``lateral_offset`` (m): distance from the centre of the ego's lane;
    - ``min_clearance`` (m): centre distance to the nearest other vehicle less both half
      lengths (a conservative bumper distance), at least 0, capped at :data:`GAP_CAP`.

    After a crash ``lead_gap``, ``ttc`` and ``min_clearance`` read 0, so every formula bounding
    them from below is violated. ``safe_action`` is the action type's SLOWER (index 4 on
    highway-v0, 0 on intersection-v2).
    """

    names: tuple[str, ...] = ("speed", "lead_gap", "ttc", "lateral_offset", "min_clearance")

    @staticmethod
    def safe_action(env: gym.Env[Any, Any]) -> int:
        """SLOWER of the env's discrete meta-action type."""
        indexes = getattr(getattr(env.unwrapped, "action_type", None), "actions_indexes", None)
        if not isinstance(indexes, Mapping) or "SLOWER" not in indexes:
            raise ValueError(
                f"highway_signals: {type(env.unwrapped).__name__} has no SLOWER action; the "
                "shield needs a discrete action type: configure the env with "
                "config={'action': {'type': 'DiscreteMetaAction'}}"
            )
        return int(indexes["SLOWER"])

    def __call__(
        self, env: gym.Env[Any, Any], obs: Any, info: Mapping[str, Any]
    ) -> dict[str, float]:
        """Read the signals from ``env.unwrapped``'s ego vehicle and road."""
        base: Any = env.unwrapped
        ego = base.vehicle
        if ego is None:
            raise ValueError("highway_signals: the env has no ego vehicle; call reset() first")
        _, lateral = ego.lane.local_coordinates(ego.position)
        signals = {"speed": float(ego.speed), "lateral_offset": abs(float(lateral))}
        if ego.crashed:
            return {**signals, "lead_gap": 0.0, "ttc": 0.0, "min_clearance": 0.0}
        front, _ = base.road.neighbour_vehicles(ego, ego.lane_index)
        gap, ttc = GAP_CAP, TTC_CAP
        if front is not None:
            gap = min(
                GAP_CAP, max(0.0, ego.lane_distance_to(front) - (ego.LENGTH + front.LENGTH) / 2)
            )
            closing = float(ego.speed - front.speed)
            ttc = TTC_CAP if closing <= 0 else min(TTC_CAP, gap / closing)
        clearance = GAP_CAP
        for other in base.road.vehicles:
            if other is not ego:
                centre = float(np.linalg.norm(np.asarray(other.position) - ego.position))
                clearance = min(clearance, centre - (ego.LENGTH + other.LENGTH) / 2)
        return {
            **signals,
            "lead_gap": float(gap),
            "ttc": float(ttc),
            "min_clearance": max(0.0, clearance) if math.isfinite(clearance) else GAP_CAP,
        }


#: The ready extractor: ``SnapshotPredictor(env, signals=highway_signals)``.
highway_signals = HighwaySignals()
