"""Every registered policy by name, and :func:`load_policy` for names and files.

============================  ===================================================================
name                          what
============================  ===================================================================
``crowdnav-ppo``              SB3 PPO with memory (a stack of the last frames), shipped weights
``crowdnav-bc``               the stateless behaviour-cloned MLP, shipped weights
``crowdnav-expert``           the privileged MPC expert (:class:`.CrowdNavExpert`)
``crowdnav-greedy``           the geodesic path, humans ignored (:class:`.ForwardGreedyPolicy`)
``driving-ppo``               SB3 PPO on Driving-v0, shipped weights
``driving-bc``                the behaviour-cloned MLP on Driving-v0, shipped weights
``driving-expert``            the law-abiding predictor-planning driver (:class:`.ExpertDriver`)
``driving-lapse``             the rule driver with lapses (:class:`.LapseDriver`), its keyword
                              probabilities as ``action_probabilities``
``random``                    uniformly random actions (seeded)
============================  ===================================================================

A path loads a user's SB3 zip (PPO, A2C, DQN, ...) or a BC file of ours. Checkpoints ship as
package data under ``evoplan_gym/policies/checkpoints/``.
"""

from __future__ import annotations

import ast
import hashlib
import inspect
import os
from collections.abc import Callable, Iterable
from importlib import resources
from pathlib import Path
from typing import Any

import gymnasium as gym

from evoplan_gym.policies.base import CallablePolicy, Policy, RandomPolicy

__all__ = ["CHECKPOINTS", "POLICY_NAMES", "checkpoint_path", "code_policy_sha256", "load_policy"]

#: The shipped checkpoint file of each learned policy (in ``policies/checkpoints/``).
CHECKPOINTS = {
    "crowdnav-ppo": "crowdnav_ppo.zip",
    "crowdnav-bc": "crowdnav_bc.pt",
    "driving-ppo": "driving_ppo.zip",
    "driving-bc": "driving_bc.pt",
}
POLICY_NAMES = (
    "crowdnav-ppo",
    "crowdnav-bc",
    "crowdnav-expert",
    "crowdnav-greedy",
    "driving-ppo",
    "driving-bc",
    "driving-expert",
    "driving-lapse",
    "random",
)


def checkpoint_path(name: str) -> Path:
    """Where the shipped checkpoint of a learned policy lies."""
    if name not in CHECKPOINTS:
        raise KeyError(f"{name!r} has no checkpoint; learned policies: {sorted(CHECKPOINTS)}")
    return Path(str(resources.files("evoplan_gym.policies") / "checkpoints" / CHECKPOINTS[name]))


def _needs(name: str, env: gym.Env[Any, Any] | None) -> gym.Env[Any, Any]:
    if env is None:
        raise ValueError(
            f"{name!r} reads the env it acts in: call load_policy({name!r}, env) with an env "
            "made by gym.make"
        )
    return env


def _crowdnav_privileged(name: str, env: gym.Env[Any, Any] | None, seed: int) -> Policy:
    env = _needs(name, env)
    from evoplan_gym.policies.crowdnav_experts import CrowdNavExpert, ForwardGreedyPolicy
    from evoplan_gym.policies.features import crowdnav_env

    base = crowdnav_env(env)
    act = CrowdNavExpert(env) if name == "crowdnav-expert" else ForwardGreedyPolicy(env)
    return CallablePolicy(4, lambda: act(None), moment=lambda: (base.space, base.steps))


def _driving_privileged(name: str, env: gym.Env[Any, Any] | None, seed: int) -> Policy:
    env = _needs(name, env)
    from evoplan_gym.policies.driving_drivers import ExpertDriver, LapseDriver
    from evoplan_gym.policies.driving_signals import DrivingSignals

    signals = DrivingSignals(env)
    base = signals.env
    moment = lambda: (base.ego, base.decisions)  # noqa: E731
    if name == "driving-expert":
        expert = ExpertDriver(env)
        return CallablePolicy(4, lambda: expert(None, {}), moment=moment)
    lapse = LapseDriver(seed=seed)

    def reset() -> None:
        # A new draw of lapses per episode, seeded by its route (reset runs after env.reset), so
        # an episode's lapses do not depend on which episodes ran before it in this process.
        lapse.reset(seed + base.route.route_id)

    def decide() -> int:
        return lapse(None, {"signals": signals.current()})

    return CallablePolicy(
        4, decide, probabilities=lambda: lapse.probabilities.copy(), reset=reset, moment=moment
    )


def _random(name: str, env: gym.Env[Any, Any] | None, seed: int) -> Policy:
    return RandomPolicy(int(getattr(env.action_space, "n", 4)) if env is not None else 4, seed)


#: The loader of each policy defined by code rather than a checkpoint.
_CODE_POLICIES: dict[str, Callable[[str, gym.Env[Any, Any] | None, int], Policy]] = {
    "crowdnav-expert": _crowdnav_privileged,
    "crowdnav-greedy": _crowdnav_privileged,
    "driving-expert": _driving_privileged,
    "driving-lapse": _driving_privileged,
    "random": _random,
}


def _policy_imports(nodes: Iterable[ast.AST]) -> set[str]:
    """The modules of this package imported among ``nodes`` (``from evoplan_gym.policies.X``)."""
    prefix = f"{__package__}."
    return {
        str(node.module).removeprefix(prefix)
        for node in nodes
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith(prefix)
    }


def _policy_sources(name: str) -> dict[str, str]:
    """The source of ``name``'s loader (key ``""``) and of each package module it rests on."""
    loader = inspect.getsource(_CODE_POLICIES[name])
    here = Path(__file__).parent
    registry = ast.parse(Path(__file__).read_text(encoding="utf-8")).body  # its top level
    pending = _policy_imports(ast.walk(ast.parse(loader))) | _policy_imports(registry)
    texts = {"": loader}
    while pending:
        module = pending.pop()
        if module not in texts:
            texts[module] = (here / f"{module}.py").read_text(encoding="utf-8")
            pending |= _policy_imports(ast.walk(ast.parse(texts[module])))
    return texts


def code_policy_sha256(name: str) -> str:
    """The hash of the sources that define the code policy ``name``, for the records.

    Its loader's source plus every module of this package the loader or this module imports,
    followed through their imports: editing the Driving drivers changes the Driving policies'
    hashes only, so other policies' run files still resume.

    :raises KeyError: ``name`` is not a code policy.
    """
    digest = hashlib.sha256()
    for module, text in sorted(_policy_sources(name).items()):
        digest.update(module.encode() + b"\0" + text.encode() + b"\0")
    return digest.hexdigest()


def load_policy(
    name_or_path: str | os.PathLike[str], env: gym.Env[Any, Any] | None = None, *, seed: int = 0
) -> Policy:
    """The policy registered as ``name_or_path`` (see the module), or the one in that file.

    :param env: the env it acts in; privileged policies and the CrowdNav learned ones (which see
        the route hint) read it, others ignore it. It need not be reset yet.
    :param seed: seeds ``random`` and the lapse driver.
    """
    name = os.fspath(name_or_path)
    if name in CHECKPOINTS:
        return _load_file(checkpoint_path(name), env)
    if name in _CODE_POLICIES:
        return _CODE_POLICIES[name](name, env, seed)
    if Path(name).suffix in (".zip", ".pt") or Path(name).exists():
        return _load_file(Path(name), env)
    import difflib

    close = difflib.get_close_matches(name, POLICY_NAMES, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise ValueError(
        f"unknown policy {name!r}{hint} Registered: {', '.join(POLICY_NAMES)}; "
        "or give a path to an SB3 .zip or a BC .pt file"
    )


def _load_file(path: Path, env: gym.Env[Any, Any] | None) -> Policy:
    if not path.exists():
        raise FileNotFoundError(f"no policy file at {path}")
    if path.suffix == ".pt":
        from evoplan_gym.policies.bc import BCPolicy

        return BCPolicy.load(path, env)
    from evoplan_gym.policies.sb3_policy import SB3Policy

    return SB3Policy.load(path, env)
