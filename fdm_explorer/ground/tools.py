"""The ground tools of one command: MAVLink vehicle, Tacview recording, pacing, offboard.

:class:`GroundTools` is what ``--mavlink``, ``--tlog``, ``--signing-key``,
``--offboard``, ``--acmi`` and ``--speed`` build for ``demo`` and ``evaluate``: a
:class:`~fdm_explorer.ground.live.LiveStream` whose sinks are the MAVLink
:class:`~fdm_explorer.ground.mavlink.vehicle.Vehicle` and the Tacview
:class:`~fdm_explorer.ground.acmi.AcmiRecorder`, paced at ``speed`` (default real time with
``--mavlink``, as fast as it goes for a Tacview recording alone).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from fdm_explorer.config import AircraftProfile, Scenario
from fdm_explorer.ground.live import LiveStream, check_speed


class OffboardPolicy:
    """The policy of an offboard run: the MAVLink peer's latest acceleration setpoint
    (:meth:`~fdm_explorer.ground.mavlink.vehicle.Vehicle.offboard_action`)."""

    name = "offboard"
    obs_size = None  # reads no observation

    def __init__(self, vehicle: Any, stream: LiveStream) -> None:
        self.vehicle = vehicle
        self.stream = stream

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.vehicle.offboard_action(self.stream.sim)


class GroundTools:
    """Build the ground tools asked for; :attr:`stream` is None when none is.

    Args:
        mavlink: connection string of the vehicle (None: no MAVLink).
        tlog: ``.tlog`` path (needs ``mavlink``).
        signing_key: path of the key file, 64 hex digits (needs ``mavlink``).
        offboard: fly the peer's setpoints (needs ``mavlink``).
        acmi: Tacview recording path.
        speed: times real time, ``math.inf`` for as fast as it goes; None: 1 with
            ``mavlink``, else ``inf``.
        what: what flies, in words (episode messages).
        replay_of: a :class:`~fdm_explorer.ground.mavlink.replay.Recording` (``fdm-explorer
            replay``; scenario and profile None): the vehicle takes the log's parameters
            and home, and no stream is built (the replay paces itself at :attr:`pace`).
        title: the Tacview recording's title.
    """

    def __init__(
        self,
        scenario: Scenario | None,
        profile: AircraftProfile | None,
        dynamics: str,
        *,
        mavlink: str | None = None,
        tlog: str | Path | None = None,
        signing_key: str | Path | None = None,
        offboard: bool = False,
        offboard_timeout_s: float | None = None,
        acmi: str | Path | None = None,
        speed: float | str | None = None,
        what: str = "",
        on_log: Callable[[str], None] | None = None,
        replay_of: Any = None,
        title: str | None = None,
    ) -> None:
        self.check_flags(mavlink, tlog, signing_key, offboard, offboard_timeout_s)
        pace = (1.0 if mavlink is not None else math.inf) if speed is None else check_speed(speed)
        self.pace = pace
        self.vehicle: Any = None
        self.acmi: Any = None
        self.stream: LiveStream | None = None
        if mavlink is None and acmi is None:
            if speed is not None:
                raise ValueError("--speed paces a live run: give --mavlink URL or --acmi PATH")
            return
        from fdm_explorer.ground.mavlink.vehicle import OFFBOARD_TIMEOUT_S, Vehicle, check_url

        timeout = OFFBOARD_TIMEOUT_S if offboard_timeout_s is None else offboard_timeout_s
        if not (math.isfinite(timeout) and 0.05 <= timeout <= 3600.0):
            raise ValueError(
                f"--offboard-timeout {timeout!r} must be a number of seconds in [0.05, 3600]"
            )
        key = None
        if mavlink is not None:
            check_url(mavlink)
            if signing_key is not None:
                from fdm_explorer.ground.mavlink.signing import load_signing_key

                key = load_signing_key(signing_key)
        recorded: dict[str, Any] = {}
        if replay_of is not None:  # a log's parameters and home stand for the scenario's
            from fdm_explorer.ground.mavlink.replay import replay_params

            recorded = {"params": replay_params(replay_of, pace), "origin": replay_of.origin}
        try:  # everything is checked: open them
            if mavlink is not None:
                self.vehicle = Vehicle(
                    mavlink,
                    scenario,
                    profile,
                    dynamics,
                    tlog=tlog,
                    signing_key=key,
                    offboard=offboard,
                    speed=pace,
                    offboard_timeout_s=timeout,
                    on_log=on_log,
                    **recorded,
                )
            if acmi is not None:
                from fdm_explorer.ground.acmi import AcmiRecorder

                name = scenario.name if scenario is not None else "replay"
                self.acmi = AcmiRecorder(acmi, title=title or f"fdm-explorer {name}")
        except BaseException:
            self.close()
            raise
        if scenario is None:  # a replay paces itself (fdm_explorer.ground.mavlink.replay)
            return
        sinks = [s for s in (self.vehicle, self.acmi) if s is not None]
        self.stream = LiveStream(
            scenario,
            sinks,
            speed=pace,
            what=what,
            poller=self.vehicle.poll if self.vehicle else None,
        )
        if self.vehicle is not None:
            self.vehicle.on_speed = self._set_speed
            self.stream.pacer.on_pace = self.vehicle.report_pace

    @staticmethod
    def check_flags(
        mavlink: str | None,
        tlog: Any = None,
        signing_key: Any = None,
        offboard: bool = False,
        offboard_timeout_s: float | None = None,
    ) -> None:
        """One-line ``ValueError`` for an option without the one it needs."""
        for flag, value in (
            ("--tlog", tlog),
            ("--signing-key", signing_key),
            ("--offboard", offboard or None),
        ):
            if value is not None and mavlink is None:
                raise ValueError(f"{flag} needs --mavlink URL (the link it belongs to)")
        if offboard_timeout_s is not None and not offboard:
            raise ValueError("--offboard-timeout needs --offboard")

    def _set_speed(self, value: float) -> None:
        assert self.stream is not None
        self.stream.pacer.speed = value

    def policy(self) -> OffboardPolicy:
        """The offboard policy (``offboard`` runs)."""
        assert self.vehicle is not None and self.stream is not None
        return OffboardPolicy(self.vehicle, self.stream)

    def set_what(self, what: str) -> None:
        if self.stream is not None:
            self.stream.what = what

    def summary(self) -> list[str]:
        out = []
        if (
            self.stream is not None
            and (pace := self.stream.pacer.meter.summary(self.stream.pacer.speed)) is not None
        ):
            out.append(pace)  # (the pace flown, against the one requested)
        if self.vehicle is not None:
            out.append(f"mavlink: {self.vehicle.summary()}")
            if self.vehicle.tlog is not None:
                out.append(f"tlog: {self.vehicle.tlog.path} ({self.vehicle.tlog.frames} frames)")
        if self.acmi is not None:
            out.append(f"tacview recording: {self.acmi.path}")
        return out

    def close(self) -> None:
        try:
            if self.vehicle is not None:
                self.vehicle.close()
        finally:
            if self.acmi is not None:
                self.acmi.close()

    def __enter__(self) -> GroundTools:
        return self

    def __exit__(self, kind: type[BaseException] | None, *exc: object) -> None:
        self.close()
        if kind is not None and issubclass(kind, Exception):  # a failure, not Ctrl-C
            self.remove_partial()

    def remove_partial(self) -> None:
        """Remove the recordings (``--acmi``, ``--tlog``) of a run that failed: a partial
        file is not left to pass for a whole one (a FIFO or a device is left alone)."""
        from fdm_explorer.files import output_kind

        tlog = getattr(self.vehicle, "tlog", None) if self.vehicle is not None else None
        for out in (tlog, self.acmi):
            path = getattr(out, "path", None)
            if path is not None and output_kind(path) == "file":
                Path(path).unlink(missing_ok=True)
