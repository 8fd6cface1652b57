"""Paired tables of run files: what ``evoplan compare`` prints and writes.

Each run is compared with its **control**: the unshielded run of the same env, env config and
policy among the runs given (the paper's "shield off" row), or, if there is none, the first run.
CrowdNav tables have SR, CT (recorded and agent-initiated), veto rate, ΔSR / ΔCT / ΔCT-agent with
McNemar 95% CIs and the relative cuts, plus a per-cause table; Driving tables have Bench2Drive's
columns and ΔDS with its paired bootstrap CI.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.envs.crowdnav.env import COLLISION_CAUSES, PREDICTION_KEYS
from evoplan_gym.eval.records import plain, read_records
from evoplan_gym.eval.stats import (
    crowdnav_deltas,
    crowdnav_summary,
    driving_deltas,
    driving_summary,
)

__all__ = [
    "Run",
    "common_episodes",
    "compare_runs",
    "format_ci",
    "format_markdown",
    "format_text",
    "load_runs",
    "write_json",
]

_CROWDNAV, _DRIVING = "evoplan/CrowdNav-v0", "evoplan/Driving-v0"


@dataclass
class Run:
    """One run file's records, under a label."""

    label: str
    path: str
    records: list[dict[str, Any]]

    @property
    def condition(self) -> Mapping[str, Any]:
        return self.records[0]["condition"]


def load_runs(paths: Sequence[str | Path], labels: Sequence[str] | None = None) -> list[Run]:
    """Read run files (label: the file name without ``.jsonl`` unless given).

    :raises ValueError: an empty file, labels that do not match, runs of different envs.
    """
    if labels is not None and len(labels) != len(paths):
        raise ValueError(f"--labels: got {len(labels)} labels for {len(paths)} run files")
    runs = []
    for i, path in enumerate(paths):
        records = read_records(path)
        if not records:
            raise ValueError(f"{path}: no complete record yet; run `evoplan eval` into it first")
        label = labels[i] if labels is not None else Path(path).name.removesuffix(".jsonl")
        runs.append(Run(label, str(path), records))
    envs = {run.condition["env_id"] for run in runs}
    if len(envs) > 1:
        raise ValueError(f"runs of different envs cannot be paired: {', '.join(sorted(envs))}")
    return runs


def common_episodes(runs: Sequence[Run]) -> tuple[list[Run], dict[str, int]]:
    """The runs restricted to the episodes all of them hold (every row then has the same n),
    and how many episodes each run lost to that.

    :raises ValueError: the runs share no episode.
    """
    shared = set.intersection(*({r["episode_id"] for r in run.records} for run in runs))
    if not shared:
        raise ValueError("the runs share no episode ID: they cannot be paired")
    kept = [
        Run(run.label, run.path, [r for r in run.records if r["episode_id"] in shared])
        for run in runs
    ]
    dropped = {run.label: len(run.records) - len(shared) for run in runs}
    return kept, dropped


def _same_world(run: Run, other: Run) -> bool:
    """Whether the two runs' envs simulate the same world: the same resolved config, or the same
    overrides but for keys that change only what a shield reads (``human_prediction``), under
    the same package version (so the same defaults)."""
    a, b = run.condition, other.condition
    if a["env_config_sha256"] == b["env_config_sha256"]:
        return True
    world = [{k: v for k, v in c["env_config"].items() if k not in PREDICTION_KEYS} for c in (a, b)]
    versions = {r.records[0]["provenance"]["package_version"] for r in (run, other)}
    return a["env_id"] == b["env_id"] and world[0] == world[1] and len(versions) == 1


def _matching_control(run: Run, runs: Sequence[Run]) -> Run | None:
    """The unshielded run of the same world (env config), policy and seed as ``run``, if any."""
    same = ("policy", "policy_sha256", "seed")
    for other in runs:
        unshielded = other is not run and other.condition["shield"] is None
        if (
            unshielded
            and all(other.condition[key] == run.condition[key] for key in same)
            and _same_world(run, other)
        ):
            return other
    return None


def _control(run: Run, runs: Sequence[Run]) -> Run | None:
    """What ``run`` is paired against: a shielded run, its own unshielded run (else the first
    run); an unshielded run that is some shielded run's control is a baseline row (none), any
    other against the first run (two policies' off runs compare the policies)."""
    if run.condition["shield"] is not None:
        control = _matching_control(run, runs)
        return control if control is not None or run is runs[0] else runs[0]
    if run is runs[0] or any(
        other.condition["shield"] is not None and _matching_control(other, runs) is run
        for other in runs
    ):
        return None
    return runs[0]


def compare_runs(runs: Sequence[Run]) -> dict[str, Any]:
    """Summary and paired deltas of every run against its control, as plain data."""
    env_id = runs[0].condition["env_id"]
    if env_id not in (_CROWDNAV, _DRIVING):
        raise ValueError(f"compare knows CrowdNav-v0 and Driving-v0 metrics, not {env_id}'s")
    summary, deltas = (
        (crowdnav_summary, crowdnav_deltas)
        if env_id == _CROWDNAV
        else (driving_summary, driving_deltas)
    )
    rows = []
    for run in runs:
        control = _control(run, runs)
        shield = run.condition["shield"]
        row: dict[str, Any] = {
            "label": run.label,
            "path": run.path,
            "policy": run.condition["policy"],
            "shield": None if shield is None else shield["kind"],
            "alpha": None if shield is None else shield["alpha"],
            "formula_sha256": None if shield is None else shield["formula_sha256"],
            "summary": summary(run.records),
            "control": None if control is None else control.label,
            "deltas": None if control is None else deltas(run.records, control.records),
        }
        rows.append(row)
    return {"env_id": env_id, "runs": plain(rows)}


def format_ci(delta: Mapping[str, Any] | None) -> str:
    """A paired difference (a ``deltas`` entry of :func:`compare_runs`) as the tables print it,
    ``+16.5 [+14.1, +18.8]``, with `` ns`` when its 95% CI contains 0; ``-`` for none."""
    if delta is None:
        return "-"
    mark = "" if delta["significant"] else " ns"
    return f"{delta['delta_pp']:+.1f} [{delta['ci_low_pp']:+.1f}, {delta['ci_high_pp']:+.1f}]{mark}"


def _cut(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:+.0f}%"


def _crowdnav_rows(table: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    head = ["run", "n", "SR%", "CT%", "CT-agent%", "veto%", "ΔSR pp [95% CI]"]
    head += ["ΔCT pp [95% CI]", "ΔCT-agent pp [95% CI]", "CT cut", "CT-agent cut", "vs"]
    rows = []
    for run in table["runs"]:
        s, d = run["summary"], run["deltas"]
        rows.append(
            [
                run["label"],
                str(s["episodes"]),
                f"{s['SR_pct']:.1f}",
                f"{s['CT_pct']:.1f}",
                f"{s['CT_agent_pct']:.1f}",
                f"{s['veto_rate_pct']:.1f}",
                format_ci(d and d["dSR"]),
                format_ci(d and d["dCT"]),
                format_ci(d and d["dCT_agent"]),
                "-" if d is None else _cut(d["CT_cut"]),
                "-" if d is None else _cut(d["CT_agent_cut"]),
                run["control"] or "-",
            ]
        )
    return head, rows


def _cause_rows(table: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    head = ["run", "cause", "control", "run's", "Δ", "cut"]
    rows = []
    for run in table["runs"]:
        d = run["deltas"]
        if d is None:
            continue
        n = d["episodes"]
        totals = [0, 0]
        for cause in COLLISION_CAUSES:
            c = d["causes"][cause]
            totals[0] += c["control"]
            totals[1] += c["treated"]
            rows.append(
                [
                    run["label"],
                    cause,
                    f"{c['control']} ({100 * c['control'] / n:.1f}%)",
                    f"{c['treated']} ({100 * c['treated'] / n:.1f}%)",
                    f"{c['delta']:+d}",
                    _cut(c["cut"]),
                ]
            )
        cut = None if totals[0] == 0 else (totals[1] - totals[0]) / totals[0]
        rows.append(
            [
                run["label"],
                "total CT",
                f"{totals[0]} ({100 * totals[0] / n:.1f}%)",
                f"{totals[1]} ({100 * totals[1] / n:.1f}%)",
                f"{totals[1] - totals[0]:+d}",
                _cut(cut),
            ]
        )
    return head, rows


def _driving_rows(table: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    head = ["run", "n", "DS", "RC", "Coll", "RL", "Infr", "Vetoes", "Succ"]
    head += ["ΔDS [95% CI]", "Coll cut", "RL cut", "vs"]
    rows = []
    for run in table["runs"]:
        s, d = run["summary"], run["deltas"]
        ds = "-"
        if d is not None:
            b = d["dDS"]
            mark = "" if b["significant"] else " ns"
            ds = f"{b['delta']:+.2f} [{b['ci_low']:+.2f}, {b['ci_high']:+.2f}]{mark}"
        rows.append(
            [
                run["label"],
                str(s["episodes"]),
                f"{s['DS']:.2f}",
                f"{s['RC']:.1f}",
                *(str(s[key]) for key in ("Coll", "RL", "Infr", "Vetoes", "Succ")),
                ds,
                "-" if d is None else _cut(d["Coll_cut"]),
                "-" if d is None else _cut(d["RL_cut"]),
                run["control"] or "-",
            ]
        )
    return head, rows


def _tables(table: Mapping[str, Any]) -> list[tuple[str, list[str], list[list[str]]]]:
    if table["env_id"] == _CROWDNAV:
        return [("paired", *_crowdnav_rows(table)), ("per cause", *_cause_rows(table))]
    return [("paired", *_driving_rows(table))]


def format_text(table: Mapping[str, Any]) -> str:
    """Aligned plain-text tables for a terminal."""
    parts = []
    for title, head, rows in _tables(table):
        if not rows:
            continue
        widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
        lines = [
            "  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)).rstrip()
            for r in [head, *rows]
        ]
        parts.append(f"{title}:\n" + "\n".join(lines))
    notes = "ns: the 95% CI contains 0. CT-agent: without human_into_static contacts."
    return "\n\n".join(parts) + ("\n" + notes if table["env_id"] == _CROWDNAV else "")


def format_markdown(table: Mapping[str, Any]) -> str:
    """GitHub Markdown tables, for a README or results/*.md."""
    parts = []
    for title, head, rows in _tables(table):
        if not rows:
            continue
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        parts.append(f"**{title}**\n\n" + "\n".join(lines))
    made = f"Made by `{table['command']}`.\n\n" if "command" in table else ""
    notes = "\n\nns: the 95% CI contains 0. CT-agent: without human_into_static contacts."
    return made + "\n\n".join(parts) + (notes if table["env_id"] == _CROWDNAV else "") + "\n"


def write_json(table: Mapping[str, Any], path: str | Path) -> Path:
    """The comparison as JSON, atomically."""
    return atomic_write(path, json.dumps(table, indent=1, allow_nan=False) + "\n")
