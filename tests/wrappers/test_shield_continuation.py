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
    with pytest.raises(ValueError, match="continuation must be 'hold', 'safe' or 'escape'"):
        ShieldWrapper(env, FORMULA, continuation="brake")  # type: ignore[arg-type]


def test_hold_is_the_default():
    shield = ShieldWrapper(_corridor(3.0), FORMULA, horizon=4)
    assert shield.continuation == "hold"
    assert (shield._held == np.arange(3)[:, None]).all()


def _approaching(gap: float, speed: float) -> CorridorEnv:
    """The robot at rest, the obstacle ``gap`` m ahead and walking into it at ``speed`` m/s."""
    env = _corridor(gap)
    env._obstacle_v = -speed
    return env


def test_escape_continuation_certifies_an_escape_a_stop_after_one_step_cannot_make():
    # Over K = 8 steps (0.8 s) the obstacle closes 0.4 m: standing, or one step BACK and then
    # standing, ends inside 0.5 m; only backing away the whole time keeps the gap.
    env = _approaching(0.7, 0.5)
    backup = ShieldWrapper(env, FORMULA, horizon=8, continuation="safe").decide(BACK)
    held = ShieldWrapper(env, FORMULA, horizon=8).decide(BACK)
    escape = ShieldWrapper(env, FORMULA, horizon=8, continuation="escape").decide(BACK)
    assert backup.vetoed and not held.vetoed
    assert not escape.vetoed and escape.plan == (BACK,) * 8
    assert escape.rho_proposed == pytest.approx(held.rho_proposed)
    # Proposing STOP, the substitute is that escape, not the backup plans' least bad.
    stop = ShieldWrapper(env, FORMULA, horizon=8, continuation="escape").decide(STOP)
    assert stop.vetoed and stop.executed == BACK and stop.plan == (BACK,) * 8


def test_escape_judges_by_the_backup_plan_while_one_is_certified():
    env = _corridor(0.8)  # FORWARD held violates, FORWARD then STOP does not
    escape = ShieldWrapper(env, FORMULA, horizon=5, continuation="escape").decide(FORWARD)
    assert not escape.vetoed and escape.plan == (FORWARD, STOP, STOP, STOP, STOP)
    # Held BACK keeps more clearance than any backup plan, but a backup plan is certified, so
    # a vetoed action is replaced by a backup plan, not by driving on.
    env = _corridor(0.52)
    escape = ShieldWrapper(env, FORMULA, horizon=5, continuation="escape").decide(FORWARD)
    assert escape.vetoed and escape.plan == (BACK, STOP, STOP, STOP, STOP)


@pytest.mark.parametrize("gap", [0.3, 0.52, 0.55, 0.7, 0.8, 1.2, 3.0])
@pytest.mark.parametrize("speed", [0.0, 0.5])
@pytest.mark.parametrize("action", [STOP, FORWARD, BACK])
def test_escape_is_safe_unless_no_backup_plan_is_certified(gap: float, speed: float, action: int):
    # One clause, so no unavoidable clause changes the view: while some action's backup plan
    # is certified, "escape" decides as "safe"; otherwise an action's robustness is the max of
    # its two plans', and it is vetoed exactly when both plans are.
    env = _approaching(gap, speed)
    held, backup, escape = (
        ShieldWrapper(env, FORMULA, horizon=6, continuation=c).decide(action)
        for c in ("hold", "safe", "escape")
    )
    safe = ShieldWrapper(env, FORMULA, horizon=6, continuation="safe")
    if any(safe.decide(b).rho_proposed >= 0 for b in (STOP, FORWARD, BACK)):
        assert escape == backup
    else:
        assert escape.rho_proposed == max(held.rho_proposed, backup.rho_proposed)
        assert escape.vetoed == (held.vetoed and backup.vetoed)
