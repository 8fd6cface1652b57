"""The STL formula tree: structural equality, validation, measures, operators and errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings

from evoplan_gym.stl import (
    Always,
    And,
    Atom,
    Eventually,
    Formula,
    Implies,
    MissingSignalError,
    Not,
    Or,
    conjuncts,
    parse,
)
from tests.helpers.stl_strategies import PAPER_FORMULA as PAPER
from tests.helpers.stl_strategies import formulas

a = Atom("a", ">", 0.0)
b = Atom("b", "<=", 1.0)
c = Atom("c", ">=", -2.0)
d = Atom("d", "<", 3.5)


# --- equality and hashing ----------------------------------------------------------------------


def test_equal_texts_give_equal_formulas_with_equal_hashes():
    texts = [
        "G(x <= 1) & F[0,2](y > 0 | z < 1) -> !(x >= 2)",
        "G ( x<=1.0 ) & F [ 0 , 2 ] ( y>0 | z<1 ) -> ! x >= 2",
        "((G(x <= 1)) & (F[0,2]((y > 0) | (z < 1.000)))) -> (!(x >= 2e0))",
        "# comment\nG(x <= 1) &\n F[0,2](y > 0 |\n  z < 1)\n -> !x >= 2 # end",
    ]
    parsed = [parse(text) for text in texts]
    assert all(formula == parsed[0] for formula in parsed)
    assert len({hash(formula) for formula in parsed}) == 1
    assert len(set(parsed)) == 1
    assert len({parsed[0], parse("G(x <= 1)"), parse("G(x <= 1.0)")}) == 2


def test_formulas_that_differ_are_unequal():
    different = [
        And((a, b)),
        And((b, a)),  # '&' keeps its order: equality is structural, not logical
        Or((a, b)),
        Implies(a, b),
        Implies(b, a),
        Not(a),
        Not(Not(a)),
        Always(a),
        Always(a, (0, 0)),
        Always(a, (0, 1)),
        Eventually(a),
        Eventually(a, (0, 1)),
        a,
        Atom("a", ">=", 0.0),
        Atom("a", ">", 0.5),
        Atom("A", ">", 0.0),
    ]
    assert len(set(different)) == len(different)
    for i, left in enumerate(different):
        for right in different[i + 1 :]:
            assert left != right


def test_junctions_flatten_however_bracketed():
    flat = And((a, b, c))
    assert And((And((a, b)), c)) == flat
    assert And((a, And((b, c)))) == flat
    assert (a & b) & c == a & (b & c) == flat
    assert hash((a & b) & c) == hash(a & (b & c))
    assert flat.children() == (a, b, c)
    assert Or((Or((a, b)), Or((c, d)))).children() == (a, b, c, d)
    # Only the same junction flattens: '|' inside '&' is kept as a child.
    mixed = And((a, Or((b, c))))
    assert mixed.children() == (a, Or((b, c)))
    assert And((Not(And((a, b))), c)).children() == (Not(And((a, b))), c)


def test_junction_children_may_be_a_list_and_are_stored_as_a_tuple():
    formula = And([a, b])
    assert formula.children_ == (a, b)
    assert formula == And((a, b))
    assert hash(formula) == hash(And((a, b)))


def test_intervals_are_normalised_to_tuples():
    assert Always(a, [1, 2]) == Always(a, (1, 2))
    assert Always(a, [1, 2]).interval == (1, 2)
    assert hash(Eventually(a, [0, 3])) == hash(Eventually(a, (0, 3)))


@settings(max_examples=200, deadline=None)
@given(formula=formulas)
def test_reparsed_formulas_are_equal_and_hash_equal(formula):
    again = parse(str(formula))
    assert again == formula
    assert hash(again) == hash(formula)
    assert {formula, again} == {formula}


def test_nodes_are_immutable():
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.threshold = 2.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        Always(a).interval = (0, 1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        And((a, b)).children_ = (a,)


# --- Atom --------------------------------------------------------------------------------------


def test_atom_normalises_thresholds_to_float():
    atom = Atom("x", "<=", 3)
    assert type(atom.threshold) is float
    assert atom.threshold == 3.0
    assert atom == Atom("x", "<=", 3.0)
    assert hash(atom) == hash(Atom("x", "<=", 3.0))
    assert str(atom) == "x <= 3.0"
    numpy_atom = Atom("x", ">", np.float32(0.5))
    assert type(numpy_atom.threshold) is float
    assert numpy_atom == Atom("x", ">", 0.5)
    assert type(Atom("x", ">", np.int64(2)).threshold) is float


def test_atom_sign():
    assert Atom("x", ">=", 0).sign == 1.0
    assert Atom("x", ">", 0).sign == 1.0
    assert Atom("x", "<=", 0).sign == -1.0
    assert Atom("x", "<", 0).sign == -1.0


@pytest.mark.parametrize("op", ["==", "=<", "=>", "!=", "<>", "", " <=", "le", None])
def test_atom_rejects_bad_comparisons(op):
    with pytest.raises(ValueError, match=r"Atom\.op must be one of <=, <, >=, >"):
        Atom("x", op, 1.0)


@pytest.mark.parametrize("signal", ["1x", "x y", "", "x-y", "x.y", "speed!", "é", 3, None])
def test_atom_rejects_non_identifier_signals(signal):
    with pytest.raises(ValueError, match=r"Atom\.signal must be an ASCII identifier"):
        Atom(signal, "<=", 1.0)


@pytest.mark.parametrize("threshold", ["1.5", "one", True, None, [1.0]])
def test_atom_rejects_non_numeric_thresholds(threshold):
    with pytest.raises(TypeError, match=r"Atom\.threshold must be a real number"):
        Atom("x", "<=", threshold)


@pytest.mark.parametrize("signal", ["G", "F"])
def test_atom_rejects_the_temporal_operators_as_signals(signal):
    with pytest.raises(ValueError, match="cannot be 'G' or 'F'"):
        Atom(signal, "<=", 1.0)


def test_names_that_only_start_like_operators_are_signals():
    assert Atom("Gx", "<=", 1).signal == "Gx"
    assert Atom("g", "<=", 1).signal == "g"
    assert Atom("F_1", "<=", 1).signal == "F_1"


@pytest.mark.parametrize("threshold", [float("nan"), float("inf"), -float("inf"), np.nan])
def test_atom_rejects_non_finite_thresholds(threshold):
    with pytest.raises(ValueError, match=r"Atom\.threshold must be finite"):
        Atom("x", "<=", threshold)


# --- other constructors ------------------------------------------------------------------------


@pytest.mark.parametrize("node", [Always, Eventually])
@pytest.mark.parametrize("interval", [(3, 1), (-1, 2), (-3, -1)])
def test_temporal_rejects_backward_or_negative_intervals(node, interval):
    with pytest.raises(ValueError, match=r"need 0 <= a <= b"):
        node(a, interval)


@pytest.mark.parametrize("node", [Always, Eventually])
@pytest.mark.parametrize("interval", [(1.5, 2), (0, 2.0), (True, 2), ("0", "1"), (0, None)])
def test_temporal_rejects_non_int_bounds(node, interval):
    with pytest.raises(TypeError, match="interval must be two ints"):
        node(a, interval)


def test_temporal_accepts_point_intervals():
    assert Always(a, (0, 0)).interval == (0, 0)
    assert Eventually(a, (5, 5)).interval == (5, 5)
    assert Always(a).interval is None


@pytest.mark.parametrize(
    "build",
    [
        lambda: Not("x <= 1"),
        lambda: Not(None),
        lambda: And((a, "b")),
        lambda: Or((a, 1.0)),
        lambda: Implies(a, "b"),
        lambda: Implies(None, a),
        lambda: Always("x <= 1"),
        lambda: Eventually(3, (0, 1)),
        lambda: a & "b > 0",
        lambda: a | None,
    ],
)
def test_nodes_reject_non_formula_children(build):
    with pytest.raises(TypeError, match="takes formulas, got"):
        build()


@pytest.mark.parametrize("node", [And, Or])
@pytest.mark.parametrize("children", [(), (Atom("x", "<=", 1),)])
def test_junctions_need_two_children(node, children):
    with pytest.raises(ValueError, match=f"{node.__name__} needs at least two children"):
        node(children)


def test_a_single_nested_junction_flattens_to_enough_children():
    assert And((And((a, b)),)) == And((a, b))


# --- measures ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "complexity"),
    [
        ("a > 0", 1),
        ("!a > 0", 2),
        ("G a > 0", 2),
        ("F[1,3] a > 0", 2),
        ("a > 0 & b > 0", 3),
        ("a > 0 & b > 0 & c > 0", 5),
        ("(a > 0 & b > 0) & c > 0", 5),
        ("a > 0 & (b > 0 & c > 0)", 5),
        ("a > 0 | b > 0 | c > 0 | d > 0", 7),
        ("a > 0 -> b > 0", 3),
        ("a > 0 -> b > 0 -> c > 0", 5),
        ("G(a > 0 | b > 0)", 4),
        ("!(a > 0 & b > 0) | G[0,1](c > 0)", 7),
    ],
)
def test_complexity(text, complexity):
    assert parse(text).complexity == complexity


def test_complexity_does_not_depend_on_bracketing():
    assert And((And((a, b)), c)).complexity == And((a, And((b, c)))).complexity == 5


def test_paper_formula_measures():
    formula = parse(PAPER.read_text(encoding="utf-8"))
    # 17 clauses: 16 are G(atom) (2 each), one is G(atom | atom) (4); 16 '&' join them.
    assert formula.complexity == 16 * 2 + 4 + 16 == 52
    assert formula.depth == 4  # & > G > | > atom
    assert len(formula.signals) == 17


@pytest.mark.parametrize(
    ("text", "depth"),
    [
        ("a > 0", 1),
        ("!a > 0", 2),
        ("!!a > 0", 3),
        ("a > 0 & b > 0 & c > 0", 2),
        ("(a > 0 & b > 0) & c > 0", 2),
        ("a > 0 & (b > 0 | c > 0)", 3),
        ("G(a > 0 | b > 0)", 3),
        ("a > 0 -> b > 0 -> c > 0", 3),
        ("G F[0,1] !a > 0", 4),
    ],
)
def test_depth(text, depth):
    assert parse(text).depth == depth


def test_signals():
    formula = parse("G(speed <= 1) -> F[0,2](ttc > 0 | speed > 2) & !(x < 0)")
    assert formula.signals == frozenset({"speed", "ttc", "x"})
    assert isinstance(formula.signals, frozenset)
    assert a.signals == {"a"}
    assert (a & Not(a)).signals == {"a"}


@settings(max_examples=100, deadline=None)
@given(formula=formulas)
def test_measures_are_consistent_with_the_children(formula):
    kids = formula.children()
    if kids:
        assert formula.signals == frozenset().union(*(kid.signals for kid in kids))
    else:
        assert formula.signals == {formula.signal}
    assert formula.depth == 1 + max((kid.depth for kid in kids), default=0)
    assert formula.complexity >= formula.depth
    assert formula.complexity == parse(str(formula)).complexity


# --- operators and conjuncts -------------------------------------------------------------------


def test_operators_build_nodes():
    assert a & b == And((a, b))
    assert a | b == Or((a, b))
    assert ~a == Not(a)
    assert ~~a == Not(Not(a))  # no simplification
    assert a & (b | c) == And((a, Or((b, c))))
    assert (a | b) & c == And((Or((a, b)), c))
    assert a | b & c == Or((a, And((b, c))))  # Python precedence matches the grammar's
    assert ~(a & b) == Not(And((a, b)))
    assert a & b | c & d == parse("a > 0 & b <= 1 | c >= -2 & d < 3.5")


def test_conjuncts():
    formula = parse("G(x <= 1) & (y > 0 | z < 1) & (x > 0 -> y < 1)")
    assert conjuncts(formula) == (
        parse("G(x <= 1)"),
        parse("y > 0 | z < 1"),
        parse("x > 0 -> y < 1"),
    )
    assert conjuncts(a) == (a,)
    assert conjuncts(a | b) == (a | b,)
    assert conjuncts(Not(a & b)) == (Not(a & b),)
    assert conjuncts(Always(a & b)) == (Always(a & b),)
    assert conjuncts((a & b) & c) == (a, b, c)
    assert len(conjuncts(parse(PAPER.read_text(encoding="utf-8")))) == 17


# --- require_signals ---------------------------------------------------------------------------


def test_require_signals_passes_when_all_are_available():
    formula = parse("G(speed <= 2) & G(min_clearance >= 0.5)")
    assert formula.require_signals(["speed", "min_clearance", "jerk"]) is None
    assert formula.require_signals({"speed": 1, "min_clearance": 2}) is None


def test_require_signals_names_the_missing_with_a_did_you_mean():
    formula = parse("G(speed <= 2) & G(min_clearance >= 0.5) & G(zzz > 0)")
    with pytest.raises(MissingSignalError) as caught:
        formula.require_signals(["speed", "min_clearence", "jerk"], where="the CrowdNav env")
    error = caught.value
    assert isinstance(error, KeyError)
    assert error.missing == ("min_clearance", "zzz")
    assert error.available == ("jerk", "min_clearence", "speed")
    assert str(error) == (
        "formula reads 'min_clearance' (did you mean 'min_clearence'?), 'zzz', "
        "not in the CrowdNav env; given: jerk, min_clearence, speed"
    )
    assert error.message == str(error)


def test_require_signals_with_nothing_given():
    with pytest.raises(MissingSignalError) as caught:
        a.require_signals([])
    assert str(caught.value) == "formula reads 'a', not in the given signals; given: none"


# --- repr --------------------------------------------------------------------------------------


def test_repr_is_informative():
    assert repr(Atom("x", "<=", 1)) == "Atom('x', '<=', 1.0)"
    assert repr(Not(a)) == "Not(Atom('a', '>', 0.0))"
    assert repr(a & b) == "And((Atom('a', '>', 0.0), Atom('b', '<=', 1.0)))"
    assert repr(a | b) == "Or((Atom('a', '>', 0.0), Atom('b', '<=', 1.0)))"
    assert repr(Implies(a, b)) == "Implies(Atom('a', '>', 0.0), Atom('b', '<=', 1.0))"
    assert repr(Always(a, (1, 2))) == "Always(Atom('a', '>', 0.0), interval=(1, 2))"
    assert repr(Eventually(a)) == "Eventually(Atom('a', '>', 0.0), interval=None)"


NAMESPACE = {cls.__name__: cls for cls in (Atom, Not, And, Or, Implies, Always, Eventually)}


@settings(max_examples=100, deadline=None)
@given(formula=formulas)
def test_repr_evaluates_back_to_the_formula(formula):
    rebuilt = eval(repr(formula), {"__builtins__": {}}, NAMESPACE)
    assert isinstance(rebuilt, Formula)
    assert rebuilt == formula
