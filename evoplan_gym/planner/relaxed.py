"""Relaxed reachability (delete effects ignored): how the symbolic proposer reads D and P.

A relaxed plan from a state to some facts is the FF heuristic's plan: actions layered by the
first step at which their preconditions are reachable when nothing is ever deleted, extracted
backwards from the target facts (goal regression). Its length estimates how far a state is from
the goal, its first layer lists the actions that help now, and its achievers say which action
would make an unsatisfied precondition true. Nothing here knows a domain: it works on the bitsets
of :class:`~evoplan_gym.planner.grounding.GroundedTask`.
"""

from __future__ import annotations

import random
from collections.abc import Sequence

from evoplan_gym.planner.grounding import GroundedTask, iter_bits

__all__ = ["RelaxedPlanner"]


class RelaxedPlanner:
    """Relaxed plans and goal distances over one grounded task, with a per-state cache.

    Conditional effects become separate relaxed units whose precondition includes the effect's
    condition. A fact that some precondition or goal needs *false* gets a complement fact
    ("not f"), true where f is false and added by whatever deletes f, so negative
    preconditions and goals are reasoned about too, not ignored.
    """

    def __init__(self, task: GroundedTask) -> None:
        self.task = task
        negated = task.goal_neg
        for action in task.actions:
            negated |= action.pre_neg
            for effect in action.conditional:
                negated |= effect.pre_neg
        # fact bit -> its complement's bit, numbered after the task's own facts
        self._complement = {fact: task.n_facts + k for k, fact in enumerate(iter_bits(negated))}
        self._unit_action: list[int] = []
        self._unit_pre: list[int] = []
        self._unit_add: list[int] = []
        for action in task.actions:
            pre = action.pre_pos | self._negative(action.pre_neg)
            self._add_unit(action.index, pre, action.add | self._negative(action.delete))
            for effect in action.conditional:
                self._add_unit(
                    action.index,
                    pre | effect.pre_pos | self._negative(effect.pre_neg),
                    effect.add | self._negative(effect.delete),
                )
        # Units that cannot apply in any state reachable from the initial one are dropped
        # (sound for every state a plan can reach; IPC depot loses two thirds of its actions).
        reached, changed = self._lift(task.initial_state), True
        while changed:
            changed = False
            for pre, add in zip(self._unit_pre, self._unit_add, strict=True):
                if pre & reached == pre and add & ~reached:
                    reached |= add
                    changed = True
        keep = [u for u, pre in enumerate(self._unit_pre) if pre & reached == pre]
        self._unit_action = [self._unit_action[u] for u in keep]
        self._unit_pre = [self._unit_pre[u] for u in keep]
        self._unit_add = [self._unit_add[u] for u in keep]
        #: Ground actions that may apply somewhere reachable (the search's successor candidates).
        self.reachable_actions = sorted(set(self._unit_action))
        n_bits = task.n_facts + len(self._complement)
        self._unit_achievers: list[list[int]] = [[] for _ in range(n_bits)]
        for unit, add in enumerate(self._unit_add):
            for bit in iter_bits(add):
                self._unit_achievers[bit].append(unit)
        self._distance: dict[int, int] = {}
        # The same units as lists, for the counter-based evaluation in :meth:`evaluate`.
        self._unit_pre_facts = [list(iter_bits(pre)) for pre in self._unit_pre]
        self._unit_add_facts = [list(iter_bits(add)) for add in self._unit_add]
        self._units_needing: list[list[int]] = [[] for _ in range(n_bits)]
        for unit, facts in enumerate(self._unit_pre_facts):
            for fact in facts:
                self._units_needing[fact].append(unit)
        self._free_units = [u for u, facts in enumerate(self._unit_pre_facts) if not facts]
        self._goal_facts = list(iter_bits(task.goal_pos | self._negative(task.goal_neg)))

    def _negative(self, facts: int) -> int:
        """The complement bits of those of ``facts`` that have one."""
        mask = 0
        for fact in iter_bits(facts):
            complement = self._complement.get(fact)
            if complement is not None:
                mask |= 1 << complement
        return mask

    def _lift(self, state: int) -> int:
        """``state`` with the complement bit of every tracked fact it lacks."""
        for fact, complement in self._complement.items():
            if not state >> fact & 1:
                state |= 1 << complement
        return state

    def _add_unit(self, action: int, pre: int, add: int) -> None:
        if add:
            self._unit_action.append(action)
            self._unit_pre.append(pre)
            self._unit_add.append(add)

    def plan(
        self,
        state: int,
        targets: int,
        rng: random.Random | None = None,
        *,
        false_targets: int = 0,
    ) -> list[int] | None:
        """Action indices of a relaxed plan making ``targets`` true (and ``false_targets``
        false) from ``state``.

        Ordered by layer (actions applicable first come first); ``None`` if some target is
        unreachable even relaxed. ``rng`` breaks ties between equally cheap achievers, so
        repeated calls can propose different plans.
        """
        pre, add = self._unit_pre, self._unit_add
        state = self._lift(state)
        targets |= self._negative(false_targets)
        reached = state
        cumulative = [state]
        layers: list[list[int]] = []
        remaining = list(range(len(pre)))
        while targets & ~reached:
            applicable: list[int] = []
            rest: list[int] = []
            new = 0
            for unit in remaining:
                if pre[unit] & reached == pre[unit]:
                    applicable.append(unit)
                    new |= add[unit]
                else:
                    rest.append(unit)
            new &= ~reached
            if not new:
                return None
            reached |= new
            layers.append(applicable)
            cumulative.append(reached)
            remaining = rest
        return self._extract(state, targets, cumulative, layers, rng)

    def _extract(
        self,
        state: int,
        targets: int,
        cumulative: Sequence[int],
        layers: Sequence[list[int]],
        rng: random.Random | None,
    ) -> list[int]:
        """Goal regression through the layers: one cheapest achiever per open subgoal."""
        levels: dict[int, int] = {}

        def level(fact: int) -> int:
            found = levels.get(fact)
            if found is None:
                bit = 1 << fact
                found = next(i for i, mask in enumerate(cumulative) if mask & bit)
                levels[fact] = found
            return found

        unit_level = {unit: i for i, layer in enumerate(layers) for unit in layer}
        open_goals: list[set[int]] = [set() for _ in cumulative]
        for fact in iter_bits(targets & ~state):
            open_goals[level(fact)].add(fact)
        achieved = [0] * len(cumulative)
        chosen: list[list[int]] = [[] for _ in layers]
        for i in range(len(layers), 0, -1):
            for fact in sorted(open_goals[i]):
                if achieved[i] >> fact & 1:
                    continue
                candidates = [u for u in self._unit_achievers[fact] if unit_level.get(u) == i - 1]
                costs = [sum(level(p) for p in iter_bits(self._unit_pre[u])) for u in candidates]
                best = min(costs)
                ties = [u for u, c in zip(candidates, costs, strict=True) if c == best]
                unit = (
                    ties[rng.randrange(len(ties))] if rng is not None and len(ties) > 1 else ties[0]
                )
                chosen[i - 1].append(unit)
                achieved[i] |= self._unit_add[unit]
                achieved[i - 1] |= self._unit_add[unit]
                for p in iter_bits(self._unit_pre[unit] & ~state):
                    open_goals[level(p)].add(p)
        plan: list[int] = []
        for layer in chosen:
            for unit in layer:
                action = self._unit_action[unit]
                if action not in plan:
                    plan.append(action)
        return plan

    def evaluate(self, state: int) -> tuple[float, list[int]]:
        """The FF heuristic and FF's helpful actions in ``state``, for heuristic search.

        The relaxed planning graph is built with precondition counters (each unit is touched
        once per fact it needs, not once per layer), then a relaxed plan is read back from
        each fact's first achiever. Returns (relaxed-plan length or ``inf``, the actions
        applicable in ``state`` that add a fact the relaxed plan needs at its first layer).
        """
        lifted = self._lift(state)
        level: dict[int, int] = {fact: 0 for fact in iter_bits(lifted)}
        supporter: dict[int, int] = {}
        counter = [len(facts) for facts in self._unit_pre_facts]
        goals = self._goal_facts
        frontier = list(level)
        ready = list(self._free_units)
        first_layer: set[int] = set()
        depth = 0
        while any(g not in level for g in goals):
            for fact in frontier:
                for unit in self._units_needing[fact]:
                    counter[unit] -= 1
                    if counter[unit] == 0:
                        ready.append(unit)
            if depth == 0:
                first_layer = set(ready)
            frontier = []
            depth += 1
            for unit in ready:
                for fact in self._unit_add_facts[unit]:
                    if fact not in level:
                        level[fact] = depth
                        supporter[fact] = unit
                        frontier.append(fact)
            if not frontier:
                return float("inf"), []
            ready = []
        chosen: set[int] = set()
        pending = [g for g in goals if level[g] > 0]
        marked = set(pending)
        while pending:
            unit = supporter[pending.pop()]
            if unit in chosen:
                continue
            chosen.add(unit)
            for fact in self._unit_pre_facts[unit]:
                if level[fact] > 0 and fact not in marked:
                    marked.add(fact)
                    pending.append(fact)
        helpful = {
            self._unit_action[unit]
            for fact in marked
            if level[fact] == 1
            for unit in self._unit_achievers[fact]
            if unit in first_layer
        }
        return float(len({self._unit_action[u] for u in chosen})), sorted(helpful)

    def distance(self, state: int) -> float:
        """Relaxed-plan length from ``state`` to the task's goal (``inf`` if unreachable)."""
        cached = self._distance.get(state)
        if cached is None:
            plan = self.plan(state, self.task.goal_pos, false_targets=self.task.goal_neg)
            cached = -1 if plan is None else len(plan)
            self._distance[state] = cached
        return float("inf") if cached < 0 else float(cached)
