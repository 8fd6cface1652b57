"""Driving-v0 driver bars on the 40 eval routes: the expert's success rate, the lapse driver's
collisions and red-light runs (bars: expert >= 90% success; lapse >= 10 collisions and >= 10
red-light runs at its default rates).

    python benchmarks/driving_drivers.py [--layout grid|single] [--routes 40]
"""

from __future__ import annotations

import argparse
from collections import Counter
from typing import Any

import gymnasium as gym

import evoplan_gym  # noqa: F401  (registers Driving-v0)
from evoplan_gym.envs.driving_scoring import INFRACTIONS
from evoplan_gym.policies.driving_drivers import ExpertDriver, LapseDriver


def evaluate(env: gym.Env[Any, Any], driver: Any, routes: int) -> tuple[int, Counter[str], float]:
    """Successes, summed infraction counts and mean Driving Score over routes 0..routes-1."""
    successes, infractions, score = 0, Counter[str](), 0.0
    for route_id in range(routes):
        obs, info = env.reset(seed=route_id, options={"route_id": route_id})
        driver.reset(seed=route_id)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(driver(obs, info))
            done = terminated or truncated
        metrics = info["episode_metrics"]
        successes += int(metrics["success"])
        score += metrics["score_composed"]
        infractions.update({name: int(metrics[name]) for name in INFRACTIONS})
    return successes, infractions, score / routes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layout", choices=("grid", "single"), default="grid")
    parser.add_argument("--routes", type=int, default=40)
    args = parser.parse_args()
    env = gym.make("evoplan/Driving-v0", config={"layout": args.layout, "split": "eval"})
    for name, driver in (("expert", ExpertDriver(env)), ("lapse", LapseDriver())):
        successes, infractions, score = evaluate(env, driver, args.routes)
        counted = {k: v for k, v in infractions.items() if v}
        print(
            f"{args.layout} {name}: success {successes}/{args.routes} "
            f"({100 * successes / args.routes:.0f}%), mean Driving Score {score:.1f}, "
            f"collisions {infractions['collisions_vehicle']}, red lights "
            f"{infractions['red_light']}, all infractions {counted}"
        )


if __name__ == "__main__":
    main()
