"""Training the base policies: SB3 PPO (CrowdNav with frame-stack memory) and the BC MLP.

Both are configured by YAML files under ``configs/train/`` read with the strict config loader
(:class:`PPOTrainConfig`, :class:`BCTrainConfig`) and run from ``evoplan train ppo|bc``.

PPO runs SB3 on ``SubprocVecEnv`` workers (both cores), logs as SB3 does (CSV, and TensorBoard
when ``tensorboard`` is installed) under ``out_dir``, saves ``latest.zip`` every
``checkpoint_every`` steps (and on Ctrl-C) and resumes from it, and evaluates on episodes spread
over val_unseen every ``eval_every`` steps (``evals.jsonl``). Optionally it starts from a
behaviour-cloned actor (``pretrain``: demonstrations of a teacher, stacked as PPO sees them, and
a value head fitted to their returns), which is much cheaper than learning from scratch on two
cores.

BC collects a teacher's decisions over train-split episodes (optionally DAgger rounds: the
teacher labels the states the current MLP reaches) and fits the stateless MLP by cross-entropy.
Demonstration chunks are cached in ``out_dir/demos`` so an interrupted run resumes.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.extras import require
from evoplan_gym.policies.bc import BCMeta, BCPolicy, mlp
from evoplan_gym.policies.demos import Demos, collect
from evoplan_gym.policies.episodes import FAST_DRIVING, EnvKind, Start, make_env, starts

__all__ = [
    "BCTrainConfig",
    "PPOHyper",
    "PPOTrainConfig",
    "PretrainConfig",
    "evaluate",
    "stack_frames",
    "train_bc",
    "train_ppo",
]


# ---------------------------------------------------------------------- configs
@dataclass(frozen=True)
class PPOHyper:
    """SB3 PPO's own arguments (see its documentation)."""

    learning_rate: float = 3e-4
    n_steps: int = 1024  # per env
    batch_size: int = 256
    n_epochs: int = 5
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.005
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    net_arch: list[int] = field(default_factory=lambda: [256, 256])


@dataclass(frozen=True)
class PretrainConfig:
    """Behaviour cloning of PPO's actor before PPO (stacked frames as PPO sees them)."""

    teacher: str = "crowdnav-expert"
    episodes: int = 1500  # train-split episodes of demonstrations
    epochs: int = 30
    value_epochs: int = 30  # fit the value head to the demonstrations' discounted returns
    demos_dir: Path = Path("runs/demos")  # cached demonstration chunks (shared with BC)


@dataclass(frozen=True)
class PPOTrainConfig:
    """``evoplan train ppo``: what to train on, for how long, and how."""

    env: EnvKind
    timesteps: int = 1_000_000
    seed: int = 0
    n_envs: int = 2
    frame_stack: int = 1  # > 1: memory, the last frames stacked (CrowdNav ships 4)
    out_dir: Path = Path("runs/ppo")
    checkpoint_every: int = 50_000  # steps
    eval_every: int = 100_000  # steps; 0: never
    eval_episodes: int = 60  # spread over val_unseen (CrowdNav) or the eval routes (Driving)
    ppo: PPOHyper = field(default_factory=PPOHyper)
    pretrain: PretrainConfig | None = None

    def __post_init__(self) -> None:
        for name in ("timesteps", "n_envs", "frame_stack", "checkpoint_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")


@dataclass(frozen=True)
class BCTrainConfig:
    """``evoplan train bc``: teacher, demonstrations and the fit."""

    env: EnvKind
    teacher: str = "crowdnav-expert"
    episodes: int = 1500  # train-split episodes per round, spread over its layouts
    dagger_rounds: int = 0  # extra rounds executing the MLP's actions (probability 1 - beta)
    dagger_beta: float = 0.5
    dagger_episodes: int = 300  # episodes per DAgger round
    epochs: int = 40
    batch_size: int = 512
    learning_rate: float = 1e-3
    seed: int = 0
    out: Path = Path("runs/bc/policy.pt")
    demos_dir: Path = Path("runs/demos")  # cached demonstration chunks (shared with PPO)
    chunk: int = 150  # episodes per cached demonstration file


# ---------------------------------------------------------------------- helpers
def _torch_seed(seed: int) -> Any:
    """torch, seeded, deterministic and on one thread (more only fight over two shared cores)."""
    torch = require("torch", "sb3", "a learned policy")
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True)
    return torch


def _env_config(kind: EnvKind, worker: int) -> dict[str, Any]:
    """The train config of worker ``worker``: CrowdNav's train split; Driving's ``fast`` config,
    workers alternating the grid and the single intersection."""
    if kind == "crowdnav":
        return {"split": "train"}
    return {**FAST_DRIVING, "split": "train", "layout": ("grid", "single")[worker % 2]}


def _cached_demos(
    kind: EnvKind,
    teacher: str,
    episodes: Sequence[Start],
    cache: Path,
    tag: str,
    chunk: int,
    **kwargs: Any,
) -> Demos:
    """:func:`collect` in chunks of ``chunk`` episodes, each cached under ``cache``."""
    parts = []
    for c in range(0, len(episodes), chunk):
        path = cache / f"{kind}_{teacher}_{tag}_c{c // chunk:03d}.npz"
        if not path.exists():
            collect(kind, teacher, episodes[c : c + chunk], **kwargs).save(path)
        parts.append(Demos.load(path))
    return Demos.concatenate(parts)


def stack_frames(demos: Demos, frames: int) -> npt.NDArray[np.float32]:
    """Each step's last ``frames`` observations of its episode, as ``VecFrameStack`` stacks them
    (oldest first, zeros before the first), ``(T, frames * D)``."""
    obs = demos.observations
    width = obs.shape[1]
    out = np.zeros((len(obs), frames * width), np.float32)
    first = np.r_[True, demos.episode[1:] != demos.episode[:-1]]
    start = np.maximum.accumulate(np.where(first, np.arange(len(obs)), 0))
    for lag in range(frames):
        source = np.arange(len(obs)) - lag
        ok = source >= start
        out[ok, (frames - 1 - lag) * width : (frames - lag) * width] = obs[source[ok]]
    return out


def _returns(demos: Demos, gamma: float) -> npt.NDArray[np.float64]:
    """Discounted return from each step to its episode's end."""
    out = np.zeros(len(demos))
    running = 0.0
    for t in range(len(demos) - 1, -1, -1):
        if t == len(demos) - 1 or demos.episode[t + 1] != demos.episode[t]:
            running = 0.0
        running = demos.rewards[t] + gamma * running
        out[t] = running
    return out


def _fit(
    parameters: Any,
    forward: Any,
    inputs: npt.NDArray[np.float32],
    targets: npt.NDArray[Any],
    *,
    loss: Literal["ce", "mse"],
    epochs: int,
    batch_size: int,
    learning_rate: float,
    seed: int,
    desc: str,
) -> list[float]:
    """Minibatch Adam on ``forward(inputs)`` against ``targets``; the mean loss per epoch."""
    torch = _torch_seed(seed)
    from tqdm import tqdm

    x = torch.as_tensor(inputs)
    y = torch.as_tensor(targets)
    optimiser = torch.optim.Adam(parameters, lr=learning_rate)
    generator = torch.Generator().manual_seed(seed)
    history = []
    for _ in tqdm(range(epochs), desc=desc, unit="epoch"):
        order = torch.randperm(len(x), generator=generator)
        total = 0.0
        for i in range(0, len(x), batch_size):
            index = order[i : i + batch_size]
            out = forward(x[index])
            if loss == "ce":
                value = torch.nn.functional.cross_entropy(out, y[index])
            else:
                value = torch.nn.functional.mse_loss(out.reshape(-1), y[index].float())
            optimiser.zero_grad()
            value.backward()
            optimiser.step()
            total += float(value.detach()) * len(index)
        history.append(total / len(x))
    return history


# ---------------------------------------------------------------------- evaluation
def evaluate(
    policy_name: str, kind: EnvKind, episodes: Sequence[Start], *, progress: bool = True
) -> list[dict[str, Any]]:
    """Each episode's ``episode_metrics`` (plus its id and steps) under the named policy,
    bound to a plain ``gym.make`` env with its default config except the episode's split."""
    import gymnasium as gym
    from tqdm import tqdm

    from evoplan_gym.policies.episodes import ENV_IDS
    from evoplan_gym.policies.registry import load_policy

    # one observation at a time: threads only contend
    require("torch", "sb3", "a learned policy").set_num_threads(1)

    envs: dict[str, tuple[Any, Any]] = {}
    outcomes = []
    for start in tqdm(episodes, desc=f"eval {policy_name}", unit="ep", disable=not progress):
        key = repr(sorted(start.config.items()))
        if key not in envs:
            env = gym.make(ENV_IDS[kind], config=start.config)
            envs[key] = (env, load_policy(policy_name, env))
        env, policy = envs[key]
        obs, info = env.reset(seed=start.seed, options=start.options)
        policy.reset()
        steps, done = 0, False
        while not done:
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(int(action))
            steps += 1
            done = terminated or truncated
        outcomes.append({**start.options, "steps": steps, **info["episode_metrics"]})
    for env, _ in envs.values():
        env.close()
    return outcomes


# ---------------------------------------------------------------------- BC
def train_bc(config: BCTrainConfig, *, progress: bool = True) -> BCPolicy:
    """Collect the teacher's demonstrations (and DAgger rounds), fit the MLP, save it."""
    begin = time.perf_counter()
    cache = config.demos_dir
    plan = starts(config.env, "train", config.episodes, fast=config.env == "driving")
    demos = _cached_demos(
        config.env,
        config.teacher,
        plan,
        cache,
        "r0",
        config.chunk,
        seed=config.seed,
        progress=progress,
    )
    policy = _fit_bc(config, demos, progress)
    for round_ in range(1, config.dagger_rounds + 1):
        every = starts(config.env, "train", None, fast=config.env == "driving")
        offset = config.episodes + (round_ - 1) * config.dagger_episodes  # new episodes
        picks = [every[(offset + i) % len(every)] for i in range(config.dagger_episodes)]
        # the MLP that acts in round r, kept so that a resumed run relabels the same states
        learner_file = cache / f"{config.env}_{config.teacher}_learner_r{round_}.pt"
        if not learner_file.exists():
            policy.save(learner_file)
        learner = BCPolicy.load(learner_file)
        extra = _cached_demos(
            config.env,
            config.teacher,
            picks,
            cache,
            f"r{round_}",
            config.chunk,
            learner=learner,
            beta=config.dagger_beta,
            seed=config.seed + round_,
            progress=progress,
        )
        demos = Demos.concatenate([demos, extra])
        policy = _fit_bc(config, demos, progress)
    meta = policy.meta
    training = {
        **meta.training,
        "wall_s": round(time.perf_counter() - begin, 1),
        "config": json.loads(json.dumps(asdict(config), default=str)),
    }
    policy = BCPolicy(policy.network, BCMeta(**{**asdict(meta), "training": training}))
    policy.save(config.out)
    return policy


def _fit_bc(config: BCTrainConfig, demos: Demos, progress: bool) -> BCPolicy:
    torch = _torch_seed(config.seed)
    inputs = demos.observations.shape[1]
    network = mlp(inputs, 4)
    history = _fit(
        network.parameters(),
        network,
        demos.observations,
        demos.actions,
        loss="ce",
        epochs=config.epochs,
        batch_size=config.batch_size,
        learning_rate=config.learning_rate,
        seed=config.seed,
        desc="fit BC",
    )
    with torch.no_grad():
        agree = float(
            (network(torch.as_tensor(demos.observations)).argmax(1).numpy() == demos.actions).mean()
        )
    meta = BCMeta(
        env=config.env,
        inputs=inputs,
        n_actions=4,
        route_hint=config.env == "crowdnav",
        teacher=config.teacher,
        seed=config.seed,
        training={
            "demo_steps": len(demos),
            "demo_episodes": len(demos.success),
            "teacher_success": float(demos.success.mean()),
            "train_agreement": agree,
            "final_loss": history[-1],
        },
    )
    return BCPolicy(network, meta)


# ---------------------------------------------------------------------- PPO
def _vec_env(config: PPOTrainConfig) -> Any:
    from stable_baselines3.common.vec_env import (
        DummyVecEnv,
        SubprocVecEnv,
        VecFrameStack,
        VecMonitor,
    )

    def factory(worker: int) -> Any:
        def make() -> Any:
            return make_env(config.env, _env_config(config.env, worker))

        return make

    factories = [factory(i) for i in range(config.n_envs)]
    vec: Any = SubprocVecEnv(factories) if config.n_envs > 1 else DummyVecEnv(factories)
    vec = VecMonitor(vec)
    vec.seed(config.seed)
    if config.frame_stack > 1:
        vec = VecFrameStack(vec, config.frame_stack)
    return vec


def _pretrain(model: Any, config: PPOTrainConfig, progress: bool) -> dict[str, Any]:
    """Behaviour-clone PPO's actor on stacked demonstrations and fit its value head."""
    assert config.pretrain is not None
    torch = _torch_seed(config.seed)
    pre = config.pretrain
    plan = starts(config.env, "train", pre.episodes, fast=config.env == "driving")
    demos = _cached_demos(
        config.env,
        pre.teacher,
        plan,
        pre.demos_dir,
        "r0",
        150,
        seed=config.seed,
        progress=progress,
    )
    inputs = stack_frames(demos, config.frame_stack)
    policy = model.policy

    def actor(x: Any) -> Any:
        return policy.action_net(policy.mlp_extractor.forward_actor(policy.extract_features(x)))

    def critic(x: Any) -> Any:
        return policy.value_net(policy.mlp_extractor.forward_critic(policy.extract_features(x)))

    actor_params = [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()]
    critic_params = [*policy.mlp_extractor.value_net.parameters(), *policy.value_net.parameters()]
    policy.train()
    ce = _fit(
        actor_params,
        actor,
        inputs,
        demos.actions,
        loss="ce",
        epochs=pre.epochs,
        batch_size=512,
        learning_rate=1e-3,
        seed=config.seed,
        desc="pretrain actor",
    )
    returns = _returns(demos, config.ppo.gamma).astype(np.float32)
    mse = _fit(
        critic_params,
        critic,
        inputs,
        returns,
        loss="mse",
        epochs=pre.value_epochs,
        batch_size=512,
        learning_rate=1e-3,
        seed=config.seed,
        desc="pretrain value",
    )
    with torch.no_grad():
        agree = float((actor(torch.as_tensor(inputs)).argmax(1).numpy() == demos.actions).mean())
    return {
        "demo_steps": len(demos),
        "teacher": pre.teacher,
        "actor_ce": ce[-1],
        "value_mse": mse[-1],
        "agreement": agree,
    }


def _save(model: Any, path: Path) -> None:
    """Save atomically (a checkpoint is never half written)."""
    tmp = path.with_suffix(".tmp.zip")
    model.save(tmp)
    tmp.replace(path)


def train_ppo(
    config: PPOTrainConfig, *, timesteps: int | None = None, progress: bool = True
) -> Path:
    """Train (or resume from ``out_dir/latest.zip``) until ``timesteps`` in total; returns the
    path of the latest checkpoint."""
    # small MLPs: threads only contend for the cores
    require("torch", "sb3", "a learned policy").set_num_threads(1)
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import configure

    total = timesteps if timesteps is not None else config.timesteps
    out = config.out_dir
    out.mkdir(parents=True, exist_ok=True)
    latest = out / "latest.zip"
    vec = _vec_env(config)
    meta = {
        "env": config.env,
        "frame_stack": config.frame_stack,
        "route_hint": config.env == "crowdnav",
    }
    model: Any  # an SB3 PPO carrying our evoplan_meta attribute
    if latest.exists():
        model = PPO.load(latest, env=vec, device="cpu")
    else:
        _torch_seed(config.seed)
        hyper = asdict(config.ppo)
        arch = hyper.pop("net_arch")
        model = PPO(
            "MlpPolicy",
            vec,
            seed=config.seed,
            device="cpu",
            policy_kwargs={"net_arch": {"pi": arch, "vf": arch}},
            **hyper,
        )
        model.evoplan_meta = meta
        if config.pretrain is not None:
            info = _pretrain(model, config, progress)
            model.evoplan_meta = {**meta, "pretrain": info}
            _save(model, out / "pretrained.zip")
        model.evoplan_meta = {**model.evoplan_meta, "wall_s": 0.0}
    formats = ["csv"]
    try:
        import tensorboard  # noqa: F401

        formats.append("tensorboard")
    except ImportError:
        pass
    model.set_logger(configure(str(out / "logs"), formats))

    class Periodic(BaseCallback):
        """Checkpoints and val_unseen evaluations every so many steps."""

        def __init__(self) -> None:
            super().__init__()
            self.started = time.perf_counter()
            self.wall0 = float(model.evoplan_meta.get("wall_s", 0.0))
            self.next_ckpt = model.num_timesteps + config.checkpoint_every
            self.next_eval = (
                model.num_timesteps + config.eval_every if config.eval_every else math.inf
            )

        def checkpoint(self) -> None:
            wall = self.wall0 + time.perf_counter() - self.started
            trained: Any = self.model
            trained.evoplan_meta = {
                **trained.evoplan_meta,
                "wall_s": round(wall, 1),
                "timesteps": self.model.num_timesteps,
            }
            _save(self.model, latest)

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_ckpt:
                self.checkpoint()
                self.next_ckpt += config.checkpoint_every
            if self.num_timesteps >= self.next_eval:
                self.checkpoint()
                self.next_eval += config.eval_every
                split = "val_unseen" if config.env == "crowdnav" else "eval"
                outcomes = evaluate(
                    str(latest),
                    config.env,
                    starts(config.env, split, config.eval_episodes),
                    progress=False,
                )
                row = {
                    "timesteps": self.num_timesteps,
                    "success": float(np.mean([o["success"] for o in outcomes])),
                    "collision": float(np.mean([o.get("collision", False) for o in outcomes])),
                }
                if config.env == "driving":
                    row["score"] = float(np.mean([o["score_composed"] for o in outcomes]))
                with (out / "evals.jsonl").open("a", encoding="utf-8") as handle:
                    handle.write(json.dumps(row) + "\n")
                for key, value in row.items():
                    self.logger.record(f"eval/{key}", value)
            return True

    callback = Periodic()
    remaining = total - model.num_timesteps
    try:
        if remaining > 0:
            model.learn(
                remaining, callback=callback, reset_num_timesteps=False, progress_bar=progress
            )
    finally:
        callback.checkpoint()
        vec.close()
    atomic_write(out / "meta.json", json.dumps(model.evoplan_meta, indent=1) + "\n")
    return latest
