"""Evaluation of ``multi_crowdnav_v0``: paired, resumable run files and their statistics.

The multi-robot counterpart of :mod:`evoplan_gym.eval.runner`, on the same records
(:mod:`~evoplan_gym.eval.records`: one JSON line per episode, resumed on rerun), episode choice
(:func:`~evoplan_gym.eval.episodes.stratified` over the split's layouts) and paired statistics
(:mod:`~evoplan_gym.eval.stats`). A condition is the number of robots, the env config, one
policy that drives every robot (each with its own memory: parameter sharing), and the shield:
none, ``independent`` or ``priority`` (:mod:`evoplan_gym.wrappers.multi_shield`).

A record's ``metrics`` hold every robot's CrowdNav metrics under ``agents`` and the episode's
outcomes: ``collision`` (some robot touched a human or another robot), ``robot_collision``,
``human_collision``, and the per-robot rates ``success_rate``, ``collision_rate``,
``robot_collision_rate``, ``human_collision_rate`` (fractions of the robots). Episodes are the
pairing unit (robots of one episode are not independent): binary outcomes get McNemar CIs
(:func:`~evoplan_gym.eval.stats.mcnemar_delta`), per-robot rates the paired bootstrap over
episodes (:func:`~evoplan_gym.eval.stats.paired_bootstrap`).

Example::

    condition = MultiCondition(num_robots=4, env_config={"num_humans": 20},
                               policy="crowdnav-ppo", shield="configs/shield/multi_crowdnav.yaml",
                               mode="priority")
    result = run_multi_eval(condition, "results/runs/multi_priority.jsonl", episodes=200)
"""

from __future__ import annotations

import time
import types
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np

import evoplan_gym
from evoplan_gym.eval.episodes import Catalogue, EpisodeRef, select
from evoplan_gym.eval.records import (
    RecordWriter,
    canonical_sha256,
    check_condition,
    episode_record,
    file_sha256,
)
from evoplan_gym.eval.stats import mcnemar_delta, pair_records, paired_bootstrap
from evoplan_gym.policies import Policy, load_policy

__all__ = [
    "MULTI_OUTCOMES",
    "MULTI_RATES",
    "MultiCondition",
    "MultiPolicy",
    "MultiRunResult",
    "StepHook",
    "catalogue",
    "eval_command",
    "multi_deltas",
    "multi_summary",
    "run_multi_episode",
    "run_multi_eval",
]

#: Per-episode binary outcomes (some robot had it), compared with McNemar.
MULTI_OUTCOMES = ("collision", "robot_collision", "human_collision")
#: Per-episode fractions of the robots, compared with the paired bootstrap.
MULTI_RATES = ("success_rate", "collision_rate", "robot_collision_rate", "human_collision_rate")
ShieldMode = Literal["independent", "priority"]


@dataclass(frozen=True)
class MultiCondition:
    """One evaluated multi-robot condition.

    :param num_robots: robots per episode.
    :param env_config: CrowdNav settings of the env (``split`` defaults to ``val_unseen``).
    :param policy: a registered policy or checkpoint path that acts on one robot's observation
        (``crowdnav-ppo``, ``crowdnav-bc``, ``random``; the privileged experts read a
        single-robot env and do not apply).
    :param shield: a ``configs/shield/*.yaml`` file, or ``None`` for no shield.
    :param mode: ``independent`` or ``priority`` shields (with ``shield``).
    :param order: the priority shield's ``fixed`` or ``rotating`` order.
    :param profile: the shield file's gate profile.
    :param seed: base seed; an episode's seed is this plus its index in the split.
    :param cautious: the priority shield's ``cautious`` setting.
    :param rounds: the priority shield's decisions per robot each step.
    :param reactive: the shields predict the humans reacting to the other robots (social
        force) instead of at constant velocity.
    """

    num_robots: int = 4
    env_config: Mapping[str, Any] = field(default_factory=dict)
    policy: str = "crowdnav-ppo"
    shield: str | None = None
    mode: ShieldMode = "priority"
    order: Literal["fixed", "rotating"] = "fixed"
    profile: str = "default"
    seed: int = 0
    cautious: bool = False
    rounds: int = 1
    reactive: bool = False

    def config(self) -> dict[str, Any]:
        return {"split": "val_unseen", **dict(self.env_config)}

    def make_env(self) -> Any:
        """The parallel env, under the shields if any."""
        from evoplan_gym.envs import multi_crowdnav_v0

        env = multi_crowdnav_v0.parallel_env(self.num_robots, self.config())
        if self.shield is None:
            return env
        from evoplan_gym.wrappers.multi_shield import IndependentShields, PriorityShield

        if self.mode not in ("independent", "priority"):
            raise ValueError(f"mode must be 'independent' or 'priority', got {self.mode!r}")
        kind = PriorityShield if self.mode == "priority" else IndependentShields
        return kind.from_config(
            env,
            self.shield,
            profile=self.profile,
            order=self.order,
            cautious=self.cautious,
            rounds=self.rounds,
            reactive=self.reactive,
        )

    def described(self) -> dict[str, Any]:
        """The condition as records carry it (with the shield file's hash)."""
        shield: dict[str, Any] | None = None
        if self.shield is not None:
            shield = {
                "path": str(self.shield),
                "sha256": file_sha256(self.shield),
                "mode": self.mode,
                "order": self.order,
                "profile": self.profile,
            }
            if self.cautious:  # only then: records of the default keep their hash
                shield["cautious"] = True
            if self.rounds != 1:
                shield["rounds"] = self.rounds
            if self.reactive:
                shield["reactive"] = True
        return {
            "env_id": "multi_crowdnav_v0",
            "num_robots": self.num_robots,
            "env_config": self.config(),
            "policy": self.policy,
            "shield": shield,
            "seed": self.seed,
        }


class _HintSource:
    """What :func:`~evoplan_gym.policies.features.route_hint` reads of a CrowdNav env, for
    robot ``i`` of a multi-robot env: the shipped policies see the same route hint there."""

    def __init__(self, env: Any, i: int) -> None:
        self._env, self._i = env, i

    @property
    def episode(self) -> Any:
        return self._env.episode

    @property
    def state(self) -> Any:
        return types.SimpleNamespace(yaw=self._env.state.yaw[self._i : self._i + 1])

    @property
    def distance_field(self) -> Any:
        return self._env.fields[self._i]

    @property
    def goal(self) -> np.ndarray:
        return np.asarray(self._env.goals[self._i])

    @property
    def config(self) -> Any:
        return self._env.config

    def robot_position(self) -> np.ndarray:
        state = self._env.state
        return np.array([state.x[self._i], state.y[self._i]])


class MultiPolicy:
    """One policy driving every robot in one batched call, each robot with its own memory
    (parameter sharing; a policy with memory keeps one row of SB3's ``state`` per robot).

    The shipped CrowdNav policies see the route hint; it is appended here per robot.
    """

    def __init__(self, name_or_path: str, env: Any) -> None:
        self.base = env.unwrapped
        self.policy: Policy = load_policy(name_or_path)
        self.hint = bool(getattr(self.policy, "route_hint", False))
        self._memory: dict[str, Any] = {}

    def reset(self) -> None:
        self.policy.reset()
        self._memory = {}

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.int64]:
        from evoplan_gym.envs.crowdnav.env import CrowdNavEnv
        from evoplan_gym.policies.features import route_hint

        agents = list(observations)
        rows = []
        for agent in agents:
            obs = observations[agent]
            if self.hint:
                source = _HintSource(self.base, self.base.possible_agents.index(agent))
                obs = np.concatenate([obs, route_hint(cast(CrowdNavEnv, source))])
            rows.append(obs)
        fresh = not self._memory
        state = None if fresh else np.stack([self._memory[agent] for agent in agents])
        actions, state = self.policy.predict(
            np.stack(rows), state=state, episode_start=np.full(len(agents), fresh)
        )
        if state is not None:
            self._memory = dict(zip(agents, np.asarray(state), strict=True))
        return {
            agent: np.int64(a)
            for agent, a in zip(agents, np.asarray(actions).reshape(-1), strict=True)
        }


#: Called after every step with the env and what ``step`` returned (a benchmark's probe).
StepHook = Callable[[Any, Mapping[str, bool], Mapping[str, bool], Mapping[str, Any]], None]


def run_multi_episode(
    env: Any, policy: MultiPolicy, ref: EpisodeRef, seed: int, on_step: StepHook | None = None
) -> dict[str, Any]:
    """Roll one episode out; the part of its record that the episode decides. ``on_step``
    (env, terminations, truncations, infos) sees every step, changing nothing."""
    start = time.perf_counter()
    observations, _ = env.reset(seed=seed, options=ref.options)
    policy.reset()
    agents: dict[str, dict[str, Any]] = {}
    steps = vetoes = decisions = 0
    shielded = False
    while env.agents:
        live = {agent: observations[agent] for agent in env.agents}
        observations, _, terminations, truncations, infos = env.step(policy.act(live))
        steps += 1
        if on_step is not None:
            on_step(env, terminations, truncations, infos)
        for agent, info in infos.items():
            if "shield" in info:
                shielded = True
                decisions += 1
                vetoes += bool(info["shield"]["vetoed"])
            if terminations[agent] or truncations[agent]:
                agents[agent] = {**info["episode_metrics"], "truncated": bool(truncations[agent])}
    rows = list(agents.values())
    metrics: dict[str, Any] = {"agents": agents, "steps": steps}
    for outcome in MULTI_OUTCOMES:
        metrics[outcome] = any(row[outcome] for row in rows)
    metrics["success_rate"] = float(np.mean([row["success"] for row in rows]))
    for outcome in MULTI_OUTCOMES:
        metrics[f"{outcome}_rate"] = float(np.mean([row[outcome] for row in rows]))
    shield = None
    if shielded:
        shield = {"vetoes": vetoes, "steps": decisions, "veto_rate": vetoes / decisions}
    return {"metrics": metrics, "shield": shield, "wall_s": round(time.perf_counter() - start, 4)}


def catalogue(env: Any) -> Catalogue:
    """The split's episodes, each with its layout as stratum (as CrowdNav's catalogue)."""
    episodes = env.unwrapped.episodes
    refs = [
        EpisodeRef(eid, episodes[eid].layout_id, i, {"episode_id": eid})
        for i, eid in enumerate(episodes.ids)
    ]
    return Catalogue(episodes.split, refs)


@dataclass
class MultiRunResult:
    """What :func:`run_multi_eval` did (as :class:`~evoplan_gym.eval.runner.RunResult`)."""

    path: Path
    records: list[dict[str, Any]]
    selected: int
    resumed: int
    ran: int


def run_multi_eval(
    condition: MultiCondition,
    out: str | Path,
    *,
    episodes: int | None = None,
    subset: str | None = None,
    episode_ids: Sequence[str] | None = None,
    progress: bool = True,
) -> MultiRunResult:
    """Evaluate ``condition`` on ``episodes`` drawn evenly over the layouts, or a shipped
    ``subset`` (all without either: :func:`~evoplan_gym.eval.episodes.select`) into the run
    file ``out``, resuming it (an interrupted run loses at most one episode).

    :param episode_ids: run these episodes of the split instead (a benchmark interleaving
        conditions chunk by chunk, so every condition holds the same episodes at any time).

    :raises RecordFileError: ``out`` holds records of another condition, or is corrupt.
    """
    from tqdm import tqdm

    env = condition.make_env()
    episode_list = catalogue(env)
    if episode_ids is not None:
        refs = [episode_list[episode_id] for episode_id in episode_ids]
    else:
        refs = select(episode_list, episodes=episodes, subset=subset)
    policy = MultiPolicy(condition.policy, env)
    described = condition.described()
    sha = canonical_sha256(described)
    provenance = {
        "package_version": evoplan_gym.__version__,
        "episodes_sha256": file_sha256(env.unwrapped.episodes.path),
    }
    out = Path(out)
    with RecordWriter.open(out) as writer:
        check_condition(out, writer.records, described)
        todo = [ref for ref in refs if ref.episode_id not in writer.episode_ids]
        wanted = {ref.episode_id for ref in refs}
        chosen = [r for r in writer.records if r["episode_id"] in wanted]
        resumed = len(chosen)
        bar = tqdm(total=len(refs), initial=resumed, disable=not progress, unit="ep", desc=out.name)
        for ref in todo:
            seed = condition.seed + ref.index
            record = episode_record(
                episode_id=ref.episode_id,
                seed=seed,
                stratum=ref.stratum,
                condition=described,
                condition_sha256=sha,
                provenance=provenance,
                result=run_multi_episode(env, policy, ref, seed),
            )
            writer.append(record)
            chosen.append(record)
            bar.update()
            metrics = [r["metrics"] for r in chosen]
            bar.set_postfix(
                SR=f"{100 * np.mean([m['success_rate'] for m in metrics]):.1f}%",
                CT=f"{100 * np.mean([m['collision_rate'] for m in metrics]):.1f}%",
            )
        bar.close()
    order = {ref.episode_id: i for i, ref in enumerate(refs)}
    chosen.sort(key=lambda r: order[r["episode_id"]])
    return MultiRunResult(out, chosen, len(refs), resumed, len(todo))


def multi_summary(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Rates of one run, in percent: per episode (some robot) and per robot, and vetoes."""
    if not records:
        raise ValueError("no records to summarise")
    metrics = [r["metrics"] for r in records]
    summary: dict[str, Any] = {"episodes": len(records)}
    for outcome in MULTI_OUTCOMES:
        summary[f"{outcome}_episode_pct"] = 100 * float(np.mean([m[outcome] for m in metrics]))
    for rate in MULTI_RATES:
        summary[f"{rate}_pct"] = 100 * float(np.mean([m[rate] for m in metrics]))
    shielded = [r["shield"] for r in records if r.get("shield")]
    steps = sum(s["steps"] for s in shielded)
    summary["veto_rate_pct"] = 100 * sum(s["vetoes"] for s in shielded) / steps if steps else 0.0
    return summary


def multi_deltas(
    treated: Sequence[Mapping[str, Any]], control: Sequence[Mapping[str, Any]]
) -> dict[str, Any]:
    """Paired differences of ``treated`` against ``control`` on their shared episodes, in
    percentage points: McNemar for the binary outcomes, paired bootstrap for the rates."""
    t, c = pair_records(treated, control)
    out: dict[str, Any] = {"episodes": len(t)}
    for outcome in MULTI_OUTCOMES:
        delta = mcnemar_delta(
            [r["metrics"][outcome] for r in t], [r["metrics"][outcome] for r in c]
        )
        out[f"d_{outcome}_episode"] = delta.as_dict()
    for rate in MULTI_RATES:
        boot = paired_bootstrap(
            [100 * r["metrics"][rate] for r in t], [100 * r["metrics"][rate] for r in c]
        )
        out[f"d_{rate}"] = boot.as_dict()
    return out


def eval_command(args: Any) -> int:
    """``evoplan eval --env multi_crowdnav``: one condition into a run file (see ``--help``)."""
    import json

    if args.config is not None:
        raise ValueError("--env multi_crowdnav takes its settings as flags, not --config")
    missing = [f"--{key}" for key in ("policy", "out") if getattr(args, key) is None]
    if missing:
        raise ValueError(f"{', '.join(missing)} required")
    shield_flags = {
        "--shield-mode": args.shield_mode is not None,
        "--order": args.order is not None,
        "--rounds": args.rounds is not None,
        "--cautious": args.cautious,
        "--reactive": args.reactive,
    }
    if args.shield is None and any(shield_flags.values()):
        given = ", ".join(flag for flag, on in shield_flags.items() if on)
        raise ValueError(f"{given} set the shield: pass --shield F with them")
    if args.shield_baseline is not None or args.formula is not None or args.alpha is not None:
        raise ValueError(
            "--env multi_crowdnav: --shield-baseline, --formula and --alpha are single-robot "
            "options; write the formula in the --shield file"
        )
    if args.backend not in (None, "local") or args.workers not in (None, 1):
        raise ValueError("--env multi_crowdnav runs in one process: drop --workers and --backend")
    env_config = {} if args.env_config is None else json.loads(args.env_config)
    if args.split is not None:
        env_config["split"] = args.split
    condition = MultiCondition(
        num_robots=args.num_robots or 4,
        env_config=env_config,
        policy=args.policy,
        shield=None if args.shield is None else str(args.shield),
        mode=args.shield_mode or "priority",
        order=args.order or "fixed",
        profile=args.profile or "default",
        seed=args.seed or 0,
        cautious=args.cautious,
        rounds=1 if args.rounds is None else args.rounds,
        reactive=args.reactive,
    )
    result = run_multi_eval(condition, args.out, episodes=args.episodes, subset=args.subset)
    summary = multi_summary(result.records)
    print(
        f"{result.path}: {len(result.records)} of {result.selected} episodes recorded "
        f"({result.ran} run now, {result.resumed} already there); SR per robot "
        f"{summary['success_rate_pct']:.1f}%, collisions per robot "
        f"{summary['collision_rate_pct']:.1f}% (robot-robot "
        f"{summary['robot_collision_rate_pct']:.1f}%)"
    )
    return 0
