"""Evolutionary STL fitting: a conjunction of clauses evolved against D+ and D-.

An individual is a conjunction of clauses, each a ``G`` over a small body in the paper's
grammar: threshold atoms on any allowed signal, ``F[0,k]``/``G[0,k]`` windows, ``&``, ``|``
and ``->``. Robustness is *scaled*: every signal is divided by its D+ spread, so a threshold
step means the same on metres and on m/s³. The fitness is

    E_{D+} clip(ρ̃, -κ, 0)/κ · λ₊  -  λ₋ E_{D-} clip(ρ̃ + κ, 0, κ)/κ  -  λ_c complexity
        -  λ_t (clauses that catch almost no negative)

the paper's ``E_{D+} ρ̃ - λ₋ E_{D-} max(0, ρ̃) - λ_c complexity`` with both terms saturated at
κ: a positive earns nothing for slack (the conformal step sets the margin), and a negative
counts as caught only when violated by κ, so that margin does not release it.

The best conjunction found is finally *tightened* (each atom fitted as below, see
``_tighten``) and pruned.

Operators: threshold perturbation and *threshold fitting* (an atom's threshold set, by
bisection, to the tightest value that keeps ``fit_quantile`` of the search positives satisfied:
every clause robustness is monotone in each atom's threshold), window shift, atom replacement,
G/F insertion, Boolean composition (``a`` becomes ``a | b``, ``a & b`` or ``b -> a``), clause
addition and removal, clause and subtree crossover; elitism, de-duplication of individuals and
a cache of clause robustness, so a generation evaluates only its new clauses, in parallel over
``workers`` processes.
"""

from __future__ import annotations

import math
import multiprocessing
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from evoplan_gym.mining.trees import atoms, rebuild, simplify
from evoplan_gym.stl import Always, And, Atom, Comparison, Eventually, Formula, Implies, Not, Or

__all__ = ["MAX_CLAUSE_DEPTH", "Proposer", "SearchResult", "SearchSettings", "evolve"]

Path = tuple[int, ...]
#: The deepest clause the search keeps: deeper ones are hard to read as a rule.
MAX_CLAUSE_DEPTH = 6
#: Clauses proposed from outside the search (a language model): called once a generation with
#: the best conjunction (scaled thresholds) and, per negative mode, the share of that mode's
#: search negatives it lets through; returns clauses in scaled units, whose atoms the search
#: then fits as its own.
Proposer = Callable[[tuple[Formula, ...], Mapping[str, float]], Sequence[Formula]]


@dataclass(frozen=True)
class SearchSettings:
    """The evolutionary loop's settings (see :class:`evoplan_gym.mining.MinerConfig`)."""

    population: int = 48
    generations: int = 30
    elite: int = 6
    tournament: int = 3
    max_clauses: int = 32
    max_atoms: int = 3
    max_window: int = 8
    lambda_pos: float = 4.0
    lambda_neg: float = 1.0
    lambda_complexity: float = 0.0005
    lambda_trivial: float = 0.02
    margin_cap: float = 0.05
    fit_quantile: float = 0.995
    max_pairs: int = 400
    screen_starts: int = 6
    screen_windows: tuple[int, ...] = ()
    floors: tuple[str, ...] | None = None
    workers: int = 1
    time_limit_s: float | None = None


@dataclass
class SearchResult:
    """The best conjunction (scaled thresholds) and the loop's statistics."""

    clauses: tuple[Formula, ...]
    fitness: float
    generations: int
    clause_evaluations: int
    robustness_evaluations: int
    elapsed_s: float
    history: list[float]
    #: what became of the proposer's clauses: ``proposed``, ``admitted`` (fitted and within the
    #: search's rules), ``improved`` (a child with one beat the best of its generation)
    proposals: dict[str, int] = field(default_factory=dict)


# --- tree utilities -----------------------------------------------------------------------------


def _paths(node: Formula, path: Path = (), polarity: int = 1) -> list[tuple[Path, Formula, int]]:
    """Every node with its path and polarity (-1 under an odd number of negations)."""
    out = [(path, node, polarity)]
    for index, child in enumerate(node.children()):
        flip = isinstance(node, Not) or (isinstance(node, Implies) and index == 0)
        out += _paths(child, (*path, index), -polarity if flip else polarity)
    return out


def _get(node: Formula, path: Path) -> Formula:
    for index in path:
        node = node.children()[index]
    return node


def _replace(node: Formula, path: Path, new: Formula) -> Formula:
    if not path:
        return new
    kids = list(node.children())
    kids[path[0]] = _replace(kids[path[0]], path[1:], new)
    return rebuild(node, kids)


def _atoms(clause: Formula) -> list[tuple[Path, Atom, int]]:
    return [(p, n, s) for p, n, s in _paths(clause) if isinstance(n, Atom)]


def _with_threshold(atom: Atom, value: float) -> Atom:
    return Atom(atom.signal, atom.op, round(float(value), 6))


# --- evaluation (in worker processes) -----------------------------------------------------------

_DATA: dict[str, object] = {}


def _install(
    pos: dict[str, np.ndarray], neg: dict[str, np.ndarray], fit_quantile: float, cap: float
) -> None:
    _DATA.update(pos=pos, neg=neg, q=fit_quantile, cap=cap)


def _rho(clause: Formula, which: str) -> np.ndarray:
    return clause.robustness(_DATA[which])  # type: ignore[arg-type]


def _fit_threshold(clause: Formula, path: Path) -> Formula | None:
    """The clause with the atom at ``path`` at its tightest threshold that keeps
    ``fit_quantile`` of the search positives satisfied; unchanged when the atom does not
    matter at any threshold; None when no threshold satisfies them."""
    atom = _get(clause, path)
    assert isinstance(atom, Atom)
    polarity = {p: s for p, _, s in _atoms(clause)}[path]
    q = float(_DATA["q"])  # type: ignore[arg-type]
    direction = -atom.sign * polarity  # threshold change that loosens the clause

    def ok(shift: float) -> bool:
        trial = _replace(clause, path, _with_threshold(atom, atom.threshold + direction * shift))
        rho = _rho(trial, "pos")
        return float(np.mean(rho >= 0)) >= q

    lo, hi = -3.0, 3.0
    if not ok(hi):
        return None
    if ok(lo):
        return clause
    for _ in range(12):  # to 6 / 2^12 = 0.0015 of the signal's spread
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return _replace(clause, path, _with_threshold(atom, atom.threshold + direction * hi))


Task = tuple[Formula, tuple[Path, ...]]  # a clause and the atoms to fit, in order
_SCREEN_NEGATIVES = 1000  # negatives a screened relation is scored on


ScreenTask = tuple[Atom, Atom, tuple[float, ...], int, int]


def _pair_clause(first: Atom, second: Atom, side: int, window: int) -> tuple[Formula, Path, Path]:
    """``G(a | b)``, with ``F[0,window]`` round ``a`` (side 0) or ``b`` (side 1) unless side is
    -1, and the paths of ``a`` and ``b``."""
    kids: list[Formula] = [first, second]
    paths: list[Path] = [(0, 0), (0, 1)]
    if side >= 0:
        kids[side] = Eventually(kids[side], (0, window))
        paths[side] = (*paths[side], 0)
    return Always(Or(tuple(kids))), paths[0], paths[1]


def _screen_pair(task: ScreenTask) -> tuple[Formula | None, np.ndarray]:
    """The best fit of ``G(a | b)`` (or a windowed variant, see :func:`_pair_clause`) over
    starting thresholds of ``a`` (its D+ quantiles): for each, ``b`` then ``a`` then ``b``
    fitted exactly; best = most negatives caught by κ (returned: which of the screening
    negatives it catches)."""
    first, second, starts, side, window = task
    neg = {k: v[:_SCREEN_NEGATIVES] for k, v in _DATA["neg"].items()}  # type: ignore[attr-defined]
    cap = float(_DATA["cap"])  # type: ignore[arg-type]
    best: tuple[Formula | None, np.ndarray] = (None, np.zeros(0, dtype=bool))
    best_count = -1
    seen: set[Formula] = set()
    for start in starts:
        template, path_a, path_b = _pair_clause(_with_threshold(first, start), second, side, window)
        clause: Formula | None = template
        for path in (path_b, path_a, path_b):
            clause = None if clause is None else _fit_threshold(clause, path)
        if clause is None or clause in seen:
            continue
        seen.add(clause)
        caught = clause.robustness(neg) < -cap
        count = int(caught.sum())
        if count > best_count or (count == best_count and str(clause) < str(best[0])):
            best, best_count = (clause, caught), count
    return best


def _evaluate(task: Task) -> tuple[Formula | None, np.ndarray, np.ndarray]:
    clause: Formula | None = task[0]
    for path in task[1]:
        assert clause is not None
        clause = _fit_threshold(clause, path)
        if clause is None:
            return None, np.empty(0), np.empty(0)
    assert clause is not None
    clause = simplify(clause)
    return clause, _rho(clause, "pos"), _rho(clause, "neg")


# --- the loop -----------------------------------------------------------------------------------


class _Search:
    def __init__(
        self,
        pos: dict[str, np.ndarray],
        neg: dict[str, np.ndarray],
        signals: Sequence[str],
        settings: SearchSettings,
        seed: int,
        modes: Sequence[str] | None = None,
    ) -> None:
        self.s = settings
        self.modes = np.array(list(modes) if modes is not None else [], dtype=object)
        self.rng = np.random.default_rng(seed)
        self.signals = sorted(signals)
        self.pos, self.neg = pos, neg
        self.quantiles = {
            name: np.quantile(_interior(pos[name].ravel()), np.linspace(0, 1, 41))
            for name in self.signals
        }
        self.masses = {name: _point_masses(pos[name].ravel()) for name in self.signals}
        self.cache: dict[Formula, tuple[np.ndarray, np.ndarray]] = {}
        self.seeds: list[Formula] = []
        self.champions: list[Formula] = []
        self.envelope: list[Formula] = []
        self.clause_evaluations = 0
        self.robustness_evaluations = 0
        shared = (pos, neg, settings.fit_quantile, settings.margin_cap)
        _install(*shared)
        self.pool = (
            multiprocessing.get_context("fork").Pool(
                settings.workers, initializer=_install, initargs=shared
            )
            if settings.workers > 1
            else None
        )

    # ------------------------------------------------------------------ random pieces
    def atom(self) -> Atom:
        name = self.signals[int(self.rng.integers(len(self.signals)))]
        op: Comparison = ">=" if self.rng.random() < 0.5 else "<="
        threshold = float(self.quantiles[name][int(self.rng.integers(41))])
        return _with_threshold(Atom(name, op, threshold), threshold)

    def window(self) -> tuple[int, int]:
        return (0, int(self.rng.integers(1, self.s.max_window + 1)))

    # ------------------------------------------------------------------ clause mutations
    def mutate_clause(self, clause: Formula) -> Task:
        """A mutated clause and the atoms whose thresholds to fit, in order."""
        atoms = _atoms(clause)
        path, atom, _ = atoms[int(self.rng.integers(len(atoms)))]
        choice = self.rng.random()
        n_atoms = len(atoms)
        if choice < 0.2:  # threshold perturbation
            step = float(self.rng.normal(0, 0.05))
            return _replace(clause, path, _with_threshold(atom, atom.threshold + step)), ()
        if choice < 0.35:  # threshold fitting of the atoms, in a random order
            order = self.rng.permutation(n_atoms)
            return clause, tuple(atoms[int(i)][0] for i in order)
        if choice < 0.5:  # atom replacement
            return _replace(clause, path, self.atom()), (path,)
        if choice < 0.62:  # window shift
            windows = [(p, n) for p, n, _ in _paths(clause) if p and _windowed(n)]
            if windows:
                wpath, node = windows[int(self.rng.integers(len(windows)))]
                assert isinstance(node, Always | Eventually) and node.interval is not None
                b = int(
                    np.clip(
                        node.interval[1] + self.rng.choice([-2, -1, 1, 2]), 1, self.s.max_window
                    )
                )
                shifted = type(node)(node.child, (0, b))
                inner = _atoms(shifted)[0]
                return _replace(clause, wpath, shifted), ((*wpath, *inner[0]),)
            choice = 0.7
        if choice < 0.75:  # G/F insertion around the atom
            kind = Eventually if self.rng.random() < 0.6 else Always
            return _replace(clause, path, kind(atom, self.window())), ((*path, 0),)
        if n_atoms >= self.s.max_atoms:
            return _replace(clause, path, self.atom()), (path,)
        new = self.atom()  # Boolean composition
        roll = self.rng.random()
        if roll < 0.5:
            composed: Formula = Or((atom, new))
        elif roll < 0.75:
            composed = Implies(new, atom)
        else:
            composed = And((atom, new))
        out = _replace(clause, path, composed)
        # Fit the old atom against the new one's random threshold, then the new one, then the
        # old one again (coordinate descent: each fit is exact given the others).
        old_path, new_path = _find(out, atom), _find(out, new)
        return out, (old_path, new_path, old_path)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, tasks: list[Task]) -> list[Formula | None]:
        """Fit and evaluate new clauses; return the fitted clause (None: rejected) per task."""
        fresh = list(tasks)
        todo = [t for t in fresh if t[1] or t[0] not in self.cache]
        if self.pool is not None and len(todo) > 1:
            results = self.pool.map(_evaluate, todo)
        else:
            results = [_evaluate(t) for t in todo]
        out_by_task = {}
        for task, (clause, rho_pos, rho_neg) in zip(todo, results, strict=True):
            self.clause_evaluations += 1
            self.robustness_evaluations += len(rho_pos) + len(rho_neg)
            if clause is not None and (
                clause.depth > MAX_CLAUSE_DEPTH or not self.admissible(clause)
            ):
                clause = None  # too deep to read, or not a rule a shield can use
            if clause is not None:
                self.cache.setdefault(clause, (rho_pos, rho_neg))
            out_by_task[id(task)] = clause
        out = []
        for task in fresh:
            if id(task) in out_by_task:
                out.append(out_by_task[id(task)])
            else:
                out.append(task[0] if task[0] in self.cache else None)
        return out

    def admissible(self, clause: Formula) -> bool:
        """False for a clause that certifies what it should not, or gives no slack:

        * a lower bound on a *floor* signal (a clearance, a time to collision) under ``F``, in
          negation normal form: ``G(F[0,2](clearance >= c))`` holds with a tick of contact in
          every window, so a shield could certify driving into a person;
        * a composite clause with an atom at a point mass of its signal (``lat_accel <= 0.0006``
          where a fifth of the demonstrator's ticks read exactly 0): its robustness is that
          mass's distance to the threshold, ~0, for every candidate on it, so the clause ranks
          nothing (and it reads ``x == 0``, not a relation).
        """
        nodes = _paths(clause)
        by_path = {path: (node, polarity) for path, node, polarity in nodes}
        floors = set(self.s.floors or ())
        for path, node, polarity in nodes:
            if not isinstance(node, Atom):
                continue
            if node.signal in floors and node.sign * polarity > 0:
                for depth in range(len(path)):
                    above, above_polarity = by_path[path[:depth]]
                    eventually = isinstance(above, Eventually) == (above_polarity > 0)
                    if isinstance(above, Always | Eventually) and eventually:
                        return False
            if len(nodes) > 2:  # more than G(atom)
                tolerance = 0.01  # scaled units: a hundredth of the signal's spread
                if any(abs(node.threshold - v) < tolerance for v in self.masses[node.signal]):
                    return False
        return True

    def let_through(self, clauses: tuple[Formula, ...]) -> dict[str, float]:
        """Per negative mode, the share of its negatives the conjunction ``clauses`` does not
        catch (scaled robustness above ``-margin_cap``, as the fitness counts a catch)."""
        rho = np.minimum.reduce([self.cache[c][1] for c in clauses])
        through = rho >= -self.s.margin_cap
        modes = self.modes if len(self.modes) == len(rho) else np.full(len(rho), "negatives")
        return {
            str(mode): float(np.mean(through[modes == mode]))
            for mode in sorted(set(modes.tolist()))
        }

    def proposal(self, clause: Formula) -> Task | None:
        """The task of fitting every atom of an outside ``clause`` (None: it reads a signal the
        search does not have)."""
        if any(atom.signal not in self.quantiles for atom in atoms(clause)):
            return None
        return clause, tuple(p for p, _, _ in _atoms(clause))

    def fitness(self, clauses: tuple[Formula, ...]) -> float:
        s = self.s
        cap = s.margin_cap
        rows = [self.cache[c] for c in clauses]
        rho_pos = np.minimum.reduce([r[0] for r in rows])
        rho_neg = np.minimum.reduce([r[1] for r in rows])
        pos = float(np.mean(np.clip(rho_pos, -cap, 0.0))) / cap
        neg = float(np.mean(np.clip(rho_neg + cap, 0.0, cap))) / cap
        trivial = sum(float(np.mean(r[1] < -cap)) < 0.0005 for r in rows)
        complexity = sum(c.complexity for c in clauses)
        return (
            s.lambda_pos * pos
            - s.lambda_neg * neg
            - s.lambda_complexity * complexity
            - s.lambda_trivial * trivial
        )

    # ------------------------------------------------------------------ individuals
    def screen_relations(self) -> None:
        """Fit ``G(a op c | b op d)`` for every pair of signals and pair of directions, and
        for each window ``w`` of ``screen_windows`` also ``G(F[0,w](a op c) | b op d)`` and
        ``G(a op c | F[0,w](b op d))`` ("unless it is over within w samples"), a random
        ``max_pairs`` of them when there are more, each from ``screen_starts`` starting
        thresholds, and keep the ``population`` that catch most negatives as the seed
        pool the initial population and clause addition draw from."""
        # Starting thresholds from the loose end of the first atom's range (the fits only
        # tighten): its minimum, 2.5%, 5%, 10%, 20%, 35%, ... quantile for ``>=``, mirrored
        # for ``<=``. From the minimum, ``a`` holds everywhere, ``b`` stays at its median and
        # ``a`` is then fitted against it: ``speed <= v | front_clearance >= c`` with ``c``
        # the closest the demonstrator came at speed, which no start above the tail reaches.
        levels = np.array([0, 1, 2, 4, 8, 14, 20, 26, 32, 38][: self.s.screen_starts])
        tasks = []
        for i, first in enumerate(self.signals):
            for second in self.signals[i + 1 :]:
                for op_a in (">=", "<="):
                    for op_b in (">=", "<="):
                        loose = levels if op_a == ">=" else 40 - levels
                        starts = tuple(float(self.quantiles[first][k]) for k in loose)
                        mid = float(self.quantiles[second][20])
                        pair = (Atom(first, op_a, starts[0]), Atom(second, op_b, mid))
                        tasks.append((*pair, starts, -1, 0))
                        for window in self.s.screen_windows:
                            tasks += [(*pair, starts, side, window) for side in (0, 1)]
        if len(tasks) > self.s.max_pairs:
            keep = np.sort(self.rng.choice(len(tasks), self.s.max_pairs, replace=False))
            tasks = [tasks[int(k)] for k in keep]
        if self.pool is not None:
            screened = self.pool.map(_screen_pair, tasks)
        else:
            screened = [_screen_pair(task) for task in tasks]
        ranked = sorted(
            ((c, caught) for c, caught in screened if c is not None and caught.any()),
            key=lambda item: (-int(item[1].sum()), str(item[0])),
        )
        seeds = [c for c, _ in ranked[: self.s.population]]
        # Each negative mode's champion: the relation that catches most of that mode (so a
        # relation the demonstrator keeps is in the start, not only whatever catches most).
        modes = self.modes[:_SCREEN_NEGATIVES]
        for mode in sorted(set(modes.tolist())):
            rows = modes == mode
            best = max(
                ranked,
                key=lambda item: (float(np.mean(item[1][rows])), -len(str(item[0]))),
                default=None,
            )
            if best is not None and np.mean(best[1][rows]) >= 0.5:
                self.champions.append(best[0])
        fitted = self.evaluate([(c, ()) for c in dict.fromkeys(seeds + self.champions)])
        kept = {c for c in fitted if c is not None}
        self.seeds = [c for c in seeds if c in kept]
        self.champions = [c for c in dict.fromkeys(self.champions) if c in kept]

    def screen_envelope(self) -> None:
        """``G(x >= lo)`` and ``G(x <= hi)`` fitted for every signal: the envelope's clauses,
        the most catching first, seed one individual and clause addition."""
        tasks: list[Task] = []
        for name in self.signals:
            for op, level in ((">=", 0), ("<=", 40)):
                atom = Atom(name, op, float(self.quantiles[name][level]))  # type: ignore[arg-type]
                tasks.append((Always(atom), ((0,),)))
        fitted = [c for c in self.evaluate(tasks) if c is not None]
        caught = {c: float(np.mean(self.cache[c][1] < -self.s.margin_cap)) for c in fitted}
        self.envelope = sorted((c for c in fitted if caught[c] > 0), key=lambda c: -caught[c])

    def new_clause(self) -> Task:
        """``G(a)``, a screened relation, or a random ``G(a | b)`` with both thresholds fitted."""
        roll = self.rng.random()
        if roll < 0.15 and self.envelope:
            return self.envelope[int(self.rng.integers(len(self.envelope)))], ()
        if roll < 0.4:
            return Always(self.atom()), ((0,),)
        if roll < 0.7 and self.seeds:
            return self.seeds[int(self.rng.integers(len(self.seeds)))], ()
        first, second = self.atom(), self.atom()
        if first.signal == second.signal:
            return Always(first), ((0,),)
        return Always(Or((first, second))), ((0, 0), (0, 1), (0, 0))

    def new_individual(self) -> list[Task]:
        return [self.new_clause() for _ in range(int(self.rng.integers(1, 4)))]

    def child(
        self, a: tuple[Formula, ...], b: tuple[Formula, ...]
    ) -> tuple[list[Formula], list[Task]]:
        """Kept clauses and new clause tasks of one child of parents ``a`` and ``b``."""
        kept = list(a)
        tasks: list[Task] = []
        roll = self.rng.random()
        if roll < 0.15 and b:  # clause crossover: take one of b's clauses
            kept.append(b[int(self.rng.integers(len(b)))])
        elif roll < 0.25 and b:  # subtree crossover between a clause of a and one of b
            i = int(self.rng.integers(len(kept)))
            donor = b[int(self.rng.integers(len(b)))]
            target = _paths(kept[i])[1:]
            source = _paths(donor)[1:]
            if target and source:
                tp = target[int(self.rng.integers(len(target)))][0]
                sp = source[int(self.rng.integers(len(source)))][1]
                grafted = _replace(kept.pop(i), tp, sp)
                tasks.append((grafted, tuple(p for p, _, _ in _atoms(grafted))))
        elif roll < 0.35 and len(kept) < self.s.max_clauses:  # add a clause
            tasks.append(self.new_clause())
        elif roll < 0.42 and len(kept) > 1:  # remove a clause
            kept.pop(int(self.rng.integers(len(kept))))
        else:  # mutate a clause
            i = int(self.rng.integers(len(kept)))
            tasks.append(self.mutate_clause(kept.pop(i)))
        return kept, tasks

    def close(self) -> None:
        if self.pool is not None:
            self.pool.close()
            self.pool.join()


def _point_masses(values: np.ndarray) -> list[float]:
    """The extremes that hold over a fifth of the samples (200 m for "no red light ahead", a
    lateral acceleration of exactly 0 when driving straight), the minimum's first; the
    maximum's share is of what is left, and a signal never is all point masses."""
    masses: list[float] = []
    rest = values
    for extreme in (values.min(), values.max()):
        at = rest == extreme
        if at.mean() > 0.2 and not at.all():
            masses.append(float(extreme))
            rest = rest[~at]
    return masses


def _interior(values: np.ndarray) -> np.ndarray:
    """The values off a point mass (:func:`_point_masses`), so starting thresholds are drawn
    where the signal varies."""
    return values[~np.isin(values, _point_masses(values))]


def _windowed(node: Formula) -> bool:
    return isinstance(node, Always | Eventually) and node.interval is not None


def _find(root: Formula, atom: Atom) -> Path:
    return next(path for path, node, _ in _paths(root) if node == atom)


def _pick(search: _Search, ranked: list[tuple[float, tuple[Formula, ...]]]) -> tuple[Formula, ...]:
    """Tournament selection over a population ranked best first."""
    picks = search.rng.integers(len(ranked), size=search.s.tournament)
    return ranked[int(picks.min())][1]


def _key(clauses: Sequence[Formula]) -> tuple[str, ...]:
    return tuple(sorted(str(c) for c in clauses))


def evolve(
    pos: dict[str, np.ndarray],
    neg: dict[str, np.ndarray],
    signals: Sequence[str],
    settings: SearchSettings,
    *,
    seed: int = 0,
    progress: bool = False,
    on_generation: Callable[[int, float], None] | None = None,
    modes: Sequence[str] | None = None,
    propose: Proposer | None = None,
) -> SearchResult:
    """Evolve a conjunction over scaled, padded ``(N, T)`` positives and negatives
    (``modes[i]``: the mode that made negative ``i``, when known). With ``propose``, each
    generation also gets one child per proposed clause: the best conjunction plus that clause,
    its atoms fitted; the search's random draws are the same with or without it."""
    start = time.perf_counter()
    search = _Search(pos, neg, signals, settings, seed, modes)
    try:
        population: dict[tuple[str, ...], tuple[float, tuple[Formula, ...]]] = {}

        def admit(kept: list[Formula], tasks: list[Task]) -> None:
            fitted = search.evaluate(tasks)
            clauses = kept + [c for c in fitted if c is not None]
            if not clauses or len(clauses) > settings.max_clauses:
                return
            unique = tuple(sorted(set(clauses), key=str))
            key = _key(unique)
            if key not in population:
                population[key] = (search.fitness(unique), unique)

        search.screen_relations()
        search.screen_envelope()
        # One individual starts as the envelope plus each mode's champion relation and the
        # best relations (within max_clauses).
        start_clauses = list(dict.fromkeys(search.envelope + search.champions + search.seeds[:4]))
        start_clauses = start_clauses[: settings.max_clauses]
        if start_clauses:
            admit(start_clauses, [])
        attempts = 0
        while len(population) < settings.population and attempts < 20 * settings.population:
            attempts += 1
            admit([], search.new_individual())
        history: list[float] = []
        proposals = {"proposed": 0, "admitted": 0, "improved": 0}
        generation = 0
        bar = tqdm(total=settings.generations, desc="mining", unit="gen", disable=not progress)
        for generation in range(1, settings.generations + 1):
            ranked = sorted(population.values(), key=lambda item: (-item[0], _key(item[1])))
            elite = ranked[: settings.elite]
            survivors = ranked[: settings.population]
            population = {_key(c): (f, c) for f, c in survivors}

            children = [
                search.child(_pick(search, survivors), _pick(search, survivors))
                for _ in range(settings.population)
            ]
            outside = len(children)
            if propose is not None:
                best_now = ranked[0][1]
                for clause in propose(best_now, search.let_through(best_now)):
                    proposals["proposed"] += 1
                    task = search.proposal(clause)
                    if task is not None:
                        children.append((list(best_now), [task]))
            # Evaluate every child's new clauses in one parallel batch, then admit the children.
            flat = [task for _, tasks in children for task in tasks]
            fitted = search.evaluate(flat)
            cursor = 0
            for index, (kept, tasks) in enumerate(children):
                done = fitted[cursor : cursor + len(tasks)]
                cursor += len(tasks)
                if index >= outside:
                    proposals["admitted"] += done[0] is not None
                clauses = kept + [c for c in done if c is not None]
                if clauses and len(clauses) <= settings.max_clauses:
                    unique = tuple(sorted(set(clauses), key=str))
                    key = _key(unique)
                    if key not in population:
                        population[key] = (search.fitness(unique), unique)
                        if index >= outside and done[0] is not None:
                            proposals["improved"] += population[key][0] > ranked[0][0]
            for f, c in elite:
                population.setdefault(_key(c), (f, c))
            best = max(population.values(), key=lambda item: (item[0], _key(item[1])))
            history.append(best[0])
            bar.update()
            bar.set_postfix(fitness=f"{best[0]:.4f}", clauses=len(best[1]))
            if on_generation is not None:
                on_generation(generation, best[0])
            limit = settings.time_limit_s
            if limit is not None and time.perf_counter() - start > limit:
                break
        bar.close()
        best_fitness, best_clauses = max(
            population.values(), key=lambda item: (item[0], _key(item[1]))
        )
        best_clauses = _tighten(search, best_clauses)
        best_fitness = search.fitness(best_clauses)
        best_clauses, best_fitness = _prune(search, best_clauses, best_fitness)
        return SearchResult(
            clauses=best_clauses,
            fitness=best_fitness,
            generations=generation,
            clause_evaluations=search.clause_evaluations,
            robustness_evaluations=search.robustness_evaluations,
            elapsed_s=time.perf_counter() - start,
            history=history,
            proposals=proposals if propose is not None else {},
        )
    finally:
        search.close()


def _tighten(search: _Search, clauses: tuple[Formula, ...]) -> tuple[Formula, ...]:
    """Every atom of every clause fitted, in turn, to the tightest threshold that keeps
    ``fit_quantile`` of the search positives: the fitness has no term for slack the negatives
    do not need, so the search leaves thresholds wherever the negatives stopped pulling; the
    demonstrations put them, and the conformal step loosens them by what new ones need."""
    tasks: list[Task] = [(c, tuple(p for p, _, _ in _atoms(c))) for c in clauses]
    fitted = search.evaluate(tasks)
    out = [new if new is not None else old for old, new in zip(clauses, fitted, strict=True)]
    return tuple(sorted(set(out), key=str))


def _prune(
    search: _Search, clauses: tuple[Formula, ...], fitness: float
) -> tuple[tuple[Formula, ...], float]:
    """Drop clauses whose removal does not lower the fitness (greedy, deterministic; the most
    complex first, so a simple relation outlives a convoluted one that catches the same)."""
    improved = True
    while improved and len(clauses) > 1:
        improved = False
        for clause in sorted(clauses, key=lambda c: (-c.complexity, str(c))):
            rest = tuple(c for c in clauses if c != clause)
            score = search.fitness(rest)
            if score >= fitness - 1e-12:
                clauses, fitness, improved = rest, score, True
                break
    return clauses, fitness


def scaled_spread(low: float, high: float) -> float:
    """A signal's scale: its D+ spread, or 1 for a constant signal."""
    spread = high - low
    return spread if math.isfinite(spread) and spread > 0 else 1.0
