"""Leaderboards of ``evoplan eval`` run files: Markdown, CSV, JSON and a static HTML page.

A **submission** is a run file as ``evoplan eval`` writes it: JSON Lines, one record of schema
:data:`~evoplan_gym.eval.records.SCHEMA` per episode, with the fields of :data:`FIELDS` (plus the
env's metrics, :data:`METRICS`). :func:`check_submission` validates one, naming the line and the
field of the first problem; ``evoplan leaderboard --check FILE`` runs it.

:func:`build_leaderboard` reads run files (or folders of them), groups them by benchmark (env),
restricts each benchmark to the episodes all its runs hold (as ``evoplan compare`` does, so every
row has the same n), and compares each policy's runs with that policy's unshielded run through
:func:`~evoplan_gym.eval.report.compare_runs`: the numbers are ``evoplan compare``'s, for the same
runs. It writes ``leaderboard.md``, ``leaderboard.json``, one ``<benchmark>.csv`` and
``<benchmark>.png`` each, and ``index.html``: one table per benchmark whose columns sort by
clicking, the figures embedded, and per row its provenance (package version, formula and
checkpoint hashes, the run file's hash). The page needs no server, CDN or network: open it from
``file://``.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.envs.driving.scoring import INFRACTIONS
from evoplan_gym.eval.records import condition_identity, file_sha256, read_records
from evoplan_gym.eval.report import Run, common_episodes, compare_runs, format_ci

__all__ = [
    "FIELDS",
    "METRICS",
    "SubmissionError",
    "build_leaderboard",
    "check_submission",
    "run_files",
]

_CROWDNAV, _DRIVING = "evoplan/CrowdNav-v0", "evoplan/Driving-v0"
#: Benchmark short names (file names of its CSV and figure).
BENCHMARKS = {_CROWDNAV: "crowdnav", _DRIVING: "driving"}

_HEX64 = "sha256"
_HEX_DIGITS = "0123456789abcdef"
#: Every record's fields: dotted path -> accepted type ("sha256": 64 hex digits; "?": or null).
FIELDS: dict[str, str] = {
    "schema": "str",
    "episode_id": "str",
    "seed": "int",
    "condition_sha256": _HEX64,
    "condition": "dict",
    "condition.env_id": "str",
    "condition.env_config": "dict",
    "condition.env_config_sha256": _HEX64,
    "condition.policy": "str",
    "condition.policy_sha256": _HEX64,
    "condition.shield": "dict?",
    "condition.seed": "int",
    "provenance": "dict",
    "provenance.package_version": "str",
    "provenance.gymnasium_version": "str",
    "metrics": "dict",
    "metrics.success": "bool",
    "metrics.steps": "int",
    "shield": "dict?",
}
#: Fields of a shielded condition and its counters.
SHIELD_FIELDS: dict[str, str] = {
    "condition.shield.kind": "str",
    "condition.shield.formula_sha256": _HEX64,
    "condition.shield.alpha": "float?",
    "shield.vetoes": "int",
    "shield.steps": "int",
}
#: The metrics each benchmark's columns are computed from.
METRICS: dict[str, dict[str, str]] = {
    _CROWDNAV: {
        "metrics.collision": "bool",
        "metrics.collision_cause": "str?",
        "metrics.min_clearance": "float?",
        "metrics.personal_frac": "float",
    },
    _DRIVING: {
        "metrics.score_composed": "float",
        "metrics.score_route": "float",
        **{f"metrics.{name}": "int" for name in INFRACTIONS},
    },
}


class SubmissionError(ValueError):
    """A run file that is not a valid submission; the message names the line and the field."""


def _lookup(record: Mapping[str, Any], dotted: str) -> tuple[bool, Any]:
    value: Any = record
    for part in dotted.split("."):
        if not isinstance(value, Mapping) or part not in value:
            return False, None
        value = value[part]
    return True, value


def _type_ok(value: Any, kind: str) -> bool:
    if kind.endswith("?"):
        return value is None or _type_ok(value, kind[:-1])
    if kind == "bool":
        return isinstance(value, bool)
    if kind == "int":
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == "float":
        return isinstance(value, int | float) and not isinstance(value, bool)
    if kind == _HEX64:
        return isinstance(value, str) and len(value) == 64 and set(value) <= set(_HEX_DIGITS)
    return isinstance(value, {"str": str, "dict": dict}[kind])


def _check_fields(record: Mapping[str, Any], fields: Mapping[str, str], where: str) -> None:
    for dotted, kind in fields.items():
        present, value = _lookup(record, dotted)
        if not present:
            raise SubmissionError(f"{where}: field {dotted!r} is missing (expected {kind})")
        if not _type_ok(value, kind):
            shown = json.dumps(value)[:60]
            raise SubmissionError(
                f"{where}: field {dotted!r}: expected {kind}, got {type(value).__name__} {shown}"
            )


def check_submission(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The records of a valid run file; the first problem otherwise.

    :raises SubmissionError: a missing or mistyped field (named), records of several conditions
        in one file, an env the leaderboard has no columns for, an empty file.
    :raises FileNotFoundError: no such file.
    """
    try:
        records = read_records(path)
    except ValueError as error:  # a torn middle line, another schema, a duplicate episode
        raise SubmissionError(str(error)) from None
    if not records:
        raise SubmissionError(f"{path}: no complete record; run `evoplan eval --out {path}` first")
    first = records[0]
    for number, record in enumerate(records, start=1):
        where = f"{path}: record {number} (episode {record.get('episode_id')!r})"
        _check_fields(record, FIELDS, where)
        env_id = record["condition"]["env_id"]
        if env_id not in METRICS:
            raise SubmissionError(
                f"{where}: field 'condition.env_id': the leaderboard has columns for "
                f"{', '.join(METRICS)}, not {env_id!r}"
            )
        _check_fields(record, METRICS[env_id], where)
        if record["condition"]["shield"] is not None:
            if record["shield"] is None:
                raise SubmissionError(f"{where}: field 'shield': a shielded run needs its counters")
            _check_fields(record, SHIELD_FIELDS, where)
        if condition_identity(record["condition"]) != condition_identity(first["condition"]):
            raise SubmissionError(
                f"{where}: field 'condition' differs from record 1's: a submission holds "
                "one condition; split the file by condition"
            )
    return records


def run_files(paths: Sequence[str | os.PathLike[str]]) -> list[Path]:
    """The ``.jsonl`` files among ``paths``, folders expanded (sorted), in the order given.

    :raises FileNotFoundError: a path that does not exist.
    :raises ValueError: no run file at all.
    """
    found: list[Path] = []
    for path in map(Path, paths):
        if path.is_dir():
            found += sorted(path.glob("*.jsonl"))
        elif path.exists():
            found.append(path)
        else:
            raise FileNotFoundError(f"{path}: no such run file or folder")
    if not found:
        raise ValueError(f"no .jsonl run file in {', '.join(map(str, paths))}")
    return found


# ------------------------------------------------------------------ rows


def _family(run: Run) -> tuple[Any, ...]:
    """Runs of one policy on one env config and seed: its unshielded run is their control."""
    c = run.condition
    return (c["env_config_sha256"], c["policy"], c["policy_sha256"], c["seed"])


def _provenance(run: Run, path: Path) -> dict[str, Any]:
    versions = sorted({r["provenance"]["package_version"] for r in run.records})
    shield = run.condition["shield"]
    return {
        "package_version": ", ".join(versions),
        "gymnasium_version": run.records[0]["provenance"]["gymnasium_version"],
        "formula_sha256": None if shield is None else shield["formula_sha256"],
        "checkpoint_sha256": run.condition["policy_sha256"],
        "condition_sha256": run.records[0]["condition_sha256"],
        "run_sha256": file_sha256(path),
        "path": str(path),
    }


def _benchmark_rows(runs: Sequence[Run]) -> list[dict[str, Any]]:
    """compare_runs per policy family (unshielded run first), its rows in the runs' order; the
    deltas kept only where the control is the family's unshielded run."""
    families: dict[tuple[Any, ...], list[Run]] = {}
    for run in runs:
        families.setdefault(_family(run), []).append(run)
    by_label: dict[str, dict[str, Any]] = {}
    for members in families.values():
        ordered = sorted(members, key=lambda run: run.condition["shield"] is not None)
        table = compare_runs(ordered)
        baseline = ordered[0].condition["shield"] is None
        for row in table["runs"]:
            if not baseline:
                row["control"], row["deltas"] = None, None
            by_label[row["label"]] = row
    return [by_label[run.label] for run in runs]


@dataclass(frozen=True)
class Column:
    """A leaderboard column: its header, its value in a row (a number, text or None) and the
    cell's text."""

    header: str
    value: Callable[[Mapping[str, Any]], Any]
    text: Callable[[Mapping[str, Any]], str]
    numeric: bool = True


_Row = Mapping[str, Any]


def _num(get: Callable[[_Row], Any], digits: int) -> Callable[[_Row], str]:
    def text(row: Mapping[str, Any]) -> str:
        value = get(row)
        return "-" if value is None else f"{value:.{digits}f}"

    return text


def _delta(key: str) -> Column:
    def value(row: Mapping[str, Any]) -> Any:
        return None if row["deltas"] is None else row["deltas"][key]["delta_pp"]

    return Column(
        f"Δ{key[1:].replace('_agent', '-agent')} pp [95% CI]",
        value,
        lambda row: format_ci(row["deltas"] and row["deltas"][key]),
    )


def _short(key: str, header: str) -> Column:
    def value(row: Mapping[str, Any]) -> Any:
        return row["provenance"][key]

    return Column(header, value, lambda row: (value(row) or "-")[:12], False)


_HEAD = [
    Column("run", lambda r: r["label"], lambda r: r["label"], False),
    Column("policy", lambda r: r["policy"], lambda r: r["policy"], False),
    Column("shield", lambda r: r["shield"], lambda r: r["shield"] or "off", False),
    Column("α", lambda r: r["alpha"], _num(lambda r: r["alpha"], 2)),
    Column("n", lambda r: r["summary"]["episodes"], lambda r: str(r["summary"]["episodes"])),
]
_TAIL = [
    Column("vs", lambda r: r["control"], lambda r: r["control"] or "-", False),
    Column(
        "package",
        lambda r: r["provenance"]["package_version"],
        lambda r: r["provenance"]["package_version"],
        False,
    ),
    _short("formula_sha256", "formula sha256"),
    _short("checkpoint_sha256", "checkpoint sha256"),
    _short("run_sha256", "run file sha256"),
]


def _summary(key: str, header: str, digits: int) -> Column:
    return Column(header, lambda r: r["summary"][key], _num(lambda r: r["summary"][key], digits))


def _avoidable(row: Mapping[str, Any]) -> float:
    summary = row["summary"]
    return 100 * summary["collisions"]["avoidable"] / summary["episodes"]


COLUMNS: dict[str, list[Column]] = {
    _CROWDNAV: [
        *_HEAD,
        _summary("SR_pct", "SR%", 1),
        _summary("CT_pct", "CT%", 1),
        _summary("CT_agent_pct", "CT-agent%", 1),
        Column("avoidable%", _avoidable, _num(_avoidable, 1)),
        _summary("veto_rate_pct", "veto%", 1),
        _delta("dSR"),
        _delta("dCT"),
        _delta("dCT_agent"),
        *_TAIL,
    ],
    _DRIVING: [
        *_HEAD,
        _summary("DS", "DS", 2),
        _summary("RC", "RC", 1),
        *(_summary(key, key, 0) for key in ("Coll", "RL", "Infr", "Vetoes", "Succ")),
        Column(
            "ΔDS [95% CI]",
            lambda r: None if r["deltas"] is None else r["deltas"]["dDS"]["delta"],
            lambda r: (
                "-"
                if r["deltas"] is None
                else "{delta:+.2f} [{ci_low:+.2f}, {ci_high:+.2f}]{ns}".format(
                    **r["deltas"]["dDS"], ns="" if r["deltas"]["dDS"]["significant"] else " ns"
                )
            ),
        ),
        *_TAIL,
    ],
}


# ------------------------------------------------------------------ outputs


def _markdown(boards: Sequence[Mapping[str, Any]], command: str) -> str:
    parts = [f"# Leaderboard\n\nMade by `{command}`."]
    for board in boards:
        columns = COLUMNS[board["env_id"]]
        lines = [
            "| " + " | ".join(c.header for c in columns) + " |",
            "|" + "---|" * len(columns),
        ]
        lines += ["| " + " | ".join(c.text(r) for c in columns) + " |" for r in board["rows"]]
        parts.append(
            f"## {board['env_id']}\n\n{_note(board)}\n\n"
            + "\n".join(lines)
            + f"\n\n![{board['benchmark']}]({board['figure']})"
        )
    return "\n\n".join(parts) + "\n"


def _note(board: Mapping[str, Any]) -> str:
    cut = ", ".join(f"{label} -{k}" for label, k in board["dropped"].items() if k)
    text = f"{board['episodes']} episodes common to all runs" + (f" ({cut})" if cut else "")
    text += ". Δ: against the same policy's unshielded run (McNemar paired 95% CI"
    text += "; ΔDS: paired bootstrap); ns: the CI contains 0."
    if board["env_id"] == _CROWDNAV:
        text += " CT-agent: without human_into_static contacts; avoidable: the paper's cause."
    return text


def _csv(board: Mapping[str, Any]) -> str:
    """One row per run: every column's value (numbers unrounded, hashes in full), the CI bounds
    and the run file's path."""
    columns = COLUMNS[board["env_id"]]
    deltas = ("dSR", "dCT", "dCT_agent") if board["env_id"] == _CROWDNAV else ("dDS",)
    head = [c.header for c in columns]
    for key in deltas:
        head += [f"{key}_ci_low", f"{key}_ci_high", f"{key}_significant"]
    head.append("path")
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(head)
    for row in board["rows"]:
        cells: list[Any] = [c.value(row) for c in columns]
        for key in deltas:
            d = None if row["deltas"] is None else row["deltas"][key]
            low, high = ("ci_low", "ci_high") if key == "dDS" else ("ci_low_pp", "ci_high_pp")
            cells += [None, None, None] if d is None else [d[low], d[high], d["significant"]]
        cells.append(row["provenance"]["path"])
        writer.writerow(["" if cell is None else cell for cell in cells])
    return buffer.getvalue()


_SCRIPT = """
for (const table of document.querySelectorAll("table.board")) {
  const heads = Array.from(table.tHead.rows[0].cells);
  heads.forEach((th, index) => th.addEventListener("click", () => {
    const ascending = th.getAttribute("aria-sort") !== "ascending";
    heads.forEach((h) => h.removeAttribute("aria-sort"));
    th.setAttribute("aria-sort", ascending ? "ascending" : "descending");
    const numeric = th.dataset.type === "num";
    const body = table.tBodies[0];
    const key = (row) => row.cells[index].dataset.v;
    const rows = Array.from(body.rows).sort((a, b) => {
      const x = key(a), y = key(b);
      if (x === "" || y === "") return (x === "") - (y === "");  // missing values last
      const order = numeric ? Number(x) - Number(y) : x.localeCompare(y);
      return ascending ? order : -order;
    });
    rows.forEach((row) => body.appendChild(row));
  }));
}
"""
_STYLE = """
body { font: 14px/1.4 system-ui, sans-serif; margin: 2em; color: #222; }
table.board { border-collapse: collapse; margin: 1em 0; }
table.board th, table.board td { border: 1px solid #ccc; padding: 3px 7px; white-space: nowrap; }
table.board th { background: #f0f0f0; cursor: pointer; user-select: none; }
table.board th[aria-sort=ascending]::after { content: " ▲"; }
table.board th[aria-sort=descending]::after { content: " ▼"; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
td code { font-size: 12px; }
div.wide { overflow-x: auto; }
img { max-width: 100%; border: 1px solid #ddd; }
"""


def _html(boards: Sequence[Mapping[str, Any]], out: Path, command: str) -> str:
    esc = html.escape
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8"><title>evoplan-gym leaderboard</title>',
        f"<style>{_STYLE}</style></head><body>",
        "<h1>evoplan-gym leaderboard</h1>",
        f"<p>Made by <code>{esc(command)}</code>. Click a column header to sort by it.</p>",
    ]
    for board in boards:
        columns = COLUMNS[board["env_id"]]
        parts.append(f'<h2 id="{board["benchmark"]}">{esc(board["env_id"])}</h2>')
        parts.append(f"<p>{esc(_note(board))}</p>")
        parts.append(f'<div class="wide"><table class="board" id="board-{board["benchmark"]}">')
        parts.append("<thead><tr>")
        for c in columns:
            parts.append(f'<th data-type="{"num" if c.numeric else "text"}">{esc(c.header)}</th>')
        parts.append("</tr></thead><tbody>")
        for row in board["rows"]:
            p = row["provenance"]
            title = "; ".join(f"{k}: {v}" for k, v in p.items() if k != "path")
            link = os.path.relpath(Path(p["path"]).resolve(), out.resolve())
            cells = []
            for c in columns:
                value = c.value(row)
                text = esc(c.text(row))
                if c.header == "run":
                    text = f'<a href="{esc(Path(link).as_posix())}" title="{esc(title)}">{text}</a>'
                kind = "num" if c.numeric else "text"
                shown = "" if value is None else esc(str(value), quote=True)
                cells.append(f'<td class="{kind}" data-v="{shown}">{text}</td>')
            parts.append("<tr>" + "".join(cells) + "</tr>")
        parts.append("</tbody></table></div>")
        png = (out / board["figure"]).read_bytes()
        data = base64.b64encode(png).decode("ascii")
        parts.append(
            f'<figure><img alt="{esc(board["env_id"])} comparison" '
            f'src="data:image/png;base64,{data}"><figcaption>{esc(board["figure"])} '
            "(also beside this page), drawn by <code>evoplan compare --figure</code>'s code"
            "</figcaption></figure>"
        )
    parts.append(f"<script>{_SCRIPT}</script></body></html>")
    return "\n".join(parts) + "\n"


def build_leaderboard(
    paths: Sequence[str | os.PathLike[str]], out: str | os.PathLike[str], *, command: str = ""
) -> dict[str, Any]:
    """Write the leaderboard of the run files under ``paths`` into folder ``out``; return its
    JSON (also written to ``out/leaderboard.json``).

    :raises SubmissionError: an invalid run file (the field named), two runs with one label.
    """
    from evoplan_gym.eval.figures import comparison_figure

    target = Path(out)
    target.mkdir(parents=True, exist_ok=True)
    grouped: dict[str, list[Run]] = {}
    files: dict[str, Path] = {}
    for path in run_files(paths):
        records = check_submission(path)
        label = path.name.removesuffix(".jsonl")
        if label in files:
            raise SubmissionError(f"{path}: a run named {label!r} is already in {files[label]}")
        files[label] = path
        run = Run(label, str(path), records)
        grouped.setdefault(run.condition["env_id"], []).append(run)
    boards = []
    for env_id, env_runs in grouped.items():
        runs, dropped = common_episodes(env_runs)
        rows = _benchmark_rows(runs)
        for run, row in zip(runs, rows, strict=True):
            row["provenance"] = _provenance(run, files[run.label])
        benchmark = BENCHMARKS[env_id]
        figure = f"{benchmark}.png"
        comparison_figure(runs, {"env_id": env_id, "runs": rows}, target / figure)
        board = {
            "env_id": env_id,
            "benchmark": benchmark,
            "episodes": len(runs[0].records),
            "dropped": dropped,
            "figure": figure,
            "rows": rows,
        }
        atomic_write(target / f"{benchmark}.csv", _csv(board))
        boards.append(board)
    result = {"command": command, "boards": boards}
    atomic_write(target / "leaderboard.json", json.dumps(result, indent=1, allow_nan=False) + "\n")
    atomic_write(target / "leaderboard.md", _markdown(boards, command))
    atomic_write(target / "index.html", _html(boards, target, command))
    return result
