"""Blocksworld instances of any size in PlanBench's four vocabularies, seeded and deterministic.

* ``plain``: PlanBench's 4-operator domain (pick-up, put-down, stack, unstack);
* ``mystery``: the same action model in PlanBench's Mystery names (attack, succumb, overcome,
  feast; province, planet, harmony, pain, craves);
* ``randomized``: the domain, every predicate and every action renamed to random strings;
* ``misalignment``: the randomized action model with the goal left in the plain vocabulary (so
  a planner must notice that the goal names predicates the domain never defines).

>>> from evoplan_gym.planner.blocksworld import generate_problem, PLAIN
>>> import random
>>> print(generate_problem(3, random.Random(0), PLAIN, name="bw-3").splitlines()[2])
(:objects a b c)
"""

from __future__ import annotations

import itertools
import os
import random
import string
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from evoplan_gym.atomic_io import atomic_write

__all__ = [
    "MYSTERY",
    "PLAIN",
    "VARIANTS",
    "Vocabulary",
    "generate_problem",
    "random_vocabulary",
    "render_domain",
    "write_instances",
]

VARIANTS = ("plain", "mystery", "randomized", "misalignment")


@dataclass(frozen=True)
class Vocabulary:
    """The names one variant gives the domain, its five predicates and four actions."""

    domain: str
    clear: str
    ontable: str
    handempty: str
    holding: str
    on: str
    pick_up: str
    put_down: str
    stack: str
    unstack: str


PLAIN = Vocabulary(
    "blocksworld-4ops", "clear", "ontable", "handempty", "holding", "on",
    "pick-up", "put-down", "stack", "unstack",
)  # fmt: skip
MYSTERY = Vocabulary(
    "mystery-4ops", "province", "planet", "harmony", "pain", "craves",
    "attack", "succumb", "overcome", "feast",
)  # fmt: skip


def random_vocabulary(rng: random.Random, length: int = 8) -> Vocabulary:
    """Ten distinct random lower-case names (PDDL folds case), none a PDDL keyword."""
    names: set[str] = set()
    while len(names) < 10:
        names.add(rng.choice(string.ascii_lowercase) + "".join(
            rng.choices(string.ascii_lowercase + string.digits, k=length - 1)
        ))  # fmt: skip
    return Vocabulary(*sorted(names, key=lambda _: rng.random()))


def render_domain(v: Vocabulary) -> str:
    """The 4-operator domain in vocabulary ``v``, laid out as PlanBench's file."""
    return f"""(define (domain {v.domain})
  (:requirements :strips)
(:predicates ({v.clear} ?x)
             ({v.ontable} ?x)
             ({v.handempty})
             ({v.holding} ?x)
             ({v.on} ?x ?y))

(:action {v.pick_up}
  :parameters (?ob)
  :precondition (and ({v.clear} ?ob) ({v.ontable} ?ob) ({v.handempty}))
  :effect (and ({v.holding} ?ob) (not ({v.clear} ?ob)) (not ({v.ontable} ?ob))
               (not ({v.handempty}))))

(:action {v.put_down}
  :parameters  (?ob)
  :precondition ({v.holding} ?ob)
  :effect (and ({v.clear} ?ob) ({v.handempty}) ({v.ontable} ?ob)
               (not ({v.holding} ?ob))))

(:action {v.stack}
  :parameters  (?ob ?underob)
  :precondition (and ({v.clear} ?underob) ({v.holding} ?ob))
  :effect (and ({v.handempty}) ({v.clear} ?ob) ({v.on} ?ob ?underob)
               (not ({v.clear} ?underob)) (not ({v.holding} ?ob))))

(:action {v.unstack}
  :parameters  (?ob ?underob)
  :precondition (and ({v.on} ?ob ?underob) ({v.clear} ?ob) ({v.handempty}))
  :effect (and ({v.holding} ?ob) ({v.clear} ?underob)
               (not ({v.on} ?ob ?underob)) (not ({v.clear} ?ob)) (not ({v.handempty})))))
"""


def _block_names(n: int) -> list[str]:
    letters = string.ascii_lowercase
    return [letters[i] if i < len(letters) else f"b{i}" for i in range(n)]


def _random_towers(blocks: Sequence[str], rng: random.Random) -> list[list[str]]:
    """A random arrangement: each block starts a tower or goes on top of an existing one."""
    towers: list[list[str]] = []
    for block in rng.sample(list(blocks), len(blocks)):
        if not towers or rng.random() < 1.0 / (len(towers) + 1):
            towers.append([block])
        else:
            rng.choice(towers).append(block)
    return towers


def _on_facts(towers: Iterable[list[str]], on: str) -> list[str]:
    return [f"({on} {upper} {lower})" for t in towers for lower, upper in itertools.pairwise(t)]


def generate_problem(
    n_blocks: int,
    rng: random.Random,
    vocabulary: Vocabulary,
    *,
    name: str,
    goal_vocabulary: Vocabulary | None = None,
) -> str:
    """A problem: random initial towers, and a random goal arrangement's ``on`` facts.

    :param goal_vocabulary: the goal's vocabulary when it differs (Misalignment).
    :raises ValueError: fewer than 2 blocks (no ``on`` goal exists).
    """
    if n_blocks < 2:
        raise ValueError(f"n_blocks must be >= 2 for a non-trivial goal, got {n_blocks}")
    v, goal_v = vocabulary, goal_vocabulary or vocabulary
    blocks = _block_names(n_blocks)
    initial = _random_towers(blocks, rng)
    while True:
        goal = _on_facts(_random_towers(blocks, rng), v.on)
        if goal and not set(goal) <= set(_on_facts(initial, v.on)):
            break
    init = [f"({v.handempty})"]
    init += [f"({v.ontable} {t[0]})" for t in initial] + _on_facts(initial, v.on)
    init += [f"({v.clear} {t[-1]})" for t in initial]
    goal_text = [fact.replace(f"({v.on} ", f"({goal_v.on} ", 1) for fact in goal]
    return (
        f"(define (problem {name})\n(:domain {v.domain})\n(:objects {' '.join(blocks)})\n"
        "(:init\n" + "\n".join(init) + "\n)\n(:goal\n(and\n" + "\n".join(goal_text) + ")\n)\n)\n"
    )


def write_instances(
    out_dir: str | os.PathLike[str],
    variant: str,
    n_blocks: Sequence[int],
    *,
    count: int,
    seed: int = 0,
) -> list[Path]:
    """Write ``domain.pddl`` and ``instance-1..count.pddl`` of one variant into ``out_dir``.

    Instance ``k`` has ``n_blocks[(k - 1) % len(n_blocks)]`` blocks; the same seed writes the
    same files.

    :returns: the instance paths, in order.
    """
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}: expected one of {', '.join(VARIANTS)}")
    if count < 1 or not n_blocks:
        raise ValueError("count must be >= 1 and n_blocks must name at least one size")
    rng = random.Random(seed)
    vocabulary = {"plain": PLAIN, "mystery": MYSTERY}.get(variant) or random_vocabulary(rng)
    goal_vocabulary = PLAIN if variant == "misalignment" else None
    out = Path(out_dir)
    atomic_write(out / "domain.pddl", render_domain(vocabulary))
    paths = []
    for k in range(1, count + 1):
        size = n_blocks[(k - 1) % len(n_blocks)]
        text = generate_problem(
            size, rng, vocabulary, name=f"bw-{variant}-{size}-{k}", goal_vocabulary=goal_vocabulary
        )
        paths.append(atomic_write(out / f"instance-{k}.pddl", text))
    return paths
