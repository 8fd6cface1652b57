"""The LLM proposer against a real local HTTP server speaking the chat-completions API.

The server (``http.server`` in a thread, on 127.0.0.1) replays fixed replies the way a model
would send them: correct plans in code fences, numbered lists, prose and ``<think>`` blocks,
junk, refusals, a slow reply past the client's timeout and HTTP errors. The real ``openai``
client (through :class:`evoplan_gym.llm.LLMClient`) talks to it.
"""

from __future__ import annotations

import pytest

from evoplan_gym.llm import LLMClient, LLMConfig
from evoplan_gym.planner.blocksworld import PLAIN, render_domain
from evoplan_gym.planner.cascade import Cascade
from evoplan_gym.planner.evolution import EvolutionConfig, evolve
from evoplan_gym.planner.grounding import GroundedTask
from evoplan_gym.planner.llm_proposer import LLMProposer, parse_reply
from evoplan_gym.planner.pddl import PlanStep, load_problem
from evoplan_gym.planner.symbolic_proposer import SymbolicProposer
from evoplan_gym.planner.validator import reference_verdict
from tests.helpers.planner_domains import write_pair

TWO_TOWERS = """(define (problem two)
(:domain blocksworld-4ops)
(:objects a b c)
(:init (handempty) (ontable a) (on b a) (clear b) (ontable c) (clear c))
(:goal (and (on a c))))
"""
PLAN = "(unstack b a)\n(put-down b)\n(pick-up a)\n(stack a c)"


@pytest.fixture
def task_files(tmp_path):
    return write_pair(tmp_path, render_domain(PLAIN), TWO_TOWERS)


def _proposer(url: str, files, fallback: bool) -> tuple[LLMProposer, LLMClient, GroundedTask]:
    domain, problem = files
    task = GroundedTask.from_problem(load_problem(domain, problem))
    client = LLMClient(LLMConfig(base_url=url, model="replay", timeout_s=0.3, max_retries=0))
    proposer = LLMProposer(
        client,
        domain.read_text(),
        problem.read_text(),
        fallback=SymbolicProposer(task, seed=0) if fallback else None,
        action_names=task.schema_actions,
    )
    return proposer, client, task


def test_lenient_reading_of_fences_numbering_prose_and_think_blocks():
    names = ["pick-up", "put-down", "stack", "unstack"]
    expected = [PlanStep("unstack", ("b", "a")), PlanStep("stack", ("a", "c"))]
    for reply in [
        "```pddl\n(unstack b a)\n(stack a c)\n```",
        "Here is the plan (simple):\n1. (unstack b a)\n2. (stack a c)\nThis reaches the goal.",
        "<think>maybe (pick-up a) first?</think>\nStep 1: (UNSTACK b a)\nStep 2: (stack a c)",
        '{"plan": ["(unstack b a)", "(stack a c)"]}',
    ]:
        assert parse_reply(reply, action_names=names) == expected, reply
    parent = [PlanStep("unstack", ("b", "a")), PlanStep("pick-up", ("a",))]
    edit = '{"edits": [{"op": "replace", "step": 2, "action": "(stack a c)"}]}'
    assert parse_reply(edit, parent, names) == expected
    assert isinstance(parse_reply("I cannot help with that.", action_names=names), str)
    assert isinstance(parse_reply("", action_names=names), str)


def test_solves_when_the_replayed_replies_are_correct_and_counts_the_servers_tokens(
    server, task_files
):
    url, replay = server
    replay.replies = [
        (200, "<think>b is on a</think>\n```\n(unstack b a)\n(pick-up a)\n```", 0.0),
        (200, f"Sure! The repaired plan:\n{PLAN}\nDone.", 0.0),
    ]
    proposer, client, task = _proposer(url, task_files, fallback=False)
    result = evolve(Cascade(task), proposer, config=EvolutionConfig(max_iterations=5))
    assert result.solved and result.iterations == 1
    assert "has an unsatisfied precondition at time 2" in replay.prompts[1]
    assert result.usage.total_tokens == replay.usage_sent == client.usage.total_tokens > 0
    assert result.usage.requests == 2
    problem = load_problem(*task_files)
    assert reference_verdict(problem, result.best.result.steps)


def test_junk_slow_and_error_replies_degrade_to_the_offline_result(server, task_files):
    url, replay = server
    replay.replies = [
        (200, "too late", 1.0),
        (500, "", 0.0),
    ] + [(200, "I'm sorry, I can't plan that.", 0.0)] * 40
    proposer, _, task = _proposer(url, task_files, fallback=True)
    config = EvolutionConfig(max_iterations=40, improve_s=0)
    ours = evolve(Cascade(task), proposer, config=config)
    offline = evolve(Cascade(task), SymbolicProposer(task, seed=0), config=config)
    assert ours.solved and offline.solved
    assert ours.best.result.steps == offline.best.result.steps
    reasons = [entry.edits[0] for entry in ours.log]
    assert reasons[0].startswith("LLM request failed") and "timed out" in reasons[0]
    assert reasons[1].startswith("LLM request failed") and "HTTP 500" in reasons[1]
    assert all(r.startswith("LLM reply unusable") for r in reasons[2:])
    assert ours.usage.total_tokens == replay.usage_sent


def test_without_a_fallback_an_unusable_reply_keeps_the_parent(server, task_files):
    url, replay = server
    replay.replies = [
        (200, "(unstack b a)", 0.0),
        (500, "", 0.0),
        (200, "(unstack b a", 0.0),
        (200, PLAN, 0.0),
    ]
    proposer, _, task = _proposer(url, task_files, fallback=False)
    result = evolve(Cascade(task), proposer, config=EvolutionConfig(max_iterations=5))
    assert result.solved and result.iterations == 3
    assert result.log[1].edits[0].startswith("LLM request failed")
    assert result.log[2].edits[0].startswith("LLM reply unusable")
    assert result.log[1].steps == result.log[2].steps == 1  # the parent's plan, scored again
