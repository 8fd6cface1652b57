"""The symbolic proposer: feedback-driven edits with no domain names, solving Blocksworld in a
vocabulary drawn at test time, 6-15-block instances and a typed logistics domain; and the LLM
proposer against a scripted client."""

from __future__ import annotations

import inspect
import random
import re
import secrets
from pathlib import Path

import pytest

from evoplan_gym.planner import relaxed, search, symbolic_proposer
from evoplan_gym.planner.blocksworld import PLAIN, random_vocabulary, render_domain, write_instances
from evoplan_gym.planner.cascade import Cascade
from evoplan_gym.planner.evolution import EvolutionConfig
from evoplan_gym.planner.grounding import GroundedTask
from evoplan_gym.planner.pddl import load_problem
from evoplan_gym.planner.solve import solve_files
from evoplan_gym.planner.symbolic_proposer import SymbolicProposer
from evoplan_gym.planner.validator import reference_verdict
from tests.helpers.planner_domains import LOGISTICS_DOMAIN, logistics_problem, write_pair

TWO_TOWERS = """(define (problem t)
(:domain blocksworld-4ops)
(:objects a b c)
(:init (handempty) (ontable a) (on b a) (clear b) (ontable c) (clear c))
(:goal (and (on a c))))
"""


@pytest.fixture
def task(tmp_path: Path) -> GroundedTask:
    return GroundedTask.from_problem(
        load_problem(*write_pair(tmp_path, render_domain(PLAIN), TWO_TOWERS))
    )


def test_holds_no_domain_specific_names():
    source = "".join(inspect.getsource(m) for m in (symbolic_proposer, relaxed, search))
    for name in (
        "pick-up",
        "put-down",
        "stack",
        "unstack",
        "clear",
        "ontable",
        "holding",
        "handempty",
        "attack",
        "craves",
        "truck",
    ):
        assert not re.search(rf"\b{name}\b", source), name


def test_inserts_an_achiever_for_the_unsatisfied_precondition(task):
    parent = Cascade(task).evaluate("(pick-up a)\n(stack a c)")  # a is under b
    children = [SymbolicProposer(task, seed=s).propose(parent) for s in range(30)]
    inserted = [c for c in children if c.edits[0].startswith("insert achiever (unstack b a)")]
    assert inserted, [c.edits for c in children]
    assert "before step 1 (pick-up a) (lacks (clear a))" in inserted[0].edits[0]
    for child in children:  # every child answers the feedback, in at most max_edits edits
        assert 1 <= len(child.edits) <= 4


def test_repairs_a_binding_and_drops_a_failing_step(task):
    parent = Cascade(task).evaluate("(unstack b c)")  # b is on a, not c
    edits = [e for s in range(40) for e in SymbolicProposer(task, seed=s).propose(parent).edits]
    assert any(
        e.startswith("repair binding of step 1: (unstack b c) -> (unstack b a)") for e in edits
    )
    assert any(e.startswith("drop failing step 1 (unstack b c)") for e in edits)


def test_extends_toward_unmet_goals_and_drops_redundant_loops(task):
    empty = Cascade(task).evaluate("")
    child = SymbolicProposer(task, seed=0).propose(empty)
    assert child.edits[0].startswith("extend toward unmet goals")
    assert "(stack a c)" in child.edits[0]
    looping = Cascade(task).evaluate("(unstack b a)\n(stack b a)")
    edits = SymbolicProposer(task, seed=0).propose(looping).edits
    assert edits[0] == "drop redundant steps 1-2 (they return to the state after step 0)"


def test_solves_blocksworld_in_a_vocabulary_drawn_at_test_time(tmp_path):
    seed = secrets.randbits(32)
    vocabulary = random_vocabulary(random.Random(seed))
    folder = tmp_path / "renamed"
    (folder).mkdir()
    (folder / "domain.pddl").write_text(render_domain(vocabulary))
    instances = write_instances(tmp_path / "shape", "plain", [4, 5, 6, 7], count=4, seed=seed)
    for path in instances:  # the same problems, every name replaced
        text = path.read_text()
        for field_name in vocabulary.__dataclass_fields__:
            plain_name = getattr(PLAIN, field_name)
            text = re.sub(
                rf"(?<=[(\s]){re.escape(plain_name)}(?=[\s)])",
                getattr(vocabulary, field_name),
                text,
            )
        (folder / path.name).write_text(text)
        run = solve_files(
            folder / "domain.pddl", folder / path.name, config=EvolutionConfig(seed=seed % 1000)
        )
        assert run.result.solved, f"seed {seed}, {path.name}"
        assert {a.schema for a in run.task.actions} <= {
            vocabulary.pick_up,
            vocabulary.put_down,
            vocabulary.stack,
            vocabulary.unstack,
        }
        assert reference_verdict(run.problem, run.result.best.result.steps), f"seed {seed}"


def test_solves_6_to_15_blocks_with_plans_unified_planning_accepts(tmp_path):
    instances = write_instances(tmp_path, "plain", list(range(6, 16)), count=10, seed=11)
    for path in instances:
        run = solve_files(tmp_path / "domain.pddl", path)
        assert run.result.solved, path.name
        assert reference_verdict(run.problem, run.result.best.result.steps), path.name
        assert run.result.log[-1].validated_fraction == 1.0


def test_solves_a_typed_logistics_domain(tmp_path):
    rng = random.Random(5)
    for k in range(4):
        domain, problem = write_pair(tmp_path / str(k), LOGISTICS_DOMAIN, logistics_problem(rng))
        run = solve_files(domain, problem)
        assert run.result.solved and reference_verdict(run.problem, run.result.best.result.steps)
        kinds = {e.split(" ")[0] for entry in run.result.log for e in entry.edits}
        assert "extend" in kinds
