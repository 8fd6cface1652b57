"""How wrong is an env's signal predictor? Measure it, like ``check_env`` checks the API.

``check_signal_predictor`` checks the contract only: a predictor returning 42.0 passes it. The
shield's decisions are only as good as the predictions, so :func:`measure_prediction_error` runs
seeded episodes and compares, per signal and horizon step, each prediction with what stepping
then reports. A :class:`~evoplan_gym.predictors.SnapshotPredictor` scores zero by construction.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from evoplan_gym.atomic_io import atomic_open
from evoplan_gym.predictor import find_signal_predictor

__all__ = ["QUANTILES", "PredictionErrorReport", "measure_prediction_error"]

#: The error quantiles reported: median, 90% and 99%.
QUANTILES = (0.5, 0.9, 0.99)


@dataclass(frozen=True)
class PredictionErrorReport:
    """Absolute prediction errors: ``quantiles[name][q, k]`` is quantile ``QUANTILES[q]`` of
    ``|predicted - stepped|`` for ``name`` at horizon step ``k + 1``, over ``samples[k]``
    predictions."""

    horizon: int
    episodes: int
    quantiles: dict[str, list[list[float]]]
    samples: list[int]

    def table(self) -> str:
        """A markdown table: one row per signal, median / 90% / 99% error per horizon step."""
        steps = range(self.horizon)
        head = "| signal | " + " | ".join(f"k={k + 1} (50/90/99%)" for k in steps) + " |"
        rows = [head, "|" + " --- |" * (self.horizon + 1)]
        for name, q in self.quantiles.items():
            cells = ["/".join(f"{q[i][k]:.3g}" for i in range(len(QUANTILES))) for k in steps]
            rows.append(f"| {name} | " + " | ".join(cells) + " |")
        return "\n".join(rows)

    def plot(self, path: str | Path, title: str = "prediction error") -> Path:
        """Median and 90% error against the horizon step, one panel per signal (a PNG)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        names = list(self.quantiles)
        cols = min(4, len(names))
        rows = math.ceil(len(names) / cols)
        fig, axes = plt.subplots(rows, cols, figsize=(3 * cols, 2.4 * rows), squeeze=False)
        steps = np.arange(1, self.horizon + 1)
        for ax, name in zip(axes.flat, names, strict=False):
            q = np.asarray(self.quantiles[name])
            ax.plot(steps, q[0], marker="o", label="median")
            ax.plot(steps, q[1], marker=".", linestyle="--", label="90%")
            ax.set_title(name, fontsize=9)
            ax.set_xlabel("horizon step k")
        for ax in list(axes.flat)[len(names) :]:
            ax.axis("off")
        axes.flat[0].legend(fontsize=7)
        fig.suptitle(title)
        fig.tight_layout()
        with atomic_open(path, "wb") as handle:
            fig.savefig(handle, format="png", dpi=90)
        plt.close(fig)
        return Path(path)


def measure_prediction_error(
    env: gym.Env[Any, Any],
    policy: Callable[[Any], int] | Any | None = None,
    episodes: int | Sequence[Mapping[str, Any]] = 20,
    *,
    horizon: int = 5,
    seed: int = 0,
    progress: bool = True,
) -> PredictionErrorReport:
    """Run ``episodes`` seeded episodes and measure the predictor's error per signal and step.

    Each episode is cut into blocks of ``horizon`` steps: at a block's start the plan is
    predicted, then executed, and each executed step's ``info["signals"]`` is compared with the
    prediction (an episode ending inside a block contributes the steps it ran). The plan is the
    policy's action held for the block (the shield's own MPC assumption), or random actions
    (from a copy of the action space seeded with ``seed``) when ``policy`` is None.

    :param env: an env implementing :class:`~evoplan_gym.predictor.SignalPredictor` on some
        layer (e.g. wrapped in a ``SnapshotPredictor``).
    :param policy: ``obs -> action``, or an object with SB3's ``predict(obs, deterministic)``.
    :param episodes: a count (episode ``e`` starts with ``reset(seed=seed + e)``) or the
        ``reset`` keyword arguments of each episode, e.g. spread over an env's layouts.
    :param horizon: K, the plan length.
    """
    runs = [{"seed": seed + e} for e in range(episodes)] if isinstance(episodes, int) else episodes
    if not runs or horizon < 1:
        raise ValueError(
            f"measure_prediction_error: episodes and horizon must be >= 1, got "
            f"episodes={episodes}, horizon={horizon}"
        )
    predictor = find_signal_predictor(env)
    names = tuple(predictor.signal_names)
    sampler = copy.deepcopy(env.action_space)
    sampler.seed(seed)
    errors: dict[str, list[list[float]]] = {name: [[] for _ in range(horizon)] for name in names}

    def act(obs: Any) -> int:
        if policy is None:
            return int(sampler.sample())
        if hasattr(policy, "predict"):
            return int(np.asarray(policy.predict(obs, deterministic=True)[0]).item())
        return int(policy(obs))

    for kwargs in tqdm(list(runs), desc="prediction error", disable=not progress):
        obs, _ = env.reset(**kwargs)
        done = False
        while not done:
            plan = [act(obs) for _ in range(horizon)] if policy is None else [act(obs)] * horizon
            predicted = predictor.predict_signals(np.array([plan], np.int64))
            for k, action in enumerate(plan):
                obs, _, terminated, truncated, info = env.step(action)
                for name in names:
                    error = abs(float(predicted[name][0, k]) - float(info["signals"][name]))
                    errors[name][k].append(error)
                done = terminated or truncated
                if done:
                    break
    quantiles = {
        name: [[float(np.quantile(per_k[k], q)) for k in range(horizon)] for q in QUANTILES]
        for name, per_k in errors.items()
    }
    samples = [len(errors[names[0]][k]) for k in range(horizon)]
    return PredictionErrorReport(horizon, len(runs), quantiles, samples)
