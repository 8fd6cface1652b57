"""Figures of compared runs (matplotlib, written as PNG without a display).

CrowdNav: SR / CT / agent-initiated CT per run, the per-cause collision counts, and the
per-episode safety distributions the paper shows as violins (min clearance to humans, the share
of time inside the 1.2 m personal zone), so a cut tail shows apart from a shifted mean. Driving:
DS and the infraction counts per run.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from evoplan_gym.atomic_io import atomic_open
from evoplan_gym.envs.crowdnav.env import COLLISION_CAUSES
from evoplan_gym.eval.report import Run

__all__ = ["comparison_figure", "safety_violins"]


def _save(figure: Any, path: str | Path) -> Path:
    with atomic_open(path, "wb") as handle:
        figure.savefig(handle, format="png", dpi=120)
    return Path(path)


def _crowdnav(figure: Any, runs: Sequence[Run], table: Mapping[str, Any]) -> None:
    import numpy as np

    labels = [run.label for run in runs]
    x = np.arange(len(runs))
    axes = figure.subplots(2, 2).ravel()
    summaries = [row["summary"] for row in table["runs"]]
    for offset, key, name in (
        (-0.27, "SR_pct", "SR"),
        (0.0, "CT_pct", "CT"),
        (0.27, "CT_agent_pct", "CT agent"),
    ):
        axes[0].bar(x + offset, [s[key] for s in summaries], 0.27, label=name)
    axes[0].set(ylabel="% of episodes", title="Success and collision-termination", ylim=(0, 115))
    axes[0].legend(fontsize=8)
    bottom = np.zeros(len(runs))
    for cause in COLLISION_CAUSES:
        counts = np.array([s["collisions"][cause] for s in summaries], dtype=float)
        axes[1].bar(x, counts, 0.6, bottom=bottom, label=cause.replace("_", " "))
        bottom += counts
    axes[1].set(
        ylabel="episodes", title="Collisions by cause", ylim=(0, 1.3 * max(bottom.max(), 1))
    )
    axes[1].legend(fontsize=8)
    _violins(axes[2:], runs)
    for ax in axes:
        ax.set_xticks(x, labels, rotation=20, ha="right", fontsize=8)


_SAFETY = (
    ("min_clearance", "Min clearance to humans", "m, surface to surface"),
    ("personal_frac", "Time in the personal zone (< 1.2 m)", "share of ticks"),
)


def _violins(axes: Sequence[Any], runs: Sequence[Run]) -> None:
    """One violin per run of each per-episode safety metric (None values, e.g. an episode with
    no human, left out)."""
    import numpy as np

    x = np.arange(len(runs))
    for ax, (metric, title, unit) in zip(axes, _SAFETY, strict=True):
        data = [
            [r["metrics"][metric] for r in run.records if r["metrics"][metric] is not None]
            for run in runs
        ]
        shown = [i for i, values in enumerate(data) if values]
        if shown:
            ax.violinplot([data[i] for i in shown], positions=x[shown], showmedians=True)
        ax.set(ylabel=unit, title=title)


def safety_violins(runs: Sequence[Run], path: str | Path, title: str | None = None) -> Path:
    """The per-episode safety distributions of CrowdNav ``runs`` (min clearance, time in the
    personal zone), one violin per run, to a PNG: where a shield cuts the tail of close passes."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    figure = Figure(figsize=(4 + 1.2 * len(runs), 4), layout="constrained")
    axes = figure.subplots(1, 2)
    _violins(axes, runs)
    for ax in axes:
        ax.set_xticks(range(len(runs)), [run.label for run in runs], rotation=20, ha="right")
    if title:
        figure.suptitle(title, fontsize=10)
    return _save(figure, path)


def _driving(figure: Any, runs: Sequence[Run], table: Mapping[str, Any]) -> None:
    import numpy as np

    x = np.arange(len(runs))
    left, right = figure.subplots(1, 2)
    summaries = [row["summary"] for row in table["runs"]]
    left.bar(x, [s["DS"] for s in summaries], 0.6)
    left.set(ylabel="mean Driving Score", title="Driving Score")
    for offset, key in ((-0.27, "Coll"), (0.0, "RL"), (0.27, "Infr")):
        right.bar(x + offset, [s[key] for s in summaries], 0.27, label=key)
    right.set(ylabel="count over routes", title="Collisions, red lights, infractions")
    right.legend(fontsize=8)
    for ax in (left, right):
        ax.set_xticks(x, [run.label for run in runs], rotation=20, ha="right", fontsize=8)


def comparison_figure(runs: Sequence[Run], table: Mapping[str, Any], path: str | Path) -> Path:
    """Draw the comparison of ``runs`` (``table`` from :func:`~.report.compare_runs`) to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    crowdnav = table["env_id"] == "evoplan/CrowdNav-v0"
    figure = Figure(figsize=(11, 8) if crowdnav else (11, 4.5), layout="constrained")
    (_crowdnav if crowdnav else _driving)(figure, runs, table)
    return _save(figure, path)
