"""``fdm-explorer transfer --address``: the arms as Ray tasks on a running cluster, arm d a
dependent task (after arm b); and :func:`fdm_explorer.sweeps.execute.ray_map`'s ``after``.

The tiny study of ``tests/test_transfer.py`` (its stand-in names), on a 2-CPU Ray head
started for the test: ~40 s.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("ray")
pytest.importorskip("stable_baselines3")

from ray_head import ray_head  # noqa: E402
from test_transfer import EPISODES, SHORT, SHORT_F16, STEPS, TINY, TWIN, names, run_cli  # noqa: E402


def test_after_runs_a_task_once_its_dependency_is_done_and_drops_it_on_failure(tmp_path):
    from fdm_explorer.sweeps.execute import ray_map

    def write(path: str) -> str:  # (nested: pickled by value for the Ray workers)
        time.sleep(1.5)
        Path(path).write_text("done")
        return "wrote"

    def read(path: str) -> str:
        return Path(path).read_text()

    def fail(_: str) -> str:
        raise RuntimeError("no")

    def task(kind: str, path: str) -> str:
        return {"write": write, "read": read, "fail": fail}[kind](path)

    mark = str(tmp_path / "mark")
    got: dict[int, str] = {}
    with pytest.raises(RuntimeError) as exc:
        ray_map(
            task,
            [("write", mark), ("read", mark), ("fail", mark), ("read", mark)],
            address=None,
            cpus=2,
            retries=0,
            done=got.__setitem__,
            after=[None, 0, None, 2],
        )
    assert got == {0: "wrote", 1: "done"}  # task 1 ran after task 0 wrote the file
    assert "task 3: RuntimeError: no" in str(exc.value)
    assert "task 4: not run (task 3 failed)" in str(exc.value)


def test_transfer_on_a_cluster_trains_the_arms_as_ray_tasks(tmp_path):
    root = tmp_path
    (root / "short.toml").write_text(SHORT)
    (root / "twin.toml").write_text(TWIN)
    (root / "short-f16.toml").write_text(SHORT_F16)
    out = root / "out"
    with ray_head() as head:
        rc, stdout, err = run_cli(
            [
                "transfer",
                "--out-dir",
                str(out),
                "--address",
                head.address,
                *names(root / "short.toml"),
                *[x for k, v in STEPS.items() for x in (f"--steps-{k}", str(v))],
                "--hyperparams",
                *TINY,
            ]
        )
    assert rc == 0, err
    for key in "abcd":
        assert f"arm {key} trained (Ray task)" in err
    res = json.loads((out / "results.json").read_text())
    assert res["complete"] and [a["key"] for a in res["arms"]] == list("abcd")
    arms = {a["key"]: a for a in res["arms"]}
    for key, steps in STEPS.items():
        assert arms[key]["trained"] and arms[key]["cost"]["timesteps"] >= steps
        assert [e["episodes"] for e in arms[key]["evaluations"]] == [EPISODES, EPISODES]
    b, d = (json.loads((out / f"arm-{k}" / "run.json").read_text()) for k in "bd")
    assert d["init_model"] == {
        "path": str((out / "arm-b" / "best_model.zip").resolve()),
        "sha256": arms["b"]["model_sha256"],
    }
    assert (out / "arm-b" / "best_model.zip").stat().st_mtime <= (
        out / "arm-d" / "config.toml"
    ).stat().st_mtime  # d started once b was done
    assert "arm d (twin, fine-tuned on JSBSim)" in stdout


def test_transfer_address_without_ray_says_how_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray: ImportError
    (tmp_path / "short.toml").write_text(SHORT)
    (tmp_path / "twin.toml").write_text(TWIN)
    (tmp_path / "short-f16.toml").write_text(SHORT_F16)
    rc, _, err = run_cli(
        [
            "transfer",
            "--address",
            "auto",
            "--out-dir",
            str(tmp_path / "o"),
            *names(tmp_path / "short.toml"),
        ]
    )
    assert rc == 2 and err.count("\n") == 1 and "pip install fdm-explorer[sweep]" in err
    assert not (tmp_path / "o").exists()
