"""LearnedPredictor on CrowdNav-v0 against the env's analytic predictor (issue 14, partial).

Fits ``fit_signal_model`` on random-plan rollouts of the *train* split (episodes seeded
0 .. N-1), then measures both predictors with ``measure_prediction_error`` on the same
``val_unseen`` episodes (seeds 10,000 .. 10,000 + M - 1, random plans, K = 5).

    nice -n 10 python benchmarks/predictors_learned.py --train-episodes 200 --eval-episodes 40

Writes ``results/predictors_learned.json``. It does not run the issue's shielded
forward-greedy CT evaluation.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym

import evoplan_gym  # noqa: F401 (registers the envs)
from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.predictors import LearnedPredictor, fit_signal_model, measure_prediction_error

HORIZON = 5
SIGNALS = ("ped_clearance", "min_clearance", "speed")


def main() -> None:
    """Fit on train, compare held-out errors on val_unseen, write the summary."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--train-episodes", type=int, default=200)
    parser.add_argument("--eval-episodes", type=int, default=40)
    parser.add_argument("--epochs", type=int, default=500)
    parser.add_argument("--out", type=Path, default=Path("results/predictors_learned.json"))
    args = parser.parse_args()
    train = gym.make("evoplan/CrowdNav-v0", config={"split": "train"})
    names = tuple(train.unwrapped.signal_names)  # type: ignore[attr-defined]
    start = time.perf_counter()
    model, held_out = fit_signal_model(
        train,
        signal_names=names,
        safe_action=int(train.unwrapped.safe_action),  # type: ignore[attr-defined]
        episodes=args.train_episodes,
        horizon=HORIZON,
        epochs=args.epochs,
    )
    fit_s = time.perf_counter() - start

    def val() -> gym.Env:  # type: ignore[type-arg]
        return gym.make("evoplan/CrowdNav-v0", config={"split": "val_unseen"})

    common = {"episodes": args.eval_episodes, "horizon": HORIZON, "seed": 10_000}
    learned = measure_prediction_error(LearnedPredictor(val(), model), **common)
    analytic = measure_prediction_error(val(), **common)
    result = {
        "train_episodes": args.train_episodes,
        "epochs": args.epochs,
        "fit_seconds": fit_s,
        "eval": f"val_unseen, seeds 10000..{10_000 + args.eval_episodes - 1}, random plans",
        "median_abs_error_by_step": {
            name: {
                "learned": learned.quantiles[name][0],
                "analytic": analytic.quantiles[name][0],
            }
            for name in SIGNALS
        },
        "p90_abs_error_by_step": {
            name: {
                "learned": learned.quantiles[name][1],
                "analytic": analytic.quantiles[name][1],
            }
            for name in SIGNALS
        },
        "fit_held_out_median_train_split": {name: held_out[name] for name in SIGNALS},
    }
    atomic_write(args.out, json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
