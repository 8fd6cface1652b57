"""Collection: an interrupted run resumes to the same corpus, bit for bit; a checkpoint can be
finished early; the crowd ids are spread over the split."""

from __future__ import annotations

from dataclasses import replace

import pytest

from evoplan_gym.mining.collect import (
    CollectConfig,
    collect,
    crowdnav_episode_ids,
    finish_partial,
    merge_shards,
)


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


def test_shards_merge_to_the_unsharded_corpus(tmp_path) -> None:
    config = CollectConfig(env="driving", episodes=3)
    whole = collect(config, tmp_path / "whole.npz", progress=False)
    parts = []
    for k in range(2):
        parts.append(tmp_path / f"part{k}.npz")
        collect(replace(config, shard=k, shards=2), parts[-1], progress=False)
    merged = merge_shards(replace(config, shards=2), parts, tmp_path / "merged.npz")
    assert merged.content_hash == whole.content_hash
    assert merged.metadata == whole.metadata
    with pytest.raises(ValueError, match="was not collected as shard 0/2"):
        merge_shards(replace(config, shards=2), parts[::-1], tmp_path / "bad.npz")


def test_unfinished_shards_merge_up_to_the_first_missing_episode(tmp_path) -> None:
    config = CollectConfig(env="driving", episodes=4, checkpoint_every=1)
    parts = []
    for k in range(2):
        parts.append(tmp_path / f"part{k}.npz")

        def interrupt(done: int) -> None:
            if done == 1:
                raise _Stop

        with pytest.raises(_Stop):
            collect(
                replace(config, shard=k, shards=2), parts[-1], progress=False, on_episode=interrupt
            )
        finish_partial(parts[-1])
    with pytest.raises(ValueError, match="is unfinished"):
        merge_shards(replace(config, shards=2), parts, tmp_path / "merged.npz")
    merged = merge_shards(
        replace(config, shards=2), parts, tmp_path / "merged.npz", unfinished=True
    )
    whole = collect(replace(config, episodes=4), tmp_path / "whole.npz", progress=False)
    assert merged.episode_ids == whole.episode_ids[:2]
    assert merged.metadata["episodes_run"] == "2"
