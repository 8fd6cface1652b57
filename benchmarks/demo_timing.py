"""Time ``evoplan demo`` from a fresh start, and keep what it wrote under results/demo/.

Runs the demo as a subprocess from a folder outside the checkout (as a user would), into a new
``evoplan-demo/``, then copies its outputs (run files, table, figures, GIF) to ``--keep`` and
writes the wall-clock time, the CPU seconds of the demo and all its workers
(``RUSAGE_CHILDREN``), the load average before and after, and the demo's own printed breakdown
to ``results/demo_timing.json``. On a machine shared with other sessions the wall time depends
on the neighbours; CPU seconds / 2 is the wall time two idle cores would need at best.

    python benchmarks/demo_timing.py
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from evoplan_gym.atomic_io import atomic_write

ROOT = Path(__file__).resolve().parents[1]
BAR_S = 180


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", type=Path, default=ROOT / "results/demo")
    parser.add_argument("--out", type=Path, default=ROOT / "results/demo_timing.json")
    args = parser.parse_args()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # this checkout, not an installed copy
    with tempfile.TemporaryDirectory() as folder:
        load_before = os.getloadavg()
        start = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "-m", "evoplan_gym.cli", "demo"],
            cwd=folder,
            env=env,
            capture_output=True,
            text=True,
            check=False,
        )
        wall = time.perf_counter() - start
        load_after = os.getloadavg()
        usage = resource.getrusage(resource.RUSAGE_CHILDREN)
        if done.returncode != 0:
            raise SystemExit(f"evoplan demo failed ({done.returncode}):\n{done.stderr[-3000:]}")
        shutil.rmtree(args.keep, ignore_errors=True)
        shutil.copytree(Path(folder) / "evoplan-demo", args.keep)
    cpu = usage.ru_utime + usage.ru_stime
    printed = [line for line in done.stdout.splitlines() if line.strip()]
    report = {
        "command": "python benchmarks/demo_timing.py",
        "demo_command": (
            "evoplan demo (defaults: crowdnav-ppo, crowdnav_mined_delta05, 180 episodes, 2 workers)"
        ),
        "wall_s": round(wall, 1),
        "cpu_s_all_processes": round(cpu, 1),
        "idle_2_core_lower_bound_s": round(cpu / 2, 1),
        "bar_s": BAR_S,
        "wall_meets_bar": wall <= BAR_S,
        "load_average_1m": {"before": load_before[0], "after": load_after[0]},
        "cpu_count": os.cpu_count(),
        "demo_breakdown": printed[-1],
        "printed_table": printed,
    }
    atomic_write(args.out, json.dumps(report, indent=2) + "\n")
    print(json.dumps({k: report[k] for k in ("wall_s", "cpu_s_all_processes", "load_average_1m")}))


if __name__ == "__main__":
    main()
