"""``evoplan collect`` (demonstrations from an env's expert) and ``evoplan mine`` (a formula).

:func:`add_commands` adds them to the ``evoplan`` parser; the mining machinery is imported inside
the handlers, so ``evoplan --help`` stays fast.
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_commands"]

EXIT_OK = 0


def _collect(args: argparse.Namespace) -> int:
    from evoplan_gym.mining.collect import (
        POLICIES,
        CollectConfig,
        collect,
        describe_collection,
        finish_partial,
        merge_shards,
    )

    expected = POLICIES[args.env]
    if args.policy is not None and args.policy != expected:
        raise ValueError(
            f"--policy {args.policy} does not drive --env {args.env}; use --policy {expected}"
        )
    if args.finish:
        demos = finish_partial(args.out)
        print(f"wrote {len(demos)} episodes of the checkpoint to {args.out}")
        return EXIT_OK
    shard, shards = 0, 1
    if args.shard is not None:
        try:
            shard, shards = (int(part) for part in args.shard.split("/"))
        except ValueError:
            raise ValueError(f"--shard {args.shard!r}: write it as K/N, e.g. 0/2") from None
    config = CollectConfig(
        env=args.env,
        split=args.split,
        episodes=args.episodes,
        seed=args.seed,
        variation=not args.no_variation,
        shards=shards if args.merge is None else len(args.merge),
        shard=shard,
    )
    if args.merge is not None:
        demos = merge_shards(config, args.merge, args.out, unfinished=args.unfinished)
    else:
        demos = collect(config, args.out)
    counts = ", ".join(f"{k[9:]} {v}" for k, v in describe_collection(demos).items())
    print(f"wrote {len(demos)} episodes to {args.out} ({counts}); hash {demos.content_hash}")
    return EXIT_OK


def _mine(args: argparse.Namespace) -> int:
    from evoplan_gym.mining.run import run_mining

    run_mining(
        args.config,
        seed=args.seed,
        delta=args.delta,
        llm_negatives=args.llm_negatives,
        llm_mutations=args.llm_mutations,
        progress=True,
    )
    return EXIT_OK


def add_commands(groups: argparse._SubParsersAction) -> None:
    """Add ``collect`` and ``mine`` to the ``evoplan`` subcommands."""
    collect = groups.add_parser(
        "collect",
        help="record expert demonstrations (D+) of an env to a trace file",
        description=(
            "Run an env's expert policy on episodes spread over a split and write every "
            "signal of every tick to OUT (.npz or .csv). The crowd expert gets human-like "
            "variation (reaction delay, hesitation, speed preference) unless --no-variation; "
            "episodes ending in a contact the expert did not cause are cut before it, ones it "
            "caused are dropped. Checkpoints to OUT.partial.npz; rerun to resume."
        ),
    )
    collect.add_argument("--env", choices=("crowdnav", "driving"), required=True)
    collect.add_argument(
        "--policy",
        choices=("crowdnav-expert", "driving-expert"),
        help="the demonstrator (the env's expert; the only choice per env)",
    )
    collect.add_argument("--split", default="train", help="episode split (train)")
    collect.add_argument("--episodes", type=int, default=500, help="episodes to run (500)")
    collect.add_argument("--seed", type=int, default=0, help="seed of the variation (0)")
    collect.add_argument("--no-variation", action="store_true", help="the plain expert")
    collect.add_argument("--out", type=Path, required=True, metavar="OUT", help=".npz or .csv")
    collect.add_argument(
        "--finish",
        action="store_true",
        help="write OUT from an interrupted run's checkpoint as far as it got, and stop",
    )
    collect.add_argument(
        "--shard",
        metavar="K/N",
        help="run only episodes K, K+N, K+2N, ... (one of N processes; join with --merge)",
    )
    collect.add_argument(
        "--merge",
        nargs="+",
        type=Path,
        metavar="SHARD",
        help="join the N shard files (in shard order) into OUT, as one unsharded run writes it",
    )
    collect.add_argument(
        "--unfinished",
        action="store_true",
        help="with --merge: accept shards written by --finish (the corpus stops at the first "
        "episode a shard did not run)",
    )
    collect.set_defaults(run=_collect)

    mine = groups.add_parser(
        "mine",
        help="mine an STL formula (Φ_mob) from demonstrations, with conformal thresholds",
        description=(
            "Read a mining config (YAML: corpus, signals, role map, search and conformal "
            "settings), fit a formula by evolutionary search against counterfactual negatives, "
            "loosen it by a split-conformal margin, and write the .stl file (sample period, "
            "scales, corpus hash, delta, margin), a JSON and Markdown report and a plot."
        ),
        epilog="Example: evoplan mine --config configs/mine/crowdnav.yaml",
    )
    mine.add_argument("--config", type=Path, required=True, help="a configs/mine/*.yaml file")
    mine.add_argument("--seed", type=int, help="override the config's seed")
    mine.add_argument("--delta", type=float, help="override the config's conformal delta")
    mine.add_argument(
        "--llm-negatives",
        type=int,
        metavar="N",
        help="also ask the LLM server at OPENAI_BASE_URL for N violations, one per clip of a "
        "search demonstration (override miner.llm_negatives)",
    )
    mine.add_argument(
        "--llm-mutations",
        type=int,
        metavar="N",
        help="also ask the LLM server at OPENAI_BASE_URL for N clauses a generation, each to add "
        "to the best formula so far, fitted and admitted by the search's own rules (override "
        "miner.llm_mutations)",
    )
    mine.set_defaults(run=_mine)
