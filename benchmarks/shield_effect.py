"""What the shield changes on CrowdNav-v0 val_unseen: collisions, vetoes, gates and margins.

Episodes are drawn across the whole split: ``--episodes N`` takes them round-robin over its 60
layouts (N = 120: two per layout, evenly spaced within each layout's list); episode ``i`` of the
pick is reset with seed ``i`` and its policy seeded with ``i``. The formulas are hand-written
(``configs/formulas/crowdnav_*.stl``, not mined and not tuned on these episodes): two mix
all-obstacle clearance clauses (walls included) with pedestrian clauses, one is pedestrian-only.

Experiments:

- ``effect``: a forward-biased policy (FORWARD 80% of steps, else a uniform action), 20 humans,
  default shield settings (those of ``configs/shield/crowdnav.yaml``: horizon, continuation; no
  gate), shield off / MPC with the paper's min rule / MPC with the
  clause-aware rule (the default); collisions whose cause is not ``human_into_static`` (the
  bar: clause-aware at most half of off) and veto rates.
- ``gates``: the same policy and ``crowdnav_mixed``, clause-aware MPC, no gate / the former
  recommended gate (1.0 m) / the ``default`` profile of ``configs/shield/crowdnav.yaml``;
  how many episodes each gate leaves identical to no gate.
- ``paired``: a forward-greedy policy and the expert, each with shield off / STOP-on-veto / MPC
  (``configs/shield/crowdnav.yaml``, its ``default`` profile), paired differences to "off".
- ``margin``: conformal margins (``evoplan_gym.wrappers.calibration``) for the forward-biased
  policy with ``crowdnav_mixed``, 20 humans: calibrated on train-split episodes (round-robin
  over its layouts), audited on val_unseen at delta = 0.05 and 0.1: among certified steps whose
  plan was followed, the share whose realised robustness was negative.

    python benchmarks/shield_effect.py effect --episodes 120
    python benchmarks/shield_effect.py gates --episodes 120
    python benchmarks/shield_effect.py paired --episodes 60
    python benchmarks/shield_effect.py margin --episodes 60
    python benchmarks/shield_effect.py effect --episodes 120 --formulas mixed mixed_sectors \
        --rules clause --human-prediction turn_back   # people predicted turning back too

Results go to ``results/shield_<experiment>.json`` (summary and per-episode rows); finished
episodes are checkpointed to ``results/raw/shield_<experiment>_<config hash>.jsonl``, so a rerun
with the same shield config resumes.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import evoplan_gym  # noqa: F401 (registers the envs)
from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.envs.crowdnav.episodes import load_split
from evoplan_gym.eval.stats import mcnemar_delta
from evoplan_gym.policies.crowdnav_experts import CrowdNavExpert, ForwardGreedyPolicy
from evoplan_gym.wrappers import ShieldWrapper, StopOnVetoWrapper
from evoplan_gym.wrappers.calibration import (
    audit_margin,
    conformal_quantile,
    plan_outcomes,
    predicted_robustness,
)

SHIELD_CONFIG = "configs/shield/crowdnav.yaml"
FORMULAS = {
    "mixed": "configs/formulas/crowdnav_mixed.stl",
    "mixed_sectors": "configs/formulas/crowdnav_mixed_sectors.stl",
    "pedestrian": "configs/formulas/crowdnav_pedestrian.stl",
}
FORMER_GATE = {"min_clearance": 1.0, "front_ped_clearance": 1.0, "front_obstacle_clearance": 1.0}
DELTAS = (0.05, 0.1)
#: policy, formula key ("" when off), shield ("off", "min", "clause", "stop", "mpc"), gate
#: ("none", "former", "default"), episode index in the pick, number of humans (None: default).
Task = tuple[str, str, str, str, int, int | None]


def stratified(split: str, count: int) -> list[str]:
    """``count`` episode ids round-robin over the split's layouts, evenly spaced within each."""
    episodes = load_split(split)  # type: ignore[arg-type]
    by_layout: dict[str, list[str]] = {}
    for episode_id in episodes.ids:
        by_layout.setdefault(episodes[episode_id].layout_id, []).append(episode_id)
    per_layout = math.ceil(count / len(by_layout))
    columns = [
        [ids[int(k)] for k in np.linspace(0, len(ids), per_layout, endpoint=False)]
        for ids in by_layout.values()
    ]
    return [column[r] for r in range(per_layout) for column in columns][:count]


class ForwardBiased:
    """FORWARD 80% of steps, else a uniform action; reseeded per episode."""

    def __init__(self) -> None:
        self.reset(0)

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: Any, info: Any = None) -> int:
        return 1 if self.rng.random() < 0.8 else int(self.rng.integers(4))


def _policy(name: str, env: gym.Env[Any, Any], index: int) -> Callable[[Any], int]:
    if name == "forward_biased":
        policy = ForwardBiased()
        policy.reset(index)
        return policy
    if name == "forward_greedy":
        return ForwardGreedyPolicy(env)
    if name == "expert":
        return CrowdNavExpert(env)
    raise ValueError(f"unknown policy {name!r}")


def _shield(env: gym.Env[Any, Any], formula: str, shield: str, gate: str) -> gym.Env[Any, Any]:
    """The shield of a task: "stop"/"mpc" are the shipped config, "min"/"clause" its rules;
    every one has the shipped config's settings (horizon, continuation) and the task's gate."""
    if shield == "off":
        return env
    if shield in ("stop", "mpc"):
        kind = StopOnVetoWrapper if shield == "stop" else ShieldWrapper
        return kind.from_config(env, SHIELD_CONFIG, profile=gate, formula=formula)
    gates = {"none": None, "former": FORMER_GATE}
    overrides = {} if gate == "default" else {"imminence": gates[gate]}
    return ShieldWrapper.from_config(
        env, SHIELD_CONFIG, formula=formula, decision=shield, **overrides
    )


def run_episode(
    task: Task, episode_id: str, prediction: str = "constant_velocity"
) -> dict[str, Any]:
    """One episode; the returned row holds its outcome and the shield's veto and fault counts.
    ``prediction``: how the env predicts the humans (its ``human_prediction``)."""
    policy_name, formula_key, shield, gate, index, num_humans = task
    config = {"split": "val_unseen", "num_humans": num_humans, "human_prediction": prediction}
    env: gym.Env[Any, Any] = gym.make("evoplan/CrowdNav-v0", config=config)
    formula = FORMULAS.get(formula_key, "configs/formulas/paper_scand.stl")
    env = _shield(env, formula, shield, gate)
    obs, _ = env.reset(seed=index, options={"episode_id": episode_id})
    policy = _policy(policy_name, env, index)
    vetoes = steps = faults = 0
    veto_clauses: dict[str, int] = {}
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        steps += 1
        report = info.get("shield", {})
        vetoes += bool(report.get("vetoed", False))
        faults += report.get("fault") is not None
        if report.get("veto_clause"):
            veto_clauses[report["veto_clause"]] = veto_clauses.get(report["veto_clause"], 0) + 1
        if terminated or truncated:
            break
    metrics = info["episode_metrics"]
    env.close()
    return {
        "policy": policy_name,
        "formula": formula_key,
        "shield": shield,
        "gate": gate,
        "episode": index,
        "episode_id": episode_id,
        "steps": steps,
        "vetoes": vetoes,
        "faults": faults,
        "veto_clauses": veto_clauses,
        "collision": bool(metrics["collision"]),
        "collision_cause": metrics["collision_cause"],
        "success": bool(metrics["success"]),
    }


def _group_key(row: dict[str, Any]) -> tuple[str, str, str, str]:
    return row["policy"], row["formula"], row["shield"], row["gate"]


def _summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    groups: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
    for row in sorted(rows, key=lambda r: r["episode"]):
        groups.setdefault(_group_key(row), []).append(row)
    summary = []
    for (policy, formula, shield, gate), group in groups.items():
        ct = np.array([r["collision"] for r in group])
        avoidable = np.array(
            [r["collision"] and r["collision_cause"] != "human_into_static" for r in group]
        )
        success = np.array([r["success"] for r in group])
        entry: dict[str, Any] = {
            "policy": policy,
            "formula": formula,
            "shield": shield,
            "gate": gate,
            "episodes": len(group),
            "collisions": int(ct.sum()),
            "collisions_not_human_into_static": int(avoidable.sum()),
            "CT_pct": 100 * float(ct.mean()),
            "SR_pct": 100 * float(success.mean()),
            "veto_rate_pct": 100 * sum(r["vetoes"] for r in group) / sum(r["steps"] for r in group),
            "faults": sum(r["faults"] for r in group),
        }
        off = next((g for k, g in groups.items() if k[0] == policy and k[2] == "off"), None)
        if shield != "off" and off is not None and len(off) == len(group):
            off_avoidable = sum(
                r["collision"] and r["collision_cause"] != "human_into_static" for r in off
            )
            entry["vs_off_not_human_into_static"] = (
                float(avoidable.sum() / off_avoidable) if off_avoidable else math.nan
            )
            entry["delta_CT"] = mcnemar_delta(ct, [r["collision"] for r in off]).as_dict()
            entry["delta_SR"] = mcnemar_delta(success, [r["success"] for r in off]).as_dict()
        none = groups.get((policy, formula, shield, "none"))
        if gate != "none" and none is not None and len(none) == len(group):
            same = sum(
                (a["steps"], a["vetoes"], a["collision"], a["success"])
                == (b["steps"], b["vetoes"], b["collision"], b["success"])
                for a, b in zip(group, none, strict=True)
            )
            entry["episodes_identical_to_no_gate"] = same
        summary.append(entry)
    return summary


def _tasks(
    experiment: str,
    episodes: int,
    formulas: tuple[str, ...] = tuple(FORMULAS),
    rules: tuple[str, ...] = ("min", "clause"),
) -> Iterator[Task]:
    for i in range(episodes):
        if experiment == "effect":
            yield ("forward_biased", "", "off", "none", i, 20)
            for formula in formulas:
                for rule in rules:
                    yield ("forward_biased", formula, rule, "none", i, 20)
        elif experiment == "gates":
            for gate in ("none", "former", "default"):
                yield ("forward_biased", "mixed", "clause", gate, i, 20)
        else:
            for policy in ("forward_greedy", "expert"):
                for shield in ("off", "stop", "mpc"):
                    yield (policy, "", shield, "default", i, None)


def _print(summary: list[dict[str, Any]]) -> None:
    print(
        f"{'policy':<15} {'formula':<14} {'shield':<6} {'gate':<8} {'n':>4} {'coll*':>5} "
        f"{'CT%':>6} {'SR%':>6} {'veto%':>6}"
    )
    for s in summary:
        line = (
            f"{s['policy']:<15} {s['formula'] or '-':<14} {s['shield']:<6} {s['gate']:<8} "
            f"{s['episodes']:>4} {s['collisions_not_human_into_static']:>5} {s['CT_pct']:>6.1f} "
            f"{s['SR_pct']:>6.1f} {s['veto_rate_pct']:>6.2f}"
        )
        if "vs_off_not_human_into_static" in s:
            line += f"  coll* vs off x{s['vs_off_not_human_into_static']:.2f}"
        if "episodes_identical_to_no_gate" in s:
            line += f"  identical to no gate: {s['episodes_identical_to_no_gate']}/{s['episodes']}"
        print(line)
    print("coll* = collisions whose cause is not human_into_static")


def run_episodes(
    experiment: str,
    episodes: int,
    formulas: tuple[str, ...] = tuple(FORMULAS),
    rules: tuple[str, ...] = ("min", "clause"),
    prediction: str = "constant_velocity",
) -> None:
    """Run (or resume) an episode experiment and write its results file (``effect``: only the
    ``formulas`` and ``rules`` named, beside shield off; another ``prediction`` than constant
    velocity: files named after it)."""
    suffix = "" if prediction == "constant_velocity" else f"_{prediction}"
    picks = stratified("val_unseen", episodes)
    # Rows of another shield config (horizon, continuation, gates) must not be resumed.
    config_sha = hashlib.sha256(Path(SHIELD_CONFIG).read_bytes()).hexdigest()[:12]
    checkpoint = Path(f"results/raw/shield_{experiment}{suffix}_{config_sha}.jsonl")
    checkpoint.parent.mkdir(parents=True, exist_ok=True)
    done: dict[Task, dict[str, Any]] = {}
    if checkpoint.exists():
        for line in checkpoint.read_text(encoding="utf-8").splitlines():
            row = json.loads(line)
            done[tuple(row.pop("task"))] = row  # type: ignore[arg-type]
    tasks = [task for task in _tasks(experiment, episodes, formulas, rules) if task not in done]
    with checkpoint.open("a", encoding="utf-8") as log:
        for task in tqdm(tasks, desc=experiment, unit="ep"):
            row = run_episode(task, picks[task[4]], prediction)
            done[task] = row
            log.write(json.dumps({"task": list(task), **row}) + "\n")
            log.flush()
    rows = [done[task] for task in _tasks(experiment, episodes, formulas, rules)]
    summary = _summarise(rows)
    layouts = {load_split("val_unseen")[episode_id].layout_id for episode_id in picks}
    command = f"python benchmarks/shield_effect.py {experiment} --episodes {episodes}"
    if experiment == "effect" and (formulas, rules) != (tuple(FORMULAS), ("min", "clause")):
        command += f" --formulas {' '.join(formulas)} --rules {' '.join(rules)}"
    if suffix:
        command += f" --human-prediction {prediction}"
    result = {
        "experiment": experiment,
        "command": command,
        "episodes": episodes,
        "layouts": len(layouts),
        "formulas": FORMULAS,
        "summary": summary,
        "rows": rows,
    }
    atomic_write(f"results/shield_{experiment}{suffix}.json", json.dumps(result, indent=1) + "\n")
    _print(summary)


def run_margin(episodes: int) -> None:
    """Calibrate on train-split episodes, audit on val_unseen ones, at each delta."""
    formula = FORMULAS["mixed"]
    config = {"num_humans": 20}
    train = gym.make("evoplan/CrowdNav-v0", config={**config, "split": "train"})
    calibration_runs = [
        {"seed": i, "options": {"episode_id": episode_id}}
        for i, episode_id in enumerate(stratified("train", episodes))
    ]
    shield = ShieldWrapper(train, formula)
    scores, steps = [], 0
    for decision, realised in plan_outcomes(
        shield, ForwardBiased(), calibration_runs, progress="calibrate"
    ):
        steps += 1
        if realised is not None:
            scores.append(predicted_robustness(decision) - realised)
    held_out = [
        {"seed": i, "options": {"episode_id": episode_id}}
        for i, episode_id in enumerate(stratified("val_unseen", episodes))
    ]
    audits = []
    for delta in DELTAS:
        q = max(conformal_quantile(scores, delta), 0.0)
        env = gym.make("evoplan/CrowdNav-v0", config={**config, "split": "val_unseen"})
        audit = audit_margin(
            ShieldWrapper(env, formula, margin=q), ForwardBiased(), held_out, delta=delta
        )
        audits.append({"quantile": conformal_quantile(scores, delta), **audit.__dict__})
    baseline = audit_margin(
        ShieldWrapper(
            gym.make("evoplan/CrowdNav-v0", config={**config, "split": "val_unseen"}), formula
        ),
        ForwardBiased(),
        held_out,
        delta=DELTAS[-1],
    )
    result = {
        "experiment": "margin",
        "command": f"python benchmarks/shield_effect.py margin --episodes {episodes}",
        "formula": formula,
        "policy": "forward_biased",
        "num_humans": 20,
        "calibration": {
            "split": "train",
            "episodes": episodes,
            "steps": steps,
            "followed_plans": len(scores),
            "optimism_mean": float(np.mean(scores)),
            "optimism_quantiles": {
                str(p): float(np.quantile(scores, p)) for p in (0.5, 0.9, 0.95, 0.99)
            },
        },
        "audit_split": "val_unseen",
        "audits": audits,
        "no_margin": baseline.__dict__,
    }
    atomic_write("results/shield_margin.json", json.dumps(result, indent=1) + "\n")
    print(f"calibration: {len(scores)} followed plans of {steps} steps")
    for audit in [*audits, {"quantile": 0.0, **baseline.__dict__}]:
        print(
            f"delta {audit['delta']}: q = {audit['margin']:.3f}; certified followed plans "
            f"{audit['certified']}, realised < 0 in {audit['violated']} ({audit['rate']:.3f}, "
            f"bar delta + 2se = {audit['delta'] + audit['binomial_2se']:.3f}); veto rate "
            f"{audit['vetoes'] / audit['steps']:.3f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("experiment", choices=["effect", "gates", "paired", "margin"])
    parser.add_argument("--episodes", type=int, default=120, help="episodes across all layouts")
    parser.add_argument(
        "--formulas", nargs="+", choices=list(FORMULAS), default=list(FORMULAS), help="effect only"
    )
    parser.add_argument(
        "--rules",
        nargs="+",
        choices=["min", "clause"],
        default=["min", "clause"],
        help="effect only",
    )
    parser.add_argument(
        "--human-prediction",
        choices=["constant_velocity", "turn_back", "social_force"],
        default="constant_velocity",
        help="the env's human_prediction (not the default: results/shield_<experiment>_<it>.json)",
    )
    args = parser.parse_args()
    if args.experiment == "margin":
        run_margin(args.episodes)
    else:
        run_episodes(
            args.experiment,
            args.episodes,
            tuple(args.formulas),
            tuple(args.rules),
            args.human_prediction,
        )


if __name__ == "__main__":
    main()
