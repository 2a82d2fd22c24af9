"""Tests of earthworm_gym/envs/rendering.py (the pygame top-down view)."""

from __future__ import annotations

import os

import numpy as np
import pytest

pytest.importorskip("pygame")

from earthworm_gym.envs import rendering  # noqa: E402  (after the skip without pygame)

R = 0.055
L_MIN = 0.070
L_MAX = 0.100
N_SEG = 5
W, H = 320, 240


def straight_robot(segment_lengths, head=(0.0, 0.0)):
    """Straight robot heading +x: plate 1 at ``head``, each next plate ``l_j`` behind.

    Returns (plate_xy (N, 2), plate_heading (N,), lengths (n, 2)).
    """
    ell = np.asarray(segment_lengths, dtype=float)
    x = head[0] - np.concatenate([[0.0], np.cumsum(ell)])
    xy = np.stack([x, np.full_like(x, head[1])], axis=1)
    return xy, np.zeros(len(x)), np.stack([ell, ell], axis=1)


def make_renderer(**kwargs):
    options = dict(width=W, height=H)
    options.update(kwargs)
    return rendering.RobotRenderer(R, L_MIN, L_MAX, "rgb_array", **options)


@pytest.fixture
def renderer(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    r = make_renderer()
    yield r
    r.close()


def pixel(frame, renderer, world_xy):
    col, row = np.round(renderer.world_to_screen(world_xy)).astype(int)
    return tuple(int(v) for v in frame[row, col])


def count_colour(frame, colour):
    return int(np.all(frame == np.array(colour, dtype=np.uint8), axis=-1).sum())


def test_frame_shape_and_dtype(renderer):
    frame = renderer.draw(*straight_robot([L_MAX] * N_SEG), trail=None, goal=None)
    assert frame.shape == (H, W, 3)
    assert frame.dtype == np.uint8
    # A copy, not a view of the pygame surface: clearing it leaves the next frame intact.
    frame[...] = 0
    again = renderer.draw(*straight_robot([L_MAX] * N_SEG), trail=None, goal=None)
    assert count_colour(again, rendering.BACKGROUND_COLOUR) > 0
    frame = again
    # Not a blank canvas: the robot is in it.
    assert count_colour(frame, rendering.BACKGROUND_COLOUR) < H * W
    assert count_colour(frame, rendering.HEAD_PLATE_COLOUR) > 0
    assert count_colour(frame, rendering.PLATE_COLOUR) > 0


def test_different_poses_give_different_frames(renderer):
    xy, heading, lengths = straight_robot([L_MAX] * N_SEG)
    first = renderer.draw(xy, heading, lengths, trail=None, goal=None)
    rotated = 0.4
    c, s = np.cos(rotated), np.sin(rotated)
    xy2 = xy @ np.array([[c, s], [-s, c]])  # rotate every plate about the head
    second = renderer.draw(xy2, heading + rotated, lengths, trail=None, goal=None)
    assert not np.array_equal(first, second)
    # Same pose again reproduces the first frame exactly.
    third = renderer.draw(xy, heading, lengths, trail=None, goal=None)
    np.testing.assert_array_equal(first, third)


def test_actuator_colour_shows_contraction(renderer):
    ell = [L_MIN] + [L_MAX] * (N_SEG - 1)  # segment 1 fully contracted, the rest relaxed
    xy, heading, lengths = straight_robot(ell)
    frame = renderer.draw(xy, heading, lengths, trail=None, goal=None)
    for side in (+1.0, -1.0):
        end = np.array([0.0, side * R])  # left (+r) / right (-r) attachment offsets
        contracted_mid = 0.5 * (xy[0] + end + xy[1] + end)
        relaxed_mid = 0.5 * (xy[1] + end + xy[2] + end)
        assert pixel(frame, renderer, contracted_mid) == rendering.CONTRACTED_COLOUR
        assert pixel(frame, renderer, relaxed_mid) == rendering.RELAXED_COLOUR
    assert rendering.CONTRACTED_COLOUR != rendering.RELAXED_COLOUR


def test_actuator_colour_blend_is_linear_and_clipped():
    f = rendering.actuator_colour
    assert f(L_MAX, L_MIN, L_MAX) == rendering.RELAXED_COLOUR
    assert f(L_MIN, L_MIN, L_MAX) == rendering.CONTRACTED_COLOUR
    half = f(0.5 * (L_MIN + L_MAX), L_MIN, L_MAX)
    expected = tuple(
        round(0.5 * (a + b))
        for a, b in zip(rendering.RELAXED_COLOUR, rendering.CONTRACTED_COLOUR, strict=True)
    )
    assert all(abs(h - e) <= 1 for h, e in zip(half, expected, strict=True))
    assert f(L_MAX + 1.0, L_MIN, L_MAX) == rendering.RELAXED_COLOUR
    assert f(0.0, L_MIN, L_MAX) == rendering.CONTRACTED_COLOUR


def test_trail_changes_the_image(renderer):
    pose = straight_robot([L_MAX] * N_SEG)
    without = renderer.draw(*pose, trail=None, goal=None)
    trail = np.stack([np.linspace(-0.3, 0.0, 20), np.full(20, 0.15)], axis=1)
    with_trail = renderer.draw(*pose, trail=trail, goal=None)
    assert not np.array_equal(without, with_trail)
    assert count_colour(without, rendering.TRAIL_COLOUR) == 0
    assert count_colour(with_trail, rendering.TRAIL_COLOUR) > 0
    assert pixel(with_trail, renderer, trail[10]) == rendering.TRAIL_COLOUR


def test_waypoint_goal_draws(renderer):
    pose = straight_robot([L_MAX] * N_SEG)
    plain = renderer.draw(*pose, trail=None, goal=None)
    goal = {
        "waypoints": np.array([[0.1, 0.1], [0.2, -0.1], [0.3, 0.0]]),
        "current": 1,
        "radius": 0.03,
    }
    frame = renderer.draw(*pose, trail=None, goal=goal)
    assert not np.array_equal(plain, frame)
    assert count_colour(frame, rendering.GOAL_COLOUR) > 0
    assert count_colour(frame, rendering.GOAL_REACHED_COLOUR) > 0  # waypoint 0 is reached
    # The current waypoint is marked by a dot at its centre.
    assert pixel(frame, renderer, goal["waypoints"][1]) == rendering.GOAL_COLOUR


@pytest.mark.parametrize(
    "goal", [{"heading": 0.7}, {"line": (np.array([-0.2, 0.0]), 0.0)}], ids=["heading", "line"]
)
def test_heading_and_line_goals_draw(renderer, goal):
    pose = straight_robot([L_MAX] * N_SEG)
    plain = renderer.draw(*pose, trail=None, goal=None)
    frame = renderer.draw(*pose, trail=None, goal=goal)
    assert not np.array_equal(plain, frame)
    assert count_colour(frame, rendering.GOAL_COLOUR) > 0


def test_text_is_drawn(renderer):
    pose = straight_robot([L_MAX] * N_SEG)
    plain = renderer.draw(*pose, trail=None, goal=None, text=None)
    if renderer._font is None:
        pytest.skip("pygame.font unavailable")
    frame = renderer.draw(*pose, trail=None, goal=None, text="t = 1.0 s\nreward 0.5")
    assert not np.array_equal(plain, frame)


def test_world_y_is_up_on_screen(renderer):
    renderer.draw(*straight_robot([L_MAX] * N_SEG), trail=None, goal=None)
    (_, row_low), (_, row_high) = renderer.world_to_screen(np.array([[0.0, 0.0], [0.0, 0.1]]))
    assert row_high < row_low


def test_follow_camera_keeps_robot_centred(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    a = straight_robot([L_MAX] * N_SEG, head=(0.0, 0.0))
    b = straight_robot([L_MAX] * N_SEG, head=(0.037, 0.0))  # not a multiple of the grid
    follow = make_renderer(follow=True)
    frame_a, frame_b = (
        follow.draw(*a, trail=None, goal=None),
        follow.draw(*b, trail=None, goal=None),
    )
    # The robot stays put on screen, the grid moves behind it.
    robot_a = np.all(frame_a == rendering.HEAD_PLATE_COLOUR, axis=-1)
    robot_b = np.all(frame_b == rendering.HEAD_PLATE_COLOUR, axis=-1)
    np.testing.assert_array_equal(robot_a, robot_b)
    assert not np.array_equal(frame_a, frame_b)

    fixed = make_renderer(follow=False)
    frame_a = fixed.draw(*a, trail=None, goal=None)
    frame_b = fixed.draw(*b, trail=None, goal=None)
    cols_a = np.nonzero(np.all(frame_a == rendering.HEAD_PLATE_COLOUR, axis=-1))[1]
    cols_b = np.nonzero(np.all(frame_b == rendering.HEAD_PLATE_COLOUR, axis=-1))[1]
    assert cols_b.mean() > cols_a.mean() + 5  # moved right by ~0.037 m on screen
    follow.close()
    fixed.close()


def test_rgb_array_sets_dummy_driver_only_by_default(monkeypatch):
    monkeypatch.delenv("SDL_VIDEODRIVER", raising=False)
    r = make_renderer()
    frame = r.draw(*straight_robot([L_MAX] * N_SEG), trail=None, goal=None)
    assert os.environ["SDL_VIDEODRIVER"] == "dummy"
    assert frame.shape == (H, W, 3)
    r.close()

    monkeypatch.setenv("SDL_VIDEODRIVER", "users-own-choice")
    r = make_renderer()
    r.draw(*straight_robot([L_MAX] * N_SEG), trail=None, goal=None)
    assert os.environ["SDL_VIDEODRIVER"] == "users-own-choice"
    r.close()


def test_human_mode_returns_none_and_close_quits_display(monkeypatch):
    import pygame

    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    r = rendering.RobotRenderer(R, L_MIN, L_MAX, "human", width=W, height=H, render_fps=200)
    pose = straight_robot([L_MAX] * N_SEG)
    assert r.draw(*pose, trail=np.zeros((0, 2)), goal={"heading": 0.0}, text="human") is None
    assert pygame.display.get_init()
    assert pygame.display.get_surface().get_size() == (W, H)
    r.close()
    assert not pygame.display.get_init()
    r.close()  # idempotent


def test_input_validation(renderer):
    xy, heading, lengths = straight_robot([L_MAX] * N_SEG)
    with pytest.raises(ValueError, match="plate_xy"):
        renderer.draw(xy[:, :1], heading, lengths)
    with pytest.raises(ValueError, match=r"plate_heading.*\(6,\)"):
        renderer.draw(xy, heading[:-1], lengths)
    with pytest.raises(ValueError, match=r"lengths.*\(5, 2\)"):
        renderer.draw(xy, heading, lengths[:-1])
    with pytest.raises(ValueError, match=r"lengths.*\(5, 2\)"):
        renderer.draw(xy, heading, lengths.ravel())
    with pytest.raises(ValueError, match="trail"):
        renderer.draw(xy, heading, lengths, trail=np.zeros((4, 3)))
    with pytest.raises(ValueError, match="waypoints"):
        renderer.draw(xy, heading, lengths, goal={"waypoints": np.zeros(3), "current": 0})
    with pytest.raises(ValueError, match="goal"):
        renderer.draw(xy, heading, lengths, goal={"target": 1.0})
    with pytest.raises(ValueError, match="render_mode"):
        rendering.RobotRenderer(R, L_MIN, L_MAX, "rgb")


def test_missing_pygame_gives_install_hint(monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "pygame", None)
    r = make_renderer()
    with pytest.raises(ImportError, match=r'pip install "earthworm-gym\[render\]"'):
        r.draw(*straight_robot([L_MAX] * N_SEG))
    gym_error = pytest.importorskip("gymnasium.error")
    with pytest.raises(gym_error.DependencyNotInstalled):
        r.draw(*straight_robot([L_MAX] * N_SEG))
