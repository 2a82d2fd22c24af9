"""Top-down pygame view of the planar earthworm-like robot.

:class:`RobotRenderer` draws one frame from plain arrays (plate poses, actuator
lengths, head trail, optional goal), in the manner of Gymnasium's classic-control
renderers: ``render_mode="rgb_array"`` returns an ``(H, W, 3)`` ``uint8`` image,
``render_mode="human"`` shows it in a window and returns ``None``.

Frames follow the model's conventions (docs/model.md): plate ``i`` has centre ``c_i`` and
heading ``theta_i``, left unit vector ``n_i = (-sin theta_i, cos theta_i)``; the
plate spans ``c_i +- r n_i``. Segment ``j`` joins plate ``j`` (front) and ``j+1``
(rear); its left actuator (length ``a_j``) joins the ``+r`` ends, its right one
(``b_j``) the ``-r`` ends. World ``y`` points up on the screen.

pygame is imported lazily, so the package imports without it; install it with
``pip install "earthworm-gym[render]"``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .. import checks

__all__ = [
    "RobotRenderer",
    "RenderDependencyNotInstalled",
    "BACKGROUND_COLOUR",
    "GRID_COLOUR",
    "PLATE_COLOUR",
    "HEAD_PLATE_COLOUR",
    "RELAXED_COLOUR",
    "CONTRACTED_COLOUR",
    "TRAIL_COLOUR",
    "GOAL_COLOUR",
    "GOAL_REACHED_COLOUR",
    "TEXT_COLOUR",
    "actuator_colour",
]

RGB = tuple[int, int, int]

BACKGROUND_COLOUR: RGB = (245, 243, 236)
SLIPPERY_COLOUR: RGB = (200, 225, 245)  # friction factor 0+ (ice)
GRIPPY_COLOUR: RGB = (165, 135, 95)  # friction factor 3 and above (earth)
GAP_COLOUR: RGB = (60, 60, 60)  # factor 0: no support
FLOOR_PIXELS = 4  # the floor is sampled every this many pixels
GRID_COLOUR: RGB = (222, 219, 208)
PLATE_COLOUR: RGB = (60, 60, 70)
HEAD_PLATE_COLOUR: RGB = (200, 40, 40)
#: Actuator colour at ``l_max`` (relaxed) ...
RELAXED_COLOUR: RGB = (70, 130, 220)
#: ... and at ``l_min`` (fully contracted); linear blend in between.
CONTRACTED_COLOUR: RGB = (235, 140, 20)
TRAIL_COLOUR: RGB = (150, 90, 170)
GOAL_COLOUR: RGB = (30, 150, 60)
GOAL_REACHED_COLOUR: RGB = (175, 215, 180)
TEXT_COLOUR: RGB = (20, 20, 20)

RENDER_MODES = ("rgb_array", "human")

_INSTALL_HINT = 'pygame is not installed, run `pip install "earthworm-gym[render]"`'


try:
    from gymnasium.error import DependencyNotInstalled as _DependencyNotInstalled
except ImportError:  # gymnasium missing too: a plain ImportError will do
    _DependencyNotInstalled = Exception


class RenderDependencyNotInstalled(ImportError, _DependencyNotInstalled):
    """pygame is missing: both an ``ImportError`` and Gymnasium's ``DependencyNotInstalled``."""


def _import_pygame():
    """Import pygame, or raise :class:`RenderDependencyNotInstalled` with the install hint."""
    try:
        import pygame
    except ImportError as err:
        raise RenderDependencyNotInstalled(_INSTALL_HINT) from err
    return pygame


def actuator_colour(length: float, l_min: float, l_max: float) -> RGB:
    """Colour of an actuator of the given length.

    Blends :data:`RELAXED_COLOUR` into :data:`CONTRACTED_COLOUR` linearly in the
    contraction ``(l_max - length) / (l_max - l_min)``, clipped to ``[0, 1]``.
    """
    c = (l_max - float(length)) / (l_max - l_min)
    c = min(max(c, 0.0), 1.0)
    return tuple(
        int(round(r + c * (k - r))) for r, k in zip(RELAXED_COLOUR, CONTRACTED_COLOUR, strict=True)
    )


def _as_array(name: str, value: Any, shape: tuple[int | None, ...], expected: str) -> np.ndarray:
    """``value`` as a finite float64 array of ``shape`` (``None`` = any size), else ValueError."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != len(shape) or any(
        want is not None and have != want for have, want in zip(arr.shape, shape, strict=True)
    ):
        raise ValueError(f"{name} must have shape {expected}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


class RobotRenderer:
    """Top-down pygame renderer of the robot.

    Args:
        plate_radius: plate half-width ``r`` in metres.
        l_min, l_max: actuator stroke limits in metres (set the colour scale).
        render_mode: ``"rgb_array"`` (``draw`` returns an image) or ``"human"``
            (``draw`` shows a window and returns ``None``).
        width, height: frame size in pixels.
        render_fps: frame rate that human mode is throttled to.
        pixels_per_metre: zoom; ``None`` chooses it on the first ``draw`` so that
            about two relaxed body lengths fit across the frame.
        follow: keep the camera centred on the robot's centre of mass (equal plate
            masses, so the mean plate centre). If ``False`` the camera stays on the
            centre of mass of the first frame (see :meth:`reset_camera`).
    """

    #: Grid spacing and scale-bar length, metres.
    grid_spacing = 0.1

    def __init__(
        self,
        plate_radius: float,
        l_min: float,
        l_max: float,
        render_mode: str = "rgb_array",
        width: int = 640,
        height: int = 480,
        render_fps: int = 10,
        pixels_per_metre: float | None = None,
        follow: bool = True,
    ) -> None:
        checks.one_of("render_mode", render_mode, RENDER_MODES)
        if not plate_radius > 0.0:
            raise ValueError(f"plate_radius must be > 0, got {plate_radius!r}")
        if not 0.0 < l_min < l_max:
            raise ValueError(f"need 0 < l_min < l_max, got l_min={l_min!r}, l_max={l_max!r}")
        if int(width) <= 0 or int(height) <= 0:
            raise ValueError(f"width and height must be > 0, got {width!r} x {height!r}")
        if not render_fps > 0:
            raise ValueError(f"render_fps must be > 0, got {render_fps!r}")
        if pixels_per_metre is not None and not pixels_per_metre > 0.0:
            raise ValueError(f"pixels_per_metre must be > 0 or None, got {pixels_per_metre!r}")

        self.plate_radius = float(plate_radius)
        self.l_min = float(l_min)
        self.l_max = float(l_max)
        self.render_mode = render_mode
        self.width = int(width)
        self.height = int(height)
        self.render_fps = render_fps
        self.pixels_per_metre = None if pixels_per_metre is None else float(pixels_per_metre)
        self.follow = bool(follow)

        self.camera_centre: np.ndarray | None = None  # world point at the screen centre
        self._pygame = None
        self._canvas = None  # off-screen surface every frame is drawn on
        self._screen = None  # display surface (human mode only)
        self._clock = None
        self._font = None

    # ------------------------------------------------------------------ setup

    def _init_pygame(self) -> None:
        if self._pygame is not None:
            return
        if self.render_mode == "rgb_array":
            # Headless by default; a user's own choice of video driver is kept.
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        pygame = _import_pygame()
        self._pygame = pygame
        if self.render_mode == "human":
            pygame.display.init()
            pygame.display.set_caption("earthworm_gym")
            self._screen = pygame.display.set_mode((self.width, self.height))
            self._clock = pygame.time.Clock()
        self._canvas = pygame.Surface((self.width, self.height))
        try:
            pygame.font.init()
            self._font = pygame.font.Font(None, 20)
        except Exception:  # no font support: frames are drawn without text
            self._font = None

    def reset_camera(self) -> None:
        """Forget the fixed camera position (``follow=False``); the next frame sets it again."""
        self.camera_centre = None

    # -------------------------------------------------------------- transform

    def world_to_screen(self, xy: Any) -> np.ndarray:
        """Pixel coordinates (float, column and row) of world points ``(..., 2)``.

        Uses the camera and zoom of the last :meth:`draw`.
        """
        if self.camera_centre is None or self.pixels_per_metre is None:
            raise RuntimeError("world_to_screen needs a camera: call draw() first")
        p = np.asarray(xy, dtype=np.float64)
        s = self.pixels_per_metre
        col = 0.5 * self.width + (p[..., 0] - self.camera_centre[0]) * s
        row = 0.5 * self.height - (p[..., 1] - self.camera_centre[1]) * s
        return np.stack([col, row], axis=-1)

    def _px(self, xy: Any) -> tuple[int, int]:
        col, row = self.world_to_screen(xy)
        return int(round(col)), int(round(row))

    def _length_px(self, metres: float, minimum: int = 1) -> int:
        return max(minimum, int(round(metres * self.pixels_per_metre)))

    # ------------------------------------------------------------------ draw

    def draw(
        self,
        plate_xy: Any,
        plate_heading: Any,
        lengths: Any,
        trail: Any = None,
        goal: Mapping[str, Any] | None = None,
        text: str | None = None,
        floor: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    ) -> np.ndarray | None:
        """Draw one frame.

        Args:
            plate_xy: ``(N, 2)`` plate centres, metres, head first.
            plate_heading: ``(N,)`` plate headings, radians.
            lengths: ``(N-1, 2)`` actuator lengths, columns (left ``a_j``, right ``b_j``).
            trail: ``(K, 2)`` past head positions (``None`` or ``K < 2``: no trail).
            goal: ``None`` or one of
                ``{"heading": rad}`` (arrow from the head in that direction),
                ``{"waypoints": (W, 2), "current": int, "radius": float}`` (circles;
                those before ``current`` are reached and drawn faded),
                ``{"line": (origin (2,), direction rad)}`` (dashed start line through
                ``origin`` across the direction of travel ``direction``, with a short
                arrow along it),
                ``{"velocity": {"origin": (2,), "heading": rad, "command": (m/s, rad/s),
                "measured": (m/s, rad/s), "label": str, "horizon": s}}`` (the paths the
                commanded and the measured velocity would follow over ``horizon`` s,
                default 3; ``label`` is added to the caption).
            text: optional caption drawn in the top-left corner.
            floor: the friction factor at world points, ``floor(x, y)`` (m; a
                :class:`earthworm_gym.terrain.FrictionField`), shaded under the robot:
                the background colour at 1, lighter (ice blue) below, darker (earth) above,
                gaps (0) dark grey; ``None``: the plain background.

        Returns:
            ``(height, width, 3)`` uint8 image in ``rgb_array`` mode, ``None`` in ``human``.
        """
        xy = _as_array("plate_xy", plate_xy, (None, 2), "(N, 2)")
        n_plates = xy.shape[0]
        if n_plates < 2:
            raise ValueError(f"plate_xy must have shape (N, 2) with N >= 2, got {xy.shape}")
        heading = _as_array("plate_heading", plate_heading, (n_plates,), f"(N,) = ({n_plates},)")
        lens = _as_array("lengths", lengths, (n_plates - 1, 2), f"(n, 2) = ({n_plates - 1}, 2)")
        if trail is None:
            trail_xy = np.zeros((0, 2))
        else:
            trail_xy = _as_array("trail", trail, (None, 2), "(K, 2)")

        self._init_pygame()
        self._update_camera(xy, n_plates - 1)

        canvas = self._canvas
        canvas.fill(BACKGROUND_COLOUR)
        if floor is not None:
            self._draw_floor(canvas, floor)
        self._draw_grid(canvas)
        heading_goal = self._draw_goal_below(canvas, goal)
        self._draw_trail(canvas, trail_xy)
        self._draw_robot(canvas, xy, heading, lens)
        if heading_goal is not None:
            self._draw_heading_arrow(canvas, xy[0], heading_goal)
        if goal is not None and "velocity" in goal:
            velocity = goal["velocity"]
            self._draw_velocity(canvas, velocity)
            if velocity.get("label"):
                text = f"{text}\n{velocity['label']}" if text else str(velocity["label"])
        self._draw_scale_bar(canvas)
        if text:
            self._draw_text(canvas, text)

        if self.render_mode == "human":
            pygame = self._pygame
            pygame.event.pump()
            self._screen.blit(canvas, (0, 0))
            pygame.display.flip()
            self._clock.tick(self.render_fps)
            return None
        pixels = self._pygame.surfarray.pixels3d(canvas)  # (W, H, 3) view that locks the surface
        frame = np.array(np.transpose(pixels, (1, 0, 2)), dtype=np.uint8)
        del pixels
        return frame

    def _update_camera(self, xy: np.ndarray, n_segments: int) -> None:
        if self.pixels_per_metre is None:
            body = n_segments * self.l_max
            self.pixels_per_metre = min(self.width, self.height * 4.0 / 3.0) / (2.0 * body)
        if self.follow or self.camera_centre is None:
            self.camera_centre = xy.mean(axis=0)

    def _draw_floor(self, canvas, floor: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> None:
        """Shade the friction factor, sampled every FLOOR_PIXELS pixels and scaled up."""
        k = FLOOR_PIXELS
        cols = (np.arange(0, self.width, k) + 0.5 * k - 0.5 * self.width) / self.pixels_per_metre
        rows = (0.5 * self.height - np.arange(0, self.height, k) - 0.5 * k) / self.pixels_per_metre
        x = self.camera_centre[0] + cols[:, None]
        y = self.camera_centre[1] + rows[None, :]
        f = np.asarray(floor(*np.broadcast_arrays(x, y)), dtype=np.float64)  # (W/k, H/k)
        bg = np.array(BACKGROUND_COLOUR, dtype=np.float64)
        low = np.clip(1.0 - f, 0.0, 1.0)[..., None]  # 0 at f = 1, 1 at f = 0
        high = np.clip((f - 1.0) / 2.0, 0.0, 1.0)[..., None]  # 1 at f = 3 and above
        rgb = bg + low * (np.array(SLIPPERY_COLOUR) - bg) + high * (np.array(GRIPPY_COLOUR) - bg)
        rgb[f <= 0.0] = GAP_COLOUR
        small = self._pygame.surfarray.make_surface(np.ascontiguousarray(rgb.astype(np.uint8)))
        canvas.blit(self._pygame.transform.scale(small, (small.get_width() * k,
                                                         small.get_height() * k)), (0, 0))

    def _draw_grid(self, canvas) -> None:
        """Faint world-fixed grid, so that motion shows when the camera follows."""
        draw = self._pygame.draw
        step = self.grid_spacing * self.pixels_per_metre
        if step < 4.0:  # too dense to be useful
            return
        origin_col, origin_row = self.world_to_screen((0.0, 0.0))
        first = origin_col - math.floor(origin_col / step) * step
        for col in np.arange(first, self.width, step):
            draw.line(canvas, GRID_COLOUR, (int(round(col)), 0), (int(round(col)), self.height))
        first = origin_row - math.floor(origin_row / step) * step
        for row in np.arange(first, self.height, step):
            draw.line(canvas, GRID_COLOUR, (0, int(round(row))), (self.width, int(round(row))))

    def _draw_goal_below(self, canvas, goal: Mapping[str, Any] | None) -> float | None:
        """Draw the waypoint and start-line parts of ``goal``; return its heading, if any.

        The heading arrow is drawn later, on top of the robot.
        """
        if goal is None:
            return None
        if not isinstance(goal, Mapping):
            raise ValueError(f"goal must be a dict or None, got {type(goal).__name__}")
        if not any(key in goal for key in ("heading", "waypoints", "line", "velocity")):
            raise ValueError(
                f"goal must have a 'heading', 'waypoints', 'line' or 'velocity' key, got "
                f"{sorted(goal)}"
            )
        if "waypoints" in goal:
            self._draw_waypoints(canvas, goal)
        if "line" in goal:
            self._draw_start_line(canvas, goal["line"])
        return float(goal["heading"]) if "heading" in goal else None

    def _draw_waypoints(self, canvas, goal: Mapping[str, Any]) -> None:
        draw = self._pygame.draw
        points = _as_array("goal['waypoints']", goal["waypoints"], (None, 2), "(W, 2)")
        current = int(goal.get("current", 0))
        radius = self._length_px(float(goal.get("radius", 0.05)), minimum=3)
        for k, point in enumerate(points):
            centre = self._px(point)
            if k < current:
                draw.circle(canvas, GOAL_REACHED_COLOUR, centre, radius, width=2)
            elif k == current:
                draw.circle(canvas, GOAL_COLOUR, centre, radius, width=4)
                draw.circle(canvas, GOAL_COLOUR, centre, 3)
            else:
                draw.circle(canvas, GOAL_COLOUR, centre, radius, width=2)

    def _draw_start_line(self, canvas, line: Any) -> None:
        try:
            origin_raw, direction = line
        except (TypeError, ValueError):
            raise ValueError("goal['line'] must be (origin (2,), direction rad)") from None
        origin = _as_array("goal['line'][0]", origin_raw, (2,), "(2,)")
        direction = float(direction)
        forward = np.array([math.cos(direction), math.sin(direction)])
        across = np.array([-forward[1], forward[0]])
        # Dashes along the line across the direction of travel, long enough to leave the frame.
        half_span = math.hypot(self.width, self.height) / self.pixels_per_metre
        dash = 0.02
        draw = self._pygame.draw
        for s in np.arange(-half_span, half_span, 2.0 * dash):
            start = origin + s * across
            draw.line(canvas, GOAL_COLOUR, self._px(start), self._px(start + dash * across), 2)
        tip = origin + 0.05 * forward
        draw.line(canvas, GOAL_COLOUR, self._px(origin), self._px(tip), 2)
        self._draw_arrow_head(canvas, tip, direction, GOAL_COLOUR)

    def _draw_trail(self, canvas, trail_xy: np.ndarray) -> None:
        if trail_xy.shape[0] < 2:
            return
        points = [self._px(p) for p in trail_xy]
        self._pygame.draw.lines(canvas, TRAIL_COLOUR, False, points, 2)

    def _draw_robot(self, canvas, xy: np.ndarray, heading: np.ndarray, lens: np.ndarray) -> None:
        draw = self._pygame.draw
        left = np.stack([-np.sin(heading), np.cos(heading)], axis=1)  # n_i
        left_ends = xy + self.plate_radius * left
        right_ends = xy - self.plate_radius * left

        actuator_width = self._length_px(0.006, minimum=3)
        for j in range(lens.shape[0]):
            for ends, length in ((left_ends, lens[j, 0]), (right_ends, lens[j, 1])):
                colour = actuator_colour(length, self.l_min, self.l_max)
                draw.line(canvas, colour, self._px(ends[j]), self._px(ends[j + 1]), actuator_width)

        plate_width = self._length_px(0.010, minimum=4)
        for i in range(xy.shape[0]):
            colour = HEAD_PLATE_COLOUR if i == 0 else PLATE_COLOUR
            draw.line(canvas, colour, self._px(left_ends[i]), self._px(right_ends[i]), plate_width)

    def _draw_velocity(self, canvas, velocity: Mapping[str, Any]) -> None:
        """The paths the commanded and the measured velocity would follow over the next
        ``horizon`` s (default 3): arcs of constant forward speed and yaw rate from
        ``origin`` along ``heading``, the command in the goal colour, the measurement in
        the trail colour, each with an arrow head."""
        try:
            origin = _as_array("goal['velocity']['origin']", velocity["origin"], (2,), "(2,)")
            heading = float(velocity["heading"])
            pairs = [(velocity["command"], GOAL_COLOUR), (velocity["measured"], TRAIL_COLOUR)]
        except (KeyError, TypeError):
            raise ValueError("goal['velocity'] must have 'origin' (2,), 'heading' rad, "
                             "'command' and 'measured' (speed m/s, yaw rate rad/s)") from None
        horizon = float(velocity.get("horizon", 3.0))
        t = np.linspace(0.0, horizon, 31)
        for (speed, rate), colour in pairs:
            speed, rate = float(speed), float(rate)
            if speed == 0.0 and rate == 0.0:
                self._pygame.draw.circle(canvas, colour, self._px(origin), 5, width=2)
                continue
            psi = heading + rate * t
            # chords of the arc (2 v / w) sin(w dt / 2) along the mid-step headings: exact
            step = np.diff(t)
            mid = heading + rate * (t[:-1] + 0.5 * step)
            chord = speed * step * np.sinc(rate * step / (2 * np.pi))
            path = origin + np.concatenate([[[0.0, 0.0]], np.cumsum(
                np.stack([chord * np.cos(mid), chord * np.sin(mid)], axis=1), axis=0)])
            self._pygame.draw.lines(canvas, colour, False, [self._px(p) for p in path], 3)
            if np.hypot(*(path[-1] - origin)) > 0:
                self._draw_arrow_head(canvas, path[-1], float(psi[-1]), colour)

    def _draw_heading_arrow(self, canvas, head: np.ndarray, direction: float) -> None:
        length = 1.5 * self.plate_radius * 2.0
        tip = head + length * np.array([math.cos(direction), math.sin(direction)])
        self._pygame.draw.line(canvas, GOAL_COLOUR, self._px(head), self._px(tip), 3)
        self._draw_arrow_head(canvas, tip, direction, GOAL_COLOUR)

    def _draw_arrow_head(self, canvas, tip: np.ndarray, direction: float, colour: RGB) -> None:
        size = 10.0 / self.pixels_per_metre  # 10 px
        corners = [tip]
        for side in (+1.0, -1.0):
            angle = direction + math.pi + side * 0.45
            corners.append(tip + size * np.array([math.cos(angle), math.sin(angle)]))
        self._pygame.draw.polygon(canvas, colour, [self._px(p) for p in corners])

    def _draw_scale_bar(self, canvas) -> None:
        draw = self._pygame.draw
        length = self._length_px(self.grid_spacing)
        left, bottom = 15, self.height - 15
        right = left + length
        draw.line(canvas, TEXT_COLOUR, (left, bottom), (right, bottom), 3)
        for col in (left, right):
            draw.line(canvas, TEXT_COLOUR, (col, bottom - 5), (col, bottom + 1), 2)
        if self._font is not None:
            label = self._font.render(f"{self.grid_spacing * 100:g} cm", True, TEXT_COLOUR)
            canvas.blit(label, (left, bottom - 8 - label.get_height()))

    def _draw_text(self, canvas, text: str) -> None:
        if self._font is None:
            return
        row = 8
        for line in str(text).splitlines():
            surface = self._font.render(line, True, TEXT_COLOUR)
            canvas.blit(surface, (8, row))
            row += surface.get_height() + 2

    # ----------------------------------------------------------------- close

    def close(self) -> None:
        """Close the window (human mode) and drop the surfaces; safe to call twice."""
        if self._pygame is not None and self._screen is not None:
            self._pygame.display.quit()
        self._screen = None
        self._canvas = None
        self._clock = None
        self._font = None
        self._pygame = None
