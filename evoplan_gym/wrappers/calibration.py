"""Conformal robustness margins for the shield (Lindemann et al.'s conformal STL runtime
verification, as a wrapper option).

The shield certifies a plan by its *predicted* robustness, and a predictor that is slightly
optimistic lets a violation through. :func:`calibrate_shield` runs shielded rollouts of a
policy and records, at every step whose K-step plan was then actually followed, how much the
prediction over-estimated the robustness realised over those K steps (on the clauses that
decision enforced). The ``(1 - delta)`` conformal quantile ``q`` of that optimism is the margin:
``ShieldWrapper(..., margin=q)`` certifies a plan only when ``rho_pred - q >= 0``, so that a
certified, followed plan's realised robustness is negative with probability at most about
``delta`` (for steps distributed like the calibration's). :func:`audit_margin` measures that on
held-out episodes.

    calibration = calibrate_shield(env, policy, formula, episodes=[{"seed": s} for s in
                                   range(50)], delta=0.1, out="results/calibration.json")
    shield = ShieldWrapper(env, formula, margin="results/calibration.json")
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.formula_file import formula_hash
from evoplan_gym.stl import Formula
from evoplan_gym.wrappers.shield import ShieldDecision, ShieldWrapper

__all__ = [
    "Calibration",
    "MarginAudit",
    "audit_margin",
    "calibrate_shield",
    "conformal_quantile",
    "plan_outcomes",
    "predicted_robustness",
]

#: ``(obs, info) -> action``; a ``reset(seed=...)`` method, if any, is called every episode.
Policy = Callable[[Any, dict[str, Any]], int]


@dataclass(frozen=True)
class Calibration:
    """The result of :func:`calibrate_shield`.

    :param margin: q, the margin to pass as ``ShieldWrapper(..., margin=q)`` (>= 0).
    :param quantile: the raw conformal quantile of the optimism (may be negative: a pessimistic
        predictor), or ``inf`` when there are too few samples for ``delta``.
    :param delta: the allowed miss rate.
    :param samples: the followed plans the quantile is over.
    :param steps: all shielded steps run.
    :param formula_sha256: the formula's content hash (a margin is only valid for it).
    :param optimism_mean: mean of ``rho_pred - rho_realised``.
    """

    margin: float
    quantile: float
    delta: float
    samples: int
    steps: int
    formula_sha256: str
    optimism_mean: float

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write as JSON, atomically; ``ShieldWrapper(..., margin=path)`` reads it back."""
        return atomic_write(path, json.dumps(asdict(self), indent=2) + "\n")


@dataclass(frozen=True)
class MarginAudit:
    """What :func:`audit_margin` found: among certified steps whose plan was followed, how often
    the realised robustness was negative.

    :param certified: certified (``rho_pred - q >= 0``), followed plans.
    :param violated: those whose realised robustness was negative.
    :param rate: ``violated / certified`` (NaN without certified plans).
    :param binomial_2se: two standard errors of a rate ``delta`` over ``certified`` trials.
    """

    margin: float
    delta: float
    certified: int
    violated: int
    rate: float
    binomial_2se: float
    steps: int
    vetoes: int
    faults: int


def predicted_robustness(decision: ShieldDecision) -> float:
    """The predicted robustness of the executed plan on the clauses the decision enforced
    absolutely (all, or the avoidable ones), before the margin: what is calibrated."""
    return min(decision.clause_rho[i] for i in decision.enforced)


def plan_outcomes(
    shield: ShieldWrapper[Any],
    policy: Policy,
    episodes: Iterable[Mapping[str, Any]],
    *,
    progress: str | None = None,
) -> Iterator[tuple[ShieldDecision, float | None]]:
    """Run ``policy`` under ``shield``; yield every step's decision with the realised robustness
    of its enforced clauses over the next K steps (scaled, like the prediction) when its K-step
    plan was then followed, else ``None``.

    :param episodes: keyword arguments of ``reset`` per episode (``{"seed": 3, "options": ...}``).
    """
    k = shield.horizon
    for reset_kwargs in tqdm(list(episodes), desc=progress, unit="ep", disable=progress is None):
        obs, info = shield.reset(**reset_kwargs)
        reset = getattr(policy, "reset", None)
        if reset is not None:
            reset(seed=reset_kwargs.get("seed"))
        decisions: list[ShieldDecision] = []
        after: list[Mapping[str, float]] = []
        done = False
        while not done:
            obs, _, terminated, truncated, info = shield.step(np.int64(policy(obs, info)))
            assert shield.last_decision is not None
            decisions.append(shield.last_decision)
            after.append(info["signals"])
            done = terminated or truncated
        executed = [decision.executed for decision in decisions]
        for t, decision in enumerate(decisions):
            followed = (
                decision.fault is None
                and t + k <= len(executed)
                and tuple(executed[t : t + k]) == decision.plan
            )
            yield (
                decision,
                shield.realised_robustness(after[t : t + k], decision) if followed else None,
            )


def conformal_quantile(scores: Iterable[float], delta: float) -> float:
    """The ``ceil((n + 1)(1 - delta))``-th smallest of ``n`` scores (split conformal
    prediction's quantile), or ``inf`` when ``n`` is too small for ``delta``."""
    ordered = np.sort(np.fromiter(scores, dtype=np.float64))
    rank = math.ceil((len(ordered) + 1) * (1 - delta))
    return float(ordered[rank - 1]) if rank <= len(ordered) else math.inf


def calibrate_shield(
    env: gym.Env[Any, np.int64],
    policy: Policy,
    formula: Formula | str | os.PathLike[str],
    *,
    episodes: Iterable[Mapping[str, Any]],
    delta: float = 0.1,
    out: str | os.PathLike[str] | None = None,
    progress: bool = True,
    **shield_kwargs: Any,
) -> Calibration:
    """Calibrate the conformal margin q of ``ShieldWrapper(env, formula, **shield_kwargs)`` for
    ``policy`` (see the module docstring).

    :param episodes: keyword arguments of ``reset`` per calibration episode; held out from the
        episodes the margin is then used or audited on.
    :param delta: allowed miss rate; q is the ``ceil((n + 1)(1 - delta))``-th smallest optimism.
    :param out: if given, the calibration is saved there (JSON) for ``margin=out``.
    """
    if not 0 < delta < 1:
        raise ValueError(f"calibrate_shield: delta must be in (0, 1), got {delta!r}")
    if shield_kwargs.get("margin", 0.0) != 0.0:
        raise ValueError("calibrate_shield: calibrate without a margin (margin=0)")
    shield = ShieldWrapper(env, formula, **shield_kwargs)
    scores, steps = [], 0
    outcomes = plan_outcomes(shield, policy, episodes, progress="calibrate" if progress else None)
    for decision, realised in outcomes:
        steps += 1
        if realised is not None:
            scores.append(predicted_robustness(decision) - realised)
    ordered = np.sort(np.array(scores))
    quantile = conformal_quantile(ordered, delta)
    calibration = Calibration(
        margin=max(quantile, 0.0),
        quantile=quantile,
        delta=float(delta),
        samples=len(ordered),
        steps=steps,
        formula_sha256=formula_hash(shield.formula),
        optimism_mean=float(ordered.mean()) if len(ordered) else math.nan,
    )
    if out is not None:
        calibration.save(out)
    return calibration


def audit_margin(
    shield: ShieldWrapper[Any],
    policy: Policy,
    episodes: Iterable[Mapping[str, Any]],
    *,
    delta: float,
    progress: bool = True,
) -> MarginAudit:
    """Run ``policy`` under ``shield`` (with its margin) on held-out ``episodes``; count how
    often a certified plan that was followed had negative realised robustness."""
    certified = violated = steps = vetoes = faults = 0
    outcomes = plan_outcomes(shield, policy, episodes, progress="audit" if progress else None)
    for decision, realised in outcomes:
        steps += 1
        vetoes += decision.vetoed
        faults += decision.fault is not None
        if realised is not None and predicted_robustness(decision) - shield.margin >= 0:
            certified += 1
            violated += realised < 0
    return MarginAudit(
        margin=shield.margin,
        delta=delta,
        certified=certified,
        violated=violated,
        rate=violated / certified if certified else math.nan,
        binomial_2se=2 * math.sqrt(delta * (1 - delta) / certified) if certified else math.nan,
        steps=steps,
        vetoes=vetoes,
        faults=faults,
    )
