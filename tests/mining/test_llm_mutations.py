"""LLM-proposed clauses against a real OpenAI-compatible server on the loopback address: a
proposed shape is fitted to the demonstrations and recovers a planted relation the search alone
misses, junk and failing requests are counted and leave the search as it was, and without a
server the miner does not ask."""

from __future__ import annotations

import json
import re

import numpy as np

from evoplan_gym.llm import LLMClient, LLMConfig
from evoplan_gym.mining import MinerConfig, mine
from evoplan_gym.mining import synthetic as planted
from evoplan_gym.mining.demonstrations import Demonstrations

SMALL = {"seed": 0, "population": 10, "generations": 3, "max_pairs": 8}


def _planted(count: int) -> Demonstrations:
    return Demonstrations.from_episodes(
        planted.positives(np.random.default_rng(5), count, (20, 30))
    )


def _clause(text: str) -> tuple[int, str, float]:
    return 200, json.dumps({"clause": text, "why": "a relation"}), 0.0


def _satisfied(formula, episodes) -> float:  # type: ignore[no-untyped-def]
    return float(np.mean(Demonstrations.from_episodes(episodes).robustness(formula) >= 0))


def test_a_proposed_shape_is_fitted_and_recovers_the_planted_implication(server) -> None:
    url, replay = server
    # the planted G(c >= 0.7 -> d <= 0.3), with thresholds far off: the search refits them
    replay.replies = [_clause("G(c >= 0.2 -> d <= 0.8)")] * 3
    positives = _planted(160)
    with LLMClient(LLMConfig(base_url=url, model="m", max_retries=0)) as llm:
        asked = mine(positives, config=MinerConfig(**SMALL, llm_mutations=1), llm=llm)
    alone = mine(positives, config=MinerConfig(**SMALL))
    fresh = planted.clause_violations(np.random.default_rng(9), 60, (20, 30))
    assert _satisfied(alone.formula, fresh["implication"]) > 0.5  # the search alone misses it
    assert _satisfied(asked.formula, fresh["implication"]) <= 0.05
    assert _satisfied(asked.formula, fresh["disjunction"]) <= 0.05
    assert asked.report["test"]["positives_satisfied"] == 1.0
    report = asked.report["llm_mutations"]
    assert report["requested"] == 3 and report["proposed"] == 3 and report["dropped"] == {}
    assert report["admitted"] == 3 and report["improved"] >= 1 and report["in_formula"] == 1
    # each prompt shows the signals, the best rule so far and what it lets through: by the last
    # one the proposed shape is in it, fitted to the planted thresholds (0.7, 0.3) within 1%
    assert "- a (?; the demonstrator's range" in replay.prompts[0]
    assert "- hold: " in replay.prompts[0] and "->" not in replay.prompts[0].split("Syntax")[0]
    assert re.search(r"- G\(c >= 0\.70\d* -> d <= 0\.(29|30)\d*\)", replay.prompts[-1])


def test_junk_and_failed_requests_are_counted_and_leave_the_search_as_it_was(server) -> None:
    url, replay = server
    replay.replies = [
        (200, "no idea", 0.0),
        _clause("G(zz >= 1)"),
        _clause("G((a >="),
        _clause("G(a >= 0.5) & G(b <= 0.5)"),
        (500, "", 0.0),
        (200, json.dumps({"rule": "G(a >= 0.5)"}), 0.0),
    ]
    positives = _planted(160)
    config = MinerConfig(**SMALL, llm_mutations=2)
    with LLMClient(LLMConfig(base_url=url, model="m", max_retries=0)) as llm:
        asked = mine(positives, config=config, llm=llm)
    report = asked.report["llm_mutations"]
    assert report["requested"] == 6 and report["proposed"] == 0 and report["admitted"] == 0
    assert report["dropped"] == {
        "no_clause": 1,
        "not_json": 1,
        "not_one_clause": 1,
        "request_failed": 1,
        "syntax": 1,
        "unknown_signal": 1,
    }
    # nothing usable came back, so the search drew and kept what it does on its own
    assert asked.formula == mine(positives, config=MinerConfig(**SMALL)).formula


def test_without_a_server_the_miner_does_not_ask_and_says_so() -> None:
    # (the command line without a server: tests/mining/test_llm_negatives.py, both options)
    positives = _planted(160)
    offline = mine(positives, config=MinerConfig(**SMALL, llm_mutations=2))
    assert offline.report["llm_mutations"] == {
        "per_generation": 2,
        "skipped": "no LLM server configured",
    }
    assert offline.formula == mine(positives, config=MinerConfig(**SMALL)).formula
