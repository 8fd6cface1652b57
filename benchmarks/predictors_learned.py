"""LearnedPredictor on CrowdNav-v0: its error, its conformal margin and the CT it saves (issue 14).

1. **fit**: ``evoplan fit-predictor --config configs/predictors/crowdnav.yaml`` (train-split
   rollouts spread over its layouts; the model goes to ``results/predictors_learned_crowdnav.pt``,
   kept if it exists);
2. **error**: ``measure_prediction_error`` of the learned and the analytic predictor on the same
   60 val_unseen episodes (``val_unseen_60``: one per layout, random plans, K = 5);
3. **calibrate**: ``calibrate_shield`` of the learned predictor under the forward-greedy policy,
   the formula and settings of ``configs/shield/crowdnav.yaml``, on train episodes the fit did not
   use (delta 0.1), into ``results/predictors_learned_calibration.json``;
4. **bounds**: per-signal conformal bounds (``calibrate_bounds``, delta 0.1, 8 bands of
   predicted value per step) on the three distances the formula floors and the gate reads
   (``ped_clearance``, ``front_ped_clearance``, ``min_clearance``; safe sides from the formula
   and the gate), calibrated on rollouts of the forward-greedy policy *under the learned
   shield* (no margin) on 200 other unfitted train episodes (cached in ``results/raw/``), into
   ``results/predictors_learned_bounds.json``: the margin applied to the signals themselves,
   so the imminence gate and the robustness read the same cautious prediction;
5. **eval**: ``run_eval`` of crowdnav-greedy on ``val_unseen_300`` (5 episodes of each of the 60
   layouts): unshielded, shielded by the learned predictor with the margin, without it, with the
   signal bounds, and by the analytic predictor; then the learned shield with the margin but no
   imminence gate (the shield file's ``strict`` profile) and with STOP substituted
   (``--shield-baseline stop``), into ``results/runs/predictors_learned_*.jsonl`` (resumable),
   and the paired table (``evoplan compare``'s) into ``results/predictors_learned_ct.{md,json}``.

The formula is pinned to ``configs/formulas/paper_scand.stl`` (the settings are those of
``configs/shield/crowdnav.yaml``), so the figures do not move when that file's default does.

    nice -n 10 python benchmarks/predictors_learned.py

Writes the summary ``results/predictors_learned.json``. The learned conditions' shield files
(``results/predictors_learned_shield*.yaml``) are the crowdnav shield's settings plus a comment
naming the model's hash, so their records cannot be mistaken for the analytic shield's.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

import evoplan_gym  # noqa: F401 (registers the envs)
from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.config import load_config
from evoplan_gym.eval.episodes import catalogue, stratified
from evoplan_gym.eval.report import compare_runs, format_markdown, load_runs, write_json
from evoplan_gym.eval.runner import Condition, run_eval
from evoplan_gym.eval.shield import shield_spec, wrap_shield
from evoplan_gym.formula_file import as_formula
from evoplan_gym.policies import load_policy
from evoplan_gym.predictors import (
    LearnedPredictor,
    Rollout,
    SignalModel,
    calibrate_bounds,
    collect_rollouts,
    load_rollouts,
    measure_prediction_error,
    safe_directions,
    save_rollouts,
)
from evoplan_gym.predictors.cli import FitPredictorConfig, fit_from_config
from evoplan_gym.wrappers import ShieldConfig
from evoplan_gym.wrappers.calibration import calibrate_shield

FIT_CONFIG = Path("configs/predictors/crowdnav.yaml")
SHIELD = Path("configs/shield/crowdnav.yaml")
FORMULA = Path("configs/formulas/paper_scand.stl")  # pinned: not whatever SHIELD names today
RESULTS = Path("results")
CALIBRATION = RESULTS / "predictors_learned_calibration.json"
BOUNDS = RESULTS / "predictors_learned_bounds.json"
#: the distances the formula floors and the gate reads (ttc-like signals, capped at 10 s, have
#: errors of seconds far from people, which bounded would veto every motion)
BOUND_SIGNALS = ("ped_clearance", "front_ped_clearance", "min_clearance")
HORIZON = 5
SIGNALS = ("ped_clearance", "front_ped_clearance", "min_clearance", "speed")
POLICY = "crowdnav-greedy"


@dataclasses.dataclass(frozen=True)
class LearnedCondition(Condition):
    """A condition whose env answers ``predict_signals`` with a learned model."""

    model: str = ""
    bounds: str | None = None  # a SignalBounds file

    def make_env(self) -> gym.Env[Any, Any]:
        env = LearnedPredictor(
            gym.make(self.env_id, config=dict(self.env_config)),
            SignalModel.load(self.model),
            self.bounds,
        )
        return env if self.shield is None else wrap_shield(env, self.shield)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def fit() -> tuple[SignalModel, dict[str, Any], list[str]]:
    """Fit the model the config describes (or reuse the saved one, if its config matches)."""
    config = load_config(FIT_CONFIG, FitPredictorConfig)
    record = RESULTS / "predictors_learned_fit.json"
    if config.out.exists() and record.exists():
        saved = json.loads(record.read_text())
        if saved["config_sha256"] == _sha(FIT_CONFIG) and saved["model_sha256"] == _sha(config.out):
            return SignalModel.load(config.out), saved, saved["fitted_episodes"]
    start = time.perf_counter()
    model, report, fitted = fit_from_config(config)
    summary = {
        "command": f"evoplan fit-predictor --config {FIT_CONFIG}",
        "config_sha256": _sha(FIT_CONFIG),
        "model_sha256": _sha(config.out),
        "fit_seconds": time.perf_counter() - start,
        "report": dataclasses.asdict(report),
        "fitted_episodes": fitted,
    }
    atomic_write(record, json.dumps(summary, indent=2) + "\n")
    return model, summary, fitted


def errors(model: SignalModel, episodes: int) -> dict[str, Any]:
    """Learned against analytic prediction error on the same val_unseen episodes."""

    def val() -> gym.Env[Any, Any]:
        return gym.make("evoplan/CrowdNav-v0", config={"split": "val_unseen"})

    split = catalogue(val())
    assert split is not None
    refs = stratified(split.episodes, episodes, seed=0)
    runs = [{"seed": ref.index, "options": ref.options} for ref in refs]
    learned = measure_prediction_error(LearnedPredictor(val(), model), episodes=runs)
    analytic = measure_prediction_error(val(), episodes=runs)
    return {
        "episodes": f"{episodes} val_unseen episodes stratified over the layouts (seed 0)",
        "samples_per_step": learned.samples,
        "median": {
            n: {"learned": learned.quantiles[n][0], "analytic": analytic.quantiles[n][0]}
            for n in SIGNALS
        },
        "p90": {
            n: {"learned": learned.quantiles[n][1], "analytic": analytic.quantiles[n][1]}
            for n in SIGNALS
        },
    }


def _shield_settings() -> dict[str, Any]:
    settings = load_config(SHIELD, ShieldConfig)
    return {
        "horizon": settings.horizon,
        "alpha": settings.alpha,
        "epsilon": settings.epsilon,
        "beam_width": settings.beam_width,
        "decision": settings.decision,
        "scales": settings.scales,
        "on_fault": settings.on_fault,
        "imminence": settings.gate("default"),
    }


def calibrate(model_path: Path, fitted: list[str], episodes: int, delta: float) -> dict[str, Any]:
    """The conformal margin of the learned shield on train episodes the fit did not see."""
    env = LearnedPredictor(
        gym.make("evoplan/CrowdNav-v0", config={"split": "train"}), SignalModel.load(model_path)
    )
    greedy = load_policy(POLICY, env)

    def policy(obs: Any, info: dict[str, Any]) -> int:
        return int(np.asarray(greedy.predict(obs, deterministic=True)[0]).reshape(()))

    start = time.perf_counter()
    calibration = calibrate_shield(
        env,
        policy,
        FORMULA,
        episodes=_unfitted(fitted, episodes, seed=1),
        delta=delta,
        out=CALIBRATION,
        **_shield_settings(),
    )
    return {
        **dataclasses.asdict(calibration),
        "episodes": f"{episodes} train episodes not fitted on, stratified over the layouts",
        "seconds": time.perf_counter() - start,
    }


def _unfitted(fitted: list[str], episodes: int, seed: int, skip: int = 0) -> list[dict[str, Any]]:
    """``reset`` arguments of train episodes the fit did not use, stratified over the layouts;
    ``skip``: first leave out the draw of that many with seed 1 (the margin's episodes)."""
    split = catalogue(gym.make("evoplan/CrowdNav-v0", config={"split": "train"}))
    assert split is not None
    seen = set(fitted)
    pool = [ref for ref in split.episodes if ref.episode_id not in seen]
    if skip:
        used = {ref.episode_id for ref in stratified(pool, skip, seed=1)}
        pool = [ref for ref in pool if ref.episode_id not in used]
    return [{"seed": ref.index, "options": ref.options} for ref in stratified(pool, episodes, seed)]


def _shielded_rollouts(
    model_path: Path, fitted: list[str], episodes: int, skip: int
) -> list[Rollout]:
    """crowdnav-greedy under the learned shield (no margin) on unfitted train episodes, cached
    in ``results/raw/`` by model hash (a rerun reuses them)."""
    model = SignalModel.load(model_path)
    cache = RESULTS / "raw" / f"predictors_learned_bounds_{_sha(model_path)[:12]}_{episodes}.npz"
    if cache.exists():
        return load_rollouts(cache, model.names)
    env = gym.make("evoplan/CrowdNav-v0", config={"split": "train"})
    shielded = wrap_shield(
        LearnedPredictor(env, model), shield_spec(_learned_shield_file("none", _sha(model_path)))
    )
    runs = _unfitted(fitted, episodes, seed=2, skip=skip)
    rollouts = collect_rollouts(
        shielded, model.names, runs, policy=load_policy(POLICY, env), explore=0.0
    )
    cache.parent.mkdir(parents=True, exist_ok=True)
    save_rollouts(cache, rollouts, model.names)
    return rollouts


def bounds(
    model_path: Path,
    fitted: list[str],
    episodes: int,
    skip: int,
    delta: float,
    bands: int,
    signals: list[str],
) -> dict[str, Any]:
    """Per-signal bounds of the learned model on ``signals`` (their safe sides from the formula
    and the gate), calibrated under its own shield (no margin)."""
    model = SignalModel.load(model_path)
    start = time.perf_counter()
    rollouts = _shielded_rollouts(model_path, fitted, episodes, skip)
    gate = load_config(SHIELD, ShieldConfig).gate("default") or {}
    sides = safe_directions(as_formula(FORMULA), gate=tuple(gate))
    missing = sorted(set(signals) - set(sides))
    if missing:
        raise SystemExit(f"--bound-signals {missing}: no safe side in {FORMULA} or the gate")
    direction = {name: sides[name] for name in signals}
    calibrated = calibrate_bounds(model, rollouts, direction, delta=delta, bands=bands)
    calibrated.save(BOUNDS)
    k = model.horizon - 1
    return {
        "episodes": f"{episodes} unfitted train episodes (not the margin's), stratified over the "
        "layouts, crowdnav-greedy under the learned shield without margin",
        "signals": signals,
        "samples": calibrated.samples,
        "delta": delta,
        "bands": bands,
        f"ped_clearance_k{k + 1}": {
            "edges": calibrated.edges["ped_clearance"][k],
            "quantiles": calibrated.quantiles["ped_clearance"][k],
        }
        if "ped_clearance" in direction
        else None,
        "seconds": time.perf_counter() - start,
        "model": _sha(model_path),
        "sha256": _sha(BOUNDS),
    }


def _learned_shield_file(kind: str, model_sha: str) -> Path:
    """The crowdnav shield's settings, formula pinned, for the learned predictor: ``kind`` is
    ``none`` (raw predictions), ``margin`` (the robustness margin) or ``bounds`` (the signal
    bounds, which the condition passes to LearnedPredictor)."""
    suffix = {"none": "", "margin": "_margin", "bounds": "_bounds"}[kind]
    path = RESULTS / f"predictors_learned_shield{suffix}.yaml"
    text = re.sub(
        r"^formula: .*$",
        f"formula: ../{FORMULA}   # relative to this file",
        SHIELD.read_text(),
        count=1,
        flags=re.MULTILINE,
    )
    if kind == "bounds":
        how = f", its predictions bounded by {BOUNDS.name} (sha256 {_sha(BOUNDS)})"
    else:
        how = (
            f", with the conformal margin of {CALIBRATION.name}"
            if kind == "margin"
            else ", no margin"
        )
    header = (
        f"# The shield of {SHIELD} for LearnedPredictor(CrowdNav-v0, SignalModel.load("
        f"'results/predictors_learned_crowdnav.pt')), model sha256 {model_sha}{how}"
        ". Written by benchmarks/predictors_learned.py.\n"
    )
    body = text + (f"margin: {CALIBRATION.name}\n" if kind == "margin" else "")
    atomic_write(path, header + body)
    return path


def evaluate(model_path: Path, conditions: list[str]) -> dict[str, Any]:
    """crowdnav-greedy on val_unseen_300 under each condition; the paired table."""
    model_sha = _sha(model_path)
    base: dict[str, Any] = {"env_id": "evoplan/CrowdNav-v0", "env_config": {"split": "val_unseen"}}
    kinds = ["none", "margin"] + (["bounds"] if any("bounds" in c for c in conditions) else [])
    files = {kind: _learned_shield_file(kind, model_sha) for kind in kinds}

    def learned(variant: str, **spec: Any) -> LearnedCondition:
        shield = shield_spec(files[variant], **spec)
        bounded = str(BOUNDS) if variant == "bounds" else None
        return LearnedCondition(
            **base, policy=POLICY, shield=shield, model=str(model_path), bounds=bounded
        )

    analytic = shield_spec(SHIELD)
    if Path(analytic.formula_source).resolve() != FORMULA.resolve():  # SHIELD's default moved
        analytic = shield_spec(SHIELD, formula=str(FORMULA))
    made: dict[str, Callable[[], Condition]] = {
        "off": lambda: Condition(**base, policy=POLICY),
        "analytic": lambda: Condition(**base, policy=POLICY, shield=analytic),
        "learned": lambda: learned("none"),
        "learned_margin": lambda: learned("margin"),
        "learned_bounds": lambda: learned("bounds"),
        # the same veto without the imminence gate (the shield file's "strict" profile)
        "learned_margin_strict": lambda: learned("margin", profile="strict"),
        # the same veto, STOP substituted (the shield file with --shield-baseline stop)
        "learned_margin_stop": lambda: learned("margin", kind="stop"),
    }
    paths = []
    for label in conditions:
        path = RESULTS / "runs" / f"predictors_learned_{label}.jsonl"
        start = time.perf_counter()
        result = run_eval(made[label](), path, subset="val_unseen_300")
        print(f"{label}: {len(result.records)} episodes ({time.perf_counter() - start:.0f} s)")
        if result.interrupted:
            raise SystemExit("interrupted; rerun to resume")
        paths.append(path)
    runs = load_runs(paths, conditions)
    table = compare_runs(runs)
    listed = " ".join(str(p) for p in paths)
    table["command"] = f"evoplan compare {listed} --labels {' '.join(conditions)}"
    atomic_write(RESULTS / "predictors_learned_ct.md", format_markdown(table))
    write_json(table, RESULTS / "predictors_learned_ct.json")
    return {row["label"]: row for row in table["runs"]}


def main() -> None:
    """Run the stages; each one's output is reused by a rerun where it can be."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--error-episodes", type=int, default=60)
    parser.add_argument("--calibration-episodes", type=int, default=100)
    parser.add_argument("--delta", type=float, default=0.1)
    parser.add_argument("--bounds-episodes", type=int, default=200)
    parser.add_argument("--bands", type=int, default=8)
    parser.add_argument(
        "--bound-signals",
        nargs="+",
        default=list(BOUND_SIGNALS),
        help="signals the bounds move to their unsafe side (the others stay raw)",
    )
    parser.add_argument(
        "--conditions",
        nargs="+",
        default=[
            "off",
            "learned_margin",
            "learned",
            "learned_bounds",
            "analytic",
            "learned_margin_strict",
            "learned_margin_stop",
        ],
        help="eval conditions, in order (off first: it is the control)",
    )
    parser.add_argument("--skip-error", action="store_true", help="reuse the summary's errors")
    args = parser.parse_args()
    torch.set_num_threads(1)  # tiny batches: threads cost more than they give on a shared box
    out = RESULTS / "predictors_learned.json"
    summary: dict[str, Any] = json.loads(out.read_text()) if out.exists() else {}
    model, fit_summary, fitted = fit()
    model_path = load_config(FIT_CONFIG, FitPredictorConfig).out
    summary["fit"] = {k: v for k, v in fit_summary.items() if k != "fitted_episodes"}
    if not args.skip_error or "error" not in summary:
        summary["error"] = errors(model, args.error_episodes)
        atomic_write(out, json.dumps(summary, indent=2) + "\n")
    stale = summary.get("calibration", {}).get("model") != _sha(model_path)
    margins = any(c.startswith("learned_margin") for c in args.conditions)
    if margins and (stale or not CALIBRATION.exists()):
        summary["calibration"] = {
            **calibrate(model_path, fitted, args.calibration_episodes, args.delta),
            "model": _sha(model_path),
        }
        atomic_write(out, json.dumps(summary, indent=2) + "\n")
    wanted = any("bounds" in c for c in args.conditions)
    made = summary.get("bounds", {})
    settings = {"signals": args.bound_signals, "bands": args.bands, "delta": args.delta}
    stale = made.get("model") != _sha(model_path) or any(
        made.get(k) != v for k, v in settings.items()
    )
    if wanted and (stale or not BOUNDS.exists()):
        summary["bounds"] = bounds(
            model_path, fitted, args.bounds_episodes, args.calibration_episodes, args.delta,
            args.bands, args.bound_signals,
        )  # fmt: skip
        atomic_write(out, json.dumps(summary, indent=2) + "\n")
    summary["ct"] = evaluate(model_path, args.conditions)
    summary["command"] = "nice -n 10 python benchmarks/predictors_learned.py"
    atomic_write(out, json.dumps(summary, indent=2) + "\n")
    shown = ("error", "calibration", "bounds")
    print(json.dumps({k: summary[k] for k in shown if k in summary}, indent=1))


if __name__ == "__main__":
    main()
