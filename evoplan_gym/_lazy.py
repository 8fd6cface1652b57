"""Lazy re-exports for package ``__init__`` modules (PEP 562).

A package that re-exports names from heavy submodules would load them all on the first import of
any of its parts; ``evoplan --help`` would then pay for the planner, gymnasium and openai. With
:func:`lazy_exports` a name's module is imported on first attribute access only.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, exports: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """Return ``(__getattr__, __dir__)`` for ``package`` exporting ``{name: submodule}``.

    ``submodule`` is absolute (``"evoplan_gym.planner.cascade"``). A resolved name is cached in
    the package's namespace, so later lookups cost nothing.
    """

    def __getattr__(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        setattr(importlib.import_module(package), name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(exports) | set(vars(importlib.import_module(package))))

    return __getattr__, __dir__
