"""Driving-v0 speed bars in one run, printed as ratios against baselines measured alongside.

1. lights overhead: single intersection with lights and scoring on vs the same config with both
   off (bar: overhead <= 10%);
2. grid vs single: the 2 x 2 grid's decisions/s over the single intersection's (bar: >= 0.7x);
3. fast config (5 Hz, 5 ticks per decision, <= 15 vehicles): decisions/s (bar: >= 60/s);
plus stock highway-env ``intersection-v0`` at 10 ticks per decision, for reference.

Env-only time: only ``step()`` is timed, over a fixed keyword cycle on the eval routes (each
route restarted when it ends), with ``terminate_on_collision`` off so routes run their length.

    python benchmarks/driving_steps.py [--decisions 400] [--repeats 3]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401  (registers intersection-v0)

import evoplan_gym  # noqa: F401  (registers Driving-v0)

_CYCLE = (0, 1, 1, 0, 1, 2, 1, 1)  # ACCELERATE, COAST, BRAKE: a plausible keyword mix


@dataclass(frozen=True)
class Args:
    decisions: int = 400  # timed decisions per config and repeat
    repeats: int = 3  # best of this many (the machine is shared)


def decisions_per_s(env_id: str, decisions: int, **make: Any) -> float:
    """Decisions per second of ``env_id``, timing only ``step()``."""
    env = gym.make(env_id, **make)
    env.reset(seed=0)
    elapsed, route = 0.0, 0
    for t in range(decisions):
        start = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(_CYCLE[t % len(_CYCLE)])
        elapsed += time.perf_counter() - start
        if terminated or truncated:
            route += 1
            options = {"route_id": route % 40} if env_id.startswith("evoplan") else None
            env.reset(seed=route, options=options)
    env.close()
    return decisions / elapsed


def best(repeats: int, env_id: str, decisions: int, **make: Any) -> float:
    """The best of ``repeats`` measurements (least disturbed by other load)."""
    return max(decisions_per_s(env_id, decisions, **make) for _ in range(repeats))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--decisions", type=int, default=Args.decisions)
    parser.add_argument("--repeats", type=int, default=Args.repeats)
    args = Args(**vars(parser.parse_args()))
    driving = "evoplan/Driving-v0"
    base = {"split": "eval", "terminate_on_collision": False}
    single = {**base, "layout": "single"}
    n, r = args.decisions, args.repeats
    stock = best(
        r,
        "intersection-v0",
        n,
        config={"simulation_frequency": 10, "policy_frequency": 1, "duration": 10_000},
    )
    lights_on = best(r, driving, n, config=single)
    lights_off = best(r, driving, n, config={**single, "traffic_lights": False, "scoring": False})
    grid = best(r, driving, n, config={**base, "layout": "grid"})
    fast_config = {**base, "simulation_frequency": 5, "decision_period": 5, "max_vehicles": 15}
    fast_grid = best(r, driving, n, config=fast_config)
    fast_single = best(r, driving, n, config={**fast_config, "layout": "single"})
    overhead = lights_off / lights_on - 1.0
    print(f"stock intersection-v0, 10 ticks/decision: {stock:6.1f} decisions/s (reference)")
    print(f"single, lights+scoring on:  {lights_on:6.1f} decisions/s")
    print(f"single, lights+scoring off: {lights_off:6.1f} decisions/s")
    print(f"  lights overhead: {100 * overhead:+.1f}%  (bar <= 10%)")
    print(f"grid, lights on:            {grid:6.1f} decisions/s")
    print(f"  grid / single: {grid / lights_on:.2f}x  (bar >= 0.7x)")
    print(f"fast (5 Hz, 5 ticks, <=15 vehicles), grid:   {fast_grid:6.1f} decisions/s (bar >= 60)")
    print(f"fast (5 Hz, 5 ticks, <=15 vehicles), single: {fast_single:6.1f} decisions/s")
    print(f"  single / stock intersection-v0: {lights_on / stock:.2f}x")


if __name__ == "__main__":
    main()
