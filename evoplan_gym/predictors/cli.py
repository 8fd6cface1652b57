"""``evoplan fit-predictor``: fit a LearnedPredictor's model to rollouts, report its error.

:func:`add_commands` adds it to the ``evoplan`` parser; torch, gymnasium and the envs load only
in the handler. The settings are a :class:`FitPredictorConfig` (a YAML file read strictly, flags
on top); :func:`fit_from_config` is the whole run, for scripts.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["FitPredictorConfig", "add_commands", "fit_from_config"]

#: Short env names and the split a model is fitted on by default.
_ALIASES = {
    "crowdnav": ("evoplan/CrowdNav-v0", "train"),
    "driving": ("evoplan/Driving-v0", "train"),
}


@dataclass
class FitPredictorConfig:
    """An ``evoplan fit-predictor`` run (``configs/predictors/*.yaml``); flags override keys.

    :param env: ``crowdnav``, ``driving`` or a registered Gymnasium ID; its ``info["signals"]``
        and ``signal_names`` (or ``signals``) name what is predicted.
    :param out: where the model (``SignalModel.save``) goes.
    :param data: a rollout file (``evoplan_gym.predictors.rollouts`` format) to fit on instead
        of collecting ``episodes`` rollouts.
    :param save_data: where to write the collected rollouts (reused by ``data`` next time).
    :param policy: the behaviour policy collecting rollouts (a registered name or file), with a
        random action at a step with probability ``explore``; ``null``: random actions only.
    :param episodes: rollouts to collect, spread over the split's layouts where it has them.
    """

    env: str
    out: Path
    env_config: dict[str, Any] = field(default_factory=dict)
    split: str | None = None  # None: train for crowdnav / driving
    signals: list[str] | None = None  # None: the env's signal_names
    safe_action: int | None = None  # None: the env's safe_action
    data: Path | None = None
    save_data: Path | None = None
    episodes: int = 300
    policy: str | None = None
    explore: float = 0.5
    horizon: int = 5
    window: int = 4
    use_obs: bool = True
    obs_window: int = 1  # observations read, the latest last (2: also how they just moved)
    hidden: int = 128
    epochs: int = 30
    batch_size: int = 256
    learning_rate: float = 1e-3
    held_out: float = 0.2
    seed: int = 0
    report: Path | None = None  # a JSON file of the held-out errors


def make_env(config: FitPredictorConfig) -> Any:
    """The env a config names, with its split."""
    import gymnasium as gym

    import evoplan_gym  # noqa: F401 (registers the envs)

    env_id, split = _ALIASES.get(config.env, (config.env, None))
    if env_id not in gym.registry:
        raise ValueError(
            f"env: {config.env!r} is not registered; use crowdnav, driving or a Gymnasium ID"
        )
    env_config = dict(config.env_config)
    if split is not None:
        env_config.setdefault("split", config.split or split)
    elif config.split is not None:
        raise ValueError(f"split: {env_id} has no split setting; drop it")
    return gym.make(env_id, config=env_config) if env_config else gym.make(env_id)


def fit_from_config(
    config: FitPredictorConfig, *, progress: bool = True
) -> tuple[Any, Any, list[str]]:
    """Collect (or load) the rollouts, fit, save the model (and rollouts, report) as
    configured; returns the model, its :class:`~evoplan_gym.predictors.FitReport` and the IDs
    of the episodes fitted on."""
    import json
    from dataclasses import asdict

    from evoplan_gym.atomic_io import atomic_write
    from evoplan_gym.eval.episodes import catalogue, stratified
    from evoplan_gym.policies import load_policy
    from evoplan_gym.predictors import (
        collect_rollouts,
        fit_signal_model,
        load_rollouts,
        save_rollouts,
    )

    env = make_env(config)
    base = env.unwrapped
    names = tuple(config.signals or getattr(base, "signal_names", ()) or ())
    if not names:
        raise ValueError(
            f"signals: {config.env} declares no signal_names; list the signals to predict"
        )
    safe = (
        config.safe_action if config.safe_action is not None else getattr(base, "safe_action", None)
    )
    if safe is None:
        raise ValueError(f"safe_action: {config.env} declares none; give its index")
    if config.data is not None:
        rollouts = load_rollouts(config.data, names)
    else:
        episodes = catalogue(env)
        runs: list[dict[str, Any]] | int = config.episodes
        if episodes is not None:
            refs = stratified(episodes.episodes, config.episodes, seed=config.seed)
            runs = [{"seed": config.seed + r.index, "options": r.options} for r in refs]
        policy = (
            None if config.policy is None else load_policy(config.policy, env, seed=config.seed)
        )
        rollouts = collect_rollouts(
            env, names, runs, seed=config.seed, policy=policy, explore=config.explore,
            observations=config.use_obs, progress=progress,
        )  # fmt: skip
        if config.save_data is not None:
            meta = {"env": config.env, "policy": str(config.policy), "explore": str(config.explore)}
            save_rollouts(config.save_data, rollouts, names, metadata=meta)
    model, report = fit_signal_model(
        rollouts,
        signal_names=names,
        safe_action=int(safe),
        n_actions=int(env.action_space.n),
        horizon=config.horizon,
        window=config.window,
        use_obs=config.use_obs,
        obs_window=config.obs_window,
        seed=config.seed,
        hidden=config.hidden,
        epochs=config.epochs,
        batch_size=config.batch_size,
        learning_rate=config.learning_rate,
        held_out=config.held_out,
        progress=progress,
    )
    model.save(config.out)
    if config.report is not None:
        atomic_write(config.report, json.dumps(asdict(report), indent=2) + "\n")
    fitted = [r.episode_id for r in rollouts[: report.train_episodes]]
    return model, report, fitted


_KEYS = ("env", "out", "split", "data", "save_data", "episodes", "policy", "explore", "horizon",
         "window", "obs_window", "hidden", "epochs", "seed", "report")  # fmt: skip


def _fit(args: argparse.Namespace) -> int:
    from evoplan_gym.config import load_config, to_dict

    overrides = {
        key: str(value) if isinstance(value, Path) else value
        for key in _KEYS
        if (value := getattr(args, key)) is not None
    }
    if args.no_obs:
        overrides["use_obs"] = False
    if args.config is not None:
        config = load_config(
            {**to_dict(load_config(args.config, FitPredictorConfig)), **overrides},
            FitPredictorConfig,
        )
    else:
        missing = [f"--{key}" for key in ("env", "out") if key not in overrides]
        if missing:
            raise ValueError(f"{', '.join(missing)} required (or --config F naming them)")
        config = load_config(overrides, FitPredictorConfig)
    _, report, _ = fit_from_config(config)
    print(
        f"fitted on {report.train_episodes} episodes, held out {report.held_out_episodes} "
        f"({report.samples} K-step blocks); median |error| per step, model / holding the "
        "signal constant:"
    )
    print(report.table())
    print(f"wrote {config.out}")
    return 0


def add_commands(groups: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``fit-predictor`` to the ``evoplan`` command groups."""
    fit = groups.add_parser(
        "fit-predictor",
        help="fit a LearnedPredictor model to rollouts (for envs that cannot be copied)",
        description=(
            "Fit the MLP of a LearnedPredictor (the last WINDOW signal samples, the observation "
            "and a K-step plan -> the next K steps' signals) to rollouts, collected from the env "
            "(random actions, or --policy with --explore random steps) or read from --data, and "
            "print its error on held-out episodes next to holding each signal constant. Shield "
            "with it: ShieldWrapper(LearnedPredictor(env, SignalModel.load(OUT)), formula), "
            "ideally with a conformal margin (calibrate_shield)."
        ),
        epilog=(
            "Rollout files (--data, --save-data): .npz or .csv traces, one per episode, with a "
            "column per signal, 'action' (the index taken at that sample, -1 on the last) and "
            "optional obs_0, obs_1, ... (see evoplan_gym.predictors.rollouts). An env that "
            "declares no signal_names / safe_action needs 'signals:' and 'safe_action:' in the "
            "--config file. Example: evoplan fit-predictor --config "
            "configs/predictors/crowdnav.yaml"
        ),
    )
    fit.add_argument("--config", type=Path, help="a FitPredictorConfig YAML file")
    fit.add_argument("--env", help="crowdnav, driving or a registered Gymnasium ID")
    fit.add_argument("--split", help="the env's split (default: train)")
    fit.add_argument("--out", type=Path, help="where to write the model (.pt)")
    fit.add_argument("--data", type=Path, help="fit on this rollout file instead of collecting")
    fit.add_argument("--save-data", type=Path, help="write the collected rollouts here")
    fit.add_argument("--episodes", type=int, help="rollouts to collect (default 300)")
    fit.add_argument("--policy", help="behaviour policy collecting rollouts (default: random)")
    fit.add_argument("--explore", type=float, help="random-action probability with --policy (0.5)")
    fit.add_argument("--horizon", type=int, help="K, steps predicted (default 5)")
    fit.add_argument("--window", type=int, help="signal samples the model reads (default 4)")
    fit.add_argument("--obs-window", type=int, help="observations the model reads (default 1)")
    fit.add_argument("--no-obs", action="store_true", help="read the signal window only")
    fit.add_argument("--hidden", type=int, help="hidden units per layer (default 128)")
    fit.add_argument("--epochs", type=int, help="passes over the training data (default 30)")
    fit.add_argument("--seed", type=int, help="seeds the rollouts and the fit (default 0)")
    fit.add_argument("--report", type=Path, help="write the held-out errors as JSON here")
    fit.set_defaults(run=_fit)
