"""Steps to a validation bar per sweep trial (issue 26 item 2's table), on rigged histories."""

from __future__ import annotations

import json

from fdm_explorer.reports import convergence as cv


def trial(root, name, rates, step=50_000):
    d = root / "trials" / name
    d.mkdir(parents=True)
    history = [
        {"timesteps": step * (i + 1), "episodes": 200, "tracking_success_rate": r}
        for i, r in enumerate(rates)
    ]
    (d / "evaluations.json").write_text(json.dumps({"seed": 1, "history": history}))


def test_steps_to_each_bar_best_and_last_per_trial(tmp_path):
    trial(tmp_path, "seed0", [0.0, 0.5, 0.9, 0.89, 0.96, 0.94])  # a bar reached exactly
    trial(tmp_path, "seed1", [0.0, 0.2, 0.6])
    (tmp_path / "trials" / "broken").mkdir()  # no evaluations: left out
    rows = {r["trial"]: r for r in cv.convergence_rows(tmp_path)}
    assert set(rows) == {"seed0", "seed1"}
    s0 = rows["seed0"]
    assert (s0["steps_to_0.9"], s0["steps_to_0.95"]) == (150_000, 250_000)
    assert (s0["best_tracking"], s0["best_at"]) == (0.96, 250_000)
    assert (s0["last_tracking"], s0["last_at"]) == (0.94, 300_000)
    assert rows["seed1"]["steps_to_0.9"] is None
    text = cv.markdown(list(rows.values()))
    assert "| seed1 | not reached | not reached | 60.0% (150,000) |" in text
    assert "Worst trial's best validation tracking: 60.0% (2 trials" in text


def test_a_folder_that_is_not_a_sweep_is_one_line_and_status_2(tmp_path, capsys):
    assert cv.main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no trials/ folder" in err
    trial(tmp_path, "s", [0.5])
    out = tmp_path / "t.md"
    assert cv.main([str(tmp_path), "--bars", "0.4", "--out", str(out)]) == 0
    assert "| s | 50,000 |" in out.read_text()
