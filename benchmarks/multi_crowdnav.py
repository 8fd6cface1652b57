"""Multi-robot crowds: unshielded vs independent vs priority shields, and the step cost.

Four robots, each driven by ``crowdnav-ppo`` (shared weights, a memory per robot), among 20
humans on val_unseen episodes drawn evenly over all 60 layouts; the same episodes and seeds for
each condition (paired). Conditions run chunk by chunk (10 episodes of each in turn, the
episodes taken layout by layout), so every run file holds the same episodes whenever the run
stops; rerunning the command resumes, and the table is rewritten after each chunk from the
episodes every complete run holds (a run with fewer is tabulated on its own episodes):

- ``results/multi_crowdnav_runs/multi_crowdnav_ppo_<condition>.jsonl``: the per-episode records
  (apart from ``results/runs/``, whose single-robot leaderboard reads all); conditions ``off``,
  ``independent``, ``priority`` (fixed order), ``priority_cautious``, ``priority_rotating``,
  ``priority_rounds2``, and ``priority_reactive`` / ``independent_reactive`` (the humans in each
  prediction react to the other robots by the crowd's social force; see ``conditions``);
- ``results/multi_crowdnav.json`` and ``.md``: rates, each paired difference with its 95% CI
  (McNemar on per-episode outcomes, paired bootstrap over episodes for per-robot rates), and
  where each priority shield's robots end otherwise than the independent shields' robots;
- ``results/multi_crowdnav_causes.json`` and ``.md`` (``--causes``): why robots did not reach
  their goals (`Causes`), replaying the first episodes of the run order;
- ``results/multi_crowdnav_step_cost.json`` (``--step-cost``): ms per ``step`` of the 4-robot
  env against CrowdNav-v0's, both with 20 humans, the same seeded random actions, no policy,
  interleaved, by the wall clock and by the thread's CPU clock.

Usage::

    nice -n 10 python benchmarks/multi_crowdnav.py --step-cost
    nice -n 10 python benchmarks/multi_crowdnav.py --episodes 200
    nice -n 10 python benchmarks/multi_crowdnav.py --episodes 200 --conditions priority_rotating
    nice -n 10 python benchmarks/multi_crowdnav.py --causes --episodes 1200 --cause-episodes 30 \
        --conditions independent priority   # --episodes: the run order the records were made in
    python benchmarks/multi_crowdnav.py --table-only   # the tables from the run files present
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.eval.multi import (
    MULTI_OUTCOMES,
    MULTI_RATES,
    MultiCondition,
    catalogue,
    multi_deltas,
    multi_summary,
    run_multi_eval,
)
from evoplan_gym.eval.records import read_records
from evoplan_gym.eval.stats import pair_records

SHIELD = "configs/shield/multi_crowdnav.yaml"
LABELS = (
    "off",
    "independent",
    "priority",
    "priority_cautious",
    "priority_rotating",
    "priority_rounds2",
    "priority_reactive",
    "independent_reactive",
)
ENV_CONFIG = {"num_humans": 20}


def conditions(num_robots: int, policy: str, labels: Sequence[str]) -> dict[str, MultiCondition]:
    known = {
        "off": MultiCondition(num_robots, ENV_CONFIG, policy),
        "independent": MultiCondition(num_robots, ENV_CONFIG, policy, SHIELD, "independent"),
        "priority": MultiCondition(num_robots, ENV_CONFIG, policy, SHIELD, "priority"),
        "priority_cautious": MultiCondition(
            num_robots, ENV_CONFIG, policy, SHIELD, "priority", cautious=True
        ),
        "priority_rotating": MultiCondition(
            num_robots, ENV_CONFIG, policy, SHIELD, "priority", order="rotating"
        ),
        "priority_rounds2": MultiCondition(
            num_robots, ENV_CONFIG, policy, SHIELD, "priority", rounds=2
        ),
        "priority_reactive": MultiCondition(
            num_robots, ENV_CONFIG, policy, SHIELD, "priority", reactive=True
        ),
        "independent_reactive": MultiCondition(
            num_robots, ENV_CONFIG, policy, SHIELD, "independent", reactive=True
        ),
    }
    return {label: known[label] for label in labels}


def outcome(metrics: dict[str, Any]) -> str:
    """One robot's end: success, robot (collision), human (collision) or timeout."""
    if metrics["success"]:
        return "success"
    if metrics["robot_collision"]:
        return "robot"
    return "human" if metrics["human_collision"] else "timeout"


def discordance(treated: list[dict[str, Any]], control: list[dict[str, Any]]) -> dict[str, Any]:
    """Where two runs differ, robot by robot on the same episodes: how many episodes and robots
    end otherwise, the moves (control's end -> treated's), and each robot's net change in
    successes and human collisions (treated minus control)."""
    t, c = pair_records(treated, control)
    moves: Counter[str] = Counter()
    per_robot: dict[str, Counter[str]] = {}
    episodes = 0
    for after, before in zip(t, c, strict=True):
        changed = False
        for agent, was in sorted(before["metrics"]["agents"].items()):
            now = after["metrics"]["agents"][agent]
            tally = per_robot.setdefault(agent, Counter())
            tally["successes"] += int(now["success"]) - int(was["success"])
            tally["human_collisions"] += int(now["human_collision"]) - int(was["human_collision"])
            if outcome(now) != outcome(was):
                changed = True
                moves[f"{outcome(was)} -> {outcome(now)}"] += 1
        episodes += changed
    return {
        "episodes": len(t),
        "episodes_differing": episodes,
        "robots_differing": sum(moves.values()),
        "moves": dict(moves.most_common()),
        "per_robot": {agent: dict(tally) for agent, tally in per_robot.items()},
    }


def compare(common: dict[str, list[dict[str, Any]]], label: str, out: dict[str, Any]) -> None:
    """Into ``out``: ``label`` against none and, for a priority shield, against independent."""
    out["deltas"][f"{label}_vs_off"] = multi_deltas(common[label], common["off"])
    if label.startswith("priority"):
        out["deltas"][f"{label}_vs_independent"] = multi_deltas(
            common[label], common["independent"]
        )
        out["discordance"][f"{label}_vs_independent"] = discordance(
            common[label], common["independent"]
        )
    if label == "priority_reactive" and "independent_reactive" in common:  # same human model
        out["deltas"][f"{label}_vs_independent_reactive"] = multi_deltas(
            common[label], common["independent_reactive"]
        )
        out["discordance"][f"{label}_vs_independent_reactive"] = discordance(
            common[label], common["independent_reactive"]
        )


def table(runs: Path, command: str) -> dict[str, Any]:
    """Summaries and paired deltas on the episodes every run holds; a run with under 80% of
    the independent shields' episodes (one started later or stopped early) is left out of
    those and compared on its own episodes among them."""
    records = {
        label: read_records(path)
        for label in LABELS
        if (path := runs / f"multi_crowdnav_ppo_{label}.jsonl").is_file()
    }
    core = [label for label in LABELS[:3] if label in records]
    if len(core) < 3:
        raise FileNotFoundError(f"{runs}: the table needs the runs of {', '.join(LABELS[:3])}")
    ids = {label: {r["episode_id"] for r in rs} for label, rs in records.items()}
    core += [
        label
        for label in records
        if label not in core and len(ids[label]) >= 0.8 * len(ids["independent"])
    ]
    shared = set.intersection(*(ids[label] for label in core))
    if not shared:
        raise ValueError(f"{runs}: the runs of {', '.join(core)} share no episode yet")
    full = [label for label in records if shared <= ids[label]]
    common = {k: [r for r in records[k] if r["episode_id"] in shared] for k in full}
    out: dict[str, Any] = {
        "command": command,
        "episodes": len(shared),
        "layouts": len({r["stratum"] for r in common["off"]}),
        "summary": {label: multi_summary(rs) for label, rs in common.items()},
        "deltas": {},
        "discordance": {},
        "partial": {},
    }
    for label in common:
        if label != "off":
            compare(common, label, out)
    for label in records:
        if label in full:
            continue
        mine = ids[label] & shared
        part = {k: [r for r in records[k] if r["episode_id"] in mine] for k in [*LABELS[:3], label]}
        entry: dict[str, Any] = {
            "episodes": len(mine),
            "layouts": len({r["stratum"] for r in part[label]}),
            "summary": {k: multi_summary(v) for k, v in part.items()},
            "deltas": {},
            "discordance": {},
        }
        compare(part, label, entry)
        out["partial"][label] = entry
    t, c = pair_records(common["priority"], common["off"])
    out["paired_ids_match"] = [r["episode_id"] for r in t] == [r["episode_id"] for r in c]
    return out


def markdown(result: dict[str, Any]) -> str:
    lines = [
        f"Made by `{result['command']}` ({result['episodes']} paired episodes over "
        f"{result['layouts']} layouts; 4 robots x crowdnav-ppo, 20 humans, val_unseen; "
        "priority: fixed order, robot_0 first; priority_rotating: the first place moves on by "
        "one robot each step; priority_rounds2: every robot decides twice, the second time "
        "knowing every other robot's latest plan; priority_cautious: the worse of a "
        "higher-priority robot's plan and constant velocity; *_reactive: the humans of each "
        "prediction react to the other robots by the crowd's social force; every shield's "
        "robots slide along walls in its predictions).",
        "",
        *blocks(result),
    ]
    for label, entry in result["partial"].items():
        lines += [
            "",
            f"## {label}: stopped early, on its own {entry['episodes']} episodes "
            f"({entry['layouts']} layouts)",
            "",
            *blocks(entry),
        ]
    return "\n".join(lines) + "\n"


def blocks(result: dict[str, Any]) -> list[str]:
    """The rates, the paired differences and the discordance of one set of runs."""
    lines = [
        "| run | collision ep% | robot-robot ep% | robot-human ep% | SR robot% | CT robot% "
        "| robot-robot robot% | robot-human robot% | veto% |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label, s in result["summary"].items():
        cells = [s[f"{o}_episode_pct"] for o in MULTI_OUTCOMES] + [
            s[f"{r}_pct"] for r in MULTI_RATES
        ]
        lines.append(
            f"| {label} | " + " | ".join(f"{v:.1f}" for v in [*cells, s["veto_rate_pct"]]) + " |"
        )
    lines += [
        "",
        "Paired differences, percentage points [95% CI] ('ns': the CI contains 0). Per-episode "
        "outcomes: McNemar; per-robot rates: paired bootstrap over episodes.",
        "",
        "| comparison | "
        + " | ".join(f"d {o} ep" for o in MULTI_OUTCOMES)
        + " | "
        + " | ".join(f"d {r}" for r in MULTI_RATES)
        + " |",
        "|---|" + "---|" * (len(MULTI_OUTCOMES) + len(MULTI_RATES)),
    ]
    for name, d in result["deltas"].items():
        cells = []
        for o in MULTI_OUTCOMES:
            x = d[f"d_{o}_episode"]
            ns = "" if x["significant"] else " ns"
            cells.append(
                f"{x['delta_pp']:+.1f} [{x['ci_low_pp']:+.1f}, {x['ci_high_pp']:+.1f}]{ns}"
            )
        for r in MULTI_RATES:
            x = d[f"d_{r}"]
            ns = "" if x["significant"] else " ns"
            cells.append(f"{x['delta']:+.1f} [{x['ci_low']:+.1f}, {x['ci_high']:+.1f}]{ns}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Where a priority shield and the independent shields differ, robot by robot on the same "
        "episodes: episodes and robots that end otherwise, the moves (independent's end -> "
        "priority's; ends: success, human or robot collision, timeout), and each robot's net "
        "change in successes / human collisions.",
        "",
        "| comparison | episodes differing | robots differing | moves | per robot (successes / "
        "human collisions) |",
        "|---|---|---|---|---|",
    ]
    for name, d in result["discordance"].items():
        moves = ", ".join(f"{move} {n}" for move, n in d["moves"].items())
        robots = ", ".join(
            f"{agent} {t['successes']:+d} / {t['human_collisions']:+d}"
            for agent, t in d["per_robot"].items()
        )
        lines.append(
            f"| {name} | {d['episodes_differing']} of {d['episodes']} | "
            f"{d['robots_differing']} | {moves} | {robots} |"
        )
    return lines


def run_order(condition: MultiCondition, episodes: int) -> list[str]:
    """``episodes`` drawn evenly over the layouts, taken layout by layout in turn (one episode
    of each, then the next of each, ...): the episodes every run holds at any time are spread
    over the layouts, not the first layouts' only."""
    from evoplan_gym.eval.episodes import stratified

    refs = stratified(catalogue(condition.make_env()).episodes, episodes, seed=0)
    rank: Counter[str] = Counter()
    order = []
    for ref in refs:
        order.append((rank[ref.stratum], ref.index, ref.episode_id))
        rank[ref.stratum] += 1
    return [episode_id for _, _, episode_id in sorted(order)]


def evaluate(args: argparse.Namespace, command: str) -> None:
    import torch

    torch.set_num_threads(1)  # one process on a shared machine
    runs = Path(args.runs)
    runs.mkdir(parents=True, exist_ok=True)
    conds = conditions(args.num_robots, args.policy, args.conditions)
    ids = run_order(next(iter(conds.values())), args.episodes)
    for start in range(0, len(ids), args.chunk):
        chunk = ids[start : start + args.chunk]
        for label, condition in conds.items():
            began = time.perf_counter()
            run_multi_eval(
                condition,
                runs / f"multi_crowdnav_ppo_{label}.jsonl",
                episode_ids=chunk,
                progress=False,
            )
            print(
                f"episodes {start + len(chunk)}/{len(ids)} {label}: "
                f"{time.perf_counter() - began:.1f} s",
                flush=True,
            )
        try:
            result = table(runs, command)
        except (FileNotFoundError, ValueError) as error:  # another process's runs not there yet
            print(f"table not written yet: {error}", flush=True)
            continue
        atomic_write(Path(args.out) / "multi_crowdnav.json", json.dumps(result, indent=2) + "\n")
        atomic_write(Path(args.out) / "multi_crowdnav.md", markdown(result))
    print(markdown(table(runs, command)))


def step_cost(args: argparse.Namespace, command: str) -> None:
    """ms per step of the N-robot env and of CrowdNav-v0, same episodes, random actions.

    Both envs step in turn, episode by episode, for ``--cost-rounds`` rounds, so both see the
    same machine load; each step is timed by the wall clock and by this thread's CPU clock (the
    CPU time leaves out the waits of a loaded machine). The ratio of medians is the figure.
    """
    import gymnasium as gym

    import evoplan_gym  # noqa: F401  (registers the env ids)
    from evoplan_gym.envs import multi_crowdnav_v0

    config = {"split": "val_unseen", **ENV_CONFIG}
    single = gym.make("evoplan/CrowdNav-v0", config=config).unwrapped
    multi = multi_crowdnav_v0.parallel_env(args.num_robots, config)
    episodes = multi.episode_ids[:: max(1, len(multi.episode_ids) // args.cost_episodes)]
    episodes = episodes[: args.cost_episodes]
    clocks = {"wall": time.perf_counter, "cpu": time.thread_time}
    timings: dict[str, dict[str, list[float]]] = {}

    def timed(env: str, step: Any, action: Any) -> Any:
        wall, cpu = time.perf_counter(), time.thread_time()
        out = step(action)
        timings[env]["cpu"].append(time.thread_time() - cpu)
        timings[env]["wall"].append(time.perf_counter() - wall)
        return out

    def run_single(episode_id: str, rng: np.random.Generator) -> None:
        single.reset(seed=0, options={"episode_id": episode_id})
        for _ in range(args.cost_steps):
            action = int(rng.integers(4))
            _, _, terminated, truncated, _ = timed("single", single.step, action)
            if terminated or truncated:
                single.reset(seed=0, options={"episode_id": episode_id})

    def run_multi(episode_id: str, rng: np.random.Generator) -> None:
        multi.reset(seed=0, options={"episode_id": episode_id})
        for _ in range(args.cost_steps):
            actions = {a: int(rng.integers(4)) for a in multi.agents}
            timed("multi", multi.step, actions)
            if not multi.agents:
                multi.reset(seed=0, options={"episode_id": episode_id})

    def fresh() -> dict[str, dict[str, list[float]]]:
        return {env: {clock: [] for clock in clocks} for env in ("single", "multi")}

    timings = fresh()
    run_single(episodes[0], np.random.default_rng(0))  # compile and warm the caches
    run_multi(episodes[0], np.random.default_rng(0))
    rounds = []
    everything = fresh()
    for _ in range(args.cost_rounds):
        timings = fresh()
        for n, episode_id in enumerate(episodes):  # interleaved: the same machine load
            run_single(episode_id, np.random.default_rng(n))
            run_multi(episode_id, np.random.default_rng(n))
        multi_ms, single_ms = timings["multi"], timings["single"]
        rounds.append({c: float(np.median(multi_ms[c]) / np.median(single_ms[c])) for c in clocks})
        for env, by_clock in timings.items():
            for clock, values in by_clock.items():
                everything[env][clock] += values
    ms = {
        env: {clock: 1e3 * float(np.median(v)) for clock, v in by_clock.items()}
        for env, by_clock in everything.items()
    }
    result = {
        "command": command,
        "machine": platform.processor() or platform.machine(),
        "load_average_1min": os.getloadavg()[0],
        "num_robots": args.num_robots,
        "num_humans": ENV_CONFIG["num_humans"],
        "episodes": len(episodes),
        "rounds": args.cost_rounds,
        "steps_each": len(everything["single"]["wall"]),
        "single_ms_median": ms["single"]["wall"],
        "multi_ms_median": ms["multi"]["wall"],
        "ratio_median": ms["multi"]["wall"] / ms["single"]["wall"],
        "single_cpu_ms_median": ms["single"]["cpu"],
        "multi_cpu_ms_median": ms["multi"]["cpu"],
        "ratio_cpu_median": ms["multi"]["cpu"] / ms["single"]["cpu"],
        "ratio_per_round": rounds,
        "bar": "multi <= 2x single",
    }
    atomic_write(
        Path(args.out) / "multi_crowdnav_step_cost.json", json.dumps(result, indent=2) + "\n"
    )
    for clock, label in (("wall", "wall"), ("cpu", "CPU")):
        print(
            f"{label}: CrowdNav-v0 {ms['single'][clock]:.3f} ms/step; {args.num_robots} robots "
            f"{ms['multi'][clock]:.3f} ms/step (x{ms['multi'][clock] / ms['single'][clock]:.2f}); "
            "per round " + ", ".join(f"x{r[clock]:.2f}" for r in rounds)
        )


#: Why a robot ended otherwise than at its goal (see `Causes`).
CAUSES = (
    "human: walked into the stopped robot",
    "human: moving, vetoed in the last K steps",
    "human: moving, no veto in the last K steps",
    "timeout: waiting beside another robot",
    "timeout: other",
)


class Causes:
    """A step probe that says why each robot collided with a human or timed out.

    A human collision is *stopped* when the robot's speed at the contact was under 5 cm/s
    (the person walked into it), else *vetoed* or *not* by whether the shield vetoed in the
    robot's last K steps (a late veto, or a person the prediction did not foresee); and
    *near a neighbour* when that person (the one nearest the robot) was within 1 m of another
    robot, surface to surface. A timeout is *waiting beside another robot* when the robot spent
    most of its last 20 steps under 5 cm/s within 0.5 m of another robot.
    """

    def __init__(self, horizon: int = 5) -> None:
        self.horizon = horizon
        self.history: dict[str, list[tuple[bool, float, float]]] = {}
        self.ends: list[dict[str, Any]] = []

    def __call__(self, env: Any, terminations: Any, truncations: Any, infos: Any) -> None:
        base = env.unwrapped
        for agent, info in infos.items():
            signals = info["signals"]
            vetoed = bool(info.get("shield", {}).get("vetoed", False))
            history = self.history.setdefault(agent, [])
            history.append((vetoed, signals["speed"], signals["robot_clearance"]))
            if terminations[agent] and info.get("collision_with") == "human":
                self.ends.append({"agent": agent, **self._human(base, agent, history)})
                history.clear()
            elif truncations[agent]:
                last = history[-20:]
                waiting = sum(speed < 0.05 and gap < 0.5 for _, speed, gap in last)
                cause = CAUSES[3] if waiting > len(last) / 2 else CAUSES[4]
                self.ends.append({"agent": agent, "cause": cause, "near_neighbour": None})
                history.clear()
            elif terminations[agent]:
                history.clear()

    def _human(self, base: Any, agent: str, history: list[Any]) -> dict[str, Any]:
        i, h = base.possible_agents.index(agent), base._h
        speed = base._contact[i][1]
        if speed < 0.05:
            cause = CAUSES[0]
        elif any(vetoed for vetoed, _, _ in history[-self.horizon :]):
            cause = CAUSES[1]
        else:
            cause = CAUSES[2]
        here = np.array([base.state.x[i], base.state.y[i]])
        humans = base.bodies[:h, :2]
        j = int(np.argmin(np.linalg.norm(humans - here, axis=1) - base.humans_radius))
        others = [k for k in range(base.num_robots) if k != i]
        gaps = (
            np.linalg.norm(base.bodies[h + np.array(others), :2] - humans[j], axis=1)
            - base.humans_radius[j]
            - base.limits.radius
        )
        return {"cause": cause, "near_neighbour": bool(gaps.min() < 1.0)}


def causes(args: argparse.Namespace, command: str) -> None:
    """Replay the first ``--cause-episodes`` episodes of the run order under each condition of
    ``--conditions``, checking each replay reproduces its record, and tabulate `Causes`."""
    import torch

    from evoplan_gym.eval.multi import MultiPolicy, run_multi_episode

    torch.set_num_threads(1)
    conds = conditions(args.num_robots, args.policy, args.conditions)
    first = next(iter(conds.values()))
    ids = run_order(first, args.episodes)[: args.cause_episodes]
    out: dict[str, Any] = {"command": command, "episodes": len(ids), "conditions": {}}
    for label, condition in conds.items():
        env = condition.make_env()
        refs = {ref.episode_id: ref for ref in catalogue(env).episodes}
        recorded = {
            r["episode_id"]: r
            for r in read_records(Path(args.runs) / f"multi_crowdnav_ppo_{label}.jsonl")
        }
        policy = MultiPolicy(condition.policy, env)
        probe = Causes()
        reproduced = 0
        for episode_id in ids:
            ref = refs[episode_id]
            result = run_multi_episode(env, policy, ref, condition.seed + ref.index, probe)
            if episode_id in recorded:
                if result["metrics"] != recorded[episode_id]["metrics"]:
                    raise RuntimeError(f"{label} {episode_id}: the replay differs from its record")
                reproduced += 1
        tally = Counter(end["cause"] for end in probe.ends)
        near = Counter(end["cause"] for end in probe.ends if end["near_neighbour"])
        out["conditions"][label] = {
            "robots": len(ids) * args.num_robots,
            "reproduced_records": reproduced,
            "causes": {cause: tally[cause] for cause in CAUSES},
            "near_neighbour": {cause: near[cause] for cause in CAUSES[:3]},
        }
        print(label, out["conditions"][label], flush=True)
    lines = [
        f"Made by `{command}` ({len(ids)} episodes, the first of the run order, so spread over "
        f"the layouts; {args.num_robots} robots x {args.policy}, 20 humans; every replay "
        "reproduced its record where one exists). Why robots did not reach their goal "
        "(`benchmarks/multi_crowdnav.py::Causes`); in brackets, the human collisions where that "
        "person was within 1 m of another robot.",
        "",
        "| run | " + " | ".join(CAUSES) + " |",
        "|---|" + "---|" * len(CAUSES),
    ]
    for label, entry in out["conditions"].items():
        cells = [
            f"{entry['causes'][c]}" + (f" ({entry['near_neighbour'][c]})" if k < 3 else "")
            for k, c in enumerate(CAUSES)
        ]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    atomic_write(Path(args.out) / "multi_crowdnav_causes.json", json.dumps(out, indent=2) + "\n")
    atomic_write(Path(args.out) / "multi_crowdnav_causes.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=200, help="paired episodes (default 200)")
    parser.add_argument("--chunk", type=int, default=10, help="episodes per condition in turn")
    parser.add_argument("--num-robots", type=int, default=4)
    parser.add_argument("--policy", default="crowdnav-ppo")
    parser.add_argument("--runs", default="results/multi_crowdnav_runs", help="run files folder")
    parser.add_argument("--out", default="results", help="folder of the tables")
    parser.add_argument(
        "--conditions",
        nargs="+",
        default=list(LABELS[:3]),
        choices=LABELS,
        help="conditions to run (default: off independent priority); the table holds every "
        "run file present",
    )
    parser.add_argument("--step-cost", action="store_true", help="measure the step cost only")
    parser.add_argument(
        "--causes",
        action="store_true",
        help="replay the first --cause-episodes of the run order under --conditions and say "
        "why robots did not reach their goals",
    )
    parser.add_argument("--cause-episodes", type=int, default=60)
    parser.add_argument(
        "--table-only", action="store_true", help="rewrite the tables from the run files; run none"
    )
    parser.add_argument("--cost-episodes", type=int, default=20)
    parser.add_argument("--cost-steps", type=int, default=100)
    parser.add_argument("--cost-rounds", type=int, default=3, help="interleaved rounds")
    args = parser.parse_args()
    import sys

    command = " ".join(["python benchmarks/multi_crowdnav.py", *sys.argv[1:]])
    if args.step_cost:
        step_cost(args, command)
    elif args.causes:
        causes(args, command)
    elif args.table_only:
        result = table(Path(args.runs), command)
        atomic_write(Path(args.out) / "multi_crowdnav.json", json.dumps(result, indent=2) + "\n")
        atomic_write(Path(args.out) / "multi_crowdnav.md", markdown(result))
        print(markdown(result))
    else:
        evaluate(args, command)


if __name__ == "__main__":
    main()
