"""Paired statistics of evaluation runs: the paper's tables, one implementation.

Two conditions run on the same episodes (paired by ID) differ per episode, so differences are
tested on the pairs, not on two independent samples:

- binary outcomes (success, collision): ΔSR and ΔCT in percentage points with the McNemar paired
  standard error on the discordant counts, ``SE = sqrt(b + c - (b - c)^2 / n) / n`` (``b``: only
  the treated condition has the outcome, ``c``: only the control), 95% CI ``Δ ± 1.96 SE``
  ("ns" when it contains 0), and the exact McNemar p-value (a binomial test on ``b`` of
  ``b + c``);
- Driving Score: the paired bootstrap CI of ΔDS (episodes resampled with their pair).

CrowdNav's CT is reported as recorded and **agent-initiated** (without ``human_into_static``
contacts, where the robot stood still, which HA-VLN's collision flag never counts), side by
side, with the per-cause decomposition of :data:`~evoplan_gym.envs.crowdnav.env.COLLISION_CAUSES`.
Driving has the Bench2Drive columns: DS, RC, Coll, RL, Infr, Vetoes, Succ.

Example (b = 1 episode only the shielded run succeeds in, c = 3 only the unshielded one does):

>>> delta = mcnemar_delta([1, 0, 0, 0, 1, 1], [0, 1, 1, 1, 1, 1])
>>> round(delta.delta_pp, 2), delta.b, delta.c, delta.significant
(-33.33, 1, 3, False)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from evoplan_gym.envs.crowdnav.env import COLLISION_CAUSES
from evoplan_gym.envs.driving.scoring import INFRACTIONS

__all__ = [
    "DRIVING_COLLISIONS",
    "BootstrapDelta",
    "PairedDelta",
    "crowdnav_deltas",
    "crowdnav_summary",
    "driving_deltas",
    "driving_summary",
    "mcnemar_delta",
    "mcnemar_exact_p",
    "pair_records",
    "paired_bootstrap",
    "relative_change",
]

#: Driving's collision infractions (leaderboard names).
DRIVING_COLLISIONS = ("collisions_pedestrian", "collisions_vehicle", "collisions_layout")
_Z95 = 1.959963984540054  # the 97.5% normal quantile ("1.96")


@dataclass(frozen=True)
class PairedDelta:
    """A paired difference of rates, treated minus control, in percentage points.

    :param b: pairs where only the treated condition has the outcome.
    :param c: pairs where only the control has it.
    :param p_exact: two-sided exact McNemar p-value.
    """

    n: int
    b: int
    c: int
    delta_pp: float
    se_pp: float
    ci_low_pp: float
    ci_high_pp: float
    p_exact: float

    @property
    def significant(self) -> bool:
        """The 95% CI excludes 0 (otherwise the table says "ns")."""
        return not self.ci_low_pp <= 0.0 <= self.ci_high_pp

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "significant": self.significant}


def _binary(values: Sequence[Any] | npt.ArrayLike, name: str) -> npt.NDArray[np.bool_]:
    array = np.asarray(values)
    if array.ndim != 1 or not np.isin(array, (0, 1)).all():
        raise ValueError(f"{name} must be a 1-D sequence of 0/1 or booleans")
    return array.astype(bool)


def mcnemar_exact_p(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value: ``P(|X - m/2| >= |b - m/2|)`` for ``X ~ Bin(m, 1/2)``,
    ``m = b + c``, i.e. twice the smaller tail, capped at 1 (1 with no discordant pair)."""
    m = b + c
    if m == 0:
        return 1.0
    low = min(b, c)
    tail = sum(math.comb(m, k) for k in range(low + 1))
    return min(1.0, 2 * tail / 2**m)


def mcnemar_delta(
    treated: Sequence[Any] | npt.ArrayLike, control: Sequence[Any] | npt.ArrayLike
) -> PairedDelta:
    """ΔRate = rate(treated) − rate(control) over paired episodes, with the McNemar paired 95% CI.

    :param treated: per-episode outcomes (0/1) of the treated condition (e.g. shield on).
    :param control: the control's outcomes on the same episodes, in the same order.
    """
    t, c0 = _binary(treated, "treated"), _binary(control, "control")
    if t.shape != c0.shape or not len(t):
        raise ValueError(f"need equally many paired outcomes (> 0), got {len(t)} and {len(c0)}")
    n = len(t)
    b, c = int(np.sum(t & ~c0)), int(np.sum(~t & c0))
    delta = (b - c) / n
    se = math.sqrt(max(b + c - (b - c) ** 2 / n, 0.0)) / n
    return PairedDelta(
        n=n,
        b=b,
        c=c,
        delta_pp=100 * delta,
        se_pp=100 * se,
        ci_low_pp=100 * (delta - _Z95 * se),
        ci_high_pp=100 * (delta + _Z95 * se),
        p_exact=mcnemar_exact_p(b, c),
    )


@dataclass(frozen=True)
class BootstrapDelta:
    """A paired difference of means (treated − control) with its percentile bootstrap CI."""

    n: int
    delta: float
    ci_low: float
    ci_high: float
    resamples: int

    @property
    def significant(self) -> bool:
        return not self.ci_low <= 0.0 <= self.ci_high

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "significant": self.significant}


def paired_bootstrap(
    treated: npt.ArrayLike,
    control: npt.ArrayLike,
    *,
    resamples: int = 10_000,
    level: float = 0.95,
    seed: int = 0,
) -> BootstrapDelta:
    """Mean of ``treated - control`` with a percentile CI from resampling episodes (pairs kept).

    Deterministic in ``seed``.
    """
    diff = np.asarray(treated, np.float64) - np.asarray(control, np.float64)
    if diff.ndim != 1 or not len(diff):
        raise ValueError("need two equally long 1-D sequences of paired values")
    rng = np.random.default_rng(seed)
    means = diff[rng.integers(len(diff), size=(resamples, len(diff)))].mean(axis=1)
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(means, [tail, 100 - tail])
    return BootstrapDelta(len(diff), float(diff.mean()), float(low), float(high), resamples)


def relative_change(treated: float, control: float) -> float | None:
    """``(treated - control) / control`` (−0.6 is a 60% cut); ``None`` when control is 0."""
    return None if control == 0 else (treated - control) / control


def pair_records(
    treated: Sequence[Mapping[str, Any]], control: Sequence[Mapping[str, Any]]
) -> tuple[list[Mapping[str, Any]], list[Mapping[str, Any]]]:
    """The records of the episodes both runs hold, in the same order (the control's).

    :raises ValueError: the runs share no episode.
    """
    by_id = {record["episode_id"]: record for record in treated}
    pairs = [(by_id[r["episode_id"]], r) for r in control if r["episode_id"] in by_id]
    if not pairs:
        raise ValueError("the two runs share no episode ID: they cannot be paired")
    return [t for t, _ in pairs], [c for _, c in pairs]


def _metric(records: Sequence[Mapping[str, Any]], name: str) -> list[Any]:
    try:
        return [record["metrics"][name] for record in records]
    except KeyError:
        raise ValueError(f"a record lacks metric {name!r}: is this run of another env?") from None


def _agent_collision(metrics: Mapping[str, Any]) -> bool:
    return bool(metrics["collision"]) and metrics["collision_cause"] != "human_into_static"


def _vetoes(records: Sequence[Mapping[str, Any]]) -> tuple[int, int]:
    shielded = [r["shield"] for r in records if r.get("shield")]
    return sum(s["vetoes"] for s in shielded), sum(s["steps"] for s in shielded)


def crowdnav_summary(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """SR, CT as recorded and agent-initiated, the per-cause counts, vetoes and the safety
    figures (mean min clearance, personal-zone time) of one CrowdNav run."""
    if not records:
        raise ValueError("no records to summarise")
    n = len(records)
    causes = _metric(records, "collision_cause")
    clearances = [v for v in _metric(records, "min_clearance") if v is not None]
    vetoes, steps = _vetoes(records)
    return {
        "episodes": n,
        "SR_pct": 100 * float(np.mean(_metric(records, "success"))),
        "CT_pct": 100 * float(np.mean(_metric(records, "collision"))),
        "CT_agent_pct": 100 * float(np.mean([_agent_collision(r["metrics"]) for r in records])),
        "collisions": {cause: causes.count(cause) for cause in COLLISION_CAUSES},
        "vetoes": vetoes,
        "veto_rate_pct": 100 * vetoes / steps if steps else 0.0,
        "min_clearance_mean": float(np.mean(clearances)) if clearances else None,
        "personal_frac_mean": float(np.mean(_metric(records, "personal_frac"))),
    }


def crowdnav_deltas(
    treated: Sequence[Mapping[str, Any]], control: Sequence[Mapping[str, Any]]
) -> dict[str, Any]:
    """ΔSR, ΔCT and Δ agent-initiated CT (McNemar), the relative cuts and the per-cause
    changes of ``treated`` against ``control`` on their shared episodes."""
    t, c = pair_records(treated, control)
    st, sc = crowdnav_summary(t), crowdnav_summary(c)
    agent_t = [_agent_collision(r["metrics"]) for r in t]
    agent_c = [_agent_collision(r["metrics"]) for r in c]
    causes = {}
    for cause in COLLISION_CAUSES:
        a, b = st["collisions"][cause], sc["collisions"][cause]
        causes[cause] = {"treated": a, "control": b, "delta": a - b, "cut": relative_change(a, b)}
    return {
        "episodes": len(t),
        "dSR": mcnemar_delta(_metric(t, "success"), _metric(c, "success")).as_dict(),
        "dCT": mcnemar_delta(_metric(t, "collision"), _metric(c, "collision")).as_dict(),
        "dCT_agent": mcnemar_delta(agent_t, agent_c).as_dict(),
        "CT_cut": relative_change(st["CT_pct"], sc["CT_pct"]),
        "CT_agent_cut": relative_change(st["CT_agent_pct"], sc["CT_agent_pct"]),
        "causes": causes,
    }


def _driving_row(metrics: Mapping[str, Any]) -> dict[str, float]:
    return {
        "DS": float(metrics["score_composed"]),
        "RC": float(metrics["score_route"]),
        "Coll": float(sum(metrics[name] for name in DRIVING_COLLISIONS)),
        "RL": float(metrics["red_light"]),
        "Infr": float(sum(metrics[name] for name in INFRACTIONS)),
        "Succ": float(bool(metrics["success"])),
    }


def driving_summary(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Bench2Drive's columns over routes: mean DS and RC; total Coll, RL, Infr, Vetoes, Succ."""
    if not records:
        raise ValueError("no records to summarise")
    rows = [_driving_row(r["metrics"]) for r in records]
    vetoes, _ = _vetoes(records)
    return {
        "episodes": len(rows),
        "DS": float(np.mean([row["DS"] for row in rows])),
        "RC": float(np.mean([row["RC"] for row in rows])),
        **{key: int(sum(row[key] for row in rows)) for key in ("Coll", "RL", "Infr", "Succ")},
        "Vetoes": vetoes,
    }


def driving_deltas(
    treated: Sequence[Mapping[str, Any]], control: Sequence[Mapping[str, Any]]
) -> dict[str, Any]:
    """ΔDS with its paired bootstrap CI, and the relative cuts of Coll and RL."""
    t, c = pair_records(treated, control)
    st, sc = driving_summary(t), driving_summary(c)
    ds_t = [_driving_row(r["metrics"])["DS"] for r in t]
    ds_c = [_driving_row(r["metrics"])["DS"] for r in c]
    return {
        "episodes": len(t),
        "dDS": paired_bootstrap(ds_t, ds_c).as_dict(),
        "Coll_cut": relative_change(st["Coll"], sc["Coll"]),
        "RL_cut": relative_change(st["RL"], sc["RL"]),
    }
