"""The LLM proposer: a language model writes and repairs plans from the cascade's VAL feedback.

Used only when an LLM server is configured (:attr:`evoplan_gym.llm.LLMConfig.is_configured`);
the offline default is :class:`~evoplan_gym.planner.symbolic_proposer.SymbolicProposer`. The
model sees the domain and problem PDDL, the parent plan and the parent's feedback, and answers
``{"plan": ["(action arg ...)", ...]}``. A reply without usable JSON leaves the parent's plan
unchanged (the loop scores it, the tokens still count).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

from evoplan_gym.llm import JSONFailure, JSONResult, TokenUsage
from evoplan_gym.planner.cascade import CascadeResult
from evoplan_gym.planner.pddl import format_plan
from evoplan_gym.planner.proposer import Proposal

__all__ = ["ChatJSON", "LLMProposer"]

_ANSWER_FORMAT = (
    'Answer with JSON only: {"plan": ["(action arg ...)", ...]}, one PDDL action per item, '
    "using the exact action and object names of the PDDL."
)


class ChatJSON(Protocol):
    """What the proposer needs of :class:`evoplan_gym.llm.LLMClient`."""

    def chat_json(self, messages: str | Sequence[Mapping[str, Any]]) -> JSONResult: ...


class LLMProposer:
    """Plans from a chat model, conditioned on VAL-worded feedback.

    :param client: an :class:`~evoplan_gym.llm.LLMClient` (or anything with ``chat_json``).
    :param domain_text: the domain PDDL, shown to the model.
    :param problem_text: the problem PDDL, shown to the model.
    """

    def __init__(self, client: ChatJSON, domain_text: str, problem_text: str) -> None:
        self.client = client
        self.context = (
            "You are a planner. Domain (PDDL):\n" + domain_text + "\n\nProblem (PDDL):\n"
            + problem_text
        )  # fmt: skip

    def initial(self) -> Proposal:
        return self._ask(f"{self.context}\n\nWrite a plan that reaches the goal. {_ANSWER_FORMAT}")

    def propose(self, parent: CascadeResult) -> Proposal:
        prompt = (
            f"{self.context}\n\nThis plan:\n{format_plan(parent.steps) or '(empty)'}\n"
            f"was checked by a plan validator, which says:\n{parent.feedback}\n\n"
            f"Repair the plan, keeping what was validated. {_ANSWER_FORMAT}"
        )
        return self._ask(prompt, fallback=format_plan(parent.steps))

    def _ask(self, prompt: str, fallback: str = "") -> Proposal:
        result = self.client.chat_json([{"role": "user", "content": prompt}])
        usage = result.reply.usage if result.reply is not None else TokenUsage()
        if isinstance(result, JSONFailure):
            return Proposal(fallback, (f"LLM reply unusable: {result.reason}",), usage)
        value = result.value
        lines = value.get("plan") if isinstance(value, dict) else value
        if not isinstance(lines, list) or not all(isinstance(line, str) for line in lines):
            reason = 'expected {"plan": [strings]}'
            return Proposal(fallback, (f"LLM reply unusable: {reason}",), usage)
        return Proposal("\n".join(lines), (f"LLM proposed {len(lines)} steps",), usage)
