"""Logged rollouts, the data a :class:`~evoplan_gym.predictors.LearnedPredictor` is fitted to.

A rollout is one episode: the signals (and observation) at reset and after every step, and the
action taken at every step. :func:`collect_rollouts` records them from an env (random actions,
or a policy with some random exploration); :func:`save_rollouts` and :func:`load_rollouts` keep
them in a trace file (:mod:`evoplan_gym.traces`), so a dataset logged elsewhere can be used too.

**The file format** (``.npz`` or ``.csv``, one trace per episode, one sample per time step):

- one column per signal, its value at reset (sample 0) and after each step;
- ``action``: the index (0-based, ``action - action_space.start``) of the action taken at that
  sample, which led to the next sample; the last sample has no action and holds ``-1``;
- optionally ``obs_0``, ``obs_1``, ...: the flattened observation at that sample (omit them to
  fit a model on the signals alone).

Example (an episode of 3 samples, 2 steps, no observation), as CSV::

    trace_id,ped_clearance,speed,action
    ep0,1.20,0.0,1
    ep0,1.05,0.5,1
    ep0,0.90,0.5,-1
"""

from __future__ import annotations

import copy
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from evoplan_gym.traces import Trace, TraceFileError, load_traces, save_traces

__all__ = [
    "ACTION_COLUMN",
    "OBS_PREFIX",
    "Rollout",
    "collect_rollouts",
    "load_rollouts",
    "save_rollouts",
]

ACTION_COLUMN = "action"
OBS_PREFIX = "obs_"

_Float = npt.NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Rollout:
    """One episode: ``signals`` ``(T + 1, S)`` and ``obs`` ``(T + 1, D)`` (``D`` may be 0) at
    reset and after each of the ``T`` steps, and ``actions`` ``(T,)`` (0-based indices)."""

    episode_id: str
    signals: _Float
    obs: _Float
    actions: npt.NDArray[np.int64]

    def __post_init__(self) -> None:
        steps = len(self.actions)
        if self.signals.shape[0] != steps + 1 or self.obs.shape[0] != steps + 1:
            raise ValueError(
                f"rollout {self.episode_id!r}: {steps} actions need {steps + 1} samples of "
                f"signals and obs, got {self.signals.shape[0]} and {self.obs.shape[0]}"
            )


def _act(policy: Any, obs: Any, info: dict[str, Any], state: Any, first: bool) -> tuple[int, Any]:
    """One action of an SB3-style ``predict`` policy or an ``(obs, info) -> action`` callable."""
    if hasattr(policy, "predict"):
        action, state = policy.predict(
            obs, state=state, episode_start=np.array([first]), deterministic=True
        )
        return int(np.asarray(action).reshape(())), state
    return int(policy(obs, info)), state


def collect_rollouts(
    env: gym.Env[Any, Any],
    signal_names: Sequence[str],
    episodes: int | Sequence[Mapping[str, Any]],
    *,
    seed: int = 0,
    policy: Any = None,
    explore: float = 1.0,
    observations: bool = True,
    progress: bool = True,
) -> list[Rollout]:
    """Record episodes of ``env``, whose ``info["signals"]`` holds ``signal_names``.

    :param episodes: a count (episode ``e`` starts with ``reset(seed=seed + e)``) or the
        ``reset`` keyword arguments of each episode (``{"seed": 3, "options": {...}}``), e.g.
        spread over an env's layouts.
    :param policy: SB3-style (``predict(obs, state=, episode_start=, deterministic=)``) or
        ``(obs, info) -> action``; with probability ``explore`` a step takes a random action
        instead (from a copy of the action space seeded with ``seed``). ``None``: random only.
    :param observations: record the flattened observations (``False``: signals only).

    ``env`` may be shielded (a :class:`~evoplan_gym.wrappers.ShieldWrapper` over a learned
    predictor: data from the states the shield leads to); each step records the action the env
    executed (``info["shield"]["executed"]``), not the one proposed.
    """
    space = env.action_space
    if not isinstance(space, gym.spaces.Discrete):
        raise TypeError(f"collect_rollouts: env.action_space must be Discrete, got {space!r}")
    if not 0.0 <= explore <= 1.0:
        raise ValueError(f"collect_rollouts: explore must be in [0, 1], got {explore!r}")
    runs = [{"seed": seed + e} for e in range(episodes)] if isinstance(episodes, int) else episodes
    sampler = copy.deepcopy(space)
    sampler.seed(seed)
    coin = np.random.default_rng(seed)
    start = int(space.start)
    rollouts = []
    for number, kwargs in enumerate(tqdm(list(runs), desc="rollouts", disable=not progress)):
        obs, info = env.reset(**kwargs)
        reset = getattr(policy, "reset", None)
        if callable(reset):
            reset()
        signals, seen = [_signals(info, signal_names)], [_flat(obs, observations)]
        actions: list[int] = []
        state, done = None, False
        while not done:
            random = policy is None or coin.random() < explore
            if random:
                action = int(sampler.sample())
            else:
                action, state = _act(policy, obs, info, state, not actions)
            obs, _, terminated, truncated, info = env.step(action)
            # under a ShieldWrapper the env ran its substitute: record what moved the signals
            executed = info.get("shield", {}).get("executed", action)
            actions.append(int(executed) - start)
            signals.append(_signals(info, signal_names))
            seen.append(_flat(obs, observations))
            done = terminated or truncated
        episode_id = str(kwargs.get("options", {}).get("episode_id", f"episode-{number}"))
        rollouts.append(
            Rollout(episode_id, np.stack(signals), np.stack(seen), np.array(actions, np.int64))
        )
    return rollouts


def _signals(info: Mapping[str, Any], names: Sequence[str]) -> _Float:
    try:
        return np.array([float(info["signals"][name]) for name in names])
    except KeyError as exc:
        raise KeyError(
            f"info['signals'] lacks {exc.args[0]!r}; the env reports "
            f"{sorted(info.get('signals', {}))} (wrap it in SnapshotPredictor(env, signals=...) "
            "to add signals)"
        ) from None


def _flat(obs: Any, keep: bool) -> _Float:
    return np.asarray(obs, np.float64).ravel() if keep else np.zeros(0)


def save_rollouts(
    path: str | os.PathLike[str],
    rollouts: Sequence[Rollout],
    signal_names: Sequence[str],
    *,
    metadata: Mapping[str, str] | None = None,
) -> Path:
    """Write ``rollouts`` in the module's trace format (``.npz`` or ``.csv``), atomically."""
    traces = []
    for rollout in rollouts:
        columns = {name: rollout.signals[:, i] for i, name in enumerate(signal_names)}
        columns[ACTION_COLUMN] = np.append(rollout.actions, -1).astype(np.float64)
        for i in range(rollout.obs.shape[1]):
            columns[f"{OBS_PREFIX}{i}"] = rollout.obs[:, i]
        traces.append(Trace(rollout.episode_id, columns))
    return save_traces(path, traces, metadata=metadata)


def load_rollouts(path: str | os.PathLike[str], signal_names: Sequence[str]) -> list[Rollout]:
    """Read rollouts from a trace file in the module's format.

    :raises TraceFileError: a missing signal or ``action`` column, or a non-integer action.
    """
    rollouts = []
    for trace in load_traces(path):
        columns = trace.signals
        missing = [name for name in (*signal_names, ACTION_COLUMN) if name not in columns]
        if missing:
            have = ", ".join(sorted(columns))
            raise TraceFileError(
                f"{path}: trace {trace.trace_id!r} has no column {', '.join(map(repr, missing))} "
                f"(it has {have}); a rollout file needs every signal and 'action' (see "
                "evoplan_gym.predictors.rollouts)"
            )
        action = columns[ACTION_COLUMN][:-1]
        if trace.length < 2 or (action != np.round(action)).any() or (action < 0).any():
            raise TraceFileError(
                f"{path}: trace {trace.trace_id!r}: 'action' must hold action indices >= 0 on "
                "every sample but the last (and there must be at least 2 samples)"
            )
        width = sum(name.startswith(OBS_PREFIX) for name in columns)
        keys = [f"{OBS_PREFIX}{i}" for i in range(width)]
        if any(key not in columns for key in keys):
            raise TraceFileError(
                f"{path}: trace {trace.trace_id!r}: observation columns must be "
                f"{OBS_PREFIX}0 .. {OBS_PREFIX}{width - 1} without gaps"
            )
        rollouts.append(
            Rollout(
                trace.trace_id,
                np.stack([columns[name] for name in signal_names], axis=1),
                np.stack([columns[k] for k in keys], axis=1)
                if width
                else np.zeros((trace.length, 0)),
                action.astype(np.int64),
            )
        )
    return rollouts
