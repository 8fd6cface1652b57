"""Factory-v0: how much faster than real time a whole mission runs at 30 pedestrians.

The issue's bar: planning, grounding, checks and simulation together at ≥ 50x real time. Runs
M1-M5 x seeds 0-1 at 30 pedestrians in one warm process (one pedestrian-free run first pays
unified-planning's one-off start) and adds an entry to the JSON file ``--out`` (rewritten
atomically): per-run and pooled real-time factors, the code's label and the machine's load
average, since a shared machine's load scales every timing. Run it twice, on this code and on a
checkout of an earlier commit (``PYTHONPATH=<checkout>``), to compare them under the same load.

    nice -n 10 python benchmarks/factory_rtf.py --label HEAD --out results/factory_rtf.json
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.envs.factory.env import FactoryEnv
from evoplan_gym.loop.execution import ExecutionLoop


def main() -> None:
    parser = argparse.ArgumentParser(description="Factory-v0 real-time factor at 30 pedestrians")
    parser.add_argument("--label", required=True, help="names the code measured (e.g. a commit)")
    parser.add_argument("--out", default="results/factory_rtf.json")
    args = parser.parse_args()
    env = FactoryEnv()
    loop = ExecutionLoop(env)
    loop.run(0, options={"mission": "M1", "pedestrians": 0})  # the one-off start
    load = [os.getloadavg()[0]]
    runs = []
    for mission in ("M1", "M2", "M3", "M4", "M5"):
        for seed in (0, 1):
            report = loop.run(seed, options={"mission": mission, "pedestrians": 30})
            runs.append(
                {
                    "mission": mission,
                    "seed": seed,
                    "sim_s": report.sim_time_s,
                    "wall_s": report.wall_s,
                    "rtf": report.real_time_factor,
                }
            )
            print(f"{mission} seed {seed}: {report.real_time_factor:.0f}x", flush=True)
    load.append(os.getloadavg()[0])
    pooled = sum(r["sim_s"] for r in runs) / sum(r["wall_s"] for r in runs)
    out = Path(args.out)
    entries = json.loads(out.read_text()) if out.exists() else []
    entries = [e for e in entries if e["label"] != args.label]
    entries.append(
        {
            "label": args.label,
            "pedestrians": 30,
            "pooled_rtf": pooled,
            "min_rtf": min(r["rtf"] for r in runs),
            "load_average": load,
            "runs": runs,
        }
    )
    atomic_write(out, json.dumps(entries, indent=1) + "\n")
    print(f"pooled {pooled:.0f}x real time (load {load[0]:.1f}-{load[1]:.1f}) -> {out}")


if __name__ == "__main__":
    main()
