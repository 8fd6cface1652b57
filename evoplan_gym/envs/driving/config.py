"""Settings of Driving-v0: every key of ``gym.make("evoplan/Driving-v0", config={...})``.

:class:`DrivingConfig` is the whole config (:meth:`~evoplan_gym.envs.driving.env.DrivingEnv.
default_config` gives it as a plain dict); :class:`EgoConfig` holds the keyword latch and
P-controller, :class:`RewardConfig` the reward terms, and
:class:`~evoplan_gym.envs.driving.lights.LightTiming` the traffic-light phases.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from evoplan_gym.envs.driving.lights import LightTiming

__all__ = ["DrivingConfig", "EgoConfig", "RewardConfig"]


@dataclass(frozen=True)
class EgoConfig:
    """The ego's keyword latch and P-controller."""

    delta_v: float = 2.0  # m/s added to the target speed by ACCELERATE
    max_target_speed: float = 14.0  # m/s cap of the target speed (above the 12 m/s limit)
    initial_speed: float = 6.0  # m/s, also the initial target speed
    gain: float = 1.0 / 0.6  # 1/s, P-controller gain (highway-env's KP_A)
    max_accel: float = 3.0  # m/s², comfort throttle limit
    comfort_brake: float = 4.0  # m/s², brake limit of every action but EMERGENCY_STOP
    emergency_brake: float = 8.0  # m/s², brake limit of EMERGENCY_STOP

    def __post_init__(self) -> None:
        for name in ("delta_v", "max_target_speed", "gain", "max_accel"):
            if getattr(self, name) <= 0:
                raise ValueError(f"ego.{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.comfort_brake <= self.emergency_brake:
            raise ValueError(
                "ego: need 0 < comfort_brake <= emergency_brake, got "
                f"{self.comfort_brake} and {self.emergency_brake}"
            )
        if not 0 <= self.initial_speed <= self.max_target_speed:
            raise ValueError(
                f"ego.initial_speed must be in [0, max_target_speed], got {self.initial_speed}"
            )


@dataclass(frozen=True)
class RewardConfig:
    """Reward terms per decision; each is reported apart in ``info["rewards"]``."""

    progress: float = 0.1  # per metre of route completed
    collision: float = -10.0  # per collision
    red_light: float = -5.0  # per red light run
    route_completed: float = 10.0  # on finishing the route


@dataclass(frozen=True)
class DrivingConfig:
    """Every setting of Driving-v0; :meth:`DrivingEnv.default_config` gives it as a dict."""

    layout: Literal["grid", "single"] = "grid"  # 2 x 2 grid of intersections, or one
    split: Literal["train", "eval"] = "train"  # route pool (40 routes each)
    traffic_density: float = 1.0  # background vehicles per approach of the intersection ahead
    # of the ego (0–4; 1.0: 4 vehicles), kept around the ego as it drives
    pedestrians: bool = False  # the routes' zebra crossings (even route ids) and their walkers
    simulation_frequency: int = 10  # Hz, simulator ticks per second
    decision_period: int = 10  # ticks per decision (env step)
    terminate_on_collision: bool = True
    max_decisions: int = 200  # truncation
    max_vehicles: int = 20  # NPCs at most, scenario actors included
    traffic_lights: bool = True  # False: no lights at all (NPCs and ego drive through)
    scoring: bool = True  # False: no infraction bookkeeping (benchmark baseline)
    route_timeout_base_s: float = 60.0  # s, route timeout = base + length / timeout_speed
    route_timeout_speed: float = 4.0  # m/s
    blocked_s: float = 90.0  # s standing still (not at a red) that ends the route
    scenario_timeout_s: float = 60.0  # s after an event fires to get 60 m past it
    lights: LightTiming = field(default_factory=LightTiming)
    ego: EgoConfig = field(default_factory=EgoConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    screen_size: int = 600  # px, square render
    render_scaling: float = 4.0  # px per m

    def __post_init__(self) -> None:
        if not 0 <= self.traffic_density <= 4:
            raise ValueError(f"traffic_density must be in [0, 4], got {self.traffic_density}")
        for name in ("simulation_frequency", "decision_period", "max_decisions"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.max_vehicles < 0:
            raise ValueError(f"max_vehicles must be >= 0, got {self.max_vehicles}")
