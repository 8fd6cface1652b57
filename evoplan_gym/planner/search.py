"""Bounded heuristic search over the grounded task: the symbolic proposer's strongest edit.

Greedy best-first search with the FF heuristic, lazily evaluated, with helpful actions kept
in a second, preferred queue (the scheme of Fast Downward's ``lama-first``, without
landmarks). It is bounded by a number of expanded states, so a call costs what the loop
allows; when the bound is hit it returns the path to the closest state it saw, which the
loop can keep as a longer validated prefix. Search from the initial state that empties both
queues without reaching the goal proves the task unsolvable (pruning only states whose
relaxed goal distance is infinite, which no plan can pass through).
"""

from __future__ import annotations

import heapq
import random
import time
from collections.abc import Sequence
from dataclasses import dataclass

from evoplan_gym.planner.grounding import GroundedTask
from evoplan_gym.planner.relaxed import RelaxedPlanner

__all__ = ["SearchResult", "applicable_actions", "greedy_search", "hill_climb"]

#: Pops taken from the preferred queue after each heuristic improvement (Fast Downward's boost).
_BOOST = 1000


@dataclass(frozen=True)
class SearchResult:
    """What a bounded search found.

    :param path: action indices from the start to the goal (``reached``), else to the state
        with the least heuristic value seen.
    :param reached: the path ends in a goal state.
    :param exhausted: every state reachable from the start (without relaxed dead ends) was
        expanded and none is a goal: no plan continues from the start.
    :param expanded: states expanded.
    """

    path: tuple[int, ...]
    reached: bool
    exhausted: bool
    expanded: int


def applicable_actions(
    task: GroundedTask, state: int, candidates: Sequence[int] | None = None
) -> list[int]:
    """Indices of the ground actions (of ``candidates``, default all) applicable in ``state``."""
    actions = task.actions
    indices = range(len(actions)) if candidates is None else candidates
    return [
        i
        for i in indices
        if state & actions[i].pre_pos == actions[i].pre_pos and not state & actions[i].pre_neg
    ]


def greedy_search(
    task: GroundedTask,
    relaxed: RelaxedPlanner,
    start: int,
    *,
    max_expansions: int,
    rng: random.Random | None = None,
    deadline: float | None = None,
) -> SearchResult:
    """Lazy greedy best-first search from ``start`` to the task's goal (see the module doc).

    :param rng: shuffles the order successors are queued in, so repeated calls explore
        differently; ``None`` keeps the action order.
    :param deadline: a ``time.perf_counter()`` value past which the search stops as if its
        expansion bound were hit.
    """
    parents: dict[int, tuple[int, int] | None] = {}
    preferred: list[tuple[float, int, int, int, int]] = []
    regular: list[tuple[float, int, int, int, int]] = []
    tick = 0
    heapq.heappush(regular, (0.0, tick, start, -1, -1))
    best_state, best_h = start, float("inf")
    expanded = 0
    turn = boost = 0
    while preferred or regular:
        if expanded >= max_expansions or (deadline is not None and time.perf_counter() > deadline):
            return SearchResult(_path(parents, best_state), False, False, expanded)
        turn += 1
        boost -= 1
        queue = preferred if preferred and (boost > 0 or turn % 2 or not regular) else regular
        _, _, state, parent, action = heapq.heappop(queue)
        if state in parents:
            continue
        parents[state] = None if parent < 0 else (parent, action)
        if task.is_goal(state):
            return SearchResult(_path(parents, state), True, False, expanded)
        h, helpful = relaxed.evaluate(state)
        if h == float("inf"):
            continue  # a relaxed dead end: no plan passes through it
        expanded += 1
        if h < best_h:
            best_state, best_h, boost = state, h, _BOOST
        successors = applicable_actions(task, state, relaxed.reachable_actions)
        if rng is not None:
            rng.shuffle(successors)
        good = set(helpful)
        for index in successors:
            child = task.apply(state, task.actions[index])
            if child in parents:
                continue
            tick += 1
            entry = (h, tick, child, state, index)
            heapq.heappush(regular, entry)
            if index in good:
                heapq.heappush(preferred, entry)
    return SearchResult(_path(parents, best_state), False, True, expanded)


def hill_climb(
    task: GroundedTask,
    relaxed: RelaxedPlanner,
    start: int,
    *,
    max_evaluations: int,
    deadline: float | None = None,
) -> SearchResult:
    """FF's enforced hill-climbing: breadth-first over helpful actions to a strictly better state.

    Fast and incomplete: it stops at a dead end or a plateau its budget cannot cross, and then
    returns the path to the best state it committed to (``exhausted`` is never set).
    """
    h, helpful = relaxed.evaluate(start)
    path: list[int] = []
    state, evaluations = start, 1
    while h > 0 and h != float("inf"):
        frontier: list[tuple[int, list[int], tuple[int, ...]]] = [(state, helpful, ())]
        seen = {state}
        improved: tuple[int, float, list[int], tuple[int, ...]] | None = None
        while frontier and improved is None:
            layer = []
            for parent, actions, steps in frontier:
                for index in actions:
                    child = task.apply(parent, task.actions[index])
                    if child in seen:
                        continue
                    seen.add(child)
                    if evaluations >= max_evaluations or (
                        deadline is not None and time.perf_counter() > deadline
                    ):
                        return SearchResult(tuple(path), False, False, evaluations)
                    evaluations += 1
                    child_h, child_helpful = relaxed.evaluate(child)
                    if child_h == float("inf"):
                        continue
                    if child_h < h:
                        improved = (child, child_h, child_helpful, (*steps, index))
                        break
                    layer.append((child, child_helpful, (*steps, index)))
                if improved is not None:
                    break
            frontier = layer
        if improved is None:
            return SearchResult(tuple(path), False, False, evaluations)
        state, h, helpful, steps = improved
        path += steps
    return SearchResult(tuple(path), h == 0 and task.is_goal(state), False, evaluations)


def _path(parents: dict[int, tuple[int, int] | None], state: int) -> tuple[int, ...]:
    steps: list[int] = []
    link = parents.get(state)
    while link is not None:
        state, action = link
        steps.append(action)
        link = parents[state]
    return tuple(reversed(steps))
