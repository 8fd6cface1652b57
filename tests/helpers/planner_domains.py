"""PDDL written for the planner tests: a typed logistics domain and a domain that uses negative
preconditions, equality and conditional effects, with seeded problem generators."""

from __future__ import annotations

import random
from pathlib import Path

LOGISTICS_DOMAIN = """(define (domain logistics-small)
  (:requirements :strips :typing)
  (:types truck airplane - vehicle
          package vehicle - physobj
          airport location - place
          city place physobj - object)
  (:predicates (in-city ?loc - place ?city - city)
               (at ?obj - physobj ?loc - place)
               (in ?pkg - package ?veh - vehicle))
  (:action load-truck
    :parameters (?pkg - package ?truck - truck ?loc - place)
    :precondition (and (at ?truck ?loc) (at ?pkg ?loc))
    :effect (and (not (at ?pkg ?loc)) (in ?pkg ?truck)))
  (:action load-airplane
    :parameters (?pkg - package ?airplane - airplane ?loc - place)
    :precondition (and (at ?pkg ?loc) (at ?airplane ?loc))
    :effect (and (not (at ?pkg ?loc)) (in ?pkg ?airplane)))
  (:action unload-truck
    :parameters (?pkg - package ?truck - truck ?loc - place)
    :precondition (and (at ?truck ?loc) (in ?pkg ?truck))
    :effect (and (not (in ?pkg ?truck)) (at ?pkg ?loc)))
  (:action unload-airplane
    :parameters (?pkg - package ?airplane - airplane ?loc - place)
    :precondition (and (in ?pkg ?airplane) (at ?airplane ?loc))
    :effect (and (not (in ?pkg ?airplane)) (at ?pkg ?loc)))
  (:action drive-truck
    :parameters (?truck - truck ?loc-from - place ?loc-to - place ?city - city)
    :precondition (and (at ?truck ?loc-from) (in-city ?loc-from ?city) (in-city ?loc-to ?city))
    :effect (and (not (at ?truck ?loc-from)) (at ?truck ?loc-to)))
  (:action fly-airplane
    :parameters (?airplane - airplane ?loc-from - airport ?loc-to - airport)
    :precondition (at ?airplane ?loc-from)
    :effect (and (not (at ?airplane ?loc-from)) (at ?airplane ?loc-to))))
"""

LAMPS_DOMAIN = """(define (domain lamps)
  (:requirements :strips :typing :negative-preconditions :equality :conditional-effects)
  (:types lamp room)
  (:predicates (lit ?l - lamp) (in ?l - lamp ?r - room) (at ?r - room)
               (wired ?a - lamp ?b - lamp))
  (:action toggle
    :parameters (?l - lamp ?r - room)
    :precondition (and (at ?r) (in ?l ?r))
    :effect (and (when (lit ?l) (not (lit ?l))) (when (not (lit ?l)) (lit ?l))))
  (:action move
    :parameters (?from - room ?to - room)
    :precondition (and (at ?from) (not (= ?from ?to)))
    :effect (and (not (at ?from)) (at ?to)))
  (:action light-pair
    :parameters (?a - lamp ?b - lamp ?r - room)
    :precondition (and (at ?r) (in ?a ?r) (not (lit ?a)) (not (= ?a ?b)) (wired ?a ?b))
    :effect (and (lit ?a) (when (not (lit ?b)) (lit ?b)))))
"""


def logistics_problem(rng: random.Random, cities: int = 3, packages: int = 4) -> str:
    """Each city has an airport, a depot and a truck; one airplane; packages go anywhere."""
    airports = [f"ap{c}" for c in range(cities)]
    depots = [f"dp{c}" for c in range(cities)]
    places = airports + depots
    objects = (
        [f"c{c} - city" for c in range(cities)]
        + [f"{a} - airport" for a in airports]
        + [f"{d} - location" for d in depots]
        + [f"t{c} - truck" for c in range(cities)]
        + ["plane - airplane"]
        + [f"p{k} - package" for k in range(packages)]
    )
    init = [f"(in-city ap{c} c{c})" for c in range(cities)]
    init += [f"(in-city dp{c} c{c})" for c in range(cities)]
    init += [f"(at t{c} {rng.choice([f'ap{c}', f'dp{c}'])})" for c in range(cities)]
    init += [f"(at plane {rng.choice(airports)})"]
    goal = []
    for k in range(packages):
        start, end = rng.sample(places, 2)
        init.append(f"(at p{k} {start})")
        goal.append(f"(at p{k} {end})")
    return (
        "(define (problem logistics-gen)\n(:domain logistics-small)\n(:objects "
        + " ".join(objects)
        + ")\n(:init "
        + " ".join(init)
        + ")\n(:goal (and "
        + " ".join(goal)
        + ")))\n"
    )


def lamps_problem(rng: random.Random, lamps: int = 4, rooms: int = 3) -> str:
    """Lamps spread over rooms, some wired in pairs; the goal lights some and darkens others."""
    objects = [f"l{i} - lamp" for i in range(lamps)] + [f"r{j} - room" for j in range(rooms)]
    init = ["(at r0)"] + [f"(in l{i} r{rng.randrange(rooms)})" for i in range(lamps)]
    init += [f"(lit l{i})" for i in range(lamps) if rng.random() < 0.5]
    init += [f"(wired l{i} l{(i + 1) % lamps})" for i in range(0, lamps, 2)]
    goal = [f"(lit l{i})" if rng.random() < 0.6 else f"(not (lit l{i}))" for i in range(lamps)]
    return (
        "(define (problem lamps-gen)\n(:domain lamps)\n(:objects "
        + " ".join(objects)
        + ")\n(:init "
        + " ".join(init)
        + ")\n(:goal (and "
        + " ".join(goal)
        + ")))\n"
    )


def write_pair(folder: Path, domain: str, problem: str, name: str = "p") -> tuple[Path, Path]:
    """Write a domain and a problem file into ``folder``; return their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    domain_path, problem_path = folder / "domain.pddl", folder / f"{name}.pddl"
    domain_path.write_text(domain)
    problem_path.write_text(problem)
    return domain_path, problem_path
