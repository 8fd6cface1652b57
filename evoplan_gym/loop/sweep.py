"""Missions over seeds and crowd sizes: the records, the mission table and the density figure.

:func:`run_sweep` runs the execution loop on every (mission, seed) at each pedestrian setting and
appends one JSON record per run to a JSON-lines file, rewritten atomically after each run, so an
interrupted sweep resumes where it stopped (runs already in the file are skipped). A setting is
a count (``20``) or a range (``9-15``: each seed draws its count from the range, so a table
"at 9-15 pedestrians" covers the whole range). Every mission is also run once without
pedestrians: its time is the reference of the "time ≤ 1.5 × pedestrian-free" bar.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.envs.factory.env import FactoryEnv
from evoplan_gym.envs.factory.warehouse import floor_area
from evoplan_gym.loop.execution import ExecutionLoop, LoopConfig

__all__ = [
    "density_figure",
    "density_table",
    "mission_table",
    "parse_settings",
    "read_records",
    "run_sweep",
]


#: The issue's per-run bars: personal-zone share of ticks, and time over the pedestrian-free run.
PERSONAL_BAR, TIME_BAR = 0.13, 1.5


def parse_settings(text: str) -> list[tuple[int, int]]:
    """``"0,10,9-15"`` -> ``[(0, 0), (10, 10), (9, 15)]``, each within 0-50.

    :raises ValueError: naming the bad item and the expected form.
    """
    settings = []
    for item in text.split(","):
        item = item.strip()
        lo, _, hi = item.partition("-")
        try:
            pair = (int(lo), int(hi or lo))
        except ValueError:
            raise ValueError(
                f"--pedestrians: {item!r} is not a count or a range; write e.g. 0,10,20 or 9-15"
            ) from None
        if not 0 <= pair[0] <= pair[1] <= 50:
            raise ValueError(f"--pedestrians: {item!r} must lie within 0-50, low before high")
        settings.append(pair)
    return settings


def _count(setting: tuple[int, int], mission_index: int, seed: int) -> int:
    lo, hi = setting
    return lo + (3 * seed + mission_index) % (hi - lo + 1)


def read_records(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The records of a sweep file (empty when it does not exist yet)."""
    path = Path(path)
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _key(record: dict[str, Any]) -> tuple[str, str, int]:
    return (record["mission"], record["setting"], record["seed"])


def run_sweep(
    missions: Sequence[str],
    settings: Sequence[tuple[int, int]],
    seeds: Sequence[int],
    out: str | os.PathLike[str],
    *,
    config: LoopConfig | None = None,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run every mission x setting x seed (plus each mission pedestrian-free) into ``out``."""
    from tqdm import tqdm

    records = read_records(out)
    done = {_key(r) for r in records}
    jobs = [(m, "free", (0, 0), 0) for m in missions]
    jobs += [
        (m, f"{lo}-{hi}" if lo != hi else str(lo), (lo, hi), s)
        for lo, hi in settings
        for m in missions
        for s in seeds
    ]
    todo = [job for job in jobs if (job[0], job[1], job[3]) not in done]
    env = FactoryEnv()
    loop = ExecutionLoop(env, config)
    bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), disable=not progress, unit="run")
    for mission, label, setting, seed in todo:
        index = sorted(missions).index(mission)
        count = _count(setting, index, seed)
        report = loop.run(seed, options={"mission": mission, "pedestrians": count})
        record = {"setting": label, **report.as_json()}
        record.pop("executed")
        records.append(record)
        atomic_write(out, "".join(json.dumps(r) + "\n" for r in records))
        bar.set_postfix_str(f"{mission} {count} ped seed {seed}: {report.reason}")
        bar.update()
    bar.close()
    return records


def _mean(values: Sequence[float]) -> float:
    return float(np.mean(values)) if len(values) else math.nan


def mission_table(records: Sequence[dict[str, Any]], setting: str) -> str:
    """The paper's per-mission table (Markdown) for the runs at ``setting`` (e.g. ``"9-15"``):
    success, route %, collisions (all / agent-initiated), path, time and its ratio to the
    pedestrian-free run, Hall zone percentages, P_int, minimum clearance, real-time factor, and
    how many runs miss the issue's per-run bars (personal zone ≥ 13% of ticks, time > 1.5x the
    pedestrian-free run)."""
    free = {r["mission"]: r["metrics"]["time"] for r in records if r["setting"] == "free"}
    lines = [
        "| Mission | Peds | Succ. | Route % | Coll. | Agent coll. | Path [m] | Time [s] | "
        "Time / free | Intim % | Pers % | Social % | P_int | Min clr [m] | Replans | RTF "
        "| Runs pers ≥ 13% | Runs time > 1.5x |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for mission in sorted({r["mission"] for r in records}):
        runs = [r for r in records if r["mission"] == mission and r["setting"] == setting]
        if not runs:
            continue
        m = [r["metrics"] for r in runs]
        peds = sorted({r["pedestrians"] for r in runs})
        ratio = [x["time"] / free[mission] for x in m] if mission in free else []
        lines.append(
            f"| {mission} | {peds[0]}-{peds[-1]} | {sum(r['success'] for r in runs)}/{len(runs)} "
            f"| {_mean([r['route_pct'] for r in runs]):.0f} "
            f"| {_mean([r['collisions'] for r in runs]):.2f} "
            f"| {_mean([r['agent_collisions'] for r in runs]):.2f} "
            f"| {_mean([x['path_length'] for x in m]):.1f} | {_mean([x['time'] for x in m]):.0f} "
            f"| {_mean(ratio):.2f} (max {max(ratio, default=math.nan):.2f}) "
            f"| {100 * _mean([x['intimate_frac'] for x in m]):.1f} "
            f"| {100 * _mean([x['personal_frac'] for x in m]):.1f} "
            f"(max {100 * max(x['personal_frac'] for x in m):.1f}) "
            f"| {100 * _mean([x['social_frac'] for x in m]):.1f} "
            f"| {_mean([x['p_int'] for x in m]):.1f} "
            f"| {_mean([x['min_clearance'] for x in m]):.2f} "
            f"(min {min(x['min_clearance'] for x in m):.2f}) "
            f"| {_mean([r['replans'] for r in runs]):.1f} "
            f"| {_mean([r['real_time_factor'] for r in runs]):.0f} "
            f"| {sum(x['personal_frac'] >= PERSONAL_BAR for x in m)} "
            f"| {sum(q > TIME_BAR for q in ratio)} |"
        )
    return "\n".join(lines) + "\n"


def _by_count(records: Sequence[dict[str, Any]]) -> dict[int, list[dict[str, Any]]]:
    groups: dict[int, list[dict[str, Any]]] = {}
    for r in records:
        if r["setting"] != "free" and "-" not in r["setting"]:
            groups.setdefault(int(r["setting"]), []).append(r)
    return dict(sorted(groups.items()))


def density_table(records: Sequence[dict[str, Any]]) -> str:
    """Per pedestrian count (fixed-count settings): density, zone %, clearance, P_int,
    collisions per run, success and the real-time factor (Markdown)."""
    lines = [
        "| Peds | Density [1/m²] | Runs | Succ. % | Intim % | Pers % | Social % | Min clr [m] "
        "| P_int | Coll./run | Agent coll./run | RTF |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for count, runs in _by_count(records).items():
        m = [r["metrics"] for r in runs]
        lines.append(
            f"| {count} | {count / floor_area():.3f} | {len(runs)} "
            f"| {100 * _mean([r['success'] for r in runs]):.0f} "
            f"| {100 * _mean([x['intimate_frac'] for x in m]):.1f} "
            f"| {100 * _mean([x['personal_frac'] for x in m]):.1f} "
            f"| {100 * _mean([x['social_frac'] for x in m]):.1f} "
            f"| {_mean([min(x['min_clearance'], 5.0) for x in m]):.2f} "
            f"| {_mean([x['p_int'] for x in m]):.1f} "
            f"| {_mean([r['collisions'] for r in runs]):.2f} "
            f"| {_mean([r['agent_collisions'] for r in runs]):.2f} "
            f"| {_mean([r['real_time_factor'] for r in runs]):.0f} |"
        )
    return "\n".join(lines) + "\n"


def density_figure(records: Sequence[dict[str, Any]], path: str | os.PathLike[str]) -> Path:
    """The four-panel crowd-density figure: zone occupancy, minimum clearance (Hall's zones
    shaded), P_int and collisions per run against pedestrian count (density on a top axis)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = _by_count(records)
    counts = np.array(list(groups))

    def series(get: Any) -> tuple[np.ndarray, np.ndarray]:
        values = [[get(r) for r in runs] for runs in groups.values()]
        means = np.array([np.mean(v) for v in values])
        sems = np.array([np.std(v) / math.sqrt(len(v)) for v in values])
        return means, sems

    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8), constrained_layout=True)
    ax = axes[0]
    for key, label in (
        ("social_frac", "social <3.6 m"),
        ("personal_frac", "personal <1.2 m"),
        ("intimate_frac", "intimate <0.45 m"),
    ):
        mean, sem = series(lambda r, k=key: 100 * r["metrics"][k])
        ax.errorbar(counts, mean, sem, marker="o", capsize=3, label=label)
    ax.set(title="(a) zone occupancy", ylabel="% of ticks")
    ax.legend(fontsize=8)
    ax = axes[1]
    for lo, hi, colour in ((0, 0.45, "#f4cccc"), (0.45, 1.2, "#fce5cd"), (1.2, 3.6, "#fff2cc")):
        ax.axhspan(lo, hi, color=colour, zorder=0)
    mean, sem = series(lambda r: min(r["metrics"]["min_clearance"], 5.0))
    ax.errorbar(counts, mean, sem, marker="o", capsize=3, color="k")
    ax.set(title="(b) minimum clearance", ylabel="m")
    ax = axes[2]
    mean, sem = series(lambda r: r["metrics"]["p_int"])
    ax.errorbar(counts, mean, sem, marker="o", capsize=3)
    ax.set(title=r"(c) $P_{int}=\sum\max(0, 1.2-clr)$", ylabel="m·ticks")
    ax = axes[3]
    for key, label in (("collisions", "all contacts"), ("agent_collisions", "agent-initiated")):
        mean, sem = series(lambda r, k=key: r[k])
        ax.errorbar(counts, mean, sem, marker="o", capsize=3, label=label)
    ax.set(title="(d) collisions per run", ylabel="count")
    ax.legend(fontsize=8)
    area = floor_area()
    for ax in axes:
        ax.set_xlabel("pedestrians")
        top = ax.secondary_xaxis("top", functions=(lambda n: n / area, lambda d: d * area))
        top.set_xlabel("density [people/m²]", fontsize=8)
    runs = sum(len(v) for v in groups.values())
    fig.suptitle(f"Factory-v0 constrained execution loop: crowd-density sweep ({runs} runs)")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp" + path.suffix)
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)
    return path
