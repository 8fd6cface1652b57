"""Scripted two-robot scenarios on CrowdNav's open straight corridor (no humans)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from evoplan_gym.envs.multi_crowdnav.episodes import MultiEpisode
from tests.helpers.crowdnav_scenarios import open_corridor


def _frame() -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The corridor's start, unit direction, left normal and heading."""
    episode = open_corridor()
    start, goal = np.array(episode.start[:2]), np.array(episode.goal)
    u = (goal - start) / np.hypot(*(goal - start))
    return start, u, np.array([-u[1], u[0]]), math.atan2(u[1], u[0])


def _pose(point: np.ndarray, yaw: float) -> tuple[float, float, float]:
    return (float(point[0]), float(point[1]), float(yaw))


def _xy(point: np.ndarray) -> tuple[float, float]:
    return (float(point[0]), float(point[1]))


def head_on(gap: float = 4.0) -> MultiEpisode:
    """Two robots facing each other ``gap`` m apart on the corridor line, goals swapped."""
    start, u, _, yaw = _frame()
    a, b = start, start + gap * u
    episode = dataclasses.replace(open_corridor(), humans=())
    return MultiEpisode(episode, (_pose(a, yaw), _pose(b, yaw + math.pi)), (_xy(b), _xy(a)))


def crossing() -> MultiEpisode:
    """Robot 0 on the line heading along it; robot 1 1.0 m to its right and 0.9 m ahead,
    heading across the line: each is clear of the other standing still, not of robot 0
    moving on."""
    start, u, n, yaw = _frame()
    b = start + 0.9 * u - 1.0 * n
    episode = dataclasses.replace(open_corridor(), humans=())
    return MultiEpisode(
        episode,
        (_pose(start, yaw), _pose(b, yaw + math.pi / 2)),
        (_xy(start + 5.0 * u), _xy(b + 2.0 * n)),
    )


def convoy() -> MultiEpisode:
    """Robot 1 follows robot 0 along the line; robot 0's goal is 1 m ahead of it, on robot 1's
    way to its own goal 5 m on."""
    start, u, _, yaw = _frame()
    a, b = start + 1.5 * u, start
    episode = dataclasses.replace(open_corridor(), humans=())
    return MultiEpisode(
        episode, (_pose(a, yaw), _pose(b, yaw)), (_xy(a + 1.0 * u), _xy(b + 5.0 * u))
    )
