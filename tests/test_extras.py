"""The extras of pyproject.toml: what only an extra installs is imported only by the glue for it.

``pip install evoplan-gym`` leaves out torch, Stable-Baselines3 and PettingZoo; so no module
outside ``evoplan_gym/integrations/`` may import them at module level (the learned policies import
them inside the functions that use them, through ``evoplan_gym.extras.require``), and a missing
extra is named in the error.
"""

from __future__ import annotations

import ast
import importlib
import importlib.metadata
import re
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
PACKAGE = ROOT / "evoplan_gym"
GLUE = PACKAGE / "integrations"
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]


def distribution(requirement: str) -> str:
    """``"stable-baselines3==2.9.2"`` -> ``"stable-baselines3"`` (PEP 503 normalised)."""
    name = re.match(r"[A-Za-z0-9._-]+", requirement)
    assert name is not None, requirement
    return re.sub(r"[-_.]+", "-", name.group()).lower()


CORE = {distribution(r) for r in PROJECT["dependencies"]}
EXTRA_OF = {
    distribution(requirement): extra
    for extra, requirements in PROJECT["optional-dependencies"].items()
    for requirement in requirements
    if extra != "test" and distribution(requirement) not in CORE
}


def module_level_imports(path: Path) -> set[tuple[int, str]]:
    """``(line, top-level name)`` of every absolute import that runs when ``path`` is imported
    (module body, its ``if``/``try`` blocks but ``if TYPE_CHECKING``; not inside functions)."""
    found = set()
    todo: list[ast.stmt] = list(ast.parse(path.read_text(encoding="utf-8")).body)
    while todo:
        node = todo.pop()
        if isinstance(node, ast.If) and ast.unparse(node.test).endswith("TYPE_CHECKING"):
            todo += node.orelse  # the body never runs
        elif isinstance(node, ast.If | ast.Try):
            todo += [*node.body, *node.orelse, *getattr(node, "finalbody", [])]
            todo += [s for handler in getattr(node, "handlers", []) for s in handler.body]
        if isinstance(node, ast.Import):
            found |= {(node.lineno, alias.name.split(".")[0]) for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            found.add((node.lineno, node.module.split(".")[0]))
    return found


def test_sb3_and_multiagent_stacks_are_extras_not_core():
    assert {"torch", "stable-baselines3", "pettingzoo", "ray"}.isdisjoint(CORE)
    assert EXTRA_OF["torch"] == EXTRA_OF["stable-baselines3"] == EXTRA_OF["rich"] == "sb3"
    assert EXTRA_OF["pettingzoo"] == "multiagent"
    assert EXTRA_OF["ray"] == "ray"
    assert {"evoplan-gym[sb3]", "evoplan-gym[ray]"} <= set(PROJECT["optional-dependencies"]["test"])
    extras = ("sb3", "multiagent", "ray")
    pins = [r for extra in extras for r in PROJECT["optional-dependencies"][extra]]
    assert all(re.fullmatch(r"[A-Za-z0-9._-]+==[0-9][0-9A-Za-z.]*", pin) for pin in pins), pins


def test_only_the_integrations_import_what_an_extra_installs():
    distributions = importlib.metadata.packages_distributions()
    offending = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if GLUE in path.parents:
            continue
        for line, name in sorted(module_level_imports(path)):
            for dist in map(distribution, distributions.get(name, [])):
                if dist in EXTRA_OF:
                    offending.append(
                        f"{path.relative_to(ROOT)}:{line}: imports {name}, which only the "
                        f"[{EXTRA_OF[dist]}] extra installs; import it in evoplan_gym/integrations/"
                        " (behind an error that names the extra) so a core install still works"
                    )
    assert offending == [], "\n".join(offending)


def test_glue_without_its_extra_says_which_extra_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "torch", None)  # `import torch` now fails as if absent
    monkeypatch.delitem(sys.modules, "evoplan_gym.integrations.sb3", raising=False)
    with pytest.raises(ModuleNotFoundError) as missing:
        importlib.import_module("evoplan_gym.integrations.sb3")
    assert missing.value.name == "torch"
    assert str(missing.value) == (
        "evoplan_gym.integrations.sb3 needs 'torch', which comes with the sb3 extra: "
        "python -m pip install 'evoplan-gym[sb3]'"
    )
