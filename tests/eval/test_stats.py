"""Paired statistics against hand-computed examples and scipy as an independent reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as scipy_stats

from evoplan_gym.eval.stats import (
    crowdnav_deltas,
    crowdnav_summary,
    driving_summary,
    mcnemar_delta,
    mcnemar_exact_p,
    paired_bootstrap,
    relative_change,
)


def _pairs(both: int, only_treated: int, only_control: int, neither: int):
    treated = [1] * both + [1] * only_treated + [0] * only_control + [0] * neither
    control = [1] * both + [0] * only_treated + [1] * only_control + [0] * neither
    return treated, control


def test_mcnemar_delta_hand_computed() -> None:
    # n = 100, b = 5, c = 15: delta = -10 pp, SE = sqrt(20 - 100/100)/100 = sqrt(19) pp.
    delta = mcnemar_delta(*_pairs(40, 5, 15, 40))
    assert (delta.n, delta.b, delta.c) == (100, 5, 15)
    assert delta.delta_pp == pytest.approx(-10.0)
    assert delta.se_pp == pytest.approx(math.sqrt(19))
    assert delta.ci_low_pp == pytest.approx(-10 - 1.96 * math.sqrt(19), abs=1e-3)
    assert delta.ci_high_pp == pytest.approx(-10 + 1.96 * math.sqrt(19), abs=1e-3)
    assert delta.significant  # [-18.5, -1.5] excludes 0
    # b = c: no difference, CI symmetric about 0, not significant, exact p = 1.
    even = mcnemar_delta(*_pairs(10, 7, 7, 76))
    assert even.delta_pp == 0 and not even.significant and even.p_exact == 1.0


def test_mcnemar_se_is_the_se_of_the_per_episode_differences() -> None:
    """The McNemar SE equals std(d)/sqrt(n) of d_i = treated_i - control_i (an identity)."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = int(rng.integers(5, 400))
        treated, control = rng.random(n) < rng.random(), rng.random(n) < rng.random()
        d = treated.astype(float) - control.astype(float)
        delta = mcnemar_delta(treated, control)
        assert delta.delta_pp == pytest.approx(100 * d.mean())
        assert delta.se_pp == pytest.approx(100 * d.std() / math.sqrt(n), abs=1e-9)


@pytest.mark.parametrize(("b", "c"), [(0, 0), (0, 1), (3, 9), (9, 3), (12, 12), (40, 71), (1, 30)])
def test_mcnemar_exact_p_matches_scipy_binomtest(b: int, c: int) -> None:
    expected = 1.0 if b + c == 0 else scipy_stats.binomtest(b, b + c, 0.5).pvalue
    assert mcnemar_exact_p(b, c) == pytest.approx(expected, rel=1e-9)


def test_mcnemar_rejects_unpaired_or_non_binary_input() -> None:
    with pytest.raises(ValueError, match="paired"):
        mcnemar_delta([1, 0], [1, 0, 1])
    with pytest.raises(ValueError, match="0/1"):
        mcnemar_delta([0.5, 1], [1, 0])


def test_paired_bootstrap_hand_and_scipy() -> None:
    constant = paired_bootstrap([5.0, 6.0, 7.0], [4.0, 5.0, 6.0])
    assert (constant.delta, constant.ci_low, constant.ci_high) == (1.0, 1.0, 1.0)
    rng = np.random.default_rng(0)
    control = rng.uniform(0, 100, 200)
    treated = control + rng.normal(2.0, 10.0, 200)
    ours = paired_bootstrap(treated, control, resamples=20_000, seed=1)
    assert ours == paired_bootstrap(treated, control, resamples=20_000, seed=1)  # seeded
    reference = scipy_stats.bootstrap(
        (treated, control),
        lambda t, c: np.mean(t - c),
        paired=True,
        vectorized=False,
        n_resamples=20_000,
        method="percentile",
        rng=np.random.default_rng(2),
    ).confidence_interval
    assert ours.delta == pytest.approx(np.mean(treated - control))
    assert ours.ci_low == pytest.approx(reference.low, abs=0.15)
    assert ours.ci_high == pytest.approx(reference.high, abs=0.15)


def _crowdnav(episode: int, success: bool, cause: str | None) -> dict:
    return {
        "episode_id": f"e{episode}",
        "metrics": {
            "success": success,
            "collision": cause is not None,
            "collision_cause": cause,
            "min_clearance": None if episode == 0 else 0.1 * episode,
            "personal_frac": 0.5,
        },
        "shield": {"vetoes": 2, "steps": 10, "veto_rate": 0.2},
    }


def test_crowdnav_summary_and_agent_initiated_ct() -> None:
    control = [
        _crowdnav(0, False, "avoidable"),
        _crowdnav(1, False, "trajectory_crossing"),
        _crowdnav(2, True, None),
        _crowdnav(3, True, None),
    ]
    treated = [
        _crowdnav(3, True, None),  # out of order: paired by ID
        _crowdnav(0, False, "human_into_static"),
        _crowdnav(1, True, None),
        _crowdnav(2, True, None),
    ]
    s = crowdnav_summary(treated)
    assert s["CT_pct"] == 25.0 and s["CT_agent_pct"] == 0.0 and s["SR_pct"] == 75.0
    assert s["collisions"] == {"avoidable": 0, "trajectory_crossing": 0, "human_into_static": 1}
    assert s["veto_rate_pct"] == 20.0
    assert s["min_clearance_mean"] == pytest.approx(0.2)  # the None (no humans) is left out
    d = crowdnav_deltas(treated, control)
    assert d["dSR"]["delta_pp"] == 25.0 and (d["dSR"]["b"], d["dSR"]["c"]) == (1, 0)
    assert d["dCT"]["delta_pp"] == -25.0 and d["dCT_agent"]["delta_pp"] == -50.0
    assert d["CT_agent_cut"] == -1.0 and d["CT_cut"] == -0.5
    assert d["causes"]["avoidable"] == {"treated": 0, "control": 1, "delta": -1, "cut": -1.0}
    assert d["causes"]["human_into_static"]["cut"] is None  # none to cut in the control


def test_driving_summary_columns() -> None:
    from evoplan_gym.envs.driving.scoring import INFRACTIONS

    def route(score: float, vehicle: int, red: int, other: int, success: bool) -> dict:
        counts = dict.fromkeys(INFRACTIONS, 0)
        counts.update(collisions_vehicle=vehicle, red_light=red, min_speed_infractions=other)
        metrics = {"score_composed": score, "score_route": 100.0, "success": success, **counts}
        return {"episode_id": str(score), "metrics": metrics, "shield": None}

    s = driving_summary([route(60.0, 1, 0, 0, False), route(100.0, 0, 0, 0, True)])
    assert s == {
        "episodes": 2,
        "DS": 80.0,
        "RC": 100.0,
        "Coll": 1,
        "RL": 0,
        "Infr": 1,
        "Succ": 1,
        "Vetoes": 0,
    }
    s = driving_summary([route(49.0, 0, 1, 2, False)])
    assert (s["Coll"], s["RL"], s["Infr"]) == (0, 1, 3)


def test_relative_change() -> None:
    assert relative_change(5.2, 30.1) == pytest.approx(-0.8272, abs=1e-4)  # the paper's MLP CT
    assert relative_change(3.0, 0.0) is None


def test_format_ci_prints_the_hand_computed_interval() -> None:
    from evoplan_gym.eval.report import format_ci

    # -10 pp +- 1.96 sqrt(19) = [-18.5, -1.5]; b = c gives 0 with "ns".
    assert format_ci(mcnemar_delta(*_pairs(40, 5, 15, 40)).as_dict()) == "-10.0 [-18.5, -1.5]"
    assert format_ci(mcnemar_delta(*_pairs(10, 7, 7, 76)).as_dict()).endswith(" ns")
    assert format_ci(None) == "-"
