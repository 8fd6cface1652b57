"""``continuation``: candidate plans that hold their action vs. that take the safe action after."""

from __future__ import annotations

import numpy as np
import pytest

from evoplan_gym.wrappers.shield import ShieldWrapper, StopOnVetoWrapper
from tests.helpers.corridor import BACK, FORWARD, STOP, CorridorEnv

FORMULA = "G(gap >= 0.5)"


def _corridor(gap: float) -> CorridorEnv:
    """The robot at rest, a still obstacle ``gap`` m ahead."""
    env = CorridorEnv()
    env.reset(seed=0)
    env._obstacle, env._obstacle_v = env._x + gap, 0.0
    return env


def test_safe_continuation_certifies_a_step_the_safe_action_can_still_undo():
    # Held for K = 5 steps FORWARD closes 0.5 m (a violation from 0.8 m); once, then STOP, 0.1 m.
    gap = 0.8
    env = _corridor(gap)
    reach = env.DT * env.VELOCITY[FORWARD]
    assert gap - 5 * reach < 0.5 <= gap - reach  # the two plans differ on the formula
    held = ShieldWrapper(env, FORMULA, horizon=5).decide(FORWARD)
    backup = ShieldWrapper(env, FORMULA, horizon=5, continuation="safe").decide(FORWARD)
    assert held.vetoed and held.rho_proposed == pytest.approx(gap - 5 * reach - 0.5)
    assert not backup.vetoed and backup.plan == (FORWARD, STOP, STOP, STOP, STOP)
    assert backup.rho_proposed == pytest.approx(gap - reach - 0.5)


def test_safe_continuation_still_vetoes_a_step_nothing_can_undo():
    env = _corridor(0.55)  # one FORWARD step ends 0.45 m from the obstacle
    decision = ShieldWrapper(env, FORMULA, horizon=5, continuation="safe").decide(FORWARD)
    assert decision.vetoed and decision.rho_proposed == pytest.approx(-0.05)
    assert decision.plan == (BACK, STOP, STOP, STOP, STOP)  # the most robust backup plan


def test_the_stop_baseline_and_the_config_take_it(tmp_path):
    env = _corridor(0.8)
    assert not StopOnVetoWrapper(env, FORMULA, continuation="safe").decide(FORWARD).vetoed
    config = tmp_path / "shield.yaml"
    config.write_text(f"formula: '{FORMULA}'\ncontinuation: safe\n")
    shield = ShieldWrapper.from_config(env, config)
    assert shield.continuation == "safe"
    assert (shield._held[:, 1:] == STOP).all()
    with pytest.raises(ValueError, match="continuation must be 'hold' or 'safe'"):
        ShieldWrapper(env, FORMULA, continuation="brake")  # type: ignore[arg-type]


def test_hold_is_the_default():
    shield = ShieldWrapper(_corridor(3.0), FORMULA, horizon=4)
    assert shield.continuation == "hold"
    assert (shield._held == np.arange(3)[:, None]).all()
