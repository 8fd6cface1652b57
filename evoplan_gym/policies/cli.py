"""``evoplan train ppo`` and ``evoplan train bc``: the base policies' training runs.

:func:`add_commands` adds them to the ``evoplan`` parser; torch and SB3 load only in a handler.
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_commands"]


def _check_env(config_env: str, wanted: str, path: Path) -> None:
    if config_env != wanted:
        raise ValueError(f"{path}: env is {config_env!r}, but --env {wanted} was given")


def _train_ppo(args: argparse.Namespace) -> int:
    from evoplan_gym.config import load_config
    from evoplan_gym.policies.train import PPOTrainConfig, train_ppo

    config = load_config(args.config, PPOTrainConfig)
    _check_env(config.env, args.env, args.config)
    latest = train_ppo(config, timesteps=args.timesteps)
    print(f"latest checkpoint: {latest}")
    return 0


def _train_bc(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from evoplan_gym.config import load_config
    from evoplan_gym.policies.train import BCTrainConfig, train_bc

    if args.config is not None:
        config = load_config(args.config, BCTrainConfig)
        _check_env(config.env, args.env, args.config)
    else:
        config = BCTrainConfig(env=args.env)
    if args.teacher is not None:
        config = replace(config, teacher=args.teacher)
    if args.out is not None:
        config = replace(config, out=args.out)
    policy = train_bc(config)
    print(f"wrote {config.out} ({policy.meta.training})")
    return 0


def add_commands(groups: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``train ppo`` and ``train bc`` to the ``evoplan`` command groups."""
    train = groups.add_parser(
        "train",
        help="train the base policies (SB3 PPO, behaviour-cloned MLP)",
        description="Train the base policies; configs under configs/train/.",
    )
    commands = train.add_subparsers(dest="command", metavar="SUBCOMMAND", required=True)
    ppo = commands.add_parser(
        "ppo",
        help="SB3 PPO on SubprocVecEnv workers, resumable",
        description=(
            "Train SB3 PPO (CrowdNav: with frame-stack memory and the route hint) on both "
            "cores. Checkpoints go to out_dir/latest.zip every checkpoint_every steps and on "
            "Ctrl-C; run the same command again to resume from it."
        ),
        epilog="Example: evoplan train ppo --env crowdnav --config configs/train/crowdnav_ppo.yaml",
    )
    ppo.add_argument("--env", choices=["crowdnav", "driving"], required=True)
    ppo.add_argument("--config", type=Path, required=True, help="a PPOTrainConfig YAML file")
    ppo.add_argument(
        "--timesteps", type=int, help="total steps to reach (default: the config's timesteps)"
    )
    ppo.set_defaults(run=_train_ppo)
    bc = commands.add_parser(
        "bc",
        help="behaviour-clone a stateless MLP from a teacher policy",
        description=(
            "Collect a teacher's decisions on train-split episodes spread over every layout "
            "(optionally DAgger rounds), fit the 256x256 MLP, save a .pt file."
        ),
        epilog="Example: evoplan train bc --env crowdnav --teacher crowdnav-ppo",
    )
    bc.add_argument("--env", choices=["crowdnav", "driving"], required=True)
    bc.add_argument("--config", type=Path, help="a BCTrainConfig YAML file")
    bc.add_argument("--teacher", help="a registered policy name or file (overrides the config)")
    bc.add_argument("--out", type=Path, help="where to write the .pt (overrides the config)")
    bc.set_defaults(run=_train_bc)
