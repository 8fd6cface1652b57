"""Driving-v0 driver bars on the 40 eval routes: the expert's success rate, the lapse driver's
collisions and red-light runs (bars: expert >= 90% success; lapse >= 10 collisions and >= 10
red-light runs at its default rates).

    python benchmarks/driving_drivers.py [--layout grid|single] [--routes 40]
"""

from __future__ import annotations

import argparse

import gymnasium as gym

import evoplan_gym  # noqa: F401  (registers Driving-v0)
from evoplan_gym.policies.driving_drivers import ExpertDriver, LapseDriver, drive_routes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layout", choices=("grid", "single"), default="grid")
    parser.add_argument("--routes", type=int, default=40)
    args = parser.parse_args()
    env = gym.make("evoplan/Driving-v0", config={"layout": args.layout, "split": "eval"})
    for name, driver in (("expert", ExpertDriver(env)), ("lapse", LapseDriver())):
        results = drive_routes(env, driver, args.routes)
        infractions = results.infractions
        counted = {k: v for k, v in infractions.items() if v}
        print(
            f"{args.layout} {name}: success {results.successes}/{args.routes} "
            f"({100 * results.successes / args.routes:.0f}%), mean Driving Score "
            f"{results.mean_score:.1f}, collisions {infractions['collisions_vehicle']}, red lights "
            f"{infractions['red_light']}, all infractions {counted}"
        )


if __name__ == "__main__":
    main()
