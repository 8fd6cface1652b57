"""``evoplan mine --config FILE``: a mining run from a YAML config to a shipped ``.stl`` file.

The config (read strictly by :func:`evoplan_gym.config.load_config`)::

    name: crowdnav_mined
    corpus: results/mining_demos/crowdnav_train.npz   # D+ (evoplan collect)
    validation: results/mining_demos/crowdnav_val_unseen.npz   # optional fit-for-use set
    out: configs/formulas/crowdnav_mined.stl
    report: results/mining_crowdnav.json   # also .md and .png beside it
    miner: {seed: 0, delta: 0.01, roles: {speed: speed}, ...}   # MinerConfig

The ``.stl`` file carries the sample period, units, ``scales`` (each signal's D+ spread: the
shield divides atoms by them for scaled robustness), the corpus content hash, delta, the
conformal margin and its calibration size.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.config import load_config
from evoplan_gym.formula_file import save_formula
from evoplan_gym.mining.demonstrations import Demonstrations
from evoplan_gym.mining.miner import MinerConfig, MiningResult, mine, scaled, to_scaled
from evoplan_gym.mining.negatives import VIOLATION_MODES
from evoplan_gym.stl import Formula

__all__ = ["MiningRunConfig", "held_out_robustness", "run_mining", "validation_rates"]


@dataclass(frozen=True)
class MiningRunConfig:
    """A ``configs/mine/*.yaml`` file: what to mine from, where to write, the miner."""

    name: str
    corpus: Path
    out: Path
    report: Path
    validation: Path | None = None
    source: str = ""
    miner: MinerConfig = field(default_factory=MinerConfig)


def validation_rates(formula: Any, demos: Demonstrations) -> dict[str, Any]:
    """Share of a validation corpus's no-contact episodes that satisfy the formula, overall
    and per group (the id's first ``-`` field: a Driving layout, a CrowdNav split)."""
    outcomes = dict(json.loads(demos.metadata.get("outcomes", "[]")))
    keep = [i for i, eid in enumerate(demos.episode_ids) if outcomes.get(eid, "kept") == "kept"]
    subset = demos.subset(keep)
    satisfied = subset.robustness(formula) >= 0
    groups: dict[str, list[bool]] = {}
    for eid, ok in zip(subset.episode_ids, satisfied, strict=True):
        groups.setdefault(eid.split("-")[0], []).append(bool(ok))
    return {
        "episodes_run": int(demos.metadata.get("episodes_run", len(demos))),
        "episodes_no_contact": len(subset),
        "satisfied": float(np.mean(satisfied)),
        "by_group": {
            k: {"episodes": len(v), "satisfied": float(np.mean(v))} for k, v in groups.items()
        },
        "violators": [eid for eid, ok in zip(subset.episode_ids, satisfied, strict=True) if not ok],
    }


def _markdown(run: MiningRunConfig, result: MiningResult, report: dict[str, Any]) -> str:
    corpus = report["corpus"]
    counts = ", ".join(f"{k[9:]} {v}" for k, v in corpus.items() if k.startswith("episodes_"))
    lines = [
        f"# Mining report: {run.name}",
        "",
        f"Corpus `{run.corpus}`: {corpus['episodes']} episodes, {corpus['samples']} samples "
        f"({counts}); sha256 `{corpus['content_hash'][:16]}…`. Command: `{report['command']}`.",
    ]
    lines += ["", "```", str(result.formula), "```", ""]
    conformal = report["conformal"]
    if conformal.get("per_clause"):
        lines.append(
            f"Conformal: n = {conformal['n']}, δ = {conformal['delta']}, normalised margin m = "
            f"{conformal['margin']:.4g}; each clause loosened by m·w_i scaled units (its margin "
            "in the clause table, w_i from the search positives' lower tail)."
        )
    else:
        lines.append(
            f"Conformal: n = {conformal['n']}, δ = {conformal['delta']}, margin m = "
            f"{conformal['margin']:.4g} (scaled units), one for every atom."
        )
    if "test" in report:
        t, b = report["test"], report["baseline"]["test"]
        lines += [
            "",
            "| held-out set | mined | envelope baseline |",
            "|---|---|---|",
            f"| positives satisfied ({t['positives']}) | {t['positives_satisfied']:.1%} | "
            f"{b['positives_satisfied']:.1%} |",
            f"| **violations** satisfied ({t['violations']}) | {t['violations_satisfied']:.1%} | "
            f"{b['violations_satisfied']:.1%} |",
            f"| all negatives satisfied, probes included ({t['negatives']}) | "
            f"{t['negatives_satisfied']:.1%} | {b['negatives_satisfied']:.1%} |",
        ]
        for mode, rate in t["negatives_satisfied_by_mode"].items():
            base = b["negatives_satisfied_by_mode"][mode]
            kind = "" if mode in VIOLATION_MODES else " (probe)"
            lines.append(f"| — {mode}{kind} | {rate:.1%} | {base:.1%} |")
    if "llm_negatives" in report:
        llm = report["llm_negatives"]
        lines += [
            "",
            (
                f"LLM negatives: {llm['requested']} requested, skipped ({llm['skipped']})"
                if "skipped" in llm
                else f"LLM negatives (search set only): {llm['kept']} of {llm['requested']} kept; "
                f"dropped {llm['dropped'] or 'none'}; {llm['tokens']} tokens"
            ),
        ]
    if "llm_mutations" in report:
        llm = report["llm_mutations"]
        lines += [
            "",
            (
                f"LLM clauses: {llm['per_generation']} a generation, skipped ({llm['skipped']})"
                if "skipped" in llm
                else f"LLM clauses: {llm['proposed']} of {llm['requested']} requested were "
                f"usable, {llm['admitted']} admitted by the search, {llm['improved']} improved "
                f"on the best, {llm['in_formula']} of the formula's clauses have their shape; "
                f"dropped {llm['dropped'] or 'none'}; {llm['tokens']} tokens"
            ),
        ]
    if "validation" in report:
        v = report["validation"]
        lines += [
            "",
            f"Validation ({run.validation}): {v['satisfied']:.1%} of "
            f"{v['episodes_no_contact']} no-contact episodes satisfy it.",
        ]
        for group, g in v["by_group"].items():
            lines.append(f"- {group}: {g['satisfied']:.1%} of {g['episodes']}")
    lines += [
        "",
        "| clause | margin (scaled) | tightest demonstrator value | catches (share of negatives) |",
        "|---|---|---|---|",
    ]
    for clause in report["clause_report"]:
        tight = ", ".join(f"{k} {v:.4g}" for k, v in clause["tightest_demonstrator_value"].items())
        catches = ", ".join(f"{m} {r:.0%}" for m, r in clause["catches_by_mode"].items() if r > 0)
        margin = f"{clause['conformal_margin']:.3g}"
        lines.append(f"| `{clause['clause']}` | {margin} | {tight} | {catches or '—'} |")
    return "\n".join(lines) + "\n"


#: Scaled robustness within which the report plot's axis is linear (a hundredth of a spread).
_LINEAR_WITHIN = 0.01


def held_out_robustness(result: MiningResult, formula: Formula) -> tuple[np.ndarray, np.ndarray]:
    """Scaled robustness of ``formula`` (raw units) on the held-out positives and negatives
    (calibration and search ones without a test split): what the report's plot shows. The
    scaled formula is evaluated on the scaled signals, the units the search worked in."""
    test = result.splits.get("test", result.splits["calibration"])
    negatives = result.negatives.get("test", result.negatives["search"]).demonstrations
    inner = to_scaled(formula, result.scales)
    pos = test.with_signals(scaled(test, result.scales)).robustness(inner)
    neg = negatives.with_signals(scaled(negatives, result.scales)).robustness(inner)
    return pos, neg


def _symlog_edges(low: float, high: float, count: int) -> np.ndarray:
    """``count`` bin edges from ``low`` to ``high``, even on a symmetric-log axis: positives
    sit within a few hundredths above 0 while violations reach -10 and below, so linear bins
    put every positive in one bar."""

    def squash(x: float) -> float:
        return math.copysign(math.log1p(abs(x) / _LINEAR_WITHIN), x)

    squashed = np.linspace(squash(low), squash(high), count)
    return np.sign(squashed) * np.expm1(np.abs(squashed)) * _LINEAR_WITHIN


def _plot(result: MiningResult, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for ax, (title, formula) in zip(
        axes, (("mined Φ_mob", result.formula), ("envelope baseline", result.baseline)), strict=True
    ):
        scaled_pos, scaled_neg = held_out_robustness(result, formula)
        low, high = np.percentile(np.concatenate([scaled_pos, scaled_neg]), [1, 99]).tolist()
        low, high = min(low, -0.05), max(high, 0.05)  # both sides of 0, never an empty range
        bins = _symlog_edges(low, high, 60)
        for values, label in ((scaled_pos, "D+ (held out)"), (scaled_neg, "D− (held out)")):
            share = np.full(len(values), 1.0 / max(len(values), 1))
            ax.hist(np.clip(values, low, high), bins, weights=share, alpha=0.6, label=label)
        ax.set_xscale("symlog", linthresh=_LINEAR_WITHIN)
        ax.axvline(0.0, color="k", lw=1)
        ax.set_title(title)
        ax.set_xlabel("scaled robustness ρ̃ (symmetric log)")
    axes[0].set_ylabel("share of traces")
    axes[0].legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def run_mining(
    config_path: str | os.PathLike[str],
    *,
    seed: int | None = None,
    delta: float | None = None,
    llm_negatives: int | None = None,
    llm_mutations: int | None = None,
    progress: bool = True,
) -> MiningResult:
    """Mine per the config file and write the ``.stl`` file, the JSON/Markdown report, a plot.

    :param llm_negatives: override ``miner.llm_negatives``; asking for them here without an LLM
        server configured (``OPENAI_BASE_URL``) is an error, while a config asking for them
        mines with the procedural negatives alone and says so (the offline default).
    :param llm_mutations: override ``miner.llm_mutations`` (proposed clauses a generation), the
        same way.
    """
    run = load_config(config_path, MiningRunConfig)
    miner = run.miner
    if seed is not None:
        miner = replace(miner, seed=seed)
    if delta is not None:
        miner = replace(miner, delta=delta)
    if llm_negatives is not None:
        miner = replace(miner, llm_negatives=llm_negatives)
    if llm_mutations is not None:
        miner = replace(miner, llm_mutations=llm_mutations)
    asked = {"llm_negatives": llm_negatives, "llm_mutations": llm_mutations}
    llm = None
    wanted = [name for name in asked if getattr(miner, name)]
    if wanted:
        from evoplan_gym.llm import ENV_BASE_URL, LLMClient, LLMConfig

        if LLMConfig().is_configured:
            llm = LLMClient(LLMConfig())
        elif flags := [name for name in wanted if asked[name] is not None]:
            raise ValueError(
                f"--{flags[0].replace('_', '-')} needs an LLM server: set {ENV_BASE_URL} (e.g. "
                "http://localhost:8000/v1) and EVOPLAN_LLM_MODEL, or drop the flag"
            )
        else:
            settings = ", ".join(f"miner.{name} = {getattr(miner, name)}" for name in wanted)
            print(
                f"note: {settings} but no LLM server is configured ({ENV_BASE_URL}): mining "
                "without the LLM (procedural negatives, the search's own mutations)"
            )
    corpus = Demonstrations.load(run.corpus)
    if run.validation is not None and not Path(run.validation).exists():
        raise FileNotFoundError(
            f"validation corpus {str(run.validation)!r} does not exist: collect it first "
            "(see the config's comments) or drop 'validation'"
        )
    try:
        result = mine(corpus, config=miner, llm=llm, progress=progress)
    finally:
        if llm is not None:
            llm.close()
    report = dict(result.report)
    report["corpus"] = {
        "path": str(run.corpus),
        "content_hash": corpus.content_hash,
        "episodes": len(corpus),
        "samples": int(corpus.lengths.sum()),
        **{k: v for k, v in corpus.metadata.items() if k.startswith("episodes_")},
    }
    if run.validation is not None:
        report["validation"] = validation_rates(result.formula, Demonstrations.load(run.validation))
        report["validation"]["baseline_satisfied"] = validation_rates(
            result.baseline, Demonstrations.load(run.validation)
        )["satisfied"]
    report["miner"] = asdict(miner)
    report["command"] = f"python -m evoplan_gym.cli mine --config {config_path}"
    used = sorted(result.formula.signals)
    scales = ", ".join(f"{k}={result.scales[k]!r}" for k in used)
    save_formula(
        run.out,
        result.formula,
        name=run.name,
        source=run.source or f"mined from {run.corpus} by evoplan mine",
        sample_period_s=corpus.sample_period_s,
        units={k: v for k, v in corpus.units.items() if k in result.formula.signals},
        extra={
            "scales": scales,
            "corpus_sha256": corpus.content_hash,
            "delta": repr(miner.delta),
            "conformal_margin": f"{result.margin:.6g}",
            "calibration_n": str(report["conformal"]["n"]),
        },
    )
    report_path = Path(run.report)
    atomic_write(report_path, json.dumps(report, indent=2, default=str) + "\n")
    atomic_write(report_path.with_suffix(".md"), _markdown(run, result, report))
    _plot(result, report_path.with_suffix(".png"))
    print(f"wrote {run.out}: {result.formula}")
    print(f"report: {report_path} (.md, .png)")
    return result
