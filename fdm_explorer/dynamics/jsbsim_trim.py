"""The fast reset of a JSBSim aircraft: the trim solved by Newton steps from a cached one.

A :class:`TrimCache` keeps, per cell of (speed, height, flight-path angle), JSBSim's full
trim at the cell's node and the Jacobian of the trim residuals there. A reset at any start
in the cell sets the exact start and the node's controls, takes chord-Newton steps on the
full trim's controls until the residuals are within :data:`TOLERANCE`, and gives up after
:data:`MAX_ITERATIONS` (the caller then runs the full trim). Every step is a deterministic
function of the start, whatever the FDM flew before. The method, its tolerance and its
cost are in docs/jsbsim.md (``tests/test_jsbsim_fast_reset.py`` checks the tolerance)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

#: The trim's controls as JSBSim properties (FGTrim tFull's, in its axis order); the first
#: three go through the IC (alpha, beta, phi), the others through the FCS.
IC_CONTROLS = {0: "ic/alpha-rad", 3: "ic/beta-rad", 4: "ic/phi-rad"}
FCS_CONTROLS = {
    1: "fcs/throttle-cmd-norm",
    2: "fcs/pitch-trim-cmd-norm",
    5: "fcs/aileron-cmd-norm",
    6: "fcs/rudder-cmd-norm",
}
#: Where each control's trimmed value is read after a full trim (the IC is not updated).
TRIMMED_VALUES = (
    "aero/alpha-rad",
    "fcs/throttle-cmd-norm",
    "fcs/pitch-trim-cmd-norm",
    "aero/beta-rad",
    "attitude/phi-rad",
    "fcs/aileron-cmd-norm",
    "fcs/rudder-cmd-norm",
)
#: The residuals each control nulls (FGTrim's state of that axis).
RESIDUALS = (
    "accelerations/wdot-ft_sec2",
    "accelerations/udot-ft_sec2",
    "accelerations/qdot-rad_sec2",
    None,  # heading minus ground track [rad]
    "accelerations/vdot-ft_sec2",
    "accelerations/pdot-rad_sec2",
    "accelerations/rdot-rad_sec2",
)
#: JSBSim's trim tolerances of those residuals (FGTrimAxis: 1e-3 for the translational
#: accelerations [ft/s^2] and the heading axis [rad], 1e-4 for the rotational ones
#: [rad/s^2]), over 10 (the heading axis's as JSBSim has it): the fast path stops tighter
#: than the full trim would.
TOLERANCE = np.array([1e-4, 1e-4, 1e-5, 1e-3, 1e-4, 1e-5, 1e-5])
#: The controls the Newton steps move, with the residuals they null: all but beta. JSBSim's
#: trim leaves beta where it starts it (0) when the heading axis is within its tolerance
#: (1e-3 rad), which level flight always is (~5e-5 rad, the track's offset from the heading
#: that the bank needs against Earth's rotation); nulling it too turns the body by that
#: offset and gives another, equally trimmed, lateral solution than the full trim's.
ACTIVE = (0, 1, 2, 4, 5, 6)
#: Chord-Newton steps before the fast path gives up (the full trim runs instead).
MAX_ITERATIONS = 6
#: Model evaluations per residual: the F-16's FCS feeds back the last evaluation's load
#: factor, so one evaluation has not settled it (FGTrimAxis::Run repeats until the state
#: stops changing); with 2 the steps converge in 3 residuals and the trajectories match
#: those of 3 to ~1e-5 m (measured), at two thirds of the cost.
SETTLE_RUNS = 2
#: Finite-difference steps of the Jacobian, per control (rad, throttle and FCS units).
FD_STEPS = np.array([1e-4, 1e-3, 1e-3, 1e-5, 1e-4, 1e-4, 1e-4])
#: Cell sizes of the cache: speed [m/s], height [m], flight-path angle [deg].
CELL = (10.0, 100.0, 1.0)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class TrimEvaluator:
    """The trim residuals of one FDM for a set of controls (IC and FCS set, then
    :data:`SETTLE_RUNS` evaluations with integration suspended and trim status on)."""

    def __init__(self, fdm: Any) -> None:
        self.fdm = fdm
        pm = fdm.get_property_manager()
        self._res = [
            None if p is None else pm.get_node(p, False).get_double_value for p in RESIDUALS
        ]
        self._psi = pm.get_node("attitude/psi-rad", False).get_double_value
        self._track = pm.get_node("flight-path/psi-gt-rad", False).get_double_value

    def set(self, x: np.ndarray) -> None:
        fdm = self.fdm
        for k, prop in IC_CONTROLS.items():
            fdm[prop] = float(x[k])
        for k, prop in FCS_CONTROLS.items():
            fdm[prop] = float(x[k])

    def residuals(self, x: np.ndarray) -> np.ndarray:
        self.set(x)
        fdm = self.fdm
        fdm.set_trim_status(True)
        try:
            for _ in range(SETTLE_RUNS):
                fdm.run_ic()
        finally:
            fdm.set_trim_status(False)
        hmgt = _wrap(self._psi() - self._track())
        return np.array([hmgt if get is None else get() for get in self._res])


def trimmed_controls(fdm: Any) -> np.ndarray:
    """The seven trim controls as a full trim left them."""
    return np.array([float(fdm[p]) for p in TRIMMED_VALUES])


class TrimCache:
    """Per (speed, height, flight-path angle) cell: the node's trim controls and the
    inverse Jacobian of the residuals there. ``node_trim(key)`` fills a cell: it must
    place the FDM at the node by a full trim, and return the controls (or None when that
    trim fails: the cell is then marked, and its starts take the full trim)."""

    def __init__(self) -> None:
        self.cells: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray] | None] = {}
        self.fast = 0  # resets done by the fast path
        self.full = 0  # resets that fell back to the full trim

    @staticmethod
    def key(speed_mps: float, h_m: float, gamma_deg: float) -> tuple[int, int, int]:
        return (round(speed_mps / CELL[0]), round(h_m / CELL[1]), round(gamma_deg / CELL[2]))

    @staticmethod
    def node(key: tuple[int, int, int]) -> tuple[float, float, float]:
        """The (speed [m/s], height [m], flight-path angle [deg]) of a cell's node."""
        return key[0] * CELL[0], key[1] * CELL[1], key[2] * CELL[2]

    def cell(
        self,
        key: tuple[int, int, int],
        node_trim: Callable[[], np.ndarray | None],
        evaluator: TrimEvaluator,
    ) -> tuple[np.ndarray, np.ndarray] | None:
        if key not in self.cells:
            self.cells[key] = self._fill(node_trim, evaluator)
        return self.cells[key]

    @staticmethod
    def _fill(
        node_trim: Callable[[], np.ndarray | None], evaluator: TrimEvaluator
    ) -> tuple[np.ndarray, np.ndarray] | None:
        x0 = node_trim()
        if x0 is None:
            return None
        x0[3] = 0.0  # beta: as the full trim leaves it (ACTIVE)
        r0 = evaluator.residuals(x0)
        act = list(ACTIVE)
        jac = np.empty((len(act), len(act)))
        for j, k in enumerate(act):
            x = x0.copy()
            x[k] += FD_STEPS[k]
            jac[:, j] = (evaluator.residuals(x) - r0)[act] / FD_STEPS[k]
        try:
            return x0, np.linalg.inv(jac)
        except np.linalg.LinAlgError:
            return None

    def solve(self, x0: np.ndarray, inv_jac: np.ndarray, evaluator: TrimEvaluator) -> bool:
        """Chord-Newton from ``x0``; True when the residuals are within :data:`TOLERANCE`
        (the FDM is then left in that trimmed state)."""
        x = x0.copy()
        act = list(ACTIVE)
        for _ in range(MAX_ITERATIONS + 1):
            r = evaluator.residuals(x)
            if not np.all(np.isfinite(r)):
                return False
            if np.all(np.abs(r) <= TOLERANCE):
                return True
            x[act] -= inv_jac @ r[act]
        return False
