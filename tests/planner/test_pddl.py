"""PDDL loading through unified-planning: clear errors (file, line, expected), requirement checks,
and plan files one ``(action arg ...)`` per line."""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from evoplan_gym.planner.blocksworld import PLAIN, generate_problem, render_domain
from evoplan_gym.planner.pddl import (
    PDDLError,
    PlanStep,
    PlanSyntaxError,
    format_plan,
    from_sequential_plan,
    load_problem,
    parse_plan_text,
    read_plan,
    to_sequential_plan,
    write_plan,
)
from tests.helpers.planner_domains import write_pair

TWO_BLOCKS = """(define (problem two) (:domain blocksworld-4ops) (:objects a b)
(:init (handempty) (ontable a) (ontable b) (clear a) (clear b))
(:goal (and (on a b))))
"""


@pytest.fixture
def blocks(tmp_path: Path) -> tuple[Path, Path]:
    domain, problem = tmp_path / "domain.pddl", tmp_path / "p.pddl"
    domain.write_text(render_domain(PLAIN))
    problem.write_text(generate_problem(4, random.Random(1), PLAIN, name="p"))
    return domain, problem


def test_loads_a_problem_through_unified_planning(blocks):
    problem = load_problem(*blocks)
    assert {a.name for a in problem.actions} == {"pick-up", "put-down", "stack", "unstack"}
    assert len(problem.all_objects) == 4


def test_syntax_error_names_the_problem_file_line_and_expected(blocks, tmp_path):
    domain, problem = blocks
    lines = problem.read_text().splitlines()
    number = next(i for i, line in enumerate(lines) if line.startswith("(on ")) + 1
    lines[number - 1] = lines[number - 1].rstrip(")")
    broken = tmp_path / "broken.pddl"
    broken.write_text("\n".join(lines) + "\n")
    with pytest.raises(PDDLError) as caught:
        load_problem(domain, broken)
    error = caught.value
    assert error.path == str(broken) and error.line is not None and error.line >= number
    assert error.expected and "')'" in error.expected
    assert str(broken) in str(error)


def test_undefined_predicate_names_the_file_and_line(blocks, tmp_path):
    domain, problem = blocks
    text = problem.read_text()
    goal_line = text[: text.index("(:goal")].count("\n") + 3
    bad = tmp_path / "bad.pddl"
    bad.write_text(text.replace("(:goal\n(and\n(on ", "(:goal\n(and\n(onn ", 1))
    with pytest.raises(PDDLError) as caught:
        load_problem(domain, bad)
    assert caught.value.path == str(bad) and caught.value.line == goal_line
    assert "onn" in str(caught.value) and "predicate declared" in str(caught.value)


def test_domain_errors_name_the_domain_file(blocks, tmp_path):
    domain, problem = blocks
    bad = tmp_path / "domain-bad.pddl"
    bad.write_text(domain.read_text().replace("(holding ?ob))", "(holding ?nope))", 1))
    with pytest.raises(PDDLError) as caught:
        load_problem(bad, problem)
    assert caught.value.path == str(bad) and caught.value.line is not None


@pytest.mark.parametrize("requirement", [":durative-actions", ":numeric-fluents", ":adl"])
def test_unsupported_requirement_is_rejected_by_name(blocks, tmp_path, requirement):
    domain, problem = blocks
    bad = tmp_path / "d.pddl"
    bad.write_text(domain.read_text().replace(":strips", f":strips {requirement}"))
    with pytest.raises(PDDLError) as caught:
        load_problem(bad, problem)
    assert requirement in str(caught.value) and caught.value.line == 2
    assert ":negative-preconditions" in str(caught.value)  # says what is supported


def test_undeclared_unsupported_feature_is_rejected(blocks, tmp_path):
    domain, problem = blocks
    bad = tmp_path / "d.pddl"
    bad.write_text(
        domain.read_text().replace(
            ":precondition (holding ?ob)", ":precondition (or (holding ?ob) (handempty))"
        )
    )
    with pytest.raises(PDDLError, match="disjunctive-preconditions"):
        load_problem(bad, problem)


def test_missing_file_is_a_file_not_found_error(blocks, tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nope.pddl"):
        load_problem(blocks[0], tmp_path / "nope.pddl")


def test_plan_text_round_trips_through_a_file(tmp_path):
    steps = [PlanStep("pick-up", ("a",)), PlanStep("stack", ("a", "b"))]
    path = write_plan(tmp_path / "plan.txt", steps)
    assert path.read_text() == "(pick-up a)\n(stack a b)\n"
    assert read_plan(path) == steps
    assert parse_plan_text("(PICK-UP A)\n\n; cost = 1 (unit cost)\n") == steps[:1]
    assert format_plan([]) == ""


def test_plan_syntax_error_names_source_and_line():
    with pytest.raises(PlanSyntaxError) as caught:
        parse_plan_text("(pick-up a)\npick-up b\n", source="plan.txt")
    assert caught.value.line == 2 and "plan.txt:2" in str(caught.value)


def test_converts_to_and_from_unified_planning_plans(blocks):
    problem = load_problem(*blocks)
    steps = [PlanStep("unstack", ("b", "a"))]
    plan = to_sequential_plan(problem, steps)
    assert from_sequential_plan(plan) == steps
    with pytest.raises(ValueError, match=r"step 1 .*no action 'fly'"):
        to_sequential_plan(problem, [PlanStep("fly", ("a",))])


def test_an_unclosed_parenthesis_is_reported_where_it_opens(tmp_path):
    domain = render_domain(PLAIN).replace(
        ":parameters  (?ob ?underob)\n  :precondition (and (clear",
        ":parameters  (?ob ?underob\n  :precondition (and (clear",
        1,
    )
    opened = next(i for i, line in enumerate(domain.splitlines(), 1) if line.endswith("?underob"))
    with pytest.raises(
        PDDLError, match=r"'\(\?ob' opened here is not closed before :precondition"
    ) as error:
        load_problem(*write_pair(tmp_path, domain, TWO_BLOCKS))
    assert error.value.line == opened


def test_a_misspelt_keyword_or_predicate_gets_a_did_you_mean(tmp_path):
    domain = render_domain(PLAIN).replace(
        ":precondition (holding ?ob)", ":precondtion (holding ?ob)"
    )
    with pytest.raises(PDDLError, match="unknown keyword :precondtion; did you mean :precondition"):
        load_problem(*write_pair(tmp_path / "a", domain, TWO_BLOCKS))
    domain = render_domain(PLAIN).replace("(not (holding ?ob)))", "(not (holdin ?ob)))", 1)
    with pytest.raises(PDDLError, match="did you mean holding"):
        load_problem(*write_pair(tmp_path / "b", domain, TWO_BLOCKS))


def test_ipc_quirks_load(tmp_path):
    # logistics declares (in ?obj ?obj); zenotravel writes (aircraft?a)
    domain = """(define (domain quirks) (:requirements :strips)
      (:predicates (in ?obj ?obj) (thing?x))
      (:action put :parameters (?a ?b) :precondition (and (thing?a) (thing ?b))
        :effect (in ?a ?b)))"""
    problem = """(define (problem q) (:domain quirks) (:objects x y)
      (:init (thing x) (thing y)) (:goal (in x y)))"""
    parsed = load_problem(*write_pair(tmp_path, domain, problem))
    assert [len(f.signature) for f in parsed.fluents] == [2, 1]
