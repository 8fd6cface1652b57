"""What an optional extra installs is imported here, with an error that names the extra.

``pip install evoplan-gym`` leaves out torch and Stable-Baselines3 (``[sb3]``), PettingZoo
(``[multiagent]``) and Ray (``[ray]``). Modules that need them call :func:`require` inside
the functions that use them (or at the top of glue that is useless without them), so every
module still imports on a core install and a user who reaches for a learned policy is told
what to install.
"""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["require"]


def require(module: str, extra: str, needed_by: str) -> ModuleType:
    """Import ``module`` (``"torch"``, ``"stable_baselines3.common"``), or say how to get it.

    :raises ModuleNotFoundError: ``"<needed_by> needs 'torch', which comes with the sb3 extra:
        python -m pip install 'evoplan-gym[sb3]'"``, with ``name`` set to the missing module.
    """
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as missing:
        raise ModuleNotFoundError(
            f"{needed_by} needs {missing.name!r}, which comes with the {extra} extra: "
            f"python -m pip install 'evoplan-gym[{extra}]'",
            name=missing.name,
        ) from missing
