"""Corpus statistics the Mining section quotes for its missed bars (no mining, seconds to run).

* CrowdNav: how close the demonstrator came to a person overall and with at most 2 people near
  (the ``density_mismatch`` window), and in front at cruising speed (``close_pass``).
* Driving: the demonstrator's speed within 2 m of a stop line with the light ahead red.

Writes ``results/mining_corpus_stats.json`` (atomically).

Usage::

    python benchmarks/mining_corpus_stats.py
"""

from __future__ import annotations

import json

import numpy as np

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.mining import Demonstrations


def main() -> None:
    crowd = Demonstrations.load("results/mining_demos/crowdnav_train.npz")
    c = {name: crowd.signals[name][crowd.valid] for name in crowd.names}
    sparse = c["crowd_count"] <= 2
    cruising = c["speed"] >= 0.7 * c["speed"].max()
    drive = Demonstrations.load("results/mining_demos/driving_train.npz")
    d = {name: drive.signals[name][drive.valid] for name in drive.names}
    near_red = (d["light_red_ahead"] > 0.5) & (d["red_stop_margin"] < 2.0)
    payload = {
        "crowdnav": {
            "corpus": "results/mining_demos/crowdnav_train.npz",
            "min_ped_clearance_m": float(c["ped_clearance"].min()),
            "min_ped_clearance_with_at_most_2_near_m": float(c["ped_clearance"][sparse].min()),
            "min_front_ped_clearance_at_cruising_speed_m": float(
                c["front_ped_clearance"][cruising].min()
            ),
            "ped_clearance_spread_m": float(np.ptp(c["ped_clearance"])),
        },
        "driving": {
            "corpus": "results/mining_demos/driving_train.npz",
            "ticks_within_2m_of_a_red_line": int(near_red.sum()),
            "speed_there_quantiles": {
                q: float(np.quantile(d["speed"][near_red], float(q)))
                for q in ("0.5", "0.99", "1.0")
            },
        },
        "command": "python benchmarks/mining_corpus_stats.py",
    }
    atomic_write("results/mining_corpus_stats.json", json.dumps(payload, indent=2) + "\n")
    print(json.dumps(payload, indent=2))


if __name__ == "__main__":
    main()
