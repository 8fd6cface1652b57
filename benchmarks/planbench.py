"""PlanBench Blocksworld: the evolutionary planner (offline symbolic proposer) vs Fast Downward.

Both planners run on the same instances in the same process, each timed from the PDDL files on
disk to a plan that unified-planning's validator accepts (parse with unified-planning, plan,
validate). Instance sets: the shared PlanBench Plain and Mystery instances (100 each), PlanBench
Misalignment built from the Plain instances (domain and initial state renamed to a random
vocabulary, goal left in the plain one), and generated Randomized and Misalignment (4-5 blocks)
and 6-15-block instances. Prints success rate (SR), median times, plan lengths and the ratios
over instances both solved; writes ``planbench.json``, ``planbench.md`` (the paper's table
layout, its reported rows quoted beside ours) and a plot of verified-prefix growth.

    nice -n 10 python benchmarks/planbench.py \
        --planbench-dir ../shared/benchmarks/planbench/blocksworld
"""

from __future__ import annotations

import argparse
import io
import json
import random
import re
import sys
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.planner.blocksworld import (
    PLAIN,
    Vocabulary,
    random_vocabulary,
    render_domain,
    write_instances,
)
from evoplan_gym.planner.budget import EvolutionConfig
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


#: The paper's Table (closed-world Blocksworld): (# tokens, SR %) per variant, quoted as printed.
PAPER_ROWS = {
    "GPT-4o": ["982,602", "34", "834,890", "0", "835,974", "0", "937,905", "27"],
    "Gemini-2.0 Flash": ["928,024", "18", "834,060", "1", "835,824", "0", "939,950", "23"],
    "LLaMA-3.1": ["963,565", "44", "841,791", "0", "842,622", "0", "950,490", "42"],
    "NL-PDDL": ["-", "70", "-", "70", "-", "70", "11,656", "70"],
    "Fast Downward (upper bound)": ["-", "100", "-", "100", "-", "100", "0", "0"],
    "EvoPlan (Qwen3-32B)": ["273,400", "99.7", "1,690,032", "74.0", "456,100", "78.7",
                            "341,400", "100"],
    "EvoPlan (gpt-oss-120b)": ["256,500", "100", "363,100", "76.7", "301,100", "100",
                               "398,800", "98"],
}  # fmt: skip
TABLE_VARIANTS = ("plain", "mystery", "randomized", "misalignment (PlanBench)")


def misaligned_copy(source: Path, out: Path, vocabulary: Vocabulary) -> None:
    """PlanBench instances with domain and initial state renamed, the goal left in Plain's."""
    renames = {getattr(PLAIN, f): getattr(vocabulary, f) for f in PLAIN.__dataclass_fields__}
    names = re.compile(r"\b(" + "|".join(map(re.escape, sorted(renames, key=len, reverse=True)))
                       + r")\b")  # fmt: skip
    atomic_write(out / "domain.pddl", render_domain(vocabulary))
    for path in sorted(source.glob("instance-*.pddl")):
        text = path.read_text()
        goal = text.index("(:goal")
        head = names.sub(lambda m: renames[m[0]], text[:goal])
        atomic_write(out / path.name, head + text[goal:])


def report_line(report: PlanbenchReport) -> dict[str, float | str | None]:
    ours, fd = report.summary(EVOPLAN), report.summary(FAST_DOWNWARD)
    time_ratio, length_ratio = report.ratios(EVOPLAN, FAST_DOWNWARD)
    return {
        "set": report.variant,
        "instances": ours.instances,
        "evoplan_sr": ours.success_rate,
        "fd_sr": fd.success_rate,
        "evoplan_median_s": ours.median_s,
        "fd_median_s": fd.median_s,
        "evoplan_median_length": ours.median_length,
        "fd_median_length": fd.median_length,
        "both_solved": len(report.solved_by_both(EVOPLAN, FAST_DOWNWARD)),
        "time_ratio_both_solved": time_ratio,
        "length_ratio_both_solved": length_ratio,
        "evoplan_tokens": ours.tokens,
        "evoplan_median_iterations": ours.median_iterations or 0.0,
    }


def paper_table(lines: list[dict[str, float | str | None]]) -> str:
    """The paper's layout: # tokens and SR per variant; quoted rows marked, ours measured."""
    by_set = {line["set"]: line for line in lines}
    header = "| Method | " + " | ".join(f"{v} # Tok. | {v} SR" for v in TABLE_VARIANTS) + " |"
    rows = [header, "|---" * (1 + 2 * len(TABLE_VARIANTS)) + "|"]
    for name, cells in PAPER_ROWS.items():
        quoted = [f"{c}%" if i % 2 else c for i, c in enumerate(cells)]
        rows.append(f"| {name} (quoted from the paper) | " + " | ".join(quoted) + " |")

    def measured(key: str, tokens: bool) -> list[str]:
        out = []
        for v in TABLE_VARIANTS:
            line = by_set.get(v)
            sr = "-" if line is None else f"{100 * float(line[key] or 0):.1f}%"
            out += ["0" if tokens and line is not None else "-", sr]
        return out

    rows.append("| Fast Downward lama-first (measured here) | "
                + " | ".join(measured("fd_sr", False)) + " |")  # fmt: skip
    rows.append("| EvoPlan offline symbolic proposer (measured here) | "
                + " | ".join(measured("evoplan_sr", True)) + " |")  # fmt: skip
    rows.append("| EvoPlan LLM proposer | " + " | ".join(["not run"] * 8)
                + " |")  # fmt: skip
    return "\n".join(rows)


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
        assert run.result is not None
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
    with tempfile.TemporaryDirectory() as scratch:
        cache = Path(scratch) / "cache"
        if args.planbench_dir is not None:
            for variant in ("plain", "mystery"):
                reports.append(run_planbench(args.planbench_dir, variant=variant, config=config))
            misaligned = Path(scratch) / "misaligned-planbench"
            vocabulary = random_vocabulary(random.Random(args.seed))
            misaligned_copy(args.planbench_dir / "plain", misaligned, vocabulary)
            report = run_planbench(misaligned, config=config, cache_dir=cache)
            reports.append(PlanbenchReport("misalignment (PlanBench)", report.directory,
                                           report.results))  # fmt: skip
        randomized, large = Path(scratch) / "randomized", Path(scratch) / "large"
        generated_mis = Path(scratch) / "misalignment"
        write_instances(randomized, "randomized", [4, 5], count=args.generated, seed=args.seed)
        write_instances(generated_mis, "misalignment", [4, 5], count=args.generated,
                        seed=args.seed + 2)  # fmt: skip
        report = run_planbench(generated_mis, config=config, cache_dir=cache)
        reports.append(PlanbenchReport("misalignment (generated)", report.directory,
                                       report.results))  # fmt: skip
        write_instances(large, "plain", list(range(6, 16)), count=args.large, seed=args.seed + 1)
        reports.append(run_planbench(randomized, variant="randomized", config=config))
        large_report = run_planbench(large, variant="plain", config=config)
        large_report = PlanbenchReport("6-15 blocks", large_report.directory, large_report.results)
        reports.append(large_report)
        plot = args.out / "planbench_prefix_growth.png"
        plot_prefix_growth(large_report, config, args.hardest, plot)

    lines = [report_line(report) for report in reports]
    summary = [
        "| set | n | SR ours | SR FD | median s ours | median s FD | median len ours | "
        "median len FD | both solved | time ratio | length ratio |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for line in lines:
        summary.append(
            f"| {line['set']} | {line['instances']} | {float(line['evoplan_sr'] or 0):.1%} | "
            f"{float(line['fd_sr'] or 0):.1%} | {float(line['evoplan_median_s'] or 0):.3f} | "
            f"{float(line['fd_median_s'] or 0):.3f} | {line['evoplan_median_length']} | "
            f"{line['fd_median_length']} | {line['both_solved']} | "
            f"{float(line['time_ratio_both_solved'] or 0):.2f} | "
            f"{float(line['length_ratio_both_solved'] or 0):.2f} |"
        )
    table = paper_table(lines)
    command = " ".join(sys.argv[1:])
    print("\n".join(summary) + "\n\n" + table)
    atomic_write(
        args.out / "planbench.md",
        "# PlanBench Blocksworld\n\n" + table + "\n\nTokens and SR per N=100 instances; "
        "quoted rows are the paper's Table (closed-world Blocksworld); the LLM proposer was not "
        "run (no model server is reachable here). Ratios are medians over instances both "
        "solved (ours / Fast Downward).\n\n"
        + "\n".join(summary)
        + f"\n\nCommand: `nice -n 10 python benchmarks/planbench.py {command}`\n",
    )
    payload = {"args": {k: str(v) for k, v in asdict(args).items()}, "summary": lines,
               "results": {r.variant: [asdict(x) for x in r.results] for r in reports}}  # fmt: skip
    atomic_write(args.out / "planbench.json", json.dumps(payload, indent=2) + "\n")
    print(f"\nwrote {args.out / 'planbench.json'}, planbench.md and {plot}")


if __name__ == "__main__":
    main()
