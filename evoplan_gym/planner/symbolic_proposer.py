"""The offline proposer: feedback-driven plan edits read from the domain's action model.

Given a parent plan and its cascade feedback, it makes one to a few of these edits, each logged
as a line of text (only the last one searches, and only within a bound):

* **insert achiever**: the first failing step lacks a precondition; insert, just before it, an
  action that is applicable there and makes the missing fact true, preferring one that deletes
  nothing the failing step or the rest of the plan still needs (if none is applicable yet, the
  first action of a relaxed plan towards the missing facts);
* **repair binding**: replace the failing step by the same action with other objects, keeping as
  many of its arguments as possible, so that it applies;
* **drop action**: delete the failing step; or, anywhere in the validated prefix, a stretch of
  redundant actions that returns to a state already visited;
* **extend toward the goal**: append a relaxed plan (goal regression) from the final state to the
  unmet goal facts: the next round of feedback says where it breaks;
* **resample suffix**: cut the plan at a random step and append a fresh relaxed plan from there;
* **search suffix**: from the state after the validated prefix (or the failing step), FF's
  enforced hill-climbing and then greedy best-first search (:mod:`~evoplan_gym.planner.search`,
  FF heuristic with helpful actions), both bounded, replace the rest of the plan by the path to
  the goal, or to the closest state reached; the bound doubles each time a search falls short,
  so hard tasks get longer searches only when cheaper edits keep failing.

All of it comes from the grounded task (D and P); no action or predicate name is special.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import dataclass

from evoplan_gym.planner.cascade import CascadeResult
from evoplan_gym.planner.grounding import GroundAction, GroundedTask, iter_bits
from evoplan_gym.planner.pddl import PlanStep
from evoplan_gym.planner.proposer import Proposal
from evoplan_gym.planner.relaxed import RelaxedPlanner
from evoplan_gym.planner.search import greedy_search, hill_climb
from evoplan_gym.planner.validator import PlanResolutionError, resolve_steps, validate

__all__ = ["SymbolicProposer", "SymbolicProposerConfig"]


@dataclass(frozen=True)
class SymbolicProposerConfig:
    """Edit mix of the symbolic proposer.

    :param max_edits: most edits per child; each child makes 1..max_edits, re-checking its
        own plan between edits so every edit answers fresh feedback.
    :param p_insert: weight of inserting an achiever for a failing step.
    :param p_rebind: weight of repairing the failing step's object binding.
    :param p_drop: weight of dropping the failing step.
    :param p_resample: weight of resampling the suffix (after a failure, or with a valid prefix).
    :param p_search: weight of the search-suffix edit (after a failure, or with an executable
        plan that misses the goal); 0 leaves the proposer to local edits only.
    :param search_expansions: states the first search may expand; doubled after each search
        that falls short, up to 64 times this.
    """

    max_edits: int = 4
    p_insert: float = 0.55
    p_rebind: float = 0.2
    p_drop: float = 0.1
    p_resample: float = 0.15
    p_search: float = 0.15
    search_expansions: int = 500

    def __post_init__(self) -> None:
        if self.max_edits < 1:
            raise ValueError(
                f"SymbolicProposerConfig: max_edits must be >= 1, got {self.max_edits}"
            )
        if self.search_expansions < 1:
            raise ValueError(
                "SymbolicProposerConfig: search_expansions must be >= 1, "
                f"got {self.search_expansions}"
            )
        weights = (self.p_insert, self.p_rebind, self.p_drop, self.p_resample, self.p_search)
        if min(weights) < 0 or sum(weights) <= 0:
            raise ValueError(
                f"SymbolicProposerConfig: edit weights must be >= 0, not all 0: {weights}"
            )


class SymbolicProposer:
    """Feedback-driven edits over one grounded task (see the module docstring).

    :param task: the grounded problem.
    :param seed: seeds the choice among equally good edits; same seed, same children.
    :param relaxed: a shared relaxed planner (its distance cache is reused), else one is built.
    """

    def __init__(
        self,
        task: GroundedTask,
        *,
        seed: int = 0,
        config: SymbolicProposerConfig | None = None,
        relaxed: RelaxedPlanner | None = None,
    ) -> None:
        self.task = task
        self.config = config or SymbolicProposerConfig()
        self.relaxed = relaxed or RelaxedPlanner(task)
        self.rng = random.Random(seed)
        self._search_budget = self.config.search_expansions
        #: A ``time.perf_counter()`` value searches stop at (the loop's end; set by the caller).
        self.deadline: float | None = None

    def initial(self) -> Proposal:
        """The empty plan: its feedback (the unmet goal) drives the first extension."""
        return Proposal(plan=())

    def propose(self, parent: CascadeResult) -> Proposal:
        plan, edits = self._resolvable(parent)
        for _ in range(self.rng.randint(1, self.config.max_edits)):
            report = validate(self.task, plan)
            if report.valid:
                break
            states = self._states(plan, report.validated_prefix)
            cycle = _first_cycle(states)
            if cycle is not None:
                start, end = cycle
                edits.append(
                    f"drop redundant steps {start + 1}-{end} (they return to the state after "
                    f"step {start})"
                )
                plan = plan[:start] + plan[end:]
                continue
            if report.executable:
                plan, edit = self._extend(plan, states)
            else:
                plan, edit = self._repair(plan, states, report.validated_prefix)
            edits.append(edit)
        return Proposal(plan=tuple(PlanStep(a.schema, a.args) for a in plan), edits=tuple(edits))

    def _resolvable(self, parent: CascadeResult) -> tuple[list[GroundAction], list[str]]:
        """The parent's ground actions, dropping steps that name nothing in the task."""
        if parent.failed_stage != "syntax":
            return list(parent.actions), []
        plan, edits = [], []
        for number, step in enumerate(parent.steps, start=1):
            try:
                plan += resolve_steps(self.task, [step])
            except PlanResolutionError as error:
                edits.append(f"drop unreadable step {number} {step}: {error}")
        return plan, edits

    def _states(self, plan: Sequence[GroundAction], prefix: int) -> list[int]:
        states = [self.task.initial_state]
        for action in plan[:prefix]:
            states.append(self.task.apply(states[-1], action))
        return states

    def _extend(
        self, plan: list[GroundAction], states: list[int]
    ) -> tuple[list[GroundAction], str]:
        """Append a relaxed plan to the goal, search a suffix, or resample from a random cut."""
        config = self.config
        draw = self.rng.random() * (1.0 + config.p_search)
        if draw >= 1.0:
            searched = self._search(plan, states, len(plan))
            if searched is not None:
                return searched
        if plan and self.rng.random() < config.p_resample:
            cut = self.rng.randrange(len(plan))
            return self._resample(plan, states, cut)
        suffix = self._toward_goal(states[-1])
        if not suffix:
            cut = self.rng.randrange(len(plan)) if plan else 0
            return self._resample(plan, states, cut)
        return plan + suffix, (
            f"extend toward unmet goals: append {len(suffix)} steps "
            + " ".join(a.text for a in suffix)
        )

    def _resample(
        self, plan: list[GroundAction], states: list[int], cut: int
    ) -> tuple[list[GroundAction], str]:
        suffix = self._toward_goal(states[cut])
        return plan[:cut] + suffix, (
            f"resample suffix: cut {len(plan) - cut} steps after step {cut}, append "
            f"{len(suffix)} toward the goal"
        )

    def _search(
        self, plan: list[GroundAction], states: list[int], cut: int
    ) -> tuple[list[GroundAction], str] | None:
        """Replace the plan after step ``cut`` by a bounded search's path (None: no progress)."""
        budget, start = self._search_budget, states[cut]
        found = hill_climb(
            self.task, self.relaxed, start, max_evaluations=budget, deadline=self.deadline
        )
        if not found.reached:
            found = greedy_search(
                self.task,
                self.relaxed,
                start,
                max_expansions=budget,
                rng=self.rng,
                deadline=self.deadline,
            )
        if not found.reached:
            self._search_budget = min(2 * budget, 64 * self.config.search_expansions)
            if not found.path:
                return None
        suffix = [self.task.actions[i] for i in found.path]
        outcome = "to the goal" if found.reached else "toward the goal (bound reached)"
        return plan[:cut] + suffix, (
            f"search suffix after step {cut}: {len(suffix)} steps {outcome}, "
            f"{found.expanded} states expanded"
        )

    def _toward_goal(self, state: int) -> list[GroundAction]:
        task = self.task
        indices = self.relaxed.plan(state, task.goal_pos, self.rng, false_targets=task.goal_neg)
        return [task.actions[i] for i in indices or ()]

    def _repair(
        self, plan: list[GroundAction], states: list[int], prefix: int
    ) -> tuple[list[GroundAction], str]:
        """Fix the first failing step (it is at index ``prefix``) by one weighted-random edit."""
        config, failing = self.config, plan[prefix]
        time = prefix + 1
        options = [
            (config.p_insert, self._insert_achiever),
            (config.p_rebind, self._rebind),
            (config.p_drop, None),
            (config.p_resample, None),
            (config.p_search, self._search_from_failure),
        ]
        weights = [w for w, _ in options]
        while True:
            choice = self.rng.choices(range(len(options)), weights)[0]
            if choice == 2:
                return plan[:prefix] + plan[time:], f"drop failing step {time} {failing.text}"
            if choice == 3:
                return self._resample(plan, states, prefix)
            edit_fn = options[choice][1]
            assert edit_fn is not None
            edited = edit_fn(plan, states, prefix)
            if edited is not None:
                return edited
            weights[choice] = 0.0

    def _search_from_failure(
        self, plan: list[GroundAction], states: list[int], prefix: int
    ) -> tuple[list[GroundAction], str] | None:
        return self._search(plan, states, prefix)

    def _insert_achiever(
        self, plan: list[GroundAction], states: list[int], prefix: int
    ) -> tuple[list[GroundAction], str] | None:
        task, state, failing = self.task, states[prefix], plan[prefix]
        missing_pos = failing.pre_pos & ~state
        missing_neg = failing.pre_neg & state
        achievers = {i for bit in iter_bits(missing_pos) for i in task.achievers[bit]}
        applicable = [task.actions[i] for i in sorted(achievers)]
        if missing_neg:  # whatever makes a must-be-false fact false, conditionally or not
            applicable += [
                a for a in task.actions if missing_neg & state & ~task.apply(state, a)
            ]  # fmt: skip
        applicable = [a for a in applicable if task.applicable(state, a)]
        how = "achiever"
        if not applicable:
            relaxed = self.relaxed.plan(state, missing_pos, self.rng, false_targets=missing_neg)
            applicable = [
                task.actions[i] for i in relaxed or () if task.applicable(state, task.actions[i])
            ]
            how = "first step of a relaxed plan"
        # An achiever that leads back to a state the prefix already visited only undoes it.
        visited = set(states[: prefix + 1])
        applicable = [a for a in applicable if task.apply(state, a) not in visited]
        if not applicable:
            return None
        held = failing.pre_pos & state
        needed = task.goal_pos | failing.pre_pos
        for action in plan[prefix + 1 :]:
            needed |= action.pre_pos

        def merit(action: GroundAction) -> int:
            fixed = (action.add & missing_pos).bit_count() + (
                action.delete & missing_neg
            ).bit_count()
            return (
                4 * fixed
                - 4 * (action.delete & held).bit_count()
                - (action.delete & needed & state).bit_count()
                + (action.add & needed & ~state).bit_count()
            )

        best = max(merit(a) for a in applicable)
        chosen = self.rng.choice([a for a in applicable if merit(a) == best])
        lacking = ", ".join(f for f, _ in task.unsatisfied(state, failing))
        return [*plan[:prefix], chosen, *plan[prefix:]], (
            f"insert {how} {chosen.text} before step {prefix + 1} {failing.text} (lacks {lacking})"
        )

    def _rebind(
        self, plan: list[GroundAction], states: list[int], prefix: int
    ) -> tuple[list[GroundAction], str] | None:
        state, failing = states[prefix], plan[prefix]
        candidates = [
            self.task.actions[i]
            for i in self.task.schema_actions[failing.schema]
            if self.task.applicable(state, self.task.actions[i])
        ]
        if not candidates or not failing.args:
            return None

        def kept(action: GroundAction) -> int:
            return sum(a == b for a, b in zip(action.args, failing.args, strict=True))

        most = max(kept(a) for a in candidates)
        if most == 0:
            return None
        chosen = self.rng.choice([a for a in candidates if kept(a) == most])
        return [*plan[:prefix], chosen, *plan[prefix + 1 :]], (
            f"repair binding of step {prefix + 1}: {failing.text} -> {chosen.text}"
        )


def _first_cycle(states: Sequence[int]) -> tuple[int, int] | None:
    """``(i, j)`` with ``states[i] == states[j]``, ``i < j``, the first such ``j``."""
    seen: dict[int, int] = {}
    for j, state in enumerate(states):
        if state in seen:
            return seen[state], j
        seen[state] = j
    return None
