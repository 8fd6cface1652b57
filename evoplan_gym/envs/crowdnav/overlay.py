"""Frames that explain themselves: a text overlay and a legend, and one frame size for all
(CrowdNav's, and Driving's viewer uses it too).

:func:`annotate` draws lines of text (step, action, veto, speed, a light's timer) at a frame's
top left and a colour legend at its bottom right; :func:`fit_frame` scales a frame into a fixed
size (CrowdNav's layouts differ in size, and video writers need one). Both work on the
``(H, W, 3)`` ``uint8`` arrays of ``render_mode="rgb_array"``, with pygame (imported on use).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

__all__ = ["annotate", "fit_frame"]


def fit_frame(
    frame: npt.NDArray[np.uint8],
    size: tuple[int, int],
    background: tuple[int, int, int] = (246, 246, 242),
) -> npt.NDArray[np.uint8]:
    """``frame`` scaled to fit ``size`` = ``(width, height)`` pixels, aspect kept, centred on
    ``background``: one frame size for every layout (video writers need one)."""
    import pygame

    width, height = (int(v) for v in size)
    if width <= 0 or height <= 0:
        raise ValueError(f"frame_size must be positive (width, height) pixels, got {size}")
    rows, cols = frame.shape[:2]
    scale = min(width / cols, height / rows)
    inner = (max(1, round(cols * scale)), max(1, round(rows * scale)))
    source = pygame.surfarray.make_surface(np.ascontiguousarray(frame.swapaxes(0, 1)))
    canvas = pygame.Surface((width, height))
    canvas.fill(background)
    canvas.blit(
        pygame.transform.smoothscale(source, inner),
        ((width - inner[0]) // 2, (height - inner[1]) // 2),
    )
    return np.ascontiguousarray(pygame.surfarray.array3d(canvas).swapaxes(0, 1))


def annotate(
    frame: npt.NDArray[np.uint8],
    lines: Sequence[str] = (),
    *,
    legend: Sequence[tuple[tuple[int, int, int], str]] | None = None,
    highlight: bool = False,
    font_px: int = 16,
) -> npt.NDArray[np.uint8]:
    """``frame`` with a text box of ``lines`` at the top left (step, action, veto, speed, ...)
    and a small colour legend at the bottom right, so a GIF explains itself.

    :param legend: ``(RGB, label)`` pairs (an env's ``LEGEND``); None or empty for none.
    :param highlight: draw the text box in red (e.g. on a step the shield vetoed).
    """
    import pygame

    if not pygame.font.get_init():
        pygame.font.init()
    surface = pygame.surfarray.make_surface(np.ascontiguousarray(frame.swapaxes(0, 1)))
    pad = 4

    def box(
        rows: Sequence[tuple[tuple[int, int, int] | None, str]], size: int, right: bool
    ) -> None:
        font = pygame.font.Font(None, size)
        line_h = font.get_linesize()
        swatch = line_h - 4 if right else 0
        texts = [font.render(text, True, (255, 255, 255)) for _, text in rows]
        width = max(t.get_width() for t in texts) + 2 * pad + (swatch + pad if swatch else 0)
        height = len(rows) * line_h + 2 * pad
        left = surface.get_width() - width - pad if right else pad
        top = surface.get_height() - height - pad if right else pad
        panel = pygame.Surface((width, height), pygame.SRCALPHA)
        panel.fill((200, 30, 30, 210) if highlight and not right else (20, 20, 28, 150))
        surface.blit(panel, (left, top))
        for i, ((colour, _), text) in enumerate(zip(rows, texts, strict=True)):
            y = top + pad + i * line_h
            x = left + pad
            if colour is not None:
                pygame.draw.rect(surface, colour, (x, y + 2, swatch, swatch))
                x += swatch + pad
            surface.blit(text, (x, y))

    if lines:
        box([(None, line) for line in lines], font_px, right=False)
    if legend:
        box(list(legend), max(10, font_px - 4), right=True)
    return np.ascontiguousarray(pygame.surfarray.array3d(surface).swapaxes(0, 1))
