"""Interleaved A/B of Driving-v0 step rates: base tree vs new tree, CPU time (process_time) and
wall time, alternating trees per round; prints the best per tree and config."""

import json
import subprocess
import sys

TREES = {"before": "/tmp/base", "after": "/work/wt/driving-layout"}
CHILD = r"""
import sys, time, json
tree = sys.argv[1]
sys.path.insert(0, tree); sys.path.insert(0, tree + "/benchmarks")
import driving_steps as ds
assert ds.__file__.startswith(tree)
configs = {
    "single": {"split": "eval", "terminate_on_collision": False, "layout": "single"},
    "grid": {"split": "eval", "terminate_on_collision": False, "layout": "grid"},
    "fast_single": {"split": "eval", "terminate_on_collision": False, "layout": "single",
                    "simulation_frequency": 5, "decision_period": 5, "max_vehicles": 15},
}
out = {}
for name, cfg in configs.items():
    real = time.perf_counter
    time.perf_counter = time.process_time
    cpu = ds.measure("evoplan/Driving-v0", int(sys.argv[2]), config=cfg).decisions
    time.perf_counter = real
    wall = ds.measure("evoplan/Driving-v0", int(sys.argv[2]), config=cfg).decisions
    out[name] = (cpu, wall)
print(json.dumps(out))
"""
rounds, decisions = int(sys.argv[1]), int(sys.argv[2])
best = {}
for r in range(rounds):
    order = ("before", "after") if r % 2 == 0 else ("after", "before")
    for tree in order:
        res = json.loads(
            subprocess.run(
                [sys.executable, "-c", CHILD, TREES[tree], str(decisions)],
                capture_output=True,
                text=True,
                check=True,
            )
            .stdout.strip()
            .splitlines()[-1]
        )
        print(r, tree, {k: (round(c, 1), round(w, 1)) for k, (c, w) in res.items()}, flush=True)
        for k, (c, w) in res.items():
            b = best.setdefault((tree, k), [0.0, 0.0])
            b[0], b[1] = max(b[0], c), max(b[1], w)
print("best (cpu-time decisions/s, wall decisions/s):")
for k in ("single", "grid", "fast_single"):
    bc, bw = best[("before", k)]
    ac, aw = best[("after", k)]
    print(
        f"  {k:12s} before {bc:6.1f} / {bw:6.1f}   after {ac:6.1f} / {aw:6.1f}   "
        f"cpu ratio {ac / bc:.3f}"
    )
