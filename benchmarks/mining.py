"""Mining speed: the shipped settings on a corpus of the issue's size, and mine()'s defaults.

1. ``--config``'s miner settings (those that mined the shipped formulas) on 500 synthetic
   demonstrations x 200 samples of ``--signals`` signals (the planted-rules generator of the
   tests plus smooth random-walk signals) with 10 negatives per search positive (>= 5,000
   negatives in all): wall time, generations/s, robustness evaluations/s (samples of traces
   scored per second). Bar: <= 5 minutes on 2 cores.
2. ``MinerConfig()`` defaults on 200 traces x 100 samples of 5 signals. Bar: <= 60 s.

Writes ``results/mining_speed.json`` (atomically).

Usage::

    nice -n 10 python benchmarks/mining.py --config configs/mine/driving.yaml
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace

import numpy as np

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.config import load_config
from evoplan_gym.mining import Demonstrations, MinerConfig, mine
from evoplan_gym.mining import synthetic as planted
from evoplan_gym.mining.run import MiningRunConfig


def corpus(count: int, length: int, signals: int, seed: int) -> Demonstrations:
    """Planted-rule episodes of exactly ``length`` samples plus extra random-walk signals."""
    rng = np.random.default_rng(seed)
    episodes = planted.positives(rng, count, (length, length + 1))
    for episode in episodes:
        for extra in range(signals - len(episode)):
            walk = np.cumsum(rng.normal(0, 0.1, length))
            episode[f"extra{extra}"] = walk - walk.min()
    return Demonstrations.from_episodes(episodes, sample_period_s=0.25)


def timed(positives: Demonstrations, config: MinerConfig) -> dict[str, object]:
    start = time.perf_counter()
    result = mine(positives, config=config, progress=True)
    elapsed = time.perf_counter() - start
    search = result.report["search"]
    return {
        "episodes": len(positives),
        "samples_per_episode": int(positives.lengths.max()),
        "signals": len(positives.names),
        "negatives_search": sum(result.report["negatives"]["search"].values()),
        "negatives_test": sum(result.report["negatives"].get("test", {}).values()),
        "wall_s": elapsed,
        "search_s": search["elapsed_s"],
        "generations": search["generations"],
        "generations_per_s": search["generations_per_s"],
        "robustness_evaluations_per_s": search["robustness_evaluations_per_s"],
        "clauses": result.report["clauses"],
        "test": result.report.get("test"),
        "formula": result.report["formula"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", default="configs/mine/driving.yaml")
    parser.add_argument("--signals", type=int, default=14, help="signals of the big corpus")
    parser.add_argument("--out", default="results/mining_speed.json")
    args = parser.parse_args()
    shipped = load_config(args.config, MiningRunConfig).miner
    # The synthetic corpus has no role map and its own signals: generic modes on every signal,
    # otherwise the shipped settings.
    settings = replace(
        shipped,
        roles={},
        implication_antecedents=[],
        signals=None,
        negative_modes=None,
        scales={},
    )
    big = timed(corpus(500, 200, args.signals, seed=0), settings)
    print(
        f"shipped settings, 500 x 200 x {big['signals']} signals, "
        f"{big['negatives_search']} + {big['negatives_test']} negatives: {big['wall_s']:.1f} s "
        f"(bar <= 300 s); {big['generations_per_s']:.2f} generations/s, "
        f"{big['robustness_evaluations_per_s']:.3g} robustness evaluations/s"
    )
    small = timed(corpus(200, 100, 5, seed=1), MinerConfig(seed=0))
    print(f"defaults, 200 x 100 x 5 signals: {small['wall_s']:.1f} s (bar <= 60 s)")
    payload = {
        "config": args.config,
        "cpus": os.cpu_count(),
        "load_average_at_end": os.getloadavg(),
        "shipped_settings": big,
        "defaults": small,
        "command": f"python benchmarks/mining.py --config {args.config}"
        + ("" if args.out == "results/mining_speed.json" else f" --out {args.out}"),
    }
    atomic_write(args.out, json.dumps(payload, indent=2) + "\n")


if __name__ == "__main__":
    main()
