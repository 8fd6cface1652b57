"""Start-up time of the ``evoplan`` command against a bare interpreter, in one run.

Times, interleaved round by round so that machine load hits all alike, the wall-clock of:

- ``python -c pass`` (the floor: interpreter start and ``site``);
- ``python -m evoplan_gym.cli --help``;
- ``python -m evoplan_gym.cli stl show 'G(x <= 1)'``;

and reports each one's minimum and median over ``--repeats`` rounds, and what each command costs
beyond the bare interpreter (issue 10's target: at most 0.3 s). Wall-clock is what a user waits
for, but on a shared machine it grows with the load of other processes (recorded as the load
average); the CPU time (user + system) of the command barely does, so both are reported and the
target is judged on the wall-clock medians. The commands run in this checkout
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
import resource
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


def timed(args: list[str], tree: Path) -> tuple[float, float]:
    """Wall-clock and CPU seconds of ``python ARGS`` run in ``tree``; fails on a non-zero exit."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([sys.executable, *args], cwd=tree, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return wall, cpu


def summary(samples: list[tuple[float, float]], baseline: list[tuple[float, float]]) -> Any:
    """Min and median of wall-clock and CPU seconds, and each beyond the baseline's."""
    row = {}
    for index, kind in enumerate(("wall", "cpu")):
        own = [sample[index] for sample in samples]
        base = [sample[index] for sample in baseline]
        low, mid = min(own), statistics.median(own)
        row[kind] = {
            "min_s": round(low, 4),
            "median_s": round(mid, 4),
            "beyond_pass_min_s": round(low - min(base), 4),
            "beyond_pass_median_s": round(mid - statistics.median(base), 4),
        }
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=20, help="rounds of all commands (20)")
    parser.add_argument("--before", type=Path, metavar="DIR", help="another checkout to time too")
    parser.add_argument("--out", type=Path, help="write the figures here as JSON")
    args = parser.parse_args()
    trees = {"this checkout": ROOT}
    if args.before is not None:
        trees["before"] = args.before.resolve()

    load_before = os.getloadavg()[0]
    baseline: list[tuple[float, float]] = []
    times: dict[str, dict[str, list[tuple[float, float]]]] = {
        tree: {name: [] for name in COMMANDS} for tree in trees
    }
    for _ in range(args.repeats):
        baseline.append(timed(["-c", "pass"], ROOT))
        for tree_name, tree in trees.items():
            for name, command in COMMANDS.items():
                times[tree_name][name].append(timed(command, tree))
    load = [round(load_before, 2), round(os.getloadavg()[0], 2)]

    results: dict[str, Any] = {BASELINE: summary(baseline, baseline)}
    print(f"1-minute load average {load[0]} before, {load[1]} after; medians, s:")
    print(f"{'tree':<14} {'command':<30} {'wall':>6} {'beyond':>7} {'cpu':>6} {'beyond':>7}")
    base = results[BASELINE]
    print(
        f"{'':<14} {BASELINE:<30} {base['wall']['median_s']:>6.3f} {'':>7} "
        f"{base['cpu']['median_s']:>6.3f}"
    )
    missed = []
    for tree_name, per_command in times.items():
        rows = {name: summary(samples, baseline) for name, samples in per_command.items()}
        results[tree_name] = rows
        for name, row in rows.items():
            wall, cpu = row["wall"], row["cpu"]
            print(
                f"{tree_name:<14} {name:<30} {wall['median_s']:>6.3f} "
                f"{wall['beyond_pass_median_s']:>7.3f} {cpu['median_s']:>6.3f} "
                f"{cpu['beyond_pass_median_s']:>7.3f}"
            )
            if tree_name == "this checkout" and wall["beyond_pass_median_s"] > TARGET_S:
                missed.append(name)
    print(f"target, wall medians <= {TARGET_S} s beyond `{BASELINE}`: {', '.join(missed) or 'met'}")
    if args.out is not None:
        payload = {
            "command": " ".join(["python benchmarks/cli_startup.py", *sys.argv[1:]]),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "repeats": args.repeats,
            "load_average_1min_before_after": load,
            "target_beyond_pass_s": TARGET_S,
            "target_met": not missed,
            "results": results,
        }
        atomic_write(args.out, json.dumps(payload, indent=2) + "\n")


if __name__ == "__main__":
    main()
