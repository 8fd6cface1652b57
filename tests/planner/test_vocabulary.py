"""Goal-vocabulary misalignment: μ derived structurally (or by one validated LLM call), cached,
and the rewritten goal solved; Fast Downward cannot even read such a problem."""

from __future__ import annotations

import random
import re

import pytest

from evoplan_gym.llm import LLMClient, LLMConfig
from evoplan_gym.planner.blocksworld import random_vocabulary, write_instances
from evoplan_gym.planner.pddl import PDDLError, load_problem
from evoplan_gym.planner.solve import solve_problem
from evoplan_gym.planner.validator import reference_verdict
from evoplan_gym.planner.vocabulary import align_goal, load_aligned
from tests.helpers.planner_domains import LOGISTICS_DOMAIN, logistics_problem, write_pair


def test_blocksworld_misalignment_in_a_vocabulary_drawn_here_is_solved_every_time(tmp_path):
    seed = random.Random(17).randrange(10**6)
    paths = write_instances(tmp_path / "mis", "misalignment", [4, 5], count=4, seed=seed)
    domain = tmp_path / "mis" / "domain.pddl"
    with pytest.raises(PDDLError, match="on"):
        load_problem(domain, paths[0])  # what a planner without μ (Fast Downward) sees
    renamed_on = re.search(r"\((\w+) \?ob \?underob\)\)", domain.read_text())
    assert renamed_on is not None
    for path in paths:
        problem, mapping = load_aligned(domain, path, cache_dir=tmp_path / "cache")
        assert mapping is not None and mapping.mapping == {"on": renamed_on[1]}
        run = solve_problem(problem)
        assert run.solved and run.result is not None, path.name
        assert reference_verdict(problem, run.result.best.result.steps)
    assert mapping.source == "cache"  # derived once, then read back


def _renamed_logistics(tmp_path, seed: int) -> tuple[object, object, dict[str, str]]:
    """The typed logistics domain with its predicates renamed; the goal keeps the old names."""
    rng = random.Random(seed)
    names = random_vocabulary(rng)
    renames = {"at": names.clear, "in": names.holding, "in-city": names.on}
    pattern = re.compile(r"\((at|in|in-city)(?=\s)")
    domain = pattern.sub(lambda m: "(" + renames[m[1]], LOGISTICS_DOMAIN)
    problem = logistics_problem(rng)
    goal = problem.index("(:goal")
    problem = pattern.sub(lambda m: "(" + renames[m[1]], problem[:goal]) + problem[goal:]
    domain_path, problem_path = write_pair(tmp_path, domain, problem)
    return domain_path, problem_path, renames


@pytest.mark.parametrize("seed", [0, 1])
def test_typed_domain_with_several_binary_predicates_maps_by_types_and_effects(tmp_path, seed):
    domain, problem, renames = _renamed_logistics(tmp_path / str(seed), seed)
    aligned, mapping = load_aligned(domain, problem, cache_dir=tmp_path / "cache")
    assert mapping is not None and mapping.mapping == {"at": renames["at"]}
    assert mapping.source == "structural"
    run = solve_problem(aligned)
    assert run.solved and run.result is not None
    assert reference_verdict(aligned, run.result.best.result.steps)


def test_aligned_problems_pass_through_untouched(tmp_path):
    domain, problem = write_pair(tmp_path, LOGISTICS_DOMAIN, logistics_problem(random.Random(0)))
    text, mapping = align_goal(domain, problem, cache_dir=tmp_path / "cache")
    assert mapping is None and text == problem.read_text()


def test_a_goal_predicate_nothing_matches_is_an_error_naming_it(tmp_path):
    domain, problem = write_pair(
        tmp_path,
        LOGISTICS_DOMAIN,
        logistics_problem(random.Random(0)).replace("(:goal (and", "(:goal (and (shiny p0)"),
    )
    with pytest.raises(PDDLError, match=r"'shiny'.*arity 1"):
        align_goal(domain, problem, cache_dir=tmp_path / "cache")


def _llm(url: str) -> LLMClient:
    return LLMClient(LLMConfig(base_url=url, model="replay", timeout_s=2, max_retries=0))


def test_one_llm_call_gives_the_map_when_it_passes_the_structural_checks(server, tmp_path):
    url, replay = server
    domain, problem, renames = _renamed_logistics(tmp_path, 3)
    replay.replies = [(200, f'```json\n{{"at": "{renames["at"]}"}}\n```', 0.0)]
    _, mapping = align_goal(domain, problem, llm=_llm(url), cache_dir=tmp_path / "cache")
    assert mapping is not None and mapping.source == "llm"
    assert mapping.mapping == {"at": renames["at"]} and mapping.usage.total_tokens > 0
    assert len(replay.prompts) == 1 and renames["at"] in replay.prompts[0]


def test_a_wrong_llm_map_is_rejected_for_the_structural_one(server, tmp_path):
    url, replay = server
    domain, problem, renames = _renamed_logistics(tmp_path, 4)
    replay.replies = [(200, f'{{"at": "{renames["in-city"]}"}}', 0.0)]  # static: no action adds it
    _, mapping = align_goal(domain, problem, llm=_llm(url), cache_dir=tmp_path / "cache")
    assert mapping is not None and mapping.source == "structural"
    assert mapping.mapping == {"at": renames["at"]}
    assert any("fails the structural checks" in note for note in mapping.notes)
