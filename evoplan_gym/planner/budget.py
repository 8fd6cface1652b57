"""The evolutionary loop's budget and selection settings, apart from the loop so that the CLI
can show their defaults without importing the planner (``evoplan --help`` stays fast)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["EvolutionConfig"]


@dataclass(frozen=True)
class EvolutionConfig:
    """Budget and selection pressure of the loop.

    :param population_size: elites kept (distinct plans).
    :param tournament_size: candidates drawn per parent selection; the best-ranked wins.
    :param max_iterations: children proposed at most.
    :param time_limit_s: wall-clock budget of the loop, in seconds.
    :param seed: seeds parent selection (the proposer has its own seed).
    :param age_penalty: subtracted from a candidate's first non-verdict rank term each time it
        is picked as a parent, so a parent whose children keep failing to improve yields its
        place to others (the loop escapes local optima instead of re-mining one candidate).
    :param improve_s: seconds spent shortening the first valid plan (cycles cut, redundant
        actions and cancelling pairs eliminated, stretches shortcut; each edit re-checked by
        the whole cascade, see :mod:`~evoplan_gym.planner.shorten`); 0 keeps it as found.
    :param anytime_s: after that, seconds spent restarting searches from points of the plan
        to find shorter completions (:func:`~evoplan_gym.planner.shorten.improve_plan`);
        the whole budget is used, so it is off (0) by default.
    """

    population_size: int = 8
    tournament_size: int = 2
    max_iterations: int = 20_000
    time_limit_s: float = 60.0
    seed: int = 0
    age_penalty: float = 0.25
    improve_s: float = 2.0
    anytime_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("population_size", "tournament_size", "max_iterations"):
            if getattr(self, name) < 1:
                raise ValueError(f"EvolutionConfig: {name} must be >= 1, got {getattr(self, name)}")
        if not self.time_limit_s > 0:
            raise ValueError(f"EvolutionConfig: time_limit_s must be > 0, got {self.time_limit_s}")
        for name in ("improve_s", "anytime_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"EvolutionConfig: {name} must be >= 0, got {getattr(self, name)}")
