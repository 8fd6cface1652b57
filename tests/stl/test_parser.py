"""The STL parser: canonical round trips, precedence, error positions, nesting limits, fuzzing."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from evoplan_gym.stl import (
    MAX_NESTING,
    Always,
    And,
    Atom,
    Eventually,
    Formula,
    Implies,
    Not,
    Or,
    STLSyntaxError,
    conjuncts,
    parse,
)
from tests.helpers.stl_strategies import PAPER_FORMULA as PAPER
from tests.helpers.stl_strategies import formulas

a = Atom("a", ">", 0.0)
b = Atom("b", ">", 0.0)
c = Atom("c", ">", 0.0)
d = Atom("d", ">", 0.0)


def assert_round_trips(formula: Formula) -> None:
    text = str(formula)
    again = parse(text)
    assert again == formula
    assert hash(again) == hash(formula)
    assert str(again) == text


# --- round trips -------------------------------------------------------------------------------


@settings(max_examples=300, deadline=None)
@given(formula=formulas)
def test_random_formulas_round_trip_through_their_text(formula):
    assert_round_trips(formula)


@settings(max_examples=100, deadline=None)
@given(formula=formulas)
def test_printing_is_a_fixed_point(formula):
    """Text that was printed once prints identically after any number of round trips."""
    text = str(formula)
    assert str(parse(str(parse(text)))) == text


# (text, expected tree): precedence, associativity and the lexical corners of the grammar.
PARSES = [
    # '!' and G/F bind tightest, then '&', then '|', then '->'.
    ("a > 0 | b > 0 & c > 0", Or((a, And((b, c))))),
    ("a > 0 & b > 0 | c > 0", Or((And((a, b)), c))),
    ("a > 0 & b > 0 | c > 0 & d > 0", Or((And((a, b)), And((c, d))))),
    ("!a > 0 & b > 0", And((Not(a), b))),
    ("!a > 0 | b > 0", Or((Not(a), b))),
    ("G a > 0 & b > 0", And((Always(a), b))),
    ("F a > 0 | b > 0", Or((Eventually(a), b))),
    ("G[1,2] a > 0 & b > 0", And((Always(a, (1, 2)), b))),
    ("a > 0 | b > 0 -> c > 0", Implies(Or((a, b)), c)),
    ("a > 0 -> b > 0 | c > 0", Implies(a, Or((b, c)))),
    ("a > 0 & b > 0 -> c > 0 & d > 0", Implies(And((a, b)), And((c, d)))),
    # '->' is right-associative; '&' and '|' chains are flat.
    ("a > 0 -> b > 0 -> c > 0", Implies(a, Implies(b, c))),
    ("(a > 0 -> b > 0) -> c > 0", Implies(Implies(a, b), c)),
    ("a > 0 -> (b > 0 -> c > 0)", Implies(a, Implies(b, c))),
    ("a > 0 & b > 0 & c > 0", And((a, b, c))),
    ("(a > 0 & b > 0) & c > 0", And((a, b, c))),
    ("a > 0 & (b > 0 & c > 0)", And((a, b, c))),
    ("a > 0 | (b > 0 | c > 0) | d > 0", Or((a, b, c, d))),
    ("(a > 0 | b > 0) & c > 0", And((Or((a, b)), c))),
    ("!(a > 0 & b > 0)", Not(And((a, b)))),
    ("!!a > 0", Not(Not(a))),
    # Temporal operators, with and without intervals and spaces.
    ("G x <= 1", Always(Atom("x", "<=", 1.0))),
    ("G F x <= 1", Always(Eventually(Atom("x", "<=", 1.0)))),
    ("G !x <= 1", Always(Not(Atom("x", "<=", 1.0)))),
    ("G[0,5](x <= 1)", Always(Atom("x", "<=", 1.0), (0, 5))),
    ("G [ 0 , 5 ] ( x <= 1 )", Always(Atom("x", "<=", 1.0), (0, 5))),
    ("F[ 2,3 ]x>0", Eventually(Atom("x", ">", 0.0), (2, 3))),
    ("F[4,4] G[0,1] y < 2", Eventually(Always(Atom("y", "<", 2.0), (0, 1)), (4, 4))),
    ("G[0007,12](x <= 1)", Always(Atom("x", "<=", 1.0), (7, 12))),
    ("G(a > 0 -> F[0,3] b > 0)", Always(Implies(a, Eventually(b, (0, 3))))),
    # Numbers.
    ("x >= -1.5e-3", Atom("x", ">=", -0.0015)),
    ("x >= -1.5E+3", Atom("x", ">=", -1500.0)),
    ("x < +2", Atom("x", "<", 2.0)),
    ("x <= .5", Atom("x", "<=", 0.5)),
    ("x > 7.", Atom("x", ">", 7.0)),
    ("x > 1e300", Atom("x", ">", 1e300)),
    ("x<=-0", Atom("x", "<=", 0.0)),
    # Names: only a bare G/F is an operator.
    ("Gx <= 1", Atom("Gx", "<=", 1.0)),
    ("F1 > 0 & G_speed < 2", And((Atom("F1", ">", 0.0), Atom("G_speed", "<", 2.0)))),
    ("_under_score >= 3", Atom("_under_score", ">=", 3.0)),
    # No spaces needed between tokens.
    ("x<=1&y>=2|z<3", Or((And((Atom("x", "<=", 1.0), Atom("y", ">=", 2.0))), Atom("z", "<", 3.0)))),
    ("x<=1->y>-1", Implies(Atom("x", "<=", 1.0), Atom("y", ">", -1.0))),
    # Redundant parentheses vanish.
    ("((x <= 1))", Atom("x", "<=", 1.0)),
    ("((a > 0) & ((b > 0)))", And((a, b))),
    ("G((((a > 0))))", Always(a)),
    ("(!(a > 0))", Not(a)),
    # Comments and line breaks are whitespace.
    (
        "G(x <= 1) # speed\n& # more\n\tF y > 0\r\n",
        And((Always(Atom("x", "<=", 1.0)), Eventually(Atom("y", ">", 0.0)))),
    ),
    ("# header\n# another\n\n  a > 0  \n", a),
]


@pytest.mark.parametrize(("text", "expected"), PARSES, ids=[text for text, _ in PARSES])
def test_parses_to_the_expected_tree(text, expected):
    formula = parse(text)
    assert formula == expected
    assert type(formula) is type(expected)
    assert_round_trips(formula)


@pytest.mark.parametrize(
    ("text", "canonical"),
    [
        ("a>0|b>0&c>0", "a > 0.0 | b > 0.0 & c > 0.0"),
        ("(a>0|b>0)&c>0", "(a > 0.0 | b > 0.0) & c > 0.0"),
        ("(a>0->b>0)->c>0", "(a > 0.0 -> b > 0.0) -> c > 0.0"),
        ("a>0->(b>0->c>0)", "a > 0.0 -> b > 0.0 -> c > 0.0"),
        ("a>0 & (b>0 -> c>0)", "a > 0.0 & (b > 0.0 -> c > 0.0)"),
        ("(a>0 & b>0) | c>0", "a > 0.0 & b > 0.0 | c > 0.0"),
        ("!a>0", "!(a > 0.0)"),
        ("G [1, 3] F a>0", "G[1,3](F(a > 0.0))"),
        ("G x <= 1", "G(x <= 1.0)"),
        ("x >= -1.5e-3", "x >= -0.0015"),
        ("x < 1e22", "x < 1e+22"),
        ("x>=3 # comment", "x >= 3.0"),
    ],
)
def test_canonical_text(text, canonical):
    assert str(parse(text)) == canonical
    assert parse(canonical) == parse(text)


def test_whitespace_and_brackets_do_not_change_the_formula():
    texts = [
        "G(x <= 1) & F[0,2](y > 0 | z < 1)",
        "  G ( x<=1.0 )&F [0,2] (y>0|z<1)  ",
        "(G(x <= 1)) & (F[0, 2]((y > 0) | (z < 1)))",
        "# comment\nG(x <= 1) &\n  F[0,2](y > 0 |\n    z < 1)  # trailing\n",
    ]
    parsed = {parse(text) for text in texts}
    assert len(parsed) == 1
    assert len({str(formula) for formula in parsed}) == 1


def test_paper_formula():
    formula = parse(PAPER.read_text(encoding="utf-8"))
    clauses = conjuncts(formula)
    assert isinstance(formula, And)
    assert len(clauses) == 17
    assert all(isinstance(clause, Always) and clause.interval is None for clause in clauses)
    assert formula.signals == {
        "speed",
        "yaw_rate",
        "accel",
        "jerk",
        "lat_accel",
        "cmd_steer",
        "min_clearance",
        "crowd_count",
        "front_clearance",
        "left_clearance",
        "right_clearance",
        "rear_clearance",
        "ttc",
        "ped_approach_rate",
        "ped_clearance",
        "front_ped_clearance",
        "ped_ttc",
    }
    crowd = Always(Or((Atom("crowd_count", ">=", 3.0), Atom("min_clearance", ">=", 0.6))))
    assert parse("G(crowd_count >= 3 | min_clearance >= 0.6)") == crowd
    assert crowd in clauses
    assert clauses[0] == Always(Atom("speed", "<=", 2.603))
    assert clauses[-1] == Always(Atom("ped_ttc", ">=", 0.422))
    assert [clause for clause in clauses if isinstance(clause.child, Or)] == [crowd]
    assert_round_trips(formula)


def test_parse_refuses_non_text():
    with pytest.raises(TypeError, match="str"):
        parse(b"x <= 1")
    with pytest.raises(TypeError):
        parse(None)


# --- error positions ---------------------------------------------------------------------------

# (text, line, column, a string the .expected tuple must hold, a string the message must hold)
ERRORS = [
    ("G(speed <= )", 1, 12, "a number", "expected a number after 'speed <=', found ')'"),
    ("G(speed <= abc)", 1, 12, "a number", "found 'abc'"),
    ("speed 2.6", 1, 7, "'<='", "expected a comparison (<=, <, >=, >) after signal 'speed'"),
    ("speed", 1, 6, "'<='", "found end of input"),
    ("speed == 2", 1, 7, "an operator", "unexpected character '='"),
    ("2.6 >= speed", 1, 1, "a signal name", "found '2.6'"),
    ("G[3,1](x <= 1)", 1, 2, "a <= b", "interval [3,1] is empty"),
    ("G[1.5,2](x<=1)", 1, 3, "a non-negative integer", "lower bound, found '1.5'"),
    ("G[-1,2](x<=1)", 1, 3, "a non-negative integer", "found '-1'"),
    ("G[1,2e1](x<=1)", 1, 5, "a non-negative integer", "upper bound, found '2e1'"),
    ("G[1 2](x<=1)", 1, 5, "','", "expected ',' between the interval bounds, found '2'"),
    ("G[1,2(x<=1)", 1, 6, "']'", "expected ']' to close the interval"),
    ("G[](x<=1)", 1, 3, "a non-negative integer", "found ']'"),
    ("(x <= 1", 1, 8, "')'", "expected ')' to close the '(' at column 1, found end of input"),
    ("G(x <= 1", 1, 9, "')'", "to close the '(' at column 2"),
    ("!(x <= 1 & (y > 2)", 1, 19, "')'", "to close the '(' at column 2"),
    ("x <= 1)", 1, 7, "end of input", "found ')'"),
    ("x <= 1 y > 2", 1, 8, "'&'", "found 'y'"),
    ("x <= 1 &", 1, 9, "a signal name", "found end of input"),
    ("x <= 1 | | y > 2", 1, 10, "a signal name", "found '|'"),
    ("x <= 1 ->", 1, 10, "a signal name", "found end of input"),
    ("x <= 1 - > 2", 1, 8, "an operator", "unexpected character '-'"),
    ("G", 1, 2, "a signal name", "found end of input"),
    ("G <= 1", 1, 3, "a signal name", "found '<='"),
    ("()", 1, 2, "a signal name", "found ')'"),
    ("", 1, 1, "a formula", "empty formula"),
    ("   \n  ", 2, 3, "a formula", "empty formula"),
    ("# only a comment", 1, 17, "a formula", "empty formula"),
    ("# one\n# two\n", 3, 1, "a formula", "empty formula"),
    ("x <= 1e999", 1, 6, "a finite number", "threshold 1e999 is not a finite float"),
    ("x <= -1e999", 1, 6, "a finite number", "not a finite float"),
    ("x <= " + "9" * 400, 1, 6, "a finite number", "not a finite float"),
    ("x <= 1 $", 1, 8, "an operator", "unexpected character '$'"),
    ("x <= 1 & spéed > 0", 1, 12, "a signal name", "unexpected character 'é'"),
    ("x <= 1 &\x00", 1, 9, "a number", "unexpected character '\\x00'"),
    ("G(x <= 1) &\n# comment\n  G(y >= ) & z > 0", 3, 10, "a number", "found ')'"),
    ("G(x <= 1) &\r\nG(y >= 2) &\r\n(z > 0", 3, 7, "')'", "to close the '(' at column 1"),
    ("G[" + "9" * 5000 + ",1](x <= 1)", 1, 3, "a smaller integer", "is too large"),
]


@pytest.mark.parametrize(
    ("text", "line", "column", "expected", "message"), ERRORS, ids=[repr(e[0])[:40] for e in ERRORS]
)
def test_error_position(text, line, column, expected, message):
    with pytest.raises(STLSyntaxError) as caught:
        parse(text)
    error = caught.value
    assert (error.line, error.column) == (line, column)
    assert expected in error.expected
    assert message in str(error)
    assert message in error.reason
    assert error.text == text
    assert error.source is None
    assert isinstance(error, ValueError)
    assert_well_formed(error, text)


def assert_well_formed(error: STLSyntaxError, text: str) -> None:
    """1-based line and column inside the text; the message quotes that line, a caret under it."""
    lines = text.split("\n")
    assert 1 <= error.line <= len(lines)
    source_line = lines[error.line - 1]
    assert 1 <= error.column <= len(source_line) + 1
    assert error.expected
    assert all(isinstance(item, str) and item for item in error.expected)
    head, quoted, pointer = str(error).rsplit("\n", 2)
    assert head.startswith(f"line {error.line}, column {error.column}: ")
    assert quoted == "  " + source_line.rstrip("\r")
    assert pointer == "  " + " " * (error.column - 1) + "^"


def test_message_quotes_the_line_and_points_at_the_column():
    text = "G(speed <= 2.6) &\n  G(min_clearance >= 0.5) &\n  G(ttc >= x)\n"
    with pytest.raises(STLSyntaxError) as caught:
        parse(text)
    assert str(caught.value) == (
        "line 3, column 12: expected a number after 'ttc >=', found 'x'\n"
        "    G(ttc >= x)\n"
        "             ^"
    )


def test_source_names_the_file():
    with pytest.raises(STLSyntaxError) as caught:
        parse("x <= 1 &", source="f.stl")
    assert caught.value.source == "f.stl"
    assert str(caught.value).startswith("f.stl: line 1, column 9: ")


@pytest.mark.parametrize("separator", ["\u2028", "\x85", "\x0c", "\x1e", "\r"])
def test_a_comment_holding_a_unicode_line_break_does_not_shift_the_quoted_line(separator):
    """Lines are counted at '\\n' only; the quoted line must be the one the position is in."""
    text = f"# note{separator}more\nG(x <= )"
    with pytest.raises(STLSyntaxError) as caught:
        parse(text)
    assert (caught.value.line, caught.value.column) == (2, 8)
    assert "\n  G(x <= )\n" in str(caught.value)
    assert_well_formed(caught.value, text)


# --- nesting -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "make",
    [
        lambda n: "(" * n + "x <= 1" + ")" * n,
        lambda n: "!" * n + "x <= 1",
        lambda n: "G " * n + "x <= 1",
        lambda n: "F[0,1]" * n + "x <= 1",
        lambda n: "!(" * n + "x <= 1" + ")" * n,
        lambda n: "G(" * n + "x <= 1" + ")" * n,
        lambda n: "x <= 1 -> " * n + "x <= 1",
        lambda n: "(x <= 1 & " * n + "x <= 1" + ")" * n,
    ],
    ids=["parens", "nots", "G G G", "F[0,1]", "!(", "G(", "->", "& ("],
)
def test_nesting_limit(make):
    # Just inside the limit parses, and so does its canonical text (printed as '!(!(...' etc.).
    formula = parse(make(MAX_NESTING - 1))
    assert_round_trips(formula)
    for depth in (MAX_NESTING + 1, 20 * MAX_NESTING):
        text = make(depth)
        with pytest.raises(STLSyntaxError) as caught:
            parse(text)
        assert f"nesting deeper than {MAX_NESTING} levels" in str(caught.value)
        assert caught.value.expected == ("a shallower formula",)
        assert_well_formed(caught.value, text)


def test_deeply_nested_unbalanced_input_is_a_syntax_error():
    for text in ["(" * 10_000, "!" * 10_000, "G " * 10_000, "G(" * 10_000, "->" * 10_000]:
        with pytest.raises(STLSyntaxError):
            parse(text)


def test_long_flat_chains_are_not_nesting():
    text = " & ".join(f"x{i} <= {i}" for i in range(5 * MAX_NESTING))
    formula = parse(text)
    assert isinstance(formula, And)
    assert len(formula.children()) == 5 * MAX_NESTING
    assert_round_trips(formula)


def test_interval_bounds_up_to_eighteen_digits():
    big = 10**18 - 1
    assert parse(f"G[0,{big}](x <= 1)") == Always(Atom("x", "<=", 1.0), (0, big))
    assert parse("F[00000000000000000000001,2](x <= 1)").interval == (1, 2)


# --- fuzzing -----------------------------------------------------------------------------------


def check_total(text: str) -> None:
    """parse() returns a formula that round-trips, or raises a well-formed STLSyntaxError."""
    try:
        formula = parse(text)
    except STLSyntaxError as error:
        assert error.text == text
        assert_well_formed(error, text)
    else:
        assert isinstance(formula, Formula)
        assert_round_trips(formula)


CHARACTERS = "xyzGF_019.eE+- \t\n\r#<>=!&|()[],$@é\x00\u2028"
TOKENS = [
    "x <= 1",
    "speed>=2.5",
    "y > -1e-3",
    "x",
    "speed",
    "G",
    "F",
    "G[0,3]",
    "F[1,2]",
    "[",
    "]",
    ",",
    "(",
    ")",
    "!",
    "&",
    "|",
    "->",
    "<=",
    "<",
    ">=",
    ">",
    "0",
    "1.5",
    "-2",
    "3e2",
    "1e999",
    ".5",
    " ",
    "\n",
    "# c\n",
    "$",  # junk; the character alphabet above carries more
]

junk = st.text(alphabet=CHARACTERS, max_size=40)
token_soup = st.lists(st.sampled_from(TOKENS), max_size=25).map("".join)


@settings(max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(text=st.one_of(junk, token_soup))
def test_fuzz_random_text(text):
    check_total(text)


VALID_TEXTS = [text for text, _ in PARSES] + [PAPER.read_text(encoding="utf-8")]


@st.composite
def mutated_texts(draw) -> str:
    """A valid formula text with a few characters deleted, inserted or replaced."""
    text = draw(st.one_of(formulas.map(str), st.sampled_from(VALID_TEXTS)))
    for _ in range(draw(st.integers(1, 4))):
        where = draw(st.integers(0, len(text)))
        edit = draw(st.sampled_from(["delete", "insert", "replace"]))
        new = draw(st.sampled_from(CHARACTERS))
        if edit == "insert" or not text:
            text = text[:where] + new + text[where:]
        else:
            where = min(where, len(text) - 1)
            text = text[:where] + ("" if edit == "delete" else new) + text[where + 1 :]
    return text


@settings(max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(text=mutated_texts())
def test_fuzz_mutated_formulas(text):
    check_total(text)
