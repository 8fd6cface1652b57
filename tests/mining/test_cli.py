"""``evoplan collect`` and ``evoplan mine``: help, a mining run from a YAML config, bad config."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evoplan_gym.cli import main
from evoplan_gym.formula_file import read_formula_file
from evoplan_gym.mining import synthetic as planted
from evoplan_gym.mining.demonstrations import Demonstrations
from evoplan_gym.mining.run import MiningRunConfig


def test_help_lists_collect_and_mine(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "collect" in out and "mine" in out


def test_mine_writes_the_formula_file_with_its_metadata_and_the_report(tmp_path) -> None:
    rng = np.random.default_rng(0)
    corpus = Demonstrations.from_episodes(
        planted.positives(rng, 160, (20, 40)), sample_period_s=0.25, units={"a": "m"}
    )
    corpus.save(tmp_path / "demos.npz")
    config = tmp_path / "mine.yaml"
    config.write_text(
        f"name: tiny\ncorpus: {tmp_path / 'demos.npz'}\nvalidation: {tmp_path / 'demos.npz'}\n"
        f"out: {tmp_path / 'tiny.stl'}\nreport: {tmp_path / 'mining_tiny.json'}\n"
        "miner: {seed: 0, population: 10, generations: 3, max_pairs: 8}\n"
    )
    assert main(["mine", "--config", str(config)]) == 0
    saved = read_formula_file(tmp_path / "tiny.stl")
    assert saved.sample_period_s == 0.25
    assert saved.extra["corpus_sha256"] == corpus.content_hash
    assert saved.extra["delta"] == "0.01" and saved.extra["calibration_n"] == "99"
    scales = dict(item.split("=") for item in saved.extra["scales"].split(", "))
    assert set(scales) == set(saved.formula.signals)
    report_scales = json.loads((tmp_path / "mining_tiny.json").read_text())["scales"]
    assert all(float(scales[k]) == report_scales[k] for k in scales)
    report = json.loads((tmp_path / "mining_tiny.json").read_text())
    assert report["formula"] == str(saved.formula)
    assert report["baseline"]["test"]["positives"] == 32
    assert (tmp_path / "mining_tiny.md").exists() and (tmp_path / "mining_tiny.png").exists()


def test_the_report_plot_shows_the_reports_satisfaction() -> None:
    """The plot's held-out robustness (scaled formula on scaled signals) is >= 0 exactly where
    the report counts a trace as satisfied: a scaled formula read on raw signals (the plot's
    old bug) put every held-out positive below 0 while the report had 98% satisfied."""
    from evoplan_gym.mining import MinerConfig, mine
    from evoplan_gym.mining.run import held_out_robustness

    rng = np.random.default_rng(0)
    corpus = Demonstrations.from_episodes(planted.positives(rng, 160, (20, 40)))
    result = mine(corpus, config=MinerConfig(seed=0, population=10, generations=3, max_pairs=8))
    assert set(result.scales.values()) != {1.0}  # the units differ, or this proves nothing
    pos, neg = held_out_robustness(result, result.formula)
    test = result.report["test"]
    assert len(pos) == test["positives"] and len(neg) == test["negatives"]
    assert np.mean(pos >= 0) == test["positives_satisfied"] > 0.9
    assert np.mean(neg >= 0) == test["negatives_satisfied"]


def test_a_config_typo_is_named(tmp_path, capsys) -> None:
    config = tmp_path / "bad.yaml"
    config.write_text("name: x\ncorpus: a.npz\nout: b.stl\nreport: c.json\nminer: {sed: 0}\n")
    assert main(["mine", "--config", str(config)]) == 2
    assert "miner.sed" in capsys.readouterr().err


def test_shipped_configs_load() -> None:
    from pathlib import Path

    from evoplan_gym.config import load_config

    root = Path(__file__).parents[2] / "configs" / "mine"
    for name in ("crowdnav", "crowdnav_delta05", "driving"):
        run = load_config(root / f"{name}.yaml", MiningRunConfig)
        assert run.miner.roles and run.out.name == f"{name}_mined.stl".replace(
            "_delta05_mined", "_mined_delta05"
        )
        assert set(run.miner.scales) <= set(run.miner.signals or ())


def test_collect_refuses_a_policy_of_another_env(tmp_path, capsys) -> None:
    args = ["collect", "--env", "crowdnav", "--policy", "driving-expert", "--out", "x.npz"]
    assert main(args) == 2
    assert "use --policy crowdnav-expert" in capsys.readouterr().err
