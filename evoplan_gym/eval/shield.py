"""The shield of an evaluation condition, read from a ``configs/shield/*.yaml`` file.

:func:`shield_spec` resolves a shield file, an imminence profile and the command-line overrides
(formula, alpha) into a :class:`ShieldSpec`: plain settings that travel to worker processes and
into every record. :func:`wrap_shield` builds the wrapper from it: :class:`ShieldWrapper` (MPC
substitution) or, for the ``stop`` baseline, :class:`StopOnVetoWrapper` with the same veto.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym

from evoplan_gym.config import ConfigError, load_config
from evoplan_gym.eval.records import file_sha256
from evoplan_gym.formula_file import as_formula, formula_hash
from evoplan_gym.wrappers import ShieldWrapper, StopOnVetoWrapper

__all__ = ["ShieldFile", "ShieldSpec", "shield_spec", "wrap_shield"]


@dataclass
class ShieldFile:
    """The keys of a shield file (``configs/shield/crowdnav.yaml``)."""

    formula: str | None = None  # an .stl path (relative to the working directory) or text
    horizon: int = 5
    window: int = 10
    alpha: float = 0.0
    beam_width: int | None = None
    imminence: dict[str, dict[str, float] | None] = field(default_factory=dict)


@dataclass(frozen=True)
class ShieldSpec:
    """A condition's shield, fully resolved.

    :param kind: ``"mpc"`` (ShieldWrapper) or ``"stop"`` (StopOnVetoWrapper).
    :param formula: the formula's canonical text; ``formula_source`` is where it came from.
    :param imminence: the gate of ``profile`` (``None``: veto every predicted violation).
    :param alpha: the policy-prior weight (``None`` for ``stop``, which has no prior).
    """

    kind: Literal["mpc", "stop"]
    config: str
    config_sha256: str
    profile: str
    formula_source: str
    formula: str
    formula_sha256: str
    horizon: int
    window: int
    alpha: float | None
    beam_width: int | None
    imminence: dict[str, float] | None


def shield_spec(
    config: str | os.PathLike[str],
    *,
    kind: Literal["mpc", "stop"] = "mpc",
    profile: str = "default",
    formula: str | None = None,
    alpha: float | None = None,
) -> ShieldSpec:
    """Resolve a shield file, a profile of its ``imminence`` and overrides into settings.

    :param formula: overrides the file's ``formula`` (an .stl path or formula text).
    :param alpha: overrides the file's ``alpha`` (MPC only).
    :raises ConfigError: a bad shield file, an unknown profile, no formula anywhere.
    """
    path = os.fspath(config)
    settings = load_config(path, ShieldFile)
    if settings.imminence and profile not in settings.imminence:
        raise ConfigError(
            f"unknown imminence profile {profile!r}",
            "imminence",
            f"pass --profile with one of {', '.join(settings.imminence)}",
            path,
        )
    source = formula if formula is not None else settings.formula
    if source is None:
        raise ConfigError(
            "no formula", "formula", "add 'formula: <file.stl>' or pass --formula F", path
        )
    parsed = as_formula(Path(source) if Path(source).is_file() else source)
    if kind == "stop" and alpha is not None:
        raise ValueError("--alpha weighs the MPC substitute; --shield-baseline stop has none")
    return ShieldSpec(
        kind=kind,
        config=path,
        config_sha256=file_sha256(path),
        profile=profile,
        formula_source=source,
        formula=str(parsed),
        formula_sha256=formula_hash(parsed),
        horizon=settings.horizon,
        window=settings.window,
        alpha=None if kind == "stop" else (settings.alpha if alpha is None else float(alpha)),
        beam_width=None if kind == "stop" else settings.beam_width,
        imminence=settings.imminence.get(profile) if settings.imminence else None,
    )


def wrap_shield(env: gym.Env[Any, Any], spec: ShieldSpec) -> ShieldWrapper[Any]:
    """``env`` under the shield ``spec`` describes."""
    # MERGE POINT: with ShieldWrapper.from_config, build from spec.config here instead.
    if spec.kind == "stop":
        return StopOnVetoWrapper(
            env, spec.formula, horizon=spec.horizon, window=spec.window, imminence=spec.imminence
        )
    assert spec.alpha is not None
    return ShieldWrapper(
        env,
        spec.formula,
        horizon=spec.horizon,
        window=spec.window,
        alpha=spec.alpha,
        imminence=spec.imminence,
        beam_width=spec.beam_width,
    )
