"""The shield on Driving-v0: the lapse driver on the 40 eval routes of both layouts (pooled).

Shield off / STOP-on-veto / MPC with the policy prior at alpha 0 and 0.3, all from
``configs/shield/driving_strict.yaml`` (its hand-written strict rules formula
``configs/formulas/driving_rules_strict.stl``, clause-aware decisions, ``default`` gate profile);
the prior is the lapse driver's own keyword distribution. Reports vehicle collisions, red-light
runs, mean Driving Score (DS) and route completion (RC), veto rate and predictor faults, pooled over
both layouts (the paper: collisions 14 -> 4, red lights 13 -> 3, DS 62.96 -> 65.61). ``--calibrate
N`` also reports the conformal margin q of the MPC shield (alpha 0) at delta = 0.05 and 0.1,
calibrated on the first N *train* routes of each layout.

    python benchmarks/shield_driving.py --routes 40 --calibrate 20

Writes ``results/shield_driving.json``; finished routes are checkpointed to
``results/raw/shield_driving.jsonl``, so a rerun resumes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import evoplan_gym  # noqa: F401 (registers the envs)
from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.policies.driving_drivers import LapseDriver
from evoplan_gym.wrappers import ShieldWrapper, StopOnVetoWrapper
from evoplan_gym.wrappers.calibration import (
    conformal_quantile,
    plan_outcomes,
    predicted_robustness,
)

CONFIG = "configs/shield/driving_strict.yaml"
LAYOUTS = ("grid", "single")
SHIELDS = ("off", "stop", "mpc_a0", "mpc_a0.3")
DELTAS = (0.05, 0.1)


def _make(layout: str, split: str = "eval") -> gym.Env[Any, Any]:
    return gym.make("evoplan/Driving-v0", config={"layout": layout, "split": split})


def _shielded(env: gym.Env[Any, Any], shield: str) -> gym.Env[Any, Any]:
    if shield == "off":
        return env
    if shield == "stop":
        return StopOnVetoWrapper.from_config(env, CONFIG)
    return ShieldWrapper.from_config(env, CONFIG, alpha=float(shield.removeprefix("mpc_a")))


def run_route(layout: str, shield: str, route_id: int) -> dict[str, Any]:
    """One route of the lapse driver (seeded by the route id), shielded as ``shield``."""
    env = _shielded(_make(layout), shield)
    driver = LapseDriver()
    obs, info = env.reset(seed=route_id, options={"route_id": route_id})
    driver.reset(seed=route_id)
    steps = vetoes = faults = 0
    clauses: dict[str, int] = {}
    done = False
    while not done:
        action = driver(obs, info)
        if isinstance(env, ShieldWrapper) and env.alpha > 0:
            env.set_action_probabilities(driver.probabilities)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        steps += 1
        report = info.get("shield", {})
        vetoes += bool(report.get("vetoed", False))
        faults += report.get("fault") is not None
        if report.get("veto_clause"):
            clauses[report["veto_clause"]] = clauses.get(report["veto_clause"], 0) + 1
    metrics = info["episode_metrics"]
    env.close()
    return {
        "layout": layout,
        "shield": shield,
        "route_id": route_id,
        "steps": steps,
        "vetoes": vetoes,
        "faults": faults,
        "veto_clauses": clauses,
        "collisions": int(metrics["collisions_vehicle"])
        + int(metrics["collisions_pedestrian"])
        + int(metrics["collisions_layout"]),
        "red_light": int(metrics["red_light"]),
        "DS": float(metrics["score_composed"]),
        "RC": float(metrics["score_route"]),
        "success": bool(metrics["success"]),
    }


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    summary = []
    for shield in SHIELDS:
        group = [r for r in rows if r["shield"] == shield]
        if not group:
            continue
        summary.append(
            {
                "shield": shield,
                "routes": len(group),
                "collisions": sum(r["collisions"] for r in group),
                "red_light": sum(r["red_light"] for r in group),
                "DS": float(np.mean([r["DS"] for r in group])),
                "RC": float(np.mean([r["RC"] for r in group])),
                "success": sum(r["success"] for r in group),
                "veto_rate_pct": 100
                * sum(r["vetoes"] for r in group)
                / sum(r["steps"] for r in group),
                "faults": sum(r["faults"] for r in group),
            }
        )
    return summary


def calibrate(routes: int, config: str = CONFIG) -> dict[str, Any]:
    """Optimism scores of the MPC shield of ``config`` on the lapse driver's train routes, both
    layouts."""
    scores: list[float] = []
    steps = 0

    for layout in LAYOUTS:
        shield = ShieldWrapper.from_config(_make(layout, "train"), config)
        runs = [{"seed": r, "options": {"route_id": r}} for r in range(routes)]
        for decision, realised in plan_outcomes(shield, LapseDriver(), runs, progress=layout):
            steps += 1
            if realised is not None:
                scores.append(predicted_robustness(decision) - realised)
    return {
        "split": "train",
        "routes_per_layout": routes,
        "steps": steps,
        "followed_plans": len(scores),
        "optimism_mean": float(np.mean(scores)),
        "quantiles": {str(d): conformal_quantile(scores, d) for d in DELTAS},
        "margins": {str(d): max(conformal_quantile(scores, d), 0.0) for d in DELTAS},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--routes", type=int, default=40, help="eval routes per layout")
    parser.add_argument("--calibrate", type=int, default=0, help="train routes per layout for q")
    parser.add_argument(
        "--partial",
        action="store_true",
        help="run nothing: summarise the checkpointed routes that every shield finished on both "
        "layouts (routes 0..n-1), e.g. while a long run is still going",
    )
    parser.add_argument(
        "--shields",
        default=",".join(SHIELDS),
        help="comma-separated subset of the shields to run (all are summarised); several "
        "processes with disjoint subsets can share the checkpoint",
    )
    args = parser.parse_args()
    run = set(args.shields.split(","))
    if not run <= set(SHIELDS):
        parser.error(f"--shields: choose among {', '.join(SHIELDS)}")
    checkpoint = Path("results/raw/shield_driving.jsonl")
    checkpoint.parent.mkdir(parents=True, exist_ok=True)
    done: dict[tuple[str, str, int], dict[str, Any]] = {}
    if checkpoint.exists():
        for line in checkpoint.read_text(encoding="utf-8").splitlines():
            row = json.loads(line)
            done[(row["layout"], row["shield"], row["route_id"])] = row
    tasks = [
        (layout, shield, route)
        for route in range(args.routes)
        for layout in LAYOUTS
        for shield in SHIELDS
    ]
    if args.partial:
        complete = 0
        while all((layout, shield, complete) in done for layout in LAYOUTS for shield in SHIELDS):
            complete += 1
        args.routes = complete
        tasks = [task for task in tasks if task[2] < complete]
    with checkpoint.open("a", encoding="utf-8") as log:
        todo = [t for t in tasks if t not in done and t[1] in run]
        for task in tqdm(todo, desc="routes", unit="route"):
            done[task] = run_route(*task)
            log.write(json.dumps(done[task]) + "\n")
            log.flush()
    missing = [task for task in tasks if task not in done]
    if missing:
        print(f"{len(missing)} routes of other shields still to run; no results file written")
        return
    rows = [done[task] for task in tasks]
    result: dict[str, Any] = {
        "command": f"python benchmarks/shield_driving.py --routes {args.routes} "
        f"--calibrate {args.calibrate}" + (" --partial" if args.partial else ""),
        "routes_per_layout": args.routes,
        "config": CONFIG,
        "driver": "LapseDriver (default rates), seeded by route id",
        "layouts": LAYOUTS,
        "summary": summarise(rows),
        "rows": rows,
    }
    if args.calibrate:
        result["calibration"] = calibrate(args.calibrate)
    atomic_write("results/shield_driving.json", json.dumps(result, indent=1) + "\n")
    print(f"{'shield':<9} {'routes':>6} {'coll':>5} {'red':>4} {'DS':>6} {'RC':>6} {'veto%':>6}")
    for s in result["summary"]:
        print(
            f"{s['shield']:<9} {s['routes']:>6} {s['collisions']:>5} {s['red_light']:>4} "
            f"{s['DS']:>6.2f} {s['RC']:>6.2f} {s['veto_rate_pct']:>6.2f}  faults {s['faults']}"
        )
    if args.calibrate:
        print(f"conformal margin q (train routes): {result['calibration']['margins']}")


if __name__ == "__main__":
    main()
