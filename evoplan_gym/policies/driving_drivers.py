"""Keyword drivers for Driving-v0: a law-abiding expert, a driver with lapses, and an LLM driver.

No vision-language model runs here, so the shield is tested on drivers that make the mistakes
one makes: :class:`LapseDriver` is a rule-based keyword driver that now and then misses a red
light, brakes late or tailgates, and exposes its keyword probabilities (the shield's α prior).
:class:`ExpertDriver` plans with the env's own predictor and obeys every rule (demonstrations).
:class:`LLMDriver` asks the foundation's LLM client for a keyword from a text description of the
scene, only when a server is configured.

Every driver is called as ``driver(obs, info) -> keyword`` with the last ``info`` (its
``"signals"``), and ``driver.reset(seed)`` at each episode start.

Example::

    env = gym.make("evoplan/Driving-v0", config={"split": "eval"})
    driver = LapseDriver()
    obs, info = env.reset(seed=0, options={"route_id": 0})
    driver.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(driver(obs, info))
"""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from evoplan_gym.envs.driving.env import DrivingEnv
from evoplan_gym.envs.driving.scoring import INFRACTIONS
from evoplan_gym.envs.driving.vehicles import Keyword
from evoplan_gym.llm import JSONFailure, LLMClient, LLMNotConfiguredError

__all__ = [
    "ExpertDriver",
    "LLMDriver",
    "LapseConfig",
    "LapseDriver",
    "RouteResults",
    "drive_routes",
    "rule_keyword",
]

_COMFORT_BRAKE = 3.0  # m/s², the deceleration the rule driver plans its stops with
_STOP_BUFFER = 1.5  # m, where the rule driver aims to stop before a line


def rule_keyword(
    signals: dict[str, float], headway_s: float, see_light: bool, see_lead: bool
) -> Keyword:
    """The keyword a careful rule-based driver says, from one decision's signals.

    :param headway_s: the time gap (s) it keeps to the vehicle ahead.
    :param see_light: whether it notices a red or yellow light ahead.
    :param see_lead: whether it notices the vehicle ahead.
    """
    speed = signals["speed"]
    need_stop = see_light and signals["red_stop_margin"] < 150.0
    if need_stop:
        room = signals["red_stop_margin"] - _STOP_BUFFER
        if room < speed**2 / (2.0 * 6.0):
            if room < 0 and speed < 6.0:  # too late to stop short: keep going
                return Keyword.COAST
            return Keyword.EMERGENCY_STOP
        if room < speed**2 / (2.0 * _COMFORT_BRAKE) + speed:
            return Keyword.BRAKE
    if see_lead and signals["lead_gap"] < 100.0:
        gap, closing = signals["lead_gap"], signals["lead_closing_rate"]
        if gap < 4.0 or (closing > 0 and gap / closing < 2.0):
            return Keyword.EMERGENCY_STOP
        if gap < 4.0 + headway_s * speed or (closing > 0 and gap / closing < 4.0):
            return Keyword.BRAKE
        if gap < 6.0 + 1.5 * headway_s * speed:
            return Keyword.COAST
    if signals["target_speed"] + 2.0 <= signals["lane_speed_limit"]:
        return Keyword.ACCELERATE
    if signals["target_speed"] > signals["lane_speed_limit"] + 0.5:
        return Keyword.BRAKE
    return Keyword.COAST


@dataclass(frozen=True)
class LapseConfig:
    """Lapse rates of :class:`LapseDriver` (probabilities in [0, 1])."""

    miss_red: float = 0.45  # per stop line: the light goes unnoticed
    late_brake: float = 0.5  # per hazard onset: the reaction comes late
    late_brake_decisions: int = 2  # decisions of delay of a late reaction
    tailgate: float = 0.4  # per episode: keeps a 0.3 s time gap instead of 2 s
    temperature: float = 0.15  # probability mass spread over the other keywords

    def __post_init__(self) -> None:
        for name in ("miss_red", "late_brake", "tailgate", "temperature"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"LapseConfig.{name} must be in [0, 1], got {getattr(self, name)}")
        if self.late_brake_decisions < 0:
            raise ValueError(
                f"LapseConfig.late_brake_decisions must be >= 0, got {self.late_brake_decisions}"
            )


class LapseDriver:
    """A rule-based keyword driver that makes a careless human's mistakes, at seeded rates.

    :param config: the lapse rates.
    :param seed: seeds the lapses; :meth:`reset` reseeds per episode.
    """

    def __init__(self, config: LapseConfig | None = None, seed: int = 0) -> None:
        self.config = config or LapseConfig()
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: draw this episode's tailgating, forget lights and hazards."""
        self._rng = np.random.default_rng(seed)
        self._headway = 0.3 if self._rng.random() < self.config.tailgate else 2.0
        self._sees_light = self._draw_light()
        self._hazard_delay = 0
        self._in_hazard = False
        self._last_stop = np.inf
        self.probabilities = np.full(len(Keyword), 1.0 / len(Keyword))

    def _draw_light(self) -> bool:
        """Whether the driver will notice the next light (one draw per stop line)."""
        return bool(self._rng.random() >= self.config.miss_red)

    def keyword_probabilities(self, obs: Any, info: dict[str, Any]) -> npt.NDArray[np.float64]:
        """The driver's distribution over keywords for this decision (sums to 1)."""
        self(obs, info)
        return self.probabilities

    def __call__(self, obs: Any, info: dict[str, Any]) -> int:
        """The keyword for this decision; :attr:`probabilities` holds its distribution."""
        signals = info["signals"]
        cfg = self.config
        stop = signals["dist_to_stop_line"]
        if stop > self._last_stop + 5.0:  # passed a stop line: a new light to notice or not
            self._sees_light = self._draw_light()
        self._last_stop = stop
        careful = rule_keyword(signals, self._headway, True, True)
        hazard = careful in (Keyword.BRAKE, Keyword.EMERGENCY_STOP)
        if hazard and not self._in_hazard:
            late = self._rng.random() < cfg.late_brake
            self._hazard_delay = cfg.late_brake_decisions if late else 0
        self._in_hazard = hazard
        see_lead = self._hazard_delay == 0
        see_light = self._sees_light and self._hazard_delay == 0
        if self._hazard_delay > 0:
            self._hazard_delay -= 1
        keyword = rule_keyword(signals, self._headway, see_light, see_lead)
        spread = cfg.temperature / (len(Keyword) - 1)
        self.probabilities = np.full(len(Keyword), spread)
        self.probabilities[keyword] = 1.0 - cfg.temperature
        return int(keyword)


class ExpertDriver:
    """A law-abiding expert that plans with the env's own signal predictor.

    Each decision it takes the most forward keyword (ACCELERATE, COAST, BRAKE, EMERGENCY_STOP)
    whose plan "that keyword, then BRAKE" keeps every rule over ``horizon`` decisions: no red
    light crossed, the speed limit kept, a gap of at least ``min_gap`` m plus ``headway_s``
    seconds of travel, a time to collision of at least ``min_ttc`` s and, with pedestrians on,
    at least ``min_ped_clearance`` m from every walker.

    :param env: the Driving-v0 env (wrapped or not) it drives.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        horizon: int = 6,
        min_gap: float = 3.0,
        min_ttc: float = 2.5,
        headway_s: float = 1.0,
        min_ped_clearance: float = 1.0,
    ) -> None:
        base = env.unwrapped
        if not isinstance(base, DrivingEnv):
            raise TypeError(f"ExpertDriver needs a Driving-v0 env, got {type(base).__name__}")
        self.env = base
        self.horizon, self.min_gap, self.min_ttc = horizon, min_gap, min_ttc
        self.headway_s = headway_s
        self.min_ped_clearance = min_ped_clearance
        plans = np.full((len(Keyword), horizon), int(Keyword.BRAKE), dtype=np.int64)
        plans[:, 0] = np.arange(len(Keyword))
        self._plans = plans

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset: the expert is deterministic."""

    def __call__(self, obs: Any, info: dict[str, Any]) -> int:
        """The first keyword whose plan keeps every rule (EMERGENCY_STOP if none does)."""
        predicted = self.env.predict_signals(self._plans)
        ok = (
            (predicted["crossed_on_red"].max(axis=1) == 0.0)
            & (predicted["speed_over_limit"].max(axis=1) <= 0.3)
            & (
                (predicted["lead_gap"] - self.headway_s * predicted["speed"]).min(axis=1)
                >= self.min_gap
            )
            & (predicted["ttc"].min(axis=1) >= self.min_ttc)
        )
        if "ped_clearance" in predicted:  # pedestrians on: keep clear of walkers too
            ok &= predicted["ped_clearance"].min(axis=1) >= self.min_ped_clearance
        candidates = np.flatnonzero(ok)
        return int(candidates[0]) if len(candidates) else int(Keyword.EMERGENCY_STOP)


_PROMPT = (
    "You drive a car through signalised intersections. Every second you say one keyword: "
    "ACCELERATE (target speed +2 m/s), COAST (keep it), BRAKE (halve it) or EMERGENCY_STOP "
    '(target 0). Scene: {scene}. Reply with JSON {{"keyword": "<KEYWORD>"}}.'
)


class LLMDriver:
    """Asks an LLM for each keyword from a text description of the scene.

    :param client: a configured :class:`~evoplan_gym.llm.LLMClient` (a base URL is required).
    :param fallback: the keyword used when a reply has no valid keyword.
    :raises LLMNotConfiguredError: the client has no server configured.
    """

    def __init__(self, client: LLMClient, fallback: Keyword = Keyword.COAST) -> None:
        if not client.is_configured:
            raise LLMNotConfiguredError(
                "LLMDriver needs an LLM server: pass LLMClient(LLMConfig(base_url=..., "
                "model=...)) or set OPENAI_BASE_URL and EVOPLAN_LLM_MODEL"
            )
        self.client = client
        self.fallback = fallback
        self.failures = 0

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset: each decision is one independent request."""

    @staticmethod
    def describe(signals: dict[str, float]) -> str:
        """The scene as the sentence the model reads."""
        light = "red" if signals["light_red_ahead"] else "not red"
        lead = (
            f"a vehicle {signals['lead_gap']:.0f} m ahead, closing at "
            f"{signals['lead_closing_rate']:.1f} m/s"
            if signals["lead_gap"] < 100.0
            else "no vehicle ahead"
        )
        return (
            f"speed {signals['speed']:.1f} m/s, target {signals['target_speed']:.1f} m/s, "
            f"limit {signals['lane_speed_limit']:.0f} m/s; next stop line "
            f"{signals['dist_to_stop_line']:.0f} m ahead, its light {light}; {lead}"
        )

    def __call__(self, obs: Any, info: dict[str, Any]) -> int:
        """The model's keyword, or :attr:`fallback` when the reply has none."""
        reply = self.client.chat_json(_PROMPT.format(scene=self.describe(info["signals"])))
        if not isinstance(reply, JSONFailure) and isinstance(reply.value, dict):
            word = str(reply.value.get("keyword", "")).strip().upper()
            word = re.sub(r"[^A-Z_]", "", word)
            if word in Keyword.__members__:
                return int(Keyword[word])
        self.failures += 1
        return int(self.fallback)


@dataclass
class RouteResults:
    """What a driver did over a set of routes: the figures the issue's driver bars are about."""

    routes: int = 0
    successes: int = 0
    infractions: Counter[str] = field(default_factory=Counter)
    total_score: float = 0.0

    @property
    def mean_score(self) -> float:
        return self.total_score / max(self.routes, 1)


def drive_routes(env: gym.Env[Any, Any], driver: Any, routes: int) -> RouteResults:
    """Drive routes 0..routes-1 (each reset with its id as seed) and sum the leaderboard results."""
    results = RouteResults()
    for route_id in range(routes):
        obs, info = env.reset(seed=route_id, options={"route_id": route_id})
        driver.reset(seed=route_id)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(driver(obs, info))
            done = terminated or truncated
        metrics = info["episode_metrics"]
        results.routes += 1
        results.successes += int(metrics["success"])
        results.total_score += metrics["score_composed"]
        results.infractions.update({name: int(metrics[name]) for name in INFRACTIONS})
    return results
