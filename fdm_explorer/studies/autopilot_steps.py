"""Step responses of the JSBSim F-16 acceleration autopilot: bank angle, load factor, speed.

Flies the F-16 profile (``aircraft/f16.toml``) trimmed at 3000 m and 250 m/s, sets the
autopilot's targets directly (no acceleration command) and prints, for each loop, the
10-90 % rise time, the overshoot (percent of the step) and the 5 % settling time, with
the target each must meet (PASS/FAIL: :data:`TARGETS`; why those, docs/jsbsim.md).

Usage::

    python -m fdm_explorer.studies.autopilot_steps [--plot FILE] [--gain key=value ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from fdm_explorer.config import OriginConfig, load_aircraft
from fdm_explorer.dynamics.jsbsim_backend import JsbsimDynamics

START_HEIGHT_M = 3000.0
START_SPEED_MPS = 250.0
SAMPLE_FDM_STEPS = 2  # one sample every 2 FDM steps (60 Hz at 120 Hz)
SETTLE_BEFORE_S = 1.0  # level flight before each step
SETTLING_BAND = 0.05  # settling band: 5 % of the step


@dataclass(frozen=True)
class StepTarget:
    name: str
    rise_max_s: float
    overshoot_max_pct: float
    settling_max_s: float


TARGETS = {
    "bank": StepTarget("bank 0->60 deg", 0.8, 10.0, 2.0),
    "nz": StepTarget("nz 1->4 g", 1.0, 10.0, 2.0),
    "speed": StepTarget("speed +10 m/s", 4.0, 20.0, 8.0),
}
BANK_STEP_RAD = math.radians(60.0)
NZ_STEP_TO_G = 4.0
SPEED_STEP_MPS = 10.0
DURATION_S = {"bank": 5.0, "nz": 4.0, "speed": 12.0}


@dataclass(frozen=True)
class StepMetrics:
    rise_s: float
    overshoot_pct: float
    settling_s: float


def step_metrics(t: np.ndarray, y: np.ndarray, y0: float, y1: float) -> StepMetrics:
    """Rise (10-90 %), overshoot [% of step], 5 % settling time of ``y(t)``; step at t=0."""
    frac = (y - y0) / (y1 - y0)
    above10 = np.flatnonzero(frac >= 0.1)
    above90 = np.flatnonzero(frac >= 0.9)
    rise = (t[above90[0]] - t[above10[0]]) if above10.size and above90.size else math.inf
    overshoot = max(0.0, float(frac.max()) - 1.0) * 100.0
    outside = np.flatnonzero(np.abs(frac - 1.0) > SETTLING_BAND)
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == t.size - 1:
        settling = math.inf
    else:
        settling = float(t[outside[-1] + 1])
    return StepMetrics(float(rise), overshoot, settling)


def make_dynamics(gain_overrides: dict[str, float]) -> JsbsimDynamics:
    profile = load_aircraft("f16")
    if gain_overrides:
        profile = dataclasses.replace(profile, autopilot={**profile.autopilot, **gain_overrides})
    assert profile.jsbsim is not None
    tau_s = SAMPLE_FDM_STEPS / profile.jsbsim.fdm_rate_hz
    return JsbsimDynamics(1, tau_s, profile, OriginConfig())


def fly(dyn: JsbsimDynamics, kind: str) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Run one step response; returns (t [s] from the step, y, y0, y1)."""
    dyn.reset(np.array([[0.0, 0.0, START_HEIGHT_M]]), np.array([[START_SPEED_MPS, 0.0, 0.0]]))
    ap = dyn.autopilots[0]
    for _ in range(round(SETTLE_BEFORE_S / dyn.tau_s)):
        dyn.step_hold_targets()
    if kind == "bank":
        read = lambda: dyn.property_value(0, "attitude/phi-rad")  # noqa: E731
        y0, y1 = read(), BANK_STEP_RAD
        ap.bank_target_rad = y1
        ap.nz_target_g = 1.0 / math.cos(y1)
    elif kind == "nz":
        read = lambda: dyn.property_value(0, "accelerations/Nz")  # noqa: E731
        y0, y1 = 1.0, NZ_STEP_TO_G
        ap.nz_target_g = y1
    else:
        read = lambda: float(np.linalg.norm(dyn.vel_mps[0]))  # noqa: E731
        y0 = read()
        y1 = y0 + SPEED_STEP_MPS
        ap.speed_ref_mps = y1
        ap.speed_rate_mps2 = 0.0
    n = round(DURATION_S[kind] / dyn.tau_s)
    t = np.empty(n + 1)
    y = np.empty(n + 1)
    t[0], y[0] = 0.0, read()
    for k in range(1, n + 1):
        dyn.step_hold_targets()
        t[k], y[k] = k * dyn.tau_s, read()
    return t, y, y0, y1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plot", metavar="FILE", help="save the three responses to FILE")
    parser.add_argument(
        "--gain",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override an autopilot gain of the f16 profile",
    )
    args = parser.parse_args(argv)
    overrides = {k: float(v) for k, v in (g.split("=", 1) for g in args.gain)}
    dyn = make_dynamics(overrides)
    results = {}
    all_ok = True
    for kind, target in TARGETS.items():
        t, y, y0, y1 = fly(dyn, kind)
        m = step_metrics(t, y, y0, y1)
        results[kind] = (t, y, y0, y1)
        ok = (
            m.rise_s <= target.rise_max_s
            and m.overshoot_pct <= target.overshoot_max_pct
            and m.settling_s <= target.settling_max_s
        )
        all_ok &= ok
        print(
            f"{target.name:16s} rise {m.rise_s:5.2f} s (<= {target.rise_max_s:.1f})  "
            f"overshoot {m.overshoot_pct:5.1f} % (<= {target.overshoot_max_pct:.0f})  "
            f"settling {m.settling_s:5.2f} s (<= {target.settling_max_s:.1f})  "
            f"{'PASS' if ok else 'FAIL'}"
        )
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(3, 1, figsize=(7, 8))
        units = {
            "bank": ("bank [deg]", math.degrees(1.0)),
            "nz": ("nz [g]", 1.0),
            "speed": ("speed [m/s]", 1.0),
        }
        for ax, (kind, (t, y, _, y1)) in zip(axes, results.items(), strict=True):
            label, scale = units[kind]
            ax.plot(t, y * scale, label="achieved")
            ax.axhline(y1 * scale, color="k", ls="--", lw=0.8, label="target")
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
        axes[0].legend()
        axes[-1].set_xlabel("time since step [s]")
        fig.tight_layout()
        fig.savefig(args.plot)
        print(f"plot written to {args.plot}")
    return 0 if all_ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
