"""What the autopilot's fast loop needs of an FDM (:class:`AircraftIO`, which the JSBSim
back end implements) and a stand-in without one (:class:`HeldIO`, for single steps)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol


class AircraftIO(Protocol):
    """What the fast loop (:meth:`~fdm_explorer.dynamics.autopilot.loop.FastLoop.fly`) needs
    of an FDM (the back end implements it).

    ``read()`` returns ``(bank [rad], nz [g], ny [g], sideslip [rad], true airspeed [m/s],
    roll surfaces' lift [g], height above ground [m])``; the roll surfaces' lift is the part
    of nz that the aileron surfaces give by themselves (the F-16's flaperons), 0 if unknown.
    ``setters`` are the ``(aileron, elevator, rudder, throttle, speedbrake)`` command
    setters, JSBSim normalised commands (elevator negative = nose up); ``run()`` advances
    one FDM step; ``min_height_m`` is the ground-contact height [m].
    """

    min_height_m: float
    setters: tuple[Callable[[float], object], ...]

    def read(self) -> tuple[float, float, float, float, float, float, float]: ...

    def run(self) -> object: ...


class HeldIO:
    """An :class:`AircraftIO` without an FDM: fixed measurements, the commands kept."""

    min_height_m = 0.0

    def __init__(self, measurements: tuple[float, float, float, float, float, float, float]):
        self.measurements = measurements
        self.out = [0.0] * 5
        self.setters = tuple(self._setter(k) for k in range(5))

    def _setter(self, k: int) -> Callable[[float], None]:
        def put(x: float) -> None:
            self.out[k] = x

        return put

    def read(self) -> tuple[float, float, float, float, float, float, float]:
        return self.measurements

    def run(self) -> None:
        pass
