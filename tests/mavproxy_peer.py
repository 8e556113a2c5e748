"""MAVProxy, the ground station from PyPI, as a real MAVLink peer in tests.

:class:`GroundStation` runs ``mavproxy.py`` headless on a UDP port it listens on
(``udpin``), with its telemetry log, state and home directory in one folder, and stops it
with SIGTERM. The Makefile installs MAVProxy with ``--no-deps``; where it is not installed
:func:`mavproxy_script` says why, for the test to skip.
"""

from __future__ import annotations

import importlib.util
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

#: MAVProxy's default modules less ``ftp``: parameters then come by the classic
#: PARAM_REQUEST_LIST / PARAM_VALUE protocol. None of these needs a GUI; ``adsb`` needs
#: Pillow (a matplotlib requirement, so installed here).
MODULES = (
    "log,signing,wp,rally,fence,param,relay,tuneopt,arm,mode,calibration,rc,auxopt,"
    "misc,cmdlong,battery,terrain,output,adsb,layout"
)

#: Commands MAVProxy runs once its modules are loaded: no parameter download by MAVLink FTP
#: (its module is not loaded), and every logged packet flushed to the tlog at once.
STARTUP_COMMANDS = "set param_ftp 0;set flushlogs 1"

#: What MAVProxy prints when a module fails to import (a requirement --no-deps left out).
MODULE_FAILED = "Failed to load module"


def mavproxy_script() -> tuple[Path | None, str]:
    """``(path of mavproxy.py, "")`` beside the running interpreter, else ``(None, why)``."""
    script = Path(sys.executable).parent / "mavproxy.py"
    if importlib.util.find_spec("MAVProxy") is None:
        return None, (
            f"MAVProxy is not installed in {sys.prefix} (make test installs it: "
            "pip install --no-deps -c constraints.txt mavproxy)"
        )
    if not script.is_file():
        return None, f"MAVProxy is importable but {script} is missing"
    return script, ""


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing is bound to now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class GroundStation:
    """``mavproxy.py --master udpin:127.0.0.1:PORT`` headless, its files under ``folder``.

    Use as a context manager: it starts on entry and is stopped (SIGTERM, then killed after
    ``stop_timeout_s``) on exit. :attr:`output` is what it printed so far.
    """

    def __init__(
        self,
        script: Path,
        port: int,
        folder: Path,
        stop_timeout_s: float = 10.0,
        modules: str = MODULES,
        commands: str = STARTUP_COMMANDS,
    ):
        self.modules, self.commands = modules, commands
        self.script = script
        self.port = port
        self.folder = Path(folder)
        self.stop_timeout_s = stop_timeout_s
        self.tlog = self.folder / "flight.tlog"
        self.params_file = self.folder / "mav.parm"  # where MAVProxy saves a full fetch
        self._log = self.folder / "mavproxy.out"
        self.proc: subprocess.Popen | None = None
        self.returncode: int | None = None

    def __enter__(self) -> GroundStation:
        self.folder.mkdir(parents=True, exist_ok=True)
        env = dict(os.environ, HOME=str(self.folder), PYTHONUNBUFFERED="1")
        with open(self._log, "wb") as out:
            self.proc = subprocess.Popen(
                [
                    sys.executable,
                    str(self.script),
                    "--master",
                    f"udpin:127.0.0.1:{self.port}",
                    "--non-interactive",
                    "--state-basedir",
                    str(self.folder),
                    "--logfile",
                    self.tlog.name,
                    "--default-modules",
                    self.modules,
                    "--cmd",
                    self.commands,
                ],
                cwd=self.folder,
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
            )
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def output(self) -> str:
        """Everything MAVProxy printed so far (stdout and stderr)."""
        return self._log.read_text(errors="replace") if self._log.exists() else ""

    def wait_for(self, text: str, timeout_s: float) -> bool:
        """Wait until MAVProxy printed ``text`` (True) or ``timeout_s`` passed or it exited
        (False)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.output:
                return True
            if self.proc is not None and self.proc.poll() is not None:
                return text in self.output
            time.sleep(0.05)
        return False

    def stop(self) -> None:
        """SIGTERM (MAVProxy's clean shutdown), killed where it does not exit in time."""
        if self.proc is None or self.returncode is not None:
            return
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=self.stop_timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.returncode = self.proc.returncode

    def tlog_messages(self) -> list:
        """Every message of MAVProxy's telemetry log (what it received from the vehicle and
        sent to it), in order."""
        from fdm_explorer.ground.mavlink import mavutil

        log = mavutil().mavlink_connection(str(self.tlog))
        messages = []
        try:
            while (m := log.recv_match()) is not None:
                if m.get_type() != "BAD_DATA":
                    messages.append(m)
        finally:
            log.close()
        return messages


class FakeVehicle:
    """A minimal MAVLink vehicle (system 1, component 1) for checking the ground station
    alone: at ``rate_hz`` a fixed-wing HEARTBEAT and a GLOBAL_POSITION_INT at
    ``lat_deg``/``lon_deg``; a PARAM_REQUEST_LIST is answered with :attr:`PARAMS`. Runs in
    a thread while used as a context manager."""

    PARAMS = {"FAKE_ONE": 1.5, "FAKE_TWO": -2.0}

    def __init__(self, port: int, lat_deg: float, lon_deg: float, rate_hz: float = 10.0):
        import threading

        self.port, self.lat_deg, self.lon_deg = port, lat_deg, lon_deg
        self.period_s = 1.0 / rate_hz
        self.received: list[str] = []  # types of the messages the ground station sent
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> FakeVehicle:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)

    def _run(self) -> None:
        from fdm_explorer.ground.mavlink import mavutil

        mu = mavutil()
        link = mu.mavlink_connection(
            f"udpout:127.0.0.1:{self.port}", source_system=1, source_component=1
        )
        ml = mu.mavlink
        t0 = time.monotonic()
        next_s = t0
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if now >= next_s:
                    next_s = now + self.period_s
                    link.mav.heartbeat_send(
                        ml.MAV_TYPE_FIXED_WING, ml.MAV_AUTOPILOT_GENERIC, 0, 0, ml.MAV_STATE_ACTIVE
                    )
                    link.mav.global_position_int_send(
                        int((now - t0) * 1e3),
                        round(self.lat_deg * 1e7),
                        round(self.lon_deg * 1e7),
                        1_000_000,
                        1_000_000,
                        0,
                        0,
                        0,
                        9000,
                    )
                m = link.recv_match(blocking=True, timeout=0.02)
                if m is None or m.get_type() == "BAD_DATA":
                    continue
                self.received.append(m.get_type())
                if m.get_type() == "PARAM_REQUEST_LIST":
                    for i, (name, value) in enumerate(self.PARAMS.items()):
                        link.mav.param_value_send(
                            name.encode(), value, ml.MAV_PARAM_TYPE_REAL32, len(self.PARAMS), i
                        )
        finally:
            link.close()
