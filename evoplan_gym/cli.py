"""The ``evoplan`` command line.

Each capability adds a subcommand group here (or through its package's ``cli.add_commands``);
``evoplan --help`` lists what exists. A handler imports its own machinery, so that building the
parser (and ``--help``) loads none of numpy, gymnasium, the planner or openai.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from evoplan_gym import __version__
from evoplan_gym.eval.cli import add_commands as add_eval_commands
from evoplan_gym.loop.cli import add_commands as add_loop_commands
from evoplan_gym.mining.cli import add_commands as add_mining_commands
from evoplan_gym.planner.cli import add_commands as add_planner_commands
from evoplan_gym.policies.cli import add_commands as add_policy_commands
from evoplan_gym.predictors.cli import add_commands as add_predictor_commands

__all__ = ["main"]

EXIT_OK, EXIT_VIOLATED, EXIT_BAD_INPUT = 0, 1, 2
#: What a shell reports for a process that SIGPIPE ended (128 + 13), as ``head`` users expect.
EXIT_BROKEN_PIPE = 141


def _stl_check(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from evoplan_gym.formula_file import as_formula
    from evoplan_gym.stl import clause_robustness, conjuncts
    from evoplan_gym.traces import load_traces

    formula = as_formula(args.formula)
    clauses = conjuncts(formula)
    rows: list[dict[str, Any]] = []
    for trace in load_traces(args.traces):
        where = f"trace {trace.trace_id!r} of {args.traces}"
        formula.require_signals(trace.signals, where=where, fixed=False)  # the header may be wrong
        if not -trace.length <= args.at < trace.length:
            raise ValueError(
                f"--at {args.at} is outside trace {trace.trace_id!r} ({trace.length} samples)"
            )
        per_clause = clause_robustness(formula, trace.signals, args.at)
        binding = int(np.argmin(per_clause))
        rows.append(
            {
                "trace_id": trace.trace_id,
                "samples": trace.length,
                "robustness": float(per_clause.min()),
                "satisfied": bool(per_clause.min() >= 0),
                "binding_clause": str(clauses[binding]),
                "binding_index": binding,
            }
        )
    violated = sum(not row["satisfied"] for row in rows)
    if args.json:
        print(json.dumps({"formula": str(formula), "at": args.at, "traces": rows}, indent=2))
    else:
        width = max(len("trace"), *(len(row["trace_id"]) for row in rows))
        print(f"{'trace':<{width}}  {'robustness':>12}  {'verdict':<9}  binding clause")
        for row in rows:
            verdict = "ok" if row["satisfied"] else "VIOLATED"
            print(
                f"{row['trace_id']:<{width}}  {row['robustness']:>12.6g}  {verdict:<9}  "
                f"[{row['binding_index']}] {row['binding_clause']}"
            )
        summary = f"{violated} of {len(rows)} traces violate"
        print(f"\n{summary} ({len(clauses)} clauses, at sample {args.at})")
    return EXIT_VIOLATED if violated else EXIT_OK


def _stl_show(args: argparse.Namespace) -> int:
    from evoplan_gym.formula_file import as_formula
    from evoplan_gym.stl import conjuncts

    formula = as_formula(args.formula)
    clauses = conjuncts(formula)
    print(formula)
    print(f"\nsignals ({len(formula.signals)}): {', '.join(sorted(formula.signals))}")
    print(f"complexity {formula.complexity}, depth {formula.depth}, {len(clauses)} clauses:")
    for index, clause in enumerate(clauses):
        print(f"  [{index}] {clause}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="evoplan",
        description="evoplan-gym: STL-shielded Gymnasium benchmarks for neuro-symbolic planning.",
    )
    parser.add_argument("--version", action="version", version=f"evoplan-gym {__version__}")
    groups = parser.add_subparsers(dest="group", metavar="COMMAND", required=True)

    stl = groups.add_parser(
        "stl",
        help="check traces against STL formulas, inspect formulas",
        description="Signal Temporal Logic tools.",
    )
    commands = stl.add_subparsers(dest="command", metavar="SUBCOMMAND", required=True)
    formula_help = "formula text, e.g. 'G(speed <= 2.6)', or the path of an .stl file"

    check = commands.add_parser(
        "check",
        help="robustness of each trace, and the clause that binds",
        description=(
            "Print each trace's robustness at sample t and the top-level clause with the least "
            "robustness (the one a violation is blamed on)."
        ),
        epilog=(
            "Trace files: .npz with one array per signal, (T,) or (N, T), and an optional "
            "'trace_id' array; or .csv with a header of signal names, one row per sample, an "
            "optional 'trace_id' column and an ignored 'time' column. "
            "Exit status: 0 if every trace satisfies the formula, 1 if any violates it, "
            "2 on bad input, 141 when the reader of the output left early (e.g. | head)."
        ),
    )
    check.add_argument("formula", metavar="FORMULA_OR_FILE", help=formula_help)
    check.add_argument("traces", metavar="TRACES", type=Path, help="a .npz or .csv trace file")
    check.add_argument(
        "--at",
        type=int,
        default=0,
        metavar="T",
        help="sample to evaluate at (negative: from the end)",
    )
    check.add_argument("--json", action="store_true", help="print JSON instead of a table")
    check.set_defaults(run=_stl_check)

    show = commands.add_parser(
        "show",
        help="canonical text, signals, complexity and clauses of a formula",
        description="Parse a formula and print its canonical form and structure.",
    )
    show.add_argument("formula", metavar="FORMULA_OR_FILE", help=formula_help)
    show.set_defaults(run=_stl_show)
    add_planner_commands(groups)
    add_policy_commands(groups)
    add_mining_commands(groups)
    add_eval_commands(groups)
    add_loop_commands(groups)
    add_predictor_commands(groups)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``evoplan`` console script; returns the exit status."""
    args = build_parser().parse_args(argv)
    from evoplan_gym.stl import MissingSignalError

    try:
        status: int = args.run(args)
        sys.stdout.flush()  # here, so that a closed pipe is caught below rather than at exit
    except BrokenPipeError:
        # The reader left (`evoplan stl check ... --json | head`): as the Python docs advise for
        # SIGPIPE, point stdout at devnull so the interpreter's final flush cannot fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except (ValueError, MissingSignalError, FileNotFoundError) as error:
        # Bad input (formula syntax, file format, missing signals): a message, not a traceback.
        print(f"evoplan: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return status


if __name__ == "__main__":
    sys.exit(main())
