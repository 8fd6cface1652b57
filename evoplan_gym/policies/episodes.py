"""Which env and episodes the policies train and are evaluated on, spread over whole splits.

An evaluation or a demonstration set never takes the first N episodes (the first layouts): a
:class:`Start` list goes round the layouts (CrowdNav: one episode of each layout in turn; Driving:
both layouts' routes), so any prefix of it is spread over the split.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any, Literal

import gymnasium as gym

__all__ = ["FAST_DRIVING", "EnvKind", "Start", "make_env", "starts"]

EnvKind = Literal["crowdnav", "driving"]
#: Driving-v0's ``fast`` config (5 Hz, 5 ticks per decision, <= 15 vehicles): PPO trains on it.
FAST_DRIVING: dict[str, Any] = {"simulation_frequency": 5, "decision_period": 5, "max_vehicles": 15}
ENV_IDS = {
    "crowdnav": "evoplan_gym:evoplan/CrowdNav-v0",
    "driving": "evoplan_gym:evoplan/Driving-v0",
}


@dataclass(frozen=True)
class Start:
    """One episode: the env config it runs under and how to reset into it."""

    config: dict[str, Any] = field(default_factory=dict)
    options: dict[str, Any] = field(default_factory=dict)
    seed: int | None = None


def make_env(kind: EnvKind, config: dict[str, Any] | None = None) -> gym.Env[Any, Any]:
    """``gym.make`` of the env, with its route hint for CrowdNav (the learned policies' view)."""
    env = gym.make(ENV_IDS[kind], config=config or {})
    if kind == "crowdnav":
        from evoplan_gym.policies.features import RouteHint

        env = RouteHint(env)
    return env


def starts(
    kind: EnvKind, split: str, count: int | None = None, *, fast: bool = False
) -> list[Start]:
    """Up to ``count`` episodes of ``split`` spread over all its layouts (all when None).

    CrowdNav splits are ``train`` / ``val_unseen``; Driving's are ``train`` / ``eval``, whose
    routes of both layouts alternate (``fast``: under :data:`FAST_DRIVING`).
    """
    if kind == "crowdnav":
        from evoplan_gym.envs.crowdnav.episodes import load_split

        episodes = load_split(split)
        by_layout: dict[str, list[str]] = defaultdict(list)
        for episode_id in episodes.ids:
            by_layout[episodes[episode_id].layout_id].append(episode_id)
        order: list[str] = []
        rounds = max(len(ids) for ids in by_layout.values())
        for k in range(rounds):
            order += [ids[k] for ids in by_layout.values() if k < len(ids)]
        chosen = order if count is None else order[:count]
        return [Start({"split": split}, {"episode_id": e}) for e in chosen]
    from evoplan_gym.envs.driving.routes import NUM_ROUTES

    base = dict(FAST_DRIVING) if fast else {}
    out = [
        Start({**base, "split": split, "layout": layout}, {"route_id": r}, seed=r)
        for r in range(NUM_ROUTES)
        for layout in ("grid", "single")
    ]
    return out if count is None else out[:count]
