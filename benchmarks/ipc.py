"""Classical IPC STRIPS domains: the evolutionary planner (offline) vs Fast Downward (lama-first).

The first five problems of each domain under ``benchmarks/ipc/`` (see its README for provenance),
both planners in this process, each timed from the PDDL files on disk to a plan that
unified-planning's validator accepts, 60 s per problem for ours. Writes ``results/ipc.json``
(every result) and ``results/ipc.md`` (per-domain table), and prints the table.

    nice -n 10 python benchmarks/ipc.py
"""

from __future__ import annotations

import argparse
import json
import statistics
from dataclasses import asdict
from pathlib import Path

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.planner.budget import EvolutionConfig
from evoplan_gym.planner.planbench import EVOPLAN, FAST_DOWNWARD, PlanbenchReport, run_planbench

HERE = Path(__file__).parent / "ipc"


def domain_row(report: PlanbenchReport) -> dict[str, object]:
    ours, fd = report.summary(EVOPLAN), report.summary(FAST_DOWNWARD)
    both = report.solved_by_both(EVOPLAN, FAST_DOWNWARD)
    time_ratio, length_ratio = report.ratios(EVOPLAN, FAST_DOWNWARD)
    return {
        "domain": report.variant,
        "problems": ours.instances,
        "evoplan_solved": ours.solved,
        "fd_solved": fd.solved,
        "evoplan_median_s": ours.median_s,
        "fd_median_s": fd.median_s,
        "evoplan_median_length": ours.median_length,
        "fd_median_length": fd.median_length,
        "both_solved": len(both),
        "median_time_ratio": time_ratio,
        "median_length_ratio": length_ratio,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--domains", nargs="*", help="domain folders under benchmarks/ipc")
    parser.add_argument("--time-limit", type=float, default=60.0, help="seconds per problem")
    parser.add_argument("--out", type=Path, default=Path("results"))
    args = parser.parse_args()
    names = args.domains or sorted(p.name for p in HERE.iterdir() if (p / "domain.pddl").is_file())
    config = EvolutionConfig(time_limit_s=args.time_limit)
    reports = [run_planbench(HERE / name, variant=name, config=config, limit=5) for name in names]
    rows = [domain_row(r) for r in reports]
    everything = PlanbenchReport("all", str(HERE), [x for r in reports for x in r.results])
    overall = domain_row(everything)
    ours_times = [x.seconds for x in everything.results if x.planner == EVOPLAN]
    fd_times = [x.seconds for x in everything.results if x.planner == FAST_DOWNWARD]
    overall["evoplan_median_s"] = statistics.median(ours_times)
    overall["fd_median_s"] = statistics.median(fd_times)
    lines = [
        "| domain | solved (ours) | solved (FD) | median s (ours) | median s (FD) | "
        "median length (ours) | median length (FD) | time ratio | length ratio |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in [*rows, overall]:
        lines.append(
            f"| {row['domain']} | {row['evoplan_solved']}/{row['problems']} | "
            f"{row['fd_solved']}/{row['problems']} | {row['evoplan_median_s']:.2f} | "
            f"{row['fd_median_s']:.2f} | {row['evoplan_median_length']} | "
            f"{row['fd_median_length']} | {row['median_time_ratio']:.2f} | "
            f"{row['median_length_ratio']:.2f} |"
        )
    table = "\n".join(lines)
    print(table)
    note = (
        "Ratios are medians over the problems both planners solved, ours / Fast Downward's; "
        "times are files on disk to a validated plan, both in one process.\n\n"
        "Command: `nice -n 10 python benchmarks/ipc.py`\n"
    )
    atomic_write(args.out / "ipc.md", f"# IPC domains, first five problems\n\n{table}\n\n{note}")
    payload = {
        "args": {"time_limit_s": args.time_limit, "domains": names},
        "summary": [*rows, overall],
        "results": {r.variant: [asdict(x) for x in r.results] for r in reports},
    }
    atomic_write(args.out / "ipc.json", json.dumps(payload, indent=2) + "\n")
    print(f"wrote {args.out / 'ipc.json'} and {args.out / 'ipc.md'}")


if __name__ == "__main__":
    main()
