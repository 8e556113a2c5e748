"""Two transfer arms paired episode by episode (fdm_explorer.studies.transfer_pair)."""

from __future__ import annotations

import json

from fdm_explorer.studies import transfer_pair as tp


def study(tmp_path):
    def ev(backend, tracked):
        return {
            "backend": backend,
            "outcomes": {"tracking_success": tracked, "mean_reward": [0.1] * len(tracked)},
        }

    results = {
        "arms": [
            {"key": "b", "evaluations": [ev("twin", [1] * 20), ev("jsbsim", [1] * 20)]},
            {"key": "d", "evaluations": [ev("twin", [1] * 20), ev("jsbsim", [0] * 12 + [1] * 8)]},
        ]
    }
    path = tmp_path / "results.json"
    path.write_text(json.dumps(results))
    return path


def test_each_back_end_is_paired_on_its_own_episodes(tmp_path, capsys):
    assert tp.main(["d", "b", "--results", str(study(tmp_path))]) == 0
    twin, jsb = capsys.readouterr().out.splitlines()
    assert twin.startswith("on twin: `arm d` - `arm b` on the same 20 episodes: tracking")
    assert "+0.0 points" in twin and "McNemar p = 1" in twin
    assert "-60.0 points" in jsb and "`arm d` alone tracked in 0, `arm b` alone in 12" in jsb


def test_an_unknown_arm_is_one_line_and_status_2(tmp_path, capsys):
    assert tp.main(["d", "z", "--results", str(study(tmp_path))]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no arm 'z' in the study (arms: b, d)" in err
