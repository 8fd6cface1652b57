"""``evoplan loop`` and ``evoplan loop-sweep``: the constrained execution loop on Factory-v0.

:func:`add_commands` adds them to the ``evoplan`` parser; each handler imports the loop (and
with it gymnasium, pymunk and the planner) when it runs, so ``evoplan --help`` stays fast.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

__all__ = ["add_commands"]

EXIT_OK, EXIT_FAILED = 0, 1
_FORMULA_HELP = (
    "Φ_mob: formula text, an .stl path or a shipped formula's name (default: the hand-written "
    "pedestrian clearance formula crowdnav_pedestrian; the mined CrowdNav formula is too loose "
    "to decide grounding)"
)


def _config(args: argparse.Namespace) -> Any:
    from evoplan_gym.loop.execution import LoopConfig

    kwargs: dict[str, Any] = {"seed": args.planner_seed}
    if args.formula is not None:
        kwargs["formula"] = args.formula
    if args.fact_ttl is not None:
        kwargs["fact_ttl_s"] = args.fact_ttl
    if args.passing_ttl is not None:
        kwargs["passing_ttl_s"] = args.passing_ttl
    if args.shield_decision is not None:
        kwargs["shield_decision"] = args.shield_decision
    if args.shield_continuation is not None:
        kwargs["shield_continuation"] = args.shield_continuation
    return LoopConfig(**kwargs)


def _loop(args: argparse.Namespace) -> int:
    from evoplan_gym.envs.factory.env import FactoryEnv
    from evoplan_gym.envs.factory.warehouse import resolve_mission
    from evoplan_gym.loop.execution import ExecutionLoop

    if not 0 <= args.pedestrians <= 50:
        raise ValueError(f"--pedestrians must be in 0..50, got {args.pedestrians}")
    resolve_mission(args.mission)  # a bad name fails before anything is built
    frames: list[Any] = []
    env = FactoryEnv(
        {"mission": args.mission, "pedestrians": args.pedestrians},
        render_mode="rgb_array" if args.record else None,
    )
    every = max(1, args.frame_every)
    loop = ExecutionLoop(
        env,
        _config(args),
        log_path=args.log,
        on_frame=frames.append if args.record else None,
        frame_every=every,  # a 200 s mission is 800 frames otherwise
    )
    report = loop.run(args.seed)
    metrics = report.metrics
    if args.json:
        print(json.dumps(report.as_json(), indent=2))
    else:
        verdict = "SUCCESS" if report.success else "FAILED"
        print(
            f"{verdict}: mission {report.mission}, seed {report.seed}, "
            f"{report.pedestrians} pedestrians: {report.reason}"
        )
        print(
            f"  time {metrics['time']:.1f} s, path {metrics['path_length']:.1f} m, route "
            f"{report.route_pct:.0f} %, replans {report.replans}, collisions {report.collisions} "
            f"(agent-initiated {report.agent_collisions})"
        )
        print(
            f"  min clearance {metrics['min_clearance']:.2f} m, intimate/personal/social "
            f"{100 * metrics['intimate_frac']:.1f}/{100 * metrics['personal_frac']:.1f}/"
            f"{100 * metrics['social_frac']:.1f} % of ticks, P_int {metrics['p_int']:.1f}"
        )
        print(f"  failure facts: {', '.join(report.failure_facts) or 'none'}")
        print(
            f"  wall {report.wall_s:.2f} s ({report.real_time_factor:.0f}x real time; planning "
            f"{report.plan_wall_s:.2f} s)"
        )
    if args.record:
        _write_gif(args.record, frames, fps=4 / every)
        print(f"  recorded {len(frames)} frames to {args.record}")
    if args.log:
        print(f"  decision log: {args.log}")
    return EXIT_OK if report.success else EXIT_FAILED


def _write_gif(path: str, frames: list[Any], fps: float) -> None:
    import io

    from PIL import Image

    from evoplan_gym.atomic_io import atomic_write

    if not frames:
        raise ValueError("--record: no frames were rendered")
    images = [
        Image.fromarray(frame).reduce(2).convert("P", palette=Image.Palette.ADAPTIVE)
        for frame in frames
    ]
    buffer = io.BytesIO()
    images[0].save(
        buffer,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=round(1000 / fps),
        loop=0,
    )
    atomic_write(path, buffer.getvalue())


def _sweep(args: argparse.Namespace) -> int:
    from evoplan_gym.envs.factory.warehouse import resolve_mission
    from evoplan_gym.loop.sweep import (
        density_figure,
        density_table,
        mission_table,
        parse_settings,
        run_sweep,
    )

    settings = parse_settings(args.pedestrians)
    missions = [m.strip().upper() for m in args.missions.split(",")]
    for mission in missions:
        resolve_mission(mission)
    if args.seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {args.seeds}")
    out = Path(args.out)
    records = run_sweep(
        missions, settings, range(args.seeds), out, config=_config(args), progress=True
    )
    from evoplan_gym.atomic_io import atomic_write

    parts = [f"# Factory-v0 loop sweep ({len(records)} runs, {out.name})\n"]
    for lo, hi in settings:
        label = f"{lo}-{hi}" if lo != hi else str(lo)
        parts.append(f"\n## Missions at {label} pedestrians\n\n{mission_table(records, label)}")
    parts.append(f"\n## By crowd size\n\n{density_table(records)}")
    table = out.with_suffix(".md")
    atomic_write(table, "".join(parts))
    print("".join(parts))
    print(f"records: {out}\ntables: {table}")
    if any(lo == hi for lo, hi in settings):
        figure = density_figure(records, out.with_suffix(".png"))
        print(f"figure: {figure}")
    return EXIT_OK


def add_commands(groups: Any) -> None:
    """Add ``loop`` and ``loop-sweep`` to the ``evoplan`` subcommand group."""
    loop = groups.add_parser(
        "loop",
        help="run a Factory-v0 mission through the constrained execution loop",
        description=(
            "Plan the mission with the evolutionary PDDL planner, ground each action into a "
            "time-stamped route, check its predicted trace against Φ_mob with STL robustness, "
            "dispatch it (under the shield and an online monitor) or add a failure fact "
            "(route-blocked, no-safe-approach) and replan."
        ),
        epilog=(
            "Exit status: 0 when the mission succeeds with no agent-initiated collision, 1 when "
            "it fails, 2 on bad input."
        ),
    )
    loop.add_argument(
        "--mission",
        default="M1",
        help="M1-M5, or the path of a problem file for the factory domain",
    )
    loop.add_argument("--pedestrians", type=int, default=12, help="workers on the floor (0-50)")
    loop.add_argument("--seed", type=int, default=0, help="seeds the workers")
    loop.add_argument("--record", metavar="OUT.gif", help="write a top-down GIF of the run")
    loop.add_argument("--frame-every", type=int, default=2, help="keep every k-th frame (GIF)")
    loop.add_argument("--log", metavar="DECISIONS.jsonl", help="write the decision log here")
    loop.add_argument("--json", action="store_true", help="print the report as JSON")
    _common(loop)
    loop.set_defaults(run=_loop)

    sweep = groups.add_parser(
        "loop-sweep",
        help="run missions over seeds and crowd sizes: mission table and density figure",
        description=(
            "Every mission x pedestrian setting x seed through the loop (plus each mission "
            "pedestrian-free, the time reference); records go to --out (JSON lines, resumable), "
            "the tables beside it (.md) and, for fixed counts, the four-panel density figure "
            "(.png)."
        ),
    )
    sweep.add_argument(
        "--pedestrians",
        default="0,10,20,30,40,50",
        help="counts and ranges, e.g. 0,10,20 or 9-15 (each seed draws its count from a range)",
    )
    sweep.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 per setting")
    sweep.add_argument("--missions", default="M1,M2,M3,M4,M5")
    sweep.add_argument("--out", default="factory_sweep.jsonl", help="records file (JSON lines)")
    _common(sweep)
    sweep.set_defaults(run=_sweep)


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--formula", help=_FORMULA_HELP)
    parser.add_argument("--fact-ttl", type=float, help="seconds a failure fact holds (30)")
    parser.add_argument(
        "--passing-ttl",
        type=float,
        help="seconds a failure fact that only people walking caused holds (6)",
    )
    parser.add_argument(
        "--shield-decision",
        choices=("clause", "min"),
        help="the shield's rule under execution (default: the loop's, see LoopConfig)",
    )
    parser.add_argument(
        "--shield-continuation",
        choices=("hold", "safe"),
        help="what the shield's candidates do after their first step: repeat it (hold) or "
        "brake (safe, act then brake) (default: the loop's, see LoopConfig)",
    )
    parser.add_argument("--planner-seed", type=int, default=0, help="seeds the planner")
