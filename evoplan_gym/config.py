"""Experiment configs: YAML files read into typed dataclasses, with strict validation.

A typo or a wrongly typed value fails at start-up, naming the file, line, dotted key path and
fix, instead of silently falling back to a default hours into a run. What uses it today:

- :func:`load_config` reads ``configs/shield/*.yaml`` into
  :class:`~evoplan_gym.wrappers.shield.ShieldConfig` for
  :meth:`ShieldWrapper.from_config <evoplan_gym.wrappers.shield.ShieldWrapper.from_config>`;
- :func:`with_overrides` turns ``gym.make(id, config={...})`` into the envs' config
  dataclasses (``CrowdNavConfig``, ``DrivingConfig``), merging nested dicts key by key;
- :func:`to_dict` gives the envs' ``default_config()``.

New settings (the miner, trainer and evaluator) declare a dataclass and read their files the
same way.

Example::

    from dataclasses import dataclass, field
    from evoplan_gym.config import load_config

    @dataclass
    class Lookahead:
        horizon: int
        alpha: float = 0.5

    @dataclass
    class Experiment:
        shield: Lookahead
        seeds: list[int] = field(default_factory=lambda: [0])

    experiment = load_config("configs/corridor.yaml", Experiment)  # shield: {horizon: 5}
    experiment.shield.alpha  # 0.5, the default

and ``horizon: '5'`` in that file fails with::

    ConfigError: configs/corridor.yaml:2: shield.horizon: expected int, got str '5';
    fix: remove the quotes, so YAML reads the value itself and not a string

Field types: ``bool``, ``int``, ``float`` (an int is accepted; a bool is not a number here),
``str``, :class:`~pathlib.Path`, ``Literal[...]``, :class:`enum.Enum` subclasses (by value or
name), unions such as ``X | None``, ``list[T]``, ``tuple[T, ...]`` and fixed tuples,
``dict[K, V]``, nested dataclasses, and ``Any`` (passed through unchecked). A schema's
``__post_init__`` may raise :class:`ValueError` or :class:`TypeError` for range checks; the error
comes back as a :class:`ConfigError` naming the section.

YAML is read as PyYAML reads it (YAML 1.1), except that exponent floats without a dot, such as
``3e-4``, are floats as in YAML 1.2 rather than strings.
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import os
import re
import reprlib
import types
from collections.abc import Callable, Mapping
from pathlib import Path, PurePath
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

import yaml

from evoplan_gym.atomic_io import atomic_write

__all__ = ["ConfigError", "from_dict", "load_config", "save_config", "to_dict"]

T = TypeVar("T")

_NONE_TYPE = type(None)
_UNION_ORIGINS = (Union, types.UnionType)

# name shown in messages, the Python types accepted, and the conversion to the field's type.
_SCALARS: dict[type, tuple[str, tuple[type, ...], Callable[[Any], Any]]] = {
    bool: ("bool", (bool,), bool),
    int: ("int", (int,), int),
    float: ("float", (int, float), float),
    str: ("str", (str,), str),
    Path: ("path", (str, os.PathLike), Path),
}

# PyYAML (YAML 1.1) reads ``3e-4`` as a string; configs write learning rates and tolerances that
# way, so read them as floats as YAML 1.2 does. The dumper shares the rule, so that the *string*
# "3e-4" is written quoted and reads back as a string.
_EXPONENT_FLOAT = re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$")

# The last ``.key`` or ``[index]`` of a dotted key path.
_LAST_KEY = re.compile(r"(?:\.[^.\[]*|\[\d+\])$")


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, reading ``3e-4`` as a float."""


class _Dumper(yaml.SafeDumper):
    """PyYAML's safe dumper, quoting the strings that :class:`_Loader` would read as floats."""


_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _EXPONENT_FLOAT, list("-+0123456789"))
_Dumper.add_implicit_resolver("tag:yaml.org,2002:float", _EXPONENT_FLOAT, list("-+0123456789"))


class ConfigError(ValueError):
    """A config does not fit its schema; the message says where, what, and how to fix it.

    The message reads ``source:line: key.path: problem; fix: hint``, leaving out what is unknown.

    :param problem: what is wrong, e.g. ``"expected int, got str '5'"``.
    :param key_path: the dotted key path, e.g. ``"envs[2].num_humans"``; ``""`` is the top
        level, and ``None`` means the problem is not about one key (a YAML syntax error).
    :param fix: how to fix it, or ``None`` when the problem says it all.
    :param source: the config file, when the config came from one.
    :param line: the 1-based line in ``source``, when known.
    :param column: the 1-based column in ``source``, when known.
    """

    def __init__(
        self,
        problem: str,
        key_path: str | None = None,
        fix: str | None = None,
        source: str | None = None,
        line: int | None = None,
        column: int | None = None,
    ) -> None:
        super().__init__(problem)
        self.problem = problem
        self.key_path = key_path
        self.fix = fix
        self.source = source
        self.line = line
        self.column = column

    def __str__(self) -> str:
        where = ""
        if self.source is not None:
            where = self.source
            if self.line is not None:
                where += f":{self.line}"
                if self.column is not None:
                    where += f":{self.column}"
            where += ": "
        key = "" if self.key_path is None else f"{self.key_path or 'top level'}: "
        fix = f"; fix: {self.fix}" if self.fix else ""
        return f"{where}{key}{self.problem}{fix}"


class _Mismatch(Exception):
    """A value is not of the type being tried; :func:`_convert` turns it into a ConfigError."""


def load_config(source: str | os.PathLike[str] | Mapping[str, Any], schema: type[T]) -> T:
    """Read an experiment config into ``schema``, failing loudly on anything that does not fit.

    :param source: a path to a YAML file (a ``str`` is always a path, never YAML text), or an
        already-parsed mapping.
    :param schema: the dataclass type to build.
    :returns: the ``schema`` instance.
    :raises ConfigError: if the file cannot be read or parsed, or does not fit ``schema``; for
        a file, the message names it and, where known, the line.
    """
    if isinstance(source, Mapping):
        return from_dict(schema, source)
    name = os.fspath(source)
    try:
        text = Path(name).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        fix = "load_config takes a file path or a mapping, not YAML text" if "\n" in name else None
        raise ConfigError(f"cannot read the config file: {exc}", None, fix, name) from exc
    data, lines = _parse_yaml(text, name)
    if data is None:
        raise ConfigError(
            "the file is empty", None, f"write the {schema.__name__} keys as a YAML mapping", name
        )
    try:
        return from_dict(schema, data)
    except ConfigError as err:
        err.source, err.line = name, _line_of(lines, err.key_path)
        raise


def from_dict(schema: type[T], mapping: Mapping[str, Any], *, path: str = "") -> T:
    """Build ``schema`` from a mapping, recursing into nested dataclasses by their type hints.

    Missing keys take the dataclass defaults; unknown keys and mistyped values are errors.

    :param schema: the dataclass type to build.
    :param mapping: the keys and values, as parsed from YAML (or built in code).
    :param path: the dotted key path of ``mapping`` in a larger config, prefixed to error paths.
    :returns: the ``schema`` instance.
    :raises ConfigError: if ``mapping`` does not fit ``schema``.
    :raises TypeError: if ``schema`` is not a dataclass, or has a field type not supported here.
    """
    if not (isinstance(schema, type) and dataclasses.is_dataclass(schema)):
        raise TypeError(f"schema must be a dataclass type, got {schema!r}")
    return _convert(schema, mapping, path)


def with_overrides(
    schema: type[T], overrides: Mapping[str, Any] | None, *, path: str = "config"
) -> T:
    """`schema`'s defaults with `overrides` applied, validated: the ``gym.make(id, config=...)``
    convention. Nested dicts merge key by key, so ``{"robot": {"radius": 0.3}}`` keeps the other
    robot settings; an unknown key fails with its dotted path under `path`."""
    return from_dict(schema, _merge_dicts(to_dict(schema()), dict(overrides or {})), path=path)


def _merge_dicts(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _merge_dicts(merged[key], value)
        else:
            merged[key] = value
    return merged


def to_dict(instance: object) -> dict[str, Any]:
    """Turn a config dataclass into plain YAML-safe data that :func:`from_dict` reads back.

    Enums become their values, paths strings, tuples lists; fields with ``init=False`` are left
    out, since :func:`from_dict` would reject them.

    :param instance: a dataclass instance.
    :returns: nested dicts, lists and scalars (``None``, bool, int, float, str).
    :raises TypeError: if ``instance`` is not a dataclass instance, or holds a value (say, in an
        ``Any`` field) that has no YAML form.
    """
    if isinstance(instance, type) or not dataclasses.is_dataclass(instance):
        raise TypeError(f"to_dict needs a dataclass instance, got {instance!r}")
    return _plain(instance, "")


def save_config(instance: object, path: str | os.PathLike[str]) -> Path:
    """Write a config dataclass as YAML, atomically, so a crash never leaves half a config.

    :param instance: a dataclass instance; see :func:`to_dict`.
    :param path: the destination file; its folder is created if missing.
    :returns: the path written.
    """
    # No allow_unicode: with it, PyYAML writes characters such as U+0085 and U+2028 unescaped,
    # and they read back as line breaks; escaped non-ASCII text reads back exactly.
    text = yaml.dump(to_dict(instance), Dumper=_Dumper, sort_keys=False)
    return atomic_write(path, text)


def _parse_yaml(text: str, source: str) -> tuple[Any, dict[str, int]]:
    """Parse YAML text; return the data and the 1-based line of each dotted key path in it."""
    try:
        loader = _Loader(text)
        try:
            node = loader.get_single_node()
            data = None if node is None else loader.construct_document(node)
        finally:
            loader.dispose()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        syntax = isinstance(exc, yaml.scanner.ScannerError | yaml.parser.ParserError)
        problem = f"invalid YAML: {exc.problem}" + (f" ({exc.context})" if exc.context else "")
        raise ConfigError(
            problem,
            None,
            "check the indentation, quoting and brackets there" if syntax else None,
            source,
            None if mark is None else mark.line + 1,
            None if mark is None else mark.column + 1,
        ) from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"invalid YAML: {exc}", None, None, source) from exc
    lines: dict[str, int] = {}
    if node is not None:
        _record_lines(node, "", node.start_mark.line + 1, lines, set())
    return data, lines


def _record_lines(
    node: yaml.Node, path: str, line: int, lines: dict[str, int], seen: set[int]
) -> None:
    """Fill ``lines`` with the line of ``node`` and of every key and item below it.

    A node reached again through a YAML alias is not walked again (a recursive alias would
    never end); the keys below it then fall back to the alias's line.
    """
    lines[path] = line
    if id(node) in seen:
        return
    seen.add(id(node))
    if isinstance(node, yaml.MappingNode):
        for key, child in node.value:
            _record_lines(child, _key(path, key.value), key.start_mark.line + 1, lines, seen)
    elif isinstance(node, yaml.SequenceNode):
        for index, child in enumerate(node.value):
            _record_lines(child, _item(path, index), child.start_mark.line + 1, lines, seen)


def _line_of(lines: dict[str, int], key_path: str | None) -> int | None:
    """The line of ``key_path``, or of its nearest ancestor in the file (for a missing key)."""
    path = key_path
    while path is not None:
        if path in lines:
            return lines[path]
        if not path:
            return None
        shorter = _LAST_KEY.sub("", path, count=1)
        path = shorter if shorter != path else ""
    return None


def _key(path: str, key: object) -> str:
    return f"{path}.{key}" if path else str(key)


def _item(path: str, index: int) -> str:
    return f"{path}[{index}]"


def _convert(tp: Any, value: Any, path: str) -> Any:
    """Convert ``value`` at ``path`` to ``tp``, or raise a ConfigError saying what was expected."""
    try:
        return _coerce(tp, value, path)
    except _Mismatch:
        raise ConfigError(
            f"expected {_describe(tp)}, got {_describe_value(value)}", path, _fix_for(tp, value)
        ) from None


def _coerce(tp: Any, value: Any, path: str) -> Any:
    """Convert ``value`` to ``tp``; raise :class:`_Mismatch` if it is not of that type at all.

    Errors further down (a list item, a nested key) are raised as ConfigError with their path.
    """
    origin, args = get_origin(tp) or tp, get_args(tp)
    if tp is Any:
        return value
    if tp is _NONE_TYPE:
        if value is None:
            return None
        raise _Mismatch
    if origin in _UNION_ORIGINS:
        return _coerce_union(args, value, path)
    if origin is Literal:
        for choice in args:
            if type(choice) is type(value) and choice == value:
                return choice
        raise _Mismatch
    if origin in (list, tuple):
        return _coerce_sequence(origin, args, value, path)
    if origin is dict:
        if not isinstance(value, Mapping):
            raise _Mismatch
        key_type, value_type = args or (Any, Any)
        return {
            _convert(key_type, key, _key(path, key)): _convert(value_type, item, _key(path, key))
            for key, item in value.items()
        }
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return _build(tp, value, path)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return _coerce_enum(tp, value)
    if tp in _SCALARS:
        _, accepted, make = _SCALARS[tp]
        if isinstance(value, accepted) and (tp is bool or not isinstance(value, bool)):
            return make(value)
        raise _Mismatch
    raise TypeError(f"{path or 'top level'}: unsupported config field type {tp!r}")


def _coerce_union(arms: tuple[Any, ...], value: Any, path: str) -> Any:
    """Try each arm in order; if a value had the right shape but bad contents, say why."""
    if value is None and _NONE_TYPE in arms:
        return None
    deeper: ConfigError | None = None
    for arm in arms:
        try:
            return _coerce(arm, value, path)
        except _Mismatch:
            continue
        except ConfigError as err:
            deeper = deeper or err
    if deeper is not None:
        raise deeper
    raise _Mismatch


def _coerce_sequence(origin: type, args: tuple[Any, ...], value: Any, path: str) -> Any:
    """Convert a YAML list to ``list[T]``, ``tuple[T, ...]`` or a fixed ``tuple[A, B]``."""
    if not isinstance(value, list | tuple):
        raise _Mismatch
    if origin is tuple and args and args[-1] is not Ellipsis:
        if len(value) != len(args):
            raise _Mismatch
        item_types: list[Any] = list(args)
    else:
        item_types = [args[0] if args else Any] * len(value)
    items = [
        _convert(tp, item, _item(path, i))
        for i, (tp, item) in enumerate(zip(item_types, value, strict=True))
    ]
    return items if origin is list else tuple(items)


def _coerce_enum(tp: type[enum.Enum], value: Any) -> enum.Enum:
    """Find the member of ``tp`` whose value is ``value``, or whose name is."""
    if isinstance(value, tp):
        return value
    for member in tp:
        if type(member.value) is type(value) and member.value == value:
            return member
    if isinstance(value, str) and value in tp.__members__:
        return tp[value]
    raise _Mismatch


def _build(schema: type, value: Any, path: str) -> Any:
    """Build a dataclass from a mapping: reject unknown keys, require keys without defaults."""
    if isinstance(value, schema):
        return value
    if not isinstance(value, Mapping):
        raise _Mismatch
    field_types, required = _schema_fields(schema)
    for key in value:
        if key not in field_types:
            raise ConfigError(
                f"unknown key {key!r} in {schema.__name__}",
                _key(path, key),
                _unknown_key_fix(str(key), list(field_types)),
            )
    for name in field_types:
        if name in required and name not in value:
            raise ConfigError(
                f"missing required key (expected {_describe(field_types[name])})",
                _key(path, name),
                f"add '{name}: ...' to {path or 'the top level'}",
            )
    kwargs = {
        name: _convert(tp, value[name], _key(path, name))
        for name, tp in field_types.items()
        if name in value
    }
    try:
        return schema(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"invalid {schema.__name__}: {exc}", path) from exc


def _schema_fields(schema: type) -> tuple[dict[str, Any], set[str]]:
    """The resolved type of each ``__init__`` field of ``schema``, and the required field names."""
    try:
        hints = get_type_hints(schema)
    except NameError as exc:
        raise TypeError(
            f"cannot resolve the field types of {schema.__qualname__}: {exc} "
            "(a config schema's field types must be importable from its module)"
        ) from exc
    init_fields = [f for f in dataclasses.fields(schema) if f.init]
    required = {
        f.name
        for f in init_fields
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    }
    return {f.name: hints[f.name] for f in init_fields}, required


def _unknown_key_fix(key: str, valid: list[str]) -> str:
    close = difflib.get_close_matches(key, valid, n=1)
    guess = f"did you mean {close[0]!r}? " if close else ""
    return f"{guess}valid keys: {', '.join(valid) or '(none)'}"


def _describe(tp: Any) -> str:
    """Say in words what a field of type ``tp`` takes, as a config author would write it."""
    origin, args = get_origin(tp) or tp, get_args(tp)
    if tp is Any:
        return "any value"
    if tp is _NONE_TYPE:
        return "null"
    if origin in _UNION_ORIGINS:
        arms = [arm for arm in args if arm is not _NONE_TYPE]
        return " or ".join(
            [_describe(arm) for arm in arms] + (["null"] if _NONE_TYPE in args else [])
        )
    if origin is Literal:
        return "one of " + ", ".join(map(repr, args))
    if origin is tuple and args and args[-1] is not Ellipsis:
        return f"a list of {len(args)} items ({', '.join(map(_describe, args))})"
    if origin in (list, tuple):
        return f"a list of {_describe(args[0]) if args else 'any value'}"
    if origin is dict:
        key_type, value_type = args or (Any, Any)
        return f"a mapping of {_describe(key_type)} to {_describe(value_type)}"
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return f"a mapping of {tp.__name__} keys"
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return f"one of {', '.join(repr(member.value) for member in tp)} ({tp.__name__})"
    return _SCALARS[tp][0] if tp in _SCALARS else repr(tp)


def _describe_value(value: Any) -> str:
    return "null" if value is None else f"{type(value).__name__} {reprlib.repr(value)}"


def _fix_for(tp: Any, value: Any) -> str | None:
    """Suggest a fix for the usual YAML slips: quoted numbers, yes/no booleans, near-miss names."""
    arms = get_args(tp) if get_origin(tp) in _UNION_ORIGINS else (tp,)
    numeric = int in arms or float in arms
    if value is None:
        return "a key with nothing after the colon is null: give a value, or delete the key"
    if isinstance(value, bool):
        if numeric:
            return "write a number; true/false/yes/no/on/off are booleans in YAML"
        if str in arms:
            return "quote it; unquoted true/false/yes/no/on/off are booleans in YAML"
    if isinstance(value, str) and (
        (numeric and _is_number(value)) or (bool in arms and value.lower() in ("true", "false"))
    ):
        return "remove the quotes, so YAML reads the value itself and not a string"
    if isinstance(value, float) and int in arms and value.is_integer():
        return f"write {int(value)}, without a decimal point"
    if isinstance(value, str):
        close = difflib.get_close_matches(value, _string_choices(arms), n=1)
        if close:
            return f"did you mean {close[0]!r}?"
    return None


def _string_choices(arms: tuple[Any, ...]) -> list[str]:
    """The string values that the Literal and Enum arms of a field accept."""
    choices: list[str] = []
    for arm in arms:
        if get_origin(arm) is Literal:
            choices += [choice for choice in get_args(arm) if isinstance(choice, str)]
        elif isinstance(arm, type) and issubclass(arm, enum.Enum):
            choices += [member.value for member in arm if isinstance(member.value, str)]
    return choices


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _plain(value: Any, path: str) -> Any:
    """Turn ``value`` (at ``path``, for the error message) into YAML-safe builtins."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {
            f.name: _plain(getattr(value, f.name), _key(path, f.name))
            for f in dataclasses.fields(value)
            if f.init
        }
    if isinstance(value, enum.Enum):
        return _plain(value.value, path)
    if isinstance(value, PurePath):
        return str(value)
    if isinstance(value, list | tuple):
        return [_plain(item, _item(path, i)) for i, item in enumerate(value)]
    if isinstance(value, Mapping):
        return {_plain(key, path): _plain(item, _key(path, key)) for key, item in value.items()}
    if value is None:
        return None
    for kind in (bool, int, float, str):
        if isinstance(value, kind):
            return kind(value)
    raise TypeError(f"{path or 'top level'}: cannot write {_describe_value(value)} as YAML")
