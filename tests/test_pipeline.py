"""Training pipelines (fdm_explorer.experiments.pipeline): stages chained through their
recorded models, resumed or kept on a second run, bad files refused in one line."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from fdm_explorer.experiments.pipeline import load_pipeline, main, run_pipeline

TINY = [
    "--level",
    "1",
    "--eval-episodes",
    "4",
    "--n-envs",
    "2",
    "--hyperparams",
    "learning_starts=100",
    "--no-progress",
]


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "p.toml"
    p.write_text(text)
    return p


def test_the_shipped_f16_pipeline_takes_no_existing_agent():
    _, stages = load_pipeline("f16")
    assert not stages[0].from_previous
    assert all("--init-model" not in s.train for s in stages)
    assert "--steps" in stages[0].train
    # it trains on the task's own target (the scenario's random-aircraft), as it is tested
    assert "--target" not in stages[0].train


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ('[[stage]]\nname = "a"\ntrain = ["--run-dir", "x"]\n', "--run-dir is the pipeline's"),
        ('[[stage]]\nname = "a"\ninit = "previous"\ntrain = []\n', "not on the first stage"),
        ('[[stage]]\nname = "a/b"\ntrain = []\n', "needs a folder name"),
        ('[[stage]]\nname = "a"\ntrain = "--steps 5"\n', "train must be a list"),
        ('description = "x"\n', "no [[stage]]"),
        ('[[stage]]\nname = "a"\ntrain = []\n[[stage]]\nname = "a"\ntrain = []\n', "share"),
        ("[[stage]\n", "not TOML"),
    ],
)
def test_a_bad_pipeline_is_refused_in_one_line(tmp_path: Path, text: str, says: str, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(write(tmp_path, text)), "--out-dir", str(tmp_path / "out")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert says in err and len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_an_unknown_pipeline_name_lists_the_shipped_ones():
    with pytest.raises(ValueError, match="shipped: .*f16"):
        load_pipeline("no-such")


@pytest.mark.slow
def test_stages_chain_through_their_recorded_models_and_a_second_run_keeps_them(
    tmp_path: Path,
):
    text = (
        f'[[stage]]\nname = "a"\n'
        f"train = {json.dumps([*TINY, '--steps', '400', '--eval-every', '200'])}\n"
        f'[[stage]]\nname = "b"\ninit = "previous"\n'
        f"train = {json.dumps([*TINY, '--steps', '200', '--eval-every', '100'])}\n"
    )
    out = tmp_path / "out"
    record = run_pipeline(str(write(tmp_path, text)), out)
    a, b = record["stages"]
    assert a["init_model"] is None and a["steps"] == 400 and a["wall_s"] > 0
    best_a = out / "a" / "best_model.zip"
    assert b["init_model"]["path"] == str(best_a)
    assert b["init_model"]["sha256"] == hashlib.sha256(best_a.read_bytes()).hexdigest()
    assert isinstance(b["command"], str) and b["steps"] == 200
    assert "--init-model" in b["command"] and "--init-model" not in a["command"]
    assert json.loads((out / "pipeline.json").read_text()) == record
    stamp = (out / "b" / "final_model.zip").stat().st_mtime_ns
    again = run_pipeline(str(tmp_path / "p.toml"), out)  # both complete: nothing trains
    assert again["stages"] == record["stages"]
    assert (out / "b" / "final_model.zip").stat().st_mtime_ns == stamp
