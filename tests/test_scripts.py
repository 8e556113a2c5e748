"""The scripts of scripts/ (benchmarks, examples and the pipeline's entry point) start as
files against the installed package: each one's ``--help`` runs (no sys.path edit, no
import of a module that moved)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "scripts").rglob("*.py"))


def test_scripts_are_by_role():
    """Benchmarks in scripts/benchmarks/, examples in scripts/examples/; at the top only
    scripts/make_jsbsim_agent.py (the JSBSim pipeline runs it by that path)."""
    top = {p.name for p in SCRIPTS if p.parent == ROOT / "scripts"}
    assert top == {"make_jsbsim_agent.py"}
    assert {p.parent.name for p in SCRIPTS} == {"scripts", "benchmarks", "examples"}


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: str(p.relative_to(ROOT)))
def test_a_script_starts(path):
    done = subprocess.run(
        [sys.executable, str(path), "--help"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.startswith("usage:"), done.stdout[:200]
