"""Tacview flight recordings: episodes written as ACMI 2.2 text (``.acmi``).

:class:`AcmiRecorder` is a :class:`~fdm_explorer.ground.telemetry.SampleSink`: it takes the
samples of :class:`~fdm_explorer.ground.telemetry.EpisodeSampler` and writes a file that
Tacview (and other ACMI readers) replays: per episode the UCAV and the target as objects
(positions relative to the first map origin, decimated to ``rate_hz``), a bookmark at its
start and its outcome at its end. A path ending in ``.zip.acmi`` is written compressed.
:func:`read_acmi` (from :mod:`fdm_explorer.ground.acmi_reader`) parses such files back.
What the file holds is in docs/ground-tools.md ("Tacview")."""

from __future__ import annotations

import io
import math
import zipfile
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

from fdm_explorer import __version__
from fdm_explorer.config import Scenario
from fdm_explorer.core.geometry import MIN_SPEED_FOR_DIRECTION_MPS
from fdm_explorer.files import naming_errors
from fdm_explorer.ground.acmi_reader import FILE_TYPE, AcmiObject, read_acmi
from fdm_explorer.ground.telemetry import Sample, wrap_2pi

__all__ = [
    "ALT_DECIMALS",
    "ANGLE_DECIMALS",
    "EPISODE_GAP_S",
    "FILE_TYPE",
    "FILE_VERSION",
    "LONLAT_DECIMALS",
    "TIME_DECIMALS",
    "AcmiObject",
    "AcmiRecorder",
    "escape_text",
    "outcome_text",
    "read_acmi",
]

#: The format version written.
FILE_VERSION = "2.2"
#: Simulated time between one episode's last frame and the next one's first [s].
EPISODE_GAP_S = 1.0
#: Decimals written: degrees of longitude/latitude (1e-7 deg ~ 1 cm), metres, degrees.
LONLAT_DECIMALS, ALT_DECIMALS, ANGLE_DECIMALS = 7, 2, 2
#: Decimals of the time frames (1 ms).
TIME_DECIMALS = 3
#: A sample this close before the next decimation time is on time [s] (float noise).
_TIME_TOL_S = 1e-6


def _num(value: float, decimals: int) -> str:
    """``value`` with at most ``decimals`` decimals, trailing zeros dropped; empty (Tacview:
    unchanged) for a non-finite value."""
    if not math.isfinite(value):
        return ""
    text = f"{value:.{decimals}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _heading(angle_rad: float) -> str:
    """A heading in degrees ``[0, 360)`` as written (359.999 is written 0, not 360)."""
    text = _num(math.degrees(wrap_2pi(angle_rad)), ANGLE_DECIMALS)
    return "0" if text == "360" else text


def escape_text(text: str) -> str:
    """A text property value as ACMI writes it: commas escaped (``\\,``), line breaks made
    spaces, and a trailing backslash (which would continue the line) followed by a space."""
    out = " ".join(str(text).splitlines()).replace(",", "\\,")
    return out + " " if out.endswith("\\") else out


def _event_text(text: str) -> str:
    """An event's text (its last ``|`` field): pipes would split it, they become ``/``."""
    return escape_text(text.replace("|", "/"))


def _iso_utc(when: datetime) -> str:
    """``when`` as ISO-8601 UTC (``2026-01-02T03:04:05Z``, milliseconds if any)."""
    t = when.astimezone(UTC)
    text = t.strftime("%Y-%m-%dT%H:%M:%S")
    if t.microsecond:
        text += f".{t.microsecond // 1000:03d}"
    return text + "Z"


def outcome_text(episode: int, metrics: dict[str, Any]) -> str:
    """The end-of-episode message from the metrics present (any may be missing)."""
    parts = []
    if "captured" in metrics:
        if metrics["captured"]:
            t = metrics.get("time_to_capture_s")
            parts.append("captured" + (f" at {t:.1f} s" if isinstance(t, (int, float)) else ""))
        else:
            parts.append("not captured")
    if "hold_ratio" in metrics and metrics.get("captured", True):
        parts.append(f"hold ratio {float(metrics['hold_ratio']):.3f}")
    if "tracking_success" in metrics:
        parts.append("tracking success" if metrics["tracking_success"] else "no tracking success")
    if "final_distance_m" in metrics:
        parts.append(f"final distance {float(metrics['final_distance_m']):.0f} m")
    if "mean_reward" in metrics:
        parts.append(f"mean reward {float(metrics['mean_reward']):.3f}")
    head = f"Episode {episode} ended"
    if "termination" in metrics:
        head += f" ({metrics['termination']})"
    return head + (": " + ", ".join(parts) if parts else "")


#: Events marking how an episode ended, by its ``termination`` word.
_END_EVENTS = {"out_of_bounds": "LeftArea", "crashed": "Destroyed"}


@dataclass
class _Episode:
    """The episode being recorded."""

    episode: int
    ucav_id: int
    target_id: int
    offset_s: float  # its start on the file's timeline
    what: str
    target_name: str
    written: int = 0  # samples written
    last_time_s: float = -math.inf  # the last sample received (episode time)
    next_due_s: float = -math.inf  # the next decimation time (episode time; the first
    # sample is always due)
    pending: Sample | None = None  # the last sample received, if not written
    end_s: float = 0.0  # its last frame on the timeline


class AcmiRecorder:
    """Write episodes as a Tacview ACMI 2.2 text recording at ``path``.

    ``title``: the recording's title; ``aircraft``: the UCAV's name, which Tacview uses to
    pick its 3-D model; ``rate_hz``: the frames per second of simulated time kept;
    ``reference_time``: the timeline's zero (a timezone-aware datetime, default: now).
    ``author``: written as the ``Author`` property if given.

    The file is created (or truncated) on construction: an unwritable ``path`` raises a
    one-line ``ValueError`` naming it. Call :meth:`close` (or use ``with``); an episode
    still open then is ended (its objects removed) with an "interrupted" message.
    Misuse (a sample outside an episode, out of time order) is a one-line ``ValueError``.
    A non-finite value of a sample is written as an empty field (Tacview: unchanged).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        title: str = "fdm-explorer tracking episodes",
        aircraft: str = "F-16C",
        rate_hz: float = 10.0,
        reference_time: datetime | None = None,
        author: str | None = None,
    ) -> None:
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(
                f"ACMI rate_hz = {rate_hz!r}: must be a finite number > 0 "
                "(frames per second of simulated time)"
            )
        if reference_time is None:
            reference_time = datetime.now(UTC).replace(microsecond=0)
        elif not isinstance(reference_time, datetime) or reference_time.utcoffset() is None:
            raise ValueError(
                f"ACMI reference_time = {reference_time!r}: must be a "
                "timezone-aware datetime (e.g. tzinfo=datetime.UTC)"
            )
        self.path = Path(path)
        self.aircraft = str(aircraft)
        self.rate_hz = float(rate_hz)
        self.reference_time = reference_time
        self._zip: zipfile.ZipFile | None = None
        self._file = self._open(self.path)
        self._closed = False
        self._reference: tuple[int, int] | None = None  # (lon, lat) [deg]
        self._frame: str | None = None  # the last time frame written
        self._frame_s = -math.inf
        self._next_id = 1
        self._end_s: float | None = None  # the last episode's end
        self._ep: _Episode | None = None
        self.episodes = 0
        self._line(f"FileType={FILE_TYPE}")
        self._line(f"FileVersion={FILE_VERSION}")
        self._global("ReferenceTime", _iso_utc(reference_time))
        self._global("RecordingTime", _iso_utc(datetime.now(UTC).replace(microsecond=0)))
        self._global("Title", escape_text(title))
        self._global("DataSource", "fdm-explorer")
        self._global("DataRecorder", f"fdm-explorer {__version__}")
        if author is not None:
            self._global("Author", escape_text(author))

    def _open(self, path: Path) -> IO[str]:
        try:
            if path.name.lower().endswith(".zip.acmi"):
                self._zip = zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED)
                member = path.name[: -len(".zip.acmi")] + ".txt.acmi"
                return io.TextIOWrapper(self._zip.open(member, "w"), encoding="utf-8", newline="\n")
            return open(path, "w", encoding="utf-8", newline="\n")  # noqa: SIM115 (close())
        except OSError as exc:
            if self._zip is not None:
                self._zip.close()
            reason = exc.strerror or type(exc).__name__
            raise ValueError(f"cannot write the ACMI recording {str(path)!r}: {reason}") from None

    # ------------------------------------------------------------ writing

    def _line(self, text: str) -> None:
        if self._closed:
            raise ValueError(f"ACMI recording {str(self.path)!r} is closed")
        with naming_errors(self.path):  # a full disk names the recording
            self._file.write(text + "\n")

    def _global(self, name: str, value: str) -> None:
        self._line(f"0,{name}={value}")

    def _time(self, t_s: float) -> None:
        """Start the time frame of ``t_s`` [s] on the timeline (none if it is the last)."""
        text = _num(t_s, TIME_DECIMALS)
        if text != self._frame and t_s > self._frame_s:
            self._line(f"#{text}")
            self._frame, self._frame_s = text, t_s

    def _lonlat(self, lon_deg: float, lat_deg: float) -> tuple[str, str]:
        ref_lon, ref_lat = self._reference or (0, 0)
        return (_num(lon_deg - ref_lon, LONLAT_DECIMALS), _num(lat_deg - ref_lat, LONLAT_DECIMALS))

    def _write(self, ep: _Episode, s: Sample) -> None:
        """One sample as a frame of both objects."""
        t = ep.offset_s + s.time_s
        self._time(t)
        ep.end_s = self._frame_s
        first = ep.written == 0
        lon, lat = self._lonlat(s.lon_deg, s.lat_deg)
        roll = math.degrees(math.remainder(s.roll_rad, 2.0 * math.pi))
        att = (
            f"{_num(roll, ANGLE_DECIMALS)}|{_num(math.degrees(s.pitch_rad), ANGLE_DECIMALS)}"
            f"|{_heading(s.yaw_rad)}"
        )
        u = (
            f"{ep.ucav_id:x},T={lon}|{lat}|{_num(s.alt_m, ALT_DECIMALS)}|{att}"
            f",TAS={_num(s.airspeed_mps, ALT_DECIMALS)},Throttle={_num(s.throttle, 3)}"
        )
        if first:
            u += (
                f",Name={escape_text(self.aircraft)},Type=Air+FixedWing"
                f",CallSign=UCAV {ep.episode},Pilot={escape_text(ep.what)}"
                f",Group=Episode {ep.episode},Color=Blue,Coalition=Allies"
            )
        self._line(u)
        lon, lat = self._lonlat(s.target_lon_deg, s.target_lat_deg)
        tg = f"{ep.target_id:x},T={lon}|{lat}|{_num(s.target_alt_m, ALT_DECIMALS)}"
        vn, ve, vd = s.target_vel_ned_mps
        horiz = math.hypot(vn, ve)
        if math.hypot(horiz, vd) > MIN_SPEED_FOR_DIRECTION_MPS:
            pitch = math.degrees(math.atan2(-vd, horiz))
            tg += (
                f"|0|{_num(pitch, ANGLE_DECIMALS)}|{_heading(s.target_course_rad)}"
                if horiz > MIN_SPEED_FOR_DIRECTION_MPS
                else f"|0|{_num(pitch, ANGLE_DECIMALS)}|"
            )
        if first:
            tg += (
                f",Name={escape_text(ep.target_name)},Type=Air+FixedWing"
                f",CallSign=Target {ep.episode},Group=Episode {ep.episode}"
                f",Color=Red,Coalition=Enemies"
            )
        self._line(tg)
        ep.written += 1

    # ------------------------------------------------------------ the sink

    def begin_episode(self, episode: int, scenario: Scenario, what: str) -> None:
        """Episode ``episode`` of ``scenario`` starts, flown by ``what`` (policy, back end)."""
        if self._ep is not None:
            raise ValueError(
                f"ACMI: episode {episode} begins while episode "
                f"{self._ep.episode} has not ended (call end_episode first)"
            )
        if self._reference is None:
            origin = scenario.origin
            self._reference = (round(origin.lon_deg), round(origin.lat_deg))
            self._line(
                f"0,ReferenceLongitude={self._reference[0]},ReferenceLatitude={self._reference[1]}"
            )
        offset = 0.0 if self._end_s is None else self._end_s + EPISODE_GAP_S
        ucav_id, target_id = self._next_id, self._next_id + 1
        self._next_id += 2
        self._ep = _Episode(
            int(episode),
            ucav_id,
            target_id,
            offset,
            str(what),
            f"Target ({scenario.target.model})",
            end_s=offset,
        )
        self._time(offset)
        self._global("Event", "Bookmark|" + _event_text(f"Episode {episode}: {what}"))

    def sample(self, s: Sample) -> None:
        """The state at ``s.time_s``: written when due at ``rate_hz`` (or the first)."""
        ep = self._ep
        if ep is None or s.episode != ep.episode:
            now = "no episode" if ep is None else f"episode {ep.episode}"
            raise ValueError(
                f"ACMI: a sample of episode {s.episode} while {now} is "
                "being recorded (begin_episode first)"
            )
        if not s.time_s >= ep.last_time_s:
            raise ValueError(
                f"ACMI: sample at {s.time_s!r} s of episode {ep.episode} comes "
                f"after one at {ep.last_time_s:g} s (samples must be in time "
                "order)"
            )
        ep.last_time_s = s.time_s
        if s.time_s < ep.next_due_s - _TIME_TOL_S:
            ep.pending = s
            return
        self._write(ep, s)
        ep.pending = None
        period = 1.0 / self.rate_hz
        ep.next_due_s = (math.floor(s.time_s / period + _TIME_TOL_S) + 1) * period

    def end_episode(self, episode: int, metrics: dict[str, Any]) -> None:
        """Episode ``episode`` ended with ``metrics``: its last sample, the outcome message,
        the objects removed."""
        ep = self._ep
        if ep is None or episode != ep.episode:
            now = "no episode" if ep is None else f"episode {ep.episode}"
            raise ValueError(f"ACMI: end of episode {episode} while {now} is being recorded")
        self._finish(ep, outcome_text(episode, metrics), metrics.get("termination"))

    def _finish(self, ep: _Episode, message: str, termination: Any) -> None:
        if ep.pending is not None:
            self._write(ep, ep.pending)
        self._time(ep.end_s)
        event = _END_EVENTS.get(termination) if isinstance(termination, str) else None
        if event is not None and ep.written:
            self._global("Event", f"{event}|{ep.ucav_id:x}|")
        self._global("Event", f"Message|{ep.ucav_id:x}|{_event_text(message)}")
        if ep.written:
            self._line(f"-{ep.ucav_id:x}")
            self._line(f"-{ep.target_id:x}")
        self._end_s = ep.end_s
        self._ep = None
        self.episodes += 1
        with naming_errors(self.path):
            self._file.flush()

    def close(self) -> None:
        """End an episode still open ("interrupted") and close the file."""
        if self._closed:
            return
        try:
            if self._ep is not None:
                self._finish(self._ep, f"Episode {self._ep.episode} interrupted", None)
        finally:
            self._closed = True
            with naming_errors(self.path):
                try:
                    self._file.close()
                finally:
                    if self._zip is not None:
                        self._zip.close()

    def __enter__(self) -> AcmiRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
