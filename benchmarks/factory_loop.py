"""Factory-v0 constrained execution loop: the mission table and the crowd-density sweep.

Runs ``evoplan loop-sweep`` three times (resumable: an interrupted run picks up where it stopped;
delete a records file to rerun it from scratch):

1. M1-M5 at 9-15 pedestrians (each seed draws its count from the range), seeds 0-9:
   ``results/factory_missions.{jsonl,md}``;
2. the same runs with the paper's min-robustness shield rule instead of the loop's clause-aware
   one: ``results/factory_missions_min.{jsonl,md}`` (the comparison behind the default);
3. M1-M5 at 0, 10, 20, 30, 40, 50 pedestrians, seeds 0-1:
   ``results/factory_density.{jsonl,md,png}`` (the four-panel figure).

Each mission also runs pedestrian-free (the time reference). Real-time factors are measured in
the same runs (simulated seconds per wall second: planning, grounding, checks and physics).

    nice -n 10 python benchmarks/factory_loop.py
"""

from __future__ import annotations

import sys

from evoplan_gym.cli import main

if __name__ == "__main__":
    missions = ["loop-sweep", "--pedestrians", "9-15", "--seeds", "10"]
    status = main([*missions, "--out", "results/factory_missions.jsonl"])
    status |= main(
        [*missions, "--shield-decision", "min", "--out", "results/factory_missions_min.jsonl"]
    )
    status |= main(
        [
            "loop-sweep",
            "--pedestrians",
            "0,10,20,30,40,50",
            "--seeds",
            "2",
            "--out",
            "results/factory_density.jsonl",
        ]
    )
    sys.exit(status)
