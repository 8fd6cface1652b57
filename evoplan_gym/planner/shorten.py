"""Plan post-optimisation: make a valid plan shorter, re-validating every edit.

Three edits, repeated until none applies (or the time budget runs out):

* **cycles**: a stretch of steps that returns to a state the plan already visited is cut;
* **action elimination** (Nakhost and Müller's greedy variant): drop one step, then every later
  step that no longer applies; keep the result if it still reaches the goal. This removes
  cancelling pairs such as ``(unstack a e) (put-down a) ... (pick-up a) (stack a e)`` and
  actions whose effects nothing uses;
* **shortcuts**: a stretch of ``k`` steps is replaced by fewer steps that reach the same state,
  found by breadth-first search of depth ``< k`` from where the stretch starts.

Each candidate is checked on the grounded task and then by ``accept`` (the whole verification
cascade, so an STL stage can veto a shorter plan), and only accepted edits are kept.

:func:`improve_plan` keeps going within a time budget once those edits run out: it restarts a
bounded, randomised greedy search from a random step of the plan and keeps any shorter
completion (then shortens that again), so a longer budget buys a shorter plan.
"""

from __future__ import annotations

import random
import time
from collections.abc import Callable, Sequence

from evoplan_gym.planner.grounding import GroundAction, GroundedTask
from evoplan_gym.planner.relaxed import RelaxedPlanner
from evoplan_gym.planner.search import applicable_actions, greedy_search

__all__ = ["improve_plan", "shorten_plan"]

Accept = Callable[[Sequence[GroundAction]], bool]


def shorten_plan(
    task: GroundedTask,
    plan: Sequence[GroundAction],
    *,
    accept: Accept | None = None,
    time_limit_s: float = 1.0,
    max_shortcut_depth: int = 2,
) -> tuple[list[GroundAction], list[str]]:
    """A shorter valid plan than ``plan`` (itself when none is found), and the edits made.

    :param accept: a final check of each shorter candidate (default: accept every plan that
        is valid on ``task``).
    :param time_limit_s: stop editing after this many seconds.
    :param max_shortcut_depth: longest replacement the shortcut search tries.
    """
    deadline = time.perf_counter() + time_limit_s
    current = list(plan)
    edits: list[str] = []

    def take(candidate: list[GroundAction], edit: str) -> bool:
        nonlocal current
        if len(candidate) >= len(current) or not _reaches_goal(task, candidate):
            return False
        if accept is not None and not accept(candidate):
            return False
        current = candidate
        edits.append(edit)
        return True

    changed = True
    while changed and time.perf_counter() < deadline:
        changed = False
        cycle = _cycle(task, current)
        if cycle is not None:
            start, end = cycle
            changed = take(current[:start] + current[end:], f"cut cycle: steps {start + 1}-{end}")
            if changed:
                continue
        for index in range(len(current)):
            if time.perf_counter() > deadline:
                break
            candidate, dropped = _eliminate(task, current, index)
            if candidate is not None and take(
                candidate, f"eliminate step {index + 1} and {dropped - 1} step(s) that needed it"
            ):
                changed = True
                break
        if changed:
            continue
        changed = _shortcut(task, current, take, max_shortcut_depth, deadline)
    return current, edits


def improve_plan(
    task: GroundedTask,
    plan: Sequence[GroundAction],
    *,
    accept: Accept | None = None,
    time_limit_s: float = 1.0,
    max_rounds: int | None = None,
    seed: int = 0,
    relaxed: RelaxedPlanner | None = None,
) -> tuple[list[GroundAction], list[str]]:
    """Anytime improvement of a valid plan: :func:`shorten_plan`, then search restarts.

    :param max_rounds: stop after this many restarts (with ``time_limit_s``, whichever is
        first; a round limit alone makes the result independent of machine speed).
    :param seed: seeds where restarts cut the plan and the searches' tie-breaking.
    """
    deadline = time.perf_counter() + time_limit_s
    current, edits = shorten_plan(task, plan, accept=accept, time_limit_s=time_limit_s)
    relaxed = relaxed or RelaxedPlanner(task)
    rng = random.Random(seed)
    rounds = 0
    while (
        current and time.perf_counter() < deadline and (max_rounds is None or rounds < max_rounds)
    ):
        rounds += 1
        cut = rng.randrange(len(current))
        found = greedy_search(task, relaxed, _states(task, current[:cut])[-1], max_expansions=300,
                              rng=rng, deadline=deadline)  # fmt: skip
        if not found.reached or cut + len(found.path) >= len(current):
            continue
        candidate = current[:cut] + [task.actions[i] for i in found.path]
        if accept is not None and not accept(candidate):
            continue
        left = max(deadline - time.perf_counter(), 0.0)
        candidate, more = shorten_plan(task, candidate, accept=accept, time_limit_s=left)
        edits.append(f"restart search after step {cut}: {len(current)} -> {len(candidate)} steps")
        current = candidate
        edits += more
    return current, edits


def _states(task: GroundedTask, plan: Sequence[GroundAction]) -> list[int]:
    states = [task.initial_state]
    for action in plan:
        states.append(task.apply(states[-1], action))
    return states


def _reaches_goal(task: GroundedTask, plan: Sequence[GroundAction]) -> bool:
    state = task.initial_state
    for action in plan:
        if not task.applicable(state, action):
            return False
        state = task.apply(state, action)
    return task.is_goal(state)


def _cycle(task: GroundedTask, plan: Sequence[GroundAction]) -> tuple[int, int] | None:
    """The longest stretch ``plan[i:j]`` with equal states before and after it."""
    first: dict[int, int] = {}
    best: tuple[int, int] | None = None
    for j, state in enumerate(_states(task, plan)):
        i = first.setdefault(state, j)
        if i < j and (best is None or j - i > best[1] - best[0]):
            best = (i, j)
    return best


def _eliminate(
    task: GroundedTask, plan: Sequence[GroundAction], index: int
) -> tuple[list[GroundAction] | None, int]:
    """Drop ``plan[index]`` and every later step that then fails; None if the goal is lost."""
    state = task.initial_state
    kept: list[GroundAction] = []
    dropped = 0
    for position, action in enumerate(plan):
        if position == index or not task.applicable(state, action):
            dropped += 1
            continue
        kept.append(action)
        state = task.apply(state, action)
    return (kept if task.is_goal(state) else None), dropped


def _shortcut(
    task: GroundedTask,
    plan: list[GroundAction],
    take: Callable[[list[GroundAction], str], bool],
    max_depth: int,
    deadline: float,
) -> bool:
    """Replace the longest stretch reachable by a shorter path of at most ``max_depth`` steps."""
    states = _states(task, plan)
    last_index = {state: j for j, state in enumerate(states)}
    for i, state in enumerate(states):
        if time.perf_counter() > deadline:
            return False
        frontier: list[tuple[int, tuple[int, ...]]] = [(state, ())]
        for depth in range(1, max_depth + 1):
            layer = []
            for parent, path in frontier:
                for index in applicable_actions(task, parent):
                    child = task.apply(parent, task.actions[index])
                    layer.append((child, (*path, index)))
                    j = last_index.get(child, -1)
                    if j - i > depth:
                        steps = [task.actions[k] for k in (*path, index)]
                        candidate = plan[:i] + steps + plan[j:]
                        if take(candidate, f"shortcut steps {i + 1}-{j} by {depth} step(s)"):
                            return True
            frontier = layer
    return False
