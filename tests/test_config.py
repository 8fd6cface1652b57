"""Tests for evoplan_gym.config: YAML experiment files into dataclasses, strictly (on a made-up
schema; the real ShieldConfig is tested in tests/wrappers/test_shield_config.py)."""

from __future__ import annotations

import enum
import pickle
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoplan_gym.config import ConfigError, from_dict, load_config, save_config, to_dict


class Monitor(enum.Enum):
    DISCRETE = "discrete"
    DENSE = "dense"


@dataclass
class LookaheadConfig:
    horizon: int
    alpha: float = 0.5
    imminence: dict[str, float] | None = None
    beam_width: int | None = None
    mode: Literal["filter", "replan"] = "filter"
    monitor: Monitor = Monitor.DISCRETE

    def __post_init__(self) -> None:
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"alpha must be in [0, 1], got {self.alpha}")


@dataclass
class EnvConfig:
    name: str
    num_humans: int = 3
    dt: float = 0.1


@dataclass
class Experiment:
    shield: LookaheadConfig
    envs: list[EnvConfig] = field(default_factory=list)
    goal_xy: tuple[float, float] = (0.0, 0.0)
    seeds: tuple[int, ...] = (0,)
    output_dir: Path = Path("results")
    extra: Any = None


FULL_YAML = """\
# corridor benchmark with the imminence shield
shield:
  horizon: 8
  alpha: 0.25
  imminence:
    human: 0.5
    wall: 0.2
  beam_width: null
  mode: replan
  monitor: DENSE          # by name; 'dense' (the value) works too
envs:
  - name: corridor
    num_humans: 4
  - name: crossing
    dt: 0.05
goal_xy: [3.5, -1.0]
seeds: [0, 1, 2]
output_dir: results/corridor
extra: {anything: [1, 2]}
"""

FULL = Experiment(
    shield=LookaheadConfig(
        horizon=8,
        alpha=0.25,
        imminence={"human": 0.5, "wall": 0.2},
        beam_width=None,
        mode="replan",
        monitor=Monitor.DENSE,
    ),
    envs=[EnvConfig("corridor", num_humans=4), EnvConfig("crossing", dt=0.05)],
    goal_xy=(3.5, -1.0),
    seeds=(0, 1, 2),
    output_dir=Path("results/corridor"),
    extra={"anything": [1, 2]},
)


def write(tmp_path: Path, text: str, name: str = "exp.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def config_error(tmp_path: Path, text: str) -> str:
    """The message of the ConfigError that loading ``text`` as a file raises."""
    with pytest.raises(ConfigError) as info:
        load_config(write(tmp_path, text), Experiment)
    return str(info.value)


def test_missing_keys_take_the_dataclass_defaults() -> None:
    assert from_dict(Experiment, {"shield": {"horizon": 5}}) == Experiment(LookaheadConfig(5))


def test_full_yaml_file_loads_every_field_type(tmp_path: Path) -> None:
    loaded = load_config(write(tmp_path, FULL_YAML), Experiment)
    assert loaded == FULL
    assert isinstance(loaded.output_dir, Path)
    assert isinstance(loaded.goal_xy, tuple)


def test_load_config_accepts_str_path_and_mapping(tmp_path: Path) -> None:
    path = write(tmp_path, FULL_YAML)
    assert load_config(str(path), Experiment) == FULL
    assert load_config(to_dict(FULL), Experiment) == FULL


def test_enum_by_value_and_literal() -> None:
    shield = from_dict(LookaheadConfig, {"horizon": 1, "monitor": "dense", "mode": "replan"})
    assert (shield.monitor, shield.mode) == (Monitor.DENSE, "replan")


def test_int_is_promoted_to_float() -> None:
    experiment = from_dict(Experiment, {"shield": {"horizon": 5, "alpha": 1}, "goal_xy": [1, 2]})
    assert experiment.shield.alpha == 1.0 and type(experiment.shield.alpha) is float
    assert [type(v) for v in experiment.goal_xy] == [float, float]


def test_exponent_float_without_dot_reads_as_float(tmp_path: Path) -> None:
    # YAML 1.1 would read 3e-1 as the string '3e-1'.
    loaded = load_config(write(tmp_path, "shield: {horizon: 1, alpha: 3e-1}\n"), Experiment)
    assert loaded.shield.alpha == pytest.approx(0.3)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        pytest.param(
            "shield: {horizon: true}\n",
            "shield.horizon: expected int, got bool True; fix: write a number",
            id="bool-for-int",
        ),
        pytest.param(
            "shield: {horizon: 1, alpha: false}\n",
            "shield.alpha: expected float, got bool False",
            id="bool-for-float",
        ),
        pytest.param(
            "shield:\n  horizon: '5'\n",
            "exp.yaml:2: shield.horizon: expected int, got str '5'; fix: remove the quotes",
            id="quoted-int",
        ),
        pytest.param(
            "shield: {horizon: 5.0}\n",
            "shield.horizon: expected int, got float 5.0; fix: write 5, without a decimal point",
            id="float-for-int",
        ),
        pytest.param(
            "shield:\n  horizon: 5\n  imminence:\n    human: close\n",
            "exp.yaml:4: shield.imminence.human: expected float, got str 'close'",
            id="dict-value-inside-optional",
        ),
        pytest.param(
            "shield: {horizon: 5, beam_width: wide}\n",
            "shield.beam_width: expected int or null, got str 'wide'",
            id="optional-int",
        ),
        pytest.param(
            "shield: {horizon: 5}\nenvs:\n  - name: a\n  - name: b\n    num_humans: many\n",
            "exp.yaml:5: envs[1].num_humans: expected int, got str 'many'",
            id="list-item-path",
        ),
        pytest.param(
            "shield: {horizon: 5}\nenvs:\n  - &corridor {name: a, num_humans: 2}\n"
            "  - <<: *corridor\n    num_humans: many\n",
            "exp.yaml:5: envs[1].num_humans: expected int, got str 'many'",
            id="merge-key-override",
        ),
        pytest.param(
            "shield: {horizon: 5}\nenvs: [{name: a}, {name: 7}]\n",
            "envs[1].name: expected str, got int 7",
            id="str-field-given-int",
        ),
        pytest.param(
            "shield: {horizon: 5}\nenvs: [{name: yes}]\n",
            "envs[0].name: expected str, got bool True; fix: quote it",
            id="yes-is-a-bool",
        ),
        pytest.param(
            "shield:\n  horizon: 5\n  horizn: 6\n",
            "exp.yaml:3: shield.horizn: unknown key 'horizn' in LookaheadConfig; fix: did you "
            "mean 'horizon'? valid keys: horizon, alpha, imminence, beam_width, mode, monitor",
            id="unknown-key",
        ),
        pytest.param(
            "shield:\n  alpha: 0.1\n",
            "exp.yaml:1: shield.horizon: missing required key (expected int); "
            "fix: add 'horizon: ...' to shield",
            id="missing-nested-key",
        ),
        pytest.param(
            "envs: []\n",
            "exp.yaml:1: shield: missing required key (expected a mapping of LookaheadConfig keys)",
            id="missing-section",
        ),
        pytest.param(
            "shield: {horizon: 5, mode: filtr}\n",
            "shield.mode: expected one of 'filter', 'replan', got str 'filtr'; "
            "fix: did you mean 'filter'?",
            id="bad-literal",
        ),
        pytest.param(
            "shield: {horizon: 5, monitor: dens}\n",
            "shield.monitor: expected one of 'discrete', 'dense' (Monitor), got str 'dens'; "
            "fix: did you mean 'dense'?",
            id="bad-enum",
        ),
        pytest.param(
            "shield: {horizon: 5}\ngoal_xy: [1, 2, 3]\n",
            "goal_xy: expected a list of 2 items (float, float), got list [1, 2, 3]",
            id="fixed-tuple-length",
        ),
        pytest.param(
            "shield: {horizon: 5}\nseeds: [0, x]\n",
            "seeds[1]: expected int, got str 'x'",
            id="variadic-tuple-item",
        ),
        pytest.param(
            "shield:\n",
            "shield: expected a mapping of LookaheadConfig keys, got null; fix: a key with nothing",
            id="empty-section",
        ),
        pytest.param(
            "shield:\n  horizon: 5\n  alpha: 1.5\n",
            "exp.yaml:1: shield: invalid LookaheadConfig: alpha must be in [0, 1], got 1.5",
            id="post-init",
        ),
        pytest.param(
            "- shield\n- envs\n",
            "exp.yaml:1: top level: expected a mapping of Experiment keys, got list",
            id="top-level-list",
        ),
        pytest.param(
            "just a string\n",
            "top level: expected a mapping of Experiment keys, got str 'just a string'",
            id="top-level-scalar",
        ),
        pytest.param(
            "# only a comment\n",
            "exp.yaml: the file is empty; fix: write the Experiment keys as a YAML mapping",
            id="empty-file",
        ),
    ],
)
def test_error_names_path_expectation_and_fix(tmp_path: Path, text: str, expected: str) -> None:
    message = config_error(tmp_path, text)
    assert expected in message
    assert message.startswith(str(tmp_path / "exp.yaml"))


def test_yaml_syntax_error_names_file_line_and_column(tmp_path: Path) -> None:
    message = config_error(tmp_path, "shield:\n  horizon: [1, 2\n  alpha: 0.5\n")
    assert re.match(
        re.escape(str(tmp_path / "exp.yaml")) + r":3:\d+: invalid YAML: expected ',' or ']'",
        message,
    ), message


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read the config file"):
        load_config(tmp_path / "nope.yaml", Experiment)


def test_from_dict_prefixes_path_and_keeps_no_source() -> None:
    with pytest.raises(ConfigError) as info:
        from_dict(LookaheadConfig, {"horizon": "5"}, path="experiment.shield")
    assert str(info.value).startswith("experiment.shield.horizon: expected int, got str '5'")
    assert (info.value.key_path, info.value.source, info.value.line) == (
        "experiment.shield.horizon",
        None,
        None,
    )


def test_config_error_is_a_value_error_and_pickles(tmp_path: Path) -> None:
    with pytest.raises(ValueError) as info:
        load_config(write(tmp_path, "shield: {horizon: x}\n"), Experiment)
    copy = pickle.loads(pickle.dumps(info.value))
    assert isinstance(copy, ConfigError)
    assert str(copy) == str(info.value)


def test_schema_errors_are_type_errors() -> None:
    @dataclass
    class Unsupported:
        values: set[int]

    @dataclass
    class Local:
        x: int = 0

    @dataclass
    class Unresolvable:  # its hint "Local" names a function-local class
        inner: Local

    with pytest.raises(TypeError, match="schema must be a dataclass type"):
        from_dict(dict, {})
    with pytest.raises(TypeError, match="unsupported config field type"):
        from_dict(Unsupported, {"values": [1]})
    with pytest.raises(TypeError, match="cannot resolve the field types of"):
        from_dict(Unresolvable, {})


def test_to_dict_gives_plain_yaml_types() -> None:
    plain = to_dict(FULL)
    assert plain["shield"]["monitor"] == "dense"
    assert plain["output_dir"] == "results/corridor"
    assert plain["goal_xy"] == [3.5, -1.0]
    assert plain["seeds"] == [0, 1, 2]
    assert plain["envs"][1] == {"name": "crossing", "num_humans": 3, "dt": 0.05}


def test_to_dict_rejects_values_without_a_yaml_form() -> None:
    with pytest.raises(TypeError, match=r"extra: cannot write object"):
        to_dict(Experiment(LookaheadConfig(1), extra=object()))


def test_save_config_round_trips_and_leaves_no_temp_files(tmp_path: Path) -> None:
    target = tmp_path / "out" / "experiment.yaml"
    assert save_config(FULL, target) == target
    save_config(FULL, target)  # overwriting goes through a temp file too
    assert load_config(target, Experiment) == FULL
    assert [p.name for p in tmp_path.rglob("*") if p.is_file()] == ["experiment.yaml"]


finite = st.floats(allow_nan=False, allow_infinity=False)
texts = st.text(max_size=12)
shields = st.builds(
    LookaheadConfig,
    horizon=st.integers(),
    alpha=st.floats(0.0, 1.0),
    imminence=st.none() | st.dictionaries(texts, finite, max_size=3),
    beam_width=st.none() | st.integers(min_value=0),
    mode=st.sampled_from(["filter", "replan"]),
    monitor=st.sampled_from(Monitor),
)
experiments = st.builds(
    Experiment,
    shield=shields,
    envs=st.lists(st.builds(EnvConfig, name=texts, num_humans=st.integers(), dt=finite)),
    goal_xy=st.tuples(finite, finite),
    seeds=st.lists(st.integers(), max_size=4).map(tuple),
    output_dir=texts.map(Path),
    extra=st.none() | texts | st.lists(st.integers(), max_size=3),
)


@given(experiments)
def test_from_dict_inverts_to_dict(experiment: Experiment) -> None:
    assert from_dict(Experiment, to_dict(experiment)) == experiment


@settings(max_examples=50, deadline=None)
@given(experiments)
def test_yaml_file_round_trip(experiment: Experiment) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = save_config(experiment, Path(folder) / "experiment.yaml")
        assert load_config(path, Experiment) == experiment


def test_awkward_strings_survive_the_yaml_round_trip(tmp_path: Path) -> None:
    names = ("3e-4", "1.e5", "yes", "null", "<<", "café", "\x85", "\u2028", " padded ", "")
    experiment = Experiment(LookaheadConfig(1), envs=[EnvConfig(name) for name in names])
    path = save_config(experiment, tmp_path / "experiment.yaml")
    assert load_config(path, Experiment) == experiment
