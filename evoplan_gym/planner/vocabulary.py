"""Goal-vocabulary misalignment: map goal predicates the domain lacks onto its own, then plan.

When a problem's goal names predicates the domain never declares (goal ``heated`` against an
action model that only knows ``toast``; PlanBench's Misalignment), a predicate map μ is derived
once per (domain, goal vocabulary) and the goal is rewritten with it before parsing:

* **offline**, structurally: a candidate for goal predicate ``g`` has the same arity, argument
  types that admit the goal's objects, and is added by some action; among the injective maps
  left, one whose rewritten goal is reachable from the initial state (ignoring deletes) and not
  already true there wins; ties go to lexical similarity (edit ratio and a small synonym table);
* **with an LLM** configured, one call proposes μ; it is used only if it passes the same
  structural checks, else the offline map is used and the reason recorded.

μ is cached on disk (``$EVOPLAN_CACHE_DIR`` or ``~/.cache/evoplan``, one JSON file per domain
and goal vocabulary) so later problems of the same pair cost nothing.

Limits: μ renames predicates one to one and keeps argument order; it cannot express a goal
predicate that corresponds to a conjunction, a negation or a reordering of arguments, and when
several domain predicates pass every structural check (same arity and types, all reachable) the
lexical tie-break is a guess that the planner's plan will then satisfy literally.
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import unified_planning.model as up_model

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.llm import JSONFailure, JSONResult, LLMError, TokenUsage
from evoplan_gym.planner.grounding import GroundedTask
from evoplan_gym.planner.pddl import (
    PDDLError,
    declared_predicates,
    parse_problem_text,
    read_pddl,
)
from evoplan_gym.planner.relaxed import RelaxedPlanner

__all__ = ["PredicateMap", "align_goal", "load_aligned"]

#: Words that name the same relation; a lexical tie-break only, never a structural reason.
SYNONYMS: tuple[frozenset[str], ...] = (
    frozenset({"on", "above", "atop", "upon", "over", "stacked"}),
    frozenset({"heated", "hot", "warm", "toasted", "cooked", "warmed"}),
    frozenset({"cold", "cool", "chilled", "frozen", "cooled"}),
    frozenset({"clean", "washed", "cleaned", "rinsed"}),
    frozenset({"holding", "carrying", "held", "grasping", "carried"}),
    frozenset({"clear", "free", "uncovered", "top"}),
    frozenset({"at", "located", "position", "in"}),
    frozenset({"open", "opened"}),
    frozenset({"closed", "shut"}),
)
_GOAL = re.compile(r"\(\s*:goal\b", re.IGNORECASE)
_ATOM = re.compile(r"\(\s*([^\s()?]+)((?:\s+[^\s()]+)*)\s*\)")
_CONNECTIVES = {"and", "not", "or", "imply", "exists", "forall", "="}
_MAX_ASSIGNMENTS = 500


class ChatJSON(Protocol):
    """What alignment needs of :class:`evoplan_gym.llm.LLMClient`."""

    def chat_json(self, messages: str | Sequence[Mapping[str, Any]]) -> JSONResult: ...


@dataclass(frozen=True)
class PredicateMap:
    """μ: goal predicate -> domain predicate, and how it was derived.

    :param source: ``"structural"``, ``"llm"`` or ``"cache"``.
    :param notes: one line per decision worth reporting (ties broken, LLM map rejected, ...).
    :param usage: tokens of the LLM call (zero offline).
    """

    mapping: dict[str, str]
    source: str
    notes: tuple[str, ...] = ()
    usage: TokenUsage = field(default_factory=TokenUsage)

    def describe(self) -> str:
        pairs = ", ".join(f"{g} -> {d}" for g, d in sorted(self.mapping.items()))
        return f"goal vocabulary mapped ({self.source}): {pairs}"


def _goal_span(text: str) -> tuple[int, int] | None:
    """Start and end of the ``(:goal ...)`` section of a problem text."""
    match = _GOAL.search(text)
    if match is None:
        return None
    depth = 0
    for index in range(match.start(), len(text)):
        if text[index] == "(":
            depth += 1
        elif text[index] == ")":
            depth -= 1
            if depth == 0:
                return match.start(), index + 1
    return None


def _goal_atoms(text: str) -> list[tuple[str, tuple[str, ...]]]:
    span = _goal_span(text)
    if span is None:
        return []
    body = text[span[0] : span[1]].split(None, 1)[-1]
    atoms = []
    for match in _ATOM.finditer(body):
        name = match[1].lower()
        if name not in _CONNECTIVES and not name.startswith(":"):
            atoms.append((name, tuple(match[2].lower().split())))
    return atoms


def _rewrite_goal(text: str, mapping: Mapping[str, str]) -> str:
    span = _goal_span(text)
    assert span is not None
    start, end = span

    def rename(match: re.Match[str]) -> str:
        name = match[1].lower()
        return match[0].replace(match[1], mapping[name], 1) if name in mapping else match[0]

    return text[:start] + _ATOM.sub(rename, text[start:end]) + text[end:]


def _similarity(a: str, b: str) -> float:
    if any(a in group and b in group for group in SYNONYMS):
        return 2.0
    return difflib.SequenceMatcher(None, a, b).ratio()


def _cache_path(cache_dir: Path, domain_text: str, signature: Sequence[str]) -> Path:
    digest = hashlib.sha256((domain_text + "\0" + "\0".join(signature)).encode()).hexdigest()
    return cache_dir / "predicate_maps" / f"{digest[:24]}.json"


def _default_cache_dir() -> Path:
    configured = os.environ.get("EVOPLAN_CACHE_DIR", "").strip()
    return Path(configured) if configured else Path.home() / ".cache" / "evoplan"


def align_goal(
    domain: str | os.PathLike[str],
    problem: str | os.PathLike[str],
    *,
    llm: ChatJSON | None = None,
    cache_dir: str | os.PathLike[str] | None = None,
) -> tuple[str, PredicateMap | None]:
    """The problem text with its goal in the domain's vocabulary, and the map used.

    Returns the text unchanged and ``None`` when every goal predicate is in the domain.

    :raises PDDLError: no injective map passes the structural checks (naming the predicates).
    """
    domain_path, problem_path = Path(domain), Path(problem)
    domain_text, problem_text = read_pddl(domain_path), read_pddl(problem_path)
    span = _goal_span(problem_text)
    atoms = _goal_atoms(problem_text)
    if span is None or {name for name, _ in atoms} <= declared_predicates(domain_text):
        return problem_text, None
    shell_text = problem_text[: span[0]] + "(:goal (and))" + problem_text[span[1] :]
    shell = parse_problem_text(domain_path, domain_text, problem_path, shell_text)
    declared = {f.name.lower(): f for f in shell.fluents}
    unknown = sorted({name for name, _ in atoms if name not in declared})
    if not unknown:
        return problem_text, None
    arity = {name: len(args) for name, args in atoms}
    signature = [f"{name}/{arity[name]}" for name in unknown]
    candidates = _candidates(shell, atoms, unknown)
    for name in unknown:
        if not candidates[name]:
            raise PDDLError(
                problem_path,
                f"goal predicate {name!r} (arity {arity[name]}) matches no predicate of the domain",
                expected="a domain predicate with the same arity and argument types that an "
                "action adds",
            )
    task = GroundedTask.from_problem(shell)
    relaxed = RelaxedPlanner(task)
    cache = _cache_path(
        Path(cache_dir) if cache_dir else _default_cache_dir(), domain_text, signature
    )
    chosen: PredicateMap | None = None
    notes: list[str] = []
    if cache.is_file():
        try:
            cached = json.loads(cache.read_text())
            if _admissible(cached, candidates, unknown):
                chosen = PredicateMap(dict(cached), "cache")
        except (OSError, ValueError):
            notes.append(f"ignored unreadable cache {cache}")
    if chosen is None and llm is not None:
        chosen = _ask_llm(llm, shell, unknown, arity, candidates, notes)
    if chosen is None:
        chosen = _structural(task, relaxed, atoms, unknown, candidates, notes)
    if chosen.source != "cache":
        atomic_write(cache, json.dumps(chosen.mapping, indent=1, sort_keys=True) + "\n")
    return _rewrite_goal(problem_text, chosen.mapping), chosen


def load_aligned(
    domain: str | os.PathLike[str],
    problem: str | os.PathLike[str],
    *,
    llm: ChatJSON | None = None,
    cache_dir: str | os.PathLike[str] | None = None,
) -> tuple[up_model.Problem, PredicateMap | None]:
    """:func:`~evoplan_gym.planner.pddl.load_problem`, after :func:`align_goal` if needed."""
    text, mapping = align_goal(domain, problem, llm=llm, cache_dir=cache_dir)
    return parse_problem_text(domain, read_pddl(domain), problem, text), mapping


def _candidates(
    shell: up_model.Problem, atoms: Sequence[tuple[str, tuple[str, ...]]], unknown: Sequence[str]
) -> dict[str, list[str]]:
    """Domain predicates each unknown goal predicate could be: same arity, types admit the
    goal's objects, and some action adds it."""
    added = {
        effect.fluent.fluent().name.lower()
        for action in shell.actions
        for effect in action.effects
        if effect.value.is_true()
    }
    objects = {o.name.lower(): o for o in shell.all_objects}
    result: dict[str, list[str]] = {}
    for name in unknown:
        uses = [args for atom, args in atoms if atom == name]
        fits = []
        for fluent in shell.fluents:
            parameters = fluent.signature
            if fluent.name.lower() not in added or any(len(a) != len(parameters) for a in uses):
                continue
            if all(
                arg in objects and _admits(parameter.type, objects[arg].type)
                for args in uses
                for arg, parameter in zip(args, parameters, strict=True)
            ):
                fits.append(fluent.name.lower())
        result[name] = fits
    return result


def _admits(parameter_type: up_model.Type, object_type: up_model.Type) -> bool:
    current: up_model.Type | None = object_type
    while current is not None:
        if current == parameter_type:
            return True
        current = getattr(current, "father", None)
    return False


def _admissible(
    mapping: object, candidates: Mapping[str, list[str]], unknown: Sequence[str]
) -> bool:
    return (
        isinstance(mapping, dict)
        and sorted(mapping) == sorted(unknown)
        and all(isinstance(v, str) and v in candidates[k] for k, v in mapping.items())
        and len(set(mapping.values())) == len(mapping)
    )


def _structural(
    task: GroundedTask,
    relaxed: RelaxedPlanner,
    atoms: Sequence[tuple[str, tuple[str, ...]]],
    unknown: Sequence[str],
    candidates: Mapping[str, list[str]],
    notes: list[str],
) -> PredicateMap:
    """The best injective map by (reachable, not already true, lexical similarity)."""
    known_goal = 0
    for name, args in atoms:
        if name not in unknown:
            index = task.fact_index.get((name, *args))
            known_goal |= 0 if index is None else 1 << index
    scored = []
    for combination in itertools.islice(
        itertools.product(*(candidates[name] for name in unknown)), _MAX_ASSIGNMENTS
    ):
        if len(set(combination)) < len(combination):
            continue
        mapping = dict(zip(unknown, combination, strict=True))
        goal, missing = known_goal, False
        for name, args in atoms:
            if name in mapping:
                index = task.fact_index.get((mapping[name], *args))
                if index is None:
                    missing = True
                    break
                goal |= 1 << index
        reachable = not missing and relaxed.plan(task.initial_state, goal) is not None
        fresh = not missing and goal & ~task.initial_state != 0
        lexical = sum(_similarity(g, d) for g, d in mapping.items())
        scored.append(((reachable, fresh, lexical), mapping))
    if not scored:
        raise ValueError(f"no injective predicate map for {', '.join(unknown)}")
    scored.sort(key=lambda item: item[0], reverse=True)
    (reachable, _, _), best = scored[0]
    if not reachable:
        notes.append("no map makes the goal reachable; kept the best lexical match")
    ties = [m for key, m in scored if key[:2] == scored[0][0][:2]]
    if len(ties) > 1:
        notes.append(f"{len(ties)} maps pass every structural check; lexical tie-break chose one")
    return PredicateMap(best, "structural", tuple(notes))


def _ask_llm(
    llm: ChatJSON,
    shell: up_model.Problem,
    unknown: Sequence[str],
    arity: Mapping[str, int],
    candidates: Mapping[str, list[str]],
    notes: list[str],
) -> PredicateMap | None:
    """One LLM call for μ; ``None`` (with a note) when the call fails or μ is not admissible."""
    declared = "\n".join(
        f"({f.name} {' '.join(f'?{p.name} - {p.type}' for p in f.signature)})"
        for f in shell.fluents
    )
    goal = ", ".join(f"{name} (arity {arity[name]})" for name in unknown)
    prompt = (
        "A planning goal uses predicates the domain does not define. Domain predicates:\n"
        f"{declared}\n\nGoal predicates to map: {goal}\n\n"
        'Answer with JSON only: {"goal-predicate": "domain-predicate", ...}, mapping each goal '
        "predicate to the domain predicate with the same meaning and arity."
    )
    try:
        result = llm.chat_json([{"role": "user", "content": prompt}])
    except LLMError as error:
        notes.append(f"LLM map request failed ({error}); used the structural map")
        return None
    usage = result.reply.usage if result.reply is not None else TokenUsage()
    if isinstance(result, JSONFailure):
        notes.append(f"LLM map unusable ({result.reason}); used the structural map")
        return None
    value = result.value
    mapping = (
        {str(k).lower(): str(v).lower() for k, v in value.items()}
        if isinstance(value, dict)
        else {}
    )
    if not _admissible(mapping, candidates, unknown):
        notes.append(f"LLM map {value} fails the structural checks; used the structural map")
        return None
    return PredicateMap(mapping, "llm", tuple(notes), usage)
