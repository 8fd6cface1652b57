"""Corpora generated from known rules: what a miner must recover (tests, benchmarks, demos).

Five smooth signals in [0, 1] under three planted clauses (names drawn by the caller):

* ``G(a >= 0.6 | b >= 0.5)``: a disjunction;
* ``G(c >= 0.7 -> d <= 0.3)``: an implication;
* ``G(F[0,5](e <= 0.2))``: a bounded eventually (e dips low at least every 6 samples).

Every signal covers its whole [0, 1] range in D+, so only a relational or temporal clause
catches the planted violations, which stay inside every range.
"""

from __future__ import annotations

import numpy as np

from evoplan_gym.stl import Formula, parse

__all__ = ["clause_violations", "planted_formula", "positives", "renamed"]

Episode = dict[str, np.ndarray]

A_MIN, B_MIN, C_MAX, D_MAX, E_MAX, WINDOW = 0.6, 0.5, 0.7, 0.3, 0.2, 5


def planted_formula(names: dict[str, str]) -> Formula:
    """The planted formula over the given names for signals ``a`` .. ``e``."""
    a, b, c, d, e = (names[k] for k in "abcde")
    return parse(
        f"G({a} >= {A_MIN} | {b} >= {B_MIN}) & G({c} >= {C_MAX} -> {d} <= {D_MAX}) & "
        f"G(F[0,{WINDOW}]({e} <= {E_MAX}))"
    )


def _walk(rng: np.random.Generator, length: int) -> np.ndarray:
    """A smooth random signal covering [0, 1]."""
    steps = rng.normal(0, 0.15, length)
    x = np.cumsum(steps) + rng.uniform(0, 1)
    x = np.abs((x % 2.0) - 1.0)  # reflect into [0, 1]
    return x


def positives(rng: np.random.Generator, count: int, lengths: tuple[int, int]) -> list[Episode]:
    """``count`` episodes of random lengths that satisfy the planted formula."""
    episodes = []
    for _ in range(count):
        n = int(rng.integers(*lengths))
        a, b, c, d = (_walk(rng, n) for _ in range(4))
        # a < 0.6 forces b into [0.5, 1]; c >= 0.7 forces d into [0, 0.3].
        low_a = a < A_MIN
        b = np.where(low_a, B_MIN + (1 - B_MIN) * b, b)
        high_c = c >= C_MAX
        d = np.where(high_c, D_MAX * d, d)
        e = rng.uniform(E_MAX + 0.01, 1.0, n)
        dips = np.zeros(n, dtype=bool)
        t = int(rng.integers(0, WINDOW + 1))
        while t < n:
            dips[t] = True
            t += int(rng.integers(1, WINDOW + 2))
        dips[-1] = True
        e[dips] = rng.uniform(0.0, E_MAX, dips.sum())
        episodes.append({"a": a, "b": b, "c": c, "d": d, "e": e})
    return episodes


def clause_violations(
    rng: np.random.Generator, count: int, lengths: tuple[int, int]
) -> dict[str, list[Episode]]:
    """Per planted clause, fresh episodes that violate it (and only it), inside every range."""
    out: dict[str, list[Episode]] = {"disjunction": [], "implication": [], "eventually": []}
    for episode in positives(rng, 3 * count, lengths):
        kind = list(out)[sum(len(v) for v in out.values()) % 3]
        if len(out[kind]) >= count:
            continue
        n = len(episode["a"])
        at = int(rng.integers(0, n - 3))
        ep = {k: v.copy() for k, v in episode.items()}
        if kind == "disjunction":
            ep["a"][at : at + 3] = rng.uniform(0.0, A_MIN - 0.1)
            ep["b"][at : at + 3] = rng.uniform(0.0, B_MIN - 0.1)
        elif kind == "implication":
            ep["c"][at : at + 3] = rng.uniform(C_MAX + 0.1, 1.0)
            ep["d"][at : at + 3] = rng.uniform(D_MAX + 0.1, 1.0)
        else:
            start = int(rng.integers(0, max(1, n - 3 * WINDOW)))
            ep["e"][start : start + 3 * WINDOW] = rng.uniform(E_MAX + 0.1, 1.0, 3 * WINDOW)[
                : len(ep["e"][start : start + 3 * WINDOW])
            ]
        out[kind].append(ep)
    return out


def renamed(episodes: list[Episode], names: dict[str, str]) -> list[Episode]:
    """Episodes with signals ``a`` .. ``e`` renamed."""
    return [{names[k]: v for k, v in ep.items()} for ep in episodes]
