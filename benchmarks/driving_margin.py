"""The conformal margin q of a Driving shield file, calibrated on the lapse driver's train routes.

``calibrate_shield``'s quantity for Driving-v0, both layouts pooled: at every decision of the
lapse driver under the MPC shield (alpha 0), the optimism of the executed plan's predicted
robustness over what the next K decisions realised, counted only where that K-step plan was
then actually followed. With ``continuation: safe`` a plan is the keyword then
EMERGENCY_STOP x (K - 1), so it is followed only when the car really stops next: n is small,
and this script reports it with q at delta 0.05 and 0.1 (inf when n is too small for delta).

    python benchmarks/driving_margin.py --routes 20 --config configs/shield/driving.yaml

Writes ``results/driving_margin.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

# benchmarks/ is on sys.path when this script runs: one definition of the calibration loop
from shield_driving import calibrate

from evoplan_gym.atomic_io import atomic_write


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--routes", type=int, default=20, help="train routes per layout")
    parser.add_argument("--config", default="configs/shield/driving.yaml")
    parser.add_argument("--out", type=Path, default=Path("results/driving_margin.json"))
    args = parser.parse_args()
    start = time.perf_counter()
    result = {
        "config": args.config,
        **calibrate(args.routes, args.config),
        "wall_s": round(time.perf_counter() - start, 1),
        "load_1min": os.getloadavg()[0],
        "command": f"python benchmarks/driving_margin.py --routes {args.routes} "
        f"--config {args.config}",
    }
    atomic_write(args.out, json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
