"""The constrained execution loop: plan, ground each action, check it with STL, commit or replan.

For a Factory-v0 mission (:class:`~evoplan_gym.envs.factory.env.FactoryEnv`):

1. **Plan** with the evolutionary planner (:func:`~evoplan_gym.planner.solve.solve_problem`) on
   the mission's PDDL problem from the current symbolic state (where the robot is, what it
   carries, what is delivered) plus the failure facts in force.
2. **Ground** the next action (:mod:`~evoplan_gym.envs.factory.navigation`): a ``move`` becomes
   a route through its aisle, a ``pick``/``drop`` an approach to one of the station's docking
   spots, a stop, and the way back; the local stage turns it into time-stamped actions and the
   predicted signal trace.
3. **Check** the trace against the formula (STL robustness ≥ 0, or no worse than standing
   still would leave it when a person walks up to the robot whatever it does; waiting up to
   ``max_wait_s`` for the way to clear). On success the action is **dispatched**; otherwise
   the executed prefix stays committed (it is never re-run: the next problem starts from the
   state it reached), a **failure fact** joins the initial state and the planner is called again:
   ``(route-blocked A B)`` (and its reverse: an aisle blocks both ways) when the move has no
   admissible route, ``(no-safe-approach robot1 S)`` when every approach to station ``S`` passes
   inside the clearance floor of an observed person.
4. **Expiry rule**: a failure fact holds for ``fact_ttl_s`` seconds of simulated time after it
   was added when people standing still (or no route at all) caused it, and for
   ``passing_ttl_s`` when only people walking did (the action, checked against the standing
   people alone, is admissible: the walker will have passed); either is doubled for each
   earlier time the same fact was added in this mission (a blockage seen again is trusted
   longer, so the loop cannot cycle between detours whose facts keep expiring). After a
   passing walker's fact, a detour longer (roadmap metres at cruise speed) than the wait for
   the fact to expire is not taken: the robot waits (STOP) and plans again. When no plan
   exists under the facts in force, the robot waits until the earliest one expires and
   replans. A mission with no plan and no fact to wait for, past ``max_time_s`` or past
   ``max_replans``, ends with a report saying why.
5. **Execute** under an online monitor: the env is wrapped in a
   :class:`~evoplan_gym.wrappers.ShieldWrapper` (which vetoes actions whose short predicted
   rollout violates the formula); above it, the loop recomputes the formula's robustness on each
   measured tick (``info["signals"]``, as :class:`~evoplan_gym.wrappers.STLMonitor` reads them,
   but per tick rather than over the whole episode each step) and holds the robot for up to
   ``monitor_hold_s`` while it is negative, or after the shield refused a move while driving
   with under ``brake_margin`` of robustness left (not when a person closes in on a robot
   already stopped: then moving away may be the better answer); on a ``move``, the monitor's
   STOP goes to the env unshielded (the one command the shield may not substitute: near a
   station, where workers stand, the shield's substitutes are what lets the robot get in).
   The robot also gives way to people walking its way (it follows a slower one
   ``follow_gap_m`` behind and stops for a faster one overtaking it). A move that the shield's
   substitutes put more than ``off_route_m`` off its route, or that has stopped making way, is
   grounded again from where the robot is (``reroute``, no failure fact, at most
   ``max_reroutes`` times); a turn on the spot the shield vetoes is tried the other way round.
   A pick or drop is done when the env reports the box picked or delivered: a way back to the
   waypoint that the shield's substitutes push off route, that stops making way or runs out of
   steps is cut short there (the next move starts from where the robot is), not failed.
   A robot that has stood still for ``make_room_s`` with someone inside its personal zone who
   is not moving away (a worker waiting for the robot while it waits for them; at a station,
   also one walking round it) makes room: it steps aside through the shield to free space
   out of their way, and a move is grounded again from there. So does a robot that someone
   has kept up with right behind it for ``held_up_s`` (a walker it holds up), braking first.

Every decision is a JSON line in the decision log (``log_path``): plans, dispatches with their
ρ, rejections and aborts with their failure facts (and whether a passing walker caused them),
waits, expiries, reroutes, monitor holds, room made and the final report.

The default formula is the hand-written pedestrian clearance formula
``configs/formulas/crowdnav_pedestrian.stl`` (clearance ≥ 0.4 m, front clearance ≥ 0.6 m, time
to collision ≥ 1.5 s): the mined CrowdNav formula is too loose to decide grounding (its floors
sit below the robot's own braking distance).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import unified_planning.model as up_model

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.envs.crowdnav.robot import Action
from evoplan_gym.envs.factory.env import FactoryEnv
from evoplan_gym.envs.factory.navigation import (
    STANDING_SPEED,
    Leg,
    MotionPlan,
    admissible_region,
    global_route,
    ground_legs,
    roadmap_trace,
    track_action,
)
from evoplan_gym.envs.factory.warehouse import (
    DOCK,
    ROBOT,
    STATIONS,
    WAYPOINTS,
    domain_path,
    navgrid,
)
from evoplan_gym.formula_file import as_formula
from evoplan_gym.planner.budget import EvolutionConfig
from evoplan_gym.planner.cascade import Cascade, STLStage
from evoplan_gym.planner.grounding import GroundedTask
from evoplan_gym.planner.pddl import PlanStep, load_problem
from evoplan_gym.planner.solve import solve_problem
from evoplan_gym.stl import Always, Atom, Formula, clause_robustness, conjuncts
from evoplan_gym.wrappers.shield import ShieldWrapper

__all__ = [
    "DEFAULT_FORMULA",
    "ExecutionLoop",
    "LoopConfig",
    "MissionReport",
    "clearance_floor",
    "plan_metres",
]

#: The hand-written clearance formula the loop checks by default (see the module docstring),
#: a shipped formula found by name (package data).
DEFAULT_FORMULA = "crowdnav_pedestrian"
_SPOT_OFFSETS = (0.0, -0.6, 0.6)  # m along the wall: the docking spots tried at a station


@dataclass(frozen=True)
class LoopConfig:
    """Settings of the execution loop."""

    formula: str = DEFAULT_FORMULA  # formula text, .stl path or shipped name: Φ_mob
    aisle_half_width: float = 1.6  # m, the corridor a move's route must stay in
    walker_horizon_s: float = 3.0  # s, how far ahead walkers are predicted (constant velocity)
    max_wait_s: float = 6.0  # s, longest wait for the way to clear before an action is rejected
    fact_ttl_s: float = 30.0  # s of simulated time a failure fact holds
    passing_ttl_s: float = 6.0  # s it holds when only people walking caused it
    max_replans: int = 40
    max_time_s: float = 600.0  # s of simulated time before the mission is given up
    shield_horizon: int = 8  # steps the shield looks ahead (2 s: braking takes 1.4 s)
    # the project's clause-aware rule; "min" (the paper's) measured the same agent-initiated
    # collisions on the mission table and more contacts (results/factory_missions_min.md)
    shield_decision: Literal["clause", "min"] = "clause"
    shield_continuation: Literal["hold", "safe"] = "hold"
    monitor_hold_s: float = 2.0  # s the online monitor may hold the robot at a time
    off_route_m: float = 1.0  # m off its route at which a move is grounded again from there
    stuck_m: float = 0.1  # m a move must cover in stuck_s, else it is grounded again
    stuck_s: float = 8.0
    max_reroutes: int = 3  # groundings again of one action before it fails
    brake_margin: float = 0.3  # ρ now below which a move the shield refuses brakes to a stop
    follow_gap_m: float = 1.3  # m kept from someone walking the same way (personal zone 1.2)
    personal_zone_m: float = 1.2  # m, Hall's personal zone: the room a stalled robot makes
    # s a robot standing still waits with someone inside its personal zone not moving away
    # before it makes room for them (0: never)
    make_room_s: float = 3.0
    # s someone right behind the moving robot, within follow_gap_m, keeps up with it before it
    # brakes to let them by (0: never); a walker met for a moment may not see it stop
    held_up_s: float = 3.0
    planner_time_limit_s: float = 10.0
    # plans as short as the planner's first that are weighed by their predicted trace's STL
    # score (the one with the most slack is taken; 0: the first plan as it comes)
    slack_alternatives: int = 4
    seed: int = 0  # the planner's seed

    def __post_init__(self) -> None:
        for name in (
            "aisle_half_width",
            "walker_horizon_s",
            "fact_ttl_s",
            "passing_ttl_s",
            "max_time_s",
            "off_route_m",
            "stuck_m",
            "stuck_s",
            "follow_gap_m",
            "personal_zone_m",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"LoopConfig.{name} must be > 0, got {getattr(self, name)}")
        counts = (self.max_replans, self.max_reroutes, self.slack_alternatives)
        waits = (self.max_wait_s, self.monitor_hold_s, self.make_room_s, self.held_up_s)
        if min(*waits, *counts) < 0:
            raise ValueError(
                "LoopConfig: max_wait_s, monitor_hold_s, make_room_s, held_up_s, max_replans, "
                "max_reroutes and slack_alternatives must be >= 0"
            )


def clearance_floor(formula: Formula) -> float:
    """The floor of the formula's ``G(ped_clearance >= c)`` clause: how far a robot must stay
    from a person, which grounding keeps standing people out of routes by.

    :raises ValueError: the formula has no such clause.
    """
    for clause in conjuncts(formula):
        if isinstance(clause, Always) and isinstance(clause.child, Atom):
            atom = clause.child
            if atom.signal == "ped_clearance" and atom.op in (">=", ">"):
                return float(atom.threshold)
    raise ValueError(
        f"the loop's formula needs a G(ped_clearance >= c) clause (the clearance floor); "
        f"got {formula}"
    )


@dataclass
class MissionReport:
    """How a mission went: the verdict, why, and the paper's table columns."""

    mission: str
    seed: int
    pedestrians: int
    success: bool  # completed with no agent-initiated collision
    completed: bool  # every box delivered and back at the dock
    reason: str
    collisions: int
    agent_collisions: int  # contacts with the robot moving (not human_into_static)
    metrics: dict[str, Any]
    route_pct: float
    replans: int
    failure_facts: list[str]
    executed: list[str]
    monitor_holds: int
    measured_rho: float
    shield_vetoes: int
    plan_wall_s: float
    wall_s: float
    sim_time_s: float

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second (planning, grounding, checks, physics)."""
        return self.sim_time_s / self.wall_s if self.wall_s > 0 else math.inf

    def as_json(self) -> dict[str, Any]:
        return {**asdict(self), "real_time_factor": self.real_time_factor}


@dataclass
class _Symbolic:
    """The PDDL state the executed prefix reached."""

    at: str = DOCK
    holding: str | None = None
    delivered: list[str] = field(default_factory=list)


class ExecutionLoop:
    """Run one mission on ``env`` (see the module docstring).

    :param env: a :class:`FactoryEnv` (it is wrapped in the shield and the monitor here).
    :param config: the loop's settings.
    :param log_path: where the decision log goes (JSON lines), written when :meth:`run` ends.
    :param on_frame: called with a rendered frame every ``frame_every`` steps (``env`` made
        with ``render_mode="rgb_array"``), e.g. to record a GIF.
    """

    def __init__(
        self,
        env: FactoryEnv,
        config: LoopConfig | None = None,
        *,
        log_path: str | os.PathLike[str] | None = None,
        on_frame: Callable[[np.ndarray], None] | None = None,
        frame_every: int = 1,
    ) -> None:
        self.config = config or LoopConfig()
        self.env = env
        self.formula = as_formula(self.config.formula)
        self.floor = clearance_floor(self.formula)
        self.shield = ShieldWrapper(
            env,
            self.formula,
            horizon=self.config.shield_horizon,
            decision=self.config.shield_decision,
            continuation=self.config.shield_continuation,
        )
        self.log_path = log_path
        self.on_frame = on_frame
        self.frame_every = max(1, int(frame_every))
        self._base: dict[Path, up_model.Problem] = {}
        self.log: list[dict[str, Any]] = []

    # ------------------------------------------------------------------ bookkeeping
    @property
    def now(self) -> float:
        return self.env.steps * self.env.limits.step_s

    def _record(self, event: str, **fields: Any) -> None:
        self.log.append({"t": round(self.now, 3), "event": event, **fields})

    # ------------------------------------------------------------------ the loop
    def run(self, seed: int, *, options: dict[str, Any] | None = None) -> MissionReport:
        """Reset the env with ``seed`` and ``options`` (``mission``, ``pedestrians`` or scripted
        ``workers``, see :meth:`FactoryEnv.reset`) and run the mission."""
        start = time.perf_counter()
        _, info = self.shield.reset(seed=seed, options=options)
        self._latest: dict[str, float] = info["signals"]
        self.vetoes = 0
        self.measured_rho = self._rho_before = self._tick_rho()
        self.log = []
        self.state = _Symbolic()
        self.facts: dict[str, float] = {}  # fact -> expiry (s of simulated time)
        self.executed: list[str] = []
        self.replans = 0
        self.added: list[str] = []
        self.holds = 0
        self.plan_wall = 0.0
        self._weighed_short = 0.0  # the shortfall of the plan in hand when it was weighed
        self.ended: tuple[bool, str] | None = None  # (terminated by the env, why) once over
        self._escape: int | None = None  # the turn that replaces a vetoed one (_escape_turn)
        self._vetoed: int | None = None  # the action the shield vetoed on the latest step
        self._near: list[tuple[float, float, float, float]] = []  # per tick: _nearest()
        self._held_up = 0  # ticks someone has kept up right behind the moving robot
        remaining: list[PlanStep] = []
        reason = ""
        try:
            reason = self._mission(remaining)
        finally:
            report = self._report(seed, reason, remaining, time.perf_counter() - start)
            self._record("end", **report.as_json())
            if self.log_path is not None:
                atomic_write(self.log_path, "".join(json.dumps(e) + "\n" for e in self.log))
        return report

    def _mission(self, remaining: list[PlanStep]) -> str:
        config = self.config
        plan = self._plan()
        rerouted = 0  # times the action in hand was grounded again from where the robot was
        while True:
            if self.ended is not None:
                return self.ended[1]
            if self.now >= config.max_time_s:
                return f"mission time limit {config.max_time_s:g} s reached"
            if isinstance(plan, str):  # no plan under the facts in force
                if not self.facts:
                    return f"no admissible plan: {plan}"
                until = min(self.facts.values())
                self._record("wait", reason=plan, until=round(until, 3), facts=sorted(self.facts))
                self._hold_until(until)
                plan = self._plan()
                continue
            remaining[:] = plan
            if not plan:
                return "mission complete" if self.env.mission_done else "plan ended early"
            step = plan[0]
            last = len(plan) == 1
            motion, facts, rho = self._ground(step, last)
            if motion is None:
                if rerouted:  # the robot is somewhere on the edge: plan on from its nearer end
                    self._settle(step)
                rerouted = 0
                passing = self._passing(step, last)
                for fact in facts:
                    self._add_fact(fact, passing)
                self._record(
                    "reject", action=str(step), rho=_finite(rho), facts=facts, passing=passing
                )
                if self.replans >= config.max_replans:
                    return f"replan limit {config.max_replans} reached"
                self.replans += 1
                plan = self._replan(plan, facts, passing)
                continue
            self._record(
                "dispatch",
                action=str(step),
                rho=_finite(motion.rho),
                wait_s=motion.wait_steps * self.env.limits.step_s,
                planned_steps=len(motion.actions),
            )
            outcome, facts = self._execute(step, motion, rerouted)
            if outcome == "done":
                self._commit(step)
                plan = self._reweigh(plan[1:])
                remaining[:] = plan
                rerouted = 0
                continue
            if outcome == "off-route" and self.ended is None:
                rerouted += 1
                self._record("reroute", action=str(step), count=rerouted)
                continue
            rerouted = 0
            if self.ended is None:
                passing = self._passing(step, last)
                for fact in facts:
                    self._add_fact(fact, passing)
                self._record("abort", action=str(step), facts=facts, passing=passing)
                if self.replans >= config.max_replans:
                    return f"replan limit {config.max_replans} reached"
                self.replans += 1
                plan = self._replan(plan, facts, passing)

    # ------------------------------------------------------------------ planning
    def _expire(self) -> None:
        for fact, expiry in sorted(self.facts.items()):
            if self.now >= expiry:
                del self.facts[fact]
                self._record("expire", fact=fact)

    def _add_fact(self, fact: str, passing: bool) -> None:
        """Hold ``fact`` for ``passing_ttl_s`` (a passing walker caused it) or ``fact_ttl_s``
        (people standing still, or no route), doubled for each earlier time it was added: a
        blockage met again is trusted longer, so alternating detours cannot cycle forever."""
        seen = self.added.count(fact)
        ttl = self.config.passing_ttl_s if passing else self.config.fact_ttl_s
        self.facts[fact] = self.now + ttl * 2.0**seen
        self.added.append(fact)

    def _passing(self, step: PlanStep, last: bool) -> bool:
        """Whether ``step`` failed for a while only: because of people walking (grounded against
        the people standing still alone, no wait, it is admissible), or with someone already
        too close to the robot where it stands (the present tick violates the formula: the
        failure is about the robot's own spot, where a worker it holds up waits for it, more
        than about the edge)."""
        if self._tick_rho() < 0:
            return True
        return self._ground(step, last, walkers=False)[0] is not None

    def _replan(self, old: list[PlanStep], facts: list[str], passing: bool) -> list[PlanStep] | str:
        """The next plan after ``facts`` were added. A passing walker's facts soon expire: when
        the detour the planner finds is longer (in metres at cruise speed) than the plan it
        replaces plus the wait for them to expire, the robot waits (STOP) and plans again."""
        plan = self._plan()
        if not passing or isinstance(plan, str):
            return plan
        until = max(self.facts[f] for f in facts)
        speed = self.env.limits.cruise_speed
        detour = (plan_metres(plan) - plan_metres(old)) / speed
        if detour > until - self.now:
            self._record(
                "wait",
                reason=f"the detour is {detour:.1f} s longer; waiting for the walker to pass",
                until=round(until, 3),
                facts=sorted(self.facts),
            )
            self._hold_until(until)
            plan = self._plan()
        return plan

    def _plan(self) -> list[PlanStep] | str:
        """A plan from the committed state under the facts in force, or why there is none.

        The planner's plan is then weighed against others as short: the cascade's
        :class:`~evoplan_gym.planner.cascade.STLStage` scores its predicted roadmap trace
        (:func:`~evoplan_gym.envs.factory.navigation.roadmap_trace`: the people where they
        are now). While the plan in hand falls short of the formula, the edge whose stretch of
        the trace violates it most is kept out of the next plan (a planning-only
        ``route-blocked``, not a failure fact; an edge whose avoidance costs metres is left
        in), up to ``slack_alternatives`` plans. The plans are ranked by their moves' total
        shortfall (the sum over moves of how far each one's stretch violates the formula: one
        person met near the dock, which every plan meets, would tie them all on the worst
        move alone). On this roadmap an aisle and the one beside it, or the south and the
        north cross aisle, often give routes of equal length, one of them empty."""
        self._expire()
        first = self._solve(())
        if isinstance(first, str):
            return first
        steps, task = first
        stage = STLStage(lambda plan: self._plan_trace(plan)[0], self.formula)
        score = Cascade(task, extra_stages=[stage]).evaluate(steps).score
        metres = plan_metres(steps)
        slack = self._move_slack(steps)
        best, best_short = steps, _shortfall(slack)
        avoided: list[str] = []
        tried: set[str] = set()
        weighed = 1
        while score < 1.0 and best_short > 0 and weighed <= self.config.slack_alternatives:
            worst = [(rho, fact) for fact, rho in slack if rho < 0 and fact not in tried]
            if not worst:
                break
            edge = min(worst)[1]
            tried.add(edge)
            other = self._solve((*avoided, edge))
            weighed += 1
            if isinstance(other, str) or plan_metres(other[0]) > metres + 1e-6:
                continue  # avoiding it costs a detour: look at the next worst edge
            avoided.append(edge)
            slack = self._move_slack(other[0])
            if _shortfall(slack) < best_short:
                best, best_short = other[0], _shortfall(slack)
        self._weighed_short = best_short
        self._record(
            "plan",
            solved=True,
            plan=[str(s) for s in best],
            facts=sorted(self.facts),
            stl_score=round(score, 4),
            shortfall=round(best_short, 4),
            weighed=weighed,
        )
        return best

    def _reweigh(self, plan: list[PlanStep]) -> list[PlanStep]:
        """The rest of ``plan`` after a step, or, when its predicted roadmap trace (the people
        where they are now: the crowd has moved since the route was chosen) falls shorter of
        the formula than when the plan was weighed, a plan weighed as :meth:`_plan` does that
        is no longer in metres and falls shorter less."""
        if not plan or not self.config.slack_alternatives:
            return plan
        short = _shortfall(self._move_slack(plan))
        if short <= self._weighed_short + 1e-9:
            self._weighed_short = short
            return plan
        other = self._plan()
        if isinstance(other, str) or plan_metres(other) > plan_metres(plan) + 1e-6:
            self._weighed_short = short
            return plan
        if self._weighed_short < short:
            return other
        self._weighed_short = short
        return plan

    def _solve(self, avoid: Sequence[str]) -> tuple[list[PlanStep], GroundedTask] | str:
        """The planner's plan under the facts in force and the planning-only ``avoid`` facts."""
        began = time.perf_counter()
        problem = self._problem(avoid)
        budget = EvolutionConfig(
            time_limit_s=self.config.planner_time_limit_s, seed=self.config.seed, improve_s=0.5
        )
        run = solve_problem(problem, config=budget)
        self.plan_wall += time.perf_counter() - began
        if not run.solved or run.result is None:
            why = run.unsolvable or "planner budget exhausted"
            if not avoid:
                self._record("plan", solved=False, reason=why, facts=sorted(self.facts))
            return why
        return list(run.result.best.result.steps), run.task

    def _plan_points(
        self, steps: Sequence[PlanStep]
    ) -> tuple[list[np.ndarray], list[int], list[int]]:
        """The roadmap points ``steps`` drive through, the steps dwelt at each, and the index of
        the step each point belongs to."""
        points: list[np.ndarray] = []
        dwell: list[int] = []
        owner: list[int] = []
        for i, step in enumerate(steps):
            if step.action == "move":
                points.append(np.array(WAYPOINTS[step.args[2]]))
                dwell.append(0)
                owner.append(i)
            else:
                station = STATIONS[step.args[2]]
                points += [np.array(station.spot), np.array(WAYPOINTS[station.waypoint])]
                dwell += [2, 0]
                owner += [i, i]
        return points, dwell, owner

    def _plan_trace(self, steps: Sequence[PlanStep]) -> tuple[dict[str, np.ndarray], list[int]]:
        """The predicted roadmap trace of ``steps`` and the sample each step ends at."""
        points, dwell, owner = self._plan_points(steps)
        signals, reached = roadmap_trace(self.env, points, dwell)
        ends = [
            int(reached[max(j for j, o in enumerate(owner) if o == i)]) for i in range(len(steps))
        ]
        return signals, ends

    def _move_slack(self, steps: Sequence[PlanStep]) -> list[tuple[str, float]]:
        """Each move of ``steps``: its ``route-blocked`` fact (one way) and the formula's
        robustness over its stretch of the predicted roadmap trace."""
        if not steps:
            return []
        signals, ends = self._plan_trace(steps)
        out = []
        begin = 0
        for step, end in zip(steps, ends, strict=True):
            if step.action == "move":
                stretch = {k: v[begin : end + 1] for k, v in signals.items()}
                rho = float(np.min(clause_robustness(self.formula, stretch, 0)))
                out.append((f"(route-blocked {step.args[1]} {step.args[2]})", rho))
            begin = end + 1
        return out

    def _problem(self, avoid: Sequence[str] = ()) -> up_model.Problem:
        """The mission's problem (parsed once) from the committed state, facts in force (and
        ``avoid``) added."""
        path = self.env.mission_file
        if path not in self._base:
            self._base[path] = load_problem(domain_path(), path)
        problem = self._base[path].clone()
        state, obj = self.state, problem.object

        def put(name: str, args: tuple[str, ...], value: bool) -> None:
            problem.set_initial_value(problem.fluent(name)(*(obj(a) for a in args)), value)

        for waypoint in WAYPOINTS:
            put("at", (ROBOT, waypoint), waypoint == state.at)
        put("hand-empty", (ROBOT,), state.holding is None)
        for box, station in self.env.mission.boxes.items():
            done = box in state.delivered
            put("delivered", (box,), done)
            put("holding", (ROBOT, box), box == state.holding)
            put("box-at", (box, station), not done and box != state.holding)
        for fact in [*self.facts, *avoid]:
            name, *args = fact.strip("()").split()
            put(name, tuple(args), True)
        return problem

    def _commit(self, step: PlanStep) -> None:
        if step.action == "move":
            self.state.at = step.args[2]
        elif step.action == "pick":
            self.state.holding = step.args[1]
        elif step.action == "drop":
            self.state.holding = None
            self.state.delivered.append(step.args[1])
        self.executed.append(str(step))
        self._record("commit", action=str(step))

    # ------------------------------------------------------------------ grounding
    def _standing_people(self) -> tuple[np.ndarray, np.ndarray]:
        positions, velocities = self.env.human_states()
        still = np.hypot(velocities[:, 0], velocities[:, 1]) < STANDING_SPEED
        return positions[still], self.env.humans_radius[still]

    def _route(
        self, corridor: list[tuple[np.ndarray, np.ndarray]], start: np.ndarray, goal: np.ndarray
    ) -> np.ndarray | None:
        people, radii = self._standing_people()
        region = admissible_region(
            navgrid(),
            corridor,
            self.config.aisle_half_width,
            people,
            radii,
            self.env.limits.radius + self.floor,
            self.env.robot_position(),
        )
        return global_route(navgrid(), start, goal, region)

    def _ground(
        self, step: PlanStep, last: bool, *, walkers: bool = True
    ) -> tuple[MotionPlan | None, list[str], float]:
        """The admissible motion of ``step``, or the failure facts that say why there is none
        (``walkers=False``: checked against the people standing still only, no wait)."""
        here = self.env.robot_position()
        if step.action == "move":
            _, a, b = step.args
            pa, pb = np.array(WAYPOINTS[a]), np.array(WAYPOINTS[b])
            # a robot put off its route mid-edge may rejoin the aisle where it stands
            edge = pb - pa
            on_edge = pa + float(np.clip((here - pa) @ edge / (edge @ edge), 0.0, 1.0)) * edge
            route = self._route([(here, pa), (here, on_edge), (pa, pb)], here, pb)
            blocked = [f"(route-blocked {a} {b})", f"(route-blocked {b} {a})"]
            if route is None:
                return None, blocked, -math.inf
            motion, rho = self._check([Leg(route, stop=last)], walkers)
            return motion, ([] if motion else blocked), rho
        station = STATIONS[step.args[2]]
        wp = np.array(WAYPOINTS[station.waypoint])
        best = -math.inf
        for offset in _SPOT_OFFSETS:
            spot = np.array(station.spot) + np.array([offset, 0.0])
            approach = self._route([(here, wp), (wp, spot)], here, spot)
            back = self._route([(spot, wp)], spot, wp)
            if approach is None or back is None:
                continue
            legs = [Leg(approach, stop=True, dwell_steps=2), Leg(back, stop=last)]
            motion, rho = self._check(legs, walkers)
            best = max(best, rho)
            if motion is not None:
                return motion, [], rho
        return None, [f"(no-safe-approach {ROBOT} {station.name})"], best

    def _check(self, legs: list[Leg], walkers: bool = True) -> tuple[MotionPlan | None, float]:
        return ground_legs(
            self.env,
            legs,
            self.formula,
            walker_horizon_s=self.config.walker_horizon_s if walkers else 0.0,
            max_wait_s=self.config.max_wait_s if walkers else 0.0,
            rho_now=self._tick_rho(),
        )

    # ------------------------------------------------------------------ execution
    def _step(self, action: int, *, brake: bool = False) -> None:
        """One tick through the shield, or, when the monitor brakes (``brake``), STOP (the env's
        safe action) straight to the env: a shield that predicts a walker heading for the
        robot rates braking below driving on (or, holding each candidate for K steps, below
        any turn that keeps moving) and would turn the brake into a drive; the monitor's
        stop is the one command it may not substitute."""
        if brake:
            _, _, terminated, truncated, info = self.env.step(np.int64(Action.STOP))
        else:
            _, _, terminated, truncated, info = self.shield.step(np.int64(action))
        vetoed = bool(info["shield"]["vetoed"]) if "shield" in info else False
        self._rho_before = self._tick_rho()
        self._latest = info["signals"]
        self._near.append(self._nearest())
        self._held_up = self._held_up + 1 if self._kept_up_behind() else 0
        del self._near[: -round(self.config.make_room_s / self.env.limits.step_s) - 1]
        if "collision_cause" in info:
            self._record("collision", cause=info["collision_cause"])
        self.measured_rho = min(self.measured_rho, self._tick_rho())
        self.vetoes += vetoed
        self._vetoed = int(action) if vetoed else None
        if self.on_frame is not None and self.env.steps % self.frame_every == 0:
            frame = self.env.render()
            if frame is not None:
                self.on_frame(frame)
        if terminated or truncated:
            done = self.env.mission_done
            self.ended = (
                True,
                "mission complete"
                if done
                else "episode ended: " + ("collision" if terminated else "step limit reached"),
            )

    def _tick_rho(self) -> float:
        """The formula's robustness on the latest measured tick (the online monitor)."""
        latest = {name: [self._latest[name]] for name in self.formula.signals}
        return float(np.min(clause_robustness(self.formula, latest, 0)))

    def _hold_until(self, until: float) -> None:
        while self.now < until and self.ended is None and self.now < self.config.max_time_s:
            if not self._make_room("wait"):
                self._step(int(Action.STOP))

    def _nearest(self) -> tuple[float, float, float, float]:
        """The measured clearance to the nearest person, the robot's x and y, and that person's
        speed (0 with nobody on the floor)."""
        here = self.env.robot_position()
        people, velocities = self.env.human_states()
        speed = 0.0
        if len(people):
            speed = float(np.hypot(*velocities[self._nearest_index(people, here)]))
        clearance = float(self._latest["ped_clearance"])
        return clearance, float(here[0]), float(here[1]), speed

    def _nearest_index(self, people: np.ndarray, here: np.ndarray) -> int:
        """The index of the person whose surface is nearest the point ``here``."""
        return int(np.argmin(np.hypot(*(people - here).T) - self.env.humans_radius))

    def _stalled(self, station: bool = False) -> bool:
        """Whether the robot and the nearest person have both stood still (slower than
        ``STANDING_SPEED`` on average) for ``make_room_s``, that person inside the robot's
        personal zone all along: not passing, not moving away. At a ``station`` (a pick or
        drop) the person may be walking: someone who stays inside the zone of a robot standing
        at a station for that long walks round it, not past it (M3 seed 5 at 12 pedestrians: a
        walker turning round at the north-east corner, where the robot stood on its way into
        ``pick9``, circled it at 0.1-0.8 m for 17 s while the monitor held it). Not on a move:
        stepping aside there for a walker turning round beside the robot sent M1 seed 9 into
        the fact-expiry cycle between two aisles (2.10 x its pedestrian-free time).

        A worker walking along a wall or into a station finds the stopped robot in the way and
        waits for it, while the robot, held by the formula or waiting for its way to clear,
        waits for the worker: both can stand there for the whole wait (25-30 s at 0.4-0.8 m
        in M4 seed 0 and M5 seed 8 at 9-15 pedestrians)."""
        window = round(self.config.make_room_s / self.env.limits.step_s)
        if not self.config.make_room_s or len(self._near) <= window:
            return False
        moved = math.dist(self._near[0][1:3], self._near[-1][1:3])
        return (
            all(tick[0] < self.config.personal_zone_m for tick in self._near)
            and moved < STANDING_SPEED * self.config.make_room_s
            and (station or float(np.mean([tick[3] for tick in self._near])) < STANDING_SPEED)
        )

    def _make_room(self, during: str, station: bool = False) -> bool:
        """When :meth:`_stalled` (``station``: during a pick or drop) or :meth:`_held_up_long`,
        drive (through the shield, giving way) to a free spot within 2 m that puts the most
        clearance, up to the personal zone, between the robot and the people, never passing
        closer to anyone than the robot is now; of those, the one most out of the way of the
        nearest person (aside from the line from them through the robot: they were coming that
        way), then the nearest. Whether it moved.

        Stepping aside breaks the wait: the worker walks on, and the action in hand is grounded
        again from the new spot (a move) or tracked on (a pick or drop); backing off along
        their line would keep the robot in their way."""
        if not (self._stalled(station) or self._held_up_long()):
            return False
        self._near = []
        env, zone = self.env, self.config.personal_zone_m
        people, _ = env.human_states()
        here = env.robot_position()

        def clearance(points: np.ndarray) -> np.ndarray:
            gaps = np.hypot(*(points[:, None, :] - people[None, :, :]).transpose(2, 0, 1))
            return np.min(gaps - env.humans_radius - env.limits.radius, axis=1)

        now = float(clearance(here[None])[0])
        nearest = people[self._nearest_index(people, here)]
        way = (here - nearest) / max(float(np.hypot(*(here - nearest))), 1e-9)
        best: tuple[float, float, float, np.ndarray] | None = None
        for reach in (0.5, 1.0, 1.5, 2.0):
            for angle in np.linspace(0.0, 2.0 * math.pi, 16, endpoint=False):
                target = here + reach * np.array([math.cos(angle), math.sin(angle)])
                path = here + np.linspace(0.1, 1.0, 10)[:, None] * (target - here)
                if not bool(np.all(navgrid().is_free(path))):
                    continue
                along = clearance(path)
                if float(np.min(along)) < min(now, self.floor):
                    continue
                offset = target - nearest
                aside = min(abs(float(offset[0] * way[1] - offset[1] * way[0])), zone)
                key = (min(float(along[-1]), zone), aside, -reach)
                if best is None or key > best[:3]:
                    best = (*key, target)
        if best is None or best[0] <= now + 0.1:
            return False
        goal, reach = best[3], -best[2]
        route = np.stack([here, goal])
        self._record(
            "make_room",
            during=during,
            clearance=round(now, 3),
            to=[round(float(v), 2) for v in goal],
            expected=round(best[0], 3),
        )
        budget = round((reach / env.limits.cruise_speed + 4.0) / env.limits.step_s)
        for _ in range(budget):
            if self.ended is not None:
                break
            x, y, yaw, speed = (
                float(v[0]) for v in (env.state.x, env.state.y, env.state.yaw, env.state.speed)
            )
            if speed < 0.05 and math.dist((x, y), goal) <= 0.3:
                break
            action = track_action(env.limits, (x, y, yaw, speed), route, stop=True)
            given = self._give_way(action)
            self._step(given, brake=given != action)
        self._near = []
        self._held_up = 0
        return True

    def _execute(
        self, step: PlanStep, motion: MotionPlan, rerouted: int = 0
    ) -> tuple[Literal["done", "failed", "off-route"], list[str]]:
        """Track ``motion``'s legs closed-loop through the shield; the outcome and, when it
        failed, the failure facts. A move whose robot ends up more than ``off_route_m`` from
        its route (the shield substituted another action for a turn) or has not moved
        ``stuck_m`` in ``stuck_s`` (pressed against a shelf end) is ``off-route``: grounded
        again from where the robot is, up to ``max_reroutes`` times, then failed.

        A pick or drop is done once the env reports its effect (:meth:`_effect_done`): its
        way back to the waypoint is only where the next move would start, and moves are
        grounded from wherever the robot is. So when the way back is pushed off route, stops
        making way or runs out of steps (a walker following the robot out of the station,
        the shield driving it on), the step is committed there; judged by the whole motion,
        the box would be in the robot while the plan still had it at the station, and every
        later pick would fail at a spot the robot reaches."""
        env, config = self.env, self.config
        budget = 2 * len(motion.actions) + 40
        taken = 0
        reroute = step.action == "move" and rerouted < config.max_reroutes
        window = round(config.stuck_s / env.limits.step_s)
        trail: list[tuple[float, float]] = []
        for _ in range(motion.wait_steps):
            if self._make_room("dispatch wait"):
                break
            self._step(int(Action.STOP))
            taken += 1
        hold_steps = round(self.config.monitor_hold_s / env.limits.step_s)
        held = 0
        on_move = step.action == "move"  # giving way and unshielded brakes: on moves only
        effect = False  # a pick or drop the env has reported: only its way back is left
        for leg in motion.legs:
            dwelt = 0
            while self.ended is None:
                if self._make_room(str(step), not on_move) and reroute:
                    return "off-route", []
                x, y, yaw, speed = (
                    float(v[0]) for v in (env.state.x, env.state.y, env.state.yaw, env.state.speed)
                )
                to_end = math.hypot(leg.route[-1, 0] - x, leg.route[-1, 1] - y)
                if leg.stop and speed < 0.05 and to_end <= 0.3:
                    if dwelt >= leg.dwell_steps:
                        break
                    action, dwelt = int(Action.STOP), dwelt + 1
                elif not leg.stop and to_end <= leg.pass_radius:
                    break
                else:
                    action = track_action(
                        env.limits, (x, y, yaw, speed), leg.route, stop=leg.stop, turn=leg.turn
                    )
                turned = self._escape_turn(action, speed)
                action = self._give_way(turned) if on_move else turned
                brake = action != turned  # giving way brakes as the monitor does
                rho_now = self._tick_rho()
                # Holding still helps when the robot closes in, not when a person closes in on
                # a robot already stopped: then the tracker (and the shield) may move it away.
                cornered = speed < 0.05 and rho_now < self._rho_before
                # A move the shield has just refused while driving, with little margin left on
                # the present tick, brakes to a stop: the shield's substitute may keep the
                # robot going towards what it predicted.
                braking = (
                    self._vetoed is not None and speed >= 0.05 and rho_now < config.brake_margin
                )
                if (rho_now < 0 or braking) and held < hold_steps and not cornered:
                    if held == 0:
                        self.holds += 1
                        self._record("monitor_hold", action=str(step), rho=rho_now)
                    action, held, brake = int(Action.STOP), held + 1, True
                elif rho_now >= 0 and not braking:
                    held = 0
                self._step(action, brake=brake and on_move)
                taken += 1
                effect = effect or (not on_move and self._effect_done(step))
                if (reroute or effect) and self.ended is None:
                    here = env.robot_position()
                    trail.append((float(here[0]), float(here[1])))
                    off = float(np.min(np.hypot(*(leg.route - here).T))) > config.off_route_m
                    stuck = len(trail) > window and math.dist(trail[-window - 1], trail[-1]) < (
                        config.stuck_m
                    )
                    if off or stuck:
                        if effect:
                            return self._way_back_cut(step, "off route" if off else "stuck")
                        return "off-route", []
                if taken > budget:
                    if effect:
                        return self._way_back_cut(step, "step budget")
                    return "failed", self._failure_facts(step)
        if self.ended is not None:  # docking ended the episode: the last move is done
            return ("done" if self.env.mission_done else "failed"), []
        if not on_move and not self._effect_done(step):
            return "failed", self._failure_facts(step)
        return "done", []

    def _effect_done(self, step: PlanStep) -> bool:
        """Whether the env holds what the pick or drop ``step`` brings about: its box in the
        robot, or delivered. Whenever the env did it: a robot stopping within reach of the
        station during the wait before the approach (the shield may turn waiting into
        driving on) picks the box there."""
        return self.env.boxes.get(step.args[1]) == (
            "robot" if step.action == "pick" else "delivered"
        )

    def _way_back_cut(self, step: PlanStep, why: str) -> tuple[Literal["done"], list[str]]:
        """A pick or drop done whose way back to the waypoint was cut short (``why``)."""
        self._record("way_back_cut", action=str(step), reason=why)
        return "done", []

    def _give_way(self, action: int) -> int:
        """STOP instead of FORWARD for someone walking the same way: behind a walker within
        ``follow_gap_m`` ahead, or for a faster walker overtaking within it from behind or
        beside; and STOP instead of any drive or turn of a moving robot :meth:`_held_up_long`.

        A robot catching up with a slower walker in an aisle would otherwise follow at the
        formula's front clearance (0.6 m), inside the personal zone (1.2 m) for the whole
        aisle; a walker only a little faster than the robot takes a whole aisle to overtake it.
        The robot drops back instead (the walker keeps going, the robot coasts to a stop and
        drives on once the gap has opened), or lets the faster one by."""
        speed = float(self.env.state.speed[0])
        if action != int(Action.STOP) and speed >= 0.05 and self._held_up_long():
            return int(Action.STOP)
        if action != int(Action.FORWARD):
            return action
        offsets, distance, near, velocities, heading = self._around()
        ahead = offsets @ heading >= distance * math.cos(math.radians(30.0))
        along = velocities @ heading  # each person's speed the robot's way
        following = ahead & (along >= STANDING_SPEED)
        overtaken = ~ahead & (along > speed + STANDING_SPEED)
        if np.any(near & (following | overtaken)):
            return int(Action.STOP)
        return action

    def _around(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What the follow and give-way rules read: each person's offset from the robot, its
        distance, whether they are within ``follow_gap_m`` (surface to surface), their
        velocities, and the robot's heading."""
        people, velocities = self.env.human_states()
        here = self.env.robot_position()
        yaw = float(self.env.state.yaw[0])
        heading = np.array([math.cos(yaw), math.sin(yaw)])
        offsets = people - here
        distance = np.hypot(*offsets.T)
        near = distance - self.env.humans_radius - self.env.limits.radius < self.config.follow_gap_m
        return offsets, distance, near, velocities, heading

    def _kept_up_behind(self) -> bool:
        """Whether someone right behind the robot (within 30° of its back), within
        ``follow_gap_m``, walks its way about as fast as it drives (or faster); once someone
        has, a robot that has stopped stays followed while they stay there, not walking away
        (they wait behind it)."""
        speed = float(self.env.state.speed[0])
        if speed < 0.05 and not self._held_up:
            return False
        offsets, distance, near, velocities, heading = self._around()
        behind = offsets @ heading <= -distance * math.cos(math.radians(30.0))
        along = velocities @ heading
        return bool(np.any(near & behind & (along >= speed - STANDING_SPEED)))

    def _held_up_long(self) -> bool:
        """Whether someone has kept up right behind the moving robot for ``held_up_s``.

        A walker held up behind the robot walks at the robot's speed, not faster, so it is
        never seen overtaking; and a turn (which slows the robot) is what the shield vetoes
        with someone close behind, driving the robot on ahead of them instead (15 s at 0.75 m
        along the south cross aisle in M4 seed 0 at 12 pedestrians). The robot brakes and
        pulls aside (:meth:`_make_room`) to let them by: braking alone, it stood in their way
        while they waited behind it. Not at once: braking for someone who fell in behind it a
        moment ago had them walk into it (M4 seed 6)."""
        ticks = self.config.held_up_s / self.env.limits.step_s
        return bool(self.config.held_up_s) and self._held_up >= ticks

    def _escape_turn(self, action: int, speed: float) -> int:
        """Turn the other way round when the shield vetoed the tracker's turn on the spot.

        A robot stopped facing away from its route turns the shorter way, which may swing its
        front into a person beside it; the shield then vetoes the turn every tick and the two
        can stand there until the action's step budget runs out. After such a veto the robot
        turns the other way (a few degrees past the half turn the tracker agrees with it)."""
        turns = (int(Action.LEFT), int(Action.RIGHT))
        if action not in turns or speed >= 0.05:
            self._escape = None
            return action
        if self._vetoed in turns:
            self._escape = turns[1 - turns.index(self._vetoed)]
        return self._escape if self._escape is not None else action

    def _settle(self, step: PlanStep) -> None:
        """A move left off mid-edge: the symbolic state puts the robot at the nearer end."""
        _, a, b = step.args
        here = self.env.robot_position()
        self.state.at = min((a, b), key=lambda w: math.dist(here, WAYPOINTS[w]))

    def _failure_facts(self, step: PlanStep) -> list[str]:
        if step.action == "move":
            self._settle(step)
            _, a, b = step.args
            return [f"(route-blocked {a} {b})", f"(route-blocked {b} {a})"]
        return [f"(no-safe-approach {ROBOT} {step.args[2]})"]

    # ------------------------------------------------------------------ the report
    def _report(
        self, seed: int, reason: str, remaining: list[PlanStep], wall: float
    ) -> MissionReport:
        metrics = self.env.metrics()
        moves_done = sum(a.startswith("(move") for a in self.executed)
        moves_left = sum(s.action == "move" for s in remaining)
        completed = bool(metrics["success"])
        return MissionReport(
            mission=self.env.mission.name,
            seed=seed,
            pedestrians=len(self.env.humans_radius),
            success=completed and metrics["agent_collisions"] == 0,
            completed=completed,
            reason=reason or "interrupted",
            collisions=metrics["collisions"],
            agent_collisions=metrics["agent_collisions"],
            metrics=metrics,
            route_pct=100.0 * moves_done / max(1, moves_done + (0 if completed else moves_left)),
            replans=self.replans,
            failure_facts=self.added,
            executed=list(self.executed),
            monitor_holds=self.holds,
            measured_rho=self.measured_rho,
            shield_vetoes=self.vetoes,
            plan_wall_s=self.plan_wall,
            wall_s=wall,
            sim_time_s=self.now,
        )


def plan_metres(steps: Sequence[PlanStep]) -> float:
    """The roadmap length of a plan: its moves' edges, and to each station's spot and back."""
    metres = 0.0
    for step in steps:
        if step.action == "move":
            metres += math.dist(WAYPOINTS[step.args[1]], WAYPOINTS[step.args[2]])
        else:
            station = STATIONS[step.args[2]]
            metres += 2.0 * math.dist(WAYPOINTS[station.waypoint], station.spot)
    return metres


def _shortfall(slack: Sequence[tuple[str, float]]) -> float:
    """How far a plan's moves violate the formula, summed over the moves."""
    return sum(max(0.0, -rho) for _, rho in slack)


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None
