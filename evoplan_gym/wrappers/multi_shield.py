"""Shields for several robots (``multi_crowdnav_v0``): independent, and a priority joint shield.

Two robots shielded independently can still swerve into the same gap: each one's predictor
assumes the other keeps its velocity. :class:`PriorityShield` decides robot by robot in a
priority order (``order="fixed"``: ``robot_0`` first; ``"rotating"``: the first place moves on
by one robot every step, so no robot always yields). Each robot's proposed action is filtered
against the formula with the higher-priority robots predicted under the plans already chosen
for them (the plan ``info["shield"]["plan"]`` of their decision), and the lower-priority ones at
constant velocity; with ``rounds=2`` every robot then decides once more in the same order,
knowing every other robot's latest plan (so a higher-priority robot also plans around where the
lower ones chose to go, e.g. one that stops in its path). :class:`IndependentShields` is the
baseline: every robot's decision predicts every other robot at constant velocity.

Every decision is :meth:`~evoplan_gym.wrappers.shield.ShieldWrapper.decide` of one
:class:`~evoplan_gym.wrappers.shield.ShieldWrapper` per robot, built on a single-agent view of
that robot (its :meth:`~evoplan_gym.envs.multi_crowdnav.env.MultiCrowdNavEnv.predict_signals`),
so the veto rule, the substitute, the gate, the clause handling and the faults are the
single-agent shield's, and ``infos[agent]["shield"]`` is its report (plus ``rank``, the robot's
place in this step's order; and ``vetoes``, ``veto_rate``, ``faults`` at the agent's end).

Example::

    from evoplan_gym.envs import multi_crowdnav_v0
    from evoplan_gym.wrappers.multi_shield import PriorityShield

    env = PriorityShield.from_config(
        multi_crowdnav_v0.parallel_env(config={"num_humans": 20}),
        "configs/shield/multi_crowdnav.yaml",
    )
    observations, infos = env.reset(seed=0)
    observations, rewards, terminations, truncations, infos = env.step(
        {agent: 1 for agent in env.agents}
    )
    infos["robot_1"]["shield"]["executed"]
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np

from evoplan_gym.envs.multi_crowdnav.env import ROBOT_SIGNALS, MultiCrowdNavEnv
from evoplan_gym.extras import require
from evoplan_gym.stl import Formula
from evoplan_gym.wrappers.shield import ShieldDecision, ShieldWrapper

# At the top, as extras.py has it for glue useless without its extra: a clear error naming it.
BaseParallelWrapper = require(
    "pettingzoo.utils", "multiagent", "the multi-robot shields"
).BaseParallelWrapper

__all__ = ["IndependentShields", "MultiShield", "PriorityShield"]

#: ``"fixed"``: ``robot_0`` decides first, always; ``"rotating"``: the first place rotates.
Order = Literal["fixed", "rotating"]


class _AgentView(gym.Env[np.ndarray, np.int64]):
    """One robot of a :class:`MultiCrowdNavEnv` as a single-agent SignalPredictor env: what a
    :class:`ShieldWrapper` decides on. ``plans`` are the other robots' known plans."""

    def __init__(self, env: MultiCrowdNavEnv, agent: str) -> None:
        self.multi, self.agent = env, agent
        self.action_space = env.action_space(agent)
        self.observation_space = env.observation_space(agent)
        self.signal_names = env.signal_names
        self.safe_action = env.safe_action
        self.plans: dict[str, Sequence[int]] = {}
        self.cautious = False
        self.reactive = False

    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        out = self.multi.predict_signals(self.agent, actions, self.plans, self.reactive)
        if self.plans and self.cautious:  # the worse of the plans and constant velocity
            blind = self.multi.predict_signals(self.agent, actions, reactive=self.reactive)
            for name in ROBOT_SIGNALS:
                out[name] = np.minimum(out[name], blind[name])
        return out


def _multi_env(env: Any) -> MultiCrowdNavEnv:
    base = getattr(env, "unwrapped", env)
    if not isinstance(base, MultiCrowdNavEnv):
        raise TypeError(f"needs a multi_crowdnav_v0 parallel env, got {type(base).__name__}")
    return base


class MultiShield(BaseParallelWrapper):  # type: ignore[valid-type, misc]
    """One :class:`ShieldWrapper` decision per robot each step; subclasses choose what each
    robot's prediction knows of the others (see the module docstring).

    :param env: a ``multi_crowdnav_v0`` parallel env (possibly wrapped).
    :param formula: a Formula, its text or an ``.stl`` path (``configs/formulas/
        multi_crowdnav.stl`` adds the robot-robot floors to paper_scand).
    :param order: ``"fixed"`` or ``"rotating"`` priority order (the priority shield's).
    :param cautious: the priority shield predicts each higher-priority robot both under its
        plan and at constant velocity and takes the worse robot-robot signals (its plan is only
        this step's commitment: it decides again next step).
    :param rounds: decisions per robot each step (the priority shield's): round 1 knows the
        plans chosen before it this step, each later round every other robot's latest plan;
        the last round's decision is executed.
    :param reactive: each robot's prediction moves the humans by the crowd's social force,
        reacting to the other robots where the prediction puts them (under the priority
        shield: the known plans; see ``MultiCrowdNavEnv.predict_signals``), instead of at
        constant velocity.
    :param shield_kwargs: :class:`ShieldWrapper`'s keyword arguments (``horizon``,
        ``imminence``, ``beam_width``, ``decision``, ``scales``, ``margin``, ``on_fault``, ...).
    """

    #: Whether a robot's prediction sees the plans chosen before it this step.
    joint: ClassVar[bool] = False

    def __init__(
        self,
        env: Any,
        formula: Formula | str | os.PathLike[str],
        *,
        order: Order = "fixed",
        cautious: bool = False,
        rounds: int = 1,
        reactive: bool = False,
        **shield_kwargs: Any,
    ) -> None:
        self._setup(env, order, cautious, rounds, reactive)
        self.shields = {
            agent: ShieldWrapper(view, formula, **shield_kwargs)
            for agent, view in self._views.items()
        }

    def _setup(self, env: Any, order: Order, cautious: bool, rounds: int, reactive: bool) -> None:
        BaseParallelWrapper.__init__(self, env)
        if order not in ("fixed", "rotating"):
            raise ValueError(f"order must be 'fixed' or 'rotating', got {order!r}")
        if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 1:
            raise ValueError(f"rounds must be an int >= 1, got {rounds!r}")
        if rounds > 1 and not self.joint:
            raise ValueError(
                "rounds > 1 needs the priority shield (independent shields ignore plans)"
            )
        self.order: Order = order
        self.rounds = rounds
        self.base = _multi_env(env)
        self._views = {agent: _AgentView(self.base, agent) for agent in self.base.possible_agents}
        for view in self._views.values():
            view.cautious, view.reactive = cautious, bool(reactive)
        self._counts: dict[str, list[int]] = {}
        self._steps = 0

    @classmethod
    def from_config(
        cls,
        env: Any,
        path: str | os.PathLike[str],
        *,
        profile: str = "default",
        order: Order = "fixed",
        cautious: bool = False,
        rounds: int = 1,
        reactive: bool = False,
        **overrides: Any,
    ) -> MultiShield:
        """The shields a ``configs/shield/*.yaml`` file describes (as
        :meth:`ShieldWrapper.from_config` reads it), with gate ``profile``."""
        shield = cls.__new__(cls)
        shield._setup(env, order, cautious, rounds, reactive)
        shield.shields = {
            agent: ShieldWrapper.from_config(view, path, profile=profile, **overrides)
            for agent, view in shield._views.items()
        }
        return shield

    def priority(self) -> list[str]:
        """This step's order of the running agents, first decides first."""
        agents = self.base.possible_agents
        shift = self._steps % len(agents) if self.order == "rotating" else 0
        ranked = agents[shift:] + agents[:shift]
        running = set(self.base.agents)
        return [agent for agent in ranked if agent in running]

    def decide(self, actions: Mapping[str, Any]) -> dict[str, ShieldDecision]:
        """Every running robot's decision for the proposed ``actions``, in priority order.

        Pure, as :meth:`ShieldWrapper.decide`: nothing of the env changes.
        """
        order = self.priority()
        missing = [agent for agent in order if agent not in actions]
        if missing:
            raise ValueError(f"step: no action for live agent {missing[0]!r}")
        plans: dict[str, Sequence[int]] = {}
        decisions = {}
        for _ in range(self.rounds):
            for agent in order:
                view = self._views[agent]
                view.plans = {a: p for a, p in plans.items() if a != agent} if self.joint else {}
                decision = self.shields[agent].decide(actions[agent])
                decisions[agent] = decision
                plans[agent] = decision.plan
        return decisions

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
        observations, infos = self.env.reset(seed=seed, options=options)
        self._counts = {agent: [0, 0, 0] for agent in self.base.possible_agents}
        self._steps = 0
        return observations, infos

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, Any],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Execute each robot's decided action; add ``infos[agent]["shield"]``."""
        order = self.priority()
        decisions = self.decide(actions)
        executed = {agent: np.int64(d.executed) for agent, d in decisions.items()}
        observations, rewards, terminations, truncations, infos = self.env.step(executed)
        self._steps += 1
        for rank, agent in enumerate(order):
            decision = decisions[agent]
            counts = self._counts[agent]
            counts[0] += 1
            counts[1] += decision.vetoed
            counts[2] += decision.fault is not None
            report = {**decision.as_info(), "rank": rank}
            if terminations[agent] or truncations[agent]:
                report.update(vetoes=counts[1], veto_rate=counts[1] / counts[0], faults=counts[2])
            infos[agent] = {**infos[agent], "shield": report}
        return observations, rewards, terminations, truncations, infos


class IndependentShields(MultiShield):
    """The baseline: each robot shielded on its own, the others predicted at constant velocity."""

    joint = False


class PriorityShield(MultiShield):
    """The priority joint shield: each robot's prediction follows the plans chosen for the
    robots before it this step (``order``: ``"fixed"`` or ``"rotating"``)."""

    joint = True
