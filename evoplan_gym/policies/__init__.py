"""Policies to shield and compare: privileged experts, baselines, learned policies.

``load_policy(name_or_path, env=None)`` gives any of them behind one interface (SB3's
``predict``, ``action_probabilities``, ``reset``): see :mod:`evoplan_gym.policies.registry` for
the registered names and :mod:`evoplan_gym.policies.base` for the interface. torch and SB3 load
only when a learned policy does.
"""

from evoplan_gym._lazy import lazy_exports

__all__ = ["POLICY_NAMES", "Policy", "load_policy"]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "POLICY_NAMES": "evoplan_gym.policies.registry",
        "Policy": "evoplan_gym.policies.base",
        "load_policy": "evoplan_gym.policies.registry",
    },
)
