"""compare-dynamics: same policies and initial states through both back ends."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fdm_explorer.cli import main
from fdm_explorer.evaluation.compare import BACKENDS, accel_error_rms, compare_dynamics, divergence
from fdm_explorer.evaluation.runner import Trajectory


@pytest.fixture(scope="module")
def result() -> dict:
    return compare_dynamics(["pursuit"], level=3, episodes=2, seed=3)


def test_both_backends_reported_with_the_same_starts(result: dict) -> None:
    per = result["policies"]["pursuit"]
    for dyn in BACKENDS:
        r = per[dyn]
        assert 0.0 <= r["capture_rate"] <= 1.0
        assert set(r["accel_error_rms_mps2"]) == {"lateral", "tangential", "normal"}
        assert sum(r["terminations"].values()) == 2
    ex = per["example"]
    # same initial state: the first recorded positions are one cycle apart at most
    first = [np.asarray(ex[dyn].ucav_pos_m[0]) for dyn in BACKENDS]
    assert np.linalg.norm(first[0] - first[1]) < 2 * 400.0 * 0.4
    # the target's random stream is shared: same target track at the first step
    np.testing.assert_allclose(ex["kinematic"].target_pos_m[0], ex["jsbsim"].target_pos_m[0])


def test_point_mass_follows_its_command_better_than_the_f16(result: dict) -> None:
    per = result["policies"]["pursuit"]
    kin = per["kinematic"]["accel_error_rms_mps2"]
    jsb = per["jsbsim"]["accel_error_rms_mps2"]
    assert kin["lateral"] < jsb["lateral"]
    assert kin["normal"] < jsb["normal"]


def test_divergence_is_zero_for_identical_tracks() -> None:
    tr = Trajectory(time_s=[0.4, 0.8], ucav_pos_m=[np.zeros(3), np.ones(3)])
    assert divergence(tr, tr, (0.4, 0.8, 10.0)) == [0.0, 0.0, None]


def test_divergence_reads_the_separation_at_each_time() -> None:
    """Two tracks drifting apart by 3-4-5 triangles: the distance at each requested time
    (the step at that time, not the one before or after), None once the shorter ended."""
    t = [0.4 * (k + 1) for k in range(5)]
    a = Trajectory(time_s=t, ucav_pos_m=[np.array([100.0 * k, 0.0, 1000.0]) for k in range(5)])
    b = Trajectory(
        time_s=t[:4],
        ucav_pos_m=[np.array([100.0 * k + 3.0 * k, 4.0 * k, 1000.0]) for k in range(4)],
    )
    d = divergence(a, b, (0.4, 0.8, 1.6, 2.0))
    assert d[:3] == pytest.approx([0.0, 5.0, 15.0]) and d[3] is None
    assert divergence(b, a, (1.2,)) == pytest.approx([10.0])


def test_accel_error_of_a_perfect_follower_is_zero() -> None:
    cmd = [np.array([1.0, 2.0, 3.0])] * 3
    tr = Trajectory(
        time_s=[0.4, 0.8, 1.2],
        ucav_pos_m=[np.zeros(3)] * 3,
        accel_cmd_enu=cmd,
        accel_enu=cmd,
        vel_before_mps=[np.array([300.0, 0.0, 0.0])] * 3,
    )
    np.testing.assert_allclose(accel_error_rms(tr), 0.0, atol=1e-12)


def test_accel_error_is_split_on_the_constraint_axes() -> None:
    """Flying north: an achieved acceleration 2 m/s^2 too far east is a lateral error, one
    3 m/s^2 short along the track a tangential error, +-4 m/s^2 vertical a normal error;
    each axis reports its own RMS."""
    north = np.array([0.0, 250.0, 0.0])
    cmd = np.array([0.0, 5.0, 9.0])
    errs = [np.array([2.0, -3.0, 4.0]), np.array([-2.0, -3.0, -4.0])]
    tr = Trajectory(
        time_s=[0.4, 0.8],
        ucav_pos_m=[np.zeros(3)] * 2,
        accel_cmd_enu=[cmd] * 2,
        accel_enu=[cmd + e for e in errs],
        vel_before_mps=[north] * 2,
    )
    np.testing.assert_allclose(accel_error_rms(tr), [2.0, 3.0, 4.0], atol=1e-12)
    # the frame is the velocity's: flying east, an east error is along the track
    tr.vel_before_mps = [np.array([250.0, 0.0, 0.0])] * 2
    np.testing.assert_allclose(accel_error_rms(tr), [3.0, 2.0, 4.0], atol=1e-12)


def test_cli_writes_results_and_figure(tmp_path, capsys) -> None:
    out = tmp_path / "cmp.json"
    fig = tmp_path / "cmp.png"
    rc = main(
        [
            "compare-dynamics",
            "--policies",
            "random",
            "--episodes",
            "1",
            "--json-out",
            str(out),
            "--figure",
            str(fig),
        ]
    )
    assert rc == 0
    data = json.loads(out.read_text())
    assert data["command"].startswith("fdm-explorer compare-dynamics")
    assert set(data["policies"]["random"]) >= {"kinematic", "jsbsim", "divergence_median_m"}
    assert fig.stat().st_size > 10_000
    assert str(fig) in capsys.readouterr().out
