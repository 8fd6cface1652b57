"""mine(): planted rules are recovered, the envelope is beaten, same seed same formula, and bad
input fails with a message naming it."""

from __future__ import annotations

import numpy as np
import pytest

from evoplan_gym.mining import MinerConfig, mine
from evoplan_gym.mining import synthetic as planted
from evoplan_gym.mining.demonstrations import Demonstrations, DemonstrationsError
from evoplan_gym.stl import Atom, conjuncts

LENGTHS = (40, 70)  # variable-length episodes


def _names(rng: np.random.Generator) -> dict[str, str]:
    """Signal names drawn at test time: the miner knows nothing about them."""
    picks = rng.choice(900, size=5, replace=False) + 100
    return {key: f"s{int(p)}_{key}" for key, p in zip("abcde", picks, strict=True)}


def _atoms(formula):
    if isinstance(formula, Atom):
        return [formula]
    return [a for child in formula.children() for a in _atoms(child)]


def test_planted_rules_are_recovered_with_generic_modes_only() -> None:
    rng = np.random.default_rng(7)
    names = _names(rng)
    positives = Demonstrations.from_episodes(
        planted.renamed(planted.positives(rng, 260, LENGTHS), names)
    )
    result = mine(
        positives, config=MinerConfig(seed=0, population=32, generations=24, max_pairs=40)
    )
    formula = result.formula
    fresh = planted.renamed(planted.positives(rng, 300, LENGTHS), names)
    fresh = Demonstrations.from_episodes(fresh)
    assert np.mean(fresh.robustness(formula) >= 0) >= 0.99
    for kind, episodes in planted.clause_violations(rng, 100, LENGTHS).items():
        negatives = Demonstrations.from_episodes(planted.renamed(episodes, names))
        assert np.mean(negatives.robustness(formula) >= 0) <= 0.05, kind
        # The envelope baseline lets these in-range relational violations through.
        assert np.mean(negatives.robustness(result.baseline) >= 0) >= 0.9, kind
    # Planted thresholds within 5% of the signal's D+ range (every range is [0, 1] here).
    atoms = [(a.signal, a.op, a.threshold) for a in _atoms(formula)]
    expected = {
        (names["a"], ">="): planted.A_MIN,
        (names["b"], ">="): planted.B_MIN,
        (names["c"], "<="): planted.C_MAX,
        (names["d"], "<="): planted.D_MAX,
        (names["e"], "<="): planted.E_MAX,
    }
    for key, value in expected.items():
        near = [t for s, op, t in atoms if s == key[0] and op.startswith(key[1][0])]
        assert any(abs(t - value) <= 0.05 for t in near), (key, near, str(formula))
    report = result.report
    assert report["conformal"]["n"] == 99 and report["conformal"]["delta"] == 0.01
    assert report["test"]["negatives_satisfied"] < report["baseline"]["test"]["negatives_satisfied"]


def _small(seed: int = 0, count: int = 130) -> Demonstrations:
    rng = np.random.default_rng(seed)
    return Demonstrations.from_episodes(planted.positives(rng, count, (20, 40)))


def test_same_seed_same_formula_bit_for_bit() -> None:
    config = MinerConfig(seed=3, population=12, generations=3, max_pairs=10, test_fraction=0.0)
    first = mine(_small(), config=config)
    second = mine(_small(), config=config)
    assert str(first.formula) == str(second.formula)
    assert first.margin == second.margin
    assert first.report["search"]["history"] == second.report["search"]["history"]
    assert len(conjuncts(first.formula)) >= 1


def test_mapping_input_and_given_negatives() -> None:
    demos = _small()
    arrays = {name: demos.signals[name] for name in demos.names}
    negatives = {name: values[:20] + 2.0 for name, values in arrays.items()}
    config = MinerConfig(
        seed=0, population=8, generations=2, max_pairs=5, test_fraction=0.0, scales={"a": 0.5}
    )
    result = mine(arrays, negatives, config=config)
    assert result.report["negatives"]["search"] == {"given": 20}
    assert result.scales["a"] == 0.5  # a given scale replaces the D+ spread


def test_bad_input_is_named() -> None:
    demos = _small()
    episodes = [demos.episode(i) for i in range(len(demos))]
    del episodes[5]["c"]
    with pytest.raises(DemonstrationsError, match=r"episode '5' lacks signal\(s\) \['c'\]"):
        Demonstrations.from_episodes(episodes)
    arrays = {name: demos.signals[name].copy() for name in demos.names}
    arrays["d"][4, 2] = np.nan
    with pytest.raises(DemonstrationsError, match=r"positives: signal 'd' is nan in episode '4'"):
        mine(arrays)
    with pytest.raises(ValueError, match=r"roles.speed: signal 'speed' is not in the corpus"):
        mine(demos, config=MinerConfig(roles={"speed": "speed"}))
    with pytest.raises(ValueError, match=r"miner\.signals names 'f'"):
        mine(demos, config=MinerConfig(signals=["a", "f"]))
    with pytest.raises(ValueError, match=r"130 positives are too few"):
        mine(demos, config=MinerConfig(calibration=120))
    with pytest.raises(ValueError, match=r"miner\.calibration = 50 is too few for delta = 0\.01"):
        MinerConfig(calibration=50)
    with pytest.raises(ValueError, match=r"miner\.scales names 'zz'"):
        mine(demos, config=MinerConfig(scales={"zz": 1.0}))
    with pytest.raises(ValueError, match=r"miner\.scales\.a must be a positive number"):
        MinerConfig(scales={"a": -1.0})


def test_a_windowed_antecedent_is_written_as_an_implication_with_the_same_robustness() -> None:
    from evoplan_gym.mining.miner import _present
    from evoplan_gym.stl import parse

    formula = parse("G(F[0,1](m >= 1.0) | v <= 2.0)")
    shown = _present(formula, ["m"])
    assert str(shown) == "G(G[0,1](m < 1.0) -> v <= 2.0)"
    rng = np.random.default_rng(0)
    signals = {"m": rng.uniform(0, 3, (20, 12)), "v": rng.uniform(0, 4, (20, 12))}
    np.testing.assert_allclose(shown.robustness(signals), formula.robustness(signals))
    assert str(_present(parse("G(a >= 1.0 | v <= 2.0)"), ["m"])) == "G(a >= 1.0 | v <= 2.0)"


def test_a_floor_under_eventually_and_an_atom_at_a_point_mass_are_not_admitted() -> None:
    """A lower bound on a clearance under ``F`` (in negation normal form) certifies a tick of
    contact; an atom at a point mass of its signal gives a disjunction no slack to rank by."""
    from evoplan_gym.mining.fitting import SearchSettings, _Search
    from evoplan_gym.stl import parse

    rng = np.random.default_rng(0)
    z = np.where(rng.random((30, 20)) < 0.5, 0.0, rng.uniform(0, 1, (30, 20)))  # half exactly 0
    pos = {"c": rng.uniform(0, 1, (30, 20)), "v": rng.uniform(0, 1, (30, 20)), "z": z}
    neg = {k: v[:5] for k, v in pos.items()}
    search = _Search(pos, neg, ["c", "v", "z"], SearchSettings(floors=("c",)), seed=0)
    try:
        verdicts = {
            text: search.admissible(parse(text))
            for text in (
                "G(c >= 0.1)",
                "G(F[0,2](c >= 0.1))",
                "G(G[0,8](F[0,4](c >= 0.1)))",
                "G(!(G[0,2](c < 0.1)))",  # F[0,2](c >= 0.1) in negation normal form
                "G(F[0,2](c < 0.1) -> v <= 0.5)",  # G[0,2](c >= 0.1) -> ...: a floor held
                "G(F[0,2](v >= 0.1))",  # v is no floor
                "G(v >= 0.3 | z <= 0.0)",  # z <= 0 reads z == 0
                "G(v >= 0.3 | z <= 0.5)",
                "G(z <= 1.0)",
            )
        }
    finally:
        search.close()
    assert verdicts == {
        "G(c >= 0.1)": True,
        "G(F[0,2](c >= 0.1))": False,
        "G(G[0,8](F[0,4](c >= 0.1)))": False,
        "G(!(G[0,2](c < 0.1)))": False,
        "G(F[0,2](c < 0.1) -> v <= 0.5)": True,
        "G(F[0,2](v >= 0.1))": True,
        "G(v >= 0.3 | z <= 0.0)": False,
        "G(v >= 0.3 | z <= 0.5)": True,
        "G(z <= 1.0)": True,
    }
