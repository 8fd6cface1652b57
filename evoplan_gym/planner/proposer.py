"""What a proposer is: given a scored parent, suggest a child plan and say what it changed.

Proposers are interchangeable inside :func:`evoplan_gym.planner.evolution.evolve`: the offline
:class:`~evoplan_gym.planner.symbolic_proposer.SymbolicProposer` edits plans using the domain's
action model, :class:`~evoplan_gym.planner.llm_proposer.LLMProposer` asks a language model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

from evoplan_gym.llm import TokenUsage
from evoplan_gym.planner.cascade import CascadeResult
from evoplan_gym.planner.pddl import PlanStep

__all__ = ["Proposal", "Proposer"]


@dataclass(frozen=True)
class Proposal:
    """A candidate plan (steps, or plan text the cascade's syntax stage will read).

    :param edits: one human-readable line per change made to the parent, for the trace.
    :param usage: LLM tokens spent producing it (zero for symbolic proposers).
    """

    plan: str | Sequence[PlanStep]
    edits: tuple[str, ...] = ()
    usage: TokenUsage = field(default_factory=TokenUsage)


class Proposer(Protocol):
    """Suggests plans; conditioned on the parent's cascade result and feedback."""

    def initial(self) -> Proposal:
        """A first candidate, before any feedback exists."""
        ...

    def propose(self, parent: CascadeResult) -> Proposal:
        """A child of ``parent``, a few edits away, addressing ``parent.feedback``."""
        ...
