"""Dynamics back ends: ``kinematic`` (the paper's point mass) and ``jsbsim`` (6-DoF F-16)."""

from __future__ import annotations

from fdm_explorer.config import AircraftProfile, Scenario
from fdm_explorer.dynamics.base import TERMINATION_WORDS, Dynamics, Status
from fdm_explorer.dynamics.kinematic import KinematicDynamics

__all__ = ["Dynamics", "KinematicDynamics", "Status", "TERMINATION_WORDS", "make_dynamics"]


def make_dynamics(name: str, n: int, scenario: Scenario, profile: AircraftProfile) -> Dynamics:
    """Build back end ``name`` for ``n`` UCAVs of ``profile`` in ``scenario``."""
    tau = scenario.episode.cycle_s
    if name == "kinematic":
        return KinematicDynamics(
            n,
            tau,
            v_max_mps=profile.v_max_mps,
            v_min_mps=profile.v_min_mps,
            map_cfg=scenario.map,
            clip=scenario.map.boundary == "clip",
            envelope=profile.envelope,
        )
    if name == "jsbsim":
        from fdm_explorer.dynamics.jsbsim_backend import JsbsimDynamics

        m = scenario.map  # random starts are drawn in the spawn band (TrackingSim)
        band = (m.h_min_m + m.spawn_margin_m, m.h_max_m - m.spawn_margin_m)
        return JsbsimDynamics(n, tau, profile, scenario.origin, start_heights_m=band)
    raise ValueError(f"unknown dynamics {name!r} (available: kinematic, jsbsim)")
