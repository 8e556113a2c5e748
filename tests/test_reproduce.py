"""``fdm-explorer reproduce``: the experiment, its report and results, figures, bad input.

One tiny experiment (levels 1 and 3, two seeds, 400 env steps per run, 2 x 16 networks,
20 s episodes, 8 test episodes) runs once for the module: ~15 s.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import matplotlib.pyplot as plt  # noqa: E402
from cli_runner import run_cli  # noqa: E402

from fdm_explorer.experiments import reproduce as rep  # noqa: E402
from fdm_explorer.policies.baselines import BASELINES  # noqa: E402

SHORT = 'name = "short"\n[episode]\nduration_s = 20.0\n'  # 20 steps at level 1, 50 at 3
TINY = [
    "n_envs=4",
    "net_arch=[16,16]",
    "batch_size=32",
    "learning_starts=200",
    "buffer_size=2000",
    "log_every=200",
    "eval_every=200",
    "eval_episodes=4",
    "checkpoint_every=0",
]
LEVELS, SEEDS, EPISODES = (1, 3), 2, 8
NUMBER = re.compile(r"[-+]?\d[\d,]*(?:\.\d+)?")


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    root = tmp_path_factory.mktemp("reproduce")
    (root / "short.toml").write_text(SHORT)
    out = root / "out"
    args = [
        "reproduce",
        "--levels",
        *map(str, LEVELS),
        "--seeds",
        str(SEEDS),
        "--steps",
        "400",
        "--jobs",
        "2",
        "--episodes",
        str(EPISODES),
        "--out-dir",
        str(out),
        "--no-progress",
        "--hyperparams",
        f"scenario={root / 'short.toml'}",
        *TINY,
    ]
    rc, stdout, stderr = run_cli(args)
    assert rc == 0, stderr
    results = json.loads((out / "results.json").read_text())
    return {
        "out": out,
        "stdout": stdout,
        "stderr": stderr,
        "results": results,
        "report": (out / "report.md").read_text(),
        "scenario": root / "short.toml",
        "args": args,
    }


def section(report: str, heading: str) -> str:
    """The text of ``## heading`` up to the next ``## `` heading."""
    start = report.index(f"## {heading}")
    end = report.find("\n## ", start + 3)
    return report[start:] if end < 0 else report[start:end]


def table_rows(text: str) -> dict[str, list[str]]:
    """First column -> the other cells, for every table row of ``text``."""
    rows = {}
    for line in text.splitlines():
        if line.startswith("| ") and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows[cells[0]] = cells[1:]
    return rows


def number(text: str) -> tuple[float, int]:
    """A number as written (``1,234.5``) and its decimals."""
    text = text.replace(",", "")
    return float(text), len(text.split(".")[1]) if "." in text else 0


def close(written: str, value: float, scale: float = 1.0) -> bool:
    """``written`` is ``value * scale`` rounded to the digits it shows."""
    x, d = number(written)
    return abs(x - value * scale) <= 0.5 * 10.0**-d + 1e-9


# --------------------------------------------------------------------------- the run


@pytest.mark.slow
def test_runs_report_and_progress(experiment):
    out, res = experiment["out"], experiment["results"]
    assert res["complete"] and [e["level"] for e in res["levels"]] == list(LEVELS)
    for e in res["levels"]:
        assert [r["seed"] for r in e["runs"]] == list(range(SEEDS))
        assert set(e["baselines"]) == set(BASELINES)
        for r in e["runs"]:
            run = out / r["run_dir"]
            assert (run / "best_model.zip").is_file() and (run / "config.toml").is_file()
            cfg = (run / "config.toml").read_text()
            assert f"level = {e['level']}\n" in cfg and f"seed = {r['seed']}\n" in cfg
            assert "torch_threads = 1\n" in cfg  # --jobs 2: one torch thread per run
            assert r["timesteps"] == 400 and r["test"]["episodes"] == EPISODES
    lines = experiment["stderr"].strip().splitlines()
    runs = [ln for ln in lines if "best validation tracking success" in ln]
    n = len(LEVELS) * SEEDS
    assert len(runs) == n  # one line per run, as they finish (two at a time here)
    got = sorted(
        re.match(
            r"fdm-explorer: reproduce: \[(\d+)/(\d+)\] level (\d) seed (\d): 400 "
            "steps",
            ln,
        ).groups()
        for ln in runs
    )
    assert [g[:2] for g in got] == [(str(k + 1), str(n)) for k in range(n)]
    assert sorted(g[2:] for g in got) == [
        (str(lv), str(sd)) for lv in LEVELS for sd in range(SEEDS)
    ]
    assert "estimated" in lines[0] and "2,200 env steps/s" in lines[0]
    assert str(out / "report.md") in experiment["stdout"]


@pytest.mark.slow
def test_tables_show_mean_and_spread_for_every_level_and_baseline(experiment):
    res, report = experiment["results"], experiment["report"]
    spread = re.compile(r"^(\S+)(?: %)? ± (\S+) \[(\S+), (\S+)\]$")
    for e in res["levels"]:
        rows = table_rows(section(report, f"Level {e['level']} "))
        sac = rows[f"SAC ({SEEDS} seeds)"]
        for (key, _, kind), cell in zip(rep.TEST_METRICS, sac, strict=False):
            s = e["sac"][key]
            if s["n"] == 0:
                assert cell == "n/a"
                continue
            m = spread.match(cell)
            assert m, (key, cell)
            scale = 100.0 if kind == "rate" else 1.0
            for written, value in zip(
                m.groups(), (s["mean"], s["std"], s["min"], s["max"]), strict=True
            ):
                assert close(written, value, scale), (e["level"], key, written, value)
            assert s["values"] == [r["test"][key] for r in e["runs"]]
            assert s["min"] == min(s["values"]) and s["max"] == max(s["values"])
            assert s["std"] == pytest.approx(np.std(s["values"], ddof=1))  # sample std
        for name in BASELINES:
            cells = rows[name]
            for (key, _, kind), cell in zip(rep.TEST_METRICS, cells, strict=False):
                value = e["baselines"][name][key]
                if value is None:
                    assert cell == "n/a"
                else:
                    assert close(cell.rstrip(" %"), value, 100.0 if kind == "rate" else 1.0)
        summary = table_rows(section(report, "Summary"))[str(e["level"])]
        assert spread.match(summary[1]) and spread.match(summary[2])


@pytest.mark.slow
def test_every_number_of_the_report_is_in_results(experiment):
    """The report is a function of results.json alone, and every number it writes after
    the header (command, dates, versions) is a value of results.json as rounded there (or
    in % / percentage points)."""
    res, report = experiment["results"], experiment["report"]
    assert rep.report_markdown(res) == report

    values: list[float] = []

    def walk(obj):
        if isinstance(obj, dict):
            for v in obj.values():
                walk(v)
        elif isinstance(obj, list):
            for v in obj:
                walk(v)
        elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
            values.append(float(obj))

    walk(res)
    body = report[report.index("## Summary") :]
    body = re.sub(r"\]\([^)]*\)", "]", body)  # link targets (file names)
    missing = []
    for token in NUMBER.findall(body):
        if not any(
            close(token, abs(v) if token[0] not in "+-" else v, scale)
            for v in values
            for scale in (1.0, 100.0)
        ):
            missing.append(token)
    assert not missing, missing


@pytest.mark.slow
def test_results_are_the_held_out_evaluations(experiment):
    """Baselines and SAC flew the same held-out test episodes, SAC with the run's best model:
    flying them again gives the numbers in results.json."""
    from fdm_explorer.evaluation.runner import evaluate
    from fdm_explorer.policies.agents import AgentPolicy, load_agent

    out, res = experiment["out"], experiment["results"]
    earlier = 0
    for e in res["levels"]:
        kw = {
            "level": e["level"],
            "episodes": EPISODES,
            "seed": 0,
            "scenario": str(experiment["scenario"]),
        }
        for name in ("random", "pursuit-speed"):
            again = evaluate(name, **kw)
            assert again["mar"] == e["baselines"][name]["mar"]
            assert again["capture_rate"] == e["baselines"][name]["capture_rate"]
        for run in e["runs"]:
            assert run["test"]["seed"] == 0
            for model in ("best_model.zip", "final_model.zip"):
                mar = evaluate(
                    "sac", **kw, policy=AgentPolicy(load_agent(out / run["run_dir"] / model))
                )["mar"]
                if model == "best_model.zip":
                    assert mar == run["test"]["mar"]
                elif run["best"]["timesteps"] < run["timesteps"]:  # another model
                    earlier += 1
                    assert mar != run["test"]["mar"]
    assert earlier  # (the tiny runs' validation keeps an earlier model in one seed at least)


@pytest.mark.slow
def test_curves_are_block_means_over_seeds(experiment):
    out, res = experiment["out"], experiment["results"]
    for e in res["levels"]:
        c = e["curves"]
        per_seed = []
        for r in e["runs"]:
            lines = (out / r["run_dir"] / "episodes.jsonl").read_text().splitlines()
            per_seed.append([json.loads(ln)["mean_reward"] for ln in lines])
        n = min(map(len, per_seed))
        assert c["episodes_per_seed"] == n and c["episode"][-1] == n
        first = [np.mean(s[: min(n, 40)]) for s in per_seed]
        assert c["mar"]["mean"][0] == pytest.approx(np.mean(first))
        assert c["mar"]["min"][0] == pytest.approx(min(first))
        assert c["mar"]["max"][0] == pytest.approx(max(first))


def test_curves_align_seeds_of_different_lengths(tmp_path):
    """Seeds that finished 50 and 90 episodes: blocks of 40 over the first 50 of each."""
    dirs = []
    for seed, count in ((0, 50), (1, 90)):
        d = tmp_path / f"seed{seed}"
        d.mkdir()
        with (d / "episodes.jsonl").open("w") as fh:
            for k in range(count):  # reward: seed + 1 in the first 40 episodes, then -1
                r = float(seed + 1) if k < 40 else -1.0
                fh.write(json.dumps({"episode": k, "mean_reward": r, "bha_mean": 0.25}) + "\n")
        dirs.append(d)
    c = rep.seed_curves(dirs)
    assert c["episode"] == [40, 50] and c["episodes_per_seed"] == 50
    assert c["mar"] == {"mean": [1.5, -1.0], "min": [1.0, -1.0], "max": [2.0, -1.0]}
    assert c["bha"]["mean"] == [0.25, 0.25]
    (dirs[0] / "episodes.jsonl").write_text("")
    assert rep.seed_curves(dirs) is None  # a seed without a finished episode: no curve


@pytest.mark.slow
def test_figures_are_valid_images(experiment):
    out, report = experiment["out"], experiment["report"]
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    linked = re.findall(r"\]\(([^)]+\.png)\)", report)
    assert {"mar_curves.png", "bha_curves.png"} <= set(images)
    for lv in LEVELS:
        for name in ("mar", "bha", "trajectories", "map"):
            assert f"level{lv}/seed0/figures/{name}.png" in linked
    for path in set(linked):
        data = (out / path).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n", path
        img = plt.imread(out / path)
        assert img.shape[0] > 100 and img.shape[1] > 100 and np.ptp(img[..., :3]) > 0.1, path


@pytest.mark.slow
def test_report_compares_with_the_paper_and_each_baseline(experiment):
    res, report = experiment["results"], experiment["report"]
    pc = res["paper_comparison"]
    text = section(report, "Comparison")
    assert "92.92 %" in text and pc["level"] == 3 and pc["reference"] == 0.9292
    cap = pc["capture_rate"]
    assert cap["difference"] == pytest.approx(cap["mean"] - 0.9292)
    word = "above" if cap["difference"] > 0 else "below"
    assert f"{abs(100 * cap['difference']):.1f} pp {word} 92.92 %" in text
    for e in res["levels"]:
        for c in e["comparisons"]:
            if c["metric"] != "tracking_success_rate":
                continue
            shown = round(100 * c["difference"], 1)
            rel = "above" if shown > 0 else "below" if shown < 0 else "equal to"
            assert (
                f"{abs(shown):.1f} pp {rel} {c['baseline']} (" in text
                if rel != "equal to"
                else f"equal to {c['baseline']} (" in text
            )


# --------------------------------------------------------------------------- the plan


def test_budgets_and_estimate():
    plan = rep.make_plan()
    assert plan.levels == (1, 2, 3, 4) and plan.seeds == (0, 1, 2)
    assert plan.steps == {1: 150_000, 2: 200_000, 3: 300_000, 4: 500_000}
    assert plan.estimate_s() < 3600  # the default experiment: under an hour on 2 cores
    assert "estimated" in rep.describe(plan)
    paper = rep.make_plan(paper_scale=True, seeds=1)
    # 10 000 episodes of 400, 500, 1000 and 2000 steps (SPEC's level table)
    assert paper.steps == {1: 4_000_000, 2: 5_000_000, 3: 10_000_000, 4: 20_000_000}
    assert rep.make_plan(steps=1000, levels=[2]).steps == {2: 1000}
    assert paper.estimate_s() > 3600


def test_partial_report_after_each_level(tmp_path, monkeypatch):
    """An experiment stopped during level 3 keeps the finished level 1's report."""
    import fdm_explorer.learning.train as training

    (tmp_path / "short.toml").write_text(SHORT)
    cfg = training.config_from(
        scenario=str(tmp_path / "short.toml"),
        n_envs=4,
        net_arch=(16, 16),
        batch_size=32,
        learning_starts=200,
        buffer_size=2000,
        log_every=200,
        eval_every=0,
        checkpoint_every=0,
    )
    plan = rep.make_plan(cfg, levels=[1, 3], seeds=1, steps=400, episodes=4)
    real = training.train

    def train(cfg, run_dir, **kw):
        if cfg.level == 3:
            raise KeyboardInterrupt
        return real(cfg, run_dir, **kw)

    monkeypatch.setattr(training, "train", train)
    with pytest.raises(KeyboardInterrupt):
        rep.reproduce(plan, tmp_path / "out")
    res = json.loads((tmp_path / "out" / "results.json").read_text())
    assert not res["complete"] and [e["level"] for e in res["levels"]] == [1]
    report = (tmp_path / "out" / "report.md").read_text()
    assert "Partial report: level 1 of 1, 3 done" in report
    assert "was not run: no comparison" in report  # no level 3 yet
    run = res["levels"][0]["runs"][0]
    assert run["best"] is None and run["test"]["episodes"] == 4  # eval_every 0: final model


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--levels", "5"], "invalid choice: 5"),
        (["--levels", "1", "1"], "each once"),
        (["--seeds", "0"], "--seeds: 0 is out of range"),
        (["--episodes", "0"], "--episodes: 0 is out of range"),
        (["--jobs", "0"], "--jobs: 0 is out of range"),
        (["--steps", "10", "--paper-scale"], "not allowed with argument --steps"),
        (["--hyperparams", "level=2"], "reproduce sets level, seed and steps"),
        (["--hyperparams", "cycle_s=0.5"], "flies each level's cycle"),
        (["--config", "CYCLE"], "each level's own operating cycle"),
        (["--hyperparams", "n_envs=0"], "n_envs"),
        (["--out-dir", "FILE/sub"], "cannot be written"),
        (["--out-dir", "FULL"], "is not empty"),
        (["--jobs", "2", "--out-dir", "FULL"], "is not empty"),  # no plan.json: not a Ray run's
        (["--jobs", "2", "--address", "auto"], "--jobs sizes the local Ray"),
        (["--out-dir", "FILE"], "is a file"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, monkeypatch, args, needle):
    monkeypatch.chdir(tmp_path)  # the default --out-dir would be ./runs/reproduce
    (tmp_path / "FILE").write_text("x")
    (tmp_path / "FULL").mkdir()
    (tmp_path / "FULL" / "old.txt").write_text("x")
    (tmp_path / "CYCLE").write_text("cycle_s = 0.5\n")
    args = [str(tmp_path / a) if a in ("FILE/sub", "FULL", "FILE", "CYCLE") else a for a in args]
    before = sorted(p.name for p in tmp_path.iterdir())
    # a tiny experiment, should the check be missing (later flags replace these)
    tiny = [
        "--levels",
        "1",
        "--seeds",
        "1",
        "--steps",
        "64",
        "--episodes",
        "2",
        "--no-progress",
        "--hyperparams",
        "n_envs=2",
        "eval_episodes=2",
    ]
    rc, out, err = run_cli(["reproduce", *tiny, *args])
    assert rc == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and needle in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


# ------------------------------------------------ --jobs N: a local Ray, continuable


def rerun_into(experiment, out) -> tuple[int, str, str]:
    """The fixture's command again, into ``out``."""
    args = list(experiment["args"])
    args[args.index("--out-dir") + 1] = str(out)
    return run_cli(args)


def without(d: dict, keys: tuple[str, ...]) -> dict:
    return {k: v for k, v in d.items() if k not in keys}


def test_jobs_runs_on_a_local_ray_and_the_same_command_continues(experiment, tmp_path):
    """``--jobs 2``'s runs are Ray tasks (plan.json and each run's record in the sweep's
    resume store, records/); the
    same command into that folder trains nothing again: a run whose record is missing is
    evaluated again from its finished training, the others read back, the same numbers."""
    import shutil

    out = tmp_path / "again"
    shutil.copytree(experiment["out"], out)
    assert json.loads((out / "plan.json").read_text())["episodes"] == EPISODES
    runs = sorted(out.glob("level*/seed*"))
    assert len(runs) == len(LEVELS) * SEEDS
    records = [out / "records" / f"{r.parent.name}-{r.name}.json" for r in runs]
    assert all(json.loads(p.read_text())["status"] == "ok" for p in records)
    assert not list(out.glob("level*/seed*/experiment_run.json"))  # no second store
    records[0].unlink()  # its task lost after training, say
    stamps = {r: (r / "final_model.zip").stat().st_mtime_ns for r in runs}
    for kept in (3, 4):
        rc, _, err = rerun_into(experiment, out)
        assert rc == 0, err
        assert f"{kept} of 4 runs finished before: kept" in err
        assert {r: (r / "final_model.zip").stat().st_mtime_ns for r in runs} == stamps
        res = json.loads((out / "results.json").read_text())
        assert res["complete"]
        clock = ("train_s", "test_s", "wall_s")  # how long it took this time
        for old, new in zip(experiment["results"]["levels"], res["levels"], strict=True):
            assert without(new["sac"], clock) == without(old["sac"], clock)
            assert [without(r["test"], clock) for r in new["runs"]] == [
                without(r["test"], clock) for r in old["runs"]
            ]
    assert json.loads(records[0].read_text())["run"]["run_dir"] == "level1/seed0"


def test_a_folder_of_another_plan_is_refused(experiment, tmp_path):
    import shutil

    out = tmp_path / "other"
    shutil.copytree(experiment["out"], out)
    args = list(experiment["args"])
    args[args.index("--out-dir") + 1] = str(out)
    args[args.index("--episodes") + 1] = "4"
    rc, _, err = run_cli(args)
    assert rc == 2
    assert (
        err.count("\n") == 1
        and "holds an experiment of another plan (episodes: 8 "
        "there, 4 now): rerun its own command to continue it"
        in err
    )


def test_jobs_without_ray_says_how_to_install(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray: ImportError
    rc, _, err = run_cli(["reproduce", "--jobs", "2", "--out-dir", str(tmp_path / "o")])
    assert rc == 2 and err.count("\n") == 1
    assert (
        "--jobs 2 runs the trainings as Ray tasks, and Ray is not installed: pip install "
        "fdm-explorer[sweep]" in err
    )
    assert not (tmp_path / "o").exists()


def test_ctrl_c_on_ray_prints_the_command_that_continues(tmp_path, monkeypatch):
    import fdm_explorer.sweeps.execute as execute
    from fdm_explorer.experiments import on_ray

    def interrupted(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(execute, "ray_map", interrupted)
    lines: list[str] = []
    with pytest.raises(KeyboardInterrupt):
        on_ray.run_tasks(
            print,
            [(1,)],
            ["t"],
            out=tmp_path / "o b",
            address=None,
            cpus=1,
            retries=0,
            done=print,
            command=["fdm-explorer", "reproduce", "--jobs", "2"],
            log=lines.append,
        )
    assert lines == [
        f"interrupted; the finished runs are kept, continue with: fdm-explorer "
        f"reproduce --jobs 2 --out-dir '{tmp_path / 'o b'}'"
    ]
