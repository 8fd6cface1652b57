"""Batch STL robustness vs rtamt, in one process, on the paper's 17-clause social-nav formula.

Two figures:

1. Offline checking: robustness at t=0 of many traces (default 1,000 x 200 samples). rtamt
   evaluates one trace per call, its specification parsed once outside the timing; ours takes the
   whole batch in one ``robustness`` call. Prints traces/s for both, the ratio, and the largest
   disagreement over every trace.
2. The shield's inner loop: robustness at the first predicted sample of 4 candidates x 15 samples
   (10 past + 5 predicted), in microseconds per call, beside rtamt on the same 4 traces.

Both sides are warmed up first. Only the public API is called; nothing here knows the formula.

    python benchmarks/stl_robustness.py                 # the figures quoted in the notes
    python benchmarks/stl_robustness.py --traces 200    # quicker
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rtamt

from evoplan_gym.formula_file import load_formula
from evoplan_gym.stl import Atom, Formula
from evoplan_gym.stl.export import to_rtamt

FORMULA = Path(__file__).resolve().parents[1] / "configs" / "formulas" / "paper_scand.stl"


@dataclass
class Args:
    formula: Path
    traces: int
    samples: int
    repeats: int
    seed: int


def parse_args() -> Args:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--formula", type=Path, default=FORMULA, help="an .stl file")
    parser.add_argument("--traces", type=int, default=1000, help="traces in the offline batch")
    parser.add_argument("--samples", type=int, default=200, help="samples per offline trace")
    parser.add_argument("--repeats", type=int, default=20, help="timed repeats of our batch call")
    parser.add_argument("--seed", type=int, default=0)
    return Args(**vars(parser.parse_args()))


def atoms(formula: Formula) -> list[Atom]:
    if isinstance(formula, Atom):
        return [formula]
    return [atom for child in formula.children() for atom in atoms(child)]


def random_signals(formula: Formula, shape: tuple[int, int], seed: int) -> dict[str, np.ndarray]:
    """Smooth random walks starting on the safe side of each signal's first threshold, so that
    some traces satisfy the formula and some violate it."""
    rng = np.random.default_rng(seed)
    start = {}
    for atom in atoms(formula):
        start.setdefault(atom.signal, atom.threshold + 0.8 * atom.sign)
    steps = rng.normal(0.0, 0.03, (len(start), *shape))
    walks = np.cumsum(steps, axis=-1)
    return {name: origin + walks[i] for i, (name, origin) in enumerate(sorted(start.items()))}


def rtamt_spec(formula: Formula) -> rtamt.StlDiscreteTimeSpecification:
    spec = rtamt.StlDiscreteTimeSpecification()
    for name in sorted(formula.signals):
        spec.declare_var(name, "float")
    spec.spec = to_rtamt(formula)
    spec.parse()
    return spec


def rtamt_robustness(spec, signals: dict[str, np.ndarray], row: int, t: int = 0) -> float:
    """rtamt's robustness of trace ``row`` at sample ``t`` (it evaluates the whole trace)."""
    length = next(iter(signals.values())).shape[-1]
    dataset = {"time": list(range(length))}
    dataset.update({name: values[row].tolist() for name, values in signals.items()})
    return float(spec.evaluate(dataset)[t][1])


def per_call_seconds(call: Callable[[], object], repeats: int, calls: int = 1) -> float:
    """Median wall time of ``calls`` back-to-back calls, divided by ``calls``."""
    call()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            call()
        times.append((time.perf_counter() - start) / calls)
    return statistics.median(times)


def main() -> None:
    args = parse_args()
    formula = load_formula(args.formula)
    spec = rtamt_spec(formula)
    print(
        f"formula: {args.formula.name}, {len(formula.signals)} signals, "
        f"complexity {formula.complexity}"
    )

    signals = random_signals(formula, (args.traces, args.samples), args.seed)
    rtamt_robustness(spec, signals, 0)  # warm-up
    start = time.perf_counter()
    reference = np.array([rtamt_robustness(spec, signals, i) for i in range(args.traces)])
    rtamt_rate = args.traces / (time.perf_counter() - start)
    ours = formula.robustness(signals)
    ours_rate = args.traces / per_call_seconds(lambda: formula.robustness(signals), args.repeats)
    disagreement = float(np.max(np.abs(ours - reference)))
    print(f"\n[1] offline: {args.traces} traces x {args.samples} samples, robustness at t=0")
    print(f"    rtamt 0.4.10   {rtamt_rate:12,.0f} traces/s")
    print(f"    evoplan-gym    {ours_rate:12,.0f} traces/s")
    print(f"    ratio          {ours_rate / rtamt_rate:12,.0f} x")
    print(
        f"    agreement      max |ours - rtamt| = {disagreement:.1e} over {args.traces} traces "
        f"({np.mean(reference < 0):.0%} violate)"
    )

    past, horizon, candidates = 10, 5, 4
    window = random_signals(formula, (candidates, past + horizon), args.seed + 1)
    ours_us = 1e6 * per_call_seconds(
        lambda: formula.robustness(window, t=past), repeats=25, calls=400
    )

    def rtamt_step() -> list[float]:
        return [rtamt_robustness(spec, window, i, past) for i in range(candidates)]

    rtamt_us = 1e6 * per_call_seconds(rtamt_step, repeats=5, calls=5)
    step_disagreement = float(np.max(np.abs(formula.robustness(window, t=past) - rtamt_step())))
    print(
        f"\n[2] shield step: {candidates} candidates x {past + horizon} samples "
        f"({past} past + {horizon} predicted), robustness at t={past}"
    )
    print(f"    rtamt 0.4.10   {rtamt_us:12,.1f} us/call  (whole-trace evaluation)")
    print(f"    evoplan-gym    {ours_us:12,.1f} us/call")
    print(f"    ratio          {rtamt_us / ours_us:12,.0f} x")
    print(f"    agreement      max |ours - rtamt| = {step_disagreement:.1e}")


if __name__ == "__main__":
    main()
