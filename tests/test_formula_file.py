"""``.stl`` formula files: header metadata, hash check, save/read round trips and error reports."""

from __future__ import annotations

import hashlib
import tempfile
from pathlib import Path

import pytest
from hypothesis import given, settings

from evoplan_gym.data import shipped_names
from evoplan_gym.formula_file import (
    FormulaFile,
    FormulaFileError,
    as_formula,
    formula_hash,
    load_formula,
    read_formula_file,
    save_formula,
)
from evoplan_gym.stl import Always, And, Atom, Or, STLSyntaxError, conjuncts, parse
from tests.helpers.stl_strategies import PAPER_FORMULA as PAPER
from tests.helpers.stl_strategies import formulas

ROOT = Path(__file__).parents[1]
DEMO = parse("G(x <= 1) & (y > 0 | x < 2) & (x > 0 -> F[0,3](y < 1)) & !(x > 5 & y > 5)")


def header_line(path: Path, key: str) -> int:
    """1-based number of the ``# key:`` line of a file."""
    for number, line in enumerate(path.read_text(encoding="utf-8").split("\n"), start=1):
        if line.startswith(f"# {key}:"):
            return number
    raise AssertionError(f"no {key} header in {path}")


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


# --- the shipped paper formula -----------------------------------------------------------------


def test_paper_file_metadata():
    loaded = read_formula_file(PAPER)
    assert isinstance(loaded, FormulaFile)
    assert loaded.name == "paper_scand"
    assert loaded.source.startswith("EvoPlan paper, App. A")
    assert "SCAND teleoperation" in loaded.source
    assert loaded.sample_period_s == 0.25
    assert set(loaded.units) == loaded.formula.signals
    assert len(loaded.units) == 17
    assert loaded.units["speed"] == "m/s"
    assert loaded.units["accel"] == "m/s^2"
    assert loaded.units["cmd_steer"] == "1"
    assert loaded.units["ttc"] == "s"
    assert set(loaded.extra) == {"note"}
    assert loaded.extra["note"].startswith("0.25 s is one CrowdNav-v0 step")
    assert len(conjuncts(loaded.formula)) == 17
    crowd = Always(Or((Atom("crowd_count", ">=", 3), Atom("min_clearance", ">=", 0.6))))
    assert crowd in conjuncts(loaded.formula)


def test_paper_file_hash_header_matches_the_formula():
    text = PAPER.read_text(encoding="utf-8")
    recorded = next(line for line in text.splitlines() if line.startswith("# sha256:"))
    recorded = recorded.split(":", 1)[1].strip()
    loaded = read_formula_file(PAPER)
    assert recorded == loaded.sha256 == formula_hash(loaded.formula)
    assert recorded == hashlib.sha256(str(loaded.formula).encode("utf-8")).hexdigest()


def test_load_formula_returns_the_formula():
    formula = load_formula(PAPER)
    assert formula == read_formula_file(PAPER).formula
    assert formula == parse(PAPER.read_text(encoding="utf-8"))
    assert load_formula(str(PAPER)) == formula


def test_hash_ignores_layout():
    assert formula_hash(parse("G(x<=1)&G(y>=2)")) == formula_hash(
        parse("# c\nG ( x <= 1.0 ) &\n   (G(y >= 2e0))")
    )
    assert formula_hash(parse("G(x <= 1)")) != formula_hash(parse("G(x <= 1.001)"))


# --- save and read -----------------------------------------------------------------------------


def full_record(formula=DEMO) -> FormulaFile:
    return FormulaFile(
        formula=formula,
        name="demo",
        source="unit test: section 3",
        sample_period_s=0.1,
        units={"x": "m", "y": "m/s"},
        extra={"note": "hand-written", "run-id": "42"},
    )


def test_save_then_read_round_trips(tmp_path):
    record = full_record()
    path = save_formula(tmp_path / "demo.stl", record)
    assert path == tmp_path / "demo.stl"
    loaded = read_formula_file(path)
    assert loaded == record
    assert loaded.formula == DEMO
    assert dict(loaded.units) == {"x": "m", "y": "m/s"}
    assert dict(loaded.extra) == {"note": "hand-written", "run-id": "42"}


def test_saved_file_layout(tmp_path):
    formula = parse("G(x <= 1) & (y > 0 | x < 2)")
    path = save_formula(
        tmp_path / "f.stl", formula, name="f", sample_period_s=0.25, units={"x": "m", "y": "1"}
    )
    assert path.read_text(encoding="utf-8") == (
        "# evoplan-formula: 1\n"
        "# name: f\n"
        "# sample_period_s: 0.25\n"
        "# units: x=m, y=1\n"
        f"# sha256: {formula_hash(formula)}\n"
        "G(x <= 1.0) &\n"
        "(y > 0.0 | x < 2.0)\n"
    )


def test_saved_file_has_one_clause_per_line_and_brackets_loose_ones(tmp_path):
    path = save_formula(tmp_path / "demo.stl", DEMO)
    body = [line for line in path.read_text(encoding="utf-8").splitlines() if line[:1] != "#"]
    clauses = conjuncts(DEMO)
    assert len(body) == len(clauses) == 4
    assert all(line.endswith(" &") for line in body[:-1])
    assert not body[-1].endswith("&")
    for line, clause in zip(body, clauses, strict=True):
        text = line.removesuffix(" &")
        assert parse(text) == clause
        if isinstance(clause, Or) or type(clause).__name__ == "Implies":
            assert text == f"({clause})"
        else:
            assert text == str(clause)
    # Without the brackets the body would read back as a different formula.
    assert parse(" & ".join(str(clause) for clause in clauses)) != DEMO
    assert load_formula(path) == DEMO


def test_a_formula_that_is_not_a_conjunction_is_one_line(tmp_path):
    formula = parse("x > 0 | y > 0")
    path = save_formula(tmp_path / "or.stl", formula)
    assert path.read_text(encoding="utf-8").splitlines()[-1] == "(x > 0.0 | y > 0.0)"
    assert load_formula(path) == formula


@settings(max_examples=100, deadline=None)
@given(formula=formulas)
def test_any_formula_survives_save_and_read(formula):
    with tempfile.TemporaryDirectory() as folder:
        path = save_formula(Path(folder) / "f.stl", formula, name="random")
        loaded = read_formula_file(path)
        assert loaded.formula == formula
        assert loaded.name == "random"
        assert loaded.sha256 == formula_hash(formula)


def test_keyword_arguments_override_the_record(tmp_path):
    record = full_record()
    path = save_formula(
        tmp_path / "o.stl", record, name="renamed", units={"x": "ft"}, sample_period_s=0.5
    )
    loaded = read_formula_file(path)
    assert loaded.name == "renamed"
    assert dict(loaded.units) == {"x": "ft"}
    assert loaded.sample_period_s == 0.5
    assert loaded.source == record.source  # not overridden: kept
    assert dict(loaded.extra) == dict(record.extra)
    assert loaded.formula == record.formula


def test_a_bare_formula_saves_only_version_and_hash(tmp_path):
    path = save_formula(tmp_path / "bare.stl", parse("G(x <= 1)"))
    assert path.read_text(encoding="utf-8").splitlines()[:-1] == [
        "# evoplan-formula: 1",
        f"# sha256: {formula_hash(parse('G(x <= 1)'))}",
    ]
    loaded = read_formula_file(path)
    assert loaded == FormulaFile(parse("G(x <= 1)"))
    assert (loaded.name, loaded.source, loaded.sample_period_s) == (None, None, None)
    assert dict(loaded.units) == {} and dict(loaded.extra) == {}


def test_a_headerless_file_reads_with_no_metadata(tmp_path):
    path = write(tmp_path / "plain.stl", "G(x <= 1) &\n  F[0,2](y > 0)\n")
    loaded = read_formula_file(path)
    assert loaded == FormulaFile(parse("G(x <= 1) & F[0,2](y > 0)"))


def test_save_is_atomic_and_leaves_no_temporary_files(tmp_path):
    target = tmp_path / "nested" / "dir" / "a.stl"
    save_formula(target, DEMO, name="first")
    save_formula(target, parse("G(x <= 2)"), name="second")  # overwrite in place
    assert sorted(p.name for p in target.parent.iterdir()) == ["a.stl"]
    assert read_formula_file(target).name == "second"
    assert load_formula(target) == parse("G(x <= 2)")


def test_rewrapping_lines_keeps_the_hash_valid(tmp_path):
    path = save_formula(tmp_path / "w.stl", full_record())
    text = path.read_text(encoding="utf-8")
    write(path, text.replace(" &\n", " &   # a comment\n     "))
    assert read_formula_file(path) == full_record()


# --- errors ------------------------------------------------------------------------------------


def test_editing_a_threshold_breaks_the_hash(tmp_path):
    path = save_formula(tmp_path / "e.stl", full_record())
    text = path.read_text(encoding="utf-8")
    assert "x <= 1.0" in text
    write(path, text.replace("x <= 1.0", "x <= 1.5"))
    with pytest.raises(FormulaFileError) as caught:
        read_formula_file(path)
    message = str(caught.value)
    assert message.startswith(f"{path}:{header_line(path, 'sha256')}: header 'sha256': ")
    assert "does not match the formula" in message
    assert "save_formula()" in message
    assert "delete the sha256 line" in message
    # The fix the message suggests works.
    write(
        path,
        "\n".join(
            line
            for line in text.replace("x <= 1.0", "x <= 1.5").split("\n")
            if not line.startswith("# sha256:")
        ),
    )
    assert load_formula(path) == parse(str(DEMO).replace("x <= 1.0", "x <= 1.5"))


@pytest.mark.parametrize("value", ["abc", "0", "-0.25", "nan", "inf", "", "0.25s"])
def test_bad_sample_period(tmp_path, value):
    path = write(
        tmp_path / "p.stl",
        f"# evoplan-formula: 1\n# name: p\n# sample_period_s: {value}\nG(x <= 1)\n",
    )
    with pytest.raises(FormulaFileError) as caught:
        read_formula_file(path)
    assert str(caught.value).startswith(f"{path}:3: header 'sample_period_s': ")
    assert "positive number of seconds" in str(caught.value)


@pytest.mark.parametrize(
    ("value", "item"),
    [
        ("speed", "speed"),
        ("speed=", "speed="),
        ("=m/s", "=m/s"),
        ("x=m,, y=s", ""),
        ("x=m, y", "y"),
    ],
)
def test_bad_units(tmp_path, value, item):
    path = write(tmp_path / "u.stl", f"# units: {value}\nG(x <= 1)\n")
    with pytest.raises(FormulaFileError) as caught:
        read_formula_file(path)
    message = str(caught.value)
    assert message.startswith(f"{path}:1: header 'units': ")
    assert f"expected 'signal=unit, ...', found {item!r}" in message


def test_units_may_be_empty_and_spaced(tmp_path):
    assert read_formula_file(write(tmp_path / "a.stl", "# units:\nG(x <= 1)\n")).units == {}
    spaced = read_formula_file(write(tmp_path / "b.stl", "#units :  x = m ,y=m/s  \nG(x <= 1)\n"))
    assert dict(spaced.units) == {"x": "m", "y": "m/s"}


@pytest.mark.parametrize("version", ["2", "0", "1.0", "one", ""])
def test_unsupported_format_version(tmp_path, version):
    path = write(tmp_path / "v.stl", f"# name: v\n# evoplan-formula: {version}\nG(x <= 1)\n")
    with pytest.raises(FormulaFileError) as caught:
        read_formula_file(path)
    message = str(caught.value)
    assert message.startswith(f"{path}:2: header 'evoplan-formula': ")
    assert f"format version {version!r} is not supported" in message
    assert "upgrade evoplan-gym" in message


def test_a_newer_version_is_reported_before_its_body_is_parsed(tmp_path):
    path = write(tmp_path / "v2.stl", "# evoplan-formula: 2\nG(x <= 1) U[0,3] (y > 0)\n")
    with pytest.raises(FormulaFileError, match="format version '2' is not supported"):
        read_formula_file(path)


def test_syntax_error_in_the_body_names_the_file_and_counts_header_lines(tmp_path):
    path = write(
        tmp_path / "s.stl",
        "# evoplan-formula: 1\n# name: s\n# units: x=m\nG(x <= 1) &\n  G(y >= ) &\n  F(x > 0)\n",
    )
    with pytest.raises(STLSyntaxError) as caught:
        read_formula_file(path)
    error = caught.value
    assert (error.line, error.column) == (5, 10)
    assert error.source == str(path)
    assert str(error).startswith(f"{path}: line 5, column 10: expected a number")
    assert "\n    G(y >= ) &\n" in str(error)


def test_header_line_numbers_count_lines_as_the_parser_does(tmp_path):
    """A header value holding a Unicode line separator does not shift later line numbers."""
    path = write(tmp_path / "n.stl", "# source: a\x85b\u2028c\n# units: x\nG(x <= 1)\n")
    with pytest.raises(FormulaFileError) as caught:
        read_formula_file(path)
    assert str(caught.value).startswith(f"{path}:2: header 'units': ")
    path = save_formula(tmp_path / "m.stl", DEMO, source="a\x85b\u2028c")
    assert read_formula_file(path).source == "a\x85b\u2028c"


def test_an_empty_body_is_a_syntax_error(tmp_path):
    path = write(tmp_path / "empty.stl", "# evoplan-formula: 1\n# name: empty\n")
    with pytest.raises(STLSyntaxError, match="empty formula") as caught:
        read_formula_file(path)
    assert caught.value.line == 3


def test_missing_file(tmp_path):
    missing = tmp_path / "nope" / "missing.stl"
    with pytest.raises(FileNotFoundError, match=r"missing\.stl") as caught:
        read_formula_file(missing)
    assert str(missing) in str(caught.value)
    with pytest.raises(FileNotFoundError, match=r"missing\.stl"):
        load_formula(missing)


@pytest.mark.parametrize(
    "overrides",
    [
        {"name": "two\nlines"},
        {"source": "carriage\rreturn"},
        {"name": " padded "},
        {"extra": {"note": "trailing "}},
        {"extra": {"bad key": "v"}},
        {"extra": {"name": "shadow"}},
        {"extra": {"evoplan-formula": "2"}},
        {"sample_period_s": 0.0},
        {"sample_period_s": -1.0},
        {"sample_period_s": float("inf")},
        {"units": {"x": "m,s"}},
        {"units": {"x": ""}},
        {"units": {"x=y": "m"}},
        {"units": {"x": " m"}},
    ],
)
def test_save_refuses_what_could_not_be_read_back(tmp_path, overrides):
    target = tmp_path / "bad.stl"
    with pytest.raises(ValueError):
        save_formula(target, DEMO, **overrides)
    assert list(tmp_path.iterdir()) == []


# --- as_formula --------------------------------------------------------------------------------


def test_as_formula_accepts_a_formula_text_or_path(tmp_path, monkeypatch):
    assert as_formula(DEMO) is DEMO
    assert as_formula("G(x <= 1) & F(y > 0)") == And(
        (Always(Atom("x", "<=", 1)), parse("F(y > 0)"))
    )
    path = save_formula(tmp_path / "f.stl", DEMO)
    assert as_formula(str(path)) == DEMO
    assert as_formula(path) == DEMO
    assert as_formula(PAPER) == load_formula(PAPER)
    monkeypatch.chdir(tmp_path)
    assert as_formula("f.stl") == DEMO
    # A path without the .stl suffix is still a path when it is a Path.
    other = path.rename(tmp_path / "f.formula")
    assert as_formula(other) == DEMO


def test_as_formula_errors():
    with pytest.raises(FileNotFoundError, match=r"nowhere\.stl"):
        as_formula("nowhere.stl")
    with pytest.raises(STLSyntaxError):
        as_formula("formulas/nowhere.txt")  # not .stl: read as formula text
    with pytest.raises(TypeError, match=r"expected a Formula, formula text, an \.stl path"):
        as_formula(3)
    with pytest.raises(FileNotFoundError, match=r"did you mean 'paper_scand'\?"):
        as_formula("paper_scnd")  # a bare name: a shipped formula, misspelt


def test_a_shipped_formula_loads_by_name_and_equals_the_repo_file():
    for name in shipped_names("formulas"):
        assert as_formula(name) == load_formula(ROOT / "configs" / "formulas" / f"{name}.stl")
    assert "paper_scand" in shipped_names("formulas")


def test_a_local_file_wins_over_a_shipped_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    save_formula(tmp_path / "paper_scand", parse("G(x >= 1)"))
    assert as_formula("paper_scand") == parse("G(x >= 1)")
