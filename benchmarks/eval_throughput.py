"""Throughput of ``evoplan eval`` on CrowdNav, against the 15-minute bar of issue 15.

The bar: 1,839 paired val_unseen episodes × 2 conditions (shield off, MPC shield) for one policy
in ≤ 15 minutes on 2 cores. On a machine shared with other sessions, wall time says more about
the neighbours than about us, so this measures **CPU seconds** (``time.process_time``) per
episode of each condition on a stratified subset (every layout), weights each layout's mean by
its share of the full split, and extrapolates to the full run on 2 cores (CPU time / 2, plus the
start-up of both runs): a clearly labelled estimate, with the load average it was measured at.
It also times what every ``evoplan eval`` start pays before its first episode: the env, the
episode list (catalogue and selection), the policy.

    python benchmarks/eval_throughput.py --policy crowdnav-ppo --subset val_unseen_60
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.eval.episodes import catalogue, select
from evoplan_gym.eval.policy import resolve_policy
from evoplan_gym.eval.runner import Condition, _run_episode
from evoplan_gym.eval.shield import shield_spec

BAR_S = 15 * 60
CORES = 2


def _cpu(call: Any) -> tuple[Any, float, float]:
    cpu, wall = time.process_time(), time.perf_counter()
    value = call()
    return value, time.process_time() - cpu, time.perf_counter() - wall


def measure(condition: Condition, subset: str) -> dict[str, Any]:
    """Start-up and per-episode CPU seconds of one condition on ``subset``."""
    env, env_cpu, _ = _cpu(condition.make_env)
    refs, list_cpu, list_wall = _cpu(lambda: select(catalogue(env), subset=subset))
    full, full_cpu, _ = _cpu(lambda: select(catalogue(env)))
    (policy, _), policy_cpu, _ = _cpu(lambda: resolve_policy(condition.policy, env))
    prior = condition.shield is not None and bool(condition.shield.alpha)
    per_layout: dict[str, list[float]] = defaultdict(list)
    steps = 0
    for ref in tqdm(refs, desc="shield" if condition.shield else "off", unit="ep"):
        result, cpu, _ = _cpu(lambda ref=ref: _run_episode(env, policy, ref, ref.index, prior))
        per_layout[ref.stratum].append(cpu)
        steps += result["metrics"]["steps"]
    env.close()
    share: dict[str, int] = defaultdict(int)
    for ref in full:
        share[ref.stratum] += 1
    full_cpu_s = sum(share[s] * float(np.mean(v)) for s, v in per_layout.items())
    missing = sorted(set(share) - set(per_layout))
    episodes = sum(len(v) for v in per_layout.values())
    return {
        "episodes": episodes,
        "steps": steps,
        "cpu_s": round(sum(map(sum, per_layout.values())), 2),
        "cpu_s_per_episode": round(sum(map(sum, per_layout.values())) / episodes, 4),
        "cpu_ms_per_step": round(1000 * sum(map(sum, per_layout.values())) / steps, 3),
        "start_cpu_s": {
            "env": round(env_cpu, 3),
            "episode_list": round(list_cpu, 3),
            "episode_list_wall_s": round(list_wall, 3),
            "episode_list_full_split": round(full_cpu, 3),
            "policy": round(policy_cpu, 3),
        },
        "full_split_episodes": len(full),
        "full_split_cpu_s_estimate": round(full_cpu_s, 1),
        "layouts_not_sampled": missing,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="crowdnav-ppo")
    parser.add_argument("--subset", default="val_unseen_60", help="a stratified shipped subset")
    parser.add_argument("--shield", default="crowdnav")
    parser.add_argument("--formula", default="crowdnav_pedestrian")
    parser.add_argument("--out", type=Path, default=Path("results/eval_throughput.json"))
    args = parser.parse_args()
    load_before = os.getloadavg()
    env = ("evoplan/CrowdNav-v0", {"split": "val_unseen"})
    spec = shield_spec(args.shield, formula=args.formula)
    conditions = {"off": Condition(*env, args.policy), "mpc": Condition(*env, args.policy, spec)}
    rows = {name: measure(condition, args.subset) for name, condition in conditions.items()}
    start = sum(
        sum(v for k, v in r["start_cpu_s"].items() if k != "episode_list_wall_s")
        for r in rows.values()
    )
    estimate = (sum(r["full_split_cpu_s_estimate"] for r in rows.values()) + start) / CORES
    report = {
        "what": (
            "CPU seconds per CrowdNav episode of `evoplan eval` (one process), measured on a "
            "stratified subset and extrapolated to the full val_unseen split (each layout's "
            "mean weighted by its episode count); the 2-core figure is an ESTIMATE (CPU time / 2 "
            "cores, no parallel overhead), not a timed run"
        ),
        "command": (
            f"python benchmarks/eval_throughput.py --policy {args.policy} --subset {args.subset} "
            f"--shield {args.shield} --formula {args.formula}"
        ),
        "policy": args.policy,
        "formula": args.formula,
        "subset": args.subset,
        "conditions": rows,
        "estimate_full_paired_run_2_cores_s": round(estimate, 1),
        "bar_s": BAR_S,
        "meets_bar_estimate": estimate <= BAR_S,
        "load_average_1m": {"before": load_before[0], "after": os.getloadavg()[0]},
        "cpu_count": os.cpu_count(),
    }
    atomic_write(args.out, json.dumps(report, indent=2) + "\n")
    print(json.dumps({k: report[k] for k in ("estimate_full_paired_run_2_cores_s", "bar_s")}))


if __name__ == "__main__":
    main()
