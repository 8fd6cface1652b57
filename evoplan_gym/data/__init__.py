"""Files shipped inside the package, found by name: formulas (``.stl``) and shield configs.

A non-editable install has no ``configs/`` folder, so ``as_formula("paper_scand")`` and
``ShieldWrapper.from_config(env, "crowdnav")`` look here. In a checkout, ``configs/formulas`` and
``configs/shield`` are links to these folders: one copy of each file, two ways to reach it.
"""

from __future__ import annotations

import difflib
import re
from pathlib import Path
from typing import Literal

__all__ = ["DATA_DIR", "is_name", "shipped_names", "shipped_path"]

DATA_DIR = Path(__file__).parent
Kind = Literal["formulas", "shield"]
_SUFFIX: dict[Kind, str] = {"formulas": ".stl", "shield": ".yaml"}
_WHAT: dict[Kind, str] = {"formulas": "formula", "shield": "shield config"}


def is_name(spec: str) -> bool:
    """Whether ``spec`` reads as a shipped file's name (``paper_scand``), not a path or text."""
    return re.fullmatch(r"[A-Za-z_][\w-]*", spec) is not None


def shipped_names(kind: Kind) -> list[str]:
    """The names of the shipped files of ``kind``, sorted."""
    return sorted(path.stem for path in (DATA_DIR / kind).glob(f"*{_SUFFIX[kind]}"))


def shipped_path(kind: Kind, name: str) -> Path:
    """The shipped file called ``name``.

    :raises FileNotFoundError: no such file, naming the closest shipped name and all of them.
    """
    path = DATA_DIR / kind / f"{name}{_SUFFIX[kind]}"
    if path.is_file():
        return path
    names = shipped_names(kind)
    close = difflib.get_close_matches(name, names, n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    raise FileNotFoundError(
        f"no shipped {_WHAT[kind]} {name!r} (and no file of that name); {hint}"
        f"shipped: {', '.join(names)}; or pass a path to your own {_SUFFIX[kind]} file"
    )
