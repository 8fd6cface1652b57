"""Collect demonstrations (D+) from the envs' expert policies, resumably, with a progress bar.

The crowd corpus stands in for teleoperation, so the privileged expert is given human-like
variation drawn per episode (:class:`HumanLikeVariation`): a reaction delay (it executes the
decision of one step earlier), hesitation near people (a short stop), a speed preference (now
and then a stop instead of walking on) and a personal-space preference: a human operator keeps
a berth round people that the privileged expert, which passes standing people at 8 cm, does
not, so each episode's expert keeps a berth drawn from a range (to standing and to walking
people alike). The ``crowdnav-expert`` policy itself is unchanged. Driving demonstrations vary
the expert's headway, gap and time-to-collision margins per episode and the traffic through
the reset seed.

Episodes that end in a contact the demonstrator did not cause (a human walking into the robot,
``collision_cause`` other than ``"avoidable"``) are cut ``cut_s`` seconds before the contact;
episodes that end in a contact it caused are dropped, as are cut ones left shorter than
``min_samples``. The counts go into the corpus metadata.

Collection checkpoints every ``checkpoint_every`` episodes to ``<out>.partial.npz``; a rerun
with the same arguments resumes from there, and the finished corpus is bit-identical to an
uninterrupted run (each episode depends only on its index and the seed).

Example::

    python -m evoplan_gym.cli collect --env crowdnav --split train --episodes 500 \
        --out results/mining_demos/crowdnav_train.npz
"""

from __future__ import annotations

import json
import os
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from tqdm import tqdm

from evoplan_gym.mining.demonstrations import Demonstrations

__all__ = [
    "CollectConfig",
    "HumanLikeVariation",
    "collect",
    "crowdnav_episode_ids",
    "driving_episode_plan",
    "merge_shards",
]

EnvName = Literal["crowdnav", "driving"]
POLICIES: dict[str, str] = {"crowdnav": "crowdnav-expert", "driving": "driving-expert"}


@dataclass(frozen=True)
class HumanLikeVariation:
    """Per-episode ranges of the crowd demonstrator's human-like variation."""

    delay_probability: float = 0.5  # share of episodes acting on the previous step's decision
    max_hesitation: float = 0.03  # per-step chance (drawn in [0, max]) of a stop near people
    hesitation_range_m: float = 1.5  # ped_clearance under which it may hesitate
    max_slowdown: float = 0.08  # per-step chance (drawn in [0, max]) of a stop instead of FORWARD
    personal_space_m: tuple[float, float] = (0.25, 0.45)  # berth to standing people (m)
    walking_berth_m: tuple[float, float] = (0.4, 0.6)  # berth to walking people (m)


@dataclass(frozen=True)
class CollectConfig:
    """What to collect; see the module docstring."""

    env: EnvName = "crowdnav"
    split: str = "train"
    episodes: int = 500
    seed: int = 0
    variation: bool = True
    cut_s: float = 1.0
    min_samples: int = 8
    checkpoint_every: int = 10
    shard: int = 0  # this process runs episodes shard, shard + shards, ... (merge_shards joins)
    shards: int = 1

    def __post_init__(self) -> None:
        if not 0 <= self.shard < self.shards:
            raise ValueError(f"shard must be in [0, shards), got {self.shard}/{self.shards}")
        if self.env not in POLICIES:
            raise ValueError(f"env must be one of {sorted(POLICIES)}, got {self.env!r}")
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        if self.cut_s < 0 or self.min_samples < 1 or self.checkpoint_every < 1:
            raise ValueError("cut_s must be >= 0, min_samples and checkpoint_every >= 1")


def crowdnav_episode_ids(split: str, count: int) -> list[str]:
    """``count`` episode ids spread evenly over the split's list (which runs layout by layout),
    so every layout is represented, never the first ``count``."""
    from evoplan_gym.envs.crowdnav.episodes import load_split

    ids = load_split(split).ids
    if count > len(ids):
        raise ValueError(f"--episodes {count}: the {split} split has only {len(ids)} episodes")
    picks = np.linspace(0, len(ids), count, endpoint=False).astype(int)
    # Interleaved (0, 10, 20, ..., 1, 11, ...): any prefix of a run is spread over the split too.
    order = np.concatenate([np.arange(offset, count, 10) for offset in range(10)])
    return [ids[k] for k in picks[order]]


def driving_episode_plan(split: str, count: int) -> list[tuple[str, int, int]]:
    """``(layout, route_id, seed)`` per episode: layouts alternate, routes cycle, seeds differ."""
    from evoplan_gym.envs.driving.routes import NUM_ROUTES

    layouts = ("grid", "single")
    return [(layouts[i % 2], (i // 2) % NUM_ROUTES, i) for i in range(count)]


Episode = tuple[str, dict[str, np.ndarray] | None, str]  # id, signals (None: dropped), outcome


def _indices(config: CollectConfig) -> list[int]:
    """The episode indices this shard runs."""
    return list(range(config.shard, config.episodes, config.shards))


def _crowdnav_episodes(config: CollectConfig, start: int) -> Iterator[Episode]:
    from evoplan_gym.envs.crowdnav.env import CrowdNavEnv
    from evoplan_gym.envs.crowdnav.robot import Action
    from evoplan_gym.policies.crowdnav_experts import CrowdNavExpert

    env = CrowdNavEnv(config={"split": config.split})
    ids = crowdnav_episode_ids(config.split, config.episodes)
    spec = HumanLikeVariation()
    cut = round(config.cut_s / env.limits.step_s)
    for index in _indices(config)[start:]:
        rng = np.random.default_rng([config.seed, index])
        delay = config.variation and rng.random() < spec.delay_probability
        hesitate = rng.uniform(0, spec.max_hesitation) if config.variation else 0.0
        slow = rng.uniform(0, spec.max_slowdown) if config.variation else 0.0
        expert = (
            CrowdNavExpert(
                env,
                standing_berth=float(rng.uniform(*spec.personal_space_m)),
                keep_distance=float(rng.uniform(*spec.walking_berth_m)),
            )
            if config.variation
            else CrowdNavExpert(env)
        )
        observation, info = env.reset(seed=index, options={"episode_id": ids[index]})
        rows = [info["signals"]]
        previous = int(Action.STOP)
        pause = 0
        while True:
            decision = expert(observation)
            action = previous if delay else decision
            previous = decision
            if pause > 0:
                action, pause = int(Action.STOP), pause - 1
            elif rows[-1]["ped_clearance"] < spec.hesitation_range_m and rng.random() < hesitate:
                action, pause = int(Action.STOP), int(rng.integers(0, 3))
            elif action == Action.FORWARD and rng.random() < slow:
                action = int(Action.STOP)
            observation, _, terminated, truncated, info = env.step(action)
            rows.append(info["signals"])
            if terminated or truncated:
                break
        cause = info["episode_metrics"]["collision_cause"]
        yield _finish(ids[index], rows, cause, cut, config.min_samples)


def _driving_episodes(config: CollectConfig, start: int) -> Iterator[Episode]:
    from evoplan_gym.envs.driving.env import DrivingEnv
    from evoplan_gym.policies.driving_drivers import ExpertDriver

    envs = {
        layout: DrivingEnv(config={"split": config.split, "layout": layout})
        for layout in ("grid", "single")
    }
    plan = driving_episode_plan(config.split, config.episodes)
    for index in _indices(config)[start:]:
        layout, route_id, seed = plan[index]
        env = envs[layout]
        rng = np.random.default_rng([config.seed, index])
        margins = (
            {
                "headway_s": float(rng.uniform(0.8, 1.6)),
                "min_gap": float(rng.uniform(2.5, 4.0)),
                "min_ttc": float(rng.uniform(2.0, 3.5)),
            }
            if config.variation
            else {}
        )
        driver = ExpertDriver(env, **margins)  # type: ignore[arg-type]
        observation, info = env.reset(seed=seed, options={"route_id": route_id})
        rows = [info["signals"]]
        while True:
            observation, _, terminated, truncated, info = env.step(driver(observation, info))
            rows.append(info["signals"])
            if terminated or truncated:
                break
        metrics = info["episode_metrics"]
        collided = sum(
            int(metrics[k])
            for k in ("collisions_pedestrian", "collisions_vehicle", "collisions_layout")
        )
        # No cause attribution in Driving: a red light run is the driver's fault (dropped), a
        # collision of the rule-keeping expert is traffic's (cut before it).
        cause = "avoidable" if metrics["red_light"] else ("traffic" if collided else None)
        yield _finish(f"{layout}-{route_id:02d}-s{seed}", rows, cause, 2, config.min_samples)


def _finish(
    episode_id: str, rows: list[dict[str, float]], cause: str | None, cut: int, min_samples: int
) -> Episode:
    if cause == "avoidable":
        return episode_id, None, "dropped_caused_contact"
    outcome = "kept"
    if cause is not None:
        rows, outcome = rows[: max(0, len(rows) - cut)], "cut_before_contact"
    if len(rows) < min_samples:
        return episode_id, None, "dropped_too_short"
    return episode_id, {k: np.array([r[k] for r in rows]) for k in rows[0]}, outcome


def _units(env: EnvName) -> tuple[float, dict[str, str]]:
    if env == "crowdnav":
        from evoplan_gym.envs.crowdnav.sensing import SIGNAL_NAMES

        units = {
            "speed": "m/s",
            "yaw_rate": "rad/s",
            "accel": "m/s^2",
            "jerk": "m/s^3",
            "lat_accel": "m/s^2",
            "cmd_steer": "rad/s",
            "ped_approach_rate": "m/s",
            "ttc": "s",
            "ped_ttc": "s",
            "crowd_count": "1",
        }
        return 0.25, {name: units.get(name, "m") for name in SIGNAL_NAMES}
    from evoplan_gym.envs.driving.signals import SIGNAL_UNITS

    unit = {name: text.split(",")[0].strip() for name, text in SIGNAL_UNITS.items()}
    return 1.0, {name: "1" if text.startswith("1 if") else text for name, text in unit.items()}


def collect(
    config: CollectConfig,
    out: str | os.PathLike[str],
    *,
    progress: bool = True,
    on_episode: Callable[[int], None] | None = None,
) -> Demonstrations:
    """Collect ``config.episodes`` demonstrations into ``out`` (``.npz`` or ``.csv``).

    Resumes from ``<out>.partial.npz`` when its settings match; removes it when done.
    """
    out = Path(out)
    partial = out.with_name(out.name + ".partial.npz")
    settings = _settings(config)
    done: list[Episode] = []
    if partial.exists():
        previous = Demonstrations.load(partial)
        if previous.metadata.get("collect_settings") == settings:
            outcomes = json.loads(previous.metadata["outcomes"])
            kept = iter(range(len(previous)))
            for episode_id, outcome in outcomes:
                signals = previous.episode(next(kept)) if outcome in _KEPT else None
                done.append((episode_id, signals, outcome))
    source = _crowdnav_episodes if config.env == "crowdnav" else _driving_episodes

    def corpus(episodes: list[Episode]) -> Demonstrations:
        return _corpus(config, episodes)

    bar = tqdm(
        total=len(_indices(config)),
        initial=len(done),
        desc=f"collect {config.env}/{config.split}",
        unit="ep",
        disable=not progress,
    )
    for episode in source(config, len(done)):
        done.append(episode)
        bar.update()
        due = len(done) % config.checkpoint_every == 0 and len(done) < len(_indices(config))
        if due and any(sig is not None for _, sig, _ in done):
            corpus(done).save(partial)
        if on_episode is not None:
            on_episode(len(done))
    bar.close()
    if not any(sig is not None for _, sig, _ in done):
        raise RuntimeError(f"every one of {len(done)} episodes was dropped; nothing to write")
    result = corpus(done)
    result.save(out)
    partial.unlink(missing_ok=True)
    return result


def _settings(config: CollectConfig) -> str:
    return json.dumps({k: str(v) for k, v in vars(config).items()}, sort_keys=True)


def _corpus(config: CollectConfig, episodes: list[Episode]) -> Demonstrations:
    """The corpus of ``episodes`` (in run order), its metadata saying how it was collected."""
    period, units = _units(config.env)
    kept = [(eid, sig) for eid, sig, _ in episodes if sig is not None]
    counts = Counter(outcome for _, _, outcome in episodes)
    metadata = {
        "env": config.env,
        "policy": POLICIES[config.env],
        "split": config.split,
        "seed": str(config.seed),
        "variation": str(config.variation),
        "episodes_run": str(len(episodes)),
        **{f"episodes_{name}": str(counts[name]) for name in sorted(_OUTCOMES)},
        "collect_settings": _settings(config),
        "outcomes": json.dumps([[eid, outcome] for eid, _, outcome in episodes]),
    }
    return Demonstrations.from_episodes(
        [sig for _, sig in kept],
        [eid for eid, _ in kept],
        sample_period_s=period,
        units={name: unit for name, unit in units.items() if name in kept[0][1]},
        metadata=metadata,
    )


def merge_shards(
    config: CollectConfig,
    shards: list[str | os.PathLike[str]],
    out: str | os.PathLike[str],
    *,
    unfinished: bool = False,
) -> Demonstrations:
    """Join the corpora of ``config.shards`` shard runs (``shards[k]`` ran shard ``k``) into
    ``out``: the corpus an unsharded run of ``config`` writes, bit for bit. With
    ``unfinished``, shards written by ``--finish`` are accepted too: the corpus then holds the
    episodes every shard ran, in index order, up to the first one missing (the metadata's
    ``episodes_run`` says how many; the episodes are still spread over the split)."""
    if len(shards) != config.shards:
        raise ValueError(f"{config.shards} shards were run, {len(shards)} files given")
    per_shard: list[list[Episode]] = []
    for k, path in enumerate(shards):
        part = Demonstrations.load(path)
        expected = _settings(replace(config, shard=k))
        if part.metadata.get("collect_settings") != expected:
            raise ValueError(
                f"{str(path)!r} was not collected as shard {k}/{config.shards} of these "
                f"settings (its settings: {part.metadata.get('collect_settings')})"
            )
        kept = iter(range(len(part)))
        outcomes = json.loads(part.metadata["outcomes"])
        if len(outcomes) != len(_indices(replace(config, shard=k))) and not unfinished:
            raise ValueError(
                f"{str(path)!r} is unfinished: {len(outcomes)} episodes run "
                "(finish the shard, or merge with --unfinished)"
            )
        per_shard.append(
            [
                (eid, part.episode(next(kept)) if outcome in _KEPT else None, outcome)
                for eid, outcome in outcomes
            ]
        )
    whole = replace(config, shard=0, shards=1)
    episodes: list[Episode] = []
    for i in range(config.episodes):
        ran = per_shard[i % config.shards]
        if i // config.shards >= len(ran):
            break  # an unfinished shard ends here
        episodes.append(ran[i // config.shards])
    result = _corpus(whole, episodes)
    result.save(out)
    return result


_KEPT = ("kept", "cut_before_contact")
_OUTCOMES = (*_KEPT, "dropped_caused_contact", "dropped_too_short")


def finish_partial(out: str | os.PathLike[str]) -> Demonstrations:
    """Write an interrupted run's checkpoint as the corpus ``out``, as far as it got.

    The corpus metadata keeps the planned settings and says how many episodes were run; for
    CrowdNav the episodes run are interleaved over the split, so a prefix is spread too.
    """
    out = Path(out)
    partial = out.with_name(out.name + ".partial.npz")
    if not partial.exists():
        raise FileNotFoundError(f"no checkpoint {str(partial)!r} to finish")
    demos = Demonstrations.load(partial)
    demos.save(out)
    partial.unlink()
    return demos


def describe_collection(demos: Demonstrations) -> dict[str, Any]:
    """The collection counts of a corpus's metadata, as numbers."""
    return {key: int(value) for key, value in demos.metadata.items() if key.startswith("episodes_")}
