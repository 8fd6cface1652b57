"""CrowdNav-v0 reference policies on val_unseen: success, collision-termination and timeouts.

Evaluates the privileged expert (:class:`~evoplan_gym.policies.crowdnav_experts.CrowdNavExpert`),
the forward-greedy policy (the geodesic path, humans ignored) and a uniformly random policy on
``--episodes`` val_unseen episodes spread evenly over the split (every 1839 / N-th id), once
per human count in ``--humans``. Prints per policy and count the success, CT (collision
termination) and timeout rates with the collision causes, and writes everything, per-episode
outcomes included, to ``--out`` as JSON (atomically). With ``--formula``, also the share of
ticks at which each clause of that formula is violated by what the policy actually did: how
well a formula fits a policy's own (unshielded) behaviour, before shielding with it.

Usage::

    python benchmarks/crowdnav_policies.py --episodes 205 --humans 10 20
    python benchmarks/crowdnav_policies.py --episodes 1839 --humans 10 20 --policies expert
    python benchmarks/crowdnav_policies.py --episodes 30 --humans 20 --policies expert \
        --formula configs/formulas/paper_scand.stl
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import numpy as np
from tqdm import tqdm

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.envs.crowdnav.env import COLLISION_CAUSES, CrowdNavEnv
from evoplan_gym.formula_file import load_formula
from evoplan_gym.policies.crowdnav_experts import CrowdNavExpert, ForwardGreedyPolicy
from evoplan_gym.stl import Formula, conjuncts

Policy = Callable[[Any], int]


def make_policy(name: str, env: CrowdNavEnv, seed: int) -> Policy:
    """The policy called ``name`` acting in ``env`` (``random`` draws from a seeded generator)."""
    if name == "expert":
        return CrowdNavExpert(env)
    if name == "greedy":
        return ForwardGreedyPolicy(env)
    rng = np.random.default_rng(seed)
    return lambda observation: int(rng.integers(4))


def run_episode(
    env: CrowdNavEnv, policy: Policy, episode_id: str, clauses: list[Formula]
) -> dict[str, Any]:
    """One episode to its end; its ``episode_metrics``, the id, the number of steps, and per
    clause the number of ticks whose signals violate it."""
    observation, _ = env.reset(options={"episode_id": episode_id})
    steps = 0
    violations = Counter[str]()
    while True:
        observation, _, terminated, truncated, info = env.step(policy(observation))
        steps += 1
        tick = {name: np.array([value]) for name, value in info["signals"].items()}
        violations.update(str(c) for c in clauses if c.robustness(tick) < 0)
        if terminated or truncated:
            metrics = info["episode_metrics"]
            return {"episode_id": episode_id, "steps": steps, **metrics, "violations": violations}


def rates(outcomes: list[dict[str, Any]]) -> dict[str, Any]:
    """Rates over episodes: success, CT, timeout, each collision cause; mean steps."""
    n = len(outcomes)
    causes = Counter(o["collision_cause"] for o in outcomes if o["collision"])
    return {
        "episodes": n,
        "success": sum(o["success"] for o in outcomes) / n,
        "ct": sum(o["collision"] for o in outcomes) / n,
        "timeout": sum(not o["success"] and not o["collision"] for o in outcomes) / n,
        "causes": {cause: causes[cause] / n for cause in COLLISION_CAUSES},
        "mean_steps": float(np.mean([o["steps"] for o in outcomes])),
    }


def summarise(outcomes: list[dict[str, Any]]) -> dict[str, Any]:
    """:func:`rates`, plus how often each formula clause is violated per tick."""
    return {
        **rates(outcomes),
        "clause_violation_frac": {
            clause: count / sum(o["steps"] for o in outcomes)
            for clause, count in sum((o["violations"] for o in outcomes), Counter()).most_common()
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=205, help="val_unseen episodes (≤ 1839)")
    parser.add_argument("--humans", type=int, nargs="+", default=[10, 20], help="human counts")
    parser.add_argument(
        "--policies",
        nargs="+",
        choices=["expert", "greedy", "random"],
        default=["expert", "greedy", "random"],
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the random policy")
    parser.add_argument("--out", default="results/crowdnav_policies.json")
    parser.add_argument("--formula", help="an .stl file whose clauses to check each tick against")
    args = parser.parse_args()
    clauses = conjuncts(load_formula(args.formula)) if args.formula else []

    results: dict[str, Any] = {"split": "val_unseen", "runs": []}
    for humans in args.humans:
        env = CrowdNavEnv(config={"split": "val_unseen", "num_humans": humans})
        ids = env.episodes.ids
        picks = np.linspace(0, len(ids), min(args.episodes, len(ids)), endpoint=False)
        chosen = [ids[int(k)] for k in picks]
        for name in args.policies:
            policy = make_policy(name, env, args.seed)
            start = time.perf_counter()
            outcomes = [
                run_episode(env, policy, episode_id, clauses)
                for episode_id in tqdm(chosen, desc=f"{name} @ {humans} humans", unit="ep")
            ]
            elapsed = time.perf_counter() - start
            summary = summarise(outcomes)
            steps = sum(o["steps"] for o in outcomes)
            summary["ms_per_step"] = elapsed / steps * 1e3
            causes = ", ".join(f"{c} {r:.1%}" for c, r in summary["causes"].items())
            print(
                f"{name:>6} @ {humans:2d} humans, {len(chosen)} episodes: success "
                f"{summary['success']:.1%}, CT {summary['ct']:.1%}, timeout "
                f"{summary['timeout']:.1%} ({causes}); {summary['ms_per_step']:.1f} ms/step"
            )
            for clause, frac in summary["clause_violation_frac"].items():
                print(f"    {frac:6.1%} of ticks violate {clause}")
            results["runs"].append(
                {"policy": name, "humans": humans, **summary, "outcomes": outcomes}
            )
    atomic_write(args.out, json.dumps(results, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
