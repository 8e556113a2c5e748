"""Fly the UCAV from outside with MAVSDK: pursuit as offboard velocity setpoints.

The MAVSDK variant of ``scripts/examples/offboard_pursuit.py`` (``pip install mavsdk``: the native
binding, v4 or later, asyncio API). It uses what a MAVSDK user has, as against PX4:

- ``telemetry``: ``home()`` (HOME_POSITION), ``position_velocity_ned()`` (the vehicle's
  LOCAL_POSITION_NED: x north, y east, z down about the origin) and ``status_text()``
  (the vehicle's STATUSTEXTs: ``episode N end: ...``);
- ``transponder``: the target (ADSB_VEHICLE, callsign TARGET), turned into the same local
  NED frame about home (:func:`adsb_to_ned`);
- ``action.arm()`` (accepted: the aircraft is armed in flight), then one
  ``offboard.set_velocity_ned()`` and ``offboard.start()`` (DO_SET_MODE to PX4's
  OFFBOARD: accepted while the simulation runs with ``--offboard``);
- then, at :data:`RATE_HZ` of wall clock, ``offboard.set_velocity_ned()`` of pure pursuit
  with lead: the velocity ``v_max`` along the line of sight to where the target will be
  in ``lead`` seconds (the distance over the closing speed, at most :data:`LEAD_MAX_S`).

The vehicle flies a velocity setpoint through its outer loop (``K_v`` times the velocity
error as the acceleration command, within the overload limits; ``docs/ground-tools.md``).
It exits when the vehicle says the last of ``--episodes`` episodes ended, printing the
vehicle's end-of-episode STATUSTEXTs and the closest distance seen.

Usage (start the peer first; it listens where the vehicle streams)::

    python scripts/examples/offboard_pursuit_mavsdk.py --mavlink udpin://127.0.0.1:14551
    fdm-explorer evaluate --offboard --episodes 1 --speed 20 \\
        --mavlink udpout:127.0.0.1:14551
"""

from __future__ import annotations

import argparse
import asyncio
import math
import re
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Setpoint rate [Hz, wall clock]: MAVSDK repeats the last one at 20 Hz too.
RATE_HZ = 20.0
#: Longest lead [s] of the aim point ahead of the target.
LEAD_MAX_S = 8.0
EPISODE_END = re.compile(r"episode (\d+) end\b")


def adsb_to_ned(
    lat_deg: float, lon_deg: float, alt_m: float, home: tuple[float, float, float]
) -> np.ndarray:
    """A WGS-84 position -> the vehicle's local NED [m] about ``home`` ``(lat_deg,
    lon_deg, alt_m)`` (the vehicle's own map frame as NED)."""
    from fdm_explorer.config import OriginConfig
    from fdm_explorer.core.geometry import enu_to_ned, geodetic_to_map

    lat0, lon0, alt0 = home
    x, y, h = geodetic_to_map(
        lat_deg, lon_deg, alt_m, OriginConfig(lat_deg=lat0, lon_deg=lon0, ground_alt_m=alt0)
    )
    return enu_to_ned(np.array([float(x), float(y), float(h)]))


def target_vel_ned(adsb: Any) -> np.ndarray:
    """An ADS-B report's velocity [m/s, NED]: heading and horizontal speed, and up."""
    hdg = math.radians(adsb.heading_deg)
    v = adsb.horizontal_velocity_m_s
    return np.array([v * math.cos(hdg), v * math.sin(hdg), -adsb.vertical_velocity_m_s])


def pursuit_velocity(
    rel_m: np.ndarray, vel_mps: np.ndarray, target_vel_mps: np.ndarray, speed_mps: float
) -> np.ndarray:
    """Lead pursuit [m/s, NED]: ``speed_mps`` toward where the target will be after the
    distance over the closing speed (at most :data:`LEAD_MAX_S`)."""
    dist = float(np.linalg.norm(rel_m))
    if dist == 0.0:
        return vel_mps
    closing = -float((target_vel_mps - vel_mps) @ rel_m) / dist
    lead = LEAD_MAX_S if closing <= 0.0 else min(LEAD_MAX_S, dist / closing)
    aim = rel_m + target_vel_mps * lead
    return aim * (speed_mps / float(np.linalg.norm(aim)))


@dataclass
class Seen:
    """What the peer saw."""

    ends: list[str] = field(default_factory=list)
    setpoints: int = 0
    closest_m: float = math.inf
    offboard_started: bool = False


async def _texts(telemetry: Any, seen: Seen, done: asyncio.Event, episodes: int) -> None:
    async for st in telemetry.subscribe_status_text():
        if EPISODE_END.search(st.text):
            seen.ends.append(st.text)
            if episodes and len(seen.ends) >= episodes:
                done.set()


async def _target(transponder: Any, box: dict[str, Any]) -> None:
    async for adsb in transponder.subscribe_transponder():
        box["adsb"] = adsb


async def fly(url: str, episodes: int, wait_s: float) -> Seen:
    """Connect on ``url``, arm, start offboard and pursue until ``episodes`` ended (0:
    until the vehicle goes silent)."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityNedYaw
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.asyncio.plugins.transponder import TransponderAsync

    seen, done, box = Seen(), asyncio.Event(), {}
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as sdk:
        await sdk.add_any_connection(url)
        system = await sdk.first_autopilot(timeout_s=wait_s)
        if system is None:
            raise ValueError(f"no vehicle on {url} within {wait_s:g} s")
        tel, offboard = TelemetryAsync(system), OffboardAsync(system)
        tasks = [
            asyncio.create_task(_texts(tel, seen, done, episodes)),
            asyncio.create_task(_target(TransponderAsync(system), box)),
        ]
        try:
            speed = await ParamAsync(system).get_param_float("AC_VMAX_MPS")
            home = await _home(tel, wait_s)
            await ActionAsync(system).arm()
            pv = await tel.position_velocity_ned()
            v = pv.velocity
            await offboard.set_velocity_ned(
                VelocityNedYaw(v.north_m_s, v.east_m_s, v.down_m_s, 0.0)
            )
            await offboard.start()
            seen.offboard_started = True
            while not done.is_set() and await system.is_connected():
                await asyncio.sleep(1.0 / RATE_HZ)
                if "adsb" not in box:
                    continue
                adsb = box["adsb"]
                pv = await tel.position_velocity_ned()
                pos = np.array([pv.position.north_m, pv.position.east_m, pv.position.down_m])
                vel = np.array([pv.velocity.north_m_s, pv.velocity.east_m_s, pv.velocity.down_m_s])
                rel = (
                    adsb_to_ned(
                        adsb.latitude_deg, adsb.longitude_deg, adsb.absolute_altitude_m, home
                    )
                    - pos
                )
                seen.closest_m = min(seen.closest_m, float(np.linalg.norm(rel)))
                n, e, d = pursuit_velocity(rel, vel, target_vel_ned(adsb), speed)
                await offboard.set_velocity_ned(VelocityNedYaw(n, e, d, 0.0))
                seen.setpoints += 1
        finally:
            for t in tasks:
                t.cancel()
    return seen


async def _home(tel: Any, wait_s: float) -> tuple[float, float, float]:
    """Home (the map's origin) once the vehicle sent it."""
    end = time.monotonic() + wait_s
    while time.monotonic() < end:
        h = await tel.home()
        if math.isfinite(h.latitude_deg):
            return h.latitude_deg, h.longitude_deg, h.absolute_altitude_m
        await asyncio.sleep(0.1)
    raise ValueError(f"no HOME_POSITION within {wait_s:g} s")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--mavlink",
        default="udpin://127.0.0.1:14551",
        metavar="URL",
        help="MAVSDK connection URL (default: %(default)s)",
    )
    p.add_argument(
        "--episodes",
        type=int,
        default=1,
        help="exit after this many episodes ended (default: %(default)s)",
    )
    p.add_argument(
        "--wait",
        type=float,
        default=60.0,
        metavar="SECONDS",
        help="longest wait for the vehicle (default: %(default)s)",
    )
    args = p.parse_args(argv)
    if args.episodes < 1 or not (math.isfinite(args.wait) and args.wait > 0):
        print("offboard_pursuit_mavsdk: --episodes must be >= 1 and --wait > 0", file=sys.stderr)
        return 2
    try:
        import mavsdk  # noqa: F401
    except ImportError as exc:
        print(f"offboard_pursuit_mavsdk: needs MAVSDK ({exc}): pip install mavsdk", file=sys.stderr)
        return 2
    try:
        seen = asyncio.run(fly(args.mavlink, args.episodes, args.wait))
    except Exception as exc:  # noqa: BLE001 (one line: MAVSDK's errors name the result)
        print(f"offboard_pursuit_mavsdk: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    for text in seen.ends:
        print(text)
    print(f"setpoints sent: {seen.setpoints}; closest distance: {seen.closest_m:.0f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
