"""The top-down renderer: frame layout, determinism, and things drawn where they are."""

from __future__ import annotations

import numpy as np
import pytest

from evoplan_gym.envs.crowdnav.overlay import annotate, fit_frame
from evoplan_gym.envs.crowdnav.render import COLORS, LEGEND, close_window, render_topdown, show

PPM = 40.0  # pixels per metre


def scene(**overrides):
    """A 6 m x 4 m room: two humans (one inattentive), one robot facing +x, rays, a table."""
    kwargs = dict(
        width_m=6.0,
        height_m=4.0,
        segments=[[0, 0, 6, 0], [6, 0, 6, 4], [6, 4, 0, 4], [0, 4, 0, 0]],
        furniture=[[4.5, 3.0, 5.5, 3.6]],
        humans_pos=[[2.0, 3.0], [4.5, 1.0]],
        humans_vel=[[0.5, 0.0], [0.0, 0.0]],
        humans_radius=[0.25, 0.25],
        humans_attentive=[True, False],
        robots_pose=[[1.0, 1.0, 0.0]],
        robot_radius=0.25,
        goals=[[5.0, 2.0]],
        rays=np.array([[[3.0, 1.0], [1.0, 3.0]]]),
        pixels_per_m=PPM,
    )
    kwargs.update(overrides)
    return render_topdown(**kwargs)


def pixel(frame, x, y):
    """The colour at world point (x, y), y pointing up."""
    return tuple(int(c) for c in frame[round(frame.shape[0] - y * PPM), round(x * PPM)])


def test_frame_is_an_rgb_uint8_array_of_the_world_size():
    frame = scene()
    assert frame.shape == (160, 240, 3) and frame.dtype == np.uint8
    assert frame.flags.c_contiguous


def test_same_inputs_give_the_same_pixels():
    assert np.array_equal(scene(), scene())


def test_humans_are_drawn_at_their_position_in_their_attention_colour():
    frame = scene()
    without = scene(humans_pos=[[2.0, 0.5], [3.0, 0.5]])
    # Just below the centre: the velocity arrow (+x) starts at the centre itself.
    assert pixel(without, 2.0, 2.9) == COLORS["background"]
    assert pixel(frame, 2.0, 2.9) == COLORS["human"]
    assert pixel(frame, 4.5, 1.0) == COLORS["inattentive"]


def test_robot_is_drawn_at_its_pose_with_its_heading():
    frame = scene()
    assert pixel(frame, 1.0 - 0.15, 1.0) == COLORS["robot"]  # behind the centre
    assert pixel(frame, 1.0 + 0.15, 1.0) == COLORS["heading"]  # the nose points along +x
    turned = scene(robots_pose=[[1.0, 1.0, np.pi / 2]])
    assert pixel(turned, 1.0, 1.0 + 0.15) == COLORS["heading"]  # y up: yaw π/2 points up
    assert pixel(turned, 1.0 + 0.15, 1.0) == COLORS["robot"]


def test_walls_furniture_goal_and_several_robots():
    frame = scene(
        robots_pose=[[1.0, 1.0, 0.0], [3.0, 2.0, np.pi]],
        robot_radius=[0.25, 0.3],
        goals=[[5.0, 2.0], [0.5, 3.5]],
        rays=None,
    )
    assert pixel(frame, 3.0, 0.02) == COLORS["wall"]
    assert pixel(frame, 5.0, 3.3) == COLORS["furniture"]
    assert pixel(frame, 5.0, 2.0) == COLORS["goal"]
    assert pixel(frame, 3.2, 2.0) == COLORS["robot"]


def test_reuses_a_given_surface_and_rejects_bad_input():
    import pygame

    surface = pygame.Surface((240, 160))
    assert np.array_equal(scene(surface=surface), scene())
    with pytest.raises(ValueError, match="surface is"):
        scene(surface=pygame.Surface((10, 10)))
    with pytest.raises(ValueError, match=r"humans_vel must have shape \(2, 2\)"):
        scene(humans_vel=[[0.0, 0.0]])
    with pytest.raises(ValueError, match=r"goals must have shape \(1, 2\)"):
        scene(goals=[[1.0, 1.0], [2.0, 2.0]])
    with pytest.raises(ValueError, match="hall_radii"):
        scene(hall_radii=(0.45, 1.2))


def test_window_shows_frames_on_a_dummy_display(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    window = show(scene())
    assert show(scene(), window) is window
    close_window(window)


def test_fit_frame_keeps_the_aspect_and_centres_on_the_background():
    frame = scene()  # 240 x 160 px
    fitted = fit_frame(frame, (480, 480))
    assert fitted.shape == (480, 480, 3) and fitted.dtype == np.uint8
    # scaled x2 to 480 x 320, centred: 80 rows of background above and below
    background = np.array(COLORS["background"], dtype=np.uint8)
    assert (fitted[:78] == background).all()
    assert (fitted[-78:] == background).all()
    assert not (fitted[80:400] == background).all()
    # the robot's body (behind its centre, world (0.85, 1)) lands at twice its pixel position,
    # shifted down 80 rows
    y, x = round(2 * (160 - 1 * PPM)) + 80, round(2 * 0.85 * PPM)
    assert tuple(int(c) for c in fitted[y, x]) == COLORS["robot"]
    assert np.array_equal(scene(frame_size=(480, 480)), fitted)
    with pytest.raises(ValueError, match="frame_size must be positive"):
        fit_frame(frame, (0, 10))


def test_annotate_draws_the_text_box_and_legend_in_the_corners_only():
    frame = scene(frame_size=(400, 300))
    plain = annotate(frame, (), legend=None)
    assert np.array_equal(plain, frame)
    marked = annotate(frame, ["step 3", "VETO FORWARD -> STOP"], legend=LEGEND, highlight=True)
    assert marked.shape == frame.shape
    changed = np.argwhere((marked != frame).any(axis=2))
    top_left = (changed[:, 0] < 60) & (changed[:, 1] < 200)
    bottom_right = (changed[:, 0] > 300 - 100) & (changed[:, 1] > 400 - 160)
    assert top_left.any() and bottom_right.any()
    assert (top_left | bottom_right).all()  # the middle of the map stays visible
    # the highlighted box is red-tinted where the plain one is dark
    calm = annotate(frame, ["step 3", "VETO FORWARD -> STOP"], legend=None)
    assert marked[6, 6, 0] > calm[6, 6, 0]
    assert {colour for colour, _ in LEGEND} <= set(COLORS.values())
