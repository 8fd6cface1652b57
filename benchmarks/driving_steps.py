"""Driving-v0 speed bars in one run, printed as ratios against baselines measured alongside.

1. lights overhead: single intersection with lights and scoring on vs the same config with both
   off (bar: overhead <= 10%). Lights change the traffic (NPCs queue at reds, and replacements
   then draw the env's RNG differently), so two runs on the same routes and seeds simulate
   different vehicles: their decisions/s swings either way, and their cost per vehicle-tick
   (step time / ((NPCs + ego) x ticks), printed too) is biased, as part of a tick's cost does
   not grow with the vehicles. **The bar's figure holds traffic exactly equal**: within the
   lights-on run it times the code that lights and scoring add (``TrafficLights.update``,
   ``DrivingEnv._score_tick``, which runs the scoring module's ``InfractionMonitor``) and
   reports it over the rest of the step time, which is what the same run costs with them off
   (the light signals and the stop-line obstacles in the neighbour search, a few microseconds
   a tick, are left in the rest);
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
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401  (registers intersection-v0)

import evoplan_gym  # noqa: F401  (registers Driving-v0)
from evoplan_gym.envs.driving.env import DrivingEnv
from evoplan_gym.envs.driving.lights import TrafficLights

_CYCLE = (0, 1, 1, 0, 1, 2, 1, 1)  # ACCELERATE, COAST, BRAKE: a plausible keyword mix


@dataclass(frozen=True)
class Args:
    decisions: int = 400  # timed decisions per config and repeat
    repeats: int = 3  # best of this many (the machine is shared)


@dataclass(frozen=True)
class Rate:
    """Throughput of one run: decisions/s and vehicle-ticks/s (vehicles incl. the ego)."""

    decisions: float
    vehicle_ticks: float
    lights_share: float = 0.0  # time in lights and scoring code / the rest of the step time


@contextmanager
def timing_lights_and_scoring() -> Iterator[list[float]]:
    """Accumulate the time (s) spent in the lights' and scoring's per-tick methods."""
    spent = [0.0]
    patched = [(TrafficLights, "update"), (DrivingEnv, "_score_tick")]
    originals = [getattr(cls, name) for cls, name in patched]

    def timed(method: Callable[..., Any]) -> Callable[..., Any]:
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return method(*args, **kwargs)
            finally:
                spent[0] += time.perf_counter() - start

        return wrapper

    for (cls, name), original in zip(patched, originals, strict=True):
        setattr(cls, name, timed(original))
    try:
        yield spent
    finally:
        for (cls, name), original in zip(patched, originals, strict=True):
            setattr(cls, name, original)


def measure(env_id: str, decisions: int, **make: Any) -> Rate:
    """Throughput of ``env_id``, timing only ``step()``; a step's vehicle-ticks are its ticks
    times the mean of the vehicle counts before and after it (counted outside the timing)."""
    env = gym.make(env_id, **make)
    env.reset(seed=0)
    base = env.unwrapped
    elapsed, route, vehicle_ticks = 0.0, 0, 0.0
    for t in range(decisions):
        before, time_before = len(base.road.vehicles), base.time
        start = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(_CYCLE[t % len(_CYCLE)])
        elapsed += time.perf_counter() - start
        if hasattr(base, "geometry"):  # Driving-v0: a step may end early
            ticks = round((base.time - time_before) / base.dt)
        else:
            ticks = base.config["simulation_frequency"] // base.config["policy_frequency"]
        vehicle_ticks += ticks * (before + len(base.road.vehicles)) / 2
        if terminated or truncated:
            route += 1
            options = {"route_id": route % 40} if env_id.startswith("evoplan") else None
            env.reset(seed=route, options=options)
    env.close()
    return Rate(decisions / elapsed, vehicle_ticks / elapsed)


def best(repeats: int, env_id: str, decisions: int, **make: Any) -> Rate:
    """The best of ``repeats`` measurements of each rate (least disturbed by other load)."""
    rates = [measure(env_id, decisions, **make) for _ in range(repeats)]
    return Rate(max(r.decisions for r in rates), max(r.vehicle_ticks for r in rates))


def lights_share(repeats: int, decisions: int, **make: Any) -> float:
    """The least, over ``repeats`` runs, of the time in lights and scoring code over the rest
    of ``step()`` time, both from the same run (so on the same traffic)."""
    shares = []
    for _ in range(repeats):
        with timing_lights_and_scoring() as spent:
            rate = measure("evoplan/Driving-v0", decisions, **make)
        step_s = decisions / rate.decisions
        shares.append(spent[0] / (step_s - spent[0]))
    return min(shares)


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
    share = lights_share(r, n, config=single)
    lights_off = best(r, driving, n, config={**single, "traffic_lights": False, "scoring": False})
    grid = best(r, driving, n, config={**base, "layout": "grid"})
    fast_config = {**base, "simulation_frequency": 5, "decision_period": 5, "max_vehicles": 15}
    fast_grid = best(r, driving, n, config=fast_config)
    fast_single = best(r, driving, n, config={**fast_config, "layout": "single"})
    print(
        f"stock intersection-v0, 10 ticks/decision: {stock.decisions:6.1f} decisions/s (reference)"
    )
    for label, rate in (("on: ", lights_on), ("off:", lights_off)):
        print(
            f"single, lights+scoring {label} {rate.decisions:6.1f} decisions/s, "
            f"{rate.vehicle_ticks:7.0f} vehicle-ticks/s ({1e6 / rate.vehicle_ticks:5.1f} us each)"
        )
    per_tick = lights_off.vehicle_ticks / lights_on.vehicle_ticks - 1.0
    per_decision = lights_off.decisions / lights_on.decisions - 1.0
    print(f"  lights overhead, same traffic:    {100 * share:+.1f}%  (the bar's figure, <= 10%)")
    print(f"  lights overhead per vehicle-tick: {100 * per_tick:+.1f}%  (biased, traffic differs)")
    print(f"  lights overhead per decision:     {100 * per_decision:+.1f}%  (traffic differs)")
    print(f"grid, lights on:            {grid.decisions:6.1f} decisions/s")
    print(f"  grid / single: {grid.decisions / lights_on.decisions:.2f}x  (bar >= 0.7x)")
    for label, rate in (("grid:  ", fast_grid), ("single:", fast_single)):
        print(f"fast (5 Hz, 5 ticks, <=15 vehicles), {label} {rate.decisions:6.1f} decisions/s")
    print("  (fast bar >= 60 decisions/s)")
    print(f"  single / stock intersection-v0: {lights_on.decisions / stock.decisions:.2f}x")


if __name__ == "__main__":
    main()
