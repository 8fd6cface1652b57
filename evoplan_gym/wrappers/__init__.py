"""Gymnasium wrappers: the STL safety shield and the STL monitor.

- :class:`ShieldWrapper`: veto actions whose predicted rollout violates a formula; substitute by
  MPC (optionally a beam search) with a policy prior ``alpha``.
- :class:`StopOnVetoWrapper`: the STOP-on-veto baseline (same veto, substitutes ``safe_action``).
- :class:`STLMonitor`: record signals, robustness and the binding clause (``info["stl"]``).

SB3 glue (the prior from the main process, which action enters the buffer) lives in
:mod:`evoplan_gym.integrations.sb3`, imported on its own so this package stays light.
"""

from evoplan_gym._lazy import lazy_exports

__all__ = [
    "PriorFn",
    "STLMonitor",
    "ShieldConfig",
    "ShieldDecision",
    "ShieldFault",
    "ShieldWrapper",
    "StopOnVetoWrapper",
    "prior_bonus",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        name: f"{__name__}.monitor" if name == "STLMonitor" else f"{__name__}.shield"
        for name in __all__
    },
)
