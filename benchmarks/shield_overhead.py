"""How long the shield's decision takes on CrowdNav-v0, and what it costs in env steps/s.

The decision (``ShieldWrapper.decide``: prediction of the 4 actions held for K = 5 steps, the
batched per-clause robustness of the 17-clause paper formula, the veto and the MPC substitution)
is timed at the states a forward-biased policy visits, for the clause-aware rule (the default)
and the paper's min rule side by side; the predictor alone is timed at the same states, so the
shield's own share shows. Shielded and unshielded steps/s are measured on the same
trajectory (the unshielded env replays the actions the shield executed), in this process.

    python benchmarks/shield_overhead.py [--steps 3000]

Writes ``results/shield_overhead.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

import gymnasium as gym
import numpy as np

import evoplan_gym  # noqa: F401 (registers the envs)
from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.envs.crowdnav.episodes import load_split
from evoplan_gym.wrappers import ShieldWrapper

FORMULA = "configs/formulas/paper_scand.stl"
CONFIG = {"split": "val_unseen", "num_humans": 20}


def forward_biased(rng: np.random.Generator) -> int:
    return 1 if rng.random() < 0.8 else int(rng.integers(4))


def run(
    env: gym.Env[Any, Any], steps: int, replay: list[int] | None = None
) -> tuple[float, list[int]]:
    """Steps/s over ``steps`` steps of val_unseen episodes in order, and the executed actions.

    Without ``replay`` a forward-biased policy acts; with it, those actions are replayed, so an
    unshielded env retraces a shielded run exactly (the shield never touches the env's RNG).
    """
    rng = np.random.default_rng(0)
    ids = load_split("val_unseen").ids
    episode, executed = 0, []
    env.reset(seed=episode, options={"episode_id": ids[episode]})
    start = time.perf_counter()
    for step in range(steps):
        action = forward_biased(rng) if replay is None else replay[step]
        _, _, terminated, truncated, info = env.step(action)
        executed.append(info["shield"]["executed"] if "shield" in info else action)
        if terminated or truncated:
            episode += 1
            env.reset(seed=episode, options={"episode_id": ids[episode]})
    return steps / (time.perf_counter() - start), executed


def time_decisions(
    shield: ShieldWrapper[Any], other: ShieldWrapper[Any], steps: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decision times of ``shield`` and ``other`` (another rule, same env) and predictor-only
    times (us), at the states a forward-biased policy visits under ``shield``."""
    rng = np.random.default_rng(1)
    ids = load_split("val_unseen").ids
    decide, decide_other, predict, episode = [], [], [], 0
    shield.reset(seed=episode, options={"episode_id": ids[episode]})
    for _ in range(steps):
        action = forward_biased(rng)
        t0 = time.perf_counter_ns()
        shield.decide(action)
        t1 = time.perf_counter_ns()
        shield.predictor.predict_signals(shield._held)
        t2 = time.perf_counter_ns()
        other.decide(action)
        t3 = time.perf_counter_ns()
        decide.append(t1 - t0)
        predict.append(t2 - t1)
        decide_other.append(t3 - t2)
        _, _, terminated, truncated, _ = shield.step(action)
        if terminated or truncated:
            episode += 1
            shield.reset(seed=episode, options={"episode_id": ids[episode]})
    return np.array(decide) / 1e3, np.array(decide_other) / 1e3, np.array(predict) / 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args()

    def shielded() -> ShieldWrapper[Any]:
        return ShieldWrapper(gym.make("evoplan/CrowdNav-v0", config=CONFIG), FORMULA)

    shield = shielded()
    paper_rule = ShieldWrapper(shield.env, FORMULA, decision="min")  # the same env, other rule
    decide, decide_min, predict = time_decisions(shield, paper_rule, args.steps)
    _, executed = run(shielded(), args.steps)  # also warms the env's per-layout caches
    plain_sps, _ = run(gym.make("evoplan/CrowdNav-v0", config=CONFIG), args.steps, executed)
    shielded_sps, again = run(shielded(), args.steps)
    assert again == executed, "the shielded run is not deterministic"
    held = shielded()._held
    result = {
        "formula": FORMULA,
        "env_config": CONFIG,
        "candidates": int(held.shape[0]),
        "horizon": int(held.shape[1]),
        "decisions_timed": len(decide),
        "decision_us_median": float(np.median(decide)),
        "decision_us_p90": float(np.percentile(decide, 90)),
        "min_rule_decision_us_median": float(np.median(decide_min)),
        "min_rule_decision_us_p90": float(np.percentile(decide_min, 90)),
        "predict_signals_us_median": float(np.median(predict)),
        "shield_own_us_median": float(np.median(decide - predict)),
        "unshielded_steps_per_s": plain_sps,
        "load_average_1_5_15min": list(os.getloadavg()),  # other processes share the cores
        "shielded_steps_per_s": shielded_sps,
    }
    atomic_write("results/shield_overhead.json", json.dumps(result, indent=2) + "\n")
    print(
        f"decision (4 actions x K=5, 17 clauses), clause-aware rule: median "
        f"{result['decision_us_median']:.0f} us (p90 {result['decision_us_p90']:.0f}); min rule: "
        f"median {result['min_rule_decision_us_median']:.0f} us "
        f"(p90 {result['min_rule_decision_us_p90']:.0f})"
    )
    print(
        f"clause-aware decision: predict_signals "
        f"{result['predict_signals_us_median']:.0f} us, shield's own "
        f"{result['shield_own_us_median']:.0f} us"
    )
    print(f"CrowdNav steps/s: unshielded {plain_sps:.0f}, shielded {shielded_sps:.0f}")


if __name__ == "__main__":
    main()
