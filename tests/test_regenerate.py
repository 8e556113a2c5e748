"""The one regenerate command (issue 25 item 4): a step is skipped while its inputs and
outputs hash as recorded, re-run when either changes, and --check finds a shipped number
that is not what the code flies."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pytest

from fdm_explorer.reports import regenerate as rg

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def tree(tmp_path, monkeypatch):
    """A checkout of one step: ``scripts/make.py`` writes ``data/out.txt`` from
    ``data/in.txt`` and counts its runs in ``runs.txt``."""
    (tmp_path / "scripts").mkdir()
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "in.txt").write_text("1\n")
    (tmp_path / "scripts" / "make.py").write_text(
        "from pathlib import Path\n"
        "Path('data/out.txt').write_text(str(2 * int(Path('data/in.txt').read_text())))\n"
        "r = Path('runs.txt'); r.write_text(str(int(r.read_text()) + 1 if r.exists() else 1))\n"
    )
    step = rg.Step(
        "double",
        ("{python}", "scripts/make.py"),
        ("scripts/make.py", "data/in.txt"),
        ("data/out.txt",),
    )
    monkeypatch.setattr(rg, "ROOT", tmp_path)
    monkeypatch.setattr(rg, "MANIFEST", tmp_path / "data" / "regenerate.json")
    monkeypatch.setattr(rg, "STEPS", (step,))
    monkeypatch.setattr(rg, "BY_NAME", {"double": step})
    return tmp_path


def runs(tree: Path) -> int:
    return int((tree / "runs.txt").read_text()) if (tree / "runs.txt").exists() else 0


def test_a_step_runs_once_then_is_skipped_until_an_input_or_output_changes(tree, capsys):
    assert rg.main([]) == 0 and runs(tree) == 1
    assert (tree / "data" / "out.txt").read_text() == "2"
    rec = json.loads((tree / "data" / "regenerate.json").read_text())["steps"]["double"]
    assert rec["command"] == "python scripts/make.py" and rec["wall_s"] >= 0
    assert rg.main([]) == 0 and runs(tree) == 1  # current: skipped
    assert "everything is current" in capsys.readouterr().out
    (tree / "data" / "in.txt").write_text("5\n")  # an input changed
    assert rg.main([]) == 0 and runs(tree) == 2
    assert (tree / "data" / "out.txt").read_text() == "10"
    (tree / "data" / "out.txt").write_text("hand-edited")  # an output changed
    rg.main(["--list"])
    assert "stale" in capsys.readouterr().out
    assert rg.main([]) == 0 and runs(tree) == 3
    assert rg.main(["double"]) == 0 and runs(tree) == 4  # named: run even if current


def publishing(tree: Path, monkeypatch, names: tuple[str, ...]) -> rg.Step:
    """The fixture's step made to write ``runs/study/report.md`` and publish ``names``."""
    (tree / "scripts" / "make.py").write_text(
        "from pathlib import Path\n"
        "d = Path('runs/study'); d.mkdir(parents=True, exist_ok=True)\n"
        "(d / 'report.md').write_text('# study ' + Path('data/in.txt').read_text())\n"
    )
    step = rg.Step(
        "double",
        ("{python}", "scripts/make.py"),
        ("scripts/make.py", "data/in.txt"),
        ("data/study/report.md",),
        publish=("runs/study", "data/study", names),
    )
    (tree / "data" / "study").mkdir()
    monkeypatch.setattr(rg, "STEPS", (step,))
    monkeypatch.setattr(rg, "BY_NAME", {"double": step})
    return step


def test_a_step_that_writes_a_run_folder_publishes_its_files_into_data(tree, monkeypatch):
    publishing(tree, monkeypatch, ("report.md",))
    assert rg.main([]) == 0
    assert (tree / "data" / "study" / "report.md").read_text() == "# study 1\n"
    rg.main([])  # current: the published file is the step's output
    (tree / "data" / "in.txt").write_text("7\n")
    assert rg.main([]) == 0
    assert (tree / "data" / "study" / "report.md").read_text() == "# study 7\n"


def test_a_file_the_step_did_not_write_stops_it_and_records_nothing(tree, monkeypatch):
    publishing(tree, monkeypatch, ("report.md", "figure.png"))
    with pytest.raises(SystemExit, match="double wrote no figure.png in runs/study"):
        rg.main([])
    assert not (tree / "data" / "regenerate.json").exists()
    assert not (tree / "data" / "study" / "report.md").exists()  # nothing half-published


def test_a_step_recorded_by_another_regenerate_meanwhile_is_kept(tree):
    """Two regenerate commands at once (a long training step and a short one): the one
    that ends last must not write back the manifest it read when it started."""
    (tree / "scripts" / "make.py").write_text(
        "import json\nfrom pathlib import Path\n"
        "Path('data/out.txt').write_text('2')\n"
        "m = Path('data/regenerate.json')\n"
        "m.write_text(json.dumps({'steps': {'other': {'wall_s': 1.0}}}))\n"
    )
    assert rg.main([]) == 0
    steps = json.loads((tree / "data" / "regenerate.json").read_text())["steps"]
    assert set(steps) == {"other", "double"}


def test_a_step_that_reads_a_training_steps_files_waits_for_it(tree, monkeypatch, capsys):
    """``make data`` on a fresh clone must not fail on a table of a sweep nobody ran yet."""
    (tree / "scripts" / "train.py").write_text("from pathlib import Path\nPath('data/in.txt')")
    trains = rg.Step("sweep", ("{python}", "scripts/train.py"), ("scripts/train.py",), (), True)
    double = rg.Step(
        "double",
        ("{python}", "scripts/make.py"),
        ("scripts/make.py",),
        ("data/out.txt",),
        after="sweep",
    )
    monkeypatch.setattr(rg, "STEPS", (trains, double))
    monkeypatch.setattr(rg, "BY_NAME", {"sweep": trains, "double": double})
    assert rg.main([]) == 0 and runs(tree) == 0  # waiting: not run, no failure
    rg.main(["--list"])
    assert "double             waiting for sweep" in capsys.readouterr().out
    assert rg.main(["sweep"]) == 0  # the training step, named
    assert rg.main([]) == 0 and runs(tree) == 1


def test_named_steps_run_in_the_order_of_steps_not_of_the_command_line(tree, monkeypatch):
    """A report step named before the step that rewrites its input would go stale at once."""
    (tree / "scripts" / "first.py").write_text(
        "from pathlib import Path\nPath('data/in.txt').write_text('4\\n')\n"
    )
    first = rg.Step("first", ("{python}", "scripts/first.py"), ("scripts/first.py",), ())
    double = rg.BY_NAME["double"]
    monkeypatch.setattr(rg, "STEPS", (first, double))
    monkeypatch.setattr(rg, "BY_NAME", {"first": first, "double": double})
    assert rg.main(["double", "first"]) == 0
    assert (tree / "data" / "out.txt").read_text() == "8"  # double ran after first
    assert rg.main([]) == 0 and runs(tree) == 1  # and is current


def test_a_failing_step_stops_in_one_line_and_records_nothing(tree):
    (tree / "scripts" / "make.py").write_text("raise SystemExit(3)\n")
    with pytest.raises(SystemExit, match="double failed \\(exit 3\\)"):
        rg.main([])
    assert not (tree / "data" / "regenerate.json").exists()


def test_deferred_steps_are_reported_not_checked(tree, capsys, monkeypatch):
    monkeypatch.setattr(rg, "STEPS", (rg.Step("double", ("x",), (), (), check="c"),))
    flown = []
    monkeypatch.setattr(rg, "CHECKS", {"c": lambda: flown.append(1) or ["off by one"]})
    assert rg.main(["--check"]) == 1 and flown == [1]
    assert "off by one" in capsys.readouterr().out
    assert rg.main(["--defer", "double", "--reason", "needs an hour of JSBSim"]) == 0
    assert rg.main(["--check"]) == 0 and flown == [1]
    assert "DEFERRED, not checked: needs an hour of JSBSim" in capsys.readouterr().out


def test_check_finds_a_shipped_number_that_is_not_flown(tmp_path, monkeypatch):
    """The level-3 report with one figure changed by a hair: --check names it."""
    agents = tmp_path / "data" / "agents"
    agents.mkdir(parents=True)
    for name in ("sac-kinematic-level3.zip", "sac-kinematic-level3.json"):
        shutil.copy(REPO / "data" / "agents" / name, agents / name)
    rep = json.loads((agents / "sac-kinematic-level3.json").read_text())
    rep["evaluations"]["random"][-1]["mar"] += 1e-9
    (agents / "sac-kinematic-level3.json").write_text(json.dumps(rep))
    monkeypatch.setattr(rg, "ROOT", tmp_path)
    problems = rg.check_kinematic_agents()
    assert len(problems) == 1 and ": mar shipped" in problems[0], problems


def test_every_step_names_inputs_that_exist_and_the_checkout_has_them():
    for step in rg.STEPS:
        assert rg.files_of(step.inputs), step.name
        assert step.command[0] == "{python}"
    assert sys.executable


MODULE = '''"""A module."""


def f(x: float, y: int = 2) -> float:
    """Scaled."""
    return x * y  # twice
'''


@pytest.mark.parametrize(
    "same",
    [
        MODULE.replace("    return x * y  # twice", "    return (\n        x * y\n    )"),
        MODULE.replace('"""Scaled."""', '"""Scaled by ``y``: a longer docstring."""'),
        MODULE.replace("x: float, y: int = 2) -> float", "x, y=2)"),
        MODULE.replace('"""A module."""\n', ""),
    ],
)
def test_form_alone_leaves_a_step_current(tmp_path, same):
    """Formatting, comments, docstrings and annotations do not change what a module
    computes, so they do not change its digest."""
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text(MODULE)
    b.write_text(same)
    assert rg.behaviour(a) == rg.behaviour(b)


@pytest.mark.parametrize(
    "other",
    [
        MODULE.replace("y: int = 2", "y: int = 3"),
        MODULE.replace("x * y", "x + y"),
        MODULE.replace('    """Scaled."""\n', '    """Scaled."""\n    print(x)\n'),
    ],
)
def test_a_change_of_behaviour_makes_it_stale(tmp_path, other):
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text(MODULE)
    b.write_text(other)
    assert rg.behaviour(a) != rg.behaviour(b)


def test_check_fails_on_a_stale_step_and_on_one_never_run(tree, capsys):
    """--check holds the shipped files to the code: a step whose input changed since it
    ran, or one that never ran, fails it by name."""
    assert rg.main(["--check"]) == 1
    assert "double: NEVER RUN" in capsys.readouterr().out
    assert rg.main([]) == 0 and rg.main(["--check"]) == 0
    (tree / "data" / "in.txt").write_text("2\n")
    assert rg.main(["--check"]) == 1
    assert "double: STALE" in capsys.readouterr().out


def test_the_shipped_data_is_current():
    """Every step of the checkout is current (or waits on a training step), so every shipped
    number is what this code flies, e.g. the JSBSim report's 7000 episodes' |Nz| that
    tests/test_nz_clamp.py relies on."""
    manifest = rg.load_manifest()
    states = {s.name: rg.state(s, manifest) for s in rg.STEPS}
    assert all(v in ("current", "waiting") for v in states.values()), states
