"""torch and Stable-Baselines3 are an extra: import them here, with a clear error without them."""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["require"]

_INSTALL = 'pip install "evoplan-gym[sb3]"'


def require(module: str) -> ModuleType:
    """Import ``module`` (``"torch"``, ``"stable_baselines3"``), or say how to install it."""
    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise ImportError(
            f"the learned policies need {module.split('.')[0]}, which is not installed: {_INSTALL}"
        ) from error
