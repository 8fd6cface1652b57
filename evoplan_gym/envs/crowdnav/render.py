"""Top-down frames of a crowd-navigation world, for ``render_mode="rgb_array"`` and ``"human"``.

:func:`render_topdown` draws walls, furniture, humans (with velocity arrows; inattentive ones in
their own colour), N robots with their heading, goals, range rays and Hall's proxemic zones into
an ``(H, W, 3)`` ``uint8`` array, with the world's y axis pointing up. It draws on an off-screen
pygame surface, so it needs no display and gives the same pixels for the same inputs;
:class:`RenderWindow` (or :func:`show` and :func:`close_window`, for an env that keeps
the window in an attribute) shows frames in a window for ``render_mode="human"``. pygame (pygame-ce,
installed with highway-env) is imported on first use only.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from evoplan_gym.envs.crowdnav.crowd import _array
from evoplan_gym.envs.crowdnav.overlay import fit_frame

if TYPE_CHECKING:
    import pygame

__all__ = ["COLORS", "LEGEND", "RenderWindow", "close_window", "render_topdown", "show"]

COLORS: dict[str, tuple[int, int, int]] = {
    "background": (246, 246, 242),
    "wall": (40, 40, 48),
    "furniture": (176, 150, 120),
    "human": (52, 101, 204),
    "inattentive": (232, 118, 30),
    "outline": (20, 20, 28),
    "velocity": (20, 20, 28),
    "robot": (120, 40, 150),
    "heading": (255, 255, 255),
    "goal": (30, 160, 70),
    "ray": (150, 200, 235),
    "intimate": (220, 50, 50),
    "personal": (230, 150, 40),
    "social": (200, 190, 90),
}
"""RGB colour of each kind of thing drawn; Hall zones are named intimate, personal, social."""

LEGEND: tuple[tuple[tuple[int, int, int], str], ...] = tuple(
    (COLORS[key], label)
    for key, label in (
        ("robot", "robot"),
        ("human", "human"),
        ("inattentive", "inattentive human"),
        ("goal", "goal"),
        ("personal", "personal zone (1.2 m)"),
        ("furniture", "furniture"),
    )
)
"""The legend of an annotated frame (:func:`evoplan_gym.envs.crowdnav.overlay.annotate`)."""

_ZONES = ("intimate", "personal", "social")
_WALL_THICKNESS = 0.1  # m, drawn line width
_ARROW_TIME = 1.0  # s; a velocity arrow is where the human will be in this time
_GOAL_SIZE = 0.25  # m, half-width of the goal cross


def render_topdown(
    *,
    width_m: float,
    height_m: float,
    segments: npt.ArrayLike,
    furniture: npt.ArrayLike,
    humans_pos: npt.ArrayLike,
    humans_vel: npt.ArrayLike,
    humans_radius: npt.ArrayLike,
    humans_attentive: npt.ArrayLike,
    robots_pose: npt.ArrayLike,
    robot_radius: float | npt.ArrayLike,
    goals: npt.ArrayLike,
    rays: npt.ArrayLike | None = None,
    hall_radii: Sequence[float] = (0.45, 1.2, 3.6),
    pixels_per_m: float = 40.0,
    surface: pygame.Surface | None = None,
    frame_size: tuple[int, int] | None = None,
) -> npt.NDArray[np.uint8]:
    """Draw the world seen from above as an ``(H_px, W_px, 3)`` ``uint8`` RGB array.

    :param width_m: world width (m); the frame is ``round(width_m · pixels_per_m)`` pixels wide.
    :param height_m: world height (m).
    :param segments: ``(S, 4)`` wall segments ``[x1, y1, x2, y2]`` (m).
    :param furniture: ``(F, 4)`` boxes ``[xmin, ymin, xmax, ymax]`` (m), drawn filled.
    :param humans_pos: ``(H, 2)`` positions (m).
    :param humans_vel: ``(H, 2)`` velocities (m/s), drawn as arrows 1 s long.
    :param humans_radius: ``(H,)`` radii (m).
    :param humans_attentive: ``(H,)`` whether each human avoids robots (the inattentive ones get
        ``COLORS["inattentive"]``).
    :param robots_pose: ``(R, 3)`` poses ``[x, y, yaw]`` (m, rad).
    :param robot_radius: one radius (m) or ``(R,)``.
    :param goals: ``(R, 2)`` each robot's goal (m).
    :param rays: ``(R, n, 2)`` end points of each robot's range rays (m), or None.
    :param hall_radii: Hall's intimate, personal and social clearances (m); each is drawn as a
        thin circle at that clearance from the robot's body, i.e. radius + robot radius.
    :param pixels_per_m: scale.
    :param surface: a pygame surface of the frame's size to draw on (reused across frames to save
        an allocation), or None for a new one.
    :param frame_size: ``(width, height)`` pixels of the returned frame, whatever the layout's
        size (:func:`fit_frame`): video writers need every frame the same size. None: the
        world's size at ``pixels_per_m``.
    """
    import pygame

    size = (round(width_m * pixels_per_m), round(height_m * pixels_per_m))
    if size[0] <= 0 or size[1] <= 0:
        raise ValueError(
            f"the frame would be {size[0]} x {size[1]} pixels; check width_m, height_m"
        )
    segments_ = _array("segments", segments, (-1, 4))
    furniture_ = _array("furniture", furniture, (-1, 4))
    pos = _array("humans_pos", humans_pos, (-1, 2))
    count = len(pos)
    vel = _array("humans_vel", humans_vel, (count, 2))
    radius = _array("humans_radius", humans_radius, (count,))
    attentive = np.asarray(humans_attentive, dtype=bool)
    if attentive.shape != (count,):
        raise ValueError(f"humans_attentive must have shape ({count},), got {attentive.shape}")
    poses = _array("robots_pose", robots_pose, (-1, 3))
    n_robots = len(poses)
    robot_r = _array("robot_radius", np.atleast_1d(robot_radius), (-1,))
    if len(robot_r) not in (1, n_robots):
        raise ValueError(f"robot_radius must be one radius or ({n_robots},), got {len(robot_r)}")
    robot_r = np.broadcast_to(robot_r, (n_robots,))
    goals_ = _array("goals", goals, (n_robots, 2))
    rays_ = None if rays is None else _array("rays", rays, (n_robots, -1, 2))
    if len(hall_radii) != len(_ZONES):
        raise ValueError(f"hall_radii must hold {len(_ZONES)} clearances, got {len(hall_radii)}")
    if surface is None:
        surface = pygame.Surface(size)
    elif surface.get_size() != size:
        raise ValueError(f"surface is {surface.get_size()} pixels, the frame is {size}")

    def px(point: npt.ArrayLike) -> tuple[int, int]:
        """World metres to pixel coordinates (y up)."""
        x, y = np.asarray(point, dtype=np.float64)
        return round(x * pixels_per_m), round(size[1] - y * pixels_per_m)

    def length(metres: float) -> int:
        return max(1, round(metres * pixels_per_m))

    surface.fill(COLORS["background"])
    for (x, y, _), r in zip(poses, robot_r, strict=True):
        for zone, clearance in zip(_ZONES, hall_radii, strict=True):
            pygame.draw.circle(surface, COLORS[zone], px((x, y)), length(clearance + r), width=1)
    if rays_ is not None:
        for pose, ends in zip(poses, rays_, strict=True):
            for end in ends:
                pygame.draw.line(surface, COLORS["ray"], px(pose[:2]), px(end), width=1)
    for xmin, ymin, xmax, ymax in furniture_:
        left, top = px((xmin, ymax))
        right, bottom = px((xmax, ymin))
        pygame.draw.rect(surface, COLORS["furniture"], (left, top, right - left, bottom - top))
    for x1, y1, x2, y2 in segments_:
        pygame.draw.line(
            surface, COLORS["wall"], px((x1, y1)), px((x2, y2)), length(_WALL_THICKNESS)
        )
    for gx, gy in goals_:
        for dx, dy in ((1.0, 1.0), (1.0, -1.0)):
            start = px((gx - dx * _GOAL_SIZE, gy - dy * _GOAL_SIZE))
            end = px((gx + dx * _GOAL_SIZE, gy + dy * _GOAL_SIZE))
            pygame.draw.line(surface, COLORS["goal"], start, end, width=3)
    for p, v, r, sees in zip(pos, vel, radius, attentive, strict=True):
        pygame.draw.circle(surface, COLORS["human" if sees else "inattentive"], px(p), length(r))
        pygame.draw.circle(surface, COLORS["outline"], px(p), length(r), width=1)
        _arrow(surface, px(p), px(p + _ARROW_TIME * v))
    for (x, y, yaw), r in zip(poses, robot_r, strict=True):
        pygame.draw.circle(surface, COLORS["robot"], px((x, y)), length(r))
        nose = (x + r * np.cos(yaw), y + r * np.sin(yaw))
        pygame.draw.line(surface, COLORS["heading"], px((x, y)), px(nose), width=3)
    frame = np.ascontiguousarray(pygame.surfarray.array3d(surface).swapaxes(0, 1))
    return frame if frame_size is None else fit_frame(frame, frame_size, COLORS["background"])


def _arrow(surface: pygame.Surface, start: tuple[int, int], end: tuple[int, int]) -> None:
    """A line with a small head, skipped for a standing human."""
    import pygame

    direction = np.subtract(end, start, dtype=np.float64)
    norm = float(np.hypot(*direction))
    if norm < 2.0:
        return
    pygame.draw.line(surface, COLORS["velocity"], start, end, width=2)
    back = direction / norm * min(6.0, norm / 2)
    side = np.array([-back[1], back[0]]) * 0.6
    head = [end, tuple(np.round(end - back + side)), tuple(np.round(end - back - side))]
    pygame.draw.polygon(surface, COLORS["velocity"], head)


class RenderWindow:
    """A window showing frames, for ``render_mode="human"``; opened on the first :meth:`show`."""

    def __init__(self, title: str = "evoplan-gym") -> None:
        self.title = title
        self._screen: Any = None

    def show(self, frame: npt.NDArray[np.uint8]) -> None:
        """Display an ``(H, W, 3)`` frame and keep the window responsive."""
        import pygame

        height, width = frame.shape[:2]
        if self._screen is None or self._screen.get_size() != (width, height):
            pygame.display.init()
            pygame.display.set_caption(self.title)
            self._screen = pygame.display.set_mode((width, height))
        pygame.surfarray.blit_array(self._screen, frame.swapaxes(0, 1))
        pygame.event.pump()
        pygame.display.flip()

    def close(self) -> None:
        """Close the window (a later :meth:`show` opens a new one)."""
        if self._screen is not None:
            import pygame

            pygame.display.quit()
            self._screen = None


def show(frame: npt.NDArray[np.uint8], window: RenderWindow | None = None) -> RenderWindow:
    """Show ``frame`` in ``window``, opening one if None; returns the window to pass next time."""
    window = window if window is not None else RenderWindow()
    window.show(frame)
    return window


def close_window(window: RenderWindow) -> None:
    """Close a window that :func:`show` returned."""
    window.close()
