"""The package's layers: no module imports one of a higher layer, and each env is one folder.

Imports are read from the source (``ast``), function-local and ``TYPE_CHECKING`` ones included,
since a deferred import is still a dependency. Lowest layer first:

0. ``stl``: the formula language, importing nothing else of evoplan-gym;
1. ``predictor``, ``config``, ``llm``, ``traces``, ``formula_file``, ``atomic_io``, ``_lazy``,
   ``extras``, ``data`` (the shipped files, found by name);
2. ``envs`` and the package root (whose ``__init__`` registers the env ids);
3. ``wrappers``, ``policies``, ``mining``, ``planner``, ``predictors``;
4. ``integrations``, ``eval``, ``loop``;
5. ``cli.py`` and every ``<package>/cli.py``: the command line, on top of everything.

Modules of one layer may import each other. A new top-level module or package must be given a
layer here, or the test fails and says so.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

PACKAGE = Path(__file__).parents[1] / "evoplan_gym"
ROOT_NAME = "evoplan_gym"
LAYERS: tuple[tuple[str, ...], ...] = (
    ("stl",),
    (
        *("predictor", "config", "llm", "traces", "formula_file", "atomic_io", "_lazy"),
        "extras",
        "data",
    ),
    ("envs", ""),  # "": the package root, evoplan_gym/__init__.py
    ("wrappers", "policies", "mining", "planner", "predictors"),
    ("integrations", "eval", "loop"),
    ("cli",),
)
LAYER_OF = {part: index for index, parts in enumerate(LAYERS) for part in parts}


def module_name(path: Path, package: Path = PACKAGE) -> str:
    """``evoplan_gym/envs/crowdnav/env.py`` -> ``evoplan_gym.envs.crowdnav.env``."""
    parts = path.relative_to(package.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_module(name: str, package: Path = PACKAGE) -> bool:
    """Whether ``name`` (dotted, under evoplan_gym) is a module file or a package of the tree."""
    path = package.parent.joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def layer(name: str) -> tuple[int, str]:
    """The layer of a module of evoplan_gym and the part that decides it."""
    parts = name.split(".")
    part = "cli" if parts[-1] == "cli" else (parts[1] if len(parts) > 1 else "")
    if part not in LAYER_OF:
        raise AssertionError(
            f"{name}: '{part}' has no layer; add it to LAYERS in tests/test_layering.py "
            "(and to the layer list in the README's layout section)"
        )
    return LAYER_OF[part], part


def imports(
    source: str, importer: str, *, is_package: bool, package: Path = PACKAGE
) -> Iterator[tuple[int, str]]:
    """``(line, module)`` for every module that ``source`` (of ``importer``) imports, anywhere."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative (ruff bans them; resolved anyway so none slips through)
                anchor = importer.split(".")
                anchor = anchor[: len(anchor) - node.level + (1 if is_package else 0)]
                base = ".".join([*anchor, *([base] if base else [])])
            for alias in node.names:
                submodule = f"{base}.{alias.name}"
                yield node.lineno, submodule if is_module(submodule, package) else base


def violations(path: Path, package: Path = PACKAGE) -> list[str]:
    """Each import in ``path`` of a higher layer, as 'file:line: module (layer) imports ...'."""
    importer = module_name(path, package)
    own, own_part = layer(importer)
    source = path.read_text(encoding="utf-8")
    is_package = path.name == "__init__.py"
    found = []
    for line, target in imports(source, importer, is_package=is_package, package=package):
        if target != ROOT_NAME and not target.startswith(ROOT_NAME + "."):
            continue
        other, other_part = layer(target)
        if other > own:
            found.append(
                f"{path.relative_to(package.parent)}:{line}: {importer} "
                f"(layer {own}, {own_part or 'package root'}) imports {target} "
                f"(layer {other}, {other_part or 'package root'}): lower layers must not "
                "import higher ones; move the shared code down or the import up"
            )
    return found


def test_no_module_imports_a_higher_layer():
    found = [v for path in sorted(PACKAGE.rglob("*.py")) for v in violations(path)]
    assert found == [], "\n".join(found)


def test_each_env_is_one_folder():
    envs = PACKAGE / "envs"
    loose = sorted(p.name for p in envs.glob("*.py") if p.name != "__init__.py")
    assert loose == [], (
        f"modules directly under evoplan_gym/envs/: {', '.join(loose)}; each env is one "
        "folder (envs/<env>/ with its own __init__.py), shared parts live in the env they came "
        "from (e.g. envs/crowdnav/robot.py)"
    )
    folders = [p for p in envs.iterdir() if p.is_dir() and p.name != "__pycache__"]
    assert folders, "no env folders under evoplan_gym/envs/"
    missing = sorted(p.name for p in folders if not (p / "__init__.py").is_file())
    assert missing == [], f"env folders without __init__.py: {', '.join(missing)}"


# --- the checker itself, on a throwaway package ------------------------------------------------


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    package = tmp_path / ROOT_NAME
    for folder in ("stl", "envs", "envs/crowdnav", "planner"):
        (package / folder).mkdir(parents=True)
        (package / folder / "__init__.py").write_text("")
    (package / "__init__.py").write_text("")
    (package / "planner" / "cli.py").write_text("")
    (package / "envs" / "crowdnav" / "env.py").write_text("")
    return package


def test_checker_finds_function_local_and_from_imports(tree: Path):
    syntax = tree / "stl" / "syntax.py"
    syntax.write_text(
        "import numpy\n"
        "from evoplan_gym.stl import parser\n"
        "def f():\n"
        "    from evoplan_gym.envs.crowdnav import env\n"
    )
    (found,) = violations(syntax, tree)
    assert found.startswith(
        "evoplan_gym/stl/syntax.py:4: evoplan_gym.stl.syntax (layer 0, stl) imports "
        "evoplan_gym.envs.crowdnav.env (layer 2, envs)"
    )


def test_checker_puts_every_cli_module_on_top(tree: Path):
    solve = tree / "planner" / "solve.py"
    solve.write_text("from evoplan_gym.planner import cli\nimport evoplan_gym.envs\n")
    (found,) = violations(solve, tree)
    assert "imports evoplan_gym.planner.cli (layer 5, cli)" in found
    (tree / "planner" / "cli.py").write_text("import evoplan_gym.planner.solve\n")
    assert violations(tree / "planner" / "cli.py", tree) == []


def test_checker_resolves_relative_imports(tree: Path):
    init = tree / "stl" / "__init__.py"
    init.write_text("from ..envs import crowdnav\n")
    (found,) = violations(init, tree)
    assert "evoplan_gym/stl/__init__.py:1: evoplan_gym.stl (layer 0, stl) imports" in found
    assert "evoplan_gym.envs.crowdnav (layer 2, envs)" in found


def test_a_part_without_a_layer_is_named(tree: Path):
    (tree / "gadgets.py").write_text("")
    with pytest.raises(AssertionError, match="'gadgets' has no layer; add it to LAYERS"):
        violations(tree / "gadgets.py", tree)
