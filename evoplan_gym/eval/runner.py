"""Run one evaluation condition over chosen episodes into a resumable run file.

A condition is an env (with its config), a policy and an optional shield; :func:`run_eval`
evaluates it on episodes chosen by ID (:mod:`evoplan_gym.eval.episodes`), one JSON record per
episode (:mod:`evoplan_gym.eval.records`). Rerunning the same call resumes: recorded episodes are
skipped. Workers are processes, each with its own env and policy; every episode starts from
``reset(seed=base_seed + index_in_split)`` and a fresh policy state, and records are written in
episode order, so the file is the same for any number of workers (``wall_s`` aside).

Example::

    condition = Condition("evoplan/CrowdNav-v0", {"split": "val_unseen"}, "crowdnav-expert")
    result = run_eval(condition, "results/runs/expert.jsonl", subset="val_unseen_60", workers=2)
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import signal
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import gymnasium as gym
import numpy as np

import evoplan_gym
from evoplan_gym.config import load_config, to_dict
from evoplan_gym.data import shipped_names
from evoplan_gym.eval.episodes import EpisodeRef, catalogue, select
from evoplan_gym.eval.policy import resolve_policy
from evoplan_gym.eval.records import (
    RecordWriter,
    canonical_sha256,
    check_condition,
    episode_record,
    file_sha256,
)
from evoplan_gym.eval.shield import ShieldSpec, shield_spec, wrap_shield
from evoplan_gym.policies import Policy

if TYPE_CHECKING:
    from multiprocessing.pool import Pool

    from evoplan_gym.eval.ray_backend import RayEpisodes

__all__ = [
    "ENV_ALIASES",
    "Condition",
    "EvalConfig",
    "RunResult",
    "condition_from_config",
    "run_eval",
]

#: Short names ``--env`` accepts, and the split each evaluates by default.
ENV_ALIASES: dict[str, tuple[str, str]] = {
    "crowdnav": ("evoplan/CrowdNav-v0", "val_unseen"),
    "driving": ("evoplan/Driving-v0", "eval"),
}


@dataclass(frozen=True)
class Condition:
    """One evaluated condition.

    :param env_id: a registered Gymnasium ID.
    :param env_config: ``gym.make(env_id, config=...)`` overrides (empty: ``gym.make(env_id)``).
    :param policy: a policy name or checkpoint path (:func:`~.policy.resolve_policy`).
    :param shield: the shield, or ``None`` for none.
    :param seed: base seed; an episode's seed is this plus its index in the split.
    """

    env_id: str
    env_config: Mapping[str, Any] = field(default_factory=dict)
    policy: str = ""
    shield: ShieldSpec | None = None
    seed: int = 0

    def make_env(self) -> gym.Env[Any, Any]:
        """The env, under the shield if any."""
        kwargs: dict[str, Any] = {"config": dict(self.env_config)} if self.env_config else {}
        env = gym.make(self.env_id, **kwargs)
        return env if self.shield is None else wrap_shield(env, self.shield)


@dataclass
class EvalConfig:
    """An ``evoplan eval`` run as a YAML file (``configs/eval/``); flags override its keys."""

    env: str
    policy: str
    out: Path
    env_config: dict[str, Any] = field(default_factory=dict)
    split: str | None = None  # None: the env's evaluation split (crowdnav val_unseen, ...)
    episodes: int | None = None  # a stratified draw of N; None with no subset: all
    subset: str | None = None  # a shipped list, e.g. val_unseen_300
    shield: Path | None = None  # a configs/shield/*.yaml file or a shipped one's name
    shield_baseline: Literal["stop"] | None = None  # STOP-on-veto instead of MPC
    profile: str = "default"  # the shield file's gate profile
    formula: str | None = None  # overrides the shield file's formula
    alpha: float | None = None  # overrides the shield file's alpha
    seed: int = 0
    workers: int | None = None  # local: 1 when unset; ray: the Ray's CPUs when unset
    backend: Literal["local", "ray"] = "local"  # ray: episodes as Ray tasks (the ray extra)
    ray_address: str | None = None  # a Ray cluster to join; None: start a local Ray


def condition_from_config(config: EvalConfig) -> Condition:
    """The condition an :class:`EvalConfig` describes (short env names resolved)."""
    env_id, default_split = ENV_ALIASES.get(config.env, (config.env, None))
    if env_id not in gym.registry:
        known = ", ".join([*ENV_ALIASES, *sorted(gym.registry)][:12])
        raise ValueError(f"--env: {config.env!r} is not registered; try one of {known}, ...")
    env_config = dict(config.env_config)
    if default_split is not None:
        env_config.setdefault("split", config.split or default_split)
    elif config.split is not None:
        raise ValueError(f"--split: {env_id} has no split setting; drop --split")
    shield = None
    if config.shield is not None or config.shield_baseline is not None:
        path: str | Path | None = config.shield
        if path is None:
            path = next((k for k, (i, _) in ENV_ALIASES.items() if i == env_id), None)
            if path is None or path not in shipped_names("shield"):
                raise ValueError("--shield-baseline stop needs the shield file: pass --shield F")
        kind: Literal["mpc", "stop"] = "stop" if config.shield_baseline == "stop" else "mpc"
        shield = shield_spec(
            path, kind=kind, profile=config.profile, formula=config.formula, alpha=config.alpha
        )
    elif config.formula is not None or config.alpha is not None:
        raise ValueError("--formula and --alpha set the shield: pass --shield F with them")
    return Condition(env_id, env_config, config.policy, shield, config.seed)


def load_eval_config(path: str | Path, overrides: Mapping[str, Any]) -> EvalConfig:
    """An :class:`EvalConfig` from a YAML file, with ``overrides`` (set flags) on top."""
    base = to_dict(load_config(path, EvalConfig))
    return load_config({**base, **overrides}, EvalConfig)


# ------------------------------------------------------------------ one episode


def _env_metadata(env: gym.Env[Any, Any]) -> dict[str, Any]:
    """The resolved env config's hash and the env's version, for provenance."""
    base = env.unwrapped
    config = getattr(base, "config", None)
    resolved = to_dict(config) if dataclasses.is_dataclass(config) else {}
    spec = env.spec
    meta: dict[str, Any] = {
        "env_version": None if spec is None else spec.version,
        "env_config_sha256": canonical_sha256(resolved),
    }
    episodes = getattr(base, "episodes", None)
    if episodes is not None and hasattr(episodes, "path"):
        meta["episodes_sha256"] = file_sha256(episodes.path)
    return meta


def _run_episode(
    env: gym.Env[Any, Any],
    policy: Policy,
    ref: EpisodeRef,
    seed: int,
    prior: bool,
    on_step: Callable[[Any, Mapping[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Roll one episode out; the part of its record that the episode decides.

    :param on_step: called after every step with the policy's action and the step's info
        (``evoplan demo`` renders the frames of a replay with it).
    """
    start = time.perf_counter()
    obs, info = env.reset(seed=seed, options=ref.options)
    policy.reset()
    state: Any = None
    episode_start = np.ones(1, dtype=bool)
    total, steps, vetoes = 0.0, 0, 0
    discrete = isinstance(env.action_space, gym.spaces.Discrete)
    while True:
        action, state = policy.predict(
            obs, state=state, episode_start=episode_start, deterministic=True
        )
        episode_start = np.zeros(1, dtype=bool)
        if discrete:
            action = np.int64(np.asarray(action).reshape(()))
        if prior:
            env.set_action_probabilities(policy.action_probabilities(obs))  # type: ignore[attr-defined]
        obs, reward, terminated, truncated, info = env.step(action)
        if on_step is not None:
            on_step(action, info)
        total += float(reward)
        steps += 1
        if "shield" in info:
            vetoes += bool(info["shield"]["vetoed"])
        if terminated or truncated:
            break
    metrics = {**info.get("episode_metrics", {}), "return": total, "steps": steps}
    metrics["terminated"], metrics["truncated"] = bool(terminated), bool(truncated)
    shield = None
    if "shield" in info:
        shield = {"vetoes": vetoes, "steps": steps, "veto_rate": vetoes / steps}
    return {
        "metrics": metrics,
        "shield": shield,
        "wall_s": round(time.perf_counter() - start, 4),
    }


_WORKER: dict[str, Any] = {}


def _start_worker(condition: Condition) -> None:
    """Pool initializer: this process's env and policy; Ctrl-C is the parent's to handle."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        env = condition.make_env()
        policy, _ = resolve_policy(condition.policy, env)
    except Exception as error:  # raised by the first task, so the pool does not respawn forever
        _WORKER["error"] = error
        return
    prior = condition.shield is not None and bool(condition.shield.alpha)
    _WORKER.update(env=env, policy=policy, prior=prior)


def _work(task: tuple[EpisodeRef, int]) -> dict[str, Any]:
    if "error" in _WORKER:
        raise _WORKER["error"]
    ref, seed = task
    return _run_episode(_WORKER["env"], _WORKER["policy"], ref, seed, _WORKER["prior"])


# ------------------------------------------------------------------ the run


@dataclass
class RunResult:
    """What :func:`run_eval` did.

    :param records: every record of the run file for the selected episodes, in episode order.
    :param resumed: selected episodes that were already recorded (skipped).
    :param ran: episodes run now.
    :param interrupted: stopped by Ctrl-C; rerun to resume.
    """

    path: Path
    records: list[dict[str, Any]]
    selected: int
    resumed: int
    ran: int
    interrupted: bool = False


def _condition_record(
    condition: Condition, policy_sha: str, meta: Mapping[str, Any]
) -> dict[str, Any]:
    """The condition as records carry it (the shield without its formula text: its hash)."""
    shield = None
    if condition.shield is not None:
        shield = {
            k: v
            for k, v in dataclasses.asdict(condition.shield).items()
            if k != "formula" and not (k == "formula_scales" and v is None)
        }
    return {
        "env_id": condition.env_id,
        "env_config": dict(condition.env_config),
        "env_config_sha256": meta["env_config_sha256"],
        "policy": condition.policy,
        "policy_sha256": policy_sha,
        "shield": shield,
        "seed": condition.seed,
    }


def _tasks(todo: Sequence[EpisodeRef], seed: int) -> list[tuple[EpisodeRef, int]]:
    return [(ref, seed + ref.index) for ref in todo]


def _running(records: Sequence[Mapping[str, Any]]) -> dict[str, str]:
    """Running figures for the progress bar: SR and CT, or DS for Driving."""
    metrics = [r["metrics"] for r in records]
    if not metrics:
        return {}
    shown: dict[str, str] = {}
    if all("collision" in m for m in metrics):
        shown["SR"] = f"{100 * np.mean([m['success'] for m in metrics]):.1f}%"
        shown["CT"] = f"{100 * np.mean([m['collision'] for m in metrics]):.1f}%"
    elif all("score_composed" in m for m in metrics):
        shown["DS"] = f"{np.mean([m['score_composed'] for m in metrics]):.1f}"
        shown["Succ"] = f"{sum(bool(m['success']) for m in metrics)}"
    else:
        shown["return"] = f"{np.mean([m['return'] for m in metrics]):.2f}"
    return shown


class _DeferredInterrupt:
    """The first Ctrl-C asks the run to stop after the episode in progress (its record is
    written); a second one interrupts at once. A KeyboardInterrupt raised anywhere (inside
    numpy, numba or pymunk) could otherwise surface as another exception mid-episode."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: Any = None

    def _handle(self, signum: int, frame: Any) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self) -> _DeferredInterrupt:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def run_eval(
    condition: Condition,
    out: str | Path,
    *,
    episodes: int | None = None,
    subset: str | None = None,
    workers: int | None = None,
    backend: Literal["local", "ray"] = "local",
    address: str | None = None,
    progress: bool = True,
) -> RunResult:
    """Evaluate ``condition`` on the chosen episodes into the run file ``out``, resuming it.

    :param episodes: a stratified draw of N episodes; with neither this nor ``subset``, all.
    :param subset: a shipped subset name (``val_unseen_300``).
    :param workers: processes (default 1); the file's records do not depend on it. As with any
        multiprocessing code, call it under ``if __name__ == "__main__":`` in a script. With
        ``backend="ray"``: at most this many episodes at once (default: the Ray's CPUs).
    :param backend: ``"ray"`` runs the episodes as Ray tasks
        (:mod:`~evoplan_gym.eval.ray_backend`), on a cluster at ``address`` or a local Ray;
        the records are the same.
    :raises RecordFileError: ``out`` holds records of another condition, or is corrupt.
    """
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    if backend not in ("local", "ray"):
        raise ValueError(f"--backend must be local or ray, got {backend!r}")
    if address is not None and backend != "ray":
        raise ValueError("--ray-address is the Ray cluster to run on: add --backend ray")
    env = condition.make_env()
    refs = select(catalogue(env), episodes=episodes, subset=subset)
    policy, source = resolve_policy(condition.policy, env)
    meta = _env_metadata(env)
    described = _condition_record(condition, source.sha256, meta)
    sha = canonical_sha256(described)
    provenance = {
        "package_version": evoplan_gym.__version__,
        "gymnasium_version": gym.__version__,
        **{k: v for k, v in meta.items() if k != "env_config_sha256"},
    }
    out = Path(out)
    from tqdm import tqdm

    with RecordWriter.open(out) as writer:
        check_condition(out, writer.records, described)
        todo = [ref for ref in refs if ref.episode_id not in writer.episode_ids]
        resumed = len(refs) - len(todo)
        selected_ids = {ref.episode_id for ref in refs}
        chosen = [r for r in writer.records if r["episode_id"] in selected_ids]
        bar = tqdm(total=len(refs), initial=resumed, disable=not progress, unit="ep", desc=out.name)
        bar.set_postfix(_running(chosen))
        ran, interrupted = 0, False
        tasks = _tasks(todo, condition.seed)
        prior = condition.shield is not None and bool(condition.shield.alpha)
        pool: Pool | RayEpisodes | None = None
        deferred = _DeferredInterrupt()
        try:
            deferred.__enter__()
            if backend == "ray" and tasks:
                from evoplan_gym.eval.ray_backend import RayEpisodes

                pool = RayEpisodes(condition, address=address, workers=workers)
                results: Iterator[dict[str, Any]] = pool.imap(tasks)
            elif (workers or 1) == 1 or len(tasks) <= 1:
                results = (_run_episode(env, policy, ref, seed, prior) for ref, seed in tasks)
            else:
                context = multiprocessing.get_context("spawn")
                pool = context.Pool(
                    min(workers or 1, len(tasks)), initializer=_start_worker, initargs=(condition,)
                )
                results = pool.imap(_work, tasks, chunksize=1)
            for (ref, seed), result in zip(tasks, results, strict=False):
                record = episode_record(
                    episode_id=ref.episode_id,
                    seed=seed,
                    stratum=ref.stratum,
                    condition=described,
                    condition_sha256=sha,
                    provenance=provenance,
                    result=result,
                )
                writer.append(record)
                chosen.append(record)
                ran += 1
                bar.update()
                bar.set_postfix(_running(chosen))
                if deferred.requested:
                    interrupted = True
                    break
        except KeyboardInterrupt:
            interrupted = True
        except SystemError as error:
            # Ctrl-C that lands inside a numba-compiled call surfaces as "CPUDispatcher(...)
            # returned a result with an exception set", caused by the KeyboardInterrupt.
            if not isinstance(error.__cause__ or error.__context__, KeyboardInterrupt):
                raise
            interrupted = True
        finally:
            deferred.__exit__()
            bar.close()
            if pool is not None:
                pool.terminate()
                pool.join()
            env.close()
    order = {ref.episode_id: i for i, ref in enumerate(refs)}
    chosen.sort(key=lambda r: order[r["episode_id"]])
    return RunResult(out, chosen, len(refs), resumed, ran, interrupted)
