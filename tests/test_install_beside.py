"""constraints.txt pins only what can change a number, so that the project installs beside
the clients its users bring: the RL Zoo, MAVSDK and Ray's [default] extra. Each check asks
pip to resolve, from scratch (``--ignore-installed``), without installing anything; it
needs the package index and is skipped, saying so, where pip cannot reach it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: What pip prints when it cannot reach an index (then the check cannot be made here).
OFFLINE = (
    "NewConnectionError",
    "Max retries exceeded",
    "Temporary failure in name resolution",
    "Network is unreachable",
    "Could not fetch URL",
    "No matching distribution found for rl-zoo3",
    "connection broken",
)


def resolve(*requirements: str) -> subprocess.CompletedProcess:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--dry-run",
            "--ignore-installed",
            "--disable-pip-version-check",
            "-c",
            str(ROOT / "constraints.txt"),
            *requirements,
        ],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=ROOT,
    )
    if out.returncode != 0 and any(s in out.stdout + out.stderr for s in OFFLINE):
        pytest.skip(
            "pip cannot reach the package index here: "
            + next(s for s in OFFLINE if s in out.stdout + out.stderr)
        )
    return out


def test_constraints_pin_only_what_can_change_a_number():
    """No pin of a package the project neither imports nor runs (python-dateutil 4, which
    blocked the Zoo's pytablewriter, was one)."""
    pins = [
        ln.split("==")[0].lower().replace("_", "-")
        for ln in (ROOT / "constraints.txt").read_text().splitlines()
        if ln.strip() and not ln.startswith("#")
    ]
    assert "torch" in pins and "numpy" in pins and "stable-baselines3" in pins
    assert "python-dateutil" not in pins and "pillow" not in pins
    assert len(pins) == len(set(pins))


#: What users install beside the project (one resolve for all: ~70 s here, against ~180 s
#: for one resolve each, and the stronger claim).
BESIDE = ("rl-zoo3==2.9.2", "mavsdk", "ray[default]")


@pytest.mark.slow
def test_the_project_resolves_beside_the_zoo_mavsdk_and_ray_default():
    """``pip install --dry-run -c constraints.txt`` of the project with its extras (what a
    fresh clone installs) and every package of :data:`BESIDE`, in one resolve."""
    out = resolve(".[test,rl,mavlink,sweep,video]", *BESIDE)
    assert out.returncode == 0, (out.stdout + out.stderr)[-3000:]
    assert "Would install" in out.stdout
