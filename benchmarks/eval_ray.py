"""Ray's cost and speed-up for ``evoplan eval``: local processes against Ray tasks on this machine.

Three measurements, every run's records checked equal to the one-process run's (bar ``wall_s``):

- **start-up**: ``ray.init`` of a local Ray, then the first episode task (a worker process starts,
  imports evoplan-gym and builds the env), against the same episode in this process.
- **overhead per episode**: ``--tiny`` one-step CrowdNav episodes with one slot, Ray started and
  its worker warm, against one local process: (Ray wall - local wall) / episodes.
- **speed-up**: ``--episodes`` full CrowdNav val_unseen episodes (a stratified draw over all 60
  layouts) of ``--policy``, end to end as ``evoplan eval`` runs them (env build, Ray start-up and
  shutdown included): one local process, two local processes (``--workers 2``), Ray with 1 and
  2 CPUs.

Other sessions share the cores, so the file records the load average around each run. Writes
``results/eval_ray.json``.

Usage::

    PYTHONPATH=. python benchmarks/eval_ray.py                 # 40 crowdnav-expert episodes
    PYTHONPATH=. python benchmarks/eval_ray.py --episodes 20 --tiny 100
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import ray

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.eval.records import read_records
from evoplan_gym.eval.runner import Condition, run_eval

OUT = Path("results/eval_ray.json")


def _stable(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in records]


def timed_run(condition: Condition, out: Path, episodes: int, **kwargs: Any) -> dict[str, Any]:
    """One ``run_eval`` into a fresh file: wall time, load, and the records."""
    load = os.getloadavg()[0]
    start = time.perf_counter()
    result = run_eval(condition, out, episodes=episodes, progress=False, **kwargs)
    wall = time.perf_counter() - start
    assert result.ran == episodes, result
    return {
        "wall_s": wall,
        "episode_wall_s_sum": sum(r["wall_s"] for r in result.records),
        "load_average_1min_before": load,
        "load_average_1min_after": os.getloadavg()[0],
        "records": read_records(out),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--policy", default="crowdnav-expert")
    parser.add_argument("--episodes", type=int, default=40, help="full episodes for speed-up")
    parser.add_argument("--tiny", type=int, default=200, help="one-step episodes for overhead")
    args = parser.parse_args()
    full = Condition("evoplan/CrowdNav-v0", {"split": "val_unseen"}, args.policy)
    tiny = Condition(
        "evoplan/CrowdNav-v0", {"split": "val_unseen", "max_episode_steps": 1}, args.policy
    )
    result: dict[str, Any] = {
        "command": "PYTHONPATH=. python benchmarks/eval_ray.py "
        f"--policy {args.policy} --episodes {args.episodes} --tiny {args.tiny}",
        "ray_version": ray.__version__,
        "cpu_count": os.cpu_count(),
        "policy": args.policy,
    }
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        # Warm the numba cache and the OS file cache, so no run pays a compilation.
        run_eval(full, tmp / "warm.jsonl", episodes=2, progress=False)

        # --- start-up, then the per-episode overhead on the same warm Ray
        local_tiny = timed_run(tiny, tmp / "tiny_local.jsonl", args.tiny)
        start = time.perf_counter()
        ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
        init_s = time.perf_counter() - start
        first = timed_run(tiny, tmp / "first.jsonl", 1, backend="ray")
        first_local = timed_run(tiny, tmp / "first_local.jsonl", 1)
        ray_tiny = timed_run(tiny, tmp / "tiny_ray.jsonl", args.tiny, backend="ray")
        ray.shutdown()
        assert _stable(ray_tiny["records"]) == _stable(local_tiny["records"])
        result["startup"] = {
            "ray_init_s": init_s,
            "first_episode_ray_s": first["wall_s"],
            "first_episode_local_s": first_local["wall_s"],
        }
        result["overhead"] = {
            "episodes": args.tiny,
            "steps_per_episode": 1,
            "local_wall_s": local_tiny["wall_s"],
            "ray_wall_s": ray_tiny["wall_s"],
            "ray_overhead_per_episode_ms": 1e3
            * (ray_tiny["wall_s"] - local_tiny["wall_s"])
            / args.tiny,
            "load_average_1min": [local_tiny["load_average_1min_before"], os.getloadavg()[0]],
        }

        # --- speed-up on full episodes, end to end
        runs = {
            "local_1_process": {"workers": 1},
            "local_2_processes": {"workers": 2},
            "ray_1_cpu": {"backend": "ray", "workers": 1},
            "ray_2_cpus": {"backend": "ray", "workers": 2},
        }
        timings: dict[str, Any] = {}
        for name, kwargs in runs.items():
            timings[name] = timed_run(full, tmp / f"{name}.jsonl", args.episodes, **kwargs)
            print(f"{name}: {timings[name]['wall_s']:.1f} s")
        reference = _stable(timings["local_1_process"]["records"])
        assert all(_stable(t["records"]) == reference for t in timings.values())
        base = timings["local_1_process"]["wall_s"]
        result["speedup"] = {
            "episodes": args.episodes,
            "env_config": dict(full.env_config),
            "records_identical": True,
            "runs": {
                name: {
                    **{k: v for k, v in t.items() if k != "records"},
                    "speedup_over_1_process": base / t["wall_s"],
                }
                for name, t in timings.items()
            },
        }
    atomic_write(OUT, json.dumps(result, indent=2) + "\n")
    overhead = result["overhead"]["ray_overhead_per_episode_ms"]
    print(
        f"ray.init {init_s:.1f} s, first episode task {first['wall_s']:.1f} s "
        f"(local {first_local['wall_s']:.2f} s); overhead {overhead:.1f} ms/episode"
    )
    for name, row in result["speedup"]["runs"].items():
        print(f"{name}: {row['wall_s']:.1f} s, x{row['speedup_over_1_process']:.2f}")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
