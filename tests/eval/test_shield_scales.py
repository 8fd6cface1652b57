"""``--formula F.stl`` applies F's ``# scales:`` header as the shield file's own formula would, and
the records say so; a shipped formula named by name reads its header too."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import pytest

import evoplan_gym  # noqa: F401 (registers the envs)
from evoplan_gym.eval.runner import Condition, _condition_record
from evoplan_gym.eval.shield import shield_spec, wrap_shield
from evoplan_gym.formula_file import read_formula_file
from evoplan_gym.wrappers import ShieldWrapper

ROOT = Path(__file__).parents[2]
MINED = ROOT / "configs/formulas/crowdnav_mined_delta05.stl"


def _header() -> dict[str, float]:
    pairs = (p.split("=") for p in read_formula_file(MINED).extra["scales"].split(", "))
    return {name: float(value) for name, value in pairs}


@pytest.fixture(scope="module")
def env() -> gym.Env:
    return gym.make("evoplan/CrowdNav-v0", config={"split": "val_unseen"})


def test_a_formula_override_file_brings_its_scales(env: gym.Env) -> None:
    spec = shield_spec("crowdnav", formula=str(MINED))
    assert spec.formula_scales == _header()
    shield = wrap_shield(env, spec)
    own = wrap_shield(env, shield_spec("crowdnav"))  # the shield file names the same formula
    assert isinstance(shield, ShieldWrapper) and shield.scales == own.scales == _header()
    # formula text has no header: nothing to apply, and the record says so
    text = shield_spec("crowdnav", formula=str(read_formula_file(MINED).formula))
    assert text.formula_scales == {} and wrap_shield(env, text).scales == {}


def test_records_name_override_scales_and_keep_the_old_form_otherwise() -> None:
    meta = {"env_config_sha256": "0" * 64}
    override = Condition(
        "evoplan/CrowdNav-v0", {}, "random", shield_spec("crowdnav", formula=str(MINED))
    )
    own = Condition("evoplan/CrowdNav-v0", {}, "random", shield_spec("crowdnav"))
    assert _condition_record(override, "0" * 64, meta)["shield"]["formula_scales"] == _header()
    assert "formula_scales" not in _condition_record(own, "0" * 64, meta)["shield"]


def test_a_shipped_formula_by_name_reads_its_header(env: gym.Env) -> None:
    assert ShieldWrapper(env, "crowdnav_mined_delta05").scales == _header()
