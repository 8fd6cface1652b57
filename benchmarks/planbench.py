"""PlanBench Blocksworld: the evolutionary planner (offline symbolic proposer) vs Fast Downward.

Both planners run on the same instances in the same process, each timed from the PDDL files on
disk to a plan that unified-planning's validator accepts (parse with unified-planning, plan,
validate). Instance sets: the shared PlanBench Plain and Mystery instances (100 each), and
generated Randomized (4-5 blocks) and 6-15-block instances. Prints success rate (SR), median
times and the time ratio per set, writes the results as JSON and a plot of verified-prefix growth
over iterations on the hardest instances.

    python benchmarks/planbench.py --planbench-dir ../shared/benchmarks/planbench/blocksworld
"""

from __future__ import annotations

import argparse
import io
import json
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.planner.blocksworld import write_instances
from evoplan_gym.planner.evolution import EvolutionConfig
from evoplan_gym.planner.planbench import (
    EVOPLAN,
    FAST_DOWNWARD,
    PlanbenchReport,
    run_planbench,
)
from evoplan_gym.planner.solve import solve_files


@dataclass
class Args:
    planbench_dir: Path | None = None
    """folder with PlanBench's plain/ and mystery/ (skipped when not given)"""
    generated: int = 100
    """Randomized (4-5 blocks) instances to generate"""
    large: int = 50
    """6-15-block instances to generate"""
    seed: int = 0
    """seed of the generators and of the planner"""
    hardest: int = 5
    """instances (most iterations) whose verified-prefix growth is plotted"""
    out: Path = Path("results")
    """folder for planbench.json and planbench_prefix_growth.png"""


def parse_args() -> Args:
    defaults = Args()
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    for name, value in asdict(defaults).items():
        flag = "--" + name.replace("_", "-")
        kind = Path if name in ("planbench_dir", "out") else type(value)
        parser.add_argument(flag, type=kind, default=value)
    return Args(**vars(parser.parse_args()))


def report_line(report: PlanbenchReport) -> dict[str, float | str]:
    ours, fd = report.summary(EVOPLAN), report.summary(FAST_DOWNWARD)
    return {
        "set": report.variant,
        "instances": ours.instances,
        "evoplan_sr": ours.success_rate,
        "fd_sr": fd.success_rate,
        "evoplan_median_s": ours.median_s,
        "fd_median_s": fd.median_s,
        "ratio": ours.median_s / fd.median_s,
        "evoplan_median_iterations": ours.median_iterations or 0.0,
    }


def plot_prefix_growth(
    report: PlanbenchReport, config: EvolutionConfig, k: int, path: Path
) -> None:
    """Re-run the k instances that took most iterations (same seed, same run) and plot them."""
    rows = [r for r in report.results if r.planner == EVOPLAN and r.iterations is not None]
    hardest = sorted(rows, key=lambda r: r.iterations or 0, reverse=True)[:k]
    folder = Path(report.directory)
    figure, axes = plt.subplots(figsize=(7, 4))
    for row in hardest:
        run = solve_files(folder / "domain.pddl", folder / row.instance, config=config)
        log = run.result.log
        axes.step(
            [e.iteration for e in log],
            [e.best_validated_prefix for e in log],
            where="post",
            label=f"{row.instance} ({len(run.result.best.result.steps)} steps)",
        )
    axes.set_xlabel("iteration")
    axes.set_ylabel("validated prefix of the best plan (steps)")
    axes.set_title(f"Verified-prefix growth, hardest {report.variant} instances")
    axes.legend(fontsize="small")
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=120, bbox_inches="tight")
    plt.close(figure)
    atomic_write(path, buffer.getvalue())


def main() -> None:
    args = parse_args()
    config = EvolutionConfig(seed=args.seed)
    reports: list[PlanbenchReport] = []
    if args.planbench_dir is not None:
        for variant in ("plain", "mystery"):
            reports.append(run_planbench(args.planbench_dir, variant=variant, config=config))
    with tempfile.TemporaryDirectory() as scratch:
        randomized, large = Path(scratch) / "randomized", Path(scratch) / "large"
        write_instances(randomized, "randomized", [4, 5], count=args.generated, seed=args.seed)
        write_instances(large, "plain", list(range(6, 16)), count=args.large, seed=args.seed + 1)
        reports.append(run_planbench(randomized, variant="randomized", config=config))
        large_report = run_planbench(large, variant="plain", config=config)
        large_report = PlanbenchReport("6-15 blocks", large_report.directory, large_report.results)
        reports.append(large_report)
        plot = args.out / "planbench_prefix_growth.png"
        plot_prefix_growth(large_report, config, args.hardest, plot)

    lines = [report_line(report) for report in reports]
    print(f"\n{'set':<12} {'n':>4} {'SR ours':>8} {'SR FD':>7} {'ours s':>8} {'FD s':>7} "
          f"{'ratio':>6} {'iters':>6}")  # fmt: skip
    for line in lines:
        print(
            f"{line['set']:<12} {line['instances']:>4} {line['evoplan_sr']:>8.1%} "
            f"{line['fd_sr']:>7.1%} {line['evoplan_median_s']:>8.3f} {line['fd_median_s']:>7.3f} "
            f"{line['ratio']:>6.2f} {line['evoplan_median_iterations']:>6g}"
        )
    payload = {"args": {k: str(v) for k, v in asdict(args).items()}, "summary": lines,
               "results": {r.variant: [asdict(x) for x in r.results] for r in reports}}  # fmt: skip
    atomic_write(args.out / "planbench.json", json.dumps(payload, indent=2) + "\n")
    print(f"\nwrote {args.out / 'planbench.json'} and {plot}")


if __name__ == "__main__":
    main()
