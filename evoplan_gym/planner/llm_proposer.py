"""The LLM proposer: a language model writes and repairs plans from the cascade's VAL feedback.

Used only when an LLM server is configured (:attr:`evoplan_gym.llm.LLMConfig.is_configured`);
the offline default is :class:`~evoplan_gym.planner.symbolic_proposer.SymbolicProposer`. The
model sees the domain and problem PDDL, the parent plan and its VAL-style feedback, and answers
with a repaired plan or with edits to the parent. Replies are read leniently: a JSON
``{"plan": [...]}`` or ``{"edits": [...]}``, or plain text whose lines hold ``(action arg ...)``
inside code fences, numbered lists or prose, after any ``<think>`` block.

A reply with no usable plan (junk, a refusal), a timeout or an HTTP error never stops the loop:
the child then comes from the ``fallback`` proposer (the symbolic one in ``evoplan plan --llm``)
with the reason in its edits, or, without a fallback, is the parent's plan again. Tokens are
counted from the server's ``usage`` either way.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Protocol

from evoplan_gym.llm import JSONReply, LLMError, TokenUsage, parse_json_reply
from evoplan_gym.planner.cascade import CascadeResult
from evoplan_gym.planner.pddl import PlanStep, format_plan
from evoplan_gym.planner.proposer import Proposal, Proposer

__all__ = ["ChatText", "LLMProposer", "parse_reply"]

_ANSWER_FORMAT = (
    "Answer with the complete repaired plan, one PDDL action per line, e.g. (action arg ...), "
    'or as JSON {"plan": ["(action arg ...)", ...]}; alternatively JSON {"edits": [{"op": '
    '"insert"|"delete"|"replace", "step": N, "action": "(action arg ...)"}]} editing the plan '
    "above (steps numbered from 1). Use the exact action and object names of the PDDL."
)
_THINK = re.compile(r"<think>.*?(</think>|\Z)", re.DOTALL | re.IGNORECASE)
_ACTION = re.compile(r"\(\s*([A-Za-z][\w-]*)((?:\s+[A-Za-z0-9_][\w-]*)*)\s*\)")


class ChatText(Protocol):
    """What the proposer needs of :class:`evoplan_gym.llm.LLMClient`."""

    def chat(self, messages: str | Sequence[Mapping[str, Any]]) -> Any: ...


def _steps_from_text(text: str, action_names: set[str] | None) -> list[PlanStep]:
    steps = []
    for match in _ACTION.finditer(text):
        name = match[1].lower()
        if action_names is None or name in action_names:
            steps.append(PlanStep(name, tuple(match[2].lower().split())))
    return steps


def _apply_edits(
    parent: Sequence[PlanStep], edits: Iterable[object], action_names: set[str] | None
) -> list[PlanStep] | str:
    """The parent with JSON edits applied, or why they cannot be."""
    plan = list(parent)
    for number, edit in enumerate(edits, start=1):
        if not isinstance(edit, dict):
            return f"edit {number} is not an object"
        op, step = edit.get("op"), edit.get("step")
        if op not in ("insert", "delete", "replace") or not isinstance(step, int):
            return f"edit {number} needs op insert/delete/replace and an integer step"
        if not 1 <= step <= len(plan) + (op == "insert"):
            return f"edit {number}: step {step} is outside the plan (1..{len(plan)})"
        if op == "delete":
            del plan[step - 1]
            continue
        action = _steps_from_text(str(edit.get("action", "")), action_names)
        if len(action) != 1:
            return f"edit {number}: 'action' must be one (action arg ...)"
        if op == "insert":
            plan.insert(step - 1, action[0])
        else:
            plan[step - 1] = action[0]
    return plan


def parse_reply(
    text: str, parent: Sequence[PlanStep] = (), action_names: Iterable[str] | None = None
) -> list[PlanStep] | str:
    """A model's reply as plan steps, or the reason it holds none (never raises).

    :param parent: the plan JSON ``edits`` apply to.
    :param action_names: when given, parenthesised text naming other words is prose, not steps.
    """
    names = {n.lower() for n in action_names} if action_names is not None else None
    body = _THINK.sub("", text).strip()
    if not body:
        return "the reply is empty"
    parsed = parse_json_reply(body)
    if isinstance(parsed, JSONReply) and isinstance(parsed.value, dict):
        if "edits" in parsed.value and isinstance(parsed.value["edits"], list):
            return _apply_edits(parent, parsed.value["edits"], names)
        lines = parsed.value.get("plan")
        if isinstance(lines, list):
            return _steps_from_text("\n".join(str(line) for line in lines), names)
    elif isinstance(parsed, JSONReply) and isinstance(parsed.value, list):
        return _steps_from_text("\n".join(str(line) for line in parsed.value), names)
    steps = _steps_from_text(body, names)
    return steps if steps else "no (action arg ...) step found in the reply"


class LLMProposer:
    """Plans from a chat model, conditioned on VAL-worded feedback.

    :param client: an :class:`~evoplan_gym.llm.LLMClient` (or anything with ``chat``).
    :param domain_text: the domain PDDL, shown to the model.
    :param problem_text: the problem PDDL (goal in the domain's vocabulary), shown to the model.
    :param fallback: proposes the child when the model's reply is unusable.
    :param action_names: the domain's action names, to tell steps from parenthesised prose.
    """

    def __init__(
        self,
        client: ChatText,
        domain_text: str,
        problem_text: str,
        *,
        fallback: Proposer | None = None,
        action_names: Iterable[str] | None = None,
    ) -> None:
        self.client = client
        self.fallback = fallback
        self.action_names = list(action_names) if action_names is not None else None
        self.context = (
            "You are a planner. Domain (PDDL):\n" + domain_text + "\n\nProblem (PDDL):\n"
            + problem_text
        )  # fmt: skip

    def initial(self) -> Proposal:
        prompt = f"{self.context}\n\nWrite a plan that reaches the goal. {_ANSWER_FORMAT}"
        return self._ask(prompt, None)

    def propose(self, parent: CascadeResult) -> Proposal:
        numbered = "".join(f"{i}. {step}\n" for i, step in enumerate(parent.steps, start=1))
        prompt = (
            f"{self.context}\n\nThis plan:\n{numbered or '(empty)'}\n"
            f"was checked by a plan validator, which says:\n{parent.feedback}\n\n"
            f"Repair the plan, keeping what was validated. {_ANSWER_FORMAT}"
        )
        return self._ask(prompt, parent)

    def _ask(self, prompt: str, parent: CascadeResult | None) -> Proposal:
        usage = TokenUsage()
        try:
            reply = self.client.chat([{"role": "user", "content": prompt}])
        except LLMError as error:
            return self._fallback(parent, f"LLM request failed: {error}", usage)
        usage = reply.usage
        parent_steps = parent.steps if parent is not None else ()
        steps = parse_reply(reply.text, parent_steps, self.action_names)
        if isinstance(steps, str):
            return self._fallback(parent, f"LLM reply unusable: {steps}", usage)
        return Proposal(tuple(steps), (f"LLM proposed {len(steps)} steps",), usage)

    def _fallback(self, parent: CascadeResult | None, why: str, usage: TokenUsage) -> Proposal:
        if self.fallback is None:
            plan = format_plan(parent.steps) if parent is not None else ""
            return Proposal(plan, (why,), usage)
        child = self.fallback.initial() if parent is None else self.fallback.propose(parent)
        return Proposal(child.plan, (why, *child.edits), usage + child.usage)
