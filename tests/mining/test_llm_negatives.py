"""LLM-proposed negatives against a real OpenAI-compatible server on the loopback address: usable
edits are kept with what follows from them recomputed, junk is dropped and counted, a failing
server never ends the run, and the miner uses them only when a server is configured."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evoplan_gym.cli import main
from evoplan_gym.llm import LLMClient, LLMConfig
from evoplan_gym.mining import MinerConfig, mine
from evoplan_gym.mining import synthetic as planted
from evoplan_gym.mining.demonstrations import Demonstrations
from evoplan_gym.mining.llm_negatives import LLM_MODE, llm_negatives

DT = 0.25
SPEEDING = [1.5, 1.8, 1.8, 1.5]


def _corpus() -> Demonstrations:
    rng = np.random.default_rng(3)
    episodes = []
    for _ in range(4):
        speed = np.clip(0.8 + 0.2 * np.cumsum(rng.normal(0, 0.1, 30)), 0.0, 1.2)
        accel = np.diff(speed, prepend=speed[0]) / DT
        episodes.append(
            {
                "speed": speed,
                "accel": accel,
                "jerk": np.diff(accel, prepend=accel[0]) / DT,
                "ped_clearance": rng.uniform(0.5, 3.0, 30),
            }
        )
    units = {"speed": "m/s", "accel": "m/s^2", "jerk": "m/s^3", "ped_clearance": "m"}
    return Demonstrations.from_episodes(episodes, sample_period_s=DT, units=units)


def _edit(signal: str, start: int, end: int, values: list[float], label: str) -> str:
    return json.dumps(
        {"signal": signal, "start": start, "end": end, "values": values, "label": label}
    )


def test_usable_edits_are_kept_consistently_and_junk_is_counted(server) -> None:
    url, replay = server
    replay.replies = [
        (200, _edit("speed", 2, 6, SPEEDING, "speeding"), 0.0),
        (200, "I would rather not.", 0.0),
        (200, _edit("nope", 0, 2, [1.0, 1.0], "x"), 0.0),
        (200, _edit("speed", 5, 3, [1.0, 1.0], "x"), 0.0),
        (200, _edit("speed", 0, 4, [1.0], "x"), 0.0),
        (200, _edit("speed", 0, 2, [1e9, 1e9], "x"), 0.0),
        (200, "[1, 2]", 0.0),
        (500, "", 0.0),
        (200, f"Sure:\n```json\n{_edit('ped_clearance', 1, 3, [0.05, 0.04], 'too close')}```", 0.0),
    ]  # fmt: skip
    corpus = _corpus()
    roles = {"speed": "speed", "accel": "accel", "jerk": "jerk", "ped_clearance": "ped_clearance"}
    with LLMClient(LLMConfig(base_url=url, model="m", max_retries=0)) as llm:
        made = llm_negatives(corpus, llm, count=9, seed=0, roles=roles, clip=10)
    assert made.summary()["kept"] == 2 and made.requested == 9
    assert made.dropped == {
        "bad_span": 1,
        "bad_values": 1,
        "implausible": 1,
        "not_an_object": 1,
        "not_json": 1,
        "request_failed": 1,
        "unknown_signal": 1,
    }
    assert made.labels == {"speeding": 1, "too close": 1} and made.tokens > 0
    assert made.negatives is not None and made.negatives.modes == (LLM_MODE, LLM_MODE)
    assert "speed (m/s; the demonstrator's range" in replay.prompts[0]
    assert "role: ped_clearance" in replay.prompts[0]

    negatives = made.negatives.demonstrations
    source = corpus.episode(corpus.episode_ids.index(negatives.episode_ids[0].split("-", 1)[1]))
    fast = negatives.episode(0)
    changed = np.flatnonzero(fast["speed"] != source["speed"])
    assert np.array_equal(fast["speed"][changed], SPEEDING)  # the edit, at the clip's offset
    assert len(changed) == 4 and changed[-1] - changed[0] == 3
    # what follows from the speed is re-derived as the env derives it
    accel = np.diff(fast["speed"], prepend=fast["speed"][0]) / DT
    assert np.allclose(fast["accel"], np.abs(accel) if source["accel"].min() >= 0 else accel)
    assert np.array_equal(fast["ped_clearance"], source["ped_clearance"])


def _planted(count: int) -> Demonstrations:
    rng = np.random.default_rng(5)
    return Demonstrations.from_episodes(planted.positives(rng, count, (20, 30)))


SMALL = {"seed": 0, "population": 10, "generations": 3, "max_pairs": 8}


def test_the_miner_adds_them_to_the_search_negatives_only_with_a_server(server) -> None:
    url, replay = server
    name = _planted(1).names[0]
    replay.replies = [(200, _edit(name, 0, 3, [-0.5, -0.6, -0.5], "dips"), 0.0)] * 3
    positives = _planted(160)
    config = MinerConfig(**SMALL, llm_negatives=3, llm_clip=10)
    with LLMClient(LLMConfig(base_url=url, model="m", max_retries=0)) as llm:
        result = mine(positives, config=config, llm=llm)
    assert result.report["llm_negatives"]["kept"] == 3
    assert result.negatives["search"].modes.count(LLM_MODE) == 3
    assert LLM_MODE not in result.negatives["test"].modes  # the held-out figures stay procedural
    offline = mine(positives, config=config)
    assert offline.report["llm_negatives"] == {
        "requested": 3,
        "skipped": "no LLM server configured",
    }
    assert LLM_MODE not in offline.negatives["search"].modes


@pytest.mark.parametrize("option", ["llm_negatives", "llm_mutations"])
def test_asking_for_llm_help_on_the_command_line_without_a_server_names_the_fix(
    option: str, tmp_path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    monkeypatch.delenv("OPENAI_BASE_URL", raising=False)
    _planted(160).save(tmp_path / "demos.npz")
    config = tmp_path / "mine.yaml"
    config.write_text(
        f"name: tiny\ncorpus: {tmp_path / 'demos.npz'}\nout: {tmp_path / 'tiny.stl'}\n"
        f"report: {tmp_path / 'tiny.json'}\nminer: {json.dumps({**SMALL, option: 2})}\n"
    )
    flag = "--" + option.replace("_", "-")
    assert main(["mine", "--config", str(config), flag, "2"]) == 2
    assert f"{flag} needs an LLM server: set OPENAI_BASE_URL" in capsys.readouterr().err
    # the config alone asking for it: the offline default mines, and the report says so
    assert main(["mine", "--config", str(config)]) == 0
    assert "no LLM server is configured" in capsys.readouterr().out
    assert "skipped" in json.loads((tmp_path / "tiny.json").read_text())[option]
