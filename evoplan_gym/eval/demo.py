"""``evoplan demo``: the shield's effect on CrowdNav in one command, from any working directory.

A paired run of a shipped policy with the shield off and on (a shipped shield config and
formula, package data) on a stratified draw of val_unseen episodes (every layout), then the
paired table (ΔSR, ΔCT with McNemar 95% CIs, per cause), the per-episode safety violins and a
GIF of one near miss: an episode the unshielded policy ends in a collision and the shielded one
passes after vetoes, both replayed side by side with a text overlay. Everything goes under one
folder (``./evoplan-demo/``); the run files resume like ``evoplan eval``'s, so an interrupted demo
picks up where it stopped.

The default formula is ``crowdnav_mined_delta05``, mined from the expert's demonstrations at
δ = 0.05 (``crowdnav_mined``, at δ = 0.01, is too loose to veto anything); ``formula=`` picks
another one, e.g. the hand-written ``crowdnav_pedestrian``.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from evoplan_gym.atomic_io import atomic_open, atomic_write
from evoplan_gym.eval.demo_defaults import DEFAULTS
from evoplan_gym.eval.episodes import catalogue
from evoplan_gym.eval.policy import resolve_policy
from evoplan_gym.eval.report import Run, common_episodes, compare_runs, format_markdown, write_json
from evoplan_gym.eval.runner import Condition, _run_episode, run_eval
from evoplan_gym.eval.shield import shield_spec, wrap_shield

__all__ = [
    "DemoResult",
    "pick_near_miss",
    "replay_frames",
    "run_demo",
    "write_gif",
]

FRAME_SIZE = (360, 270)  # pixels of each half of the GIF
GIF_STEPS = 80  # the GIF shows at most this many steps, ending just after the unshielded collision
_AFTER = 8  # steps shown after the unshielded episode ends
_ENV_ID = "evoplan/CrowdNav-v0"
_ENV_CONFIG: Mapping[str, Any] = {"split": "val_unseen"}


@dataclass
class DemoResult:
    """What :func:`run_demo` did.

    :param table: :func:`~evoplan_gym.eval.report.compare_runs`'s table (off, on).
    :param files: what was written, by role (``off``, ``on``, ``table_md``, ``table_json``,
        ``violins``, ``comparison``, ``gif``).
    :param near_miss: the episode the GIF shows, or None (no episode qualified).
    :param interrupted: stopped by Ctrl-C during a run; run the demo again to resume.
    """

    out: Path
    table: dict[str, Any] = field(default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)
    near_miss: str | None = None
    interrupted: bool = False
    wall_s: dict[str, float] = field(default_factory=dict)


def _slug(name: str) -> str:
    """A file-name part for a policy or formula name (or the stem of a path)."""
    stem = Path(name).stem if Path(name).suffix else name
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", stem).strip("-") or "custom"


def pick_near_miss(off: Sequence[Mapping[str, Any]], on: Sequence[Mapping[str, Any]]) -> str | None:
    """The episode that best shows a vetoed near miss: the shielded run vetoed and did not
    collide; preferring episodes the unshielded run collided in, then shielded successes, then
    the closest pass (smallest min clearance). None when no shielded episode qualifies.
    """
    unshielded = {r["episode_id"]: r for r in off}
    best: tuple[tuple[bool, bool, float], str] | None = None
    for record in on:
        control = unshielded.get(record["episode_id"])
        shield = record.get("shield")
        metrics = record["metrics"]
        if control is None or not shield or not shield["vetoes"] or metrics["collision"]:
            continue
        clearance = metrics["min_clearance"]
        rank = (
            not control["metrics"]["collision"],
            not metrics["success"],
            math.inf if clearance is None else float(clearance),
        )
        if best is None or rank < best[0]:
            best = (rank, record["episode_id"])
    return None if best is None else best[1]


def replay_frames(
    condition: Condition,
    episode_id: str,
    seed: int,
    label: str,
    frame_size: tuple[int, int] = FRAME_SIZE,
) -> tuple[list[npt.NDArray[np.uint8]], dict[str, Any]]:
    """Replay one recorded episode of ``condition`` with rendering: one annotated frame per step
    (step, time, action, speed, the shield's veto) and the episode's result (as the runner
    records it, so the caller can check the replay is the recorded episode)."""
    from evoplan_gym.envs.crowdnav.overlay import annotate
    from evoplan_gym.envs.crowdnav.render import LEGEND
    from evoplan_gym.envs.crowdnav.robot import Action

    kwargs: dict[str, Any] = {"config": dict(condition.env_config)}
    env: gym.Env[Any, Any] = gym.make(
        condition.env_id, render_mode="rgb_array", frame_size=frame_size, **kwargs
    )
    if condition.shield is not None:
        env = wrap_shield(env, condition.shield)
    policy, _ = resolve_policy(condition.policy, env)
    found = catalogue(env)
    if found is None:
        raise ValueError(f"{condition.env_id} has no episode list to replay {episode_id!r} from")
    ref = found[episode_id]
    base: Any = env.unwrapped
    frames: list[npt.NDArray[np.uint8]] = []

    def draw(action: Any, info: Mapping[str, Any]) -> None:
        shield = info.get("shield")
        vetoed = bool(shield and shield["vetoed"])
        lines = [label, *base.overlay_lines()]
        if shield is not None and vetoed:
            proposed, executed = Action(shield["proposed"]).name, Action(shield["executed"]).name
            lines.append(f"VETO {proposed} -> {executed}")
        elif shield is not None:
            lines.append("no veto")
        ended = info.get("episode_metrics")
        if ended is not None and ended.get("collision"):
            cause = str(ended.get("collision_cause") or "contact").replace("_", " ")
            lines.append(f"COLLISION ({cause})")
        elif ended is not None and ended.get("success"):
            lines.append("goal reached")
        frame: Any = env.render()
        assert isinstance(frame, np.ndarray)  # render_mode="rgb_array"
        frames.append(annotate(frame, lines, legend=LEGEND, highlight=vetoed))

    prior = condition.shield is not None and bool(condition.shield.alpha)
    try:
        result = _run_episode(env, policy, ref, seed, prior, on_step=draw)
    finally:
        env.close()
    return frames, result


def write_gif(
    path: str | Path, columns: Sequence[Sequence[npt.NDArray[np.uint8]]], fps: float = 4.0
) -> Path:
    """Side-by-side episodes (one frame list per column, each ending on its last frame until the
    longest ends) as a looping GIF, written atomically (Pillow)."""
    from PIL import Image

    if not columns or not all(columns):
        raise ValueError("write_gif needs at least one non-empty frame list")
    length = max(len(frames) for frames in columns)
    gap = np.full((columns[0][0].shape[0], 4, 3), 255, dtype=np.uint8)
    images = []
    for i in range(length):
        parts: list[npt.NDArray[np.uint8]] = []
        for frames in columns:
            parts += [frames[min(i, len(frames) - 1)], gap]
        images.append(Image.fromarray(np.hstack(parts[:-1])))
    with atomic_open(path, "wb") as handle:
        images[0].save(
            handle,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=round(1000 / fps),
            loop=0,
        )
    return Path(path)


def run_demo(
    out: str | Path = "evoplan-demo",
    *,
    policy: str = DEFAULTS["policy"],
    formula: str = DEFAULTS["formula"],
    episodes: int = DEFAULTS["episodes"],
    workers: int = 2,
    gif: bool = True,
    progress: bool = True,
    human_prediction: str = DEFAULTS["human_prediction"],
) -> DemoResult:
    """Run the demo into the folder ``out`` (created): see the module docstring.

    :param policy: a registered CrowdNav policy or a checkpoint path.
    :param formula: a shipped formula's name (``evoplan_gym.data``), an .stl path or formula text.
    :param episodes: a stratified draw over the val_unseen layouts.
    :param human_prediction: how the shield's predictions move people (CrowdNav-v0's
        ``human_prediction``: ``constant_velocity``, ``turn_back`` or ``social_force``).
    """
    out = Path(out)
    result = DemoResult(out)
    start = time.perf_counter()
    other = human_prediction != DEFAULTS["human_prediction"]
    shielded = {**_ENV_CONFIG, "human_prediction": human_prediction} if other else _ENV_CONFIG
    off = Condition(_ENV_ID, _ENV_CONFIG, policy)
    on = Condition(_ENV_ID, shielded, policy, shield_spec("crowdnav", formula=formula))
    name, formula_name = _slug(policy), _slug(formula)
    predicted = f"_{human_prediction}" if other else ""
    paths = {
        "off": out / f"{name}_off.jsonl",
        "on": out / f"{name}_{formula_name}{predicted}_mpc.jsonl",
    }
    runs = []
    for role, condition, label in (
        ("off", off, "shield off"),
        ("on", on, "shield on"),
    ):
        began = time.perf_counter()
        done = run_eval(
            condition, paths[role], episodes=episodes, workers=workers, progress=progress
        )
        result.wall_s[role] = round(time.perf_counter() - began, 2)
        result.files[role] = paths[role]
        if done.interrupted:
            result.interrupted = True
            return result
        runs.append(Run(label, str(paths[role]), done.records))
    runs, _ = common_episodes(runs)
    table = compare_runs(runs)
    table["command"] = (
        f"evoplan demo --policy {policy} --formula {formula} --episodes {episodes} --out {out}"
        + (f" --human-prediction {human_prediction}" if other else "")
    )
    result.table = table
    result.files["table_md"] = atomic_write(out / "table.md", format_markdown(table))
    result.files["table_json"] = write_json(table, out / "table.json")
    from evoplan_gym.eval.figures import comparison_figure, safety_violins

    result.files["violins"] = safety_violins(
        runs,
        out / "violins.png",
        title=f"{policy}, {len(runs[0].records)} paired val_unseen episodes, formula {formula}",
    )
    result.files["comparison"] = comparison_figure(runs, table, out / "comparison.png")
    if gif:
        began = time.perf_counter()
        episode = pick_near_miss(runs[0].records, runs[1].records)
        if episode is not None:
            seed = next(r["seed"] for r in runs[1].records if r["episode_id"] == episode)
            columns: list[list[npt.NDArray[np.uint8]]] = []
            for condition, run in ((off, runs[0]), (on, runs[1])):
                frames, replayed = replay_frames(condition, episode, seed, run.label)
                recorded = next(r for r in run.records if r["episode_id"] == episode)
                if replayed["metrics"] != recorded["metrics"]:
                    raise RuntimeError(
                        f"the replay of {episode} ({run.label}) differs from its record: "
                        "rendering changed the episode (a bug: please report it)"
                    )
                columns.append(frames)
            end = len(columns[0]) + _AFTER  # around the moment the unshielded episode ends
            window = slice(max(0, end - GIF_STEPS), end)
            result.files["gif"] = write_gif(
                out / "near_miss.gif", [c[window] or c[-1:] for c in columns]
            )
            result.near_miss = episode
        result.wall_s["gif"] = round(time.perf_counter() - began, 2)
    result.wall_s["total"] = round(time.perf_counter() - start, 2)
    return result
