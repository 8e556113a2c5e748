"""The names the shipping scripts (scripts/make_agents.py, scripts/make_jsbsim_agent.py)
import from here, kept while those scripts are frozen. The pieces themselves live below
both experiments and sweeps: the seed rules, checks and held-out evaluation in
:mod:`fdm_explorer.protocol`, the run record in :mod:`fdm_explorer.files`, the statistics
and formats in :mod:`fdm_explorer.reports.summary`. New code imports them from there."""

from __future__ import annotations

from fdm_explorer.files import now_iso
from fdm_explorer.protocol import EvalSpec, evaluate_spec
from fdm_explorer.reports.summary import termination_share

__all__ = ["EvalSpec", "evaluate_spec", "now_iso", "termination_share"]
