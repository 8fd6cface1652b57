"""LLM-proposed clauses: a language model reads the best formula so far and proposes one more.

The search's own mutations change thresholds, windows and connectives at random; a model that
reads the signal names, units and ranges, the best conjunction so far and which kinds of
violation it still lets through can propose a clause in the corpus's own terms (a relation
between two signals the screening did not pair, a window the right length). Each request asks
for one clause as a JSON object::

    {"clause": "G(speed <= 0.5 | front_ped_clearance >= 0.8)", "why": "..."}

The clause is checked before the search sees it: our STL syntax, only signals atoms may read,
an invariant (a top-level ``G`` without a window; anything else is wrapped in one), at most
the search's depth. Its thresholds are only a starting point: the search fits every atom to
the positives, as it does its own, and admits the clause only if its rules do (see
:meth:`~evoplan_gym.mining.fitting.evolve`'s ``propose``). A reply that fails a check is
dropped and counted by reason, a request that fails after its retries is counted too: neither
ends the mining run. Without a server the miner does not ask (the report says so), so a
mining run without one is the same, bit for bit, as one with ``llm_mutations: 0``.

Example::

    from evoplan_gym.llm import LLMClient, LLMConfig
    with LLMClient(LLMConfig(base_url="http://localhost:8000/v1")) as llm:
        result = mine(positives, config=MinerConfig(seed=0, llm_mutations=2), llm=llm)
    result.report["llm_mutations"]  # requested, dropped by reason, admitted, in the formula
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

from evoplan_gym.llm import JSONFailure, LLMClient, LLMRequestError
from evoplan_gym.mining.demonstrations import Demonstrations
from evoplan_gym.mining.fitting import MAX_CLAUSE_DEPTH
from evoplan_gym.mining.trees import atoms, map_atoms
from evoplan_gym.stl import Always, And, Atom, Formula, STLSyntaxError, parse

__all__ = ["LLMMutations", "skeleton"]


def skeleton(clause: Formula) -> str:
    """A clause's text with every threshold set to 0: its shape, which threshold fitting keeps."""
    return str(map_atoms(clause, lambda a: Atom(a.signal, a.op, 0.0)))


class LLMMutations:
    """The ``propose`` callback of :func:`~evoplan_gym.mining.fitting.evolve`: ``count``
    requests a generation, each for one clause; counts what became of every request.

    :param search: the search positives (units and the demonstrator's ranges for the prompt).
    :param signals: the signals atoms may read.
    :param scales: signal -> scale of the search's units (clauses come and go scaled).
    """

    def __init__(
        self,
        llm: LLMClient,
        search: Demonstrations,
        signals: Sequence[str],
        scales: Mapping[str, float],
        *,
        count: int = 1,
    ) -> None:
        self.llm, self.count = llm, count
        self.signals, self.scales = list(signals), dict(scales)
        self.units = dict(search.units)
        self.ranges = {name: search.signal_range(name) for name in self.signals}
        self.sample_period_s = search.sample_period_s or 1.0
        self.requested = 0
        self.dropped: Counter[str] = Counter()
        self.shapes: set[str] = set()
        self._tokens_before = llm.usage.total_tokens

    def __call__(
        self, clauses: tuple[Formula, ...], let_through: Mapping[str, float]
    ) -> list[Formula]:
        """Proposed clauses (scaled) for the best conjunction ``clauses`` (scaled), which lets
        ``let_through[mode]`` of each negative mode's search negatives through."""
        prompt = self._prompt(clauses, let_through)
        out = []
        for _ in range(self.count):
            self.requested += 1
            try:
                reply = self.llm.chat_json(prompt)
            except LLMRequestError:  # after its retries: counted, the search goes on
                self.dropped["request_failed"] += 1
                continue
            if isinstance(reply, JSONFailure):
                self.dropped["not_json"] += 1
                continue
            checked = self._clause(reply.value)
            if isinstance(checked, str):
                self.dropped[checked] += 1
                continue
            self.shapes.add(skeleton(checked))
            out.append(checked)
        return out

    def summary(self) -> dict[str, Any]:
        """What the requests gave, for the mining report."""
        return {
            "requested": self.requested,
            "proposed": self.requested - sum(self.dropped.values()),
            "dropped": dict(sorted(self.dropped.items())),
            "tokens": self.llm.usage.total_tokens - self._tokens_before,
        }

    def _prompt(self, clauses: tuple[Formula, ...], let_through: Mapping[str, float]) -> str:
        raw = [self._to_raw(c) for c in clauses]
        rows = [
            f"- {name} ({self.units.get(name, '?')}; the demonstrator's range "
            f"{low:.4g} .. {high:.4g})"
            for name, (low, high) in self.ranges.items()
        ]
        missed = sorted(let_through.items(), key=lambda item: -item[1])
        return "\n".join(
            [
                "You help mine a safety rule (Signal Temporal Logic) from robot demonstrations "
                f"sampled every {self.sample_period_s} s. A rule must hold on every "
                "demonstration and fail on the violations made from them.",
                "Signals:",
                *rows,
                "The best rule so far, a conjunction of these clauses:",
                *(f"- {c}" for c in raw),
                "Share of each kind of violation it still lets through:",
                *(f"- {mode}: {share:.0%}" for mode, share in missed),
                "Syntax: atoms `signal >= number` or `signal <= number`; `!`, `&`, `|`, `->`; "
                "`G(...)` (always), `G[0,k](...)` and `F[0,k](...)` (within the next k samples).",
                "Propose ONE new clause, `G(...)`, that the demonstrations keep and that would "
                "catch more of these violations (a relation between signals, not a bound the "
                "rule already has). Thresholds are refitted to the demonstrations; the shape "
                'matters. Reply with only a JSON object: {"clause": <the clause>, "why": <one '
                "sentence>}.",
            ]
        )

    def _clause(self, value: object) -> Formula | str:
        """The scaled clause of a usable reply, else the reason it is not one."""
        if not isinstance(value, dict) or not isinstance(value.get("clause"), str):
            return "no_clause"
        try:
            clause = parse(value["clause"])
        except STLSyntaxError:
            return "syntax"
        if any(atom.signal not in self.scales for atom in atoms(clause)):
            return "unknown_signal"
        if isinstance(clause, And):
            return "not_one_clause"
        if not (isinstance(clause, Always) and clause.interval is None):
            clause = Always(clause)
        if clause.depth > MAX_CLAUSE_DEPTH:
            return "too_deep"
        return map_atoms(clause, lambda a: self._rescaled(a, 1.0 / self.scales[a.signal]))

    def _to_raw(self, clause: Formula) -> str:
        return str(map_atoms(clause, lambda a: self._rescaled(a, self.scales[a.signal], 4)))

    @staticmethod
    def _rescaled(atom: Atom, factor: float, digits: int | None = None) -> Atom:
        value = atom.threshold * factor
        return Atom(atom.signal, atom.op, value if digits is None else float(f"{value:.{digits}g}"))
