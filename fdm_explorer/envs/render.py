"""What ``render()`` draws: the map seen from above with both aircraft and their trails,
an altitude bar, the distance and the episode's key metrics, as an ``(H, W, 3)`` uint8
frame (``render_mode="rgb_array"``) or live in a window (``render_mode="human"``).

:class:`EpisodeView` records the episode as the env steps (only when a render mode is
set: rendering costs nothing when off) and draws a frame with PIL onto one reused image
(a few milliseconds: ``scripts/benchmarks/bench_render.py`` prints it). :class:`HumanWindow` shows
the frames in a matplotlib window; where matplotlib has no interactive back end (no
display) it prints one line saying so, once, and shows nothing.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from fdm_explorer.config import MapConfig

#: Render modes of the env (``metadata["render_modes"]``) and the frame rate of a video.
RENDER_MODES = ("human", "rgb_array")
RENDER_FPS = 30
#: Frame size [px] and the map panel's side and origin.
WIDTH, HEIGHT = 720, 480
MAP_PX, MAP_X0, MAP_Y0 = 440, 20, 20
ALT_X0, ALT_W = 480, 24
TEXT_X0 = 530
BACKGROUND = (250, 250, 247)
UCAV_COLOUR, TARGET_COLOUR = (31, 119, 180), (214, 39, 40)
INK, GRID = (40, 40, 40), (215, 215, 210)


def check_render_mode(render_mode: str | None) -> str | None:
    """``render_mode`` if it is None or one of :data:`RENDER_MODES`; one-line error else."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(
            f"render_mode {render_mode!r} is not supported (allowed: None, "
            f"{', '.join(repr(m) for m in RENDER_MODES)})"
        )
    return render_mode


class EpisodeView:
    """The current episode as the renderer needs it, and the frame drawn from it."""

    def __init__(
        self, map_cfg: MapConfig, capture_distance_m: float, max_steps: int, title: str
    ) -> None:
        self.map = map_cfg
        self.capture_m = capture_distance_m
        self.max_steps = max_steps
        self.title = title
        self.ucav: list[tuple[float, float, float]] = []
        self.target: list[tuple[float, float, float]] = []
        self.ucav_vel = np.zeros(3)
        self.target_vel = np.zeros(3)
        self.distance_m = 0.0
        self.time_s = 0.0
        self.reward = 0.0
        self.episode_return = 0.0
        self.in_track = 0
        self.steps = 0
        self.end = ""
        self.image = Image.new("RGB", (WIDTH, HEIGHT), BACKGROUND)
        self.draw = ImageDraw.Draw(self.image)
        self.font = ImageFont.load_default(size=14)
        self.small = ImageFont.load_default(size=11)
        side_km = 2.0 * map_cfg.half_width_m / 1000.0
        self.scale = (
            f"map {side_km:g} km x {side_km:g} km from above, north up; altitude "
            f"{map_cfg.h_min_m:g}-{map_cfg.h_max_m:g} m"
        )

    def start(self, state: dict[str, np.ndarray], distance_m: float) -> None:
        """A new episode from its first state (:meth:`ExplorerEnv.state`)."""
        self.ucav.clear()
        self.target.clear()
        self.episode_return = 0.0
        self.reward = 0.0
        self.in_track = self.steps = 0
        self.time_s = 0.0
        self.end = ""
        self._add(state, distance_m)

    def add(
        self,
        state: dict[str, np.ndarray],
        distance_m: float,
        reward: float,
        time_s: float,
        in_track: bool,
        end: str = "",
    ) -> None:
        """One step: the state after it, its reward, and how the episode ended (or "")."""
        self.steps += 1
        self.reward = reward
        self.episode_return += reward
        self.in_track += bool(in_track)
        self.time_s = time_s
        self.end = end
        self._add(state, distance_m)

    def _add(self, state: dict[str, np.ndarray], distance_m: float) -> None:
        self.ucav.append(tuple(state["ucav_pos_m"].tolist()))
        self.target.append(tuple(state["target_pos_m"].tolist()))
        self.ucav_vel = state["ucav_vel_mps"]
        self.target_vel = state["target_vel_mps"]
        self.distance_m = distance_m

    # ------------------------------------------------------------------ drawing

    def _px(self, x: float, y: float) -> tuple[float, float]:
        hw = self.map.half_width_m
        s = MAP_PX / (2.0 * hw)
        return MAP_X0 + (x + hw) * s, MAP_Y0 + (hw - y) * s

    def _alt_py(self, h: float) -> float:
        lo, hi = self.map.h_min_m, self.map.h_max_m
        return MAP_Y0 + MAP_PX * (1.0 - (h - lo) / (hi - lo))

    def _aircraft(
        self, pos: tuple[float, float, float], vel: np.ndarray, colour: tuple[int, int, int]
    ) -> None:
        x, y = self._px(pos[0], pos[1])
        heading = np.arctan2(vel[1], vel[0])
        c, s = np.cos(heading), np.sin(heading)
        pts = [(12.0, 0.0), (-7.0, 6.0), (-3.0, 0.0), (-7.0, -6.0)]
        self.draw.polygon(
            [(x + c * u - s * v, y - (s * u + c * v)) for u, v in pts], fill=colour, outline=INK
        )

    def frame(self) -> np.ndarray:
        """The current frame, ``(HEIGHT, WIDTH, 3)`` uint8 (a new array each call)."""
        d = self.draw
        d.rectangle((0, 0, WIDTH, HEIGHT), fill=BACKGROUND)
        x1, y1 = MAP_X0 + MAP_PX, MAP_Y0 + MAP_PX
        for k in range(1, 6):  # a grid at every sixth of the map
            g = MAP_X0 + k * MAP_PX / 6
            d.line((g, MAP_Y0, g, y1), fill=GRID)
            g = MAP_Y0 + k * MAP_PX / 6
            d.line((MAP_X0, g, x1, g), fill=GRID)
        if self.target:
            tx, ty = self._px(*self.target[-1][:2])
            r = self.capture_m * MAP_PX / (2.0 * self.map.half_width_m)
            d.ellipse((tx - r, ty - r, tx + r, ty + r), outline=(240, 170, 170), width=1)
            (ux, uy) = self._px(*self.ucav[-1][:2])
            d.line((ux, uy, tx, ty), fill=(150, 150, 150), width=1)
        for track, colour in ((self.target, TARGET_COLOUR), (self.ucav, UCAV_COLOUR)):
            if len(track) > 1:
                d.line([self._px(p[0], p[1]) for p in track], fill=colour, width=2)
        if self.target:
            self._aircraft(self.target[-1], self.target_vel, TARGET_COLOUR)
            self._aircraft(self.ucav[-1], self.ucav_vel, UCAV_COLOUR)
        # the map panel clips what it holds (the capture circle reaches past the faces)
        for box in (
            (0, 0, WIDTH, MAP_Y0 - 1),
            (0, y1 + 1, WIDTH, HEIGHT),
            (0, 0, MAP_X0 - 1, HEIGHT),
            (x1 + 1, 0, WIDTH, HEIGHT),
        ):
            d.rectangle(box, fill=BACKGROUND)
        d.rectangle((MAP_X0, MAP_Y0, x1, y1), outline=INK, width=2)
        d.rectangle((ALT_X0, MAP_Y0, ALT_X0 + ALT_W, y1), outline=INK, width=1)
        for track, colour in ((self.target, TARGET_COLOUR), (self.ucav, UCAV_COLOUR)):
            if track:
                h = self._alt_py(min(max(track[-1][2], self.map.h_min_m), self.map.h_max_m))
                d.rectangle((ALT_X0 + 2, h - 2, ALT_X0 + ALT_W - 2, h + 2), fill=colour)
        d.text((MAP_X0, y1 + 4), self.scale, fill=INK, font=self.small)
        d.text((ALT_X0, y1 + 4), "altitude", fill=INK, font=self.small)
        self._text()
        return np.asarray(self.image).copy()

    def _text(self) -> None:
        track = self.capture_m >= self.distance_m
        share = self.in_track / self.steps if self.steps else 0.0
        lines = [
            (self.title, INK),
            (f"t = {self.time_s:7.1f} s", INK),
            (f"step {self.steps} / {self.max_steps}", INK),
            (f"distance {self.distance_m:8.0f} m", TARGET_COLOUR if not track else INK),
            ("in track" if track else "out of track", UCAV_COLOUR if track else INK),
            (f"reward {self.reward:+.3f}", INK),
            (f"return {self.episode_return:+.1f}", INK),
            (f"MAR {self.episode_return / self.steps if self.steps else 0.0:+.3f}", INK),
            (f"in track {100.0 * share:5.1f} % of steps", INK),
        ]
        if self.end:
            lines.append((f"ended: {self.end}", TARGET_COLOUR))
        y = MAP_Y0
        for text, colour in lines:
            self.draw.text((TEXT_X0, y), text, fill=colour, font=self.font)
            y += 24
        y += 12
        for text, colour in (("UCAV", UCAV_COLOUR), ("target", TARGET_COLOUR)):
            self.draw.rectangle((TEXT_X0, y + 4, TEXT_X0 + 14, y + 12), fill=colour)
            self.draw.text((TEXT_X0 + 22, y), text, fill=INK, font=self.font)
            y += 22


#: The one line printed (once a process) when a human window cannot be shown.
_warned_headless = False


class HumanWindow:
    """Frames shown live in a matplotlib window (``render_mode="human"``)."""

    NON_INTERACTIVE = ("agg", "pdf", "ps", "svg", "pgf", "cairo", "template")

    def __init__(self, title: str) -> None:
        import matplotlib

        self.title = title
        self.backend = str(matplotlib.get_backend()).lower()
        self.headless = self.backend in self.NON_INTERACTIVE
        self._fig: Any = None
        self._image: Any = None

    def show(self, frame: np.ndarray) -> None:
        global _warned_headless
        if self.headless:
            if not _warned_headless:
                _warned_headless = True
                print(
                    f"fdm-explorer: render_mode='human' shows no window (matplotlib's "
                    f"back end {self.backend!r} is not interactive: no display?); use "
                    "render_mode='rgb_array' for frames",
                    file=sys.stderr,
                )
            return
        import matplotlib.pyplot as plt

        if self._fig is None or not plt.fignum_exists(self._fig.number):
            self._fig = plt.figure(self.title, figsize=(WIDTH / 100, HEIGHT / 100), dpi=100)
            ax = self._fig.add_axes((0, 0, 1, 1))
            ax.set_axis_off()
            self._image = ax.imshow(frame)
        else:
            self._image.set_data(frame)
        plt.pause(1.0 / RENDER_FPS)

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None
