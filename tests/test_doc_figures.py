"""The figures the README and docs/limits.md, docs/jsbsim.md state, against the shipped
data they come from: a test here fails when the data changes and the text does not."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest

from fdm_explorer.studies import f16_results

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"


def text(name: str) -> str:
    """The file's text with its whitespace folded (a sentence may wrap anywhere)."""
    return " ".join((ROOT / name).read_text().split())


def pct(x: float) -> str:
    return f"{100.0 * x:.1f} %"


def f16_table() -> str:
    return f16_results.table(json.loads((DATA / "agents" / "sac-jsbsim-level3.json").read_text()))


@pytest.mark.parametrize("doc", ["README.md", "docs/jsbsim.md"])
def test_the_f16_results_table_is_the_shipped_reports(doc):
    """The table is ``python -m fdm_explorer.studies.f16_results``'s, from
    sac-jsbsim-level3.json."""
    assert f16_table() in (ROOT / doc).read_text()


def test_readme_kinematic_results_line_is_the_shipped_agents():
    rows = {
        r["policy"]: r
        for r in json.loads((DATA / "agents" / "sac-kinematic-level3.json").read_text())[
            "evaluations"
        ]["random"]
    }
    sac = rows["sac-kinematic-level3"]["tracking_success_rate"]
    readme = text("README.md")
    want = (
        f"the shipped SAC agent tracks in {pct(sac)} of the episodes, the best guidance "
        f"law (`pursuit-speed`) in {pct(rows['pursuit-speed']['tracking_success_rate'])}"
        f", the paper's random reference in {pct(rows['random']['tracking_success_rate'])}"
    )
    assert want in readme


def test_jsbsim_doc_baseline_figures_are_the_shipped_reports():
    rows = {
        r["policy"]: r
        for r in next(
            iter(
                json.loads((DATA / "agents" / "sac-jsbsim-level3.json").read_text())[
                    "evaluations"
                ].values()
            )
        )
    }
    doc = text("docs/jsbsim.md")
    sp, pb = rows["pursuit-speed"], rows["pursuit-bound"]
    assert (
        f"({pct(pb['tracking_success_rate'])} against {pct(sp['tracking_success_rate'])}"
    ) in doc
    oob = [r["terminations"].get("out_of_bounds", 0) / r["episodes"] for r in (pb, sp)]
    assert f"({pct(oob[0])} against {pct(oob[1])})" in doc


def test_twin_figures_are_twin_vs_jsbsim_json():
    rows = json.loads((DATA / "f16" / "twin-vs-jsbsim.json").read_text())["rows"]
    worst = max(abs(r["twin"]["tracking"] - r["jsbsim"]["tracking"]) for r in rows)
    assert f"within {100 * worst:.1f} points of JSBSim's" in text("docs/jsbsim.md")
    assert f"within {math.ceil(100 * worst)} points on the same" in text("docs/limits.md")


def test_limits_sustained_pull_figures_are_nz_envelope_txt():
    pulls = {
        (int(v), int(h)): float(g)
        for v, h, g in re.findall(
            r"(\d+) m/s\s+(\d+) m:\s+([\d.]+) g", (DATA / "nz-envelope.txt").read_text()
        )
    }
    doc = text("docs/limits.md")
    assert f"{pulls[(300, 3000)]:.2f} g at 300 m/s / 3 km" in doc
    assert f"{pulls[(250, 3000)]:.2f} g at 250 m/s / 3 km" in doc
    lo, hi = sorted((pulls[(250, 5000)], pulls[(300, 5000)]))
    assert f"{lo:.2f}–{hi:.2f} g at 5 km" in doc


def test_shipped_json_holds_no_machines_paths():
    """No absolute path of the machine that made them (paths relative to the checkout,
    or a name and a sha256)."""
    from fdm_explorer.portable import absolute_paths_in

    for path in sorted(DATA.rglob("*.json")):
        found = absolute_paths_in(json.loads(path.read_text()))
        assert not found, f"{path.relative_to(ROOT)}: {found[:3]}"


def test_relative_paths_strips_the_root_inside_strings(tmp_path):
    from fdm_explorer.portable import relative_paths

    root = tmp_path.resolve()
    obj = {
        "model": f"{root}/runs/a/best_model.zip",
        "cmd": f"train --init-model {root}/x.zip",
        "n": 3,
        "list": [str(root), "/elsewhere/y.zip"],
    }
    assert relative_paths(obj, root) == {
        "model": "runs/a/best_model.zip",
        "cmd": "train --init-model x.zip",
        "n": 3,
        "list": [".", "/elsewhere/y.zip"],
    }


def test_f16_clamp_and_aims_figures_are_the_shipped_data():
    """The worst |Nz| the README and limits.md state (over the report's 7000 JSBSim
    episodes, and of the adversarial search), and limits.md's figures of the agent."""
    rep = json.loads((DATA / "agents" / "sac-jsbsim-level3.json").read_text())
    rows = {r["policy"]: r for r in rep["evaluations"]["random-aircraft"]}
    worst = max(r["nz_max_abs"] for r in rows.values())
    search = max(
        float(m)
        for m in re.findall(
            r"^\S.*?\s\d+\s+([\d.]+)\s+[\d.]+\s", (DATA / "nz-search.txt").read_text(), re.M
        )
    )
    readme, limits = text("README.md"), text("docs/limits.md")
    assert f"(worst {worst:.2f} g" in readme and f"({search:.2f} g," in readme
    assert f"the worst is {worst:.2f} g" in limits and f"finds at most {search:.2f} g" in limits
    sac = rows["sac-jsbsim-level3"]
    diff = rep["paired_laws"]["random-aircraft"]["pursuit-bound"]["tracking_diff"]["diff"]
    twin = json.loads((DATA / "f16" / "twin-vs-jsbsim.json").read_text())["rows"][-1]["twin"]
    oob = sac["terminations"].get("out_of_bounds", 0) / sac["episodes"]
    for want in (
        f"tracks in {pct(sac['tracking_success_rate'])} of 1000",
        f"{100 * diff:.1f} points ahead of `pursuit-bound`",
        f"({pct(sac['capture_rate'])})",
        f"({pct(oob)})",
        f"({pct(twin['tracking'])} on the twin",
        f"({pct(rep['best_model']['tracking_success_rate'])} there)",
    ):
        assert want in limits, want


def test_the_f16_pipeline_and_validation_tables_are_the_shipped_report():
    rep = json.loads((DATA / "agents" / "sac-jsbsim-level3.json").read_text())
    assert f16_results.pipeline_table(rep) in (ROOT / "docs" / "f16-task.md").read_text()
