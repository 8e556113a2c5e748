"""The report of the transfer study (:mod:`fdm_explorer.experiments.transfer`):
``report.md`` and ``transfer.png`` written from what ``results.json`` holds (the study's
level and target from its ``study`` record), every sentence from the numbers.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from fdm_explorer.reports.summary import fmt

#: Evaluation metrics of the report: key, label, kind
#: (:func:`~fdm_explorer.reports.summary.fmt`).
METRICS = (
    ("tracking_success_rate", "tracking success", "rate"),
    ("capture_rate", "capture rate", "rate"),
    ("out_of_bounds", "out of bounds", "rate"),
    ("crashed", "crashed", "rate"),
    ("mean_distance_m", "mean distance [m]", "distance"),
    ("nz_max_abs", "max abs nz [g]", "time"),
    ("mar", "MAR", "ratio"),
)


def cost_text(cost: dict[str, Any] | None) -> str:
    """A training cost as the report and the log write it: env steps and wall time [s]."""
    if cost is None:
        return "training cost n/a"
    return f"{fmt('count', cost['timesteps'])} env steps, {fmt('wall', cost['train_s'])} s"


# --------------------------------------------------------------------------- outputs


def plot_transfer(results: dict[str, Any], path: Path) -> Path:
    """Grouped bars: each arm's tracking success on each back end; the arm labels carry
    the training cost (env steps, wall-clock)."""
    import numpy as np

    from fdm_explorer.reports.plots import plt, save_figure

    arms = results["arms"]
    backends = results["study"]["backends"]
    fig, ax = plt.subplots(figsize=(2.2 + 1.9 * len(arms), 4.2))
    width = 0.8 / len(backends)
    x = np.arange(len(arms))
    for j, b in enumerate(backends):
        vals = [
            100.0
            * next(e["tracking_success_rate"] for e in a["evaluations"] if e["backend"] == b["key"])
            for a in arms
        ]
        bars = ax.bar(x + (j - (len(backends) - 1) / 2) * width, vals, width, label=b["label"])
        ax.bar_label(bars, fmt="%.1f", fontsize=8)
    labels = [
        f"{a['key']}: {a['label']}\n"
        + cost_text(a["cost"]).replace(", ", "\n")
        + (
            f"\n(with {a['init_from']}: " + cost_text(a["cumulative_cost"]) + ")"
            if a["init_from"]
            else ""
        )
        for a in arms
    ]
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylabel("tracking success [%]")
    ax.set_ylim(0, 105)
    st = results["study"]
    ax.set_title(
        f"Transfer, level {st['level']}, {_target_text(st['target'])}: "
        f"{st['episodes']:,} "
        f"held-out episodes (seed {results['study']['test_seed']}) per bar",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def _target_text(target: str | None) -> str:
    """The study's target as the titles write it (None: each scenario's own)."""
    return "each scenario's own target" if target is None else f"{target} target"


def _row(name: str, e: dict[str, Any], cost: str = "") -> str:
    return (
        f"| {name} | {e['backend']} | "
        + " | ".join(fmt(kind, e[key]) for key, _, kind in METRICS)
        + (f" | {cost} |" if cost else " |")
    )


def report_markdown(results: dict[str, Any]) -> str:
    """The report of ``results`` (what :func:`~fdm_explorer.experiments.transfer.transfer`
    returns / ``results.json``)."""
    st = results["study"]
    lines = [
        f"# Transfer study: kinematic models and JSBSim's F-16 (level {st['level']}, "
        f"{_target_text(st['target'])})",
        "",
    ]
    if results["command"]:
        lines += ["```", results["command"], "```", ""]
    lines += [
        f"Started {results['created']}, finished {results.get('finished', '-')}; wall "
        f"time {results.get('wall_s', 0.0):,.0f} s on {results['machine']['cpus']} CPUs "
        f"({results['machine']['platform']}).",
        "",
        "Versions: " + ", ".join(f"{k} {v}" for k, v in results["versions"].items()) + ".",
        "",
    ]
    if not results["complete"]:
        lines += ["**Partial report: the study has not finished.**", ""]
    changed = ", ".join(f"{k} {json.dumps(v)}" for k, v in st["changed"].items())
    lines += [
        "## Arms",
        "",
        "Training settings: the project's"
        + (f" except {changed}" if changed else "")
        + "; each arm's agent is its validation-selected best model. "
        "Cost: the arm's own training run (wall-clock: training and its validation); "
        "cumulative: with the run it was fine-tuned from.",
        "",
        "| arm | trained on | dynamics | aircraft | scenario | from | env steps | "
        "gradient steps | wall [s] | cumulative env steps | cumulative wall [s] |",
        "|---|---|---|---|---|---|---:|---:|---:|---:|---:|",
    ]
    for a in results["arms"]:
        c, cc = a["cost"] or {}, a["cumulative_cost"] or {}
        lines.append(
            f"| {a['key']} | {a['label']} | {a['dynamics']} | {a['aircraft']} | "
            f"{a['scenario']} | {_source(a)} | "
            f"{fmt('count', c.get('timesteps'))} | "
            f"{fmt('count', c.get('gradient_steps'))} | {fmt('wall', c.get('train_s'))}"
            f" | {fmt('count', cc.get('timesteps'))} | {fmt('wall', cc.get('train_s'))} |"
        )
    lines += [
        "",
        f"## Held-out test ({st['episodes']:,} episodes of seed {st['test_seed']}, "
        "the same initial states for every agent and back end)",
        "",
        f"Every agent flies the test scenario {st['baseline_scenario']!r} with the "
        "observation layout it was trained with; out of bounds and crashed are shares "
        "of the episodes.",
        "",
        "| agent | back end | " + " | ".join(label for _, label, _ in METRICS) + " |",
        "|---|---|" + "---:|" * len(METRICS),
    ]
    for a in results["arms"]:
        for e in a["evaluations"]:
            lines.append(_row(f"{a['key']}: {a['label']}", e))
    for b in results.get("baselines", []):
        for e in b["evaluations"]:
            lines.append(_row(f"{b['policy']} (baseline, {e['scenario']})", e))
    if results.get("shipped"):
        lines += [
            "",
            f"### Shipped agents ({st['shipped_episodes']:,} episodes of seed "
            f"{st['test_seed']}, those of `evaluate --episodes "
            f"{st['shipped_episodes']} --seed {st['test_seed']}`: episodes nest, so "
            f"their first {st['episodes']:,} are the episodes above)",
            "",
            "| agent | back end | " + " | ".join(label for _, label, _ in METRICS) + " |",
            "|---|---|" + "---:|" * len(METRICS),
        ]
        for a in results["shipped"]:
            for e in a["evaluations"]:
                lines.append(_row(f"{a['label']} ({cost_text(a['cost'])})", e))
    lines += [""] + paired_lines(results) + _findings(results)
    if results.get("figure"):
        lines += [f"![tracking success by arm and back end]({results['figure']})", ""]
    lines += ["## Training commands", ""]
    for a in results["arms"]:
        if a["train_command"]:
            lines += [
                f"Arm {a['key']} ({a['label']}), run directory [{a['run_dir']}]({a['run_dir']}/):",
                "",
                "```",
                a["train_command"],
                "```",
                "",
            ]
        else:
            prov = a.get("provenance")
            made = (
                (
                    f"; its run trained it on {prov['dynamics']}, {prov['aircraft']}, "
                    f"{prov['scenario']} ({prov['source']})"
                )
                if prov
                else "; its run is unknown (no config.toml or JSON report beside it)"
            )
            lines += [
                f"Arm {a['key']} ({a['label']}): not trained here, the given model "
                f"`{a['model']}` (sha256 {a['model_sha256'][:16]}...){made}.",
                "",
            ]
    lines += ["All numbers above are in [results.json](results.json).", ""]
    return "\n".join(lines)


def paired_lines(results: dict[str, Any]) -> list[str]:
    """Each arm against the best guidance law on the same back end and episodes, pair by
    pair (McNemar on tracking success, paired bootstrap intervals:
    :mod:`fdm_explorer.reports.paired`); nothing where the evaluations kept no per-episode
    outcomes (a study flown before they were kept)."""
    from fdm_explorer.reports.paired import compare, in_words

    def rows(e: dict[str, Any]) -> list[dict[str, Any]] | None:
        out = e.get("outcomes")
        if not out:
            return None
        return [
            {"tracking_success": t, "mean_reward": r}
            for t, r in zip(out["tracking_success"], out["mean_reward"], strict=True)
        ]

    best: dict[str, tuple[str, list[dict[str, Any]]]] = {}
    for b in results.get("baselines", []):
        if b["policy"] in ("random", "uniform"):
            continue
        for e in b["evaluations"]:
            have = best.get(e["backend"])
            r = rows(e)
            if r is not None and (
                have is None
                or e["tracking_success_rate"]
                > sum(x["tracking_success"] for x in have[1]) / len(have[1])
            ):
                best[e["backend"]] = (b["policy"], r)
    lines = []
    for a in results["arms"]:
        for e in a["evaluations"]:
            r, law = rows(e), best.get(e["backend"])
            if r is None or law is None or len(r) != len(law[1]):
                continue
            c = compare(r, law[1], f"arm {a['key']}", law[0])
            lines.append(f"- on {e['backend']}: {in_words(c)}")
    if not lines:
        return []
    return [
        "### Paired against the best guidance law",
        "",
        "Each arm and the guidance law of the highest tracking success on the same back "
        "end, episode by episode:",
        "",
        *lines,
        "",
    ]


def _source(arm: dict[str, Any]) -> str:
    """The "from" cell: the arm fine-tuned from, or for a given model the model its run
    started from (by its run's records)."""
    if arm.get("trained", True):
        return arm["init_from"] or "-"
    prov = arm.get("provenance")
    if prov is None:
        return "unknown"
    return Path(prov["init_model"]).name if prov["init_model"] else "-"


def _findings(results: dict[str, Any]) -> list[str]:
    """Sentences written from the numbers: the best arm per back end, and fine-tuning
    against JSBSim from scratch."""
    arms = {a["key"]: a for a in results["arms"]}
    lines = []
    for b in results["study"]["backends"]:
        scored = [(v, k) for k, a in arms.items() if (v := _tracking(a, b["key"])) is not None]
        if scored:
            top = max(v for v, _ in scored)
            best = [k for v, k in scored if v == top]
            lines.append(
                f"- On {b['label']}, the highest tracking success is arm"
                f"{'s' if len(best) > 1 else ''} {', '.join(best)}'s "
                f"({fmt('rate', top)})."
            )
    d = next((a for a in arms.values() if a["init_from"]), None)
    c = (
        next(
            (a for a in arms.values() if a["dynamics"] == d["dynamics"] and not a["init_from"]),
            None,
        )
        if d
        else None
    )
    bk = next(
        (b["key"] for b in results["study"]["backends"] if d and b["dynamics"] == d["dynamics"]),
        None,
    )
    dv, cv = (_tracking(a, bk) if a else None for a in (d, c))
    if d and c and dv is not None and cv is not None:
        diff = round(100.0 * (dv - cv), 1)
        rel = "above" if diff > 0 else "below" if diff < 0 else "equal to"
        cost = ""
        if d["cost"] and c["cost"]:
            cost = (
                f", with {fmt('count', d['cost']['timesteps'])} env steps on {bk} against "
                f"{fmt('count', c['cost']['timesteps'])}"
            )
        lines.append(
            f"- Fine-tuned arm {d['key']} on {bk}: {fmt('rate', dv)}, "
            f"{abs(diff):.1f} pp {rel} arm {c['key']} trained there from scratch "
            f"({fmt('rate', cv)}){cost}."
        )
    return lines + ([""] if lines else [])


def _tracking(arm: dict[str, Any], backend: str | None) -> float | None:
    """The arm's tracking success on ``backend`` (None if not evaluated there yet)."""
    return next(
        (e["tracking_success_rate"] for e in arm["evaluations"] if e["backend"] == backend), None
    )
