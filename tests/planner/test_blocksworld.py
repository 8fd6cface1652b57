"""Blocksworld instances: seeded, any size, in PlanBench's plain and mystery names, randomized,
and misaligned (whose plain-vocabulary goal the loader rejects by name)."""

from __future__ import annotations

import re

import pytest

from evoplan_gym.planner.blocksworld import MYSTERY, PLAIN, VARIANTS, write_instances
from evoplan_gym.planner.grounding import GroundedTask
from evoplan_gym.planner.pddl import PDDLError, load_problem

PLAIN_NAMES = {"clear", "ontable", "handempty", "holding", "on", "pick-up", "put-down", "stack",
               "unstack", "blocksworld-4ops"}  # fmt: skip


def _names(text: str) -> set[str]:
    return set(re.findall(r"\((?:domain |problem |:action )?([a-z][\w-]*)", text)) | set(
        re.findall(r":action ([\w-]+)", text)
    )


def test_same_seed_same_files(tmp_path):
    first = write_instances(tmp_path / "a", "randomized", [4, 5], count=3, seed=9)
    second = write_instances(tmp_path / "b", "randomized", [4, 5], count=3, seed=9)
    other = write_instances(tmp_path / "c", "randomized", [4, 5], count=3, seed=10)
    assert [p.read_text() for p in first] == [p.read_text() for p in second]
    assert (tmp_path / "a/domain.pddl").read_text() == (tmp_path / "b/domain.pddl").read_text()
    assert [p.read_text() for p in first] != [p.read_text() for p in other]


@pytest.mark.parametrize("size", [2, 6, 15, 30])
def test_any_size_loads_with_that_many_blocks(tmp_path, size):
    (path,) = write_instances(tmp_path, "plain", [size], count=1, seed=size)
    problem = load_problem(tmp_path / "domain.pddl", path)
    task = GroundedTask.from_problem(problem)
    assert len(problem.all_objects) == size
    assert not task.is_goal(task.initial_state)


def test_mystery_uses_planbench_names(tmp_path):
    write_instances(tmp_path, "mystery", [4], count=1)
    domain = (tmp_path / "domain.pddl").read_text()
    for name in ("attack", "succumb", "overcome", "feast", "province", "planet", "harmony",
                 "pain", "craves"):  # fmt: skip
        assert f":action {name}\n" in domain or f"({name}" in domain
    assert (MYSTERY.pick_up, MYSTERY.put_down, MYSTERY.stack, MYSTERY.unstack) == (
        "attack",
        "succumb",
        "overcome",
        "feast",
    )
    assert (MYSTERY.clear, MYSTERY.ontable, MYSTERY.handempty, MYSTERY.holding, MYSTERY.on) == (
        "province",
        "planet",
        "harmony",
        "pain",
        "craves",
    )
    assert not PLAIN_NAMES & _names(domain)


def test_randomized_renames_domain_predicates_and_actions(tmp_path):
    (path,) = write_instances(tmp_path, "randomized", [5], count=1, seed=2)
    text = (tmp_path / "domain.pddl").read_text() + path.read_text()
    assert not PLAIN_NAMES & _names(text)
    assert load_problem(tmp_path / "domain.pddl", path).actions


def test_misalignment_goal_is_in_the_plain_vocabulary(tmp_path):
    (path,) = write_instances(tmp_path, "misalignment", [4], count=1, seed=2)
    goal = path.read_text().split("(:goal")[1]
    assert f"({PLAIN.on} " in goal
    with pytest.raises(PDDLError, match=r"\(on ") as caught:
        load_problem(tmp_path / "domain.pddl", path)
    assert caught.value.path == str(path)


def test_bad_arguments_are_rejected(tmp_path):
    assert VARIANTS == ("plain", "mystery", "randomized", "misalignment")
    with pytest.raises(ValueError, match="unknown variant 'odd'"):
        write_instances(tmp_path, "odd", [4], count=1)
    with pytest.raises(ValueError, match="n_blocks must be >= 2"):
        write_instances(tmp_path, "plain", [1], count=1)
