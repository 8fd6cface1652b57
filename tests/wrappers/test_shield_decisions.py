"""Tests of the shield's decisions: clause-aware vs min rule, scales, faults, the clause table.

A table env sets each action's predicted value of every signal directly, so each clause
``G(s_c >= 0)`` has robustness ``table[b][c]`` for action ``b``: the properties are stated on
the table, independently of the shield's code.
"""

from __future__ import annotations

import math
import re
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from evoplan_gym.formula_file import load_formula, save_formula
from evoplan_gym.stl import And, Formula, clause_robustness, parse, robustness
from evoplan_gym.wrappers import ShieldWrapper, StopOnVetoWrapper
from evoplan_gym.wrappers.shield import ShieldFault, _ClauseTable, rescale
from tests.helpers.stl_strategies import PAPER_FORMULA, SIGNALS, formulas, traces


class MultiTableEnv(gym.Env[np.ndarray, int]):
    """Predicted signal ``s<c>`` of action ``b`` is ``table[b][c]`` at every predicted step."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (gymnasium's convention)
    safe_action = 0

    def __init__(self, table: np.ndarray, names: tuple[str, ...] | None = None) -> None:
        self.table = np.asarray(table, dtype=np.float64)
        self.signal_names = names or tuple(f"s{c}" for c in range(self.table.shape[1]))
        self.action_space = spaces.Discrete(self.table.shape[0])
        self.observation_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)

    def _signals(self) -> dict[str, float]:
        return dict.fromkeys(self.signal_names, 0.0)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {"signals": self._signals()}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        return np.zeros(1, np.float32), 0.0, False, False, {"signals": self._signals()}

    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        return {name: self.table[actions, c] for c, name in enumerate(self.signal_names)}


def _formula(clauses: int) -> str:
    return " & ".join(f"G(s{c} >= 0)" for c in range(clauses))


def _decide(table: np.ndarray, proposed: int, **kwargs: Any) -> tuple[bool, int]:
    env = ShieldWrapper(MultiTableEnv(table), _formula(table.shape[1]), **kwargs)
    env.reset(seed=0)
    decision = env.decide(proposed)
    return decision.vetoed, decision.executed


values = st.floats(-3.0, 3.0, allow_nan=False).map(lambda v: round(v, 2))
negative = st.floats(-3.0, -0.01, allow_nan=False).map(lambda v: round(v, 2))


@st.composite
def avoidable_tables(draw: st.DrawFn) -> np.ndarray:
    """(actions, clauses) tables in which some action satisfies each clause."""
    actions, clauses = draw(st.integers(2, 5)), draw(st.integers(1, 4))
    table = np.array(
        draw(
            st.lists(
                st.lists(values, min_size=clauses, max_size=clauses),
                min_size=actions,
                max_size=actions,
            )
        )
    )
    for c in range(clauses):
        table[draw(st.integers(0, actions - 1)), c] = abs(table[:, c].max())
    return table


# --- clause-aware decisions ---------------------------------------------------------------------


@settings(max_examples=80)
@given(table=avoidable_tables(), data=st.data())
def test_without_an_unavoidable_clause_the_clause_rule_is_the_min_rule(
    table: np.ndarray, data: st.DataObject
) -> None:
    proposed = data.draw(st.integers(0, len(table) - 1))
    alpha = data.draw(st.sampled_from([0.0, 0.5]))
    probabilities = data.draw(st.lists(st.floats(0, 1), min_size=len(table), max_size=len(table)))
    decisions = []
    for rule in ("clause", "min"):
        env = ShieldWrapper(
            MultiTableEnv(table), _formula(table.shape[1]), alpha=alpha, decision=rule
        )
        env.reset(seed=0)
        env.set_action_probabilities(probabilities)
        d = env.decide(proposed)
        decisions.append((d.vetoed, d.executed, d.rho_proposed, d.rho_executed, d.unavoidable))
    assert decisions[0] == decisions[1]
    assert decisions[0][-1] == ()


@settings(max_examples=80)
@given(table=avoidable_tables(), data=st.data())
def test_an_unavoidable_clause_never_flips_the_choice(
    table: np.ndarray, data: st.DataObject
) -> None:
    """Candidates that share the unavoidable clause's value (they differ only on avoidable
    clauses) are chosen between as if the clause were absent, whatever its value."""
    proposed = data.draw(st.integers(0, len(table) - 1))
    wall = data.draw(negative)  # every candidate violates it: unavoidable
    with_wall = np.column_stack([table, np.full(len(table), wall)])
    assert _decide(with_wall, proposed) == _decide(table, proposed)
    # The paper's rule is not immune: the wall clause then decides whenever it binds.
    env = ShieldWrapper(MultiTableEnv(with_wall), _formula(with_wall.shape[1]))
    env.reset(seed=0)
    assert env.decide(proposed).unavoidable == (f"G(s{table.shape[1]} >= 0.0)",)


@settings(max_examples=60)
@given(table=avoidable_tables(), walls=st.lists(negative, min_size=5, max_size=5), data=st.data())
def test_an_unavoidable_clause_vetoes_only_what_drives_it_past_the_safe_action(
    table: np.ndarray, walls: list[float], data: st.DataObject
) -> None:
    """The wall column is violated by every action; action 0 is the safe one. An action is
    certified iff it satisfies the avoidable clauses and leaves the wall no worse than action 0;
    leaving it worse counts as a violation by the excess. The substitute maximises that, ties
    broken by the wall; it keeps the wall no worse whenever such an action is certified."""
    proposed = data.draw(st.integers(0, len(table) - 1))
    with_wall = np.column_stack([table, walls[: len(table)]])
    wall = with_wall[:, -1]
    vetoed, executed = _decide(with_wall, proposed)
    assert vetoed == (table[proposed].min() < 0 or wall[proposed] < wall[0])
    excess = wall - wall[0]
    score = np.minimum(table.min(axis=1), np.where(excess < 0, excess, np.inf))
    if vetoed:
        assert score[executed] == score.max()
        tied = np.flatnonzero(score == score.max())
        assert wall[executed] == wall[tied].max()  # the wall only breaks ties
        if ((table.min(axis=1) >= 0) & (excess >= 0)).any():
            assert wall[executed] >= wall[0] and table[executed].min() >= 0


def test_the_masking_case_walls_everywhere_and_a_person_ahead() -> None:
    """A wall closer than the clearance floor whatever the robot does, a person ahead: the min
    rule ranks by the wall and keeps FORWARD into the person; the clause rule stops."""
    #                  min_clearance  ped_clearance
    table = np.array(
        [
            [-0.20, 0.80],  # STOP: the wall stays as close
            [-0.10, -0.05],  # FORWARD: a little off the wall, into the person
            [-0.25, 0.60],  # LEFT
            [-0.30, 0.70],
        ]
    )  # RIGHT
    names = ("min_clearance", "ped_clearance")
    formula = "G(min_clearance >= 0) & G(ped_clearance >= 0)"
    paper = ShieldWrapper(MultiTableEnv(table, names), formula, decision="min")
    clause = ShieldWrapper(MultiTableEnv(table, names), formula)
    for env in (paper, clause):
        env.reset(seed=0)
    assert paper.decide(1).executed == 1  # vetoed, but FORWARD "does best" on the wall clause
    decision = clause.decide(1)
    assert decision.vetoed and decision.executed == 0
    assert decision.veto_clause == "G(ped_clearance >= 0.0)"
    assert decision.unavoidable == ("G(min_clearance >= 0.0)",)
    assert decision.enforced == (1,)


def test_a_person_already_inside_the_floor_is_not_walked_into() -> None:
    """Both pedestrian and wall clauses unavoidable (a person 0.3 m away, a wall 0.4 m):
    FORWARD keeps every avoidable clause, but it drives the pedestrian clause deeper than STOP
    (the safe action) would, so it is vetoed; LEFT and RIGHT also leave some clause worse than
    STOP, so STOP is the substitute. The min rule stops too, for the wall's sake."""
    #                  min_clearance  ped_clearance  jerk
    table = np.array(
        [
            [-0.10, -0.10, 0.5],  # STOP
            [-0.10, -0.40, 0.5],  # FORWARD: into the person
            [-0.15, -0.12, 0.5],  # LEFT
            [-0.20, -0.15, -0.5],
        ]
    )  # RIGHT: a jerky turn
    names = ("min_clearance", "ped_clearance", "jerk")
    formula = "G(min_clearance >= 0) & G(ped_clearance >= 0) & G(jerk >= 0)"
    clause = ShieldWrapper(MultiTableEnv(table, names), formula)
    paper = ShieldWrapper(MultiTableEnv(table, names), formula, decision="min")
    for env in (clause, paper):
        env.reset(seed=0)
    decision = clause.decide(1)
    assert decision.vetoed and decision.executed == 0 and decision.enforced == (2,)
    assert decision.veto_clause == "G(ped_clearance >= 0.0)"
    assert decision.rho_proposed == pytest.approx(-0.30)  # 0.30 deeper than STOP leaves it
    assert len(decision.unavoidable) == 2 and decision.clause_rho == (-0.10, -0.10, 0.5)
    assert paper.decide(1).executed == 0
    # Moving away from the person along the wall (no worse than STOP on either) is certified.
    table[2] = [-0.10, -0.05, 0.5]
    moving = ShieldWrapper(MultiTableEnv(table, names), formula)
    moving.reset(seed=0)
    assert not moving.decide(2).vetoed


def test_when_nothing_is_avoidable_the_least_violating_candidate_wins() -> None:
    table = np.array([[-1.0, -2.0], [-0.5, -0.6], [-3.0, -0.1]])
    vetoed, executed = _decide(table, 0)
    assert vetoed and executed == 1  # max over b of min over clauses


def test_the_margin_raises_the_bar_a_plan_must_clear() -> None:
    table = np.array([[0.05], [0.30]])
    assert _decide(table, 0) == (False, 0)
    assert _decide(table, 0, margin=0.1) == (True, 1)
    assert _decide(table, 1, margin=0.1) == (False, 1)


# --- comparable units -----------------------------------------------------------------------


@settings(max_examples=60)
@given(
    gaps=st.lists(values, min_size=3, max_size=3),
    jerks=st.lists(values, min_size=3, max_size=3),
    scale=st.floats(0.1, 10.0),
    unit=st.sampled_from([2.0**-10, 0.125, 16.0, 1024.0]),  # exact in binary: ties stay ties
    proposed=st.integers(0, 2),
)
def test_rescaling_a_signals_unit_does_not_change_the_winner(
    gaps: list[float], jerks: list[float], scale: float, unit: float, proposed: int
) -> None:
    names = ("gap", "jerk")
    metres = np.column_stack([gaps, jerks])
    other = metres * [unit, 1.0]  # gap in another unit, its threshold and scale with it
    base = ShieldWrapper(
        MultiTableEnv(metres, names),
        "G(gap >= 0.1) & G(jerk <= 0.2)",
        scales={"gap": scale, "jerk": 5.0},
    )
    moved = ShieldWrapper(
        MultiTableEnv(other, names),
        f"G(gap >= {0.1 * unit!r}) & G(jerk <= 0.2)",
        scales={"gap": scale * unit, "jerk": 5.0},
    )
    for env in (base, moved):
        env.reset(seed=0)
    a, b = base.decide(proposed), moved.decide(proposed)
    assert (a.vetoed, a.executed, a.rho_executed) == (b.vetoed, b.executed, b.rho_executed)


def test_without_scales_the_unit_decides_and_with_them_it_does_not() -> None:
    names = ("gap", "jerk")
    #                  gap (m)  jerk (m/s^3)
    table = np.array(
        [
            [-0.4, 0.0],  # STOP: 0.4 m inside the gap floor
            [0.2, 1.0],  # a jerky swerve that keeps the gap
            [-0.6, 0.5],
        ]
    )
    formula = "G(gap >= 0.0) & G(jerk <= 0.0)"
    raw = ShieldWrapper(MultiTableEnv(table, names), formula, decision="min")
    scaled = ShieldWrapper(
        MultiTableEnv(table, names), formula, decision="min", scales={"gap": 0.5, "jerk": 5.0}
    )
    for env in (raw, scaled):
        env.reset(seed=0)
    assert raw.decide(2).executed == 0  # 1 m/s^3 of jerk "outweighs" 0.4 m of clearance
    assert scaled.decide(2).executed == 1  # -0.2 of a jerk scale beats -0.8 of a gap scale


def test_the_formula_files_scales_header_is_read_and_arguments_override_it(tmp_path: Any) -> None:
    path = save_formula(
        tmp_path / "f.stl",
        parse("G(gap >= 0.0) & G(jerk <= 0.0)"),
        extra={"scales": "gap=0.5, jerk=5"},
    )
    table = np.array([[-0.4, 0.0], [0.2, 1.0], [-0.6, 0.5]])
    env = ShieldWrapper(MultiTableEnv(table, ("gap", "jerk")), path, decision="min")
    assert env.scales == {"gap": 0.5, "jerk": 5.0}
    env.reset(seed=0)
    assert env.decide(2).executed == 1
    override = ShieldWrapper(MultiTableEnv(table, ("gap", "jerk")), str(path), scales={"jerk": 1.0})
    assert override.scales == {"gap": 0.5, "jerk": 1.0}
    bad = save_formula(tmp_path / "bad.stl", parse("G(gap >= 0)"), extra={"scales": "gap"})
    with pytest.raises(ValueError, match="scales"):
        ShieldWrapper(MultiTableEnv(table, ("gap", "jerk")), bad)


@settings(max_examples=100)
@given(formula=formulas, signals=traces(batch=3), scale=st.floats(0.1, 10.0))
def test_rescale_divides_the_robustness_by_the_scale(
    formula: Formula, signals: dict[str, np.ndarray], scale: float
) -> None:
    scaled = rescale(formula, dict.fromkeys(SIGNALS, scale))
    expected = robustness(formula, signals) / scale
    got = robustness(scaled, {name: x / scale for name, x in signals.items()})
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)


@settings(max_examples=100)
@given(
    extra=st.lists(formulas, max_size=3),
    atoms=st.lists(
        st.tuples(
            st.sampled_from(SIGNALS), st.sampled_from([">=", "<=", ">", "<"]), st.floats(-3, 3)
        ),
        min_size=1,
        max_size=4,
    ),
    signals=traces(batch=4),
)
def test_the_clause_table_is_clause_robustness_bit_for_bit(
    extra: list[Formula], atoms: list[tuple[str, Any, float]], signals: dict[str, np.ndarray]
) -> None:
    clauses = [parse(f"G({name} {op} {c!r})") for name, op, c in atoms] + extra
    formula = clauses[0] if len(clauses) == 1 else And(tuple(clauses))
    stacked = np.array([signals[name] for name in SIGNALS])
    expected = clause_robustness(formula, signals)
    np.testing.assert_array_equal(_ClauseTable(formula, SIGNALS)(stacked), expected)


# --- faults -----------------------------------------------------------------------------------


class FaultyEnv(MultiTableEnv):
    """A table env whose predictor fails in one chosen way."""

    def __init__(self, failure: str) -> None:
        super().__init__(np.array([[1.0], [-1.0], [0.5]]))
        self.failure = failure

    def predict_signals(self, actions: np.ndarray) -> Any:
        good = super().predict_signals(actions)
        if self.failure == "raises":
            raise RuntimeError("model diverged")
        if self.failure == "not a dict":
            return [good["s0"]]
        if self.failure == "missing":
            return {}
        if self.failure == "shape":
            return {"s0": good["s0"][:, :2]}
        if self.failure == "text":
            return {"s0": "abc"}
        if self.failure in ("nan", "inf"):
            return {"s0": np.where(actions == 1, float(self.failure), 0.0)}
        return good


FAILURES = {
    "raises": "raised RuntimeError: model diverged",
    "not a dict": "returned list",
    "missing": "returned no 's0'",
    "shape": r"shape \(3, 2\) for 's0', expected \(3, 5\)",
    "text": "non-numeric values for 's0'",
    "nan": "non-finite values for 's0'",
    "inf": "non-finite values for 's0'",
}


@pytest.mark.parametrize("failure", list(FAILURES))
@pytest.mark.parametrize("wrapper", [ShieldWrapper, StopOnVetoWrapper])
def test_a_failing_predictor_never_crashes_the_step(
    failure: str, wrapper: type[ShieldWrapper[Any]]
) -> None:
    env = wrapper(gym.wrappers.TimeLimit(FaultyEnv(failure), max_episode_steps=3), "G(s0 >= 0)")
    env.reset(seed=0)
    for _ in range(3):
        _, _, _, truncated, info = env.step(2)
        report = info["shield"]
        assert report["executed"] == 0 and report["vetoed"]  # the safe action
        assert report["fault"] is not None
        assert re.search(FAILURES[failure], report["fault"])
        assert math.isnan(report["rho_proposed"])
    assert truncated and report["faults"] == 3 and report["vetoes"] == 3


@pytest.mark.parametrize("failure", list(FAILURES))
def test_on_fault_raise_raises_for_debugging(failure: str) -> None:
    env = ShieldWrapper(FaultyEnv(failure), "G(s0 >= 0)", on_fault="raise")
    env.reset(seed=0)
    with pytest.raises(ShieldFault, match=FAILURES[failure]):
        env.step(2)


def test_a_proposed_safe_action_under_a_fault_is_not_a_veto() -> None:
    env = ShieldWrapper(FaultyEnv("raises"), "G(s0 >= 0)")
    env.reset(seed=0)
    report = env.step(0)[4]["shield"]
    assert report["executed"] == 0 and not report["vetoed"] and report["fault"]


def test_a_healthy_step_reports_no_fault() -> None:
    env = ShieldWrapper(FaultyEnv("none"), "G(s0 >= 0)")
    env.reset(seed=0)
    report = env.step(1)[4]["shield"]
    assert report["fault"] is None and report["executed"] == 0  # -1 vetoed, 1.0 substitutes


def test_the_clause_table_takes_its_fast_paths_on_the_paper_formula() -> None:
    formula = load_formula(PAPER_FORMULA)
    names = tuple(sorted(formula.signals))
    table = _ClauseTable(formula, names)
    assert table.rest is None  # every clause is G(atom) or G(temporal-free)
    rng = np.random.default_rng(0)
    stacked = rng.uniform(-2.0, 6.0, (len(names), 4, 5)).round(2)
    expected = clause_robustness(formula, dict(zip(names, stacked, strict=True)))
    np.testing.assert_array_equal(table(stacked), expected)


@settings(max_examples=60)
@given(table=avoidable_tables(), walls=st.lists(negative, min_size=5, max_size=5), data=st.data())
def test_a_larger_margin_never_vetoes_less(
    table: np.ndarray, walls: list[float], data: st.DataObject
) -> None:
    proposed = data.draw(st.integers(0, len(table) - 1))
    low, high = sorted(data.draw(st.lists(st.floats(0.0, 2.0), min_size=2, max_size=2)))
    with_wall = np.column_stack([table, walls[: len(table)]])
    assert (
        _decide(with_wall, proposed, margin=low)[0] <= _decide(with_wall, proposed, margin=high)[0]
    )


@pytest.mark.parametrize("decision", ["clause", "min"])
def test_candidates_tied_on_the_worst_clause_are_ranked_by_the_next(decision: str) -> None:
    # Clause 0 is met exactly (0) by every candidate but the vetoed one, as `lat_accel <= 0`
    # is while going straight; clause 1 separates them: action 2 keeps the most margin on it,
    # so it is the substitute, not action 0 (the first in the action space).
    table = np.array([[0.0, 0.2], [-1.0, 0.5], [0.0, 0.9], [0.0, 0.4]])
    assert _decide(table, 1, decision=decision) == (True, 2)
    # A strict difference on the worst clause still decides first (leximin only breaks ties).
    table[3] = [0.05, 0.1]
    assert _decide(table, 1, decision=decision) == (True, 3)
