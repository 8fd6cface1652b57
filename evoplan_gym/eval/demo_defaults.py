"""``evoplan demo``'s defaults, apart from :mod:`~evoplan_gym.eval.demo` so that building the
``evoplan`` parser (``--help``) does not import the evaluation machinery."""

from __future__ import annotations

from typing import Any

__all__ = ["DEFAULTS"]

DEFAULTS: dict[str, Any] = {
    "policy": "crowdnav-ppo",
    # the hand-written pedestrian rules: the mined crowdnav_mined vetoes nothing yet
    "formula": "crowdnav_pedestrian",
    "episodes": 180,  # 3 per val_unseen layout
}
