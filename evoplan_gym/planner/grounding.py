"""The planning task grounded once into bitsets, so simulating a plan costs a few integer ops.

unified-planning's own simulator re-evaluates expression trees for every step, which is far too
slow for an inner loop that simulates thousands of candidate plans. Here each fact of the problem
gets a bit, a state is a Python ``int``, and each ground action carries four masks (positive and
negative preconditions, adds, deletes) plus its conditional effects. Everything is built from
unified-planning's parsed :class:`~unified_planning.model.Problem`; unified-planning's
validator stays the reference the tests compare against.

Preconditions on *static* predicates (never changed by an action, e.g. ``road ?from ?to``) are
decided while grounding: bindings that violate them are not enumerated, but can still be
grounded on request (a plan may name one) and then report which static facts fail.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import unified_planning.model as up_model
from unified_planning.model import FNode

__all__ = ["ConditionalEffect", "GroundAction", "GroundedTask", "Literal", "iter_bits"]

# Predicates decided while grounding whatever the state: equality and the constant false.
_BUILTIN = frozenset({"=", "false"})
#: An action parameter (by position) or an object (by name).
Term = int | str


@dataclass(frozen=True)
class Literal:
    """A lifted condition ``(pred t1 t2 ...)`` or ``(= t1 t2)``, possibly negated."""

    predicate: str  # "=" for equality
    terms: tuple[Term, ...]
    positive: bool

    def bind(self, args: Sequence[str]) -> tuple[str, ...]:
        """The ground atom under ``args``: ``(predicate, obj, ...)``."""
        return (self.predicate, *(args[t] if isinstance(t, int) else t for t in self.terms))


@dataclass(frozen=True)
class ConditionalEffect:
    """``when (cond) (effect)``, ground: condition masks, then what it adds and deletes."""

    pre_pos: int
    pre_neg: int
    add: int
    delete: int


@dataclass(frozen=True)
class GroundAction:
    """One action under one binding of its parameters, as bitmasks over the task's facts.

    :param index: position in :attr:`GroundedTask.actions`, or -1 when a static precondition
        fails (the action then never applies; :attr:`static_unsatisfied` says why).
    """

    index: int
    schema: str
    args: tuple[str, ...]
    pre_pos: int
    pre_neg: int
    add: int
    delete: int
    conditional: tuple[ConditionalEffect, ...] = ()
    static_unsatisfied: tuple[tuple[str, bool], ...] = ()
    preconditions: tuple[tuple[int, bool], ...] = ()  # (fact, value) in the domain's order

    @property
    def text(self) -> str:
        """The action as a plan line, ``(stack a b)``."""
        return "(" + " ".join((self.schema, *self.args)) + ")"


@dataclass
class _Schema:
    """An action compiled from unified-planning: typed parameters and lifted literals."""

    name: str
    parameter_objects: list[list[str]]
    static_checks: list[list[Literal]]  # static_checks[i]: decidable once params 0..i are bound
    dynamic_pre: list[Literal]
    effects: list[tuple[list[Literal], Literal]]  # (condition, effect literal)


@dataclass
class GroundedTask:
    """Facts, ground actions, initial state and goal of one problem, all as bitsets.

    Build it with :meth:`from_problem`; ``fact_names[i]`` is bit ``i`` as text, ``(on a b)``.
    """

    name: str
    fact_names: list[str] = field(default_factory=list)
    fact_index: dict[tuple[str, ...], int] = field(default_factory=dict)
    actions: list[GroundAction] = field(default_factory=list)
    initial_state: int = 0
    goal_pos: int = 0
    goal_neg: int = 0
    achievers: list[list[int]] = field(default_factory=list)  # fact -> actions adding it
    schema_actions: dict[str, list[int]] = field(default_factory=dict)
    _schemas: dict[str, _Schema] = field(default_factory=dict)
    _static_predicates: frozenset[str] = frozenset()
    _static_true: frozenset[tuple[str, ...]] = frozenset()
    _objects: frozenset[str] = frozenset()
    _by_text: dict[tuple[str, tuple[str, ...]], GroundAction] = field(default_factory=dict)

    @classmethod
    def from_problem(cls, problem: up_model.Problem) -> GroundedTask:
        """Ground every action of ``problem`` over the objects its parameter types allow."""
        static = {fluent.name for fluent in problem.get_static_fluents()}
        true_atoms = {
            _atom(fluent)
            for fluent, value in problem.explicit_initial_values.items()
            if value.is_true()
        }
        task = cls(
            name=problem.name,
            _static_predicates=frozenset(static),
            _static_true=frozenset(a for a in true_atoms if a[0] in static),
            _objects=frozenset(obj.name for obj in problem.all_objects),
        )
        task._schemas = {
            action.name: _compile_schema(problem, action, static) for action in problem.actions
        }
        for atom in sorted(true_atoms):
            if atom[0] not in static:
                task.initial_state |= 1 << task._fact(atom)
        for goal in problem.goals:
            for literal in _literals(goal, {}):
                atom = literal.bind(())
                if task._is_static(literal) and task._static_holds(literal, ()):
                    continue
                bit = 1 << task._fact(atom)
                if literal.positive:
                    task.goal_pos |= bit
                else:
                    task.goal_neg |= bit
        for schema in task._schemas.values():
            ids = task.schema_actions.setdefault(schema.name, [])
            for args in _bindings(schema, task):
                action = task._build(schema, args, len(task.actions))
                task.actions.append(action)
                task._by_text[(schema.name, args)] = action
                ids.append(action.index)
        task.achievers = [[] for _ in task.fact_names]
        for action in task.actions:
            adds = action.add
            for effect in action.conditional:
                adds |= effect.add
            for bit in iter_bits(adds):
                task.achievers[bit].append(action.index)
        return task

    @property
    def n_facts(self) -> int:
        return len(self.fact_names)

    def has_schema(self, name: str) -> bool:
        return name in self._schemas

    def schema_arity(self, name: str) -> int:
        return len(self._schemas[name].parameter_objects)

    def has_object(self, name: str) -> bool:
        return name in self._objects

    def parameter_allows(self, schema: str, position: int, obj: str) -> bool:
        """Whether ``obj`` has the type of parameter ``position`` of ``schema``."""
        return obj in self._schemas[schema].parameter_objects[position]

    def lookup(self, schema: str, args: tuple[str, ...]) -> GroundAction:
        """The ground action ``(schema args...)``, grounding a statically impossible one on demand.

        The caller checks names, arity and types first (the cascade's syntax stage does).
        """
        found = self._by_text.get((schema, args))
        if found is None:
            found = self._build(self._schemas[schema], args, -1)
            self._by_text[(schema, args)] = found
        return found

    def applicable(self, state: int, action: GroundAction) -> bool:
        return (
            action.index >= 0
            and state & action.pre_pos == action.pre_pos
            and not state & action.pre_neg
        )

    def apply(self, state: int, action: GroundAction) -> int:
        """The successor state (PDDL semantics: conditions read the old state, adds win)."""
        add, delete = action.add, action.delete
        for effect in action.conditional:
            if state & effect.pre_pos == effect.pre_pos and not state & effect.pre_neg:
                add |= effect.add
                delete |= effect.delete
        return (state & ~delete) | add

    def unsatisfied(self, state: int, action: GroundAction) -> list[tuple[str, bool]]:
        """Each precondition of ``action`` false in ``state``, as (fact text, value it needs),
        in the order the domain states them (as VAL lists them)."""
        missing = list(action.static_unsatisfied)
        missing += [
            (self.fact_names[fact], value)
            for fact, value in action.preconditions
            if bool(state >> fact & 1) != value
        ]
        return missing

    def unmet_goals(self, state: int) -> list[tuple[str, bool]]:
        """Each goal fact false in ``state``, as (fact text, value the goal needs)."""
        return [(self.fact_names[b], True) for b in iter_bits(self.goal_pos & ~state)] + [
            (self.fact_names[b], False) for b in iter_bits(self.goal_neg & state)
        ]

    def is_goal(self, state: int) -> bool:
        return state & self.goal_pos == self.goal_pos and not state & self.goal_neg

    def _fact(self, atom: tuple[str, ...]) -> int:
        index = self.fact_index.get(atom)
        if index is None:
            index = self.fact_index[atom] = len(self.fact_names)
            self.fact_names.append("(" + " ".join(atom) + ")")
        return index

    def _is_static(self, literal: Literal) -> bool:
        return literal.predicate in _BUILTIN or literal.predicate in self._static_predicates

    def _static_holds(self, literal: Literal, args: Sequence[str]) -> bool:
        atom = literal.bind(args)
        if literal.predicate == "=":
            holds = atom[1] == atom[2]
        else:
            holds = literal.predicate != "false" and atom in self._static_true
        return holds == literal.positive

    def _mask(self, literals: list[Literal], args: Sequence[str]) -> tuple[int, int]:
        pos = neg = 0
        for literal in literals:
            bit = 1 << self._fact(literal.bind(args))
            if literal.positive:
                pos |= bit
            else:
                neg |= bit
        return pos, neg

    def _build(self, schema: _Schema, args: tuple[str, ...], index: int) -> GroundAction:
        static_failed = [
            (_atom_text(lit, args), lit.positive)
            for checks in schema.static_checks
            for lit in checks
            if not self._static_holds(lit, args)
        ]
        pre_pos, pre_neg = self._mask(schema.dynamic_pre, args)
        add = delete = 0
        conditional = []
        for condition, effect in schema.effects:
            if not all(self._static_holds(c, args) for c in condition if self._is_static(c)):
                continue
            cpos, cneg = self._mask([c for c in condition if not self._is_static(c)], args)
            bit = 1 << self._fact(effect.bind(args))
            if cpos or cneg:
                conditional.append(
                    ConditionalEffect(
                        cpos, cneg, bit if effect.positive else 0, 0 if effect.positive else bit
                    )
                )
            elif effect.positive:
                add |= bit
            else:
                delete |= bit
        return GroundAction(
            index=-1 if static_failed else index,
            schema=schema.name,
            args=args,
            pre_pos=pre_pos,
            pre_neg=pre_neg,
            add=add,
            delete=delete & ~add,
            conditional=tuple(conditional),
            static_unsatisfied=tuple(static_failed),
            preconditions=tuple(
                dict.fromkeys(
                    (self._fact(lit.bind(args)), lit.positive) for lit in schema.dynamic_pre
                )
            ),
        )


def iter_bits(mask: int) -> Iterator[int]:
    """The indices of the set bits of ``mask``, lowest first."""
    while mask:
        low = mask & -mask
        yield low.bit_length() - 1
        mask ^= low


def _atom(expression: FNode) -> tuple[str, ...]:
    return (expression.fluent().name, *(str(arg.object().name) for arg in expression.args))


def _atom_text(literal: Literal, args: Sequence[str]) -> str:
    return "(" + " ".join(literal.bind(args)) + ")"


def _literals(expression: FNode, params: dict[str, int]) -> list[Literal]:
    """Flatten a conjunction of (negated) atoms and equalities into literals."""
    if expression.is_and():
        return [lit for arg in expression.args for lit in _literals(arg, params)]
    if expression.is_true():
        return []
    if expression.is_false():
        return [Literal("false", (), True)]  # never holds
    positive = not expression.is_not()
    inner = expression.arg(0) if expression.is_not() else expression
    terms = tuple(_term(arg, params) for arg in inner.args)
    if inner.is_fluent_exp():
        return [Literal(inner.fluent().name, terms, positive)]
    if inner.is_equals():
        return [Literal("=", terms, positive)]
    raise ValueError(
        f"condition {expression} is outside the supported PDDL (conjunctions of possibly "
        "negated atoms and equalities)"
    )


def _term(expression: FNode, params: dict[str, int]) -> Term:
    if expression.is_parameter_exp():
        return params[expression.parameter().name]
    if expression.is_object_exp():
        return str(expression.object().name)
    raise ValueError(f"argument {expression} is neither a parameter nor an object")


def _compile_schema(
    problem: up_model.Problem, action: up_model.Action, static: set[str]
) -> _Schema:
    params = {p.name: i for i, p in enumerate(action.parameters)}
    conditions = [lit for pre in action.preconditions for lit in _literals(pre, params)]
    static_checks: list[list[Literal]] = [[] for _ in range(max(1, len(params)))]
    dynamic = []
    for literal in conditions:
        if literal.predicate in _BUILTIN or literal.predicate in static:
            depth = max((t for t in literal.terms if isinstance(t, int)), default=0)
            static_checks[depth].append(literal)
        else:
            dynamic.append(literal)
    effects = []
    for effect in action.effects:
        condition = _literals(effect.condition, params)
        value = effect.value.is_true()
        target = _literals(effect.fluent, params)[0]
        effects.append((condition, Literal(target.predicate, target.terms, value)))
    return _Schema(
        name=action.name,
        parameter_objects=[
            [str(o.name) for o in problem.objects(p.type)] for p in action.parameters
        ],
        static_checks=static_checks,
        dynamic_pre=dynamic,
        effects=effects,
    )


def _bindings(schema: _Schema, task: GroundedTask) -> Iterator[tuple[str, ...]]:
    """Every binding of the schema's parameters that passes its static preconditions."""
    arity = len(schema.parameter_objects)
    if arity == 0:
        if all(task._static_holds(lit, ()) for lit in schema.static_checks[0]):
            yield ()
        return
    args: list[str] = []

    def extend(depth: int) -> Iterator[tuple[str, ...]]:
        for obj in schema.parameter_objects[depth]:
            args.append(obj)
            if all(task._static_holds(lit, args) for lit in schema.static_checks[depth]):
                if depth + 1 == arity:
                    yield tuple(args)
                else:
                    yield from extend(depth + 1)
            args.pop()

    yield from extend(0)
