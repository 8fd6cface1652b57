"""The base policies, unshielded, on the default config: CrowdNav val_unseen and Driving eval.

CrowdNav: ``--episodes`` val_unseen episodes spread over all 60 layouts (round-robin, the same
number from each), every policy on the same ones; success, CT (collision termination), timeout
and the per-cause split. Driving: the 40 eval routes of both layouts; mean Driving Score
(``score_composed``), success and infractions. Every policy is loaded with
``load_policy(name, env)`` on a plain ``gym.make`` env. Writes ``results/policies_crowdnav.json``,
``results/policies_driving.json`` (per-episode outcomes included) and the table
``results/policies.md`` with each shipped checkpoint's training figures.

Usage::

    python benchmarks/policies_eval.py                       # both envs, 300 CrowdNav episodes
    python benchmarks/policies_eval.py --envs crowdnav --episodes 600
    python benchmarks/policies_eval.py --envs crowdnav --crowdnav-policies crowdnav-ppo --update
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

# benchmarks/ is on sys.path when this script runs: one definition of the CrowdNav rates
from crowdnav_policies import rates

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.envs.driving.scoring import INFRACTIONS
from evoplan_gym.policies.episodes import starts
from evoplan_gym.policies.registry import CHECKPOINTS, checkpoint_path
from evoplan_gym.policies.train import evaluate

CROWDNAV = ["crowdnav-ppo", "crowdnav-bc", "crowdnav-greedy"]
DRIVING = ["driving-ppo", "driving-bc", "driving-expert", "driving-lapse"]


def driving_summary(outcomes: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "routes": len(outcomes),
        "driving_score": float(np.mean([o["score_composed"] for o in outcomes])),
        "route_completion": float(np.mean([o["score_route"] for o in outcomes])),
        "success": float(np.mean([o["success"] for o in outcomes])),
        "infractions": {k: int(sum(o[k] for o in outcomes)) for k in INFRACTIONS},
    }


def crowdnav_row(name: str, summary: dict[str, Any]) -> str:
    causes = ", ".join(f"{c} {r:.1%}" for c, r in summary["causes"].items())
    return (
        f"| {name} | CrowdNav val_unseen | {summary['episodes']} | {summary['success']:.1%} | "
        f"CT {summary['ct']:.1%} | timeout {summary['timeout']:.1%}; {causes} |"
    )


def driving_row(name: str, layout: str, summary: dict[str, Any]) -> str:
    worst = ", ".join(f"{k} {v}" for k, v in summary["infractions"].items() if v)
    return (
        f"| {name} | Driving eval, {layout} | {summary['routes']} | {summary['success']:.1%} | "
        f"DS {summary['driving_score']:.1f} | {worst or 'no infraction'} |"
    )


def training_rows() -> list[str]:
    """One row per shipped checkpoint: how it was trained (read from the file)."""
    from evoplan_gym.policies.bc import BCPolicy
    from evoplan_gym.policies.sb3_policy import load_sb3_model

    rows = []
    for name in CHECKPOINTS:
        path = checkpoint_path(name)
        if path.suffix == ".pt":
            training = BCPolicy.load(path).meta.training
            steps = f"{training['demo_steps']} demo steps ({training['demo_episodes']} episodes)"
            wall = training.get("wall_s", float("nan"))
            rate = "-"
        else:
            meta = load_sb3_model(path).evoplan_meta
            timesteps = int(meta.get("timesteps", 0))
            pre = meta.get("pretrain", {})
            steps = f"{timesteps} PPO steps after BC on {pre.get('demo_steps', 0)} demo steps"
            wall = float(meta.get("wall_s", 0.0))
            rate = f"{timesteps / wall:.0f}" if wall else "-"
        rows.append(f"| {name} | {steps} | {wall:.0f} s | {rate} |")
    return rows


def merged(path: Path, runs: list[dict[str, Any]], update: bool) -> list[dict[str, Any]]:
    """``runs``, or with ``update`` the file's runs with these replacing the same policies'
    (in the file's order, new policies last); only when the episodes are the same."""
    if not (update and path.exists()):
        return runs
    old = json.loads(path.read_text())["runs"]
    fresh = {run["policy"]: run for run in runs}
    ids = [[o.get("episode_id", o.get("route_id")) for o in run["outcomes"]] for run in old + runs]
    if any(i != ids[0] for i in ids):
        raise SystemExit(f"--update: {path} holds other episodes; rerun every policy instead")
    kept = [fresh.pop(run["policy"], run) for run in old]
    return kept + list(fresh.values())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--envs", nargs="+", choices=["crowdnav", "driving"], default=["crowdnav", "driving"]
    )
    parser.add_argument("--episodes", type=int, default=300, help="CrowdNav val_unseen episodes")
    parser.add_argument("--crowdnav-policies", nargs="+", default=CROWDNAV)
    parser.add_argument(
        "--crowdnav-out",
        type=Path,
        default=Path("results/policies_crowdnav.json"),
        help="where the CrowdNav runs go (elsewhere: candidates that are not shipped, left out "
        "of results/policies.md)",
    )
    parser.add_argument("--driving-policies", nargs="+", default=DRIVING)
    parser.add_argument(
        "--update",
        action="store_true",
        help="keep the other policies' runs already in the results files (same episodes), "
        "replacing only those evaluated now",
    )
    args = parser.parse_args()
    if "crowdnav" in args.envs:
        plan = starts("crowdnav", "val_unseen", args.episodes)
        runs = []
        for name in args.crowdnav_policies:
            begin = time.perf_counter()
            outcomes = evaluate(name, "crowdnav", plan)
            summary = rates(outcomes)
            summary["wall_s"] = round(time.perf_counter() - begin, 1)
            print(crowdnav_row(name, summary))
            runs.append({"policy": name, **summary, "outcomes": outcomes})
        runs = merged(args.crowdnav_out, runs, args.update)
        document = {"split": "val_unseen", "config": "default", "layouts": 60, "runs": runs}
        atomic_write(args.crowdnav_out, json.dumps(document, indent=1) + "\n")
    if "driving" in args.envs:
        plan = starts("driving", "eval")
        runs = []
        for name in args.driving_policies:
            outcomes = evaluate(name, "driving", plan)
            per_layout = {
                layout: driving_summary(
                    [o for o, s in zip(outcomes, plan, strict=True) if s.config["layout"] == layout]
                )
                for layout in ("grid", "single")
            }
            for layout, summary in per_layout.items():
                print(driving_row(name, layout, summary))
            runs.append({"policy": name, "layouts": per_layout, "outcomes": outcomes})
        runs = merged(Path("results/policies_driving.json"), runs, args.update)
        document = {"split": "eval", "config": "default", "runs": runs}
        atomic_write("results/policies_driving.json", json.dumps(document, indent=1) + "\n")
    table = [
        "| policy | env | episodes | success | CT / Driving Score | detail |",
        "|---|---|---|---|---|---|",
    ]
    crowdnav_file, driving_file = (
        Path("results/policies_crowdnav.json"),
        Path("results/policies_driving.json"),
    )
    if crowdnav_file.exists():
        for run in json.loads(crowdnav_file.read_text())["runs"]:
            table.append(crowdnav_row(run["policy"], run))
    if driving_file.exists():
        for run in json.loads(driving_file.read_text())["runs"]:
            for layout, summary in run["layouts"].items():
                table.append(driving_row(run["policy"], layout, summary))
    lines = [
        "# Base policies (`python benchmarks/policies_eval.py`)",
        "",
        "Training of the shipped checkpoints (`evoplan_gym/policies/checkpoints/`); wall time",
        "of the final run only, demonstrations cached by earlier runs excluded (see",
        "`results/policies_training.md`):",
        "",
        "| checkpoint | training | wall time | steps/s |",
        "|---|---|---|---|",
        *training_rows(),
        "",
        "Unshielded evaluation, default config:",
        "",
        *table,
        "",
    ]
    atomic_write("results/policies.md", "\n".join(lines))
    print("wrote results/policies_*.json and results/policies.md")


if __name__ == "__main__":
    main()
