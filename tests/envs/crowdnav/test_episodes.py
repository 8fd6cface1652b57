"""Shipped CrowdNav splits: stable checksums, disjoint pools, episode constraints, resizing."""

import gzip
import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from evoplan_gym.envs.crowdnav import episode_generation as gen
from evoplan_gym.envs.crowdnav import episodes as ep
from evoplan_gym.envs.crowdnav.episode_generation import generate_episode, resize_humans
from evoplan_gym.envs.crowdnav.episodes import (
    MAX_HUMANS,
    SPLITS,
    DataFileError,
    Episode,
    EpisodeSet,
    load_split,
    world,
)
from evoplan_gym.envs.crowdnav.layout import WALL_RADIUS
from evoplan_gym.envs.crowdnav.navgrid import segment_distances

SPEEDS = {
    "standing": (0.0, 0.0),
    "slow": (0.2, 0.5),
    "walking": (0.8, 1.4),
    "crossing": (0.8, 1.4),
    "group": (0.8, 1.4),
}


@pytest.fixture(scope="module", params=["train", "val_unseen"])
def split(request: pytest.FixtureRequest) -> EpisodeSet:
    return load_split(request.param)


def test_sizes() -> None:
    assert len(load_split("val_unseen")) == 1839
    assert len(load_split("train")) == SPLITS["train"].episodes


def test_checksum_and_bytes_are_stable(split: EpisodeSet) -> None:
    raw = split.path.read_bytes()
    document = json.loads(gzip.decompress(raw))
    assert document["sha256"] == ep._canonical_sha256(document["layouts"], document["episodes"])
    # Re-encoding the loaded episodes reproduces the file byte for byte (gzip without mtime).
    assert gen._encode(split.split, list(split)) == raw


def test_regenerated_episodes_equal_shipped(split: EpisodeSet) -> None:
    plan = {episode_id: rest for episode_id, *rest in gen._episode_plan(split.split)}
    assert tuple(plan) == split.ids
    for episode_id in (split.ids[0], split.ids[777], split.ids[-1]):
        layout_id, layout_seed, seed = plan[episode_id]
        layout, grid = world(layout_id, layout_seed)
        assert generate_episode(episode_id, split.split, layout, grid, seed) == split[episode_id]


def test_splits_are_disjoint() -> None:
    train, val = load_split("train"), load_split("val_unseen")
    assert not set(train.layout_ids) & set(val.layout_ids)
    assert not set(train._layout_seeds.values()) & set(val._layout_seeds.values())
    hashes = [set(s._geometry.values()) for s in (train, val)]
    assert len(hashes[0]) == len(train.layout_ids) and not hashes[0] & hashes[1]
    assert not set(train.ids) & set(val.ids)
    assert not {e.seed for e in train} & {e.seed for e in val}


def test_every_episode_meets_its_constraints(split: EpisodeSet) -> None:
    by_layout: dict[str, list[Episode]] = {}
    for episode in split:
        by_layout.setdefault(episode.layout_id, []).append(episode)
    assert set(by_layout) == set(split.layout_ids)
    for layout_id, episodes in by_layout.items():
        layout, grid = split.layout(layout_id), split.navgrid(layout_id)
        starts = np.array([e.start[:2] for e in episodes])
        goals = np.array([e.goal for e in episodes])
        ends = np.concatenate([starts, goals])
        assert grid.is_free(ends).all()
        assert (segment_distances(ends, layout.segments) - WALL_RADIUS >= 0.6 - 1e-9).all()
        geodesic = np.array([e.geodesic_distance for e in episodes])
        assert ((geodesic >= 5.0) & (geodesic <= 20.0)).all()
        # The free space is one component, so every start reaches its goal.
        field = grid.distance_field(goals[0])
        assert np.isfinite(field.distances[grid.free]).all(), layout_id
        assert abs(field.distance_at(starts[0]) - geodesic[0]) < 0.011

        humans = [(k, h) for k, e in enumerate(episodes) for h in e.humans]
        owner = np.array([k for k, _ in humans])
        at = np.array([h.start for _, h in humans])
        assert grid.is_free(at).all()
        assert (np.linalg.norm(at - starts[owner], axis=1) > 1.5).all()
        assert (np.linalg.norm(at - goals[owner], axis=1) >= 1.0).all()
        legs_from = np.array([p for _, h in humans for p in ((h.start, *h.waypoints)[:-1])])
        legs_to = np.array([p for _, h in humans for p in h.waypoints])
        assert gen._visible(grid, legs_from, legs_to).all()
        for _, h in humans:
            lo, hi = SPEEDS[h.kind]
            assert lo <= h.speed <= hi and 0.2 <= h.radius <= 0.3 and h.start_delay_s >= 0
            assert (h.kind == "standing") == (not h.waypoints)
            assert (h.kind == "group") == (h.group >= 0)
    counts = [len(e.humans) for e in split]
    assert min(counts) >= 5 and max(counts) <= 25


def test_groups_move_together_and_kinds_mix() -> None:
    val = load_split("val_unseen")
    kinds: Counter[str] = Counter()
    for episode in val:
        kinds.update(h.kind for h in episode.humans)
        groups: dict[int, list] = {}
        for h in episode.humans:
            if h.group >= 0:
                groups.setdefault(h.group, []).append(h)
        for members in groups.values():
            assert 2 <= len(members) <= 3
            starts = np.array([m.start for m in members])
            assert (np.linalg.norm(starts - starts.mean(axis=0), axis=1) <= 1.0).all()
            assert len({m.speed for m in members}) == 1
            assert len({len(m.waypoints) for m in members}) == 1
    assert all(kinds[k] > 500 for k in SPEEDS), kinds


def test_crossing_humans_cross_the_robot_path() -> None:
    val = load_split("val_unseen")
    checked = 0
    for episode in list(val)[:60]:
        crossing = [h for h in episode.humans if h.kind == "crossing"]
        if not crossing:
            continue
        grid = val.navgrid(episode.layout_id)
        path = grid.distance_field(episode.goal).path(episode.start[:2])
        for h in crossing:
            a, b = np.array(h.start), np.array(h.waypoints[0])
            # The crossing leg passes within a cell of the path, with the ends on either side.
            t = np.linspace(0.0, 1.0, 200)[:, None]
            gap = np.linalg.norm((a + t * (b - a))[:, None] - path[None], axis=-1).min()
            assert gap < 0.15
            checked += 1
    assert checked >= 30


def test_resize_is_deterministic_nested_and_prefix_stable() -> None:
    val = load_split("val_unseen")
    for episode in (val[val.ids[3]], val[val.ids[1000]]):
        m = len(episode.humans)
        for n in (0, 1, m // 2, m, m + 3, MAX_HUMANS):
            once = resize_humans(episode, n)
            assert once == resize_humans(episode, n) and len(once) == n
            sizes = Counter(h.group for h in once if h.group >= 0)
            assert all(size >= 2 for size in sizes.values())
        assert resize_humans(episode, m) == episode.humans
        smaller = {h.start for h in resize_humans(episode, m - 4)}
        assert smaller <= {h.start for h in resize_humans(episode, m - 1)}
        more = [h.start for h in resize_humans(episode, m + 6)]
        assert more == [h.start for h in resize_humans(episode, m + 15)][: m + 6]
        assert more[:m] == [h.start for h in episode.humans]
        with pytest.raises(ValueError, match=r"0\.\.50"):
            resize_humans(episode, MAX_HUMANS + 1)


def test_sample_uses_the_given_generator() -> None:
    val = load_split("val_unseen")
    first = [val.sample(np.random.default_rng(7)).episode_id for _ in range(3)]
    assert len(set(first)) == 1
    draws = {val.sample(np.random.default_rng(s)).episode_id for s in range(50)}
    assert len(draws) > 40


def test_unknown_names_and_splits() -> None:
    val = load_split("val_unseen")
    with pytest.raises(KeyError, match=r"'val_unseen'.*did you mean 'val_unseen-01234'"):
        val["val_unseen-1234"]
    with pytest.raises(KeyError, match="no layout 'train-0001' in split 'val_unseen'"):
        val.layout("train-0001")
    with pytest.raises(ValueError, match="unknown split"):
        load_split("test")  # type: ignore[arg-type]


def _write(path: Path, document: dict) -> Path:
    path.write_bytes(gzip.compress(json.dumps(document).encode()))
    return path


def test_edited_or_broken_files_fail_clearly(tmp_path: Path) -> None:
    document = json.loads(gzip.decompress(ep.data_path("val_unseen").read_bytes()))
    document["episodes"][5]["goal"][0] += 0.01
    edited = _write(tmp_path / "edited.json.gz", document)
    with pytest.raises(DataFileError, match=r"edited\.json\.gz: checksum mismatch.*--regenerate"):
        EpisodeSet.from_file(edited, "val_unseen")
    with pytest.raises(DataFileError, match="version 1 of split 'train'"):
        EpisodeSet.from_file(edited, "train")
    garbage = tmp_path / "garbage.json.gz"
    garbage.write_bytes(b"not gzip")
    with pytest.raises(DataFileError, match="not a readable episode file"):
        EpisodeSet.from_file(garbage, "val_unseen")
    with pytest.raises(DataFileError, match="missing"):
        EpisodeSet.from_file(tmp_path / "absent.json.gz", "val_unseen")


def test_layout_generator_drift_is_detected(tmp_path: Path) -> None:
    document = json.loads(gzip.decompress(ep.data_path("val_unseen").read_bytes()))
    document["layouts"]["val-0002"]["geometry_sha256"] = "0" * 64
    document["sha256"] = ep._canonical_sha256(document["layouts"], document["episodes"])
    episodes = EpisodeSet.from_file(_write(tmp_path / "drift.json.gz", document), "val_unseen")
    episodes.layout("val-0001")
    with pytest.raises(DataFileError, match=r"val-0002.*layout generator changed"):
        episodes.navgrid("val-0002")


def test_command_line_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        gen.main(["--help"])
    assert exit_info.value.code == 0
    assert "--regenerate" in capsys.readouterr().out
