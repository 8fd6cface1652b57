"""Cheap proofs that a task has no plan, so the planner can say "unsolvable" and why.

Tried in order of cost, each sound (a reason is returned only when no plan exists):

1. **relaxed reachability**: a goal fact that no action adds and the initial state lacks, or
   that stays unreachable even when delete effects are ignored;
2. **h² mutexes** (Haslum and Geffner): pairs of facts reachable together, over-approximated
   to a fixpoint; a goal pair outside that set, such as ``(holding a)`` with ``(handempty)``
   or ``(on a b)`` with ``(on b a)``, can never hold at once. Run on tasks without conditional
   effects and below a size cap (negative preconditions are ignored, which keeps it sound);
3. **exhaustive search** of a small state space: greedy search from the initial state that
   runs out of states (relaxed dead ends pruned) without meeting the goal.

Whatever is not proven within the budgets is left to the planner (``None``).
"""

from __future__ import annotations

import time

from evoplan_gym.planner.grounding import GroundedTask, iter_bits
from evoplan_gym.planner.relaxed import RelaxedPlanner
from evoplan_gym.planner.search import greedy_search

__all__ = ["prove_unsolvable"]

#: h² is skipped above this many (ground action, fact) pairs: its fixpoint costs about that.
_H2_MAX_WORK = 3_000_000


def prove_unsolvable(
    task: GroundedTask,
    relaxed: RelaxedPlanner | None = None,
    *,
    max_states: int = 20_000,
    time_limit_s: float = 2.0,
) -> str | None:
    """The reason ``task`` has no plan, or ``None`` when none was proven within the budgets.

    :param max_states: most states the exhaustive search may expand.
    :param time_limit_s: budget of the h² fixpoint and of the search, each.
    """
    relaxed = relaxed or RelaxedPlanner(task)
    state = task.initial_state
    for fact in iter_bits(task.goal_pos & ~state):
        if not task.achievers[fact]:
            return f"goal fact {task.fact_names[fact]} is false initially and no action adds it"
    if relaxed.distance(state) == float("inf"):
        return "the goal is unreachable even ignoring delete effects (relaxed reachability)"
    if task.goal_pos.bit_count() > 1:
        pair = _h2_goal_mutex(task, time.perf_counter() + time_limit_s)
        if pair is not None:
            a, b = (task.fact_names[f] for f in pair)
            return f"goal facts {a} and {b} can never hold together (h² mutex)"
    found = greedy_search(
        task,
        relaxed,
        state,
        max_expansions=max_states,
        deadline=time.perf_counter() + time_limit_s,
    )
    if found.exhausted:
        return (
            f"exhaustive search: all {found.expanded} states reachable from the initial state "
            "(relaxed dead ends pruned) miss the goal"
        )
    return None


def _h2_goal_mutex(task: GroundedTask, deadline: float) -> tuple[int, int] | None:
    """Two positive goal facts that are h²-unreachable together, or ``None`` (also when the
    task is too large, has conditional effects or the deadline passes)."""
    actions = [a for a in task.actions if a.index >= 0]
    if any(a.conditional for a in actions) or len(actions) * task.n_facts > _H2_MAX_WORK:
        return None
    reached = task.initial_state
    # together[f]: facts reachable together with f (f itself included once f is reachable)
    together = [0] * task.n_facts
    for fact in iter_bits(reached):
        together[fact] = reached
    changed = True
    while changed:
        changed = False
        if time.perf_counter() > deadline:
            return None
        for action in actions:
            pre = action.pre_pos
            if pre & reached != pre:
                continue
            # facts that can hold with all of pre at once; pre itself must be pairwise so
            compatible = reached
            for fact in iter_bits(pre):
                compatible &= together[fact]
            if compatible & pre != pre:
                continue
            kept = compatible & ~action.delete
            for fact in iter_bits(action.add):
                grown = together[fact] | action.add | kept
                if grown != together[fact]:
                    together[fact] = grown
                    changed = True
            if action.add & ~reached:
                reached |= action.add
                changed = True
            for fact in iter_bits(kept & ~action.add):
                grown = together[fact] | action.add
                if grown != together[fact]:
                    together[fact] = grown
                    changed = True
    goals = list(iter_bits(task.goal_pos))
    for i, a in enumerate(goals):
        for b in goals[i + 1 :]:
            if not (together[a] >> b & 1 or together[b] >> a & 1):
                return a, b
    return None
