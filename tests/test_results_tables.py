"""``docs/results.md``'s tables are the shipped agents' reports, as
:mod:`fdm_explorer.studies.results_tables` writes them: a report flown again
(:mod:`fdm_explorer.studies.make_agents`) with the page left behind fails here."""

from __future__ import annotations

import pytest

from fdm_explorer.studies import results_tables as rt


def test_the_results_page_holds_the_reports_tables():
    text = rt.PAGE.read_text()
    found = rt.tables()
    assert set(found) == {"baselines-level3", "agents-level3", "tracking", "paper-sweep"}
    assert rt.rewrite(text, found) == text, "run python -m fdm_explorer.studies.results_tables"


def test_a_changed_report_changes_the_page():
    text = rt.PAGE.read_text()
    found = rt.tables()
    import re

    changed = {
        **found,
        "tracking": re.sub(r"\*\*[0-9.]+%\*\*", "**12.3%**", found["tracking"], count=1),
    }
    assert changed["tracking"] != found["tracking"]  # a SAC cell is there to change
    assert rt.rewrite(text, changed) != text


def test_a_missing_marker_is_named():
    with pytest.raises(ValueError, match="no <!-- table:tracking -->"):
        rt.rewrite("no tables here", {"tracking": "| x |"})


def test_the_paper_sweep_table_reads_the_results_table():
    rows = [
        {
            "status": "ok",
            "kind": "sac",
            "level": "3",
            "policy": "sac",
            "tracking_success_rate": str(v),
            "capture_rate": "1.0",
        }
        for v in (0.9, 0.95, 1.0)
    ]
    rows += [
        {
            "status": "ok",
            "kind": "baseline",
            "level": "3",
            "policy": p,
            "tracking_success_rate": str(v),
            "capture_rate": "1.0",
        }
        for p, v in (("pn", 0.3), ("pursuit", 0.97), ("pursuit-speed", 0.97))
    ]
    rows.append({**rows[0], "status": "failed", "tracking_success_rate": "0.0"})  # not counted
    table = rt.paper_sweep_table(rows)
    assert (
        "| 3 (0.4 s) | 3 | 95.0% [90.0%, 100.0%] | 100.0% [100.0%, 100.0%] | pursuit, "
        "pursuit-speed (97.0%) |" in table
    )
    assert "| 1 (" not in table  # a level without runs has no row
