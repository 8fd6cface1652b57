"""Rendering of Driving-v0: highway-env's ``EnvViewer`` centred on the ego, plus lights and
walkers drawn on its world surface."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import pygame
from highway_env.envs.common.graphics import EnvViewer
from highway_env.vehicle.graphics import VehicleGraphics

from evoplan_gym.envs.driving.lights import _COLOURS, GREEN, RED, YELLOW

if TYPE_CHECKING:
    from evoplan_gym.envs.driving.env import DrivingEnv

__all__ = ["LEGEND", "DrivingViewer"]


LEGEND: tuple[tuple[tuple[int, int, int], str], ...] = (
    (VehicleGraphics.EGO_COLOR, "ego"),
    (VehicleGraphics.BLUE, "traffic"),
    (_COLOURS[GREEN], "stop line, green"),
    (_COLOURS[YELLOW], "stop line, yellow"),
    (_COLOURS[RED], "stop line, red"),
)
"""The legend of an annotated frame (:func:`evoplan_gym.envs.crowdnav.overlay.annotate`)."""


class DrivingViewer:
    """The viewer of one env: a top-down frame (``rgb_array``) or a pygame window (``human``)."""

    def __init__(self, env: DrivingEnv) -> None:
        self._viewer = EnvViewer(_ViewerScene(env), config=_viewer_config(env))

    def render(self, env: DrivingEnv) -> npt.NDArray[np.uint8] | None:
        """Draw ``env`` now: the frame in ``rgb_array`` mode, else to the window (``None``)."""
        viewer = self._viewer
        viewer.env = _ViewerScene(env)
        viewer.display()
        if env.lights is not None:
            env.lights.draw(viewer.sim_surface, env.time)
        if env.crosswalk is not None:
            env.crosswalk.draw(viewer.sim_surface, env.time)
        if env.render_mode == "rgb_array":
            frame: npt.NDArray[np.uint8] = viewer.get_image()
            if env.overlay:
                from evoplan_gym.envs.crowdnav.overlay import annotate

                frame = annotate(frame, env.overlay_lines(), legend=LEGEND)
            return frame
        viewer.screen.blit(viewer.sim_surface, (0, 0))
        pygame.display.flip()
        return None

    def close(self) -> None:
        """Close highway-env's viewer (and its window)."""
        self._viewer.close()


def _viewer_config(env: DrivingEnv) -> dict[str, Any]:
    size = env.config.screen_size
    return {
        "offscreen_rendering": env.render_mode != "human",
        "screen_width": size,
        "screen_height": size,
        "scaling": env.config.render_scaling,
        "centering_position": [0.5, 0.5],
        "render_agent": True,
        "simulation_frequency": env.config.simulation_frequency,
        "real_time_rendering": False,
    }


class _ViewerScene:
    """What highway-env's ``EnvViewer`` reads from an env: road, ego, config and no overlays."""

    observation_type = None
    action_type = None

    def __init__(self, env: DrivingEnv):
        self.road = env.road
        self.vehicle = env.ego
        self.config = _viewer_config(env)
