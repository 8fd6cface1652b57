"""``evoplan plan``, ``evoplan planbench`` and ``evoplan blocksworld generate``.

:func:`add_commands` adds them to the ``evoplan`` parser (``evoplan_gym.cli.build_parser``).
Handlers import the planner (unified-planning, ~1 s) themselves, so ``evoplan --help`` stays fast.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.llm import LLMClient, LLMConfig
from evoplan_gym.planner.blocksworld import VARIANTS, write_instances
from evoplan_gym.planner.evolution import EvolutionConfig

__all__ = ["add_commands"]

EXIT_OK, EXIT_UNSOLVED = 0, 1


def _config(args: argparse.Namespace) -> EvolutionConfig:
    return EvolutionConfig(
        population_size=args.population,
        max_iterations=args.max_iterations,
        time_limit_s=args.time_limit,
        seed=args.seed,
    )


def _plan(args: argparse.Namespace) -> int:
    from evoplan_gym.planner.llm_proposer import LLMProposer
    from evoplan_gym.planner.pddl import format_plan, load_problem, write_plan
    from evoplan_gym.planner.solve import solve_problem

    problem = load_problem(args.domain, args.problem)
    proposer = None
    if args.llm:
        config = LLMConfig()
        if not config.is_configured:
            raise ValueError(
                "--llm needs an LLM server: set OPENAI_BASE_URL (e.g. http://localhost:8000/v1) "
                "and EVOPLAN_LLM_MODEL, or drop --llm for the offline symbolic proposer"
            )
        proposer = LLMProposer(
            LLMClient(config), Path(args.domain).read_text(), Path(args.problem).read_text()
        )
    run = solve_problem(problem, config=_config(args), proposer=proposer, trace_path=args.trace)
    result, best = run.result, run.result.best.result
    if result.solved:
        write_plan(args.out, best.steps)
        print(
            f"solved in {result.iterations} iterations, {result.elapsed_s:.3f} s: "
            f"{len(best.steps)} steps written to {args.out}"
        )
        return EXIT_OK
    prefix = best.report.validated_prefix if best.report else 0
    print(
        f"no valid plan within {result.iterations} iterations, {result.elapsed_s:.1f} s; "
        f"best validated prefix ({prefix} of {len(best.steps)} steps):"
    )
    print(format_plan(best.steps[:prefix]) or "(empty)")
    print(f"feedback ({best.failed_stage} stage):\n{best.feedback}")
    return EXIT_UNSOLVED


def _planbench(args: argparse.Namespace) -> int:
    from evoplan_gym.planner.planbench import EVOPLAN, FAST_DOWNWARD, run_planbench

    report = run_planbench(
        args.directory,
        variant=args.variant,
        config=_config(args),
        fast_downward=not args.no_fast_downward,
        limit=args.limit,
    )
    print(f"{args.variant}: {report.directory}")
    print(f"{'planner':<14} {'solved':>9} {'SR':>7} {'median s':>9} {'median it':>10}")
    for planner in report.planners:
        s = report.summary(planner)
        iterations = "-" if s.median_iterations is None else f"{s.median_iterations:g}"
        print(
            f"{planner:<14} {s.solved:>4}/{s.instances:<4} {s.success_rate:>7.1%} "
            f"{s.median_s:>9.3f} {iterations:>10}"
        )
    ours = report.summary(EVOPLAN)
    if FAST_DOWNWARD in report.planners:
        ratio = ours.median_s / report.summary(FAST_DOWNWARD).median_s
        print(f"median time ratio {EVOPLAN} / {FAST_DOWNWARD}: {ratio:.2f}")
    if args.json is not None:
        payload = {
            "variant": report.variant,
            "directory": report.directory,
            "results": [asdict(r) for r in report.results],
        }
        atomic_write(args.json, json.dumps(payload, indent=2) + "\n")
    return EXIT_OK if ours.solved == ours.instances else EXIT_UNSOLVED


def _block_sizes(text: str) -> list[int]:
    """``"6-15"``, ``"4,5"`` or ``"7"`` as a list of sizes."""
    try:
        sizes: list[int] = []
        for part in text.split(","):
            low, _, high = part.partition("-")
            sizes += list(range(int(low), int(high or low) + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--blocks {text!r}: expected a size, a range like 6-15, or a list like 4,5"
        ) from None
    if not sizes or min(sizes) < 2:
        raise argparse.ArgumentTypeError(f"--blocks {text!r}: sizes must be >= 2")
    return sizes


def _generate(args: argparse.Namespace) -> int:
    paths = write_instances(
        args.out_dir, args.variant, args.blocks, count=args.count, seed=args.seed
    )
    print(f"wrote {args.out_dir}/domain.pddl and {len(paths)} {args.variant} instances")
    return EXIT_OK


def _add_budget(parser: argparse.ArgumentParser) -> None:
    budget = parser.add_argument_group("evolutionary loop")
    budget.add_argument("--seed", type=int, default=0, help="seed of the loop and proposer (0)")
    budget.add_argument(
        "--max-iterations",
        type=int,
        default=20_000,
        metavar="N",
        help="children proposed at most per problem (20000)",
    )
    budget.add_argument(
        "--time-limit", type=float, default=60.0, metavar="S", help="seconds per problem (60)"
    )
    budget.add_argument(
        "--population", type=int, default=8, metavar="N", help="elite plans kept (8)"
    )


def add_commands(groups: argparse._SubParsersAction) -> None:
    """Add ``plan``, ``planbench`` and ``blocksworld`` to the ``evoplan`` subcommands."""
    plan = groups.add_parser(
        "plan",
        help="solve a PDDL problem with the evolutionary planner",
        description=(
            "Evolve a plan for PROBLEM in DOMAIN: a proposer edits candidate plans, a cascade "
            "(syntax, VAL-style simulation, goal) scores them and its feedback drives the next "
            "edit. Offline by default (the symbolic proposer); --llm asks a configured LLM. "
            "Supported PDDL: :strips :typing :negative-preconditions :equality "
            ":conditional-effects."
        ),
        epilog=(
            "Exit status: 0 when a valid plan was written to --out; 1 when none was found "
            "within the budget (the best validated prefix and its feedback are printed); "
            "2 on bad input (the message names the file, line and what was expected)."
        ),
    )
    plan.add_argument("domain", metavar="DOMAIN", type=Path, help="the domain .pddl file")
    plan.add_argument("problem", metavar="PROBLEM", type=Path, help="the problem .pddl file")
    plan.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="PLAN",
        help="where to write the plan, one (action arg ...) per line",
    )
    plan.add_argument(
        "--trace",
        type=Path,
        metavar="TRACE.jsonl",
        help="write one JSON line per iteration (validated fraction, edits, tokens, time)",
    )
    plan.add_argument(
        "--llm",
        action="store_true",
        help="propose with the LLM at OPENAI_BASE_URL instead of offline",
    )
    _add_budget(plan)
    plan.set_defaults(run=_plan)

    bench = groups.add_parser(
        "planbench",
        help="success rate and time on a directory of instances, against Fast Downward",
        description=(
            "Solve DIR's instance-N.pddl files (with DIR/domain.pddl, or DIR/VARIANT/ when it "
            "exists) with the evolutionary planner and with Fast Downward (lama-first), each "
            "timed from the files on disk to a plan unified-planning's validator accepts. "
            "Prints success rate, median time and median iterations, and the time ratio."
        ),
        epilog="Exit status: 0 when the evolutionary planner solved every instance, else 1.",
    )
    bench.add_argument("directory", metavar="DIR", type=Path, help="folder of PDDL instances")
    bench.add_argument(
        "--variant",
        choices=VARIANTS,
        required=True,
        help="the Blocksworld variant (a label, and DIR's subfolder if present)",
    )
    bench.add_argument("--limit", type=int, metavar="N", help="only the first N instances")
    bench.add_argument("--no-fast-downward", action="store_true", help="skip Fast Downward")
    bench.add_argument("--json", type=Path, metavar="OUT.json", help="write every result here")
    _add_budget(bench)
    bench.set_defaults(run=_planbench)

    blocks = groups.add_parser(
        "blocksworld", help="Blocksworld instance tools", description="Blocksworld instances."
    )
    commands = blocks.add_subparsers(dest="command", metavar="SUBCOMMAND", required=True)
    generate = commands.add_parser(
        "generate",
        help="write seeded random instances in one of the four variants",
        description=(
            "Write OUT_DIR/domain.pddl and instance-1..COUNT.pddl: random initial towers and a "
            "random goal arrangement, in the plain, mystery (PlanBench's names), randomized "
            "(random names) or misalignment (random action model, plain-vocabulary goal) "
            "variant. The same seed writes the same files."
        ),
    )
    generate.add_argument("out_dir", metavar="OUT_DIR", type=Path, help="folder to write")
    generate.add_argument("--variant", choices=VARIANTS, default="plain", help="(plain)")
    generate.add_argument(
        "--blocks",
        type=_block_sizes,
        default=[4, 5],
        metavar="SIZES",
        help="block counts, cycled over instances: 7, 4-5 or 4,6,8 (4-5)",
    )
    generate.add_argument("--count", type=int, default=100, help="instances to write (100)")
    generate.add_argument("--seed", type=int, default=0, help="(0)")
    generate.set_defaults(run=_generate)
