"""Ray's cost and speed-up for ``evoplan eval``: local processes against Ray tasks on this machine.

Three measurements, every run's records checked equal to the one-process run's (bar ``wall_s``):

- **start-up**: ``ray.init`` of a local Ray, then the first episode task (a worker process starts,
  imports evoplan-gym and builds the env), against the same episode in this process.
- **overhead per episode**: ``--tiny`` one-step CrowdNav episodes with one slot, Ray started and
  its worker warm (each side runs the episodes once untimed: the env caches per-layout fields).
  *Task*: the episodes through :class:`~evoplan_gym.eval.ray_backend.RayEpisodes` against the
  same calls in this process, (Ray - direct) / episodes: what a Ray task adds. *Run*: the same
  through ``run_eval`` with its record writer; there Ray overlaps the driver's per-record fsync
  with the next episode, which the one-process run does in series.
- **speed-up**: ``--episodes`` full CrowdNav val_unseen episodes (a stratified draw over all 60
  layouts) of ``--policy``, each configuration a fresh ``evoplan eval`` process timed end to end
  (imports, env build, Ray start-up and shutdown included): one local process, two local
  processes (``--workers 2``), Ray with 1 and 2 CPUs (``--backend ray --workers 1|2``).

Other sessions share the cores, so the file records the load average around each run. Writes
``results/eval_ray.json``.

Usage::

    PYTHONPATH=. python benchmarks/eval_ray.py                 # 24 crowdnav-expert episodes
    PYTHONPATH=. python benchmarks/eval_ray.py --episodes 60 --tiny 100
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import ray

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.eval.episodes import catalogue, select
from evoplan_gym.eval.policy import resolve_policy
from evoplan_gym.eval.ray_backend import RayEpisodes
from evoplan_gym.eval.records import read_records
from evoplan_gym.eval.runner import Condition, _run_episode, run_eval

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


def task_overhead(condition: Condition, episodes: int) -> dict[str, float]:
    """The episodes as calls in this process, then as Ray tasks (one slot), both warm."""
    env = condition.make_env()
    policy, _ = resolve_policy(condition.policy, env)
    tasks = [(ref, ref.index) for ref in select(catalogue(env), episodes=episodes)]
    walls = {}
    for name in ("direct", "ray"):
        pool = RayEpisodes(condition, address=None, workers=1) if name == "ray" else None
        for _ in range(2):  # the first pass fills the per-layout caches
            start = time.perf_counter()
            if pool is None:
                done = [_run_episode(env, policy, ref, seed, False) for ref, seed in tasks]
            else:
                done = list(pool.imap(tasks))
            walls[name] = time.perf_counter() - start
            assert len(done) == episodes
    return {
        "direct_wall_s": walls["direct"],
        "ray_wall_s": walls["ray"],
        "ray_task_overhead_ms": 1e3 * (walls["ray"] - walls["direct"]) / episodes,
    }


def timed_cli(policy: str, out: Path, episodes: int, *flags: str) -> dict[str, Any]:
    """A fresh ``evoplan eval`` process, timed from start to exit."""
    command = [sys.executable, "-m", "evoplan_gym.cli", "eval", "--env", "crowdnav"]
    command += ["--policy", policy, "--episodes", str(episodes), "--out", str(out), *flags]
    load = os.getloadavg()[0]
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True)
    wall = time.perf_counter() - start
    records = read_records(out)
    assert len(records) == episodes
    return {
        "flags": " ".join(flags),
        "wall_s": wall,
        "episode_wall_s_sum": sum(r["wall_s"] for r in records),
        "load_average_1min_before": load,
        "load_average_1min_after": os.getloadavg()[0],
        "records": records,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--policy", default="crowdnav-expert")
    parser.add_argument("--episodes", type=int, default=24, help="full episodes for speed-up")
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
        run_eval(tiny, tmp / "tiny_local_warm.jsonl", episodes=args.tiny, progress=False)
        local_tiny = timed_run(tiny, tmp / "tiny_local.jsonl", args.tiny)
        start = time.perf_counter()
        ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
        init_s = time.perf_counter() - start
        first = timed_run(tiny, tmp / "first.jsonl", 1, backend="ray")
        first_local = timed_run(tiny, tmp / "first_local.jsonl", 1)
        run_eval(
            tiny, tmp / "tiny_ray_warm.jsonl", episodes=args.tiny, backend="ray", progress=False
        )
        ray_tiny = timed_run(tiny, tmp / "tiny_ray.jsonl", args.tiny, backend="ray")
        task = task_overhead(tiny, args.tiny)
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
            "task": task,
            "run_local_wall_s": local_tiny["wall_s"],
            "run_ray_wall_s": ray_tiny["wall_s"],
            "run_ray_minus_local_per_episode_ms": 1e3
            * (ray_tiny["wall_s"] - local_tiny["wall_s"])
            / args.tiny,
            "load_average_1min": [local_tiny["load_average_1min_before"], os.getloadavg()[0]],
        }

        # --- speed-up on full episodes, end to end, each a fresh process
        runs = {
            "local_1_process": ("--workers", "1"),
            "local_2_processes": ("--workers", "2"),
            "ray_1_cpu": ("--backend", "ray", "--workers", "1"),
            "ray_2_cpus": ("--backend", "ray", "--workers", "2"),
        }
        timings: dict[str, Any] = {}
        for name, flags in runs.items():
            out = tmp / f"{name}.jsonl"
            timings[name] = timed_cli(args.policy, out, args.episodes, *flags)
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
    overhead = result["overhead"]
    print(
        f"ray.init {init_s:.1f} s, first episode task {first['wall_s']:.1f} s "
        f"(local {first_local['wall_s']:.2f} s); a Ray task adds "
        f"{task['ray_task_overhead_ms']:.1f} ms/episode; run_eval, Ray - local: "
        f"{overhead['run_ray_minus_local_per_episode_ms']:.1f} ms/episode"
    )
    for name, row in result["speedup"]["runs"].items():
        print(f"{name}: {row['wall_s']:.1f} s, x{row['speedup_over_1_process']:.2f}")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
