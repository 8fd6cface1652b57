"""Measured prediction error of the shipped predictors (issue 14): ``measure_prediction_error``.

CrowdNav-v0 and Driving-v0 with their analytic ``predict_signals``, and stock highway-fast-v0
through ``SnapshotPredictor`` + ``highway_signals`` (zero by construction), random plans of
K = 5 steps, episodes seeded 0 .. N-1 (default configs). Also runs ``check_signal_predictor`` on
``SnapshotPredictor(CrowdNav-v0)`` (the issue's bar; too slow for the test suite).

    nice -n 10 python benchmarks/predictors_error.py --highway-episodes 20

Writes ``results/predictors_error.json`` (quantiles per signal and step), ``.md`` (the tables)
and ``results/predictors_error_crowdnav.png`` (CrowdNav's errors against the horizon step).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict
from pathlib import Path

import gymnasium as gym
import highway_env  # noqa: F401 (registers the highway-env ids)

import evoplan_gym  # noqa: F401 (registers the evoplan ids)
from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.predictor import check_signal_predictor
from evoplan_gym.predictors import SnapshotPredictor, highway_signals, measure_prediction_error

HORIZON = 5


def main() -> None:
    """Measure every env's error, check the CrowdNav snapshot, write the three files."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--crowdnav-episodes", type=int, default=20)
    parser.add_argument("--driving-episodes", type=int, default=10)
    parser.add_argument("--highway-episodes", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("results/predictors_error.json"))
    args = parser.parse_args()
    runs = {
        "CrowdNav-v0 (analytic)": (gym.make("evoplan/CrowdNav-v0"), args.crowdnav_episodes),
        "Driving-v0 (analytic)": (gym.make("evoplan/Driving-v0"), args.driving_episodes),
        "highway-fast-v0 (SnapshotPredictor + highway_signals)": (
            SnapshotPredictor(gym.make("highway-fast-v0"), signals=highway_signals),
            args.highway_episodes,
        ),
    }
    reports = {}
    for label, (env, episodes) in runs.items():
        reports[label] = measure_prediction_error(env, episodes=episodes, horizon=HORIZON)
    start = time.perf_counter()
    check_signal_predictor(SnapshotPredictor(gym.make("evoplan/CrowdNav-v0")), horizon=1)
    check_s = time.perf_counter() - start
    result = {
        "horizon": HORIZON,
        "plans": "random actions (policy=None), blocks of K steps",
        "envs": {label: asdict(report) for label, report in reports.items()},
        "check_signal_predictor_snapshot_crowdnav": {"passed": True, "seconds": check_s},
    }
    atomic_write(args.out, json.dumps(result, indent=2) + "\n")
    tables = [
        f"## {label}, {report.episodes} episodes, predictions per step {report.samples}\n\n"
        f"Absolute error |predicted - stepped|, median/90%/99%, per horizon step k.\n\n"
        f"{report.table()}\n"
        for label, report in reports.items()
    ]
    atomic_write(args.out.with_suffix(".md"), "# Prediction error\n\n" + "\n".join(tables))
    reports["CrowdNav-v0 (analytic)"].plot(
        args.out.with_name("predictors_error_crowdnav.png"),
        title="CrowdNav-v0 analytic predictor: |error| vs horizon step",
    )
    print("\n".join(tables))


if __name__ == "__main__":
    main()
