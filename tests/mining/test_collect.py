"""Collection: an interrupted run resumes to the same corpus, bit for bit; a checkpoint can be
finished early; the crowd ids are spread over the split."""

from __future__ import annotations

import pytest

from evoplan_gym.mining.collect import CollectConfig, collect, crowdnav_episode_ids, finish_partial


class _Stop(Exception):
    pass


def test_an_interrupted_collection_resumes_to_the_same_corpus(tmp_path) -> None:
    config = CollectConfig(env="driving", episodes=2, checkpoint_every=1)
    whole = collect(config, tmp_path / "whole.npz", progress=False)

    def interrupt(done: int) -> None:
        if done == 1:
            raise _Stop

    with pytest.raises(_Stop):
        collect(config, tmp_path / "resumed.npz", progress=False, on_episode=interrupt)
    assert (tmp_path / "resumed.npz.partial.npz").exists()
    resumed = collect(config, tmp_path / "resumed.npz", progress=False)
    assert resumed.content_hash == whole.content_hash
    assert not (tmp_path / "resumed.npz.partial.npz").exists()
    assert resumed.metadata["episodes_run"] == "2"
    assert resumed.sample_period_s == 1.0 and resumed.units["speed"] == "m/s"


def test_a_checkpoint_can_be_finished_early(tmp_path) -> None:
    config = CollectConfig(env="driving", episodes=3, checkpoint_every=1)

    def interrupt(done: int) -> None:
        if done == 1:
            raise _Stop

    with pytest.raises(_Stop):
        collect(config, tmp_path / "demos.npz", progress=False, on_episode=interrupt)
    demos = finish_partial(tmp_path / "demos.npz")
    assert len(demos) == 1 and demos.metadata["episodes_run"] == "1"
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        finish_partial(tmp_path / "demos.npz")


def test_crowd_episodes_are_spread_over_every_layout_and_any_prefix_is_too() -> None:
    ids = crowdnav_episode_ids("train", 300)
    layouts = {eid: int(eid.split("-")[1]) // 20 for eid in ids}  # 20 episodes per layout
    assert len(set(layouts.values())) == 150
    prefix = {layouts[eid] for eid in ids[:30]}
    assert max(prefix) - min(prefix) > 130  # the first tenth spans the split
    with pytest.raises(ValueError, match="only 3000 episodes"):
        crowdnav_episode_ids("train", 3001)
