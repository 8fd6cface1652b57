"""Scripted CrowdNav-v0 scenarios shared by the env, policy and shield tests."""

from __future__ import annotations

import functools

import numpy as np

from evoplan_gym.envs.crowdnav.episodes import Episode, HumanScript, load_split, world


@functools.cache
def open_corridor() -> Episode:
    """A val_unseen episode whose goal lies 6-9 m away in a straight line through open floor
    (1.2 m free either side of the start-goal line)."""
    for episode in load_split("val_unseen"):
        start, goal = np.array(episode.start[:2]), np.array(episode.goal)
        length = float(np.hypot(*(goal - start)))
        if not 6.0 <= length <= 9.0 or episode.geodesic_distance > 1.03 * length:
            continue
        grid = world(episode.layout_id, episode.layout_seed)[1]
        line = start + np.linspace(0.0, 1.0, 60)[:, None] * (goal - start)
        if grid.clearance_at(line).min() >= 1.2:
            return episode
    raise AssertionError("no open straight episode in val_unseen")


def on_line(metres: float) -> tuple[float, float]:
    """The point `metres` from the start towards the goal."""
    episode = open_corridor()
    start, goal = np.array(episode.start[:2]), np.array(episode.goal)
    x, y = start + metres * (goal - start) / np.hypot(*(goal - start))
    return (round(float(x), 2), round(float(y), 2))


def person(start, waypoints=(), speed=0.0) -> HumanScript:  # type: ignore[no-untyped-def]
    """An inattentive human (ignores the robot): standing, or walking its waypoints."""
    return HumanScript(
        kind="walking" if waypoints else "standing",
        start=start,
        waypoints=tuple(waypoints),
        speed=speed,
        attentive=False,
        group=-1,
        radius=0.25,
    )
