"""Demonstrations: a teacher's decisions along the episodes, for behaviour cloning.

:func:`collect` runs episodes and records, at every step, the observation a learned policy sees
(CrowdNav: with the route hint), the teacher's action and the reward. With a ``learner`` and
``beta < 1`` it is DAgger: the learner's action is executed with probability ``1 - beta`` each
step, so the teacher labels the states the learner actually reaches.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from evoplan_gym.atomic_io import atomic_open
from evoplan_gym.policies.base import Policy
from evoplan_gym.policies.episodes import EnvKind, Start, make_env

__all__ = ["Demos", "collect"]


@dataclass
class Demos:
    """Steps of many episodes: ``episode`` numbers them (consecutive steps, one episode)."""

    observations: npt.NDArray[np.float32]  # (T, D)
    actions: npt.NDArray[np.int64]  # (T,) the teacher's
    rewards: npt.NDArray[np.float64]  # (T,)
    episode: npt.NDArray[np.int64]  # (T,)
    success: npt.NDArray[np.bool_]  # (E,) per episode

    def __len__(self) -> int:
        return len(self.actions)

    def save(self, path: str | os.PathLike[str]) -> Path:
        with atomic_open(path, "wb") as handle:
            np.savez_compressed(handle, **vars(self))
        return Path(path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Demos:
        with np.load(path) as data:
            return cls(**{name: data[name] for name in cls.__dataclass_fields__})

    @classmethod
    def concatenate(cls, parts: Sequence[Demos]) -> Demos:
        offsets = np.cumsum([0, *(len(p.success) for p in parts[:-1])])
        return cls(
            np.concatenate([p.observations for p in parts]),
            np.concatenate([p.actions for p in parts]),
            np.concatenate([p.rewards for p in parts]),
            np.concatenate([p.episode + o for p, o in zip(parts, offsets, strict=True)]),
            np.concatenate([p.success for p in parts]),
        )


def collect(
    kind: EnvKind,
    teacher: str,
    episodes: Sequence[Start],
    *,
    learner: Policy | None = None,
    beta: float = 1.0,
    seed: int = 0,
    progress: bool = True,
) -> Demos:
    """The teacher's decisions over ``episodes`` (see the module docstring).

    :param teacher: a registered policy name or file, bound to each env it labels.
    :param beta: probability that the teacher's action is the one executed (1: plain BC).
    """
    from evoplan_gym.policies.registry import load_policy

    if not 0.0 <= beta <= 1.0:
        raise ValueError(f"beta must be in [0, 1], got {beta}")
    if beta < 1.0 and learner is None:
        raise ValueError("beta < 1 executes a learner's actions: give learner=")
    rng = np.random.default_rng(seed)
    envs: dict[str, tuple[Any, Policy]] = {}
    obs_rows: list[npt.NDArray[np.float32]] = []
    actions: list[int] = []
    rewards: list[float] = []
    episode: list[int] = []
    success: list[bool] = []
    for index, start in enumerate(tqdm(episodes, desc=f"demos of {teacher}", disable=not progress)):
        key = repr(sorted(start.config.items()))
        if key not in envs:
            env = make_env(kind, start.config)
            envs[key] = (env, load_policy(teacher, env, seed=seed))
        env, expert = envs[key]
        obs, _ = env.reset(seed=start.seed, options=start.options)
        expert.reset()
        if learner is not None:
            learner.reset()
        done = False
        info: dict[str, Any] = {}
        while not done:
            label, _ = expert.predict(obs, deterministic=True)
            act = int(label)
            if learner is not None:
                own, _ = learner.predict(obs, deterministic=True)
                if rng.random() >= beta:
                    act = int(own)
            obs_rows.append(np.asarray(obs, dtype=np.float32))
            actions.append(int(label))
            episode.append(index)
            obs, reward, terminated, truncated, info = env.step(act)
            rewards.append(float(reward))
            done = terminated or truncated
        success.append(bool(info["episode_metrics"]["success"]))
    for env, _ in envs.values():
        env.close()
    return Demos(
        np.stack(obs_rows),
        np.array(actions, dtype=np.int64),
        np.array(rewards),
        np.array(episode, dtype=np.int64),
        np.array(success, dtype=bool),
    )
