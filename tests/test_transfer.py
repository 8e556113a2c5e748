"""``fdm-explorer transfer``: the four arms, their evaluation on both back ends, the report.

Stand-ins for the F-16 names (which other branches add): the twin is a tmp profile, both
scenarios an 8 s level-3 scenario (20 agent steps). One tiny study (arms of 40 to 80 env
steps, 2 x 16 networks, 4 test episodes) runs once for the module: ~10 s.
"""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

import matplotlib.pyplot as plt  # noqa: E402
from cli_runner import run_cli  # noqa: E402

from fdm_explorer.evaluation.runner import evaluate  # noqa: E402
from fdm_explorer.experiments import provenance  # noqa: E402
from fdm_explorer.experiments import transfer as tr  # noqa: E402
from fdm_explorer.experiments import transfer_report as trr  # noqa: E402
from fdm_explorer.policies.agents import AgentPolicy, load_agent  # noqa: E402
from fdm_explorer.policies.baselines import BASELINES  # noqa: E402

SHORT = 'name = "short"\n[episode]\nduration_s = 8.0\n'
#: The F-16 scenario's stand-in: the same map and episodes under another name.
SHORT_F16 = SHORT.replace('"short"', '"short-f16"')
#: The twin's stand-in: a point mass unlike paper-ucav (faster, 6 g).
TWIN = (
    'name = "twin"\ndescription = "stand-in"\nn_f = 6.0\nn_g = 6.0\nv_max_mps = 340.0\n'
    "v_min_mps = 100.0\ninitial_speed_mps = 250.0\n"
)
TINY = [
    "n_envs=2",
    "net_arch=[16,16]",
    "batch_size=16",
    "learning_starts=20",
    "buffer_size=2000",
    "log_every=20",
    "eval_every=0",
    "checkpoint_every=0",
]
STEPS = {"a": 80, "b": 80, "c": 40, "d": 40}
EPISODES = 4


def names(scenario: Path) -> list[str]:
    """The stand-in names: ``scenario`` for arm a, ``short-f16.toml`` and ``twin.toml``
    beside it."""
    return [
        "--paper-scenario",
        str(scenario),
        "--f16-scenario",
        str(scenario.with_name("short-f16.toml")),
        "--twin-aircraft",
        str(scenario.with_name("twin.toml")),
        "--episodes",
        str(EPISODES),
        "--no-progress",
    ]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("transfer")
    (root / "short.toml").write_text(SHORT)
    (root / "twin.toml").write_text(TWIN)
    (root / "short-f16.toml").write_text(SHORT_F16)
    out = root / "out"
    args = [
        "transfer",
        "--out-dir",
        str(out),
        *names(root / "short.toml"),
        *[x for k, v in STEPS.items() for x in (f"--steps-{k}", str(v))],
        "--hyperparams",
        *TINY,
    ]
    rc, stdout, stderr = run_cli(args)
    assert rc == 0, stderr
    return {
        "root": root,
        "out": out,
        "args": args,
        "stdout": stdout,
        "results": json.loads((out / "results.json").read_text()),
        "report": (out / "report.md").read_text(),
        "scenario": root / "short.toml",
    }


def test_writes_results_report_and_figure(study):
    out, res, report = study["out"], study["results"], study["report"]
    assert res["complete"] and [a["key"] for a in res["arms"]] == list("abcd")
    assert shlex.split(res["command"])[1:] == study["args"]
    assert "```\n" + res["command"] + "\n```" in report
    image = plt.imread(out / "transfer.png")
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 400
    for a in res["arms"]:
        assert a["trained"] and (out / a["run_dir"] / "run.json").is_file()
        assert a["train_command"] in report
        assert [e["backend"] for e in a["evaluations"]] == ["twin", "jsbsim"]
        for e in a["evaluations"]:
            assert e["episodes"] == EPISODES
            assert e["scenario"] == "short-f16"  # one test scenario for every agent
            cells = [tr.fmt(kind, e[key]) for key, _, kind in trr.METRICS]
            assert f"| {a['key']}: {a['label']} | {e['backend']} | " + " | ".join(cells) in report
    assert [a["dynamics"] for a in res["arms"]] == ["kinematic", "kinematic", "jsbsim", "jsbsim"]
    assert [a["aircraft"] for a in res["arms"]] == [
        "paper-ucav",
        str(study["root"] / "twin.toml"),
        "f16",
        "f16",
    ]
    assert {(e["dynamics"], e["aircraft"]) for a in res["arms"] for e in a["evaluations"]} == {
        ("kinematic", "twin"),
        ("jsbsim", "f16"),
    }
    assert {e["dynamics"] for a in res["arms"] for e in a["evaluations"]} == {"kinematic", "jsbsim"}


def test_each_arm_trains_its_budget_and_the_cost_is_its_runs(study):
    out, arms = study["out"], {a["key"]: a for a in study["results"]["arms"]}
    for key, arm in arms.items():
        run = json.loads((out / arm["run_dir"] / "run.json").read_text())
        assert arm["cost"]["timesteps"] == run["result"]["timesteps"] == STEPS[key]
        assert arm["cost"]["gradient_steps"] == run["result"]["gradient_steps"] > 0
        assert arm["cost"]["train_s"] == pytest.approx(
            run["result"]["train_wall_s"] + run["result"]["eval_wall_s"]
        )
        assert run["command"][:2] == ["fdm-explorer", "train"]
        assert shlex.join(run["command"]) == arm["train_command"]
    cfg = json.loads((out / "arm-c" / "run.json").read_text())
    assert "init_model" not in cfg
    assert arms["d"]["cumulative_cost"]["timesteps"] == STEPS["b"] + STEPS["d"]
    assert arms["c"]["cumulative_cost"] == arms["c"]["cost"]


def test_the_fine_tuned_arm_starts_from_the_twins_agent(study):
    out, arms = study["out"], {a["key"]: a for a in study["results"]["arms"]}
    run = json.loads((out / "arm-d" / "run.json").read_text())
    assert run["init_model"] == {
        "path": str((out / "arm-b" / "best_model.zip").resolve()),
        "sha256": arms["b"]["model_sha256"],
    }
    assert arms["d"]["init_from"] == "b" and "--init-model" in arms["d"]["train_command"]


def test_results_are_a_separate_evaluate_of_the_saved_models(study):
    for arm in study["results"]["arms"]:
        twin = str(study["root"] / "twin.toml")
        for e, (dynamics, aircraft) in zip(
            arm["evaluations"], (("kinematic", twin), ("jsbsim", "f16")), strict=True
        ):
            s = evaluate(
                "sac",
                dynamics=dynamics,
                aircraft=aircraft,
                level=3,
                target="random",
                episodes=EPISODES,
                seed=0,
                scenario=str(study["root"] / "short-f16.toml"),
                policy=AgentPolicy(load_agent(arm["model"])),
            )
            for key in (
                "capture_rate",
                "tracking_success_rate",
                "mean_distance_m",
                "nz_max_abs",
                "mar",
            ):
                assert e[key] == s[key], (arm["key"], e["backend"], key)
            assert e["out_of_bounds"] == s["terminations"].get("out_of_bounds", 0) / EPISODES
            assert e["crashed"] == s["terminations"].get("crashed", 0) / EPISODES


def test_reused_models_and_baselines(study, tmp_path):
    """--model-<arm> for every arm: nothing trains, the costs come from the runs' run.json,
    the numbers are the first study's; --baselines adds every baseline on both back ends."""
    first = {a["key"]: a for a in study["results"]["arms"]}
    out = tmp_path / "out"
    models = [x for k, a in first.items() for x in (f"--model-{k}", a["model"])]
    rc, _, err = run_cli(
        [
            "transfer",
            "--out-dir",
            str(out),
            *names(study["scenario"]),
            *models,
            "--baselines",
            "--hyperparams",
            *TINY,
        ]
    )
    assert rc == 0, err
    res = json.loads((out / "results.json").read_text())
    assert sorted(p.name for p in out.iterdir()) == [
        "plan.json",
        "records",
        "report.md",
        "results.json",
        "transfer.png",
    ]  # no arm trained
    for a in res["arms"]:
        assert not a["trained"] and a["cost"] == first[a["key"]]["cost"]
        for e, f in zip(a["evaluations"], first[a["key"]]["evaluations"], strict=True):
            assert {k: v for k, v in e.items() if k != "wall_s"} == {
                k: v for k, v in f.items() if k != "wall_s"
            }
    assert [b["policy"] for b in res["baselines"]] == list(BASELINES)
    assert all(
        [e["backend"] for e in b["evaluations"]] == ["twin", "jsbsim"] for b in res["baselines"]
    )
    report = (out / "report.md").read_text()
    for b in res["baselines"]:
        for e in b["evaluations"]:
            cells = [tr.fmt(kind, e[key]) for key, _, kind in trr.METRICS]
            assert (
                f"| {b['policy']} (baseline, short-f16) | {e['backend']} | " + " | ".join(cells)
                in report
            )
    # each evaluation keeps its episodes' outcomes; the report pairs every arm with the
    # best guidance law of its back end on them
    for e in [e for a in res["arms"] for e in a["evaluations"]]:
        assert len(e["outcomes"]["tracking_success"]) == EPISODES
        assert sum(e["outcomes"]["tracking_success"]) / EPISODES == e["tracking_success_rate"]
    assert "### Paired against the best guidance law" in report
    for a in res["arms"]:
        for backend in ("twin", "jsbsim"):
            assert f"- on {backend}: `arm {a['key']}` - `" in report


def test_a_shipped_agent_flies_its_own_episode_count(study, tmp_path):
    """--shipped LABEL=PATH adds a row per back end on --shipped-episodes episodes of the
    test seed: what evaluate gives that model on those episodes, its cost from its run."""
    first = {a["key"]: a for a in study["results"]["arms"]}
    out = tmp_path / "out"
    models = [x for k, a in first.items() for x in (f"--model-{k}", a["model"])]
    rc, stdout, err = run_cli(
        [
            "transfer",
            "--out-dir",
            str(out),
            *names(study["scenario"]),
            *models,
            "--shipped",
            f"mine={first['b']['model']}",
            "--shipped-episodes",
            "6",
            "--hyperparams",
            *TINY,
        ]
    )
    assert rc == 0, err
    res = json.loads((out / "results.json").read_text())
    (row,) = res["shipped"]
    assert row["label"] == "mine" and row["cost"] == first["b"]["cost"]
    assert [e["backend"] for e in row["evaluations"]] == ["twin", "jsbsim"]
    from fdm_explorer.config import load_scenario

    scen = load_scenario(str(study["scenario"].with_name("short-f16.toml")))
    for e in row["evaluations"]:
        assert e["episodes"] == 6
        dyn, ac = (
            ("kinematic", str(study["root"] / "twin.toml"))
            if e["backend"] == "twin"
            else ("jsbsim", "f16")
        )
        ref = evaluate(
            "sac",
            dynamics=dyn,
            level=3,
            episodes=6,
            seed=0,
            scenario=scen,
            aircraft=ac,
            model=first["b"]["model"],
        )
        assert e["tracking_success_rate"] == ref["tracking_success_rate"]
        assert e["mean_distance_m"] == ref["mean_distance_m"]
    assert "### Shipped agents (6 episodes of seed 0" in (out / "report.md").read_text()
    assert "mine: twin" in stdout
    rc, _, err = run_cli(
        [
            "transfer",
            "--out-dir",
            str(tmp_path / "o2"),
            *names(study["scenario"]),
            *models,
            "--shipped",
            str(tmp_path / "none.zip"),
            "--hyperparams",
            *TINY,
        ]
    )
    assert rc == 2 and "none.zip" in err and len(err.strip().splitlines()) == 1


def test_a_model_without_its_run_has_no_cost(study, tmp_path):
    import shutil

    lone = tmp_path / "lone.zip"
    shutil.copy(study["results"]["arms"][0]["model"], lone)
    assert provenance.model_cost(lone) is None
    model = Path(study["results"]["arms"][0]["model"])
    assert provenance.model_cost(model)["timesteps"] == STEPS["a"]


def test_a_shipped_agent_has_the_cost_of_its_report(tmp_path):
    """A shipped agent (no run directory) takes its cost from the report beside it."""
    (tmp_path / "agent.zip").write_bytes(b"")
    (tmp_path / "agent.json").write_text(
        json.dumps(
            {
                "training": {
                    "timesteps": 400,
                    "gradient_steps": 24,
                    "train_wall_s": 1.5,
                    "eval_wall_s": 0.5,
                }
            }
        )
    )
    assert provenance.model_cost(tmp_path / "agent.zip") == {
        "timesteps": 400,
        "gradient_steps": 24,
        "train_s": 2.0,
    }


BAD = {
    "steps 0": (["--steps-a", "0"], ["--steps-a", "0"]),
    "episodes 0": (["--episodes", "0"], ["--episodes", "0"]),
    "test seed": (["--test-seed", "-1"], ["--test-seed", "-1"]),
    "missing model": (["--model-b", "{tmp}/none.zip"], ["none.zip", "does not exist"]),
    "not a model": (["--model-c", "{tmp}/file.txt"], ["file.txt", "not a zip"]),
    "unknown aircraft": (["--twin-aircraft", "concorde"], ["concorde"]),
    "unknown scenario": (["--f16-scenario", "moon"], ["moon"]),
    "per-arm setting": (["--hyperparams", "dynamics=jsbsim"], ["dynamics", "per arm"]),
    "workers 0": (["--workers", "0"], ["--workers", "0"]),
    "other networks": (
        ["--model-b", "{model}", "--hyperparams", "net_arch=[32,32]"],
        ["--model-b", "net_arch [16, 16]", "[32, 32]"],
    ),
    "out dir not empty": (["--out-dir", "{tmp}"], ["--out-dir", "not empty"]),
}


@pytest.mark.parametrize("case", BAD)
def test_bad_input_is_one_line_and_writes_nothing(case, study, tmp_path):
    argv, words = BAD[case]
    (tmp_path / "file.txt").write_text("not a model")
    argv = [
        a.replace("{tmp}", str(tmp_path)).replace("{model}", study["results"]["arms"][1]["model"])
        for a in argv
    ]
    out = tmp_path / "out"
    base = ["transfer", *names(study["scenario"])]
    if "--out-dir" not in argv:
        base += ["--out-dir", str(out)]
    rc, stdout, stderr = run_cli([*base, *argv])
    lines = stderr.strip().splitlines()
    assert rc == 2 and stdout == "" and len(lines) == 1, stderr
    assert "Traceback" not in stderr and all(w in lines[0] for w in words), lines[0]
    assert not out.exists()


def test_a_non_empty_out_dir_is_refused_by_the_library_too(study):
    s = tr.make_study(
        tr.config_from(),
        arms=tr.default_arms(
            paper_scenario=str(study["scenario"]),
            f16_scenario=str(study["scenario"]),
            twin_aircraft="paper-ucav",
        ),
        backends=tr.default_backends(twin_aircraft="paper-ucav"),
    )
    before = sorted(p.name for p in study["out"].iterdir())
    with pytest.raises(ValueError, match="holds an experiment of another plan"):
        tr.transfer(s, study["out"])
    assert sorted(p.name for p in study["out"].iterdir()) == before
    other = study["root"] / "other"
    other.mkdir(exist_ok=True)
    (other / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="not empty"):
        tr.transfer(s, other)
    assert [p.name for p in other.iterdir()] == ["notes.txt"]


def _records(out: Path) -> dict[str, tuple[int, str]]:
    """The evaluation records of a study folder: modification time and text, by name."""
    return {
        p.name: (p.stat().st_mtime_ns, p.read_text())
        for p in sorted((out / "records").glob(f"{tr.EVALUATIONS}-*.json"))
    }


def _snapshot(out: Path) -> dict[str, int]:
    """Modification times of every training and model file under ``out``."""
    return {
        str(p.relative_to(out)): p.stat().st_mtime_ns for p in out.glob("arm-*/**/*") if p.is_file()
    }


def test_the_same_command_on_a_finished_folder_trains_and_flies_nothing(study, tmp_path):
    """Rerunning the study's command on its folder continues it: every arm's training is
    read back and every evaluation read from its record (records/), so the same results."""
    import shutil

    out = tmp_path / "out"
    shutil.copytree(study["out"], out)
    before = _snapshot(out)
    records = _records(out)
    assert len(records) == 2 * 4  # 4 arms x 2 back ends
    args = [out if a == str(study["out"]) else a for a in study["args"]]
    rc, _, stderr = run_cli([str(a) for a in args])
    assert rc == 0, stderr
    assert _snapshot(out) == before  # nothing trained again
    assert _records(out) == records  # nothing flown
    res = json.loads((out / "results.json").read_text())
    for a, b in zip(res["arms"], study["results"]["arms"], strict=True):
        assert a["evaluations"] == b["evaluations"] and a["cost"] == b["cost"]
        assert a["train_command"] == b["train_command"].replace(str(study["out"]), str(out))
        assert a["model_sha256"] == b["model_sha256"]


def test_an_interrupted_study_continues_where_it_stopped(study, tmp_path):
    """Arm d lost (as a kill before its first checkpoint leaves it) and one of arm a's
    evaluation records torn: the rerun trains arm d alone and flies again only the
    evaluations of arm d's new model and the torn one, keeping the others."""
    import shutil

    out = tmp_path / "out"
    shutil.copytree(study["out"], out)
    shutil.rmtree(out / "arm-d")
    (out / "arm-d").mkdir()
    (out / "arm-d" / "config.toml").write_text("# a training that never got going\n")
    before = _records(out)
    sha_a = next(a["model_sha256"] for a in study["results"]["arms"] if a["key"] == "a")
    torn = next(n for n, (_, text) in before.items() if sha_a in json.loads(text)["key"])
    rec = out / "records" / torn
    rec.write_text(rec.read_text()[:40])  # one of arm a's evaluations torn mid-write
    kept = {k: v for k, v in _snapshot(out).items() if not k.startswith("arm-d")}
    args = [out if a == str(study["out"]) else a for a in study["args"]]
    rc, _, stderr = run_cli([str(a) for a in args])
    assert rc == 0, stderr
    assert {k: v for k, v in _snapshot(out).items() if not k.startswith("arm-d")} == kept
    res = json.loads((out / "results.json").read_text())
    arms = {a["key"]: a for a in res["arms"]}
    assert res["complete"] and arms["d"]["cost"]["timesteps"] == STEPS["d"]
    run = json.loads((out / "arm-d" / "run.json").read_text())
    assert run["init_model"]["sha256"] == arms["b"]["model_sha256"]
    for key in "abc":  # kept, or (arm a's torn one) flown again: the same evaluations
        old = next(a for a in study["results"]["arms"] if a["key"] == key)
        assert [_no_wall(e) for e in arms[key]["evaluations"]] == [
            _no_wall(e) for e in old["evaluations"]
        ]
    now = _records(out)
    assert {n: v for n, v in now.items() if n in before and n != torn} == {
        n: v for n, v in before.items() if n != torn
    }  # the others kept as they were
    assert json.loads(now[torn][1])["status"] == "ok"  # the torn one recorded again
    got = [json.loads(text) for n, (_, text) in now.items() if n not in before]
    assert len(got) == 2 and all(arms["d"]["model_sha256"] in g["key"] for g in got)


def _no_wall(entry: dict) -> dict:
    return {k: v for k, v in entry.items() if k != "wall_s"}


def test_a_fine_tuning_arm_whose_start_was_trained_again_is_refused(study, tmp_path):
    """Arm b trained again (its folder removed) while arm d, fine-tuned from the old b, is
    complete: continuing would report a d that did not start from this b. Refused in one
    line naming arm d's folder; arm d is left as it was."""
    import shutil

    out = tmp_path / "out"
    shutil.copytree(study["out"], out)
    shutil.rmtree(out / "arm-b")
    d_before = {k: v for k, v in _snapshot(out).items() if k.startswith("arm-d")}
    args = [str(out) if a == str(study["out"]) else a for a in study["args"]]
    args[args.index("--steps-b") + 1] = str(STEPS["b"])  # the same study
    rc, _, stderr = run_cli(args)
    lines = stderr.strip().splitlines()
    assert rc == 2 and "arm d was fine-tuned from another model of arm b" in lines[-1], stderr
    assert str(out / "arm-d") in lines[-1]
    assert {k: v for k, v in _snapshot(out).items() if k.startswith("arm-d")} == d_before


def test_a_folder_of_another_study_is_refused_in_one_line(study, tmp_path):
    import shutil

    out = tmp_path / "out"
    shutil.copytree(study["out"], out)
    before = _snapshot(out)
    args = [str(out) if a == str(study["out"]) else a for a in study["args"]]
    args[args.index("--episodes") + 1] = str(EPISODES + 1)
    rc, stdout, stderr = run_cli(args)
    assert rc == 2 and stdout == "" and len(stderr.strip().splitlines()) == 1, stderr
    assert "another plan (episodes: 4 there, 5 now)" in stderr
    assert _snapshot(out) == before


def test_arm_table_is_checked():
    arms = tr.default_arms()
    bad = (*arms[:3], tr.Arm("d", "x", "jsbsim", "f16", "explorer", 10, init_from="e"))
    with pytest.raises(ValueError, match="fine-tunes arm 'e'"):
        tr.make_study(arms=bad, backends=tr.default_backends(twin_aircraft="paper-ucav"))
    with pytest.raises(ValueError, match="each key once"):
        tr.make_study(arms=(arms[0], arms[0]))
    with pytest.raises(ValueError, match="dynamics: the study sets them per arm"):
        tr.make_study(tr.config_from(dynamics="jsbsim"), arms=arms)


def test_workers_reach_evaluate_where_it_takes_them(monkeypatch):
    """``--workers`` is passed to ``evaluate`` when its signature has ``workers`` (the
    parallel JSBSim evaluation), and left out when it does not."""
    seen: list[dict] = []
    summary = {
        "episodes": 2,
        "scenario": "s",
        "dynamics": "jsbsim",
        "aircraft": "f16",
        "seed": 0,
        "capture_rate": 0.5,
        "tracking_success_rate": 0.5,
        "mean_distance_m": 1.0,
        "nz_max_abs": 2.0,
        "mar": 0.1,
        "terminations": {"out_of_bounds": 1, "time_limit": 1},
    }

    def with_workers(name, *, workers=None, **kwargs):
        seen.append({"workers": workers, **kwargs})
        return summary

    def without(name, **kwargs):
        seen.append(kwargs)
        return summary

    study = tr.Study(base=tr.config_from(), arms=(), backends=(), workers=3)
    backend = tr.Backend("jsbsim", "JSBSim", "jsbsim", "f16")
    monkeypatch.setattr("fdm_explorer.evaluation.runner.evaluate", with_workers)
    e = tr._evaluate(study, "pn", "explorer", backend)
    assert seen[-1]["workers"] == 3 and e["out_of_bounds"] == 0.5 and e["crashed"] == 0.0
    monkeypatch.setattr("fdm_explorer.evaluation.runner.evaluate", without)
    tr._evaluate(study, "pn", "explorer", backend)
    assert "workers" not in seen[-1]


def test_a_reused_model_reports_its_own_runs_provenance(study, tmp_path):
    """Arm c (JSBSim from scratch) given arm b's kinematic-twin model reports what that
    model was trained on, from its own run (config.toml, run.json), not the arm's
    specification; a fine-tuned model names the model it started from; a model without
    its run is "unknown"."""
    import copy
    import shutil

    arms = {a.key: a for a in tr.default_arms()}
    first = {a["key"]: a for a in study["results"]["arms"]}
    entry = tr.reused_entry(arms["c"], Path(first["b"]["model"]))
    assert (entry["dynamics"], entry["aircraft"], entry["scenario"]) == (
        "kinematic",
        first["b"]["aircraft"],
        first["b"]["scenario"],
    )
    assert entry["specified"]["dynamics"] == "jsbsim" and entry["cost"] == first["b"]["cost"]
    d = tr.reused_entry(arms["d"], Path(first["d"]["model"]))
    assert d["dynamics"] == "jsbsim"
    assert d["provenance"]["init_model"] == str(Path(first["b"]["model"]).resolve())
    lone = tmp_path / "lone.zip"
    shutil.copy(first["a"]["model"], lone)
    assert tr.reused_entry(arms["a"], lone)["dynamics"] == "unknown"
    res = copy.deepcopy(study["results"])
    old = res["arms"][2]
    entry.update(
        model=first["b"]["model"],
        model_sha256=old["model_sha256"],
        cumulative_cost=entry["cost"],
        evaluations=old["evaluations"],
    )
    res["arms"][2] = entry
    report = trr.report_markdown(res)
    row = next(x for x in report.splitlines() if x.startswith("| c | "))
    assert "| kinematic |" in row and "| jsbsim |" not in row, row
    assert "its run trained it on kinematic" in report


def test_a_shipped_agent_given_as_an_arm_has_its_reports_provenance_and_cost():
    """A shipped agent has no run directory beside it: what it was trained on and what its
    training cost come from its JSON report (the report once said "unknown" for arm a and
    "0 s" for the shipped F-16 agent)."""
    agents = Path(__file__).resolve().parents[1] / "data" / "agents"
    kin = provenance.model_provenance(agents / "sac-kinematic-level3.zip")
    assert kin is not None and (kin["dynamics"], kin["scenario"]) == ("kinematic", "explorer")
    assert kin["source"].endswith("sac-kinematic-level3.json")
    f16 = provenance.model_provenance(agents / "sac-jsbsim-level3.zip")
    # trained on the twin (its report's train_config), flown on JSBSim (its config)
    assert f16 is not None
    assert (f16["dynamics"], f16["aircraft"], f16["scenario"]) == (
        "kinematic",
        "f16-twin",
        "explorer-f16",
    )
    training = json.loads((agents / "sac-jsbsim-level3.json").read_text())["training"]
    cost = provenance.model_cost(agents / "sac-jsbsim-level3.zip")
    assert cost is not None and cost["timesteps"] == training["timesteps"]
    assert cost["train_s"] > training["train_s"] > 0  # training and its validation
    assert provenance.model_provenance(Path("/nonexistent/model.zip")) is None
