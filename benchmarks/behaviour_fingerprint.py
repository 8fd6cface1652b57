"""SHA-256 fingerprints of seeded trajectories of every env: run before and after a refactor.

A refactor that claims "no behaviour change" must leave these identical: observations, rewards,
``info["signals"]`` and the predictor's output for every action held K = 5 steps, over several
seeded episodes under a seeded random policy. Writes ``results/behaviour_fingerprint.json``.

    python benchmarks/behaviour_fingerprint.py            # this checkout
    PYTHONPATH=/path/to/old/checkout python benchmarks/behaviour_fingerprint.py --out /tmp/old.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import evoplan_gym
from evoplan_gym.atomic_io import atomic_write

RUNS: dict[str, tuple[str, dict[str, Any], range, int]] = {
    "crowdnav": (
        "evoplan/CrowdNav-v0",
        {"split": "val_unseen", "num_humans": 20},
        range(0, 40, 7),
        120,
    ),
    "driving": ("evoplan/Driving-v0", {}, range(0, 30, 7), 150),
}


def fingerprint(env_id: str, config: dict[str, Any], seeds: range, steps: int) -> str:
    """Hash of every observation, reward, signal and prediction along seeded random episodes."""
    digest = hashlib.sha256()

    def add(obs: Any, info: dict[str, Any]) -> None:
        digest.update(np.asarray(obs).tobytes())
        digest.update(json.dumps(info["signals"], sort_keys=True).encode())

    env = gym.make(env_id, config=config)
    n = int(env.action_space.n)
    held = np.tile(np.arange(n)[:, None], (1, 5))
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        add(obs, info)
        rng = np.random.default_rng(seed)
        for _ in range(steps):
            obs, reward, terminated, truncated, info = env.step(int(rng.integers(n)))
            add(obs, info)
            digest.update(np.float64(reward).tobytes())
            predicted = env.unwrapped.predict_signals(held)  # type: ignore[attr-defined]
            for name in sorted(predicted):
                digest.update(np.ascontiguousarray(predicted[name]).tobytes())
            if terminated or truncated:
                break
    env.close()
    return digest.hexdigest()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/behaviour_fingerprint.json"))
    args = parser.parse_args()
    result = {name: fingerprint(*run) for name, run in RUNS.items()}
    for name, value in result.items():
        print(f"{name:9s} {value}")
    document = {"package": evoplan_gym.__version__, "fingerprints": result}
    atomic_write(args.out, (json.dumps(document, indent=2) + "\n").encode())


if __name__ == "__main__":
    main()
