"""Start-up time of the ``evoplan`` command against a bare interpreter, in one run.

Times, interleaved round by round so that machine load hits all alike, the wall-clock of:

- ``python -c pass`` (the floor: interpreter start and ``site``);
- ``python -m evoplan_gym.cli --help``;
- ``python -m evoplan_gym.cli stl show 'G(x <= 1)'``;

and reports each one's minimum and median over ``--repeats`` rounds, and what each command costs
beyond the bare interpreter (issue 10's target: at most 0.3 s). The commands run in this checkout
(``-m`` loads its package); ``--before DIR`` also times them in another checkout, e.g. an older
commit unpacked with ``git archive COMMIT | tar -x -C DIR``, in the same rounds.

Usage::

    python benchmarks/cli_startup.py [--repeats 20] [--before DIR] [--out results/cli_startup.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from evoplan_gym.atomic_io import atomic_write

ROOT = Path(__file__).resolve().parent.parent
TARGET_S = 0.3
BASELINE = "python -c pass"
COMMANDS = {
    "evoplan --help": ["-m", "evoplan_gym.cli", "--help"],
    "evoplan stl show 'G(x <= 1)'": ["-m", "evoplan_gym.cli", "stl", "show", "G(x <= 1)"],
}


def wall_s(args: list[str], tree: Path) -> float:
    """Seconds from spawning ``python ARGS`` in ``tree`` to its exit; fails on a non-zero exit."""
    start = time.perf_counter()
    subprocess.run([sys.executable, *args], cwd=tree, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def summary(samples: list[float], baseline: list[float]) -> dict[str, float]:
    low, mid = min(samples), statistics.median(samples)
    return {
        "min_s": round(low, 4),
        "median_s": round(mid, 4),
        "beyond_pass_min_s": round(low - min(baseline), 4),
        "beyond_pass_median_s": round(mid - statistics.median(baseline), 4),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=20, help="rounds of all commands (20)")
    parser.add_argument("--before", type=Path, metavar="DIR", help="another checkout to time too")
    parser.add_argument("--out", type=Path, help="write the figures here as JSON")
    args = parser.parse_args()
    trees = {"this checkout": ROOT}
    if args.before is not None:
        trees["before"] = args.before.resolve()

    baseline: list[float] = []
    times: dict[str, dict[str, list[float]]] = {t: {c: [] for c in COMMANDS} for t in trees}
    for _ in range(args.repeats):
        baseline.append(wall_s(["-c", "pass"], ROOT))
        for tree_name, tree in trees.items():
            for name, command in COMMANDS.items():
                times[tree_name][name].append(wall_s(command, tree))

    results: dict[str, Any] = {BASELINE: summary(baseline, baseline)}
    print(f"{'tree':<14} {'command':<30} {'min s':>7} {'median s':>9} {'beyond pass':>12}")
    print(f"{'':<14} {BASELINE:<30} {min(baseline):>7.3f} {statistics.median(baseline):>9.3f}")
    missed = []
    for tree_name, per_command in times.items():
        rows = {name: summary(samples, baseline) for name, samples in per_command.items()}
        results[tree_name] = rows
        for name, row in rows.items():
            print(
                f"{tree_name:<14} {name:<30} {row['min_s']:>7.3f} {row['median_s']:>9.3f} "
                f"{row['beyond_pass_median_s']:>12.3f}"
            )
            if tree_name == "this checkout" and row["beyond_pass_median_s"] > TARGET_S:
                missed.append(name)
    print(f"target, medians <= {TARGET_S} s beyond `{BASELINE}`: {', '.join(missed) or 'met'}")
    if args.out is not None:
        payload = {
            "command": " ".join(["python benchmarks/cli_startup.py", *sys.argv[1:]]),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "repeats": args.repeats,
            "target_beyond_pass_s": TARGET_S,
            "target_met": not missed,
            "results": results,
        }
        atomic_write(args.out, json.dumps(payload, indent=2) + "\n")


if __name__ == "__main__":
    main()
