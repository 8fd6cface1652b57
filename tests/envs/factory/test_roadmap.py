"""The shipped roadmap: why the loop's plans, which minimise actions, also minimise metres.

The planner returns plans with the fewest actions, not the fewest metres. On this roadmap (a
ladder: aisles between a south and a north cross aisle) that is the same thing, with every edge
open and with any one edge blocked (what a ``route-blocked`` fact does): every fewest-moves
route between two waypoints is a shortest route in metres. Checked by breadth-first search
(moves) and Dijkstra (metres) over the edges of the shipped problem files.
"""

from __future__ import annotations

import heapq
import itertools
import math
import re

import pytest

from evoplan_gym.envs.factory import warehouse as w


def _edges(mission: str) -> set[tuple[str, str]]:
    text = w.mission_path(mission).read_text()
    return set(re.findall(r"\(edge\s+(\w+)\s+(\w+)\)", text))


def _metres(a: str, b: str) -> float:
    return math.dist(w.WAYPOINTS[a], w.WAYPOINTS[b])


def _longest_fewest_moves(edges: set[tuple[str, str]], source: str) -> dict[str, float]:
    """Per reachable waypoint, the most metres any fewest-moves route from ``source`` takes."""
    hops, longest, frontier = {source: 0}, {source: 0.0}, [source]
    while frontier:
        nxt = []
        for a in frontier:
            for x, b in edges:
                if x == a and b not in hops:
                    hops[b] = hops[a] + 1
                    nxt.append(b)
        for b in nxt:  # the predecessors of b one move nearer the source
            nearer = [a for a, y in edges if y == b and hops.get(a) == hops[b] - 1]
            longest[b] = max(longest[a] + _metres(a, b) for a in nearer)
        frontier = nxt
    return longest


def _shortest(edges: set[tuple[str, str]], source: str) -> dict[str, float]:
    best, queue = {source: 0.0}, [(0.0, source)]
    while queue:
        d, a = heapq.heappop(queue)
        if d > best[a]:
            continue
        for x, b in edges:
            if x == a and d + _metres(a, b) < best.get(b, math.inf):
                best[b] = d + _metres(a, b)
                heapq.heappush(queue, (best[b], b))
    return best


@pytest.mark.parametrize("mission", ["M1", "M4"])
def test_fewest_moves_is_fewest_metres_with_any_one_edge_blocked(mission):
    edges = _edges(mission)
    assert len(edges) == 56  # 28 edges, both ways
    blocks = [None, *{tuple(sorted(e)) for e in edges}]
    for block, source in itertools.product(blocks, w.WAYPOINTS):
        open_edges = edges - ({block, block[::-1]} if block else set())
        longest, shortest = _longest_fewest_moves(open_edges, source), _shortest(open_edges, source)
        assert longest.keys() == shortest.keys()
        for target, metres in shortest.items():
            assert longest[target] == pytest.approx(metres), (block, source, target)
