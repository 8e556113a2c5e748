"""``fdm-explorer sweep`` / ``report`` without running Ray: the sweep file's checks (one
line naming the bad key), the grid and its ids, the statistics against rliable's own,
the table, the optional extra (no Ray: one line, exit 2; the rest of the package never
imports Ray or rliable)."""

from __future__ import annotations

import io
import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from cli_runner import run_cli  # noqa: E402

from fdm_explorer.sweeps import grid
from fdm_explorer.sweeps.shipped import PRESETS

GOOD = """\
name = "t"
baselines = ["pursuit-speed"]
[axes]
seed = [0, 1]
level = [1, 2]
[train]
n_envs = 4
[budget]
steps = 400
[test]
seed = 3
episodes = 8
[[compare]]
x = "sac"
y = "pursuit-speed"
"""


def parse(text: str, **kw):
    import tomllib

    return grid.parse_sweep(tomllib.loads(text), where="sweep file t.toml", text=text, **kw)


def test_grid_is_the_product_seed_last_with_stable_ids():
    s = parse(GOOD)
    assert [t.id for t in s.trials] == [
        "level1-seed0",
        "level1-seed1",
        "level2-seed0",
        "level2-seed1",
    ]
    assert [t.config.level for t in s.trials] == [1, 1, 2, 2]
    assert all(t.config.steps == 400 and t.config.n_envs == 4 for t in s.trials)
    assert {t.task for t in s.trials} == {"level 1", "level 2"}
    specs = grid.specs(s)
    assert [x["id"] for x in specs if x["kind"] == "baseline"] == [
        "baseline-pursuit-speed-level1",
        "baseline-pursuit-speed-level2",
    ]
    assert s.compare == ({"x": "sac", "y": "pursuit-speed", "metric": "tracking_success_rate"},)


def test_budget_per_level_and_override():
    s = parse(GOOD.replace("steps = 400", "steps = {1 = 100, 2 = 200}"))
    assert [t.config.steps for t in s.trials] == [100, 100, 200, 200]
    assert [t.config.steps for t in parse(GOOD, steps=64).trials] == [64] * 4


def test_method_axes_and_comparison_by_axis_values():
    text = GOOD.replace("level = [1, 2]", "level = [1]\nlearning_rate = [1e-3, 3e-4]")
    text = text.replace('x = "sac"', "x = {learning_rate = 1e-3}")
    s = parse(text)
    assert s.method_axes == ["learning_rate"]
    assert s.compare[0]["x"] == "sac (learning_rate=0.001)"
    with pytest.raises(ValueError, match="'sac' is ambiguous"):
        parse(GOOD.replace("level = [1, 2]", "learning_rate = [1e-3, 3e-4]"))


@pytest.mark.parametrize(
    "change, message",
    [
        (("level = [1, 2]", "level = [1, 7]"), r"\[axes\] level = 7: .*level"),
        (("level = [1, 2]", "level = 2"), r"\[axes\] level = 2 must be a non-empty list"),
        (("level = [1, 2]", "level = [1, 1]"), "repeats a value"),
        (("level = [1, 2]", "lernrate = [1]"), r"unknown training setting\(s\) lernrate"),
        (("seed = [0, 1]\n", ""), r"\[axes\] seed is missing"),
        (("n_envs = 4", "n_envs = 0"), r"\[train\] .*n_envs"),
        (("n_envs = 4", "steps = 5"), r"\[train\] steps: the sweep sets it"),
        (("steps = 400", "steps = 0"), r"\[budget\] steps 0 must be an integer"),
        (("steps = 400", "steps = {1 = 100}"), "no budget for level 2"),
        (("episodes = 8", "episodes = 0"), r"\[test\] episodes 0"),
        (("seed = 3\n", "seed = -1\n"), r"\[test\] seed -1"),
        (('"pursuit-speed"]', '"pursuit-sped"]'), "unknown policy 'pursuit-sped'"),
        (('y = "pursuit-speed"', 'y = "pn"'), r"y = 'pn' is not 'sac' nor a baseline"),
        (('y = "pursuit-speed"', 'y = "random"\nmetric = "bha"'), "metric 'bha' is not one of"),
        (('name = "t"', 'name = "a b"'), "name = 'a b' must be"),
        (("[test]", "[tset]"), "unknown key 'tset'"),
        (
            ("level = [1, 2]", 'scenario = ["explorer", "/no/such.toml"]'),
            r"task scenario=/no/such.toml: .*/no/such.toml",
        ),
    ],
)
def test_bad_values_are_one_line_naming_the_key(change, message):
    with pytest.raises(ValueError, match=message) as exc:
        parse(GOOD.replace(*change))
    assert "\n" not in str(exc.value) and str(exc.value).startswith("sweep file t.toml")


def test_eval_seed_may_not_be_the_test_seed():
    with pytest.raises(ValueError, match="eval_seed = 3 is the test seed"):
        parse(GOOD.replace("n_envs = 4", "n_envs = 4\neval_seed = 3"))


def test_stats_match_rliable_and_are_reproducible():
    pytest.importorskip("rliable")
    from rliable import metrics

    from fdm_explorer.sweeps import stats as st

    rng = np.random.default_rng(1)
    for shape in ((5, 1), (7, 3), (4, 2), (1, 2)):
        x, y = rng.random(shape), rng.random((3, shape[1]))
        x[0, 0] = y[0, 0]  # a tie
        assert st.iqm(x) == pytest.approx(metrics.aggregate_iqm(x), abs=1e-12)
        assert st.improvement(x, y) == pytest.approx(
            metrics.probability_of_improvement(x, y), abs=1e-12
        )
    scores = {"a": rng.random((5, 2)), "b": np.array([[0.5, 0.7]])}
    np.random.seed(5)  # noqa: NPY002 (rliable resamples from numpy's global generator)
    first = st.iqm_mean(scores)
    np.random.seed(6)  # noqa: NPY002 (another state of it: the same intervals)
    assert st.iqm_mean(scores) == first
    x, y = rng.random((5, 2)), rng.random((3, 2))
    p = st.probability_of_improvement(x, y)
    np.random.seed(7)  # noqa: NPY002
    assert st.probability_of_improvement(x, y) == p and p["lo"] <= p["p"] <= p["hi"]
    a = first["a"]
    assert a["iqm_lo"] <= a["iqm"] <= a["iqm_hi"] and a["mean_lo"] <= a["mean"] <= a["mean_hi"]
    assert a["iqm_lo"] < a["iqm_hi"] and a["n"] == 10
    assert first["b"]["iqm_lo"] == first["b"]["iqm"] == first["b"]["iqm_hi"] == 0.6


def test_iqm_trims_a_quarter_rounded_down_as_rliable_at_every_size():
    """The trimmed count is a quarter of the scores rounded down (scipy's ``trim_mean``, which
    rliable's IQM is), also where a quarter is half-way or more between two counts."""
    pytest.importorskip("rliable")
    from rliable import metrics

    from fdm_explorer.sweeps import stats as st

    rng = np.random.default_rng(2)
    for n in range(1, 17):
        x = rng.random((n, 1))
        assert st.iqm(x) == pytest.approx(metrics.aggregate_iqm(x), abs=1e-12), n
    assert st.iqm(np.array([[0.0], [1.0], [2.0], [3.0], [10.0], [100.0]])) == 4.0  # one cut


def test_condition_stats_have_an_all_row_only_over_several_tasks():
    """Per method: one entry per task, and ``all`` (over the tasks) only where there is
    more than one task: a one-task table has no ``all`` row repeating its task's."""
    pytest.importorskip("rliable")
    from fdm_explorer.sweeps.stats import condition_stats

    rows = [
        {"method": m, "task": t, "seed": s, "status": "ok", "x": 0.1 * s + 0.05 * len(t)}
        for m in ("sac", "pursuit")
        for t in ("level1", "level22")
        for s in range(3)
    ]
    one = condition_stats(
        [r for r in rows if r["task"] == "level1"], ["sac", "pursuit"], ["level1"], "x"
    )
    assert [(e["method"], e["task"]) for e in one] == [("sac", "level1"), ("pursuit", "level1")]
    two = condition_stats(rows, ["sac"], ["level1", "level22"], "x")
    assert [e["task"] for e in two] == ["level1", "level22", "all"]
    assert two[-1]["n"] == 6


def test_without_ray_sweep_says_how_to_install(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    (tmp_path / "s.toml").write_text(GOOD)
    rc, out, err = run_cli(["sweep", str(tmp_path / "s.toml"), "--out-dir", str(tmp_path / "o")])
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and "pip install fdm-explorer[sweep]" in err
    assert not (tmp_path / "o").exists()


def test_sweep_cli_bad_input_is_exit_2(tmp_path):
    pytest.importorskip("ray")
    (tmp_path / "s.toml").write_text(GOOD.replace("level = [1, 2]", "level = [1, 9]"))
    rc, _, err = run_cli(["sweep", str(tmp_path / "s.toml"), "--out-dir", str(tmp_path / "o")])
    assert rc == 2 and err.count("\n") == 1 and "[axes] level = 9" in err
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "x").write_text("")
    (tmp_path / "s.toml").write_text(GOOD)
    rc, _, err = run_cli(["sweep", str(tmp_path / "s.toml"), "--out-dir", str(tmp_path / "o")])
    assert rc == 2 and "is not empty and holds no sweep" in err
    rc, _, err = run_cli(["report", str(tmp_path / "o")])
    assert rc == 2 and "holds no sweep" in err


def test_a_folder_of_another_sweep_is_refused_naming_what_differs(tmp_path):
    """The plan is compared, not the file's bytes: a comment or a reordered table
    continues the sweep; a changed value or --steps is refused, naming the setting."""
    from fdm_explorer.sweeps.table import prepare_out

    out = tmp_path / "o"
    (tmp_path / "t.toml").write_text(GOOD)
    prepare_out(out, parse(GOOD), {})
    prepare_out(out, parse(GOOD), {})  # the same sweep: continued
    commented = "# the same grid, commented\n" + GOOD.replace("[test]", "[test]  # held out")
    prepare_out(out, parse(commented), {})
    reordered = GOOD.replace("[train]\nn_envs = 4\n", "") + "[train]\nn_envs = 4\n"
    prepare_out(out, parse(reordered), {})
    with pytest.raises(
        ValueError,
        match=r"holds another sweep \(\[test\] episodes: 8 before, "
        r"9 now\)",
    ) as exc:
        prepare_out(out, parse(GOOD.replace("episodes = 8", "episodes = 9")), {})
    assert "\n" not in str(exc.value)
    with pytest.raises(ValueError, match=r"\[budget\] steps: 400 before, 10 now"):
        prepare_out(out, parse(GOOD, steps=10), {"steps": 10})
    with pytest.raises(ValueError, match=r"\[train\] learning_rate: 0.001 before, 0.0003 now"):
        prepare_out(out, parse(GOOD.replace("n_envs = 4", "n_envs = 4\nlearning_rate = 3e-4")), {})
    assert (out / "sweep.toml").read_text() == GOOD  # the file as first given, kept


def test_a_train_seed_beside_the_seed_axis_is_refused():
    with pytest.raises(
        ValueError,
        match=r"\[train\] seed: the training seeds are \[axes\] "
        "seed",
    ) as exc:
        parse(GOOD.replace("n_envs = 4", "n_envs = 4\nseed = 7"))
    assert str(exc.value).startswith("sweep file t.toml") and "\n" not in str(exc.value)


def test_table_has_a_row_per_task_pending_until_recorded(tmp_path):
    from fdm_explorer.sweeps import trial as tr
    from fdm_explorer.sweeps.table import read_table, write_table

    s = parse(GOOD)
    spec = grid.specs(s)[0]
    tr.record_failure(tmp_path, spec, "RuntimeError: boom", 3, final=True)
    write_table(tmp_path, s)
    rows = read_table(tmp_path)
    assert [r["trial"] for r in rows] == [x["id"] for x in grid.specs(s)]
    assert rows[0]["status"] == "failed" and rows[0]["error"] == "RuntimeError: boom"
    assert rows[0]["attempts"] == 3 and rows[0]["retries"] == 2
    assert {r["status"] for r in rows[1:]} == {"pending"}
    assert rows[1]["level"] == 1 and rows[1]["seed"] == 1


#: What must not pull in Ray or rliable (nor what only they need).
LIGHT_IMPORTS = [
    "import fdm_explorer",
    "import gymnasium as gym, fdm_explorer; gym.make('fdm_explorer/Explorer-v0')",
    "from fdm_explorer.cli import build_parser; build_parser()",
    "from fdm_explorer.learning import train",
    "from fdm_explorer.evaluation import runner",
]


@pytest.fixture(scope="module")
def imported_in_turn() -> dict[str, list[str]]:
    """Each of :data:`LIGHT_IMPORTS` run in turn in one fresh interpreter (one start for
    all): the heavy modules loaded by then. One that loaded Ray shows it, and so do the
    ones after it."""
    check = textwrap.dedent("""
        import json, sys
        got = {}
        for code in json.loads(sys.argv[1]):
            exec(code, {})
            got[code] = [m for m in ("ray", "rliable", "arch", "pandas") if m in sys.modules]
        print(json.dumps(got))
    """)
    done = subprocess.run(
        [sys.executable, "-c", check, json.dumps(LIGHT_IMPORTS)],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("code", LIGHT_IMPORTS)
def test_the_package_does_not_import_ray_or_rliable(code, imported_in_turn):
    assert imported_in_turn[code] == []


LINKED = GOOD.replace(
    "level = [1, 2]",
    """\
backend = [{name = "twin", dynamics = "kinematic", aircraft = "f16-twin"},
           {name = "paper", dynamics = "kinematic", aircraft = "paper-ucav"}]""",
).replace("[train]", '[train]\nscenario = "explorer-f16"\nlevel = 3')


def test_a_linked_axis_sets_its_settings_together():
    s = parse(LINKED)
    assert [t.id for t in s.trials] == [
        "backend=twin-seed0",
        "backend=twin-seed1",
        "backend=paper-seed0",
        "backend=paper-seed1",
    ]
    assert [t.config.aircraft for t in s.trials] == ["f16-twin"] * 2 + ["paper-ucav"] * 2
    assert s.task_axes == ["backend"] and s.trials[0].task == "backend=twin"
    assert [x["cpus"] for x in grid.specs(s)][:4] == [1, 1, 1, 1]
    s4 = parse(LINKED.replace('aircraft = "f16-twin"}', 'aircraft = "f16-twin", cpus = 4}'))
    assert [x["cpus"] for x in grid.specs(s4)][:4] == [4, 4, 1, 1]
    assert s4.trials[0].config.aircraft == "f16-twin" and s4.trials[0].id == s.trials[0].id
    with pytest.raises(ValueError, match=r"\[axes\] backend twin: cpus 0 must be"):
        parse(LINKED.replace('aircraft = "f16-twin"}', 'aircraft = "f16-twin", cpus = 0}'))
    with pytest.raises(ValueError, match="task backend=paper: unknown aircraft profile"):
        parse(LINKED.replace('"paper-ucav"', '"no-such-aircraft"'))
    with pytest.raises(ValueError, match="every value a table"):
        parse(
            LINKED.replace(
                '{name = "paper", dynamics = "kinematic", aircraft = "paper-ucav"}', '"paper"'
            )
        )


def test_test_on_flies_every_policy_on_each_test_task():
    text = (
        GOOD.replace("level = [1, 2]", 'target = ["random", "weave"]')
        .replace(
            "episodes = 8",
            'episodes = 8\non = [{name = "weave", target = "weave"}, '
            '{name = "evasive", target = "evasive"}]',
        )
        .replace('x = "sac"', 'x = {target = "random"}')
    )
    s = parse(text)
    assert s.compare[0]["x"] == "sac (target=random)"
    assert s.task_axes == [] and s.method_axes == ["target"]
    t = s.trials[0]
    assert t.method == "sac (target=random)"
    assert [(n, c["target"], k) for n, c, k in t.tests] == [
        ("weave", "weave", "on weave"),
        ("evasive", "evasive", "on evasive"),
    ]
    base = [x for x in grid.specs(s) if x["kind"] == "baseline"]
    assert [(x["id"], x["tests"][0]["config"]["target"]) for x in base] == [
        ("baseline-pursuit-speed-on-weave", "weave"),
        ("baseline-pursuit-speed-on-evasive", "evasive"),
    ]
    with pytest.raises(ValueError, match=r"\[test\] on 'x': give task settings only"):
        parse(
            text.replace('{name = "weave", target = "weave"}', '{name = "x", learning_rate = 0.1}')
        )
    with pytest.raises(ValueError, match=r"\[test\] on 'x': .*target"):
        parse(text.replace('{name = "weave", target = "weave"}', '{name = "x", target = "wobble"}'))


@pytest.mark.parametrize(
    "name, trials, tasks",
    [
        ("smoke", 4, 8),
        ("paper", 20, 44),
        ("fidelity", 6, 10),
        ("targets", 12, 24),
        ("overlap", 6, 7),
        ("overlap-twin", 10, 11),
        ("twin", 5, 7),
        ("generalist", 20, 44),
    ],
)
def test_the_shipped_sweeps_parse_by_name_and_by_path(name, trials, tasks):
    s = grid.load_sweep(name)  # a preset, by name
    assert len(s.trials) == trials and len(grid.specs(s)) == tasks
    assert s.compare
    assert grid.load_sweep(PRESETS / f"{name}.toml").trials == s.trials


def test_every_shipped_sweep_is_parsed_above():
    listed = {"smoke", "paper", "fidelity", "targets", "overlap", "overlap-twin", "twin"}
    listed |= {"generalist"}
    assert {p.stem for p in PRESETS.glob("*.toml")} == listed


def test_the_sweep_commands_help_names_every_shipped_preset(capsys):
    from fdm_explorer.cli import main

    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert all(p.stem in text for p in PRESETS.glob("*.toml")), text


def test_an_unknown_sweep_name_is_one_line_naming_the_presets():
    with pytest.raises(ValueError, match=r"sweep 'nosuch': no such file or preset \(shipped: "):
        grid.load_sweep("nosuch")


def test_progress_live_on_a_terminal_plain_lines_elsewhere():
    from fdm_explorer.sweeps.execute import Tally
    from fdm_explorer.sweeps.progress import View, status_line

    t = Tally(
        total=8,
        skipped=2,
        done=3,
        failed=1,
        retried=2,
        running=2,
        walls=[10.0, 20.0, 30.0],
        best=(0.75, "level3-seed1"),
        slots=2,
    )
    line = status_line(t)
    assert line.startswith(
        "done 5/8 (2 before), running 2, failed 1, retried 2; best level3-seed1 (75.0% tracking);"
    )
    assert line.endswith("ETA 20 s")  # 2 left x 20 s mean / 2 CPUs

    class Tty(io.StringIO):
        def isatty(self):
            return True

    plain = io.StringIO()
    view = View(stream=plain)
    view(t, None)
    view(t, "level1-seed0: done in 3 s")
    view.close()
    assert plain.getvalue() == f"fdm-explorer: sweep: level1-seed0: done in 3 s [{line}]\n"
    tty = Tty()
    view = View(stream=tty)
    assert view.live is not None
    view(t, "level1-seed0: done in 3 s")
    view.close()
    assert "sweep: level1-seed0: done in 3 s" in tty.getvalue()


def test_report_of_a_partial_sweep_reads_every_number_from_the_table(tmp_path, monkeypatch):
    """Two of four trials and one baseline finished (records written by hand): the report
    says which are missing, its SAC row is those two seeds' numbers, and it is the same
    when written again; without rliable, report says how to install it."""
    pytest.importorskip("rliable")
    from fdm_explorer.files import write_json
    from fdm_explorer.sweeps import trial as tr
    from fdm_explorer.sweeps.report import write_report
    from fdm_explorer.sweeps.table import prepare_out, write_table

    s = parse(GOOD)
    prepare_out(tmp_path, s, {})
    specs = {x["id"]: x for x in grid.specs(s)}
    (tmp_path / "records").mkdir()
    for tid, track in (
        ("level1-seed0", 0.25),
        ("level1-seed1", 0.75),
        ("baseline-pursuit-speed-level1", 1.0),
    ):
        spec = specs[tid]
        row = {
            **tr.base_row(spec, spec.get("policy", "sac"), spec["tests"][0]),
            "status": "ok",
            "attempts": 1,
            "host": "h",
            "wall_s": 1.0,
            "tracking_success_rate": track,
            "capture_rate": track / 2,
            "mar": -track,
        }
        write_json(tr.record_path(tmp_path, tid), {"status": "ok", "rows": [row]})
    write_table(tmp_path, s)
    report = write_report(tmp_path).read_text()
    assert "Finished: 3 of 6; not run yet: level2-seed0, level2-seed1" in report
    assert "| sac | level 1 | 2 | 50.0 % [25.0 %, 75.0 %] | 50.0 % [25.0 %, 75.0 %] |" in report
    assert "| pursuit-speed | level 1 | 1 | 100.0 % [100.0 %, 100.0 %] |" in report
    assert "| sac | pursuit-speed | tracking_success_rate | 1 | 0.000 [0.000, 0.000] |" in report
    assert write_report(tmp_path).read_text() == report
    monkeypatch.setitem(sys.modules, "rliable", None)
    monkeypatch.setitem(sys.modules, "rliable.library", None)
    rc, _, err = run_cli(["report", str(tmp_path)])
    assert rc == 2 and err.count("\n") == 1 and "pip install fdm-explorer[sweep]" in err


def test_the_start_line_gives_the_cpus_the_trials_ask():
    from fdm_explorer.cli.sweep import cpus_per_trial

    assert cpus_per_trial(grid.load_sweep("smoke")) == "1"
    assert cpus_per_trial(grid.load_sweep("overlap-twin")) == "1-2"  # overlapped: 2


def test_the_generalist_sweep_trains_with_the_fast_settings():
    """generalist.toml repeats fast.toml's settings (a sweep's [train] takes no file)."""
    from fdm_explorer.learning import train as training

    fast, base = training.load_config("fast").to_dict(), training.TrainConfig().to_dict()
    changed = {k for k in fast if fast[k] != base[k]}
    for t in grid.load_sweep("generalist").trials:
        got = t.config.to_dict()
        assert {k: got[k] for k in changed} == {k: fast[k] for k in changed}, t.id
        assert got["target"] == "mixture"
