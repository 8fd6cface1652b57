"""``evoplan plan``, ``evoplan planbench`` and ``evoplan blocksworld generate``.

:func:`add_commands` adds them to the ``evoplan`` parser (``evoplan_gym.cli.build_parser``);
each handler imports the planner when it runs, so ``evoplan --help`` stays fast. The loop's
budget flags take their defaults from :class:`~evoplan_gym.planner.budget.EvolutionConfig`.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

__all__ = ["add_commands"]

EXIT_OK, EXIT_UNSOLVED, EXIT_UNSOLVABLE = 0, 1, 3
_BUDGET_FLAGS = (
    "seed",
    "max_iterations",
    "time_limit_s",
    "population_size",
    "improve_s",
    "anytime_s",
)


def _config(args: argparse.Namespace) -> Any:
    from evoplan_gym.planner.budget import EvolutionConfig

    return EvolutionConfig(**{name: getattr(args, name) for name in _BUDGET_FLAGS})


def _llm_client() -> Any:
    from evoplan_gym.llm import LLMClient, LLMConfig

    config = LLMConfig()
    if not config.is_configured:
        raise ValueError(
            "--llm needs an LLM server: set OPENAI_BASE_URL (e.g. http://localhost:8000/v1) "
            "and EVOPLAN_LLM_MODEL, or drop --llm for the offline symbolic proposer"
        )
    return LLMClient(config)


def _plan(args: argparse.Namespace) -> int:
    from evoplan_gym.planner.grounding import GroundedTask
    from evoplan_gym.planner.llm_proposer import LLMProposer
    from evoplan_gym.planner.pddl import format_plan, parse_problem_text, read_pddl, write_plan
    from evoplan_gym.planner.solve import solve_problem
    from evoplan_gym.planner.symbolic_proposer import SymbolicProposer
    from evoplan_gym.planner.vocabulary import align_goal

    client = _llm_client() if args.llm else None
    problem_text, mapping = align_goal(args.domain, args.problem, llm=client)
    domain_text = read_pddl(args.domain)
    problem = parse_problem_text(args.domain, domain_text, args.problem, problem_text)
    if mapping is not None:
        print(mapping.describe())
        for note in mapping.notes:
            print(f"  {note}")
    config = _config(args)
    proposer = None
    if client is not None:
        fallback = SymbolicProposer(GroundedTask.from_problem(problem), seed=config.seed)
        fallback.deadline = time.perf_counter() + config.time_limit_s
        proposer = LLMProposer(
            client,
            domain_text,
            problem_text,
            fallback=fallback,
            action_names=[a.name for a in problem.actions],
        )
    run = solve_problem(problem, config=config, proposer=proposer, trace_path=args.trace)
    result = run.result
    if result is None or (not result.solved and run.unsolvable is not None):
        print(f"unsolvable: {run.unsolvable}")
        return EXIT_UNSOLVABLE
    best = result.best.result
    spent = result.usage.total_tokens + (mapping.usage.total_tokens if mapping else 0)
    tokens = f", {spent} LLM tokens" if client is not None else ""
    if result.solved:
        write_plan(args.out, best.steps)
        print(
            f"solved in {result.iterations} iterations, {result.elapsed_s:.3f} s{tokens}: "
            f"{len(best.steps)} steps written to {args.out}"
        )
        return EXIT_OK
    prefix = best.report.validated_prefix if best.report else 0
    print(
        f"budget exhausted: no valid plan within {result.iterations} iterations, "
        f"{result.elapsed_s:.1f} s{tokens}; best validated prefix ({prefix} of "
        f"{len(best.steps)} steps):"
    )
    print(format_plan(best.steps[:prefix]) or "(empty)")
    print(f"feedback ({best.failed_stage} stage):\n{best.feedback}")
    return EXIT_UNSOLVED


def _planbench(args: argparse.Namespace) -> int:
    from evoplan_gym.atomic_io import atomic_write
    from evoplan_gym.planner.planbench import EVOPLAN, FAST_DOWNWARD, run_planbench

    report = run_planbench(
        args.directory,
        variant=args.variant,
        config=_config(args),
        fast_downward=not args.no_fast_downward,
        limit=args.limit,
    )
    print(f"{report.variant}: {report.directory}")
    print(
        f"{'planner':<14} {'solved':>9} {'SR':>7} {'median s':>9} {'median len':>10} "
        f"{'median it':>10}"
    )
    for planner in report.planners:
        s = report.summary(planner)
        iterations = "-" if s.median_iterations is None else f"{s.median_iterations:g}"
        length = "-" if s.median_length is None else f"{s.median_length:g}"
        print(
            f"{planner:<14} {s.solved:>4}/{s.instances:<4} {s.success_rate:>7.1%} "
            f"{s.median_s:>9.3f} {length:>10} {iterations:>10}"
        )
    if FAST_DOWNWARD in report.planners:
        both = report.solved_by_both(EVOPLAN, FAST_DOWNWARD)
        if both:
            time_ratio, length_ratio = report.ratios(EVOPLAN, FAST_DOWNWARD)
            print(
                f"over the {len(both)} instances both solved: median time ratio "
                f"{EVOPLAN} / {FAST_DOWNWARD} {time_ratio:.2f}, median plan-length ratio "
                f"{length_ratio:.2f}"
            )
        else:
            print("no instance solved by both planners: no ratios")
    if args.json is not None:
        payload = {
            "variant": report.variant,
            "directory": report.directory,
            "results": [asdict(r) for r in report.results],
        }
        atomic_write(args.json, json.dumps(payload, indent=2) + "\n")
    ours = report.summary(EVOPLAN)
    return EXIT_OK if ours.solved == ours.instances else EXIT_UNSOLVED


def _generate(args: argparse.Namespace) -> int:
    from evoplan_gym.planner.blocksworld import write_instances

    paths = write_instances(
        args.out_dir, args.variant, args.blocks, count=args.count, seed=args.seed
    )
    print(f"wrote {args.out_dir}/domain.pddl and {len(paths)} {args.variant} instances")
    return EXIT_OK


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


def _add_budget(parser: argparse.ArgumentParser) -> None:
    from evoplan_gym.planner.budget import EvolutionConfig

    defaults = EvolutionConfig()
    budget = parser.add_argument_group("evolutionary loop (defaults: EvolutionConfig)")
    flags = {
        "seed": ("--seed", int, "N", "seed of the loop and proposer"),
        "max_iterations": ("--max-iterations", int, "N", "children proposed at most per problem"),
        "time_limit_s": ("--time-limit", float, "S", "seconds per problem"),
        "population_size": ("--population", int, "N", "elite plans kept"),
        "improve_s": ("--improve", float, "S", "seconds spent shortening a valid plan (0: off)"),
        "anytime_s": (
            "--anytime",
            float,
            "S",
            "then seconds spent searching for shorter completions (0: off)",
        ),
    }
    for name in _BUDGET_FLAGS:
        flag, kind, metavar, text = flags[name]
        value = getattr(defaults, name)
        budget.add_argument(
            flag, dest=name, type=kind, default=value, metavar=metavar, help=f"{text} ({value:g})"
        )


def add_commands(groups: argparse._SubParsersAction) -> None:
    """Add ``plan``, ``planbench`` and ``blocksworld`` to the ``evoplan`` subcommands."""
    from evoplan_gym.planner.blocksworld import VARIANTS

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
            "Exit status: 0 when a valid plan was written to --out; 1 when the budget was "
            "exhausted without one (the best validated prefix and its feedback are printed); "
            "2 on bad input (the message names the file, line and what was expected); 3 when "
            "the problem is proven unsolvable (the proof is printed). A goal whose predicates "
            "the domain lacks is first mapped onto the domain's vocabulary (the map is printed)."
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
            "Solve every problem in DIR (one domain.pddl beside problem files, or "
            "domain-<problem>.pddl pairs as IPC collections ship them; DIR/VARIANT/ when it "
            "exists) with the evolutionary planner and with Fast Downward (lama-first), each "
            "timed from the files on disk to a plan unified-planning's validator accepts. "
            "Prints success rate, median time, plan length and iterations, and the time and "
            "plan-length ratios over the instances both solved."
        ),
        epilog="Exit status: 0 when the evolutionary planner solved every instance, else 1.",
    )
    bench.add_argument("directory", metavar="DIR", type=Path, help="folder of PDDL instances")
    bench.add_argument(
        "--variant",
        default=None,
        help="a label for the report; DIR/VARIANT/ is used when it holds a domain.pddl",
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
    generate.add_argument(
        "--variant",
        choices=VARIANTS,
        default="plain",
        help="(plain)",
    )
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
