"""CrowdNav-v0 reset cost on the train split (what PPO pays every 40-90 steps), before and after
compiling the geodesic wavefront, in one run.

Resets ``--episodes`` train episodes spread over the split (every N-th id, each goal's field
computed afresh: the env's field cache holds 64 goals and the split has 3,000), first with the
previous vectorised numpy wavefront (``tests/helpers/wavefront_reference.py``, patched in), then
with the compiled one, and checks that both give every episode the same first observation bit
for bit. Writes the medians to ``results/policies_crowdnav_resets.json``.

Usage::

    python benchmarks/policies_crowdnav_resets.py --episodes 300
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.envs.crowdnav import env as env_module
from evoplan_gym.envs.crowdnav import navgrid
from evoplan_gym.envs.crowdnav.env import CrowdNavEnv

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.helpers import wavefront_reference


def resets(env: CrowdNavEnv, ids: list[str]) -> tuple[list[float], list[float], list[np.ndarray]]:
    """Wall and CPU seconds of each reset (this process's CPU time: on a shared machine the wall
    clock also counts waiting for a core), and the first observations."""
    env_module._distance_field.cache_clear()
    env_module._resized_humans.cache_clear()
    times, cpu, observations = [], [], []
    for episode_id in ids:
        start, start_cpu = time.perf_counter(), time.process_time()
        obs, _ = env.reset(options={"episode_id": episode_id})
        times.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
        observations.append(obs)
    return times, cpu, observations


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--out", default="results/policies_crowdnav_resets.json")
    args = parser.parse_args()
    env = CrowdNavEnv(config={"split": "train"})
    ids = list(env.episodes.ids[:: len(env.episodes.ids) // args.episodes][: args.episodes])
    resets(env, ids)  # warm: layouts (cached per layout), numba compilation
    compiled = (navgrid._wavefront, navgrid._extend)
    navgrid._wavefront = wavefront_reference._wavefront
    navgrid._extend = wavefront_reference._extend
    before, before_cpu, first_before = resets(env, ids)
    navgrid._wavefront, navgrid._extend = compiled
    after, after_cpu, first_after = resets(env, ids)
    same = all(np.array_equal(a, b) for a, b in zip(first_before, first_after, strict=True))
    # 30 humans (most episodes gain humans: resize_humans draws them), fields not cached
    crowded = CrowdNavEnv(config={"split": "train", "num_humans": 30})
    resets(crowded, ids[:20])  # warm
    _, crowded_cpu, _ = resets(crowded, ids)
    result = {
        "episodes": len(ids),
        "median_reset_ms_numpy_wavefront": float(np.median(before) * 1e3),
        "median_reset_ms_compiled": float(np.median(after) * 1e3),
        "speedup": float(np.median(before) / np.median(after)),
        "median_reset_cpu_ms_numpy_wavefront": float(np.median(before_cpu) * 1e3),
        "median_reset_cpu_ms_compiled": float(np.median(after_cpu) * 1e3),
        "median_reset_cpu_ms_30_humans": float(np.median(crowded_cpu) * 1e3),
        "load_average_1min": os.getloadavg()[0],
        "same_first_observations": same,
    }
    print(json.dumps(result, indent=1))
    atomic_write(args.out, json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
