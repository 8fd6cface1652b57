"""α sweeps and paired shield tables over ``evoplan eval`` run files, one command per table.

Each condition is one ``evoplan eval`` run (:func:`~evoplan_gym.eval.runner.run_eval`, so an
interrupted sweep resumes and finished conditions are skipped): the policy unshielded, then the
MPC shield at every α (the policy-prior weight), optionally STOP-on-veto. Driving runs every
layout and pools their routes into one row per condition (episode IDs carry the layout, so the
pairing holds). The paired table (``evoplan compare``'s numbers: McNemar CIs for CrowdNav,
Bench2Drive columns and a paired bootstrap on ΔDS for Driving) goes to ``--name``.md/.json/.png
under results/, with per-episode safety violins for CrowdNav.

The shield file and formula are given as repository paths (run from the repository root), as
the committed run files under results/runs/ name them, so their conditions match and resume:

    python benchmarks/eval_sweep.py --env crowdnav --policy crowdnav-ppo \
        --formula configs/formulas/crowdnav_pedestrian.stl --subset val_unseen_120 \
        --alphas 0 0.05 0.1 0.2 0.3 0.5 --name alpha_sweep_crowdnav_ppo
    python benchmarks/eval_sweep.py --env driving --policy driving-lapse --stop \
        --alphas 0 0.05 0.1 0.2 0.3 0.5 --name alpha_sweep_driving_lapse
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.eval.report import (
    Run,
    common_episodes,
    compare_runs,
    format_markdown,
    format_text,
    write_json,
)
from evoplan_gym.eval.runner import Condition, run_eval
from evoplan_gym.eval.shield import shield_spec
from evoplan_gym.eval.stats import crowdnav_deltas, driving_deltas

ENVS: dict[str, tuple[str, str, str, tuple[str | None, ...]]] = {
    # short name: env ID, split, shield file, layouts (None: the env has one)
    "crowdnav": ("evoplan/CrowdNav-v0", "val_unseen", "configs/shield/crowdnav.yaml", (None,)),
    "driving": ("evoplan/Driving-v0", "eval", "configs/shield/driving.yaml", ("grid", "single")),
}


def _shield_tag(path: str | None, env: str) -> str:
    """configs/shield/driving_nearest.yaml -> "nearest"; none (the env's own file) -> ""."""
    return Path(path).stem.removeprefix(env).lstrip("_") if path else ""


def _conditions(args: argparse.Namespace) -> list[tuple[str, str, dict[str, Any]]]:
    """(label, file tag, shield settings or {} for none) of every row, control first."""
    rows: list[tuple[str, str, dict[str, Any]]] = [("off", "off", {})]
    # configs/formulas/crowdnav_pedestrian.stl -> "pedestrian", as results/runs/ names them; then
    # the shield file's tag; neither (the env's own file and formula, the rules) -> "rules"
    formula_tag = Path(args.formula).stem.removeprefix(args.env + "_") if args.formula else ""

    def tag(shield: str | None) -> str:
        return "_".join(t for t in (formula_tag, _shield_tag(shield, args.env)) if t) or "rules"

    mpc_tag, stop_tag = tag(args.shield), tag(args.stop_shield or args.shield)
    if args.stop:
        rows.append(("stop", f"{stop_tag}_stop", {"kind": "stop"}))
    for alpha in args.alphas:
        name = f"{mpc_tag}_mpc" + ("" if alpha == 0 else f"_alpha{alpha:g}")
        rows.append((f"mpc α={alpha:g}", name, {"kind": "mpc", "alpha": alpha}))
    return rows


def _ci(delta: dict[str, Any], key: str) -> str:
    """``+1.25 [-0.38, +3.63]`` (``ns`` when the CI holds 0) from a bootstrap or McNemar dict."""
    suffix = "_pp" if f"{key}_pp" in delta else ""
    text = (
        f"{delta[key + suffix]:+.2f} [{delta['ci_low' + suffix]:+.2f}, "
        f"{delta['ci_high' + suffix]:+.2f}]"
    )
    return text if delta["significant"] else f"{text} ns"


def against_stop(runs: list[Run], env: str) -> tuple[dict[str, Any], list[str]]:
    """Each MPC row paired against the STOP-on-veto row (the issue's "MPC beats STOP"), as
    data and as Markdown lines: ΔDS for Driving, ΔSR and Δ agent-initiated CT for CrowdNav."""
    stop = next(run for run in runs if run.label == "stop")
    data: dict[str, Any] = {}
    lines = ["", "**MPC against STOP-on-veto** (paired on the same episodes)", ""]
    if env == "driving":
        lines += ["| run | ΔDS [95% CI] |", "|---|---|"]
    else:
        lines += ["| run | ΔSR pp [95% CI] | ΔCT-agent pp [95% CI] |", "|---|---|---|"]
    for run in runs:
        if not run.label.startswith("mpc"):
            continue
        if env == "driving":
            data[run.label] = driving_deltas(run.records, stop.records)
            lines.append(f"| {run.label} | {_ci(data[run.label]['dDS'], 'delta')} |")
        else:
            data[run.label] = crowdnav_deltas(run.records, stop.records)
            d = data[run.label]
            lines.append(
                f"| {run.label} | {_ci(d['dSR'], 'delta')} | {_ci(d['dCT_agent'], 'delta')} |"
            )
    return data, lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", choices=sorted(ENVS), required=True)
    parser.add_argument("--policy", required=True)
    parser.add_argument("--formula", help="overrides the shield file's (a repository path)")
    parser.add_argument("--profile", default="default")
    parser.add_argument("--shield", help="the shield file (a repository path; default: the env's)")
    parser.add_argument(
        "--stop-shield",
        help="the STOP row's shield file (default: --shield): STOP-on-veto ignores the file's "
        "substitute, so a file that differs only there gives the same runs as the env's",
    )
    parser.add_argument("--alphas", type=float, nargs="+", default=[0.0])
    parser.add_argument("--stop", action="store_true", help="add the STOP-on-veto row")
    pick = parser.add_mutually_exclusive_group()
    pick.add_argument("--subset", help="a shipped CrowdNav subset (val_unseen_120, ...)")
    pick.add_argument("--episodes", type=int, help="a stratified draw per layout")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--runs", type=Path, default=Path("results/runs"))
    parser.add_argument("--name", required=True, help="results/<name>.md/.json/.png")
    args = parser.parse_args()
    env_id, split, shield_file, layouts = ENVS[args.env]
    runs = []
    for label, tag, shield in _conditions(args):
        records, paths = [], []
        for layout in layouts:
            env_config: dict[str, Any] = {"split": split}
            if layout is not None:
                env_config["layout"] = layout
            spec = None
            if shield:
                given = args.stop_shield if shield["kind"] == "stop" else None
                spec = shield_spec(
                    given or args.shield or shield_file,
                    kind=shield["kind"],
                    profile=args.profile,
                    formula=args.formula,
                    alpha=shield.get("alpha"),
                )
            name = f"{args.env}_{args.policy.removeprefix(args.env + '-')}_{tag}"
            path = args.runs / f"{name}{'' if layout is None else '_' + layout}.jsonl"
            result = run_eval(
                Condition(env_id, env_config, args.policy, spec),
                path,
                episodes=args.episodes,
                subset=args.subset,
                workers=args.workers,
            )
            if result.interrupted:
                raise SystemExit(f"interrupted in {path}: rerun the same command to resume")
            records += result.records
            paths.append(str(path))
        runs.append(Run(label, " + ".join(paths), records))
    runs, _ = common_episodes(runs)
    table = compare_runs(runs)
    table["command"] = "python benchmarks/eval_sweep.py " + " ".join(
        f"--{k.replace('_', '-')} {' '.join(map(str, v)) if isinstance(v, list) else v}"
        for k, v in sorted(vars(args).items())
        if v not in (None, False) and k not in ("workers", "runs")
    ).replace("--stop True", "--stop")
    table["runs_files"] = {run.label: run.path for run in runs}
    markdown = format_markdown(table)
    if args.stop:
        table["mpc_vs_stop"], lines = against_stop(runs, args.env)
        markdown = markdown.rstrip("\n") + "\n" + "\n".join(lines) + "\n"
    out = Path("results") / args.name
    atomic_write(out.with_suffix(".md"), markdown)
    write_json(table, out.with_suffix(".json"))
    from evoplan_gym.eval.figures import comparison_figure, safety_violins

    comparison_figure(runs, table, out.with_suffix(".png"))
    if args.env == "crowdnav":
        safety_violins(runs, f"{out}_violins.png", title=f"{args.policy}: α sweep")
    print(format_text(table))


if __name__ == "__main__":
    main()
