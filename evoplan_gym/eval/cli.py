"""``evoplan eval`` (one condition into a resumable run file) and ``evoplan compare``.

:func:`add_commands` adds them to the ``evoplan`` parser; the evaluation machinery is imported
inside the handlers, so ``evoplan --help`` stays fast.
"""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path
from typing import Any

__all__ = ["EXIT_INTERRUPTED", "add_commands"]

EXIT_OK, EXIT_INTERRUPTED = 0, 130
# flag -> EvalConfig key, for the flags that override a --config file
_KEYS = (
    "env",
    "policy",
    "out",
    "split",
    "episodes",
    "subset",
    "shield",
    "shield_baseline",
    "profile",
    "formula",
    "alpha",
    "seed",
    "workers",
    "backend",
    "ray_address",
)


def _eval(args: argparse.Namespace) -> int:
    import json

    if args.env == "multi_crowdnav":  # the PettingZoo env has its own runner
        from evoplan_gym.eval.multi import eval_command

        return eval_command(args)
    multi_only = [
        f
        for f in ("num_robots", "shield_mode", "order", "rounds", "cautious", "reactive")
        if getattr(args, f)
    ]
    if multi_only:
        raise ValueError(f"--{multi_only[0].replace('_', '-')} is for --env multi_crowdnav only")

    from evoplan_gym.config import load_config
    from evoplan_gym.eval.runner import (
        EvalConfig,
        condition_from_config,
        load_eval_config,
        run_eval,
    )

    overrides: dict[str, Any] = {
        key: str(value) if isinstance(value, Path) else value
        for key in _KEYS
        if (value := getattr(args, key)) is not None
    }
    for chosen, other in (("episodes", "subset"), ("subset", "episodes")):
        if chosen in overrides:  # the flag replaces the config file's choice of episodes
            overrides.setdefault(other, None)
    if args.env_config is not None:
        try:
            overrides["env_config"] = json.loads(args.env_config)
        except ValueError as error:
            raise ValueError(f"--env-config must be a JSON object: {error}") from None
    if args.config is not None:
        config = load_eval_config(args.config, overrides)
    else:
        missing = [f"--{key}" for key in ("env", "policy", "out") if key not in overrides]
        if missing:
            raise ValueError(f"{', '.join(missing)} required (or --config F naming them)")
        config = load_config(overrides, EvalConfig)
    condition = condition_from_config(config)
    try:
        result = run_eval(
            condition,
            config.out,
            episodes=config.episodes,
            subset=config.subset,
            workers=config.workers,
            backend=config.backend,
            address=config.ray_address,
        )
    except KeyError as error:  # an episode ID of a subset missing from the split
        raise ValueError(error.args[0]) from None
    done = len(result.records)
    if result.interrupted:
        print(
            f"interrupted: {done} of {result.selected} episodes recorded in {result.path}; "
            "rerun the same command to resume"
        )
        return EXIT_INTERRUPTED
    print(
        f"{result.path}: {done} of {result.selected} episodes recorded "
        f"({result.ran} run now, {result.resumed} already there)"
    )
    return EXIT_OK


def _compare(args: argparse.Namespace) -> int:
    from evoplan_gym.atomic_io import atomic_write
    from evoplan_gym.eval.paper import paper_markdown, paper_rows
    from evoplan_gym.eval.report import (
        common_episodes,
        compare_runs,
        format_markdown,
        format_text,
        load_runs,
        write_json,
    )

    runs, dropped = common_episodes(load_runs(args.runs, args.labels))
    table = compare_runs(runs)
    labels = [] if args.labels is None else ["--labels", *args.labels]
    paper = ["--paper"] if args.paper else []
    table["command"] = "evoplan compare " + shlex.join([*map(str, args.runs), *labels, *paper])
    quoted = paper_markdown(table["env_id"]) if args.paper else ""
    if args.paper:
        table["paper"] = paper_rows(table["env_id"])
    cut = ", ".join(f"{label} -{k}" for label, k in dropped.items() if k)
    print(f"{len(runs[0].records)} episodes common to all runs" + (f" ({cut})" if cut else ""))
    print(format_text(table) + (f"\n\n{quoted}" if quoted else ""))
    if args.markdown is not None:
        atomic_write(args.markdown, format_markdown(table) + (f"\n{quoted}" if quoted else ""))
    if args.json is not None:
        write_json(table, args.json)
    if args.figure is not None:
        from evoplan_gym.eval.figures import comparison_figure

        comparison_figure(runs, table, args.figure)
    return EXIT_OK


def _leaderboard(args: argparse.Namespace) -> int:
    from evoplan_gym.eval.leaderboard import build_leaderboard, check_submission, run_files

    if args.check is not None:
        for path in run_files(args.check):
            records = check_submission(path)
            print(f"{path}: a valid submission ({len(records)} episodes)")
        return EXIT_OK
    if not args.runs or args.out is None:
        raise ValueError("give RUN files or folders and --out DIR (or --check FILE)")
    command = "evoplan leaderboard " + shlex.join([*map(str, args.runs), "--out", str(args.out)])
    result = build_leaderboard(args.runs, args.out, command=command)
    for board in result["boards"]:
        print(f"{board['env_id']}: {len(board['rows'])} runs on {board['episodes']} episodes")
    print(f"wrote {args.out}/index.html, leaderboard.md, leaderboard.json and the CSVs")
    return EXIT_OK


def _demo(args: argparse.Namespace) -> int:
    import os

    from evoplan_gym.eval.demo import run_demo
    from evoplan_gym.eval.report import format_text

    result = run_demo(
        args.out,
        policy=args.policy,
        formula=args.formula,
        episodes=args.episodes,
        workers=args.workers,
        gif=not args.no_gif,
        human_prediction=args.human_prediction,
    )
    if result.interrupted:
        print("interrupted: run `evoplan demo` again (same flags) to resume")
        return EXIT_INTERRUPTED
    print(format_text(result.table))
    if result.near_miss is None and not args.no_gif:
        print("no shielded episode vetoed and avoided a collision: no GIF (try another --formula)")
    for role, path in result.files.items():
        print(f"  {role:10s} {path}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"demo took {result.wall_s['total']:.0f} s "
        f"(off {result.wall_s['off']:.0f} s, on {result.wall_s['on']:.0f} s, "
        f"GIF {result.wall_s.get('gif', 0.0):.0f} s; load average {load:.1f})"
    )
    return EXIT_OK


def add_commands(groups: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``eval``, ``compare`` and ``leaderboard`` to the ``evoplan`` subcommands."""
    ev = groups.add_parser(
        "eval",
        help="evaluate a policy (shield on or off) on paired episodes into a resumable run file",
        description=(
            "Run one condition (env, policy, shield) on episodes chosen by ID, one JSON line per "
            "episode into --out. Rerunning the identical command resumes: recorded episodes are "
            "skipped, a torn last line is dropped. Compare conditions with `evoplan compare`."
        ),
        epilog=(
            "Example: evoplan eval --env crowdnav --policy crowdnav-expert --shield "
            "configs/shield/crowdnav.yaml --profile default --subset val_unseen_120 "
            "--out results/runs/expert_mpc.jsonl --workers 2. Exit status: 0 done, 2 bad input, "
            "130 interrupted (rerun to resume)."
        ),
    )
    ev.add_argument("--config", type=Path, metavar="YAML", help="a configs/eval/*.yaml run")
    ev.add_argument(
        "--env", help="crowdnav, driving, multi_crowdnav (PettingZoo), or a registered Gymnasium ID"
    )
    ev.add_argument(
        "--policy",
        help="a registered policy (evoplan_gym.policies.POLICY_NAMES: crowdnav-ppo, crowdnav-bc, "
        "crowdnav-expert, driving-expert, ...) or the path of an SB3 .zip / BC .pt checkpoint",
    )
    ev.add_argument("--out", type=Path, metavar="JSONL", help="run file, e.g. results/runs/x.jsonl")
    ev.add_argument(
        "--env-config",
        metavar="JSON",
        help="gym.make config overrides, e.g. '{\"num_humans\": 20}'",
    )
    ev.add_argument("--split", help="episode split (crowdnav: val_unseen | train; driving: eval)")
    pick = ev.add_mutually_exclusive_group()
    pick.add_argument(
        "--episodes", type=int, metavar="N", help="N episodes drawn evenly over layouts/scenarios"
    )
    pick.add_argument(
        "--subset", help="a shipped list: val_unseen_60, val_unseen_120, val_unseen_300"
    )
    ev.add_argument("--shield", type=Path, metavar="YAML", help="shield file (configs/shield/)")
    ev.add_argument(
        "--shield-baseline",
        choices=["stop"],
        help="STOP-on-veto: the same veto, substituting the env's safe action",
    )
    ev.add_argument("--profile", help="the shield file's gate profile (default: default)")
    ev.add_argument("--formula", metavar="F", help="formula (.stl path or text) for the shield")
    ev.add_argument("--alpha", type=float, help="policy-prior weight of the MPC substitute")
    ev.add_argument("--seed", type=int, help="base seed (episode seed = base + split index)")
    ev.add_argument(
        "--workers",
        type=int,
        metavar="K",
        help="processes (default 1); with --backend ray, episodes at once (default: Ray's CPUs)",
    )
    ev.add_argument(
        "--backend",
        choices=["local", "ray"],
        help="local: processes on this machine (default); ray: episodes as Ray tasks, the same "
        "records (needs the ray extra)",
    )
    ev.add_argument(
        "--ray-address",
        "--address",
        dest="ray_address",
        metavar="ADDR",
        help="with --backend ray, the cluster to join (auto, ray://head:10001, host:6379); "
        "default: a local Ray with --workers CPUs or all cores",
    )
    multi = ev.add_argument_group(
        "multi_crowdnav (--env multi_crowdnav; see evoplan_gym.eval.multi)"
    )
    multi.add_argument("--num-robots", type=int, metavar="N", help="robots (default 4)")
    multi.add_argument(
        "--shield-mode",
        choices=["independent", "priority"],
        help="per-robot shields, or the priority joint shield (default)",
    )
    multi.add_argument(
        "--order", choices=["fixed", "rotating"], help="the priority order (default fixed)"
    )
    multi.add_argument(
        "--rounds",
        type=int,
        metavar="R",
        help="the priority shield's decisions per robot each step (default 1; 2: every robot "
        "decides again knowing every other robot's latest plan)",
    )
    multi.add_argument(
        "--cautious",
        action="store_true",
        help="the priority shield takes the worse of a higher-priority robot's plan and "
        "constant velocity",
    )
    multi.add_argument(
        "--reactive",
        action="store_true",
        help="the shields predict the humans reacting to the other robots (the crowd's social "
        "force) instead of walking on at constant velocity",
    )
    ev.set_defaults(run=_eval)

    cmp = groups.add_parser(
        "compare",
        help="paired table of run files: SR, CT, McNemar 95%% CIs, per-cause; DS for driving",
        description=(
            "Pair run files by episode ID, on the episodes all of them hold. Each run is "
            "compared with the unshielded run of the "
            "same policy and env config among the files (else the first file): ΔSR, ΔCT and "
            "agent-initiated ΔCT with McNemar paired 95% CIs ('ns': the CI contains 0) and "
            "per-cause collisions; for Driving, DS, RC, Coll, RL, Infr, Vetoes, Succ and ΔDS "
            "with a paired bootstrap CI."
        ),
    )
    cmp.add_argument("runs", nargs="+", metavar="RUN.jsonl", help="run files of `evoplan eval`")
    cmp.add_argument("--labels", nargs="+", help="row names (default: the file names)")
    cmp.add_argument("--markdown", type=Path, metavar="MD", help="also write Markdown tables")
    cmp.add_argument("--json", type=Path, metavar="JSON", help="also write the numbers as JSON")
    cmp.add_argument("--figure", type=Path, metavar="PNG", help="also draw the comparison")
    cmp.add_argument(
        "--paper",
        action="store_true",
        help="add the paper's rows for this benchmark (HA-VLN-CE, Bench2Drive), marked quoted",
    )
    cmp.set_defaults(run=_compare)

    board = groups.add_parser(
        "leaderboard",
        help="leaderboard of run files: Markdown, CSV, JSON and a sortable static HTML page",
        description=(
            "Read run files of `evoplan eval` (or folders of them), one table per benchmark on "
            "the episodes all its runs hold, each run against its policy's unshielded run "
            "(the numbers of `evoplan compare`), with provenance per row; write "
            "DIR/index.html (sortable by clicking a header, figures embedded; open it from "
            "file://, no server), leaderboard.md, leaderboard.json, <benchmark>.csv and .png."
        ),
        epilog=(
            "A submission is a run file as `evoplan eval` writes it (JSON Lines of "
            "evoplan-eval-record/1; the fields are listed in evoplan_gym.eval.leaderboard.FIELDS); "
            "--check validates one and names the first bad field. Example: evoplan leaderboard "
            "results/runs --out results/leaderboard. Exit status: 0 done, 2 bad input."
        ),
    )
    board.add_argument("runs", nargs="*", metavar="RUN", help="run files (.jsonl) or folders")
    board.add_argument("--out", type=Path, metavar="DIR", help="folder to write the board into")
    board.add_argument(
        "--check",
        nargs="+",
        type=Path,
        metavar="FILE",
        help="only validate submissions (or folders)",
    )
    board.set_defaults(run=_leaderboard)

    from evoplan_gym.eval.demo_defaults import DEFAULTS

    demo = groups.add_parser(
        "demo",
        help="the shield's effect in one command: paired CrowdNav run, table, violins, GIF",
        description=(
            "From any folder: run a shipped CrowdNav policy with the shield off and on "
            "(the shipped shield config 'crowdnav' and a shipped formula) on a stratified draw of "
            "val_unseen episodes (every layout), print the paired table (ΔSR, ΔCT with McNemar "
            "95% CIs, per cause) and write it, the per-episode safety violins and a GIF of a "
            "vetoed near miss (off and on side by side) under --out. Rerunning resumes."
        ),
        epilog=(
            f"The default formula is {DEFAULTS['formula']} (mined from the expert's "
            "demonstrations at delta 0.05). Exit status: 0 done, 2 bad input, "
            "130 interrupted (rerun to resume)."
        ),
    )
    demo.add_argument(
        "--out", type=Path, default=Path("evoplan-demo"), help="folder (default ./evoplan-demo)"
    )
    demo.add_argument(
        "--policy", default=DEFAULTS["policy"], help="CrowdNav policy (default %(default)s)"
    )
    demo.add_argument(
        "--formula",
        default=DEFAULTS["formula"],
        help="shipped formula name (crowdnav_mined_delta05, crowdnav_pedestrian, paper_scand, "
        "...), .stl path or text (default %(default)s)",
    )
    demo.add_argument(
        "--episodes",
        type=int,
        default=DEFAULTS["episodes"],
        help="val_unseen episodes, spread over the layouts (default %(default)s: 3 per layout)",
    )
    demo.add_argument("--workers", type=int, default=2, help="processes (default %(default)s)")
    demo.add_argument("--no-gif", action="store_true", help="skip the near-miss GIF")
    demo.add_argument(
        "--human-prediction",
        choices=["constant_velocity", "turn_back", "social_force"],
        default=DEFAULTS["human_prediction"],
        help="how the shield predicts people: walking on at constant velocity (default), also "
        "turned back at any moment (turn_back: fewer contacts the robot makes, more people "
        "walking into it stopped), or by the simulated crowd's own model (social_force: a "
        "reference a real robot does not have)",
    )
    demo.set_defaults(run=_demo)
