"""ShieldConfig and ShieldWrapper.from_config: the shipped configs/shield/*.yaml, strictness,
gate profiles, paths relative to the config file; conformal calibration files."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import evoplan_gym  # noqa: F401 (registers the envs)
from evoplan_gym.config import ConfigError, load_config
from evoplan_gym.formula_file import save_formula
from evoplan_gym.stl import parse
from evoplan_gym.wrappers import ShieldConfig, ShieldWrapper, StopOnVetoWrapper
from evoplan_gym.wrappers.calibration import (
    audit_margin,
    calibrate_shield,
    conformal_quantile,
)
from tests.helpers.corridor import FORWARD, CorridorEnv

CONFIGS = Path(__file__).parents[2] / "configs" / "shield"
ENV_IDS = {
    "crowdnav.yaml": "evoplan/CrowdNav-v0",
    "driving.yaml": "evoplan/Driving-v0",
    "driving_mined.yaml": "evoplan/Driving-v0",
    "driving_nearest.yaml": "evoplan/Driving-v0",
    "driving_strict.yaml": "evoplan/Driving-v0",
}


@pytest.mark.parametrize("name", sorted(ENV_IDS))
def test_every_shipped_config_builds_a_shield_for_every_profile(name: str) -> None:
    config = load_config(CONFIGS / name, ShieldConfig)
    assert "default" in config.profiles
    env = gym.make(ENV_IDS[name])
    for profile in config.profiles:
        shield = ShieldWrapper.from_config(env, CONFIGS / name, profile=profile)
        assert shield.imminence == config.profiles[profile]
        assert shield.horizon == config.horizon and shield.decision == config.decision
    stop = StopOnVetoWrapper.from_config(env, CONFIGS / name)
    assert stop.alpha == 0.0 and isinstance(stop, StopOnVetoWrapper)


def _write(tmp_path: Path, text: str) -> Path:
    (tmp_path / "formulas").mkdir(exist_ok=True)
    save_formula(tmp_path / "formulas" / "gap.stl", parse("G(gap >= 0.5)"))
    (tmp_path / "shield").mkdir(exist_ok=True)
    path = tmp_path / "shield" / "corridor.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def test_an_unknown_key_fails_naming_the_key_the_line_and_the_fix(tmp_path: Path) -> None:
    path = _write(tmp_path, "formula: ../formulas/gap.stl\nhorizon: 5\nwindow: 10\n")
    with pytest.raises(ConfigError) as info:
        ShieldWrapper.from_config(CorridorEnv(), path)
    message = str(info.value)
    assert "corridor.yaml:3" in message and "unknown key 'window'" in message
    assert "valid keys: formula, horizon" in message
    typo = _write(tmp_path, "formula: ../formulas/gap.stl\nhorizn: 5\n")
    with pytest.raises(ConfigError, match="did you mean 'horizon'"):
        load_config(typo, ShieldConfig)
    gate = _write(tmp_path, "formula: ../formulas/gap.stl\nprofiles: {default: {gap: near}}\n")
    with pytest.raises(ConfigError, match=r"profiles\.default\.gap: expected float"):
        load_config(gate, ShieldConfig)


def test_the_formula_is_resolved_relative_to_the_config_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _write(
        tmp_path,
        "formula: ../formulas/gap.stl\nhorizon: 3\nprofiles:\n  default: null\n"
        "  near: {gap: 1.0}\n",
    )
    monkeypatch.chdir(tmp_path / "formulas")  # nowhere near the config's own folder
    shield = ShieldWrapper.from_config(CorridorEnv(), path, profile="near")
    assert str(shield.formula) == "G(gap >= 0.5)" and shield.horizon == 3
    assert shield.imminence == {"gap": 1.0}
    missing = _write(tmp_path, "formula: gap.stl\n")
    with pytest.raises(ConfigError, match=r"formula.*relative to the config file"):
        ShieldWrapper.from_config(CorridorEnv(), missing)


def test_a_profile_typo_names_the_profiles(tmp_path: Path) -> None:
    path = _write(tmp_path, "formula: G(gap >= 1)\nprofiles: {default: null, strict: null}\n")
    with pytest.raises(KeyError, match=r"did you mean 'strict'.*profiles: default, strict"):
        ShieldWrapper.from_config(CorridorEnv(), path, profile="stirct")
    empty = _write(tmp_path, "formula: G(gap >= 1)\nprofiles: {default: {}}\n")
    with pytest.raises(ConfigError, match="empty gate; write null"):
        load_config(empty, ShieldConfig)


def test_keyword_overrides_replace_the_files_values(tmp_path: Path) -> None:
    path = _write(tmp_path, "formula: ../formulas/gap.stl\nalpha: 0.1\n")
    shield = ShieldWrapper.from_config(CorridorEnv(), path, alpha=0.3, formula="G(gap >= 2)")
    assert shield.alpha == 0.3 and str(shield.formula) == "G(gap >= 2.0)"


def test_the_gate_defaults_change_decisions_on_crowdnav() -> None:
    """The ``default`` profile sits below the paper formula's clearance floors, so it lets
    predicted violations far from anything through; no gate vetoes them."""
    env = gym.make("evoplan/CrowdNav-v0", config={"split": "val_unseen", "num_humans": 20})
    paper = {"formula": "paper_scand"}  # the shipped config's own formula is the mined one
    gated = ShieldWrapper.from_config(env, CONFIGS / "crowdnav.yaml", **paper)
    strict = ShieldWrapper.from_config(env, CONFIGS / "crowdnav.yaml", profile="strict", **paper)
    gated.reset(seed=0, options={"episode_id": "val_unseen-00042"})
    rng = np.random.default_rng(0)
    differ = 0
    for _ in range(40):
        action = 1 if rng.random() < 0.8 else int(rng.integers(4))
        a, b = gated.decide(action), strict.decide(action)
        differ += a.executed != b.executed
        assert a.vetoed <= b.vetoed  # the gate only ever lets a veto through
        gated.step(action)
    assert differ > 0


# --- conformal calibration ------------------------------------------------------------------


def _forward(obs: Any, info: Any) -> int:
    return FORWARD


def test_conformal_quantile_is_the_inverted_cdf_order_statistic() -> None:
    scores = np.random.default_rng(0).normal(size=37)
    for delta in (0.05, 0.1, 0.3):
        level = math.ceil((len(scores) + 1) * (1 - delta)) / len(scores)
        reference = np.quantile(scores, level, method="inverted_cdf")
        assert conformal_quantile(scores, delta) == reference
    assert conformal_quantile(scores[:5], 0.05) == math.inf  # too few for delta


def test_calibrate_saves_a_margin_the_shield_reads_back(tmp_path: Path) -> None:
    formula = "G(gap >= 0.5)"
    out = tmp_path / "calibration.json"
    episodes = [{"seed": s} for s in range(4)]
    calibration = calibrate_shield(
        CorridorEnv(), _forward, formula, episodes=episodes, delta=0.1, out=out, progress=False
    )
    assert calibration.samples > 20 and calibration.margin >= 0
    assert json.loads(out.read_text())["margin"] == calibration.margin
    shield = ShieldWrapper(CorridorEnv(), formula, margin=out)
    assert shield.margin == calibration.margin
    with pytest.raises(ValueError, match="calibrated for another formula"):
        ShieldWrapper(CorridorEnv(), "G(gap >= 0.7)", margin=out)
    with pytest.raises(ValueError, match="calibrate without a margin"):
        calibrate_shield(CorridorEnv(), _forward, formula, episodes=episodes, margin=0.1)


def test_the_audit_counts_certified_followed_plans() -> None:
    shield = ShieldWrapper(CorridorEnv(), "G(gap >= 0.5)", margin=0.05)
    audit = audit_margin(
        shield, _forward, [{"seed": s} for s in range(4)], delta=0.1, progress=False
    )
    assert 0 < audit.certified <= audit.steps and 0 <= audit.violated <= audit.certified
    assert audit.margin == 0.05 and audit.faults == 0


def test_a_shipped_config_loads_by_name_as_its_repo_file() -> None:
    env = gym.make("evoplan/CrowdNav-v0")
    by_name = ShieldWrapper.from_config(env, "crowdnav")
    by_path = ShieldWrapper.from_config(env, CONFIGS / "crowdnav.yaml")
    assert by_name.formula == by_path.formula and by_name.imminence == by_path.imminence
    with pytest.raises(FileNotFoundError, match="did you mean 'driving'"):
        ShieldWrapper.from_config(env, "drivin")
