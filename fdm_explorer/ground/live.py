"""Episodes flown live for ground tools: sampling, pacing and the input poll.

:class:`LiveStream` plugs into :func:`fdm_explorer.evaluation.runner.run_episodes`
(``stream=``): episodes are flown one at a time and after every agent step the stream
hands its sinks (the MAVLink vehicle, a Tacview recorder) a
:class:`~fdm_explorer.ground.telemetry.Sample` every :data:`TICK_S` of simulated time, each
at its wall-clock time for ``speed`` X (``math.inf``: as fast as it goes). Its clock runs
on across episodes (:data:`EPISODE_GAP_S` apart); it polls its ``poller`` while it waits;
:class:`PaceMeter` measures the pace flown. The cycle is computed first, then shown.
docs/ground-tools.md ("The pace") says what a user sees."""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

from fdm_explorer.config import Scenario
from fdm_explorer.ground.telemetry import EpisodeSampler, SampleSink

#: Simulated time between two samples handed to the sinks [s] (20 Hz, the fastest
#: telemetry rate; every sink decimates to its own rates).
TICK_S = 0.05
#: Simulated time between the end of an episode and the start of the next [s].
EPISODE_GAP_S = 1.0
#: Longest single wait [s] between two polls of the input while pacing.
POLL_EVERY_S = 0.02
#: The pace is measured over this much wall clock [s], a new measure at most every
#: :data:`PACE_EVERY_S`; a measure below ``PACE_TOLERANCE`` times the requested pace is
#: "below the requested one" (a machine too slow or too loaded for it).
PACE_WINDOW_S = 2.0
PACE_EVERY_S = 0.5
PACE_TOLERANCE = 0.9


def check_speed(text: str | float, flag: str = "--speed") -> float:
    """``--speed``: a positive finite number (times real time) or ``max`` (``math.inf``);
    one-line ``ValueError`` otherwise."""
    if isinstance(text, str) and text.strip().lower() == "max":
        return math.inf
    if isinstance(text, float) and math.isinf(text) and text > 0:
        return math.inf
    try:
        value = float(text)
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and 1e-3 <= value <= 1e6):
        raise ValueError(
            f"{flag} {text!r} must be a number of times real time in "
            "[0.001, 1e6] or 'max' (as fast as it goes)"
        )
    return value


class PaceMeter:
    """The pace flown [times real time]: simulated time over wall-clock time, over the
    last :data:`PACE_WINDOW_S` (:attr:`pace`, None before a window has passed), the
    slowest such window (:attr:`slowest`) and the whole run (:meth:`overall`)."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self._marks: deque[tuple[float, float]] = deque()  # (wall, simulated) [s]
        self._start: tuple[float, float] | None = None
        self._last: tuple[float, float] | None = None
        self.pace: float | None = None
        self.slowest: float | None = None
        self._next_s = -math.inf

    def restart(self, sim_s: float) -> None:
        """Measure afresh from simulated time ``sim_s`` now (a new pace requested)."""
        now = self.clock()
        self._marks.clear()
        self._marks.append((now, sim_s))
        self._start = self._last = (now, sim_s)
        self.pace = None
        self._next_s = now + PACE_EVERY_S

    def mark(self, sim_s: float) -> float | None:
        """Simulated time ``sim_s`` was shown now: the new measure when one is due
        (None otherwise)."""
        now = self.clock()
        if self._start is None:
            self.restart(sim_s)
            return None
        self._last = (now, sim_s)
        if now < self._next_s:
            return None
        self._next_s = now + PACE_EVERY_S
        self._marks.append((now, sim_s))
        while len(self._marks) > 1 and now - self._marks[1][0] >= PACE_WINDOW_S:
            self._marks.popleft()
        wall0, sim0 = self._marks[0]
        if now - wall0 < PACE_WINDOW_S:
            return None
        self.pace = (sim_s - sim0) / (now - wall0)
        self.slowest = self.pace if self.slowest is None else min(self.slowest, self.pace)
        return self.pace

    def overall(self) -> float | None:
        """Simulated over wall-clock time since the last :meth:`restart` (None before
        any wall clock passed)."""
        if self._start is None or self._last is None or self._last[0] <= self._start[0]:
            return None
        return (self._last[1] - self._start[1]) / (self._last[0] - self._start[0])

    def summary(self, speed: float) -> str | None:
        """One line: the pace flown against ``speed`` requested (None before a measure)."""
        overall = self.overall()
        if overall is None:
            return None
        if math.isinf(speed):
            return f"pace: {overall:.1f}x real time (as fast as it goes)"
        slow = (
            "" if self.slowest is None else (f"; slowest {PACE_WINDOW_S:g} s: {self.slowest:.1f}x")
        )
        if overall < PACE_TOLERANCE * speed or (
            self.slowest is not None and self.slowest < PACE_TOLERANCE * speed
        ):
            return (
                f"pace: {overall:.1f}x real time, below the {speed:g}x requested (the "
                f"machine could not keep up{slow})"
            )
        return f"pace: {overall:.1f}x real time ({speed:g}x requested{slow})"


class Pacer:
    """Maps the simulated clock onto the wall clock at ``speed`` times real time;
    :attr:`meter` measures the pace flown."""

    def __init__(
        self,
        speed: float,
        poller: Callable[[float], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.clock = clock
        self.poller = poller
        self._speed = check_speed(speed)
        self._anchor_wall = clock()
        self._anchor_sim = 0.0
        self.now_s = 0.0  # the simulated time shown last
        self.meter = PaceMeter(clock)
        #: called with each new measure [times real time] and the requested pace
        self.on_pace: Callable[[float, float], None] | None = None

    @property
    def speed(self) -> float:
        return self._speed

    @speed.setter
    def speed(self, value: float) -> None:
        """Change the pace from the current simulated time on (no jump)."""
        self._speed = check_speed(value)
        self._anchor_wall = self.clock()
        self._anchor_sim = self.now_s
        self.meter.restart(self.now_s)

    def restart(self, sim_s: float) -> None:
        """Simulated time ``sim_s`` is now (the run starts: set-up time is not made up)."""
        self._anchor_wall = self.clock()
        self._anchor_sim = self.now_s = sim_s
        self.meter.restart(sim_s)

    def _measure(self) -> None:
        pace = self.meter.mark(self.now_s)
        if pace is not None and self.on_pace is not None:
            self.on_pace(pace, self._speed)

    def wall_at(self, sim_s: float) -> float:
        return self._anchor_wall + (sim_s - self._anchor_sim) / self._speed

    def wait_until(self, sim_s: float) -> None:
        """Return at the wall-clock time of simulated time ``sim_s``, polling meanwhile
        (at once at ``speed = inf``, after one poll)."""
        if math.isinf(self._speed):
            self.now_s = max(self.now_s, sim_s)
            self._measure()
            return
        while True:
            left = self.wall_at(sim_s) - self.clock()
            if left <= 0.0:  # on time or late: the input is read all the same
                self.poll()
                break
            if self.poller is not None:
                self.poller(min(left, POLL_EVERY_S))
            else:
                time.sleep(min(left, POLL_EVERY_S))
            if math.isinf(self._speed):  # changed while waiting
                break
        self.now_s = max(self.now_s, sim_s)
        self._measure()

    def poll(self) -> None:
        if self.poller is not None:
            self.poller(0.0)


class LiveStream:
    """The hooks :func:`~fdm_explorer.evaluation.runner.run_episodes` calls for a live run.

    ``sinks`` receive the samples; ``poller(timeout_s)`` is called while waiting (the
    vehicle's input); ``what`` names what flies, for the sinks' episode messages.
    """

    def __init__(
        self,
        scenario: Scenario,
        sinks: Sequence[SampleSink],
        *,
        speed: float = 1.0,
        poller: Callable[[float], None] | None = None,
        what: str = "",
    ) -> None:
        self.scenario = scenario
        self.sinks = list(sinks)
        self.pacer = Pacer(speed, poller)
        self.sampler = EpisodeSampler(scenario.origin)
        self.what = what
        self.sim: Any = None
        self.episode = -1
        self.boot_s = 0.0  # simulated time of the stream's clock (all episodes)
        self._episode_boot_s = 0.0
        self._next_tick_s = 0.0  # episode time of the next sample

    # the hooks of run_episodes -------------------------------------------------------

    def begin_episode(self, sim: Any, episode: int) -> None:
        """Episode ``episode`` was just reset in ``sim`` (one aircraft)."""
        if self.episode >= 0:  # the gap after the last episode
            self.boot_s += EPISODE_GAP_S
            self.pacer.wait_until(self.boot_s)
        else:  # the first: the clock starts now, whatever the set-up took
            self.pacer.restart(self.boot_s)
        self.sim = sim
        self.episode = episode
        self._episode_boot_s = self.boot_s
        self.sampler.boot_offset_s = self.boot_s
        self.sampler.start(sim, episode)
        for sink in self.sinks:
            sink.begin_episode(episode, self.scenario, self.what)
        self._next_tick_s = 0.0
        self._emit_until(0.0)
        self.pacer.poll()  # input read now (after the sinks' start) counts for the first step

    def after_step(self, sim: Any) -> None:
        """``sim`` has stepped once: show the cycle just flown."""
        self.sampler.advance(sim)
        self._emit_until(self.sampler.time_s)
        if math.isinf(self.pacer.speed):
            self.pacer.poll()

    def end_episode(self, metrics: dict[str, Any]) -> None:
        for sink in self.sinks:
            sink.end_episode(self.episode, metrics)

    # -------------------------------------------------------------------------------

    def _emit_until(self, end_s: float) -> None:
        """Samples at every tick up to episode time ``end_s`` (and at ``end_s`` itself
        when it falls between ticks: the last state of an episode is always shown)."""
        times = []
        while self._next_tick_s <= end_s + 1e-9:
            times.append(self._next_tick_s)
            k = round(self._next_tick_s / TICK_S) + 1
            self._next_tick_s = k * TICK_S
        if not times or times[-1] < end_s - 1e-9:
            times.append(end_s)
        for t in times:
            boot = self._episode_boot_s + t
            self.pacer.wait_until(boot)
            self.boot_s = boot
            s = self.sampler.at(t)
            for sink in self.sinks:
                sink.sample(s)
