"""The ``smoke`` preset (``fdm_explorer/sweeps/presets/smoke.toml``) on a local Ray of 2
CPUs (no dashboard, shut down at the end): the results table, the report and its figures;
then the finished sweep run again
trains nothing and writes the same report. ~1.5 min on a busy 2-core machine (Ray's start,
each worker's first import and JIT, the report's bootstraps)."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import pytest

pytest.importorskip("ray")
pytest.importorskip("rliable")
pytest.importorskip("stable_baselines3")

from cli_runner import run_cli  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "fdm_explorer" / "sweeps" / "presets" / "smoke.toml"
TRIALS = ["level1-seed0", "level1-seed1", "level2-seed0", "level2-seed1"]
BASELINES = [
    "baseline-pursuit-speed-level1",
    "baseline-random-level1",
    "baseline-pursuit-speed-level2",
    "baseline-random-level2",
]
PNG = b"\x89PNG\r\n\x1a\n"


def sweep_args(out: Path) -> list[str]:
    return [
        "sweep",
        str(SMOKE),
        "--out-dir",
        str(out),
        "--cpus",
        "2",
        "--no-dashboard",
        "--no-progress",
    ]


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "smoke"
    rc, stdout, stderr = run_cli(sweep_args(out))
    assert rc == 0, stderr
    return {"out": out, "stdout": stdout, "stderr": stderr}


def table(out: Path) -> list[dict[str, str]]:
    with (out / "results.csv").open(newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.slow
def test_every_trial_and_baseline_has_its_row(smoke):
    rows = table(smoke["out"])
    assert [r["trial"] for r in rows] == TRIALS + BASELINES
    assert {r["status"] for r in rows} == {"ok"}
    for r in rows:
        assert r["episodes"] == "8"  # every policy on the same held-out episodes
        assert 0.0 <= float(r["tracking_success_rate"]) <= 1.0
        assert 0.0 <= float(r["capture_rate"]) <= 1.0 and r["mar"] != ""
        assert float(r["wall_s"]) > 0 and r["host"] and r["attempts"] == "1"
    sac = [r for r in rows if r["kind"] == "sac"]
    assert [(r["level"], r["seed"]) for r in sac] == [
        ("1", "0"),
        ("1", "1"),
        ("2", "0"),
        ("2", "1"),
    ]
    assert {r["timesteps"] for r in sac} == {"400"}
    for t in TRIALS:  # a normal run directory each, resumable with train --resume
        rd = smoke["out"] / "trials" / t
        assert (rd / "config.toml").is_file() and (rd / "evaluations.json").is_file()
    assert (smoke["out"] / "sweep.toml").read_text() == SMOKE.read_text()
    assert "8 trained or evaluated now, 0 finished before, 0 failed" in smoke["stdout"]


@pytest.mark.slow
def test_report_intervals_are_ordered_and_figures_valid(smoke):
    import matplotlib.image as mpimg

    report = (smoke["out"] / "report.md").read_text()
    rows = re.findall(
        r"^\| (\S[^|]*) \| (level \d|all) \| (\d+) \| (.+?) \[(.+?), (.+?)\] \| "
        r"(.+?) \[(.+?), (.+?)\] \|$",
        report,
        re.M,
    )
    assert len(rows) == 3 * 9  # 3 metrics x 3 methods x (2 levels + all)
    for r in rows:
        iqm, lo, hi, mean, mlo, mhi = (float(v.rstrip(" %")) for v in r[3:])
        assert lo <= iqm <= hi and mlo <= mean <= mhi, r
    assert "| sac | pursuit-speed | tracking_success_rate | 2 |" in report
    figures = re.findall(r"\]\(([^)]+\.png)\)", report)
    assert sorted(figures) == [
        "curves_level_1.png",
        "curves_level_2.png",
        "profile_capture_rate.png",
        "profile_tracking_success_rate.png",
    ]
    for name in figures:
        path = smoke["out"] / name
        assert path.read_bytes()[:8] == PNG and path.stat().st_size > 10_000
        img = mpimg.imread(path)
        assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 300
    # numbers come from results.csv: SAC's level-1 tracking mean is its two seeds' mean
    sac1 = [
        float(r["tracking_success_rate"])
        for r in table(smoke["out"])
        if r["kind"] == "sac" and r["level"] == "1"
    ]
    line = next(r for r in rows if r[0] == "sac" and r[1] == "level 1")
    assert float(line[6].rstrip(" %")) == pytest.approx(100 * sum(sac1) / 2, abs=0.051)


@pytest.mark.slow
def test_a_finished_sweep_again_trains_nothing_and_writes_the_same_report(smoke):
    out = smoke["out"]
    before = {p: p.stat().st_mtime_ns for p in (out / "trials").rglob("*") if p.is_file()}
    records = {p: p.read_bytes() for p in (out / "records").iterdir()}
    report, csv_text = (out / "report.md").read_bytes(), (out / "results.csv").read_bytes()
    (out / "report.md").unlink()
    rc, stdout, stderr = run_cli(sweep_args(out))
    assert rc == 0, stderr
    assert "0 trained or evaluated now, 8 finished before" in stdout
    assert {p: p.stat().st_mtime_ns for p in (out / "trials").rglob("*") if p.is_file()} == before
    assert {p: p.read_bytes() for p in (out / "records").iterdir()} == records
    assert (out / "results.csv").read_bytes() == csv_text
    assert (out / "report.md").read_bytes() == report
    rc, stdout, _ = run_cli(["report", str(out)])
    assert rc == 0 and (out / "report.md").read_bytes() == report
