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

import os
from importlib import resources
from pathlib import Path
from typing import Any

import gymnasium as gym

from evoplan_gym.policies.base import CallablePolicy, Policy, RandomPolicy

__all__ = ["CHECKPOINTS", "POLICY_NAMES", "checkpoint_path", "load_policy"]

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


def _crowdnav_privileged(name: str, env: gym.Env[Any, Any]) -> Policy:
    from evoplan_gym.policies.crowdnav_experts import CrowdNavExpert, ForwardGreedyPolicy
    from evoplan_gym.policies.features import crowdnav_env

    base = crowdnav_env(env)
    act = CrowdNavExpert(env) if name == "crowdnav-expert" else ForwardGreedyPolicy(env)
    return CallablePolicy(4, lambda: act(None), moment=lambda: (base.space, base.steps))


def _driving_privileged(name: str, env: gym.Env[Any, Any], seed: int) -> Policy:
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
    if name in ("crowdnav-expert", "crowdnav-greedy"):
        return _crowdnav_privileged(name, _needs(name, env))
    if name in ("driving-expert", "driving-lapse"):
        return _driving_privileged(name, _needs(name, env), seed)
    if name == "random":
        n = int(getattr(env.action_space, "n", 4)) if env is not None else 4
        return RandomPolicy(n, seed)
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
