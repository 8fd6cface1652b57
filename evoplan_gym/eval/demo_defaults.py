"""``evoplan demo``'s defaults, apart from :mod:`~evoplan_gym.eval.demo` so that building the
``evoplan`` parser (``--help``) does not import the evaluation machinery."""

from __future__ import annotations

from typing import Any

__all__ = ["DEFAULTS"]

DEFAULTS: dict[str, Any] = {
    "policy": "crowdnav-ppo",
    # mined from the expert's demonstrations at delta 0.05 (crowdnav_mined, at 0.01, vetoes nothing)
    "formula": "crowdnav_mined_delta05",
    "episodes": 180,  # 3 per val_unseen layout
    "human_prediction": "constant_velocity",  # CrowdNav-v0's default, the paper's
}
