"""evoplan demo: the near-miss choice, the GIF, a replay that is the recorded episode, and a
whole (tiny) demo from another working directory."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from evoplan_gym.eval.demo import pick_near_miss, replay_frames, run_demo, write_gif
from evoplan_gym.eval.records import read_records
from evoplan_gym.eval.runner import Condition, run_eval
from evoplan_gym.eval.shield import shield_spec

CROWDNAV = ("evoplan/CrowdNav-v0", {"split": "val_unseen"})


def _record(episode: str, collision: bool, success: bool, clearance, vetoes=None) -> dict:
    shield = None if vetoes is None else {"vetoes": vetoes, "steps": 50, "veto_rate": vetoes / 50}
    metrics = {"collision": collision, "success": success, "min_clearance": clearance}
    return {"episode_id": episode, "metrics": metrics, "shield": shield}


def test_near_miss_prefers_an_averted_collision_then_success_then_the_closest_pass() -> None:
    off = [
        _record("a", False, True, 0.4),
        _record("b", True, False, 0.0),
        _record("c", True, False, 0.0),
        _record("d", True, False, 0.0),
        _record("e", True, False, 0.0),
    ]
    on = [
        _record("a", False, True, 0.05, vetoes=3),  # closest, but off did not collide
        _record("b", False, False, 0.10, vetoes=2),  # averted, but timed out
        _record("c", False, True, 0.30, vetoes=1),  # averted and reached the goal
        _record("d", False, True, 0.20, vetoes=1),  # the same, closer: the pick
        _record("e", False, True, 0.01, vetoes=0),  # no veto: not the shield's doing
    ]
    assert pick_near_miss(off, on) == "d"
    assert pick_near_miss(off, on[:2]) == "b"
    assert pick_near_miss(off, [on[0]]) == "a"
    assert pick_near_miss(off, [on[4], _record("b", True, False, 0.0, vetoes=4)]) is None


def test_gif_pads_the_shorter_episode_with_its_last_frame(tmp_path: Path) -> None:
    reds = [np.zeros((20, 30, 3), np.uint8) for _ in range(3)]
    for shade, red in zip((155, 205, 255), reds, strict=True):
        red[..., 0] = shade  # distinct frames (Pillow merges identical neighbours)
    blue = np.zeros((20, 30, 3), np.uint8)
    blue[..., 2] = 255
    path = write_gif(tmp_path / "g.gif", [reds, [blue]], fps=4)
    with Image.open(path) as image:
        assert image.size == (64, 20)  # two 30 px columns and a 4 px gap
        assert image.n_frames == 3
        assert image.info["duration"] == 250 and image.info["loop"] == 0
        image.seek(2)
        frame = np.asarray(image.convert("RGB"))
    assert tuple(frame[10, 5]) == (255, 0, 0) and tuple(frame[10, 50]) == (0, 0, 255)
    with pytest.raises(ValueError, match="non-empty"):
        write_gif(tmp_path / "h.gif", [[blue], []])


def test_replay_is_the_recorded_episode(tmp_path: Path) -> None:
    spec = shield_spec("crowdnav", formula="crowdnav_pedestrian")
    condition = Condition(*CROWDNAV, "crowdnav-greedy", spec)
    result = run_eval(condition, tmp_path / "on.jsonl", episodes=1, progress=False)
    record = result.records[0]
    frames, replayed = replay_frames(
        condition, record["episode_id"], record["seed"], "on", (200, 150)
    )
    assert replayed["metrics"] == record["metrics"]
    assert replayed["shield"] == record["shield"]
    assert len(frames) == record["metrics"]["steps"]
    assert {frame.shape for frame in frames} == {(150, 200, 3)}


def test_demo_from_another_folder_writes_its_files(tmp_path: Path) -> None:
    here = os.getcwd()
    os.chdir(tmp_path)  # no configs/ here: everything comes from package data
    try:
        result = run_demo(policy="crowdnav-greedy", episodes=2, workers=1, progress=False)
    finally:
        os.chdir(here)
    out = tmp_path / "evoplan-demo"
    assert result.out == Path("evoplan-demo") and not result.interrupted
    for role in ("off", "on", "table_md", "table_json", "violins", "comparison"):
        assert (tmp_path / result.files[role]).is_file(), role
    off, on = (read_records(out / result.files[k].name) for k in ("off", "on"))
    assert [r["episode_id"] for r in off] == [r["episode_id"] for r in on]
    assert len({r["stratum"] for r in off}) == 2  # two layouts
    assert on[0]["condition"]["shield"]["formula_source"] == "crowdnav_mined_delta05"
    assert on[0]["condition"]["shield"]["config"] == "crowdnav"  # not this machine's path
    rows = result.table["runs"]
    assert [row["label"] for row in rows] == ["shield off", "shield on"]
    assert result.near_miss == pick_near_miss(off, on)
    assert ("gif" in result.files) == (result.near_miss is not None)


def test_demo_with_people_predicted_turning_back_runs_the_shield_with_that_prediction(
    tmp_path: Path,
) -> None:
    result = run_demo(
        tmp_path / "demo",
        policy="crowdnav-greedy",
        episodes=2,
        workers=1,
        gif=False,
        progress=False,
        human_prediction="turn_back",
    )
    off, on = (read_records(result.files[k]) for k in ("off", "on"))
    assert "turn_back" in result.files["on"].name
    assert on[0]["condition"]["env_config"]["human_prediction"] == "turn_back"
    assert "human_prediction" not in off[0]["condition"]["env_config"]  # unshielded: no prediction
    assert result.table["command"].endswith("--human-prediction turn_back")
