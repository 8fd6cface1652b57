"""Which episodes an evaluation runs: the split's catalogue, stratified draws, shipped subsets.

Conditions pair up only when they run the same episodes, so episodes are chosen by ID, never as
"the first N" (the first 100 CrowdNav val_unseen episodes cover a handful of its 60 layouts).
:func:`catalogue` lists an env's episodes with a stratum each (CrowdNav: the layout; Driving:
the route's scenario event); :func:`stratified` draws N of them deterministically with every
stratum represented as evenly as N allows; :func:`load_subset` reads a shipped list such as
``val_unseen_300`` (5 episodes from each of the 60 layouts). Rebuild the shipped lists
(identical while this module is unchanged) with ``python -m evoplan_gym.eval.episodes``.

Envs without an episode list (any other Gymnasium ID) get episodes ``seed-0``, ``seed-1``, ...:
the seed is the episode.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from evoplan_gym.atomic_io import atomic_write

__all__ = [
    "SUBSETS",
    "Catalogue",
    "EpisodeRef",
    "catalogue",
    "load_subset",
    "select",
    "stratified",
]

#: Shipped subsets: name -> (split, episodes). Each is :func:`stratified` with seed 0.
SUBSETS: dict[str, tuple[str, int]] = {
    "val_unseen_60": ("val_unseen", 60),
    "val_unseen_120": ("val_unseen", 120),
    "val_unseen_300": ("val_unseen", 300),
}
_SUBSET_DIR = "subsets"


@dataclass(frozen=True)
class EpisodeRef:
    """One episode of a catalogue.

    :param episode_id: the ID records carry and conditions pair on.
    :param stratum: the group a stratified draw spreads over (layout, scenario kind).
    :param index: position in the split; the episode's seed is the run's base seed plus it.
    :param options: ``reset(options=...)`` that starts this episode (``None``: the seed does).
    """

    episode_id: str
    stratum: str
    index: int
    options: dict[str, Any] | None = field(default=None, compare=False, hash=False)


class Catalogue:
    """The episodes of an env's split, looked up by ID."""

    def __init__(self, split: str, episodes: Sequence[EpisodeRef]) -> None:
        self.split = split
        self.episodes = tuple(episodes)
        self._by_id = {ref.episode_id: ref for ref in self.episodes}

    def __getitem__(self, episode_id: str) -> EpisodeRef:
        try:
            return self._by_id[episode_id]
        except KeyError:
            raise KeyError(
                f"episode {episode_id!r} is not in split {self.split!r} "
                f"({len(self.episodes)} episodes)"
            ) from None


def catalogue(env: Any) -> Catalogue | None:
    """The episodes of ``env``'s split (CrowdNav, Driving), or ``None`` for another env."""
    from evoplan_gym.envs.crowdnav.env import CrowdNavEnv
    from evoplan_gym.envs.driving.env import DrivingEnv

    base = env.unwrapped
    if isinstance(base, CrowdNavEnv):
        episodes = base.episodes
        refs = tuple(
            EpisodeRef(eid, episodes[eid].layout_id, i, {"episode_id": eid})
            for i, eid in enumerate(episodes.ids)
        )
        return Catalogue(episodes.split, refs)
    if isinstance(base, DrivingEnv):
        cfg = base.config
        refs = tuple(
            EpisodeRef(
                f"{cfg.layout}-{cfg.split}-{route.route_id:02d}",
                route.event.kind,
                route.route_id,
                {"route_id": route.route_id},
            )
            for route in base.routes
        )
        return Catalogue(f"{cfg.layout}-{cfg.split}", refs)
    return None


def stratified(refs: Sequence[EpisodeRef], n: int, seed: int = 0) -> list[EpisodeRef]:
    """``n`` episodes drawn evenly over the strata: each stratum gets ``n // strata`` or one
    more (the extra ones going to seeded-random strata, and a small stratum's shortfall to the
    others), its members drawn at random; returned in split order. Deterministic in ``seed``.

    :raises ValueError: ``n`` is not in ``1..len(refs)``.
    """
    if not 1 <= n <= len(refs):
        raise ValueError(f"--episodes must be in 1..{len(refs)} (the split's size), got {n}")
    groups: dict[str, list[EpisodeRef]] = {}
    for ref in refs:
        groups.setdefault(ref.stratum, []).append(ref)
    names = sorted(groups)
    rng = np.random.default_rng(seed)
    order = [names[i] for i in rng.permutation(len(names))]
    quota = dict.fromkeys(names, 0)
    left = n
    while left:  # deal one per stratum in `order`, skipping full ones, until n are dealt
        for name in order:
            if left and quota[name] < len(groups[name]):
                quota[name] += 1
                left -= 1
    picked: list[EpisodeRef] = []
    for name in names:
        members = groups[name]
        picked += [members[i] for i in rng.permutation(len(members))[: quota[name]]]
    return sorted(picked, key=lambda ref: ref.index)


def _subset_path(name: str) -> Path:
    return Path(str(resources.files("evoplan_gym.eval").joinpath(_SUBSET_DIR, f"{name}.txt")))


def load_subset(name: str, catalogue: Catalogue) -> list[EpisodeRef]:
    """The shipped subset ``name`` of ``catalogue``'s split, in split order.

    :raises ValueError: unknown subset, or one of another split.
    """
    if name not in SUBSETS:
        raise ValueError(f"--subset: unknown subset {name!r}; shipped: {', '.join(SUBSETS)}")
    split, _ = SUBSETS[name]
    if split != catalogue.split:
        raise ValueError(
            f"--subset {name} lists {split} episodes, but the env runs split {catalogue.split!r}; "
            f"pass --split {split} or another subset"
        )
    lines = _subset_path(name).read_text(encoding="utf-8").splitlines()
    ids = [line.strip() for line in lines if line.strip() and not line.startswith("#")]
    return sorted((catalogue[eid] for eid in ids), key=lambda ref: ref.index)


def select(
    catalogue: Catalogue | None, *, episodes: int | None = None, subset: str | None = None
) -> list[EpisodeRef]:
    """The episodes a run evaluates: a subset, a stratified draw of ``episodes``, or them all.

    Without a catalogue ``episodes`` is required and gives ``seed-0`` ... ``seed-{N-1}``.
    """
    if episodes is not None and subset is not None:
        raise ValueError("pass --episodes N or --subset NAME, not both")
    if catalogue is None:
        if subset is not None or episodes is None or episodes < 1:
            raise ValueError(
                "this env has no episode list: pass --episodes N (episodes are seeds 0..N-1)"
            )
        return [EpisodeRef(f"seed-{k}", "seed", k) for k in range(episodes)]
    if subset is not None:
        return load_subset(subset, catalogue)
    if episodes is not None:
        return stratified(catalogue.episodes, episodes)
    return list(catalogue.episodes)


def write_subsets(folder: Path) -> list[Path]:
    """Write every shipped subset list into ``folder``; returns the paths."""
    from evoplan_gym.envs.crowdnav.env import CrowdNavEnv

    written = []
    for name, (split, n) in SUBSETS.items():
        cat = catalogue(CrowdNavEnv({"split": split}))
        assert cat is not None
        refs = stratified(cat.episodes, n)
        strata = len({ref.stratum for ref in refs})
        header = (
            f"# {name}: {n} {split} episodes, stratified over {strata} layouts (seed 0)\n"
            "# made by: python -m evoplan_gym.eval.episodes\n"
        )
        path = folder / f"{name}.txt"
        atomic_write(path, header + "".join(f"{ref.episode_id}\n" for ref in refs))
        written.append(path)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Rebuild the shipped episode subset lists.")
    parser.add_argument("--out", type=Path, default=_subset_path("x").parent, help="folder")
    args = parser.parse_args(argv)
    for path in write_subsets(args.out):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
