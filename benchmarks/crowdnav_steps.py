"""CrowdNav-v0 speed: env steps/s against the bare physics it runs, in one process.

Prints, for one val_unseen world with ``--humans`` humans and 32 rays:

- env steps/s (random actions, resets included), and microseconds per step;
- the bare ``pymunk.Space.step`` cost of that same world times the sub-steps per env step, i.e.
  the floor any pymunk crowd env pays, and the env's cost as a multiple of it;
- the social-force, ray and signal costs per call, so a regression points at its part;
- the predictive model: 4 action sequences x K=5 steps, all signals (the shield's query).

Usage::

    python benchmarks/crowdnav_steps.py [--humans 30] [--steps 5000]
"""

from __future__ import annotations

import argparse
import time
import timeit

import gymnasium as gym
import numpy as np

import evoplan_gym  # noqa: F401  (registers the env ids)
from evoplan_gym.envs.crowdnav.env import CrowdNavEnv


def per_call_us(fn, number: int) -> float:  # type: ignore[no-untyped-def]
    """Best of 5 repeats, microseconds per call (the minimum is the least noisy estimate)."""
    return min(timeit.repeat(fn, number=number, repeat=5)) / number * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--humans", type=int, default=30, help="humans in the world (0-50)")
    parser.add_argument("--steps", type=int, default=5000, help="env steps to time")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    config = {"split": "val_unseen", "num_humans": args.humans, "max_episode_steps": 500}
    env = gym.make("evoplan/CrowdNav-v0", config=config)
    base: CrowdNavEnv = env.unwrapped  # type: ignore[assignment]
    rng = np.random.default_rng(args.seed)
    env.reset(seed=args.seed)
    actions = rng.choice(4, size=args.steps, p=[0.1, 0.6, 0.15, 0.15])
    # wall clock and this process's CPU time (on a shared machine the latter is what the env
    # costs; the former also counts waiting for a core)
    stepping = resetting = stepping_cpu = resetting_cpu = 0.0
    resets = 0
    for action in actions:
        start, start_cpu = time.perf_counter(), time.process_time()
        _, _, terminated, truncated, _ = env.step(int(action))
        stepping += time.perf_counter() - start
        stepping_cpu += time.process_time() - start_cpu
        if terminated or truncated:
            start, start_cpu = time.perf_counter(), time.process_time()
            env.reset()
            resetting += time.perf_counter() - start
            resetting_cpu += time.process_time() - start_cpu
            resets += 1
    env_us = stepping / args.steps * 1e6
    with_resets_us = (stepping + resetting) / args.steps * 1e6
    ratio_cpu = stepping_cpu / (stepping_cpu + resetting_cpu)

    env.reset(seed=args.seed)
    space, substeps, dt = base.space, base.limits.substeps, base.limits.dt
    physics_us = per_call_us(lambda: space.step(dt), 2000) * substeps
    bodies = base.bodies
    humans = bodies[:-1]
    social_us = per_call_us(
        lambda: base.crowd.desired_velocities(
            humans[:, :2], humans[:, 2:], bodies[-1:, :2], bodies[-1:, 2:], 0.25
        ),
        2000,
    )
    pos, yaw = base.robot_position(), float(base.state.yaw[0])
    rays_us = per_call_us(
        lambda: base.scene.rays(pos, yaw, humans[:, :2], base.humans_radius), 2000
    )
    zero = np.zeros(1)
    signals_us = per_call_us(lambda: base._signals(zero, zero, zero), 2000)
    menu = np.array([[a] * 5 for a in range(4)])
    predict_us = per_call_us(lambda: base.predict_signals(menu), 1000)

    print(
        f"CrowdNav-v0, {args.humans} humans, {base.config.sensing.num_rays} rays, "
        f"{len(base.layout.segments)} wall segments, {substeps} sub-steps of {dt * 1e3:.1f} ms"
    )
    print(f"  env.step:          {1e6 / env_us:8.0f} steps/s   ({env_us:6.1f} us/step)")
    print(
        f"  with resets:       {1e6 / with_resets_us:8.0f} steps/s   ({resets} resets, "
        f"{resetting / max(resets, 1) * 1e3:.1f} ms each; {env_us / with_resets_us:.2f}x the "
        f"step-only rate)"
    )
    print(
        f"  in CPU time:       {ratio_cpu:.2f}x the step-only rate with resets   "
        f"({stepping_cpu / args.steps * 1e6:.1f} us/step, "
        f"{resetting_cpu / max(resets, 1) * 1e3:.1f} ms/reset)"
    )
    print(
        f"  bare pymunk:       {1e6 / physics_us:8.0f} steps/s   ({physics_us:6.1f} us = "
        f"Space.step x {substeps}); env / physics = {env_us / physics_us:.2f}x"
    )
    print(
        f"  social force:      {social_us:6.1f} us/call   rays: {rays_us:6.1f} us   "
        f"signals: {signals_us:6.1f} us"
    )
    print(
        f"  predict_signals:   {predict_us:6.1f} us  (4 sequences x K=5, all "
        f"{len(base.signal_names)} signals; target <= 150 us)"
    )


if __name__ == "__main__":
    main()
