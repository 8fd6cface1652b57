"""Episode selection: stratified over every layout, deterministic, nested, shipped lists."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from evoplan_gym.envs.crowdnav.env import CrowdNavEnv
from evoplan_gym.eval.episodes import (
    SUBSETS,
    EpisodeRef,
    catalogue,
    load_subset,
    select,
    stratified,
    write_subsets,
)


@pytest.fixture(scope="module")
def val_unseen():
    cat = catalogue(CrowdNavEnv({"split": "val_unseen"}))
    assert cat is not None
    return cat


def test_stratified_covers_every_layout_evenly(val_unseen) -> None:
    layouts = {ref.stratum for ref in val_unseen.episodes}
    assert len(layouts) == 60 and len(val_unseen.episodes) == 1839
    for n in (60, 125, 300):
        picked = stratified(val_unseen.episodes, n)
        per_layout = Counter(ref.stratum for ref in picked)
        assert len(picked) == len({ref.episode_id for ref in picked}) == n
        assert set(per_layout) == layouts
        assert max(per_layout.values()) - min(per_layout.values()) <= 1
        assert [ref.index for ref in picked] == sorted(ref.index for ref in picked)
        assert picked == stratified(val_unseen.episodes, n)  # deterministic
    # The first 100 episodes, by contrast, miss most layouts.
    assert len({ref.stratum for ref in val_unseen.episodes[:100]}) < 60


def test_stratified_draws_are_nested_and_fill_small_strata() -> None:
    refs = [EpisodeRef(f"a{i}", "a", i) for i in range(2)]
    refs += [EpisodeRef(f"b{i}", "b", 2 + i) for i in range(10)]
    picked = stratified(refs, 8)
    assert Counter(ref.stratum for ref in picked) == {"a": 2, "b": 6}  # a's shortfall to b
    assert set(stratified(refs, 4)) <= set(stratified(refs, 6)) <= set(picked)
    with pytest.raises(ValueError, match=r"--episodes must be in 1\.\.12"):
        stratified(refs, 13)


def test_shipped_subsets_are_current_and_nested(val_unseen, tmp_path: Path) -> None:
    written = write_subsets(tmp_path)
    shipped = {}
    for path in written:
        ours = (Path(__file__).parents[2] / "evoplan_gym/eval/subsets" / path.name).read_text()
        assert ours == path.read_text(), (
            f"{path.name} is stale: python -m evoplan_gym.eval.episodes"
        )
        shipped[path.stem] = {ref.episode_id for ref in load_subset(path.stem, val_unseen)}
    for name, (_, n) in SUBSETS.items():
        assert len(shipped[name]) == n
    assert shipped["val_unseen_60"] <= shipped["val_unseen_120"] <= shipped["val_unseen_300"]


def test_select_errors_and_seed_episodes(val_unseen) -> None:
    train = catalogue(CrowdNavEnv({"split": "train"}))
    with pytest.raises(ValueError, match="pass --split val_unseen"):
        select(train, subset="val_unseen_60")
    with pytest.raises(ValueError, match="unknown subset 'val_unseen_7'"):
        select(val_unseen, subset="val_unseen_7")
    with pytest.raises(ValueError, match="not both"):
        select(val_unseen, episodes=5, subset="val_unseen_60")
    assert len(select(val_unseen)) == 1839
    with pytest.raises(ValueError, match="no episode list"):
        select(None)
    assert [ref.episode_id for ref in select(None, episodes=2)] == ["seed-0", "seed-1"]
