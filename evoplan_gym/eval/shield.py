"""The shield of an evaluation condition, read from a ``configs/shield/*.yaml`` file.

:func:`shield_spec` resolves a shield file (a :class:`~evoplan_gym.wrappers.ShieldConfig`), a gate
profile and the command-line overrides (formula, alpha) into a :class:`ShieldSpec`: plain
settings that travel to worker processes and into every record. :func:`wrap_shield` builds the
wrapper from it through ``from_config``: :class:`ShieldWrapper` (MPC substitution) or, for the
``stop`` baseline, :class:`StopOnVetoWrapper` with the same veto.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym

from evoplan_gym.config import ConfigError, load_config
from evoplan_gym.data import DATA_DIR
from evoplan_gym.eval.records import file_sha256
from evoplan_gym.formula_file import formula_hash
from evoplan_gym.wrappers import ShieldConfig, ShieldWrapper, StopOnVetoWrapper
from evoplan_gym.wrappers.shield import (
    formula_and_scales,
    resolve_config_path,
    shield_config_path,
)

__all__ = ["ShieldSpec", "shield_spec", "wrap_shield"]


@dataclass(frozen=True)
class ShieldSpec:
    """A condition's shield, fully resolved.

    :param kind: ``"mpc"`` (ShieldWrapper) or ``"stop"`` (StopOnVetoWrapper).
    :param config: the shield file, or a shipped config's name (also when it was reached
        through a path into the package's data), so records do not depend on where the package
        is installed and a run resumes from any checkout.
    :param formula: the formula's canonical text; ``formula_source`` is where it came from, a
        shipped formula by name (``formula_override`` is set when ``--formula`` replaced the
        file's).
    :param imminence: the gate of ``profile`` (``None``: veto every predicted violation).
    :param alpha: the policy-prior weight (``None`` for ``stop``, which has no prior).
    :param formula_scales: the ``# scales:`` header of a ``--formula`` file, which the shield
        applies (the shield file's ``scales`` win per signal); ``None`` when the shield file's
        own formula is used (its file's header applies, as it always did) and left out of the
        records then. Runs made before a ``--formula`` file's header was read lack it, so they
        do not resume into a scaled run.
    """

    kind: Literal["mpc", "stop"]
    config: str
    config_sha256: str
    profile: str
    formula_source: str
    formula_override: bool
    formula: str
    formula_sha256: str
    horizon: int
    decision: str
    alpha: float | None
    beam_width: int | None
    imminence: dict[str, float] | None
    formula_scales: dict[str, float] | None = None


def shield_spec(
    config: str | os.PathLike[str],
    *,
    kind: Literal["mpc", "stop"] = "mpc",
    profile: str = "default",
    formula: str | None = None,
    alpha: float | None = None,
) -> ShieldSpec:
    """Resolve a shield file (or a shipped one's name), one of its gate ``profiles`` and
    overrides into settings.

    :param formula: overrides the file's ``formula`` (an .stl path or formula text, relative to
        the working directory).
    :param alpha: overrides the file's ``alpha`` (MPC only).
    :raises ConfigError: a bad shield file or an unknown profile.
    """
    path = os.fspath(shield_config_path(config))  # a shipped name resolved to its file
    settings = load_config(path, ShieldConfig)
    try:
        gate = settings.gate(profile)
    except KeyError as exc:
        raise ConfigError(
            str(exc.args[0]), "profiles", "pass --profile with one of them", path
        ) from None
    source = formula if formula is not None else resolve_config_path(path, settings.formula)
    parsed, header = formula_and_scales(source)  # a path, a shipped name or formula text
    if kind == "stop" and alpha is not None:
        raise ValueError("--alpha weighs the MPC substitute; --shield-baseline stop has none")
    return ShieldSpec(
        kind=kind,
        config=_shipped_name(path, "shield", ".yaml"),
        config_sha256=file_sha256(path),
        profile=profile,
        formula_source=_shipped_name(source, "formulas", ".stl"),
        formula_override=formula is not None,
        formula=str(parsed),
        formula_sha256=formula_hash(parsed),
        horizon=settings.horizon,
        decision=settings.decision,
        alpha=None if kind == "stop" else (settings.alpha if alpha is None else float(alpha)),
        beam_width=None if kind == "stop" else settings.beam_width,
        imminence=gate,
        formula_scales={k: float(v) for k, v in header.items()} if formula is not None else None,
    )


def _shipped_name(source: str, kind: str, suffix: str) -> str:
    """``source``'s shipped name if it is a file of the package's ``kind`` data, else itself."""
    try:
        path = Path(source).resolve()
    except (OSError, ValueError):
        return source
    if path.suffix == suffix and path.parent == (DATA_DIR / kind).resolve() and path.is_file():
        return path.stem
    return source


def wrap_shield(env: gym.Env[Any, Any], spec: ShieldSpec) -> ShieldWrapper[Any]:
    """``env`` under the shield ``spec`` describes (the config file plus its overrides)."""
    overrides: dict[str, Any] = {}
    if spec.formula_override:
        own = load_config(shield_config_path(spec.config), ShieldConfig).scales
        overrides = {"formula": spec.formula, "scales": {**(spec.formula_scales or {}), **own}}
    if spec.kind == "stop":
        return StopOnVetoWrapper.from_config(env, spec.config, profile=spec.profile, **overrides)
    return ShieldWrapper.from_config(
        env, spec.config, profile=spec.profile, alpha=spec.alpha, **overrides
    )
