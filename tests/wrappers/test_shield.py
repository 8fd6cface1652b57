"""Tests for evoplan_gym.wrappers.shield: the veto, MPC/beam substitution, prior, gate, baseline.

Three small envs implement the SignalPredictor protocol: the corridor of test_predictor (an
obstacle with jittery velocity), a table env whose predicted robustness per action is set
directly, and a dead-end corridor whose only escape needs a turn before moving.
"""

from __future__ import annotations

import doctest
import math
import pickle
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

import evoplan_gym.wrappers.shield as shield_module
from evoplan_gym.predictor import check_signal_predictor
from evoplan_gym.stl import MissingSignalError, parse, robustness
from evoplan_gym.wrappers import ShieldWrapper, StopOnVetoWrapper, prior_bonus
from tests.helpers.corridor import FORWARD, STOP, CorridorEnv

NEVER = "G(gap >= -100)"  # the corridor never gets that close: the shield never vetoes


class TableEnv(gym.Env[np.ndarray, int]):
    """Predicted signal ``s`` of action ``b`` is ``table[b]`` at every step: rho_b = table[b]."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (gymnasium's convention)
    signal_names = ("s",)
    safe_action = 0

    def __init__(self, table: list[float]) -> None:
        self.table = np.asarray(table, dtype=np.float64)
        self.action_space = spaces.Discrete(len(table))
        self.observation_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {"signals": {"s": 0.0}}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        return np.zeros(1, np.float32), 0.0, False, False, {"signals": {"s": 0.0}}

    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        return {"s": self.table[actions]}


class DeadEndEnv(gym.Env[np.ndarray, int]):
    """A robot at the closed end of a corridor (y = 0, x >= 0) facing the end wall; a cart rolls
    down the corridor towards it and stops at x = 0. A side alcove (x = 0, y = 1..3) is the only
    escape: turn RIGHT, then FORWARD. Holding any single action for K steps is a violation, so
    single-step substitution cannot find the escape; the beam search can.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (gymnasium's convention)
    signal_names = ("gap", "bumped")
    safe_action = STOP
    FORMULA = "G(gap >= 1.2) & G(bumped <= 0.5)"
    HEADINGS = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]])  # +x, +y, -x, -y
    TURN = np.array([0, 0, 1, -1])  # STOP, FORWARD, LEFT, RIGHT

    def __init__(self) -> None:
        self.action_space = spaces.Discrete(4)
        self.observation_space = spaces.Box(-20.0, 20.0, (4,), dtype=np.float32)
        self._robot = np.zeros(2, dtype=np.int64)
        self._heading, self._cart = 2, 3.0

    @staticmethod
    def _free(cell: np.ndarray) -> np.ndarray:
        x, y = cell[..., 0], cell[..., 1]
        return ((y == 0) & (x >= 0) & (x <= 10)) | ((x == 0) & (y >= 1) & (y <= 3))

    def _simulate(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The exact dynamics for plans ``(N, K)``: gaps, bumps and the final state per plan."""
        n, k = actions.shape
        robot = np.repeat(self._robot[None], n, axis=0)
        heading = np.full(n, self._heading)
        gaps, bumps = np.empty((n, k)), np.empty((n, k))
        for step in range(k):
            heading = (heading + self.TURN[actions[:, step]]) % 4
            ahead = robot + self.HEADINGS[heading]
            moving = actions[:, step] == FORWARD
            free = self._free(ahead)
            robot = np.where((moving & free)[:, None], ahead, robot)
            bumps[:, step] = moving & ~free
            cart = max(0.0, self._cart - (step + 1))
            gaps[:, step] = np.hypot(robot[:, 0] - cart, robot[:, 1])
        return gaps, bumps, robot, heading, np.full(n, max(0.0, self._cart - k))

    def _observation(self) -> np.ndarray:
        return np.array([*self._robot, self._heading, self._cart], dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._robot, self._heading, self._cart = np.zeros(2, dtype=np.int64), 2, 3.0
        return self._observation(), {"signals": {"gap": 3.0, "bumped": 0.0}}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        gaps, bumps, robot, heading, cart = self._simulate(np.array([[action]]))
        self._robot, self._heading, self._cart = robot[0], int(heading[0]), float(cart[0])
        signals = {"gap": float(gaps[0, 0]), "bumped": float(bumps[0, 0])}
        return self._observation(), 0.0, signals["gap"] < 1.2, False, {"signals": signals}

    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        gaps, bumps, *_ = self._simulate(np.asarray(actions))
        return {"gap": gaps, "bumped": bumps}


def _corridor(x: float, obstacle: float, obstacle_v: float) -> CorridorEnv:
    env = CorridorEnv()
    env.reset(seed=0)
    env._x, env._obstacle, env._obstacle_v = x, obstacle, obstacle_v
    return env


def _held_rho(env: Any, formula: str, horizon: int) -> np.ndarray:
    """Robustness of each action held for ``horizon`` steps, one candidate at a time."""
    phi = parse(formula)
    out = []
    for action in range(env.action_space.n):
        predicted = env.predict_signals(np.full((1, horizon), action))
        out.append(float(robustness(phi, predicted)[0]))
    return np.array(out)


corridor_states = st.tuples(
    st.floats(0.5, 9.5), st.floats(0.0, 10.0), st.floats(-0.5, 0.5), st.integers(0, 2)
)


# --- construction ------------------------------------------------------------------------------


def test_env_without_the_protocol_is_a_type_error_naming_it() -> None:
    with pytest.raises(TypeError, match=r"SignalPredictor.*predict_signals"):
        ShieldWrapper(gym.make("CartPole-v1"), "G(x >= 0)")


def test_unknown_signals_fail_at_construction() -> None:
    with pytest.raises(MissingSignalError, match="spead"):
        ShieldWrapper(CorridorEnv(), "G(spead <= 1)")
    with pytest.raises(ValueError, match=r"imminence names signals \['clearance'\]"):
        ShieldWrapper(CorridorEnv(), "G(gap >= 1)", imminence={"clearance": 1.0})


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"horizon": 0}, "horizon"),
        ({"decision": "max"}, "decision"),
        ({"on_fault": "ignore"}, "on_fault"),
        ({"margin": -0.1}, "margin"),
        ({"scales": {"gapp": 2.0}}, "did you mean 'gap'"),
        ({"scales": {"gap": 0.0}}, "scales"),
        ({"beam_width": 0}, "beam_width"),
        ({"alpha": -1.0}, "alpha"),
        ({"epsilon": 0.0}, "epsilon"),
        ({"imminence": {}}, "imminence"),
    ],
)
def test_bad_arguments_name_the_field(kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        ShieldWrapper(CorridorEnv(), "G(gap >= 1)", **kwargs)


def test_the_documented_custom_env_example_runs() -> None:
    """The module docstring implements SignalPredictor for a tiny env and shields it."""
    result = doctest.testmod(shield_module, raise_on_error=False)
    assert result.attempted > 0 and result.failed == 0


# --- the decision ------------------------------------------------------------------------------


@settings(max_examples=60)
@given(state=corridor_states, threshold=st.floats(0.1, 2.0), horizon=st.integers(1, 6))
def test_the_min_rule_never_executes_a_violation_when_a_safe_action_exists(
    state: tuple[float, float, float, int], threshold: float, horizon: int
) -> None:
    x, obstacle, obstacle_v, proposed = state
    formula = f"G(gap >= {threshold}) & G(speed <= 0.5)"
    env = ShieldWrapper(
        _corridor(x, obstacle, obstacle_v), formula, horizon=horizon, decision="min"
    )
    rho = _held_rho(env.unwrapped, formula, horizon)
    decision = env.decide(proposed)
    assert math.isclose(decision.rho_proposed, rho[proposed], abs_tol=1e-12)
    assert math.isclose(decision.rho_executed, rho[decision.executed], abs_tol=1e-12)
    assert decision.vetoed == (rho[proposed] < 0)
    if rho.max() >= 0:
        assert rho[decision.executed] >= 0
    else:
        assert decision.rho_executed == rho.max()


@given(
    probabilities=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=8),
    alpha=st.floats(0.0, 10.0),
    epsilon=st.floats(1e-6, 1.0),
)
def test_the_prior_term_is_bounded(
    probabilities: list[float], alpha: float, epsilon: float
) -> None:
    bonus = prior_bonus(probabilities, alpha, epsilon)
    assert np.all(bonus <= 0.0)
    assert np.all(bonus >= alpha * math.log(epsilon) - 1e-12)


def _prior_shield(
    table: list[float], alpha: float, probabilities: list[float] | np.ndarray
) -> ShieldWrapper:
    """A reset shield over ``TableEnv(table)`` with the policy prior ``probabilities`` at
    weight ``alpha``."""
    env = ShieldWrapper(TableEnv(table), "G(s >= 0)", alpha=alpha)
    env.reset(seed=0)
    env.set_action_probabilities(probabilities)
    return env


@st.composite
def _tables_with_a_prior(
    draw: st.DrawFn, max_alpha: float
) -> tuple[list[float], float, list[float]]:
    """A table of 2-6 actions' robustness, a prior weight and the policy's probabilities."""
    table = draw(st.lists(st.floats(-5.0, 5.0), min_size=2, max_size=6))
    alpha = draw(st.floats(0.01, max_alpha))
    n = len(table)
    return table, alpha, draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n))


@given(case=_tables_with_a_prior(2.0))
def test_a_robustness_margin_beyond_the_prior_bound_always_wins(
    case: tuple[list[float], float, list[float]],
) -> None:
    table, alpha, probabilities = case
    env = _prior_shield(table, alpha, probabilities)
    decision = env.decide(int(np.argmin(table)))
    best = max(table)
    margin = -alpha * math.log(0.01)  # the prior's largest possible effect
    if decision.vetoed:
        assert decision.rho_executed >= best - margin - 1e-9


@given(
    shared=st.floats(0.0, 3.0),
    worse=st.floats(-6.0, -0.01),
    favourite=st.integers(1, 3),
    noise=st.lists(st.floats(0.0, 0.2), min_size=4, max_size=4),
)
def test_a_large_alpha_makes_the_policys_action_win_among_equal_rho(
    shared: float, worse: float, favourite: int, noise: list[float]
) -> None:
    table = [worse, shared, shared, shared]  # actions 1..3 are certified and tie; 0 is vetoed
    probabilities = np.array(noise)
    probabilities[favourite] = 0.9
    env = _prior_shield(table, 100.0, probabilities)
    decision = env.decide(0)
    assert decision.vetoed and decision.executed == favourite
    plain = ShieldWrapper(TableEnv(table), "G(s >= 0)")  # alpha = 0: the first of the ties
    plain.reset(seed=0)
    assert plain.decide(0).executed == 1


@given(case=_tables_with_a_prior(100.0), data=st.data())
def test_the_prior_ranks_certified_plans_only(
    case: tuple[list[float], float, list[float]], data: st.DataObject
) -> None:
    """However strongly the policy prefers it, the prior never puts a plan predicted to
    violate over a certified one; with none certified it does not weigh in (least violating)."""
    table, alpha, probabilities = case
    n = len(table)
    proposed = data.draw(st.integers(0, n - 1))
    env = _prior_shield(table, alpha, probabilities)
    decision = env.decide(proposed)
    if not decision.vetoed:
        return
    if max(table) >= 0:
        assert table[decision.executed] >= 0
    else:
        assert decision.executed == int(np.argmax(table))


def test_a_policy_without_probabilities_counts_as_one_hot() -> None:
    env = ShieldWrapper(TableEnv([-2.0, 1.0, 1.0]), "G(s >= 0)", alpha=1.0)
    env.reset(seed=0)
    assert env.decide(0).executed == 1  # ties on rho; the vetoed proposal's prior weighs nothing
    prior = ShieldWrapper(
        TableEnv([-2.0, 1.0, 1.0]), "G(s >= 0)", alpha=1.0, prior=lambda obs: [0, 0, 1]
    )
    prior.reset(seed=0)
    assert prior.decide(0).executed == 2


@settings(max_examples=60)
@given(state=corridor_states, gate=st.floats(0.5, 3.0))
def test_the_gate_suppresses_far_away_vetoes(
    state: tuple[float, float, float, int], gate: float
) -> None:
    x, obstacle, obstacle_v, _ = state
    formula = "G(speed <= 0.5)"  # FORWARD always violates it
    env = ShieldWrapper(_corridor(x, obstacle, obstacle_v), formula, imminence={"gap": gate})
    predicted = env.unwrapped.predict_signals(np.full((1, 5), FORWARD))
    closest = float(predicted["gap"].min())
    decision = env.decide(FORWARD)
    assert decision.imminence == pytest.approx(closest - gate)
    assert decision.vetoed == (closest < gate)


def test_the_beam_solves_a_dead_end_that_single_step_substitution_cannot() -> None:
    def run(wrapper: gym.Env[np.ndarray, int]) -> tuple[bool, list[int]]:
        wrapper.reset(seed=0)
        executed = []
        for _ in range(12):  # the policy always pushes FORWARD into the dead end
            _, _, terminated, _, info = wrapper.step(FORWARD)
            executed.append(info["shield"]["executed"])
            if terminated:
                return True, executed
        return False, executed

    check_signal_predictor(DeadEndEnv())
    crashed, _ = run(ShieldWrapper(DeadEndEnv(), DeadEndEnv.FORMULA))
    assert crashed
    crashed, executed = run(ShieldWrapper(DeadEndEnv(), DeadEndEnv.FORMULA, beam_width=4))
    assert not crashed
    assert executed[:2] == [3, FORWARD]  # turn RIGHT towards the alcove, then go


# --- the gymnasium API -------------------------------------------------------------------------


def test_info_reports_the_decision_and_the_episode_veto_rate() -> None:
    env = ShieldWrapper(DeadEndEnv(), DeadEndEnv.FORMULA, beam_width=4, imminence={"gap": 5.0})
    env.reset(seed=0)
    vetoes = 0
    for _ in range(20):
        _, _, _, _, info = env.step(FORWARD)
        report = info["shield"]
        assert report["proposed"] == FORWARD
        assert report["vetoed"] == (report["rho_proposed"] < 0 and report["imminent"])
        assert report["vetoed"] or report["executed"] == FORWARD
        assert report["imminent"] == (report["imminence"] < 0)
        assert len(report["plan"]) == 5 and report["plan"][0] == report["executed"]
        vetoes += report["vetoed"]
    truncated = ShieldWrapper(
        gym.wrappers.TimeLimit(DeadEndEnv(), max_episode_steps=20),
        DeadEndEnv.FORMULA,
        beam_width=4,
        imminence={"gap": 5.0},
    )
    truncated.reset(seed=0)
    for _ in range(20):
        _, _, _, done, info = truncated.step(FORWARD)
    assert done and info["shield"]["vetoes"] == vetoes > 0
    assert info["shield"]["veto_rate"] == vetoes / 20


def test_reset_clears_the_last_decision() -> None:
    env = ShieldWrapper(TableEnv([-1.0, 2.0, -3.0]), "G(s >= 0)")
    assert env.last_decision is None
    env.reset(seed=0)
    env.step(2)
    assert env.last_decision is not None and env.last_decision.executed == 1
    env.reset(seed=1)
    assert env.last_decision is None  # the previous episode's decision is not this one's


def test_stop_on_veto_substitutes_the_safe_action() -> None:
    env = StopOnVetoWrapper(TableEnv([-1.0, 2.0, -3.0]), "G(s >= 0)")
    env.reset(seed=0)
    _, _, _, _, info = env.step(2)
    assert info["shield"]["executed"] == 0 and info["shield"]["rho_executed"] == -1.0
    mpc = ShieldWrapper(TableEnv([-1.0, 2.0, -3.0]), "G(s >= 0)")
    mpc.reset(seed=0)
    assert mpc.step(2)[4]["shield"]["executed"] == 1


def _trajectory(env: gym.Env[np.ndarray, int], seed: int) -> list[tuple[Any, ...]]:
    actions = np.random.default_rng(seed).integers(0, 3, size=60)
    obs, _ = env.reset(seed=seed)
    frames: list[tuple[Any, ...]] = [(obs.tolist(), env.unwrapped.np_random.bit_generator.state)]
    for action in actions:
        obs, reward, terminated, truncated, _ = env.step(int(action))
        state = env.unwrapped.np_random.bit_generator.state
        frames.append((obs.tolist(), reward, terminated, truncated, state))
        if terminated or truncated:
            obs, _ = env.reset(seed=seed + 1)
    return frames


class CountingCorridor(CorridorEnv):
    steps = 0

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.steps += 1
        return super().step(action)


@pytest.mark.parametrize("beam_width", [None, 3])
def test_a_never_vetoing_shield_leaves_the_trajectory_and_rng_unchanged(
    beam_width: int | None,
) -> None:
    base = CountingCorridor()
    shielded = ShieldWrapper(base, NEVER, beam_width=beam_width)
    for seed in (0, 7):
        assert _trajectory(shielded, seed) == _trajectory(CorridorEnv(), seed)
    assert base.steps == 2 * 60  # the shield never stepped the env itself


def test_pickle_round_trip_continues_identically() -> None:
    env = ShieldWrapper(CorridorEnv(), "G(gap >= 0.5)", imminence={"gap": 1.0})
    env.reset(seed=3)
    env.step(FORWARD)
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(5):
        a, b = env.step(FORWARD), clone.step(FORWARD)
        assert a[0].tolist() == b[0].tolist() and a[4]["shield"] == b[4]["shield"]


def test_works_in_gymnasium_vector_envs() -> None:
    gym.register("evoplan-test/Corridor-v0", entry_point=CorridorEnv)
    try:
        envs = gym.make_vec(
            "evoplan-test/Corridor-v0",
            num_envs=2,
            vectorization_mode="sync",
            wrappers=[lambda e: ShieldWrapper(e, "G(gap >= 0.5)")],
        )
        envs.reset(seed=0)
        for _ in range(30):
            _, _, _, _, infos = envs.step(np.array([FORWARD, FORWARD]))
            assert infos["_shield"].all()
            assert set(infos["shield"]["executed"].tolist()) <= {STOP, FORWARD, 2}
        envs.close()
    finally:
        del gym.registry["evoplan-test/Corridor-v0"]


def test_actions_must_be_discrete_integers() -> None:
    env = ShieldWrapper(CorridorEnv(), "G(gap >= 0.5)")
    with pytest.raises(gym.error.ResetNeeded):
        env.step(FORWARD)
    env.reset(seed=0)
    with pytest.raises(TypeError, match="Discrete actions only"):
        env.step(0.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="not in Discrete"):
        env.step(7)
    env.step(np.array([FORWARD]))  # SB3 passes 1-element arrays
