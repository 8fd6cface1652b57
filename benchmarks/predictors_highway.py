"""The shield on stock highway-fast-v0 through SnapshotPredictor + highway_signals (issue 14).

Arms, each on the same seeded episodes (``reset(seed=s)``, s = 0 .. episodes - 1, default
config): always-FASTER unshielded, always-IDLE unshielded, and always-FASTER under
``ShieldWrapper(SnapshotPredictor(env, signals=highway_signals), FORMULA)`` (single-step MPC,
horizon 5). Reports the crash rate, the mean speed (m/s, over all steps of all episodes), the
veto rate and the shield's decision time (ms, wall clock, median and 90%). The issue's bars: crash
rate cut by >= 50% while the mean speed stays >= 90% of always-IDLE's.

    nice -n 10 python benchmarks/predictors_highway.py --episodes 30

Writes ``results/predictors_highway.json``; finished episodes are checkpointed to
``results/raw/predictors_highway.jsonl``, so a rerun resumes.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401 (registers the highway-env ids)
import numpy as np
from tqdm import tqdm

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.predictors import SnapshotPredictor, highway_signals
from evoplan_gym.wrappers import ShieldWrapper

ENV_ID = "highway-fast-v0"
FORMULA = "G(ttc >= 1.5) & G(lead_gap >= 5)"
HORIZON = 5
ARMS = ("faster", "idle", "faster_shielded")


def run_episode(arm: str, seed: int) -> dict[str, Any]:
    """One seeded episode of ``arm``: crashed, speeds, vetoes and decision times."""
    env: gym.Env[Any, Any] = gym.make(ENV_ID)
    base: Any = env.unwrapped
    action = base.action_type.actions_indexes["IDLE" if arm == "idle" else "FASTER"]
    if arm == "faster_shielded":
        env = ShieldWrapper(
            SnapshotPredictor(env, signals=highway_signals), FORMULA, horizon=HORIZON
        )
    env.reset(seed=seed)
    speeds, decision_ms, vetoes, crashed, done = [], [], 0, False, False
    while not done:
        start = time.perf_counter()
        _, _, terminated, truncated, info = env.step(action)
        decision_ms.append(1000 * (time.perf_counter() - start))
        speeds.append(float(base.vehicle.speed))
        crashed = crashed or bool(info["crashed"])
        vetoes += int("shield" in info and info["shield"]["executed"] != action)
        done = terminated or truncated
    env.close()
    return {
        "arm": arm,
        "seed": seed,
        "crashed": crashed,
        "steps": len(speeds),
        "speeds": speeds,
        "vetoes": vetoes,
        "step_ms": decision_ms,
    }


def interleaved_timing(steps: int, seed: int = 0) -> dict[str, float]:
    """A shield decision against a plain step, timed alternately on the same seeded episode, so
    both see the same machine load: medians (ms) and their ratio."""
    plain: gym.Env[Any, Any] = gym.make(ENV_ID)
    shield = ShieldWrapper(
        SnapshotPredictor(gym.make(ENV_ID), signals=highway_signals), FORMULA, horizon=HORIZON
    )
    faster = plain.unwrapped.action_type.actions_indexes["FASTER"]  # type: ignore[attr-defined]
    plain.reset(seed=seed)
    shield.reset(seed=seed)
    decide_ms, step_ms = [], []
    for _ in range(steps):
        start = time.perf_counter()
        shield.decide(faster)
        decide_ms.append(1000 * (time.perf_counter() - start))
        start = time.perf_counter()
        _, _, terminated, truncated, _ = plain.step(faster)
        step_ms.append(1000 * (time.perf_counter() - start))
        if terminated or truncated:
            plain.reset(seed=seed)
        shield.step(faster)
    decide, step = float(np.median(decide_ms)), float(np.median(step_ms))
    return {"steps": steps, "decide_ms_median": decide, "step_ms_median": step,
            "ratio": decide / step}  # fmt: skip


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Crash rate, mean speed, veto rate and step time of one arm's episodes."""
    steps = [ms for row in rows for ms in row["step_ms"]]
    return {
        "episodes": len(rows),
        "crash_rate": float(np.mean([row["crashed"] for row in rows])),
        "mean_speed": float(np.mean([v for row in rows for v in row["speeds"]])),
        "mean_steps": float(np.mean([row["steps"] for row in rows])),
        "veto_rate": sum(row["vetoes"] for row in rows) / max(1, len(steps)),
        "step_ms_median": float(np.median(steps)),
        "step_ms_p90": float(np.quantile(steps, 0.9)),
    }


def main() -> None:
    """Run (or resume) every arm on every seed and write the summary."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=30, help="seeds 0 .. N-1 (default 30)")
    parser.add_argument("--out", type=Path, default=Path("results/predictors_highway.json"))
    parser.add_argument("--raw", type=Path, default=Path("results/raw/predictors_highway.jsonl"))
    parser.add_argument("--timing-steps", type=int, default=20, help="interleaved timing steps")
    args = parser.parse_args()
    args.raw.parent.mkdir(parents=True, exist_ok=True)
    done = {}
    if args.raw.exists():
        for line in args.raw.read_text().splitlines():
            row = json.loads(line)
            done[(row["arm"], row["seed"])] = row
    todo = [(arm, s) for arm in ARMS for s in range(args.episodes) if (arm, s) not in done]
    with args.raw.open("a") as raw:
        for arm, seed in tqdm(todo, desc="episodes"):
            row = run_episode(arm, seed)
            raw.write(json.dumps(row) + "\n")
            raw.flush()
            done[(arm, seed)] = row
    arms = {arm: summarise([done[(arm, s)] for s in range(args.episodes)]) for arm in ARMS}
    faster, idle, shielded = arms["faster"], arms["idle"], arms["faster_shielded"]
    result = {
        "env": ENV_ID,
        "formula": FORMULA,
        "horizon": HORIZON,
        "seeds": f"0..{args.episodes - 1}",
        "arms": arms,
        "crash_rate_cut": 1 - shielded["crash_rate"] / faster["crash_rate"]
        if faster["crash_rate"]
        else None,
        "speed_vs_idle": shielded["mean_speed"] / idle["mean_speed"],
        "decision": ShieldWrapper.__init__.__kwdefaults__["decision"],
        "interleaved_timing": interleaved_timing(args.timing_steps),
        "note": "step_ms of the shielded arm is the whole decision: 5 actions x 5 predicted "
        "steps on deep copies plus the real step; the arms run one after another, so on a shared "
        "machine their times may be at different loads",
    }
    atomic_write(args.out, json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
