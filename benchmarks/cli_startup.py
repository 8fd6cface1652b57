"""Start-up time of the ``evoplan`` command against a bare interpreter, in one run.

Times, interleaved round by round so machine load hits all alike, the wall-clock of:

- ``python -c pass`` (the floor: interpreter start and ``site``);
- ``python -m evoplan_gym.cli --help``;
- ``python -m evoplan_gym.cli stl show 'G(x <= 1)'``;

and reports each one's minimum and median over ``--repeats`` rounds, and how much each command
costs beyond the bare interpreter (issue 10's target: at most 0.3 s). The commands run in
``--tree`` (default: this checkout), so ``-m`` loads that tree's package; point it at another
checkout to measure a before/after pair.

Usage::

    python benchmarks/cli_startup.py [--repeats 20] [--tree .] [--out results/cli_startup.json]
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

from evoplan_gym.atomic_io import atomic_write

ROOT = Path(__file__).resolve().parent.parent
TARGET_S = 0.3
COMMANDS = {
    "python -c pass": ["-c", "pass"],
    "evoplan --help": ["-m", "evoplan_gym.cli", "--help"],
    "evoplan stl show 'G(x <= 1)'": ["-m", "evoplan_gym.cli", "stl", "show", "G(x <= 1)"],
}
BASELINE = "python -c pass"


def wall_s(args: list[str], tree: Path) -> float:
    """Seconds from spawning ``python ARGS`` in ``tree`` to its exit; fails on a non-zero exit."""
    start = time.perf_counter()
    subprocess.run([sys.executable, *args], cwd=tree, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=20, help="rounds of all commands (20)")
    parser.add_argument("--tree", type=Path, default=ROOT, help="checkout to run in (this one)")
    parser.add_argument("--out", type=Path, help="write the figures here as JSON")
    args = parser.parse_args()
    tree = args.tree.resolve()

    times: dict[str, list[float]] = {name: [] for name in COMMANDS}
    for _ in range(args.repeats):
        for name, command in COMMANDS.items():
            times[name].append(wall_s(command, tree))

    base_min = min(times[BASELINE])
    base_median = statistics.median(times[BASELINE])
    rows = {}
    print(f"{'command':<30} {'min s':>7} {'median s':>9} {'beyond pass (min / median)':>28}")
    for name, samples in times.items():
        low, mid = min(samples), statistics.median(samples)
        rows[name] = {
            "min_s": round(low, 4),
            "median_s": round(mid, 4),
            "beyond_pass_min_s": round(low - base_min, 4),
            "beyond_pass_median_s": round(mid - base_median, 4),
        }
        extra = f"{low - base_min:.3f} / {mid - base_median:.3f}" if name != BASELINE else "-"
        print(f"{name:<30} {low:>7.3f} {mid:>9.3f} {extra:>28}")
    missed = [
        name
        for name in COMMANDS
        if name != BASELINE and rows[name]["beyond_pass_median_s"] > TARGET_S
    ]
    print(f"target: <= {TARGET_S} s beyond `python -c pass`: " + (", ".join(missed) or "all met"))
    if args.out is not None:
        payload = {
            "command": "python benchmarks/cli_startup.py " + " ".join(sys.argv[1:]),
            "tree": "this checkout" if tree == ROOT else str(tree),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "repeats": args.repeats,
            "target_beyond_pass_s": TARGET_S,
            "commands": rows,
        }
        atomic_write(args.out, json.dumps(payload, indent=2) + "\n")


if __name__ == "__main__":
    main()
