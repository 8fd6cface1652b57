"""PDDL in, plans out: load a domain and problem with unified-planning, read and write plans.

Parsing is unified-planning's :class:`~unified_planning.io.PDDLReader`; this module only makes its
failures readable (which file, which line, what was expected) and refuses, up front and by
name, the PDDL requirements the planner does not handle. Supported: :data:`SUPPORTED_REQUIREMENTS`.

Plans are text, one ``(action arg ...)`` per line, the format VAL and Fast Downward use; ``;``
starts a comment (Fast Downward ends its plans with ``; cost = 4 (unit cost)``).

>>> steps = parse_plan_text("(pick-up a)\\n; a comment\\n(stack a b)")
>>> [str(step) for step in steps]
['(pick-up a)', '(stack a b)']
"""

from __future__ import annotations

import difflib
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import unified_planning.model as up_model
from pyparsing.exceptions import ParseBaseException
from unified_planning.exceptions import UPException
from unified_planning.io import PDDLReader
from unified_planning.plans import ActionInstance, SequentialPlan
from unified_planning.shortcuts import get_environment

from evoplan_gym.atomic_io import atomic_write

__all__ = [
    "SUPPORTED_REQUIREMENTS",
    "PDDLError",
    "PlanStep",
    "PlanSyntaxError",
    "declared_predicates",
    "format_plan",
    "from_sequential_plan",
    "load_problem",
    "parse_plan_text",
    "parse_problem_text",
    "read_pddl",
    "read_plan",
    "to_sequential_plan",
    "write_plan",
]

#: The PDDL requirements the planner's grounded simulator implements (``:adl``-free STRIPS with
#: types, negative preconditions, equality and conditional effects).
SUPPORTED_REQUIREMENTS = (
    ":strips",
    ":typing",
    ":negative-preconditions",
    ":equality",
    ":conditional-effects",
)

# unified-planning's ProblemKind features the planner handles, and for the others the PDDL
# requirement a domain author would recognise them by.
_SUPPORTED_FEATURES = {
    "ACTION_BASED",
    "FLAT_TYPING",
    "HIERARCHICAL_TYPING",
    "NEGATIVE_CONDITIONS",
    "EQUALITIES",
    "CONDITIONAL_EFFECTS",
    "STATIC_FLUENTS_IN_BOOLEAN_ASSIGNMENTS",
    "FLUENTS_IN_BOOLEAN_ASSIGNMENTS",
}
_FEATURE_REQUIREMENT = {
    "DISJUNCTIVE_CONDITIONS": ":disjunctive-preconditions",
    "EXISTENTIAL_CONDITIONS": ":existential-preconditions",
    "UNIVERSAL_CONDITIONS": ":universal-preconditions",
    "FORALL_EFFECTS": ":conditional-effects with forall",
    "CONTINUOUS_TIME": ":durative-actions",
    "DISCRETE_TIME": ":durative-actions",
    "INT_FLUENTS": ":numeric-fluents",
    "REAL_FLUENTS": ":numeric-fluents",
    "OBJECT_FLUENTS": ":object-fluents",
    "ACTIONS_COST": ":action-costs",
}
_REQUIREMENTS_SECTION = re.compile(r"\(\s*:requirements\b([^)]*)\)", re.IGNORECASE)
_PREDICATES_SECTION = re.compile(r"\(\s*:predicates\b((?:[^()]|\([^()]*\))*)\)", re.IGNORECASE)
_TOKEN = re.compile(r";[^\n]*|[()]|[^\s();]+")
_SECTIONS = frozenset({":requirements", ":types", ":constants", ":predicates", ":functions",
                       ":action", ":domain", ":objects", ":init", ":goal", ":metric", ":derived",
                       ":durative-action"})  # fmt: skip
_NESTING_HEADS = frozenset({"define", "and", "or", "not", "imply", "when", "forall", "exists",
                            "either", "=", "increase", "decrease", "assign", "scale-up",
                            "scale-down", "at", "over", "preference", "minimize", "maximize",
                            "+", "-", "*", "/", "<", ">", "<=", ">="})  # fmt: skip
_ACTION_PARTS = frozenset({":parameters", ":precondition", ":effect"})
_KEYWORDS = sorted(_SECTIONS | _ACTION_PARTS | set(SUPPORTED_REQUIREMENTS) | {
    ":adl", ":disjunctive-preconditions", ":existential-preconditions", ":quantified-preconditions",
    ":universal-preconditions", ":fluents", ":numeric-fluents", ":object-fluents", ":action-costs",
    ":durative-actions", ":derived-predicates", ":timed-initial-literals", ":preferences",
    ":constraints", ":condition", ":duration", ":vars", ":domain-axioms", ":expression-evaluation",
    ":open-world", ":true-negation", ":safety-constraints", ":continuous-effects",
    ":duration-inequalities", ":time"})  # fmt: skip
_GLUED_VARIABLE = re.compile(r"([A-Za-z0-9_-])\?")
_DECLARATION = re.compile(r"\([^()]*\)")
_PARAMETER = re.compile(r"\?[^\s()]+")
_UP_POSITION = re.compile(r"line:\s*(\d+),\s*col\s*(\d+)")
_PLAN_LINE = re.compile(r"^\(\s*([^()\s]+)((?:\s+[^()\s]+)*)\s*\)$")


class PDDLError(ValueError):
    """A PDDL file that cannot be used: its path, line and column, and what was expected there.

    :param path: the file at fault.
    :param message: what is wrong.
    :param line: 1-based line, when known.
    :param column: 1-based column, when known.
    :param expected: what would have been valid there, phrased as a fix.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        message: str,
        *,
        line: int | None = None,
        column: int | None = None,
        expected: str | None = None,
    ) -> None:
        self.path, self.line, self.column, self.expected = str(path), line, column, expected
        where = self.path + (f":{line}" if line else "") + (f":{column}" if column else "")
        super().__init__(f"{where}: {message}" + (f" (expected {expected})" if expected else ""))


class PlanSyntaxError(ValueError):
    """A plan line that is not ``(action arg ...)``; names the source and the line."""

    def __init__(self, source: str, line: int, text: str, expected: str) -> None:
        self.source, self.line, self.text, self.expected = source, line, text, expected
        super().__init__(
            f"{source}:{line}: cannot read {text!r} as a plan step (expected {expected})"
        )


@dataclass(frozen=True)
class PlanStep:
    """One plan line: an action name and its object arguments, lower case as PDDL reads them."""

    action: str
    args: tuple[str, ...] = ()

    def __str__(self) -> str:
        return "(" + " ".join((self.action, *self.args)) + ")"


def load_problem(
    domain: str | os.PathLike[str], problem: str | os.PathLike[str]
) -> up_model.Problem:
    """Parse ``domain`` and ``problem`` with unified-planning and check the requirements.

    :raises FileNotFoundError: a file is missing.
    :raises PDDLError: a file does not parse, or uses a requirement the planner lacks.
    """
    domain_path, problem_path = Path(domain), Path(problem)
    return parse_problem_text(domain_path, _read(domain_path), problem_path, _read(problem_path))


def parse_problem_text(
    domain_path: str | os.PathLike[str],
    domain_text: str,
    problem_path: str | os.PathLike[str],
    problem_text: str,
) -> up_model.Problem:
    """:func:`load_problem` on texts already read (e.g. a goal rewritten in the domain's
    vocabulary); the paths only name the files in errors."""
    domain_path, problem_path = Path(domain_path), Path(problem_path)
    domain_text = _distinct_predicate_parameters(domain_text)
    _check_declared_requirements(domain_path, domain_text)
    get_environment().credits_stream = None
    try:
        parsed = PDDLReader().parse_problem_string(domain_text, problem_text)
    except (ParseBaseException, SyntaxError, UPException, KeyError, AssertionError) as error:
        raise _located(error, domain_path, domain_text, problem_path, problem_text) from None
    _check_used_features(domain_path, parsed)
    return parsed


def read_pddl(path: str | os.PathLike[str]) -> str:
    """A PDDL file's text as the loader reads it (see :func:`load_problem`)."""
    return _read(Path(path))


def _read(path: Path) -> str:
    """The file's text, with a space put before a variable glued to a name (IPC zenotravel
    writes ``(aircraft?a)``; PDDL names cannot contain ``?``, so this changes no meaning)."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such PDDL file")
    return _GLUED_VARIABLE.sub(r"\1 ?", path.read_text(encoding="utf-8-sig"))


def _distinct_predicate_parameters(text: str) -> str:
    """Rename repeated parameter names in ``:predicates`` (IPC logistics declares ``(in ?obj
    ?obj)``), which unified-planning would otherwise merge into one, changing the arity."""
    section = _PREDICATES_SECTION.search(text)
    if section is None:
        return text

    def distinct(declaration: re.Match[str]) -> str:
        seen: dict[str, int] = {}

        def rename(parameter: re.Match[str]) -> str:
            name = parameter[0].lower()
            seen[name] = seen.get(name, 0) + 1
            return parameter[0] if seen[name] == 1 else f"{parameter[0]}-{seen[name]}"

        return _PARAMETER.sub(rename, declaration[0])

    body = _DECLARATION.sub(distinct, section[1])
    return text[: section.start(1)] + body + text[section.end(1) :]


def declared_predicates(domain_text: str) -> set[str]:
    """The predicate names a domain's ``:predicates`` section declares (lower case)."""
    section = _PREDICATES_SECTION.search(domain_text)
    if section is None:
        return set()
    return {
        d[0][1:].split()[0].lower() for d in _DECLARATION.finditer(section[1]) if d[0][1:].split()
    }


def _check_declared_requirements(path: Path, text: str) -> None:
    """Reject a declared requirement outside :data:`SUPPORTED_REQUIREMENTS`, naming its line."""
    for section in _REQUIREMENTS_SECTION.finditer(text):
        for requirement in section.group(1).lower().split():
            if requirement not in SUPPORTED_REQUIREMENTS:
                line = text.count("\n", 0, section.start()) + 1
                raise PDDLError(
                    path,
                    f"requirement {requirement} is not supported by the planner",
                    line=line,
                    expected=f"only {' '.join(SUPPORTED_REQUIREMENTS)}",
                )


def _check_used_features(path: Path, problem: up_model.Problem) -> None:
    """Catch features used without being declared (UP infers them from the parsed model)."""
    unsupported = sorted(set(problem.kind.features) - _SUPPORTED_FEATURES)
    if unsupported:
        names = ", ".join(_FEATURE_REQUIREMENT.get(f, f.lower()) for f in unsupported)
        raise PDDLError(
            path,
            f"uses {names}, which the planner does not support",
            expected=f"a domain within {' '.join(SUPPORTED_REQUIREMENTS)}",
        )


def _structure_error(path: Path, text: str) -> PDDLError | None:
    """A misspelt keyword (with a did-you-mean) or the opening parenthesis left unclosed.

    unified-planning's parser reports where it gave up, which for a missing ``)`` is often far
    below the culprit; the section and action keywords say where each list should have closed.
    """
    stack: list[tuple[int, int, str | None]] = []  # open parentheses: line, column, head
    after_open = False
    for match in _TOKEN.finditer(text):
        token = match[0]
        line = text.count("\n", 0, match.start()) + 1
        column = match.start() - text.rfind("\n", 0, match.start())
        if token.startswith(";"):
            continue
        if token == "(":
            if stack and stack[-1][2] is not None and _is_atom_head(stack[-1][2]):
                return _unclosed(path, stack[-1], f"before the '(' at line {line}")
            stack.append((line, column, None))
            after_open = True
            continue
        if token == ")":
            if not stack:
                return PDDLError(path, "unmatched ')'", line=line, column=column,
                                 expected="one ')' per '('")  # fmt: skip
            stack.pop()
            after_open = False
            continue
        word = token.lower()
        if not word.startswith(":"):
            if after_open:
                stack[-1] = (*stack[-1][:2], word)
            after_open = False
            continue
        if word not in _KEYWORDS:
            close = difflib.get_close_matches(word, _KEYWORDS, n=1, cutoff=0.75)
            if close:
                return PDDLError(path, f"unknown keyword {token}; did you mean {close[0]}?",
                                 line=line, column=column, expected=close[0])  # fmt: skip
        if after_open:
            stack[-1] = (*stack[-1][:2], word)
        after_open = False
        unclosed = None
        if word in _SECTIONS and stack and stack[-1][2] == word:
            if len(stack) > 2:
                unclosed = stack[1]
        elif word in _ACTION_PARTS:
            heads = [entry[2] for entry in stack]
            if ":action" in heads and heads[-1] != ":action":
                unclosed = stack[len(heads) - heads[::-1].index(":action")]
        if unclosed is not None:
            return _unclosed(path, unclosed, f"before {token} at line {line}")
    if stack:
        return _unclosed(path, stack[1] if len(stack) > 1 else stack[0], "by the end of the file")
    return None


def _is_atom_head(word: str) -> bool:
    """Whether a list headed by ``word`` is an atom ``(pred arg ...)``, which nests nothing."""
    return not word.startswith((":", "?")) and word not in _NESTING_HEADS


def _unclosed(path: Path, entry: tuple[int, int, str | None], where: str) -> PDDLError:
    line, column, head = entry
    what = f"'({head}'" if head else "'('"
    return PDDLError(path, f"{what} opened here is not closed {where}", line=line,
                     column=column, expected="a matching ')'")  # fmt: skip


def _located(
    error: Exception,
    domain_path: Path,
    domain_text: str,
    problem_path: Path,
    problem_text: str = "",
) -> PDDLError:
    """Say which file ``error`` is in (re-parsing the domain alone tells) and where."""
    try:
        PDDLReader().parse_problem_string(domain_text)
        path, text = problem_path, problem_text
    except (ParseBaseException, SyntaxError, UPException, KeyError, AssertionError):
        path, text = domain_path, domain_text
    message = str(error).split("\n")[0]
    structural = _structure_error(path, text) if text else None
    if structural is not None:
        return structural
    if isinstance(error, ParseBaseException):
        return PDDLError(
            path,
            f"syntax error near {error.line.strip()!r}",
            line=error.lineno,
            column=error.col,
            expected=error.msg.removeprefix("Expected ").split(", found")[0],
        )
    position = _UP_POSITION.search(str(error))
    line, column = (int(position[1]), int(position[2])) if position else (None, None)
    expected = None
    if "Not able to handle" in message:
        expected = "a predicate declared in the domain's :predicates, with its arity"
        used = re.search(r"Not able to handle: \(?([^\s()]+)", message)
        declared = sorted(declared_predicates(domain_text))
        close = difflib.get_close_matches(used[1].lower(), declared, n=1) if used else []
        if close and used and close[0] != used[1].lower():
            expected += f"; did you mean {close[0]}?"
    elif "Undefined name" in message or "invalid expression" in message:
        expected = "an action parameter, a domain constant or an object of the problem"
    return PDDLError(
        path, message.split(" found at line")[0], line=line, column=column, expected=expected
    )


def parse_plan_text(text: str, source: str = "<plan>") -> list[PlanStep]:
    """Read a plan: one ``(action arg ...)`` per line; blank lines and ``;`` comments skipped.

    :raises PlanSyntaxError: a line is not of that form, naming ``source`` and the line.
    """
    steps: list[PlanStep] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split(";", 1)[0].strip()
        if not line:
            continue
        match = _PLAN_LINE.match(line)
        if match is None:
            raise PlanSyntaxError(source, number, raw.strip(), "'(action-name arg ...)'")
        steps.append(PlanStep(match[1].lower(), tuple(match[2].lower().split())))
    return steps


def read_plan(path: str | os.PathLike[str]) -> list[PlanStep]:
    """Read a plan file (see :func:`parse_plan_text`)."""
    return parse_plan_text(Path(path).read_text(encoding="utf-8"), source=str(path))


def format_plan(steps: Iterable[PlanStep]) -> str:
    """The plan as text, one step per line, with a trailing newline when non-empty."""
    return "".join(f"{step}\n" for step in steps)


def write_plan(path: str | os.PathLike[str], steps: Iterable[PlanStep]) -> Path:
    """Write a plan file atomically."""
    return atomic_write(path, format_plan(steps))


def to_sequential_plan(problem: up_model.Problem, steps: Sequence[PlanStep]) -> SequentialPlan:
    """unified-planning's plan object for ``steps`` (for its validator and writers).

    :raises ValueError: a step names an action or object the problem lacks.
    """
    instances = []
    for number, step in enumerate(steps, start=1):
        if not problem.has_action(step.action):
            raise ValueError(f"step {number} {step}: the problem has no action {step.action!r}")
        try:
            objects = [problem.object(name) for name in step.args]
        except UPException as error:
            raise ValueError(f"step {number} {step}: {error}") from None
        instances.append(ActionInstance(problem.action(step.action), objects))
    return SequentialPlan(instances)


def from_sequential_plan(plan: SequentialPlan) -> list[PlanStep]:
    """Our steps for a unified-planning plan (e.g. one Fast Downward returned)."""
    return [
        PlanStep(instance.action.name, tuple(str(arg) for arg in instance.actual_parameters))
        for instance in plan.actions
    ]
