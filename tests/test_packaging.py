"""A wheel of the checkout carries what an installed package needs: every subpackage, the
scenarios, the shipped hyper-parameter sets, the aircraft profiles and the shipped agents
(they are folders of data, not packages, and a hand-kept list would forget one)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_a_wheel_carries_every_package_and_data_file(tmp_path):
    pytest.importorskip("setuptools")
    src = tmp_path / "src"  # a copy: the build writes build/ and *.egg-info beside setup.py
    shutil.copytree(
        ROOT,
        src,
        ignore=shutil.ignore_patterns(
            ".git", ".venv", "runs", "out", "build", "*.egg-info", "__pycache__", ".*_cache"
        ),
    )
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "--wheel-dir",
            str(tmp_path),
            str(src),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    (wheel,) = tmp_path.glob("fdm_explorer-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    want = {
        f"fdm_explorer/{p.relative_to(ROOT / 'fdm_explorer').as_posix()}"
        for p in (ROOT / "fdm_explorer").rglob("*")
        if p.suffix in (".py", ".toml", ".yml") and "__pycache__" not in p.parts
    }
    want |= {
        f"fdm_explorer/aircraft/{p.name}"
        for p in (ROOT / "aircraft").iterdir()
        if p.suffix in (".toml", ".xml")
    }
    want |= {
        f"fdm_explorer/data/agents/{p.name}"
        for p in (ROOT / "data" / "agents").iterdir()
        if p.suffix in (".zip", ".json", ".md")
    }
    assert "fdm_explorer/scenarios/explorer-f16.toml" in want
    assert "fdm_explorer/learning/hyperparams/zoo-sac.yml" in want  # the RL Zoo's
    assert not want - names, sorted(want - names)[:10]
    assert not [n for n in names if "__pycache__" in n]
