"""CrowdNav episodes: start, goal and human scripts on seeded layouts, shipped as fixed splits.

An :class:`Episode` names its layout (regenerated from the layout's seed, see
:mod:`evoplan_gym.envs.crowdnav.layout`), the robot's start pose and goal, and the scripts of its
humans (:class:`HumanScript`). The ``train`` and ``val_unseen`` splits are lists of episodes on
disjoint layout pools, shipped as ``data/crowdnav_<split>.json.gz`` with a SHA-256 checksum, so
every user evaluates on the same 1,839 val_unseen episodes; :func:`load_split` verifies the file
and the layouts it was made on. Rebuild the files (byte-identical while the code is unchanged)
with ``python -m evoplan_gym.envs.crowdnav.episodes --regenerate``; how they are made is
:mod:`evoplan_gym.envs.crowdnav.episode_generation`.

Example::

    episodes = load_split("val_unseen")
    episode = episodes.sample(np.random.default_rng(0))
    layout, grid = episodes.layout(episode.layout_id), episodes.navgrid(episode.layout_id)
    humans = resize_humans(episode, 20)  # the config's num_humans, when set
"""

from __future__ import annotations

import difflib
import functools
import gzip
import hashlib
import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np

from evoplan_gym.envs.crowdnav.layout import Layout, generate_layout
from evoplan_gym.envs.crowdnav.navgrid import NavGrid

__all__ = [
    "FORMAT",
    "MAX_HUMANS",
    "NAV_CLEARANCE",
    "NAV_RESOLUTION",
    "ROBOT_RADIUS",
    "SPLITS",
    "VERSION",
    "DataFileError",
    "Episode",
    "EpisodeSet",
    "HumanKind",
    "HumanScript",
    "Split",
    "SplitSpec",
    "data_path",
    "load_split",
    "world",
]

FORMAT = "evoplan-crowdnav-episodes"
VERSION = 1
ROBOT_RADIUS = 0.25
"""The robot disc the episodes are made for, m."""
NAV_CLEARANCE = 0.30
"""Navigation grid clearance: the robot radius plus a 5 cm margin, m."""
NAV_RESOLUTION = 0.1
MAX_HUMANS = 50

HumanKind = Literal["standing", "slow", "walking", "crossing", "group"]
Split = Literal["train", "val_unseen"]


@dataclass(frozen=True)
class SplitSpec:
    """How a split is generated: its layout pool and episode count."""

    layout_prefix: str
    layout_seed_offset: int
    layouts: int
    episodes: int

    def layout_seeds(self) -> list[tuple[str, int]]:
        """``(layout_id, seed)`` of the pool, in order."""
        return [
            (f"{self.layout_prefix}-{k:04d}", self.layout_seed_offset + k)
            for k in range(self.layouts)
        ]


SPLITS: dict[Split, SplitSpec] = {
    "train": SplitSpec("train", 0, 150, 3000),
    "val_unseen": SplitSpec("val", 10**6, 60, 1839),
}
"""Disjoint layout seed pools: train seeds 0-149, val_unseen seeds 1,000,000-1,000,059."""


@dataclass(frozen=True)
class HumanScript:
    """What one human does in an episode (the pedestrian model turns it into motion).

    :param kind: ``standing`` (still), ``slow`` (0.2-0.5 m/s between close waypoints),
        ``walking`` (0.8-1.4 m/s), ``crossing`` (crosses the robot's start-goal path from the
        side, timed to meet the robot) or ``group`` (2-3 walkers sharing ``group``).
    :param start: initial position, m.
    :param waypoints: visited in order, then back again (ping-pong); empty when standing. Each
        leg (start to first waypoint, waypoint to waypoint) is a straight line through free
        space, so goal attraction alone follows it.
    :param speed: preferred speed, m/s.
    :param attentive: inattentive humans ignore the robot.
    :param group: group id shared by a group's members; -1 outside groups.
    :param radius: body radius, m.
    :param start_delay_s: time standing at ``start`` before walking, s.
    """

    kind: HumanKind
    start: tuple[float, float]
    waypoints: tuple[tuple[float, float], ...]
    speed: float
    attentive: bool
    group: int
    radius: float
    start_delay_s: float = 0.0


@dataclass(frozen=True)
class Episode:
    """One navigation task.

    :param episode_id: ``"<split>-<index>"``, e.g. ``"val_unseen-01234"``.
    :param seed: the episode's own seed; :func:`resize_humans` derives added and dropped humans
        from it.
    :param start: robot start ``(x, y, yaw)``, m and rad.
    :param goal: ``(x, y)``, m.
    :param geodesic_distance: start to goal along the navigation grid (clearance
        :data:`NAV_CLEARANCE`), m.
    """

    episode_id: str
    split: Split
    layout_id: str
    layout_seed: int
    seed: int
    start: tuple[float, float, float]
    goal: tuple[float, float]
    humans: tuple[HumanScript, ...]
    geodesic_distance: float


class DataFileError(ValueError):
    """A shipped episode file is missing, edited or made by another generator version."""


@functools.lru_cache(maxsize=256)
def world(layout_id: str, layout_seed: int) -> tuple[Layout, NavGrid]:
    """The layout and its robot navigation grid (cached: regenerating takes ~10 ms)."""
    layout = generate_layout(layout_seed, layout_id)
    return layout, NavGrid.from_layout(layout, clearance=NAV_CLEARANCE, resolution=NAV_RESOLUTION)


def _human_row(h: HumanScript) -> list[Any]:
    return [
        h.kind,
        list(h.start),
        [list(w) for w in h.waypoints],
        h.speed,
        int(h.attentive),
        h.group,
        h.radius,
        h.start_delay_s,
    ]


def _human_from_row(row: list[Any]) -> HumanScript:
    kind, start, waypoints, speed, attentive, group, radius, delay = row
    return HumanScript(
        kind=kind,
        start=(start[0], start[1]),
        waypoints=tuple((w[0], w[1]) for w in waypoints),
        speed=speed,
        attentive=bool(attentive),
        group=group,
        radius=radius,
        start_delay_s=delay,
    )


def _episode_row(e: Episode) -> dict[str, Any]:
    return {
        "id": e.episode_id,
        "layout": e.layout_id,
        "seed": e.seed,
        "start": list(e.start),
        "goal": list(e.goal),
        "geodesic": e.geodesic_distance,
        "humans": [_human_row(h) for h in e.humans],
    }


def _canonical_sha256(layouts: dict[str, Any], episodes: list[dict[str, Any]]) -> str:
    text = json.dumps(
        {"layouts": layouts, "episodes": episodes}, sort_keys=True, separators=(",", ":")
    )
    return hashlib.sha256(text.encode()).hexdigest()


def data_path(split: Split) -> Path:
    """Where the shipped file of ``split`` lives (inside the installed package)."""
    return Path(
        str(resources.files("evoplan_gym.envs.crowdnav") / "data" / f"crowdnav_{split}.json.gz")
    )


_FIX = (
    "restore it (git checkout -- <file>) or rebuild it: "
    "python -m evoplan_gym.envs.crowdnav.episodes --regenerate"
)


class EpisodeSet:
    """The episodes of one split, loaded from its data file by :func:`load_split`."""

    def __init__(self, split: Split, path: Path, document: dict[str, Any]) -> None:
        self.split: Split = split
        self.path = path
        self._layout_seeds = {k: int(v["seed"]) for k, v in document["layouts"].items()}
        self._geometry = {k: str(v["geometry_sha256"]) for k, v in document["layouts"].items()}
        self._rows = {row["id"]: row for row in document["episodes"]}
        self._ids = tuple(self._rows)
        self._episodes: dict[str, Episode] = {}
        self._checked: set[str] = set()

    @classmethod
    def from_file(cls, path: str | Path, split: Split) -> EpisodeSet:
        """Read and verify an episode file (format, version, split and checksum).

        :raises DataFileError: naming the file and the fix.
        """
        path = Path(path)
        try:
            document: dict[str, Any] = json.loads(gzip.decompress(path.read_bytes()))
        except FileNotFoundError:
            raise DataFileError(f"{path}: the {split} episode file is missing; {_FIX}") from None
        except (OSError, EOFError, ValueError) as error:
            raise DataFileError(f"{path}: not a readable episode file ({error}); {_FIX}") from None
        header = (document.get("format"), document.get("version"), document.get("split"))
        if header != (FORMAT, VERSION, split):
            raise DataFileError(
                f"{path}: expected format {FORMAT!r} version {VERSION} of split {split!r}, found "
                f"{header}; {_FIX}"
            )
        try:
            digest = _canonical_sha256(document["layouts"], document["episodes"])
        except (KeyError, TypeError) as error:
            raise DataFileError(f"{path}: malformed episode file ({error!r}); {_FIX}") from None
        if digest != document.get("sha256"):
            raise DataFileError(
                f"{path}: checksum mismatch (the file was edited or corrupted: sha256 {digest} != "
                f"stored {document.get('sha256')}); {_FIX}"
            )
        return cls(split, path, document)

    def __len__(self) -> int:
        return len(self._ids)

    def __iter__(self) -> Iterator[Episode]:
        return (self[episode_id] for episode_id in self._ids)

    @property
    def ids(self) -> tuple[str, ...]:
        """Episode ids, in file order."""
        return self._ids

    @property
    def layout_ids(self) -> tuple[str, ...]:
        return tuple(self._layout_seeds)

    def __getitem__(self, episode_id: str) -> Episode:
        episode = self._episodes.get(episode_id)
        if episode is None:
            row = self._rows.get(episode_id)
            if row is None:
                raise KeyError(self._unknown("episode", episode_id, self._ids))
            episode = Episode(
                episode_id=row["id"],
                split=self.split,
                layout_id=row["layout"],
                layout_seed=self._layout_seeds[row["layout"]],
                seed=row["seed"],
                start=(row["start"][0], row["start"][1], row["start"][2]),
                goal=(row["goal"][0], row["goal"][1]),
                humans=tuple(_human_from_row(h) for h in row["humans"]),
                geodesic_distance=row["geodesic"],
            )
            self._episodes[episode_id] = episode
        return episode

    def _unknown(self, what: str, name: str, known: Sequence[str]) -> str:
        close = difflib.get_close_matches(name, known, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        return f"no {what} {name!r} in split {self.split!r} ({len(known)} {what}s){hint}"

    def layout(self, layout_id: str) -> Layout:
        """The layout, regenerated from its seed and checked against the file's geometry hash."""
        if layout_id not in self._layout_seeds:
            raise KeyError(self._unknown("layout", layout_id, self.layout_ids))
        layout = world(layout_id, self._layout_seeds[layout_id])[0]
        if layout_id not in self._checked:
            if layout.geometry_hash() != self._geometry[layout_id]:
                raise DataFileError(
                    f"{self.path}: layout {layout_id} (seed {layout.seed}) no longer matches the "
                    "geometry these episodes were made on: the layout generator changed. Rebuild "
                    "the episode files (python -m evoplan_gym.envs.crowdnav.episodes "
                    "--regenerate) and bump VERSION, or revert the generator change"
                )
            self._checked.add(layout_id)
        return layout

    def navgrid(self, layout_id: str) -> NavGrid:
        """The robot navigation grid of the layout (clearance :data:`NAV_CLEARANCE`), cached."""
        self.layout(layout_id)
        return world(layout_id, self._layout_seeds[layout_id])[1]

    def sample(self, rng: np.random.Generator) -> Episode:
        """A uniformly drawn episode (the env passes its seeded ``np_random``)."""
        return self[self._ids[int(rng.integers(len(self._ids)))]]


@functools.cache
def load_split(split: Split) -> EpisodeSet:
    """The shipped episodes of ``split`` (``"train"`` or ``"val_unseen"``), verified, cached."""
    if split not in SPLITS:
        raise ValueError(f"load_split: unknown split {split!r}; expected one of {list(SPLITS)}")
    return EpisodeSet.from_file(data_path(split), split)


if __name__ == "__main__":  # the documented command; the generator lives apart
    from evoplan_gym.envs.crowdnav.episode_generation import main

    raise SystemExit(main())
