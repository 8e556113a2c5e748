"""``fdm-explorer replay``: a recorded ``.tlog`` streamed again, or turned into Tacview.

The vehicle's telemetry in the log (system 1 component 1: the messages of
:data:`~fdm_explorer.ground.mavlink.messages.STREAM_PERIODS_S` and STATUSTEXT) is sent again,
paced by the log's own timestamps (for a log of ``--tlog``: simulated time, so
``--speed X`` is X times the recorded episode's real time whatever pace it was recorded
at). The replaying vehicle sends its own heartbeat (active during an episode, as told by
the log's "episode N start/end" texts) and answers a ground station as the live one
does: its parameters are those the log holds (PARAM_VALUE, read-only) and ``SIM_SPEED``,
its home the log's HOME_POSITION.

With a Tacview recorder, each GLOBAL_POSITION_INT becomes a
:class:`~fdm_explorer.ground.telemetry.Sample` with the latest ATTITUDE, VFR_HUD and the
target's ADSB_VEHICLE.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fdm_explorer.config import OriginConfig
from fdm_explorer.core.geometry import geodetic_to_map
from fdm_explorer.ground.live import Pacer
from fdm_explorer.ground.mavlink.link import COMPONENT_ID, SYSTEM_ID
from fdm_explorer.ground.mavlink.messages import STREAM_PERIODS_S
from fdm_explorer.ground.mavlink.params import Param, pace_param
from fdm_explorer.ground.mavlink.tlog import read_tlog
from fdm_explorer.ground.telemetry import Sample

#: Message types a replay sends again (the vehicle makes its own heartbeat).
REPLAYED = frozenset(STREAM_PERIODS_S) | {"STATUSTEXT"}
_EPISODE = re.compile(r"episode (\d+) (start|end)\b")


@dataclass
class Recording:
    """What a tlog holds of the vehicle: ``items`` = ``(time_s, message)`` from its start,
    its parameters, home and the messages left out (other senders, other types)."""

    path: Path
    items: list[tuple[float, Any]] = field(default_factory=list)
    params: dict[str, float] = field(default_factory=dict)
    origin: OriginConfig | None = None
    others: int = 0

    @property
    def duration_s(self) -> float:
        return self.items[-1][0] if self.items else 0.0


class Damage:
    """The damage of a tlog seen while it is read: byte runs failing their CRC (skipped
    by pymavlink as ``BAD_DATA``) and stamps going back in time. A cut last frame (a run
    killed mid-write) is none: only a bad run followed by a sound message counts."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.pending: list[int] = []  # offsets of bad runs not yet followed by a message
        self.bad_at: list[int] = []  # offsets of bad runs inside the log
        self.back_at: list[int] = []  # message numbers whose stamp is before the last one
        self.last_us: int | None = None
        self.messages = 0

    def bad(self, offset: int) -> None:
        self.pending.append(offset)

    def stamp(self, ts_us: int) -> None:
        self.bad_at += self.pending
        self.pending.clear()
        if self.last_us is not None and ts_us < self.last_us:
            self.back_at.append(self.messages)
        self.last_us = ts_us if self.last_us is None else max(self.last_us, ts_us)
        self.messages += 1

    def check(self) -> None:
        """A one-line ``ValueError`` naming the damaged span, if any."""
        parts = []
        if self.bad_at:
            parts.append(
                f"{len(self.bad_at)} byte runs failing their CRC between bytes "
                f"{self.bad_at[0]:,} and {self.bad_at[-1]:,}"
            )
        if self.back_at:
            parts.append(
                f"time going back at {len(self.back_at)} messages, between message "
                f"{self.back_at[0]:,} and {self.back_at[-1]:,} of {self.messages:,}"
            )
        if parts:
            raise ValueError(
                f"tlog {str(self.path)!r} is damaged: {' and '.join(parts)}; "
                "nothing replayed (replay a sound copy, or cut the span out)"
            )


def load_recording(path: str | Path) -> Recording:
    """Read a ``.tlog``; one-line ``ValueError`` for a missing file or one without the
    vehicle's telemetry."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(
            f"tlog {str(path)!r} not found (give the .tlog that --tlog wrote or "
            "a ground station recorded)"
        )
    if p.suffix.lower() != ".tlog":
        raise ValueError(
            f"tlog {str(path)!r}: name a .tlog file (MAVLink frames, each after "
            "an 8-byte timestamp)"
        )
    rec = Recording(p)
    t0: float | None = None
    damage = Damage(p)
    try:
        for ts_us, msg in read_tlog(p, on_bad=damage.bad):
            damage.stamp(ts_us)
            kind = msg.get_type()
            if (msg.get_srcSystem(), msg.get_srcComponent()) != (SYSTEM_ID, COMPONENT_ID):
                rec.others += 1
                continue
            if kind == "PARAM_VALUE":
                rec.params[str(msg.param_id)] = float(msg.param_value)
                continue
            if kind == "HOME_POSITION" and rec.origin is None:
                rec.origin = OriginConfig(
                    lat_deg=msg.latitude / 1e7,
                    lon_deg=msg.longitude / 1e7,
                    ground_alt_m=msg.altitude / 1000.0,
                )
            if kind not in REPLAYED:
                rec.others += 1
                continue
            t0 = ts_us if t0 is None else t0
            rec.items.append((max(0.0, (ts_us - t0) * 1e-6), msg))
    except OSError as exc:  # (not a tlog at all: read_tlog's one-line ValueError)
        raise ValueError(f"tlog {str(path)!r} cannot be read ({exc})") from None
    damage.check()  # before anything streams or is written
    if not any(m.get_type() == "GLOBAL_POSITION_INT" for _, m in rec.items):
        raise ValueError(
            f"tlog {str(path)!r} holds no GLOBAL_POSITION_INT from system "
            f"{SYSTEM_ID} component {COMPONENT_ID}: nothing to replay"
        )
    if rec.origin is None:  # no home recorded: the first position's ground point
        first = next(m for _, m in rec.items if m.get_type() == "GLOBAL_POSITION_INT")
        rec.origin = OriginConfig(
            lat_deg=first.lat / 1e7,
            lon_deg=first.lon / 1e7,
            ground_alt_m=(first.alt - first.relative_alt) / 1000.0,
        )
    return rec


def replay_params(rec: Recording, speed: float) -> list[Param]:
    """The replaying vehicle's parameters: the log's, read-only, and ``SIM_SPEED``."""
    params = [
        Param(name, value, True)
        for name, value in sorted(rec.params.items())
        if name not in ("SIM_SPEED", "SIM_PACE")
    ]
    params.append(
        Param(
            "SIM_SPEED",
            0.0 if math.isinf(speed) else float(speed),
            False,
            0.0,
            1e6,
            doc="times real time, 0 = as fast as it goes",
        )
    )
    params.append(pace_param())  # (this replay's pace, not the logged run's)
    return params


class SampleBuilder:
    """GLOBAL_POSITION_INT + the latest ATTITUDE, VFR_HUD and ADSB_VEHICLE -> Samples."""

    def __init__(self, origin: OriginConfig) -> None:
        self.origin = origin
        self.att: Any = None
        self.hud: Any = None
        self.adsb: Any = None
        self.episode = 0
        self.episode_start_s = 0.0

    def feed(self, time_s: float, msg: Any) -> Sample | None:
        kind = msg.get_type()
        if kind == "ATTITUDE":
            self.att = msg
        elif kind == "VFR_HUD":
            self.hud = msg
        elif kind == "ADSB_VEHICLE":
            self.adsb = msg
        elif kind == "GLOBAL_POSITION_INT" and self.adsb is not None:
            return self._sample(time_s, msg)
        return None

    def _sample(self, time_s: float, g: Any) -> Sample:
        lat, lon, alt = g.lat / 1e7, g.lon / 1e7, g.alt / 1000.0
        a = self.adsb
        tlat, tlon, talt = a.lat / 1e7, a.lon / 1e7, a.altitude / 1000.0
        x, y, h = (float(v) for v in geodetic_to_map(lat, lon, alt, self.origin))
        tx, ty, th = (float(v) for v in geodetic_to_map(tlat, tlon, talt, self.origin))
        hdg = math.radians(a.heading / 100.0)
        hv = a.hor_velocity / 100.0
        roll, pitch, yaw = (
            (self.att.roll, self.att.pitch, self.att.yaw % (2 * math.pi))
            if self.att is not None
            else (0.0, 0.0, math.radians(g.hdg / 100.0))
        )
        vel = (g.vx / 100.0, g.vy / 100.0, g.vz / 100.0)
        return Sample(
            episode=self.episode,
            time_s=time_s - self.episode_start_s,
            pos_m=(x, y, h),
            lat_deg=lat,
            lon_deg=lon,
            alt_m=alt,
            height_m=g.relative_alt / 1000.0,
            vel_ned_mps=vel,
            roll_rad=float(roll),
            pitch_rad=float(pitch),
            yaw_rad=float(yaw),
            airspeed_mps=float(self.hud.airspeed) if self.hud is not None else math.hypot(*vel),
            throttle=float(self.hud.throttle) / 100.0 if self.hud is not None else 0.0,
            target_pos_m=(tx, ty, th),
            target_lat_deg=tlat,
            target_lon_deg=tlon,
            target_alt_m=talt,
            target_vel_ned_mps=(hv * math.cos(hdg), hv * math.sin(hdg), -a.ver_velocity / 100.0),
            distance_m=math.dist((x, y, h), (tx, ty, th)),
            boot_s=time_s,
        )


class _RecordedScenario:
    """What a sink's ``begin_episode`` reads of a scenario, as far as a log tells it."""

    class target:  # noqa: N801 (the attribute of a Scenario)
        model = "ADS-B"

    def __init__(self, origin: OriginConfig) -> None:
        self.origin = origin
        self.name = "replay"


def replay(
    rec: Recording, *, vehicle: Any = None, acmi: Any = None, speed: float = 1.0
) -> dict[str, Any]:
    """Stream ``rec`` through ``vehicle`` and/or into ``acmi`` at ``speed``; returns what
    was sent (messages, episodes, simulated and wall seconds)."""
    origin = rec.origin
    if origin is None:
        raise ValueError("the recording has no origin (read it with load_recording)")
    pacer = Pacer(speed, vehicle.poll if vehicle is not None else None)
    if vehicle is not None:
        vehicle.on_speed = lambda v: setattr(pacer, "speed", v)
        pacer.on_pace = vehicle.report_pace
    builder = SampleBuilder(origin) if acmi is not None else None
    episodes: set[int] = set()
    open_episode: int | None = None
    sent = 0
    pacer.restart(0.0)
    import time

    wall0 = time.monotonic()
    for t, msg in rec.items:
        pacer.wait_until(t)
        kind = msg.get_type()
        if kind == "STATUSTEXT" and (m := _EPISODE.match(str(msg.text))):
            n, what = int(m.group(1)), m.group(2)
            if what == "start":
                episodes.add(n)
                open_episode = n
                if builder is not None:
                    builder.episode, builder.episode_start_s = n, t
                    acmi.begin_episode(n, _RecordedScenario(origin), str(msg.text))
            elif open_episode == n:
                open_episode = None
                if acmi is not None:
                    acmi.end_episode(n, {"termination": str(msg.text)})
            if vehicle is not None:
                vehicle.in_episode = what == "start"
        if vehicle is not None:
            vehicle.boot_s = t
            vehicle.send(msg)
            vehicle.poll()
            sent += 1
        if builder is not None and (s := builder.feed(t, msg)) is not None:
            if open_episode is None and not episodes:  # a log without episode texts
                episodes.add(0)
                open_episode = 0
                acmi.begin_episode(0, _RecordedScenario(origin), "replay")
            acmi.sample(s)
    if acmi is not None and open_episode is not None:
        acmi.end_episode(open_episode, {})
    return {
        "messages": sent,
        "episodes": len(episodes),
        "sim_s": rec.duration_s,
        "wall_s": time.monotonic() - wall0,
    }
