"""``mine()``: positives in, a conformal Φ_mob and its acceptance report out.

The positives are split three ways (seeded): *search* (the evolution fits on them and on the
negatives made from them), *calibration* (n >= 99 positives the search never saw, which set
the conformal margin) and *test* (held out for the report, with fresh negatives made from
them; what makes an edit a violation, "beyond anything the demonstrator did", is measured on
every positive). The per-signal min/max envelope baseline is fitted on the same search positives,
loosened on the same calibration positives and scored on the same test sets.

Example::

    from evoplan_gym.mining import MinerConfig, mine
    result = mine(positives, config=MinerConfig(seed=0))
    print(result.formula, result.report["test"]["negatives_satisfied"])
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from evoplan_gym.llm import LLMClient
from evoplan_gym.mining.conformal import (
    clause_margins,
    conformal_margin,
    loosen,
    negation_normal_form,
    tail_weights,
)
from evoplan_gym.mining.demonstrations import Demonstrations, as_demonstrations
from evoplan_gym.mining.fitting import SearchSettings, evolve, scaled_spread
from evoplan_gym.mining.llm_mutations import LLMMutations, skeleton
from evoplan_gym.mining.llm_negatives import llm_negatives
from evoplan_gym.mining.negatives import (
    UNSAFE_DIRECTION,
    VIOLATION_MODES,
    NegativeSet,
    check_roles,
    generate_negatives,
)
from evoplan_gym.mining.trees import atoms as tree_atoms
from evoplan_gym.mining.trees import map_atoms, rebuild
from evoplan_gym.stl import Always, And, Atom, Formula, Implies, Or, conjuncts

__all__ = ["MinerConfig", "MiningResult", "envelope_formula", "mine", "scaled", "to_scaled"]


@dataclass(frozen=True)
class MinerConfig(SearchSettings):
    """Every setting of :func:`mine` (the ``miner:`` section of a mining YAML config).

    :param seed: seeds the splits, the negatives and the search.
    :param delta: conformal miscoverage: a new positive satisfies Φ_mob w.p. >= 1 - delta.
    :param calibration: calibration positives (>= 1/delta - 1 for a finite margin).
    :param test_fraction: share of positives held out for the report.
    :param roles: role -> signal map for the env-aware negative modes (none: generic only).
    :param signals: the signals atoms may read (none: every signal of the positives).
    :param negatives_per_positive: generated negatives per search positive.
    :param implication_antecedents: signals whose atom, in a two-atom disjunction, is written as
        the antecedent of an implication (``a | b`` as ``!a -> b``; the same robustness).
    :param negative_modes: the negative modes to generate (none: every applicable one); an env
        config may keep to the violation modes (see :mod:`evoplan_gym.mining.negatives`).
    :param per_clause_margins: each clause its own conformal margin (normalised split
        conformal, :func:`~evoplan_gym.mining.conformal.clause_margins`); False: one for all.
    :param llm_negatives: clips of the search positives a language model edits into one
        violation each (:mod:`~evoplan_gym.mining.llm_negatives`), added to the search
        negatives; needs ``mine(..., llm=client)`` with a server (0: none).
    :param llm_clip: samples per clip shown to the model.
    :param llm_mutations: clauses a language model proposes for the best formula each
        generation (:mod:`~evoplan_gym.mining.llm_mutations`), fitted and admitted by the
        search's own rules; needs ``mine(..., llm=client)`` with a server (0: none).
    :param floors: signals whose lower bound must hold at every tick, never under ``F`` (none:
        those whose role says low values are unsafe, a clearance or a time to collision; ``[]``
        for none at all).
    :param scales: signal -> scale, replacing its D+ spread where a sentinel sets the spread
        (a distance that reads 200 m when no red light is ahead, a time to collision of 100 s
        with no car ahead): scaled by the range it matters in, a metre near a stop line
        weighs what it should against a m/s of speed.

    The evolutionary search's own settings (population, generations, weights, ...) are inherited
    from :class:`~evoplan_gym.mining.fitting.SearchSettings`, defined once there.
    """

    seed: int = 0
    delta: float = 0.01
    calibration: int = 99
    test_fraction: float = 0.2
    roles: dict[str, str] = field(default_factory=dict)
    signals: list[str] | None = None
    negatives_per_positive: int = 10
    implication_antecedents: list[str] = field(default_factory=list)
    negative_modes: list[str] | None = None
    per_clause_margins: bool = True
    scales: dict[str, float] = field(default_factory=dict)
    llm_negatives: int = 0
    llm_clip: int = 24
    llm_mutations: int = 0

    def __post_init__(self) -> None:
        if self.llm_negatives < 0 or self.llm_clip < 2:
            raise ValueError("miner.llm_negatives must be >= 0 and miner.llm_clip >= 2")
        if self.llm_mutations < 0:
            raise ValueError(f"miner.llm_mutations must be >= 0, got {self.llm_mutations}")
        for name, value in self.scales.items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"miner.scales.{name} must be a positive number, got {value}")
        if not 0 < self.delta < 1:
            raise ValueError(f"miner.delta must be in (0, 1), got {self.delta}")
        if not 0 <= self.test_fraction < 1:
            raise ValueError(f"miner.test_fraction must be in [0, 1), got {self.test_fraction}")
        if self.calibration < math.ceil(1 / self.delta - 1):
            raise ValueError(
                f"miner.calibration = {self.calibration} is too few for delta = {self.delta}: "
                f"split conformal needs at least {math.ceil(1 / self.delta - 1)}"
            )
        for name in ("population", "generations", "max_clauses", "max_atoms", "max_window"):
            if getattr(self, name) < 1:
                raise ValueError(f"miner.{name} must be >= 1, got {getattr(self, name)}")
        if self.workers < 1 or self.negatives_per_positive < 1:
            raise ValueError("miner.workers and miner.negatives_per_positive must be >= 1")

    def search_settings(self) -> SearchSettings:
        names = {f.name for f in fields(SearchSettings)}
        return SearchSettings(**{k: v for k, v in vars(self).items() if k in names})


@dataclass
class MiningResult:
    """The mined formula (raw units), its scales and margin, and the acceptance report."""

    formula: Formula
    scales: dict[str, float]
    margin: float
    report: dict[str, Any]
    unloosened: Formula  # the search's formula (raw units) before the conformal margin
    splits: dict[str, Demonstrations]
    negatives: dict[str, NegativeSet]
    baseline: Formula


def scaled(demos: Demonstrations, scales: Mapping[str, float]) -> dict[str, np.ndarray]:
    """Each signal divided by its scale (padded ``(N, T)`` arrays)."""
    return {name: demos.signals[name] / scales[name] for name in scales}


def _unscale(formula: Formula, scales: Mapping[str, float]) -> Formula:
    """Scaled thresholds back to each signal's own units."""
    return map_atoms(formula, lambda a: Atom(a.signal, a.op, a.threshold * scales[a.signal]))


def to_scaled(formula: Formula, scales: Mapping[str, float]) -> Formula:
    """Raw thresholds into scaled units (the inverse of :func:`_unscale`)."""
    return map_atoms(formula, lambda a: Atom(a.signal, a.op, a.threshold / scales[a.signal]))


def _round(atom: Atom, digits: int = 4) -> Atom:
    """A threshold rounded *outwards* (looser), so rounding never makes a positive violate."""
    value = atom.threshold * 10.0**digits
    value = math.floor(value) if atom.sign > 0 else math.ceil(value)
    return Atom(atom.signal, atom.op, value / 10.0**digits)


def _present(formula: Formula, antecedents: list[str]) -> Formula:
    """Two-part disjunctions whose one part reads only antecedent signals (an atom, or a
    window round one) written as implications: ``a | b`` as ``!a -> b``, the same robustness."""
    if isinstance(formula, Or) and len(formula.children_) == 2:
        first, second = formula.children_
        for cond, other in ((first, second), (second, first)):
            reads = tree_atoms(cond)
            if len(reads) == 1 and reads[0].signal in antecedents and cond.depth <= 2:
                flipped = negation_normal_form(cond, negate=True)
                return Implies(flipped, _present(other, antecedents))
    if isinstance(formula, Atom):
        return formula
    return rebuild(formula, [_present(child, antecedents) for child in formula.children()])


def envelope_formula(demos: Demonstrations, signals: list[str]) -> Formula:
    """The trivial answer: ``G(lo <= x <= hi)`` for every signal's D+ extremes."""
    clauses: list[Formula] = []
    for name in signals:
        low, high = demos.signal_range(name)
        clauses += [Always(Atom(name, ">=", low)), Always(Atom(name, "<=", high))]
    return clauses[0] if len(clauses) == 1 else And(tuple(clauses))


def _rates(formula: Formula, pos: Demonstrations, neg: NegativeSet) -> dict[str, Any]:
    rho_pos = pos.robustness(formula)
    rho_neg = neg.demonstrations.robustness(formula)
    modes = np.array(neg.modes)
    violation = np.isin(modes, VIOLATION_MODES)
    return {
        "positives": len(pos),
        "positives_satisfied": float(np.mean(rho_pos >= 0)),
        "negatives": len(modes),
        "negatives_satisfied": float(np.mean(rho_neg >= 0)),
        "violations": int(violation.sum()),
        "violations_satisfied": float(np.mean(rho_neg[violation] >= 0)) if violation.any() else 0.0,
        "negatives_satisfied_by_mode": {
            mode: float(np.mean(rho_neg[modes == mode] >= 0)) for mode in sorted(set(neg.modes))
        },
    }


def _clause_report(
    clauses: tuple[Formula, ...],
    search: Demonstrations,
    neg: NegativeSet,
    scales: Mapping[str, float],
    margins: Sequence[float],
) -> list[dict[str, Any]]:
    out = []
    modes = np.array(neg.modes)
    for clause, margin in zip(clauses, margins, strict=True):
        atoms = tree_atoms(clause)
        rho = search.robustness(clause)
        caught = neg.demonstrations.robustness(clause) < 0
        tightest = []
        for atom in atoms:
            values = search.signals[atom.signal][search.valid]
            tightest.append(float(values.min() if atom.sign > 0 else values.max()))
        out.append(
            {
                "clause": str(clause),
                "thresholds": {f"{a.signal} {a.op}": a.threshold for a in atoms},
                "conformal_margin": float(margin),
                "tightest_demonstrator_value": {
                    f"{a.signal} {a.op}": v for a, v in zip(atoms, tightest, strict=True)
                },
                "min_scaled_robustness_on_search_positives": float(
                    np.min(rho) / min(scales[a.signal] for a in atoms)
                ),
                "catches_by_mode": {
                    mode: float(np.mean(caught[modes == mode])) for mode in sorted(set(neg.modes))
                },
            }
        )
    return out


def _conformal(
    clauses: Sequence[Formula],
    search: Demonstrations,
    calibration: Demonstrations,
    scales: Mapping[str, float],
    config: MinerConfig,
) -> tuple[Formula, float, list[float]]:
    """Clauses (scaled thresholds) loosened by their conformal margins, in raw units: the
    formula (thresholds rounded outwards), the margin ``m`` and each clause's margin."""
    nnf = [negation_normal_form(c) for c in clauses]
    cal = calibration.with_signals(scaled(calibration, scales))
    cal_rho = np.stack([cal.robustness(c) for c in nnf])
    if config.per_clause_margins:
        found = search.with_signals(scaled(search, scales))
        weights = tail_weights(np.stack([found.robustness(c) for c in nnf]))
        margin, per_clause = clause_margins(cal_rho, weights, config.delta)
    else:
        margin = conformal_margin(np.min(cal_rho, axis=0), config.delta)
        per_clause = np.full(len(nnf), margin)
    loosened = [
        map_atoms(loosen(_unscale(c, scales), float(m), scales), _round)
        for c, m in zip(nnf, per_clause, strict=True)
    ]
    formula = loosened[0] if len(loosened) == 1 else And(tuple(loosened))
    return formula, margin, [float(m) for m in per_clause]


def _with_llm_negatives(
    negatives: NegativeSet,
    search: Demonstrations,
    signals: Sequence[str],
    config: MinerConfig,
    llm: LLMClient | None,
) -> tuple[NegativeSet, dict[str, Any]]:
    """The search negatives plus the model's, and what became of its requests."""
    if llm is None or not llm.is_configured:
        return negatives, {"requested": config.llm_negatives, "skipped": "no LLM server configured"}
    made = llm_negatives(
        search,
        llm,
        count=config.llm_negatives,
        seed=config.seed,
        roles=config.roles,
        signals=signals,
        clip=config.llm_clip,
    )
    if made.negatives is None:
        return negatives, made.summary()
    joined = Demonstrations.concatenate([negatives.demonstrations, made.negatives.demonstrations])
    return NegativeSet(joined, negatives.modes + made.negatives.modes), made.summary()


def mine(
    positives: Demonstrations | Mapping[str, np.typing.ArrayLike],
    negatives: Demonstrations | Mapping[str, np.typing.ArrayLike] | None = None,
    config: MinerConfig | None = None,
    *,
    llm: LLMClient | None = None,
    progress: bool = False,
) -> MiningResult:
    """Mine Φ_mob from ``positives`` (and ``negatives``; None: generated by the modes).

    :param positives: a :class:`Demonstrations` or signal name -> ``(N, T)`` array.
    :param negatives: the same, or None to generate them (generic modes without a role map).
    :param llm: the server that proposes ``config.llm_negatives`` violations; without one
        configured the procedural negatives alone are used and the report says so.
    :returns: the formula in raw units (its atoms loosened by the conformal margin) and the
        report: held-out figures of the formula and of the envelope baseline, per clause its
        thresholds, tightest demonstrator value and the modes it catches.
    """
    config = config or MinerConfig()
    pos = as_demonstrations(positives, what="positives")
    signals = sorted(config.signals) if config.signals is not None else list(pos.names)
    for name in signals:
        if name not in pos.signals:
            raise ValueError(
                f"miner.signals names {name!r}, not a signal of the positives "
                f"({', '.join(pos.names)})"
            )
    check_roles(config.roles, pos.names)
    for name in config.scales:
        if name not in signals:
            raise ValueError(
                f"miner.scales names {name!r}, not a signal atoms may read ({', '.join(signals)})"
            )
    rng = np.random.default_rng([config.seed, 11])
    order = rng.permutation(len(pos))
    n_test = round(config.test_fraction * len(pos))
    n_cal = config.calibration
    n_search = len(pos) - n_test - n_cal
    if n_search < 10:
        raise ValueError(
            f"{len(pos)} positives are too few: {n_cal} go to calibration and {n_test} to the "
            f"test split, leaving {n_search} (< 10) to search on; collect more or lower "
            "miner.calibration / miner.test_fraction"
        )
    search = pos.subset(np.sort(order[:n_search]))
    calibration = pos.subset(np.sort(order[n_search : n_search + n_cal]))
    test = pos.subset(np.sort(order[n_search + n_cal :])) if n_test else None

    scales = {
        name: config.scales.get(name) or scaled_spread(*search.signal_range(name))
        for name in signals
    }
    count = config.negatives_per_positive * len(search)
    if negatives is None:
        neg_search = generate_negatives(
            search,
            roles=config.roles,
            count=count,
            seed=config.seed,
            modes=config.negative_modes,
            signals=signals,
        )
    else:
        given = as_demonstrations(negatives, what="negatives")
        neg_search = NegativeSet(given, ("given",) * len(given))
    neg_test = (
        generate_negatives(
            test,
            roles=config.roles,
            count=config.negatives_per_positive * len(test),
            seed=config.seed + 1,
            modes=config.negative_modes,
            signals=signals,
            reference=pos,
        )
        if test is not None and negatives is None
        else None
    )

    llm_report: dict[str, Any] | None = None
    if config.llm_negatives:
        neg_search, llm_report = _with_llm_negatives(neg_search, search, signals, config, llm)
    missing = [n for n in signals if n not in neg_search.demonstrations.signals]
    if missing:
        raise ValueError(f"negatives lack signal(s) {missing} that the positives have")
    settings = config.search_settings()
    if settings.floors is None:  # from the role map: a signal whose low values are unsafe
        floors = [s for r, s in config.roles.items() if UNSAFE_DIRECTION.get(r) == -1]
        settings = replace(settings, floors=tuple(sorted(set(floors) & set(signals))))
    proposer: LLMMutations | None = None
    mutation_report: dict[str, Any] | None = None
    if config.llm_mutations:
        if llm is None or not llm.is_configured:
            mutation_report = {
                "per_generation": config.llm_mutations,
                "skipped": "no LLM server configured",
            }
        else:
            proposer = LLMMutations(llm, search, signals, scales, count=config.llm_mutations)
    found = evolve(
        scaled(search, scales),
        scaled(neg_search.demonstrations, scales),
        signals,
        settings,
        seed=config.seed,
        progress=progress,
        modes=neg_search.modes,
        propose=proposer,
    )
    if proposer is not None:
        shapes = {skeleton(c) for c in found.clauses}
        mutation_report = {
            "per_generation": config.llm_mutations,
            **proposer.summary(),
            **{k: v for k, v in found.proposals.items() if k != "proposed"},
            "in_formula": len(shapes & proposer.shapes),
        }
    final, margin, margins = _conformal(found.clauses, search, calibration, scales, config)
    final = _present(final, config.implication_antecedents)
    raw = _unscale(And(found.clauses) if len(found.clauses) > 1 else found.clauses[0], scales)
    baseline_clauses = tuple(
        to_scaled(c, scales) for c in conjuncts(envelope_formula(search, signals))
    )
    baseline, base_margin, _ = _conformal(baseline_clauses, search, calibration, scales, config)

    report: dict[str, Any] = {
        "formula": str(final),
        "complexity": final.complexity,
        "clauses": len(conjuncts(final)),
        "conformal": {
            "n": len(calibration),
            "delta": config.delta,
            "margin": margin,
            "per_clause": config.per_clause_margins,
        },
        "splits": {"search": len(search), "calibration": len(calibration), "test": n_test},
        "negatives": {"search": neg_search.mode_counts()},
        "scales": scales,
        "search": {
            "fitness": found.fitness,
            "generations": found.generations,
            "clause_evaluations": found.clause_evaluations,
            "robustness_evaluations": found.robustness_evaluations,
            "elapsed_s": found.elapsed_s,
            "generations_per_s": found.generations / max(found.elapsed_s, 1e-9),
            "robustness_evaluations_per_s": found.robustness_evaluations
            / max(found.elapsed_s, 1e-9),
            "history": found.history,
        },
        "calibration_positives_satisfied": float(np.mean(calibration.robustness(final) >= 0)),
        "baseline": {"formula": str(baseline), "margin": base_margin},
        "clause_report": _clause_report(conjuncts(final), search, neg_search, scales, margins),
    }
    if llm_report is not None:
        report["llm_negatives"] = llm_report
    if mutation_report is not None:
        report["llm_mutations"] = mutation_report
    negative_sets = {"search": neg_search}
    if test is not None and neg_test is not None:
        report["negatives"]["test"] = neg_test.mode_counts()
        report["test"] = _rates(final, test, neg_test)
        report["baseline"]["test"] = _rates(baseline, test, neg_test)
        negative_sets["test"] = neg_test
    splits = {"search": search, "calibration": calibration}
    if test is not None:
        splits["test"] = test
    return MiningResult(
        formula=final,
        scales=scales,
        margin=margin,
        report=report,
        unloosened=raw,
        splits=splits,
        negatives=negative_sets,
        baseline=baseline,
    )
