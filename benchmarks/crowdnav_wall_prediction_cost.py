"""What respecting walls costs CrowdNav's prediction and the shield's decision, as a ratio.

At the states a forward-biased policy visits under the shield (the paper formula, 17 clauses, 4
actions held K = 5 steps: `benchmarks/shield_overhead.py`'s setting), each state is timed three
times with the wall-aware rollout and three times with the former through-walls one
(``env._walls = None``), interleaved, so both see the same load. Absolute times on a shared
machine are upper bounds; the ratio is the figure.

    python benchmarks/crowdnav_wall_prediction_cost.py [--steps 600]

Writes ``results/crowdnav_wall_prediction_cost.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import gymnasium as gym
import numpy as np

import evoplan_gym  # noqa: F401 (registers the envs)
from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.wrappers import ShieldWrapper


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600)
    args = parser.parse_args()
    env = gym.make("evoplan/CrowdNav-v0", config={"split": "val_unseen", "num_humans": 20})
    shield = ShieldWrapper(env, "configs/formulas/paper_scand.stl", horizon=5)
    inner = env.unwrapped
    held = np.tile(np.arange(4)[:, None], (1, 5))
    times: dict[str, list[float]] = {
        k: [] for k in ("predict", "predict_old", "decide", "decide_old")
    }
    rng = np.random.default_rng(0)
    shield.reset(seed=0)
    episodes = 1
    for _ in range(args.steps):
        for _ in range(3):
            for suffix in ("", "_old"):
                walls = inner._walls  # type: ignore[attr-defined]
                if suffix:
                    inner._walls = None  # type: ignore[attr-defined]
                start = time.perf_counter()
                inner.predict_signals(held)  # type: ignore[attr-defined]
                middle = time.perf_counter()
                shield.decide(1)
                end = time.perf_counter()
                inner._walls = walls  # type: ignore[attr-defined]
                times["predict" + suffix].append(middle - start)
                times["decide" + suffix].append(end - middle)
        action = 1 if rng.random() < 0.8 else int(rng.integers(4))
        _, _, terminated, truncated, _ = shield.step(action)
        if terminated or truncated:
            shield.reset(seed=episodes)
            episodes += 1
    median = {k: 1e6 * float(np.median(v)) for k, v in times.items()}
    result = {
        "command": f"python benchmarks/crowdnav_wall_prediction_cost.py --steps {args.steps}",
        "states": args.steps,
        "episodes": episodes,
        "load_average": os.getloadavg(),
        "median_us": median,
        "predict_ratio": median["predict"] / median["predict_old"],
        "decide_ratio": median["decide"] / median["decide_old"],
    }
    atomic_write("results/crowdnav_wall_prediction_cost.json", json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
