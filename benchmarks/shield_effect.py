"""What the shield changes on CrowdNav-v0 val_unseen: collisions, CT and success, paired by episode.

Two experiments, both with ``configs/formulas/paper_scand.stl``:

- ``effect``: a forward-biased policy (FORWARD 80% of steps, else a uniform action) with 20
  humans and no imminence gate, MPC shield vs none; counts collisions whose cause is not
  ``human_into_static`` (the bar: the shield at most halves them).
- ``paired``: a forward-greedy policy and the expert, each with shield off / STOP-on-veto / MPC
  shield (gate from ``configs/shield/crowdnav.yaml``, ``privileged`` profile: both policies
  read ground truth), on the same episodes: CT (collision-termination) and success rates, with
  the paired difference to "off" and its 95% interval.

    python benchmarks/shield_effect.py effect --episodes 100
    python benchmarks/shield_effect.py paired --episodes 300 --workers 2

Episode ``i`` is the i-th val_unseen episode, reset with seed ``i``. Results go to
``results/shield_<experiment>.json`` (per-episode rows and the summary).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable, Iterator
from multiprocessing import Pool
from typing import Any

import gymnasium as gym
import numpy as np
import yaml
from tqdm import tqdm

import evoplan_gym  # noqa: F401 (registers the envs)
from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.envs.crowdnav.episodes import load_split
from evoplan_gym.policies.crowdnav_experts import CrowdNavExpert, ForwardGreedyPolicy
from evoplan_gym.wrappers import ShieldWrapper, StopOnVetoWrapper

FORMULA = "configs/formulas/paper_scand.stl"
SHIELD_CONFIG = "configs/shield/crowdnav.yaml"
Task = tuple[str, str, int, int | None]  # policy, shield, episode index, num_humans


def _policy(name: str, env: gym.Env[Any, Any], index: int) -> Callable[[Any], int]:
    if name == "forward_biased":
        rng = np.random.default_rng(index)
        return lambda obs: 1 if rng.random() < 0.8 else int(rng.integers(4))
    if name == "forward_greedy":
        return ForwardGreedyPolicy(env)
    if name == "expert":
        return CrowdNavExpert(env)
    raise ValueError(f"unknown policy {name!r}")


def _gate(policy: str) -> dict[str, float] | None:
    """No gate for the effect experiment; the privileged profile for the paired one."""
    if policy == "forward_biased":
        return None
    with open(SHIELD_CONFIG, encoding="utf-8") as handle:
        gate: dict[str, float] | None = yaml.safe_load(handle)["imminence"]["privileged"]
    return gate


def run_episode(task: Task) -> dict[str, Any]:
    """One episode; the returned row holds its metrics and the shield's veto count."""
    policy_name, shield, index, num_humans = task
    env: gym.Env[Any, Any] = gym.make(
        "evoplan/CrowdNav-v0", config={"split": "val_unseen", "num_humans": num_humans}
    )
    if shield == "mpc":
        env = ShieldWrapper(env, FORMULA, imminence=_gate(policy_name))
    elif shield == "stop":
        env = StopOnVetoWrapper(env, FORMULA, imminence=_gate(policy_name))
    episode_id = load_split("val_unseen").ids[index]
    obs, _ = env.reset(seed=index, options={"episode_id": episode_id})
    policy = _policy(policy_name, env, index)
    vetoes = steps = 0
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        steps += 1
        vetoes += bool(info.get("shield", {}).get("vetoed", False))
        if terminated or truncated:
            break
    metrics = info["episode_metrics"]
    env.close()
    return {
        "policy": policy_name,
        "shield": shield,
        "episode": index,
        "episode_id": episode_id,
        "steps": steps,
        "vetoes": vetoes,
        "collision": bool(metrics["collision"]),
        "collision_cause": metrics["collision_cause"],
        "success": bool(metrics["success"]),
    }


def _paired_delta(on: np.ndarray, off: np.ndarray) -> dict[str, float]:
    """Paired difference of two binary outcomes (pp) with a McNemar-style 95% interval."""
    n = len(on)
    b, c = int(np.sum(on & ~off)), int(np.sum(~on & off))
    delta = (b - c) / n
    se = math.sqrt(max(b + c - (b - c) ** 2 / n, 0.0)) / n
    return {"delta_pp": 100 * delta, "ci95_pp": [100 * (delta - 2 * se), 100 * (delta + 2 * se)]}


def _summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for row in sorted(rows, key=lambda r: r["episode"]):
        groups.setdefault((row["policy"], row["shield"]), []).append(row)
    summary = []
    for (policy, shield), group in groups.items():
        ct = np.array([r["collision"] for r in group])
        avoidable = np.array(
            [r["collision"] and r["collision_cause"] != "human_into_static" for r in group]
        )
        success = np.array([r["success"] for r in group])
        entry: dict[str, Any] = {
            "policy": policy,
            "shield": shield,
            "episodes": len(group),
            "collisions": int(ct.sum()),
            "collisions_not_human_into_static": int(avoidable.sum()),
            "CT_pct": 100 * float(ct.mean()),
            "SR_pct": 100 * float(success.mean()),
            "veto_rate_pct": 100 * sum(r["vetoes"] for r in group) / sum(r["steps"] for r in group),
        }
        off = groups.get((policy, "off"))
        if shield != "off" and off is not None:
            entry["delta_CT"] = _paired_delta(ct, np.array([r["collision"] for r in off]))
            entry["delta_SR"] = _paired_delta(success, np.array([r["success"] for r in off]))
        summary.append(entry)
    return summary


def _tasks(experiment: str, episodes: int) -> Iterator[Task]:
    if experiment == "effect":
        for shield in ("off", "mpc"):
            for i in range(episodes):
                yield ("forward_biased", shield, i, 20)
    else:
        for policy in ("forward_greedy", "expert"):
            for shield in ("off", "stop", "mpc"):
                for i in range(episodes):
                    yield (policy, shield, i, None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("experiment", choices=["effect", "paired"])
    parser.add_argument("--episodes", type=int, default=None, help="100 (effect), 300 (paired)")
    parser.add_argument("--workers", type=int, default=1, help="processes (the machine has 2)")
    args = parser.parse_args()
    episodes = args.episodes or (100 if args.experiment == "effect" else 300)
    tasks = list(_tasks(args.experiment, episodes))
    with Pool(args.workers) if args.workers > 1 else _Serial() as pool:
        rows = list(tqdm(pool.imap_unordered(run_episode, tasks), total=len(tasks)))
    summary = _summarise(rows)
    result = {"experiment": args.experiment, "formula": FORMULA, "summary": summary, "rows": rows}
    atomic_write(f"results/shield_{args.experiment}.json", json.dumps(result, indent=1) + "\n")
    print(f"{'policy':<15} {'shield':<5} {'n':>4} {'coll*':>5} {'CT%':>6} {'SR%':>6} {'veto%':>6}")
    for s in summary:
        line = (
            f"{s['policy']:<15} {s['shield']:<5} {s['episodes']:>4} "
            f"{s['collisions_not_human_into_static']:>5} {s['CT_pct']:>6.1f} {s['SR_pct']:>6.1f} "
            f"{s['veto_rate_pct']:>6.2f}"
        )
        if "delta_CT" in s:
            ct, sr = s["delta_CT"], s["delta_SR"]
            line += (
                f"  dCT {ct['delta_pp']:+.1f}pp [{ct['ci95_pp'][0]:+.1f},{ct['ci95_pp'][1]:+.1f}]"
                f"  dSR {sr['delta_pp']:+.1f}pp [{sr['ci95_pp'][0]:+.1f},{sr['ci95_pp'][1]:+.1f}]"
            )
        print(line)
    print("coll* = collisions whose cause is not human_into_static")


class _Serial:
    """A one-process stand-in for Pool, so --workers 1 runs in this process."""

    def __enter__(self) -> _Serial:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    @staticmethod
    def imap_unordered(fn: Callable[[Task], dict[str, Any]], tasks: list[Task]) -> Iterator[Any]:
        return map(fn, tasks)


if __name__ == "__main__":
    main()
