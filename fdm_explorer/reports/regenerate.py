"""Every shipped number from one command: ``python -m fdm_explorer.reports.regenerate``.

Each file under ``data/`` (and the docs tables written from them) is made by one step of
:data:`STEPS`, run from the checkout's root. A step is up to date when the sha256 of its
inputs (script, models, the package code that flies it) and outputs are those recorded in
``data/regenerate.json``; ``regenerate`` runs the others (or those named) in order, and
``--list`` shows each step's state. ``--check`` (CI) writes nothing: it flies each step's
fast subset again and compares it figure by figure (exit 1 on a difference); a step
``--defer``-ed is reported, not checked. Steps that train (``transfer``, ``sweep-paper``,
``sweep-twin``) run only when named, then copy their report into ``data/``; a step that
reads one's files waits until it has run."""

from __future__ import annotations

import argparse
import ast
import hashlib
import json
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
MANIFEST = ROOT / "data" / "regenerate.json"

#: Package code that flies a kinematic evaluation (JSBSim's modules left out).
KINEMATIC_CODE = (
    "fdm_explorer/config/*.py",
    "fdm_explorer/core/*.py",
    "fdm_explorer/sim/*.py",
    "fdm_explorer/policies/*.py",
    "fdm_explorer/evaluation/*.py",
    "fdm_explorer/dynamics/__init__.py",
    "fdm_explorer/dynamics/base.py",
    "fdm_explorer/dynamics/envelope.py",
    "fdm_explorer/dynamics/kinematic.py",
    "fdm_explorer/scenarios/*.toml",
    "aircraft/*.toml",
    "fdm_explorer/reports/paired.py",
)
#: ... and a JSBSim one.
JSBSIM_CODE = (
    *KINEMATIC_CODE,
    "fdm_explorer/dynamics/jsbsim_*.py",
    "fdm_explorer/dynamics/autopilot/*.py",
)


@dataclass(frozen=True)
class Step:
    """One regeneration step: ``command`` (run from the root; ``{python}`` is this
    interpreter), the globs of its ``inputs`` and ``outputs``, whether it trains, and the
    fast ``check`` of :func:`check` (None: no subset fast enough)."""

    name: str
    command: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    trains: bool = False
    check: str | None = None
    stdout: str | None = None  # the file the command's standard output goes to
    #: (folder the command writes, folder under data/, file paths under the first) copied
    #: once it succeeds
    publish: tuple[str, str, tuple[str, ...]] | None = None
    #: the training step whose published files it reads: left out of a plain run until
    #: that step has run
    after: str | None = None


def sweep_step(
    preset: str, trials: tuple[str, ...], curves: tuple[str, ...] = ("curves_all.png",)
) -> Step:
    """A shipped sweep (``fdm-explorer sweep PRESET`` into ``runs/sweep-PRESET``), its
    report, table, figures (its learning ``curves``: one per task) and the validation
    history of each of ``trials`` published into ``data/sweep-PRESET``."""
    run, data = f"runs/sweep-{preset}", f"data/sweep-{preset}"
    return Step(
        f"sweep-{preset}",
        ("{python}", "-m", "fdm_explorer.cli", "sweep", preset, "--out-dir", run, "--no-progress"),
        (
            f"fdm_explorer/sweeps/presets/{preset}.toml",
            "fdm_explorer/sweeps/*.py",
            "fdm_explorer/learning/*.py",
            *KINEMATIC_CODE,
        ),
        (f"{data}/*.csv", f"{data}/report.md", f"{data}/*.png", f"{data}/trials/*/*.json"),
        trains=True,
        publish=(
            run,
            data,
            (
                "report.md",
                "results.csv",
                "sweep.toml",
                "sweep.json",
                *curves,
                "profile_capture_rate.png",
                "profile_tracking_success_rate.png",
                *(f"trials/{t}/evaluations.json" for t in trials),
            ),
        ),
    )


def convergence_step(preset: str) -> Step:
    """The steps to each validation bar of every trial of a shipped sweep's data."""
    data = f"data/sweep-{preset}"
    return Step(
        f"{preset}-convergence",
        (
            "{python}",
            "-m",
            "fdm_explorer.reports.convergence",
            data,
            "--out",
            f"{data}/convergence.md",
        ),
        ("fdm_explorer/reports/convergence.py", f"{data}/trials/*/evaluations.json"),
        (f"{data}/convergence.md",),
        after=f"sweep-{preset}",
    )


STEPS: tuple[Step, ...] = (
    Step(
        "kinematic-agents",
        ("{python}", "-m", "fdm_explorer.studies.make_agents", "--refly"),
        (
            "fdm_explorer/studies/make_agents.py",
            "data/agents/sac-kinematic-level*.zip",
            *KINEMATIC_CODE,
        ),
        ("data/agents/sac-kinematic-level*.json",),
        check="kinematic-agents",
    ),
    Step(
        "jsbsim-agent",
        (
            "{python}",
            "scripts/make_jsbsim_agent.py",
            "--refly",
            "--episodes",
            "1000",
            "--workers",
            "2",
        ),
        (
            "scripts/make_jsbsim_agent.py",
            "fdm_explorer/studies/make_jsbsim_agent.py",
            "data/agents/sac-jsbsim-level3.zip",
            *JSBSIM_CODE,
        ),
        ("data/agents/sac-jsbsim-level3.json",),
        check="jsbsim-agent",
    ),
    Step(
        "twin-vs-jsbsim",
        (
            "{python}",
            "-m",
            "fdm_explorer.studies.twin_vs_jsbsim",
            "--model",
            "data/agents/sac-jsbsim-level3.zip",
            "--episodes",
            "1000",
            "--seed",
            "0",
            "--jsbsim-cache",
            "runs/jsbsim-evaluations.json",
            "--json",
            "data/f16/twin-vs-jsbsim.json",
        ),
        (
            "fdm_explorer/studies/twin_vs_jsbsim.py",
            "data/agents/sac-jsbsim-level3.zip",
            *JSBSIM_CODE,
        ),
        ("data/f16/twin-vs-jsbsim.json", "data/f16/twin-vs-jsbsim.txt"),
        stdout="data/f16/twin-vs-jsbsim.txt",
    ),
    Step(
        "agents-report",
        ("{python}", "-m", "fdm_explorer.studies.make_agents", "--report-only"),
        ("data/agents/sac-*-level*.json", "fdm_explorer/studies/make_agents.py"),
        ("data/agents/REPORT.md",),
    ),
    Step(
        "target-faces",
        (
            "{python}",
            "-m",
            "fdm_explorer.studies.target_faces",
            "--scenario",
            "explorer-f16",
            "--episodes",
            "1000",
            "--seed",
            "0",
            "--json",
            "data/f16/target-faces.json",
        ),
        ("fdm_explorer/studies/target_faces.py", *KINEMATIC_CODE),
        ("data/f16/target-faces.json", "data/f16/target-faces.txt"),
        check="target-faces",
        stdout="data/f16/target-faces.txt",
    ),
    Step(
        "compare-dynamics",
        (
            "{python}",
            "-m",
            "fdm_explorer.cli",
            "compare-dynamics",
            "--scenario",
            "explorer-f16",
            "--level",
            "3",
            "--episodes",
            "200",
            "--seed",
            "0",
            "--workers",
            "2",
            "--json-out",
            "data/compare-dynamics-level3.json",
            "--figure",
            "data/compare-dynamics-level3.png",
        ),
        JSBSIM_CODE,
        ("data/compare-dynamics-level3.json", "data/compare-dynamics-level3.png"),
    ),
    Step(
        "nz-envelope",
        (
            "{python}",
            "-m",
            "fdm_explorer.studies.nz_envelope",
            "--scenario",
            "explorer-f16",
            "--policies",
            "bang,bang-held,roll-pull",
            "--episodes",
            "200",
        ),
        ("fdm_explorer/studies/nz_envelope.py", *JSBSIM_CODE),
        ("data/nz-envelope.txt",),
        stdout="data/nz-envelope.txt",
    ),
    Step(
        "nz-search",
        (
            "{python}",
            "-m",
            "fdm_explorer.studies.nz_search",
            "--episodes",
            "16",
            "--generations",
            "12",
            "--es-evals",
            "400",
        ),
        ("fdm_explorer/studies/nz_search.py", *JSBSIM_CODE),
        ("data/nz-search.txt",),
        stdout="data/nz-search.txt",
    ),
    Step(
        "results-tables",
        ("{python}", "-m", "fdm_explorer.studies.results_tables"),
        (
            "fdm_explorer/studies/results_tables.py",
            "data/agents/sac-kinematic-level*.json",
            "data/sweep-paper/results.csv",
        ),
        ("docs/results.md",),
    ),
    Step(
        "transfer",
        (
            "{python}",
            "-m",
            "fdm_explorer.cli",
            "transfer",
            "--out-dir",
            "runs/transfer",
            "--model-a",
            "data/agents/sac-kinematic-level3.zip",
            "--model-b",
            "data/agents/sac-jsbsim-level3.zip",
            "--steps-c",
            "500000",
            "--steps-d",
            "150000",
            "--episodes",
            "200",
            "--test-seed",
            "0",
            "--baselines",
            "--workers",
            "2",
            "--hyperparams",
            "eval_every=50000",
            "--no-progress",
        ),
        (
            "fdm_explorer/experiments/*.py",
            "fdm_explorer/learning/*.py",
            "data/agents/sac-kinematic-level3.zip",
            "data/agents/sac-jsbsim-level3.zip",
            *JSBSIM_CODE,
        ),
        ("data/transfer/results.json", "data/transfer/report.md", "data/transfer/transfer.png"),
        trains=True,
        publish=("runs/transfer", "data/transfer", ("report.md", "results.json", "transfer.png")),
    ),
    sweep_step("paper", (), tuple(f"curves_level_{n}.png" for n in (1, 2, 3, 4))),
    sweep_step("twin", tuple(f"seed{n}" for n in range(5))),
    convergence_step("twin"),
    sweep_step(
        "overlap",
        tuple(f"collection={c}-seed{n}" for c in ("serial", "overlapped") for n in range(3)),
    ),
    convergence_step("overlap"),
    sweep_step(
        "overlap-twin",
        tuple(f"collection={c}-seed{n}" for c in ("serial", "overlapped") for n in range(5)),
    ),
    convergence_step("overlap-twin"),
)
BY_NAME = {s.name: s for s in STEPS}


def files_of(globs: tuple[str, ...]) -> list[Path]:
    """The files the globs name under the root, sorted (the manifest itself excluded)."""
    found = {p for g in globs for p in ROOT.glob(g) if p.is_file() and p != MANIFEST}
    return sorted(found)


def behaviour(path: Path) -> bytes:
    """What of a file can change a number: a Python module's syntax tree without its
    docstrings and its functions' annotations (so formatting, comments, docstrings and
    type hints leave a step current); any other file's bytes."""
    if path.suffix != ".py":
        return path.read_bytes()
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (
            isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
            and body
            and isinstance(body[0], ast.Expr)
            and isinstance(body[0].value, ast.Constant)
            and isinstance(body[0].value.value, str)
        ):
            node.body = body[1:] or [ast.Pass()]
        if isinstance(node, ast.arg):
            node.annotation = None
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            node.returns = None
    return ast.dump(tree).encode()


def digest(globs: tuple[str, ...]) -> str:
    """sha256 over the files of ``globs``: their paths (relative) and :func:`behaviour`."""
    h = hashlib.sha256()
    for p in files_of(globs):
        h.update(str(p.relative_to(ROOT)).encode() + b"\0" + behaviour(p) + b"\0")
    return h.hexdigest()


def load_manifest() -> dict[str, Any]:
    if not MANIFEST.is_file():
        return {"steps": {}}
    try:
        data = json.loads(MANIFEST.read_text())
    except ValueError:
        raise SystemExit(f"regenerate: {MANIFEST} is not valid JSON: restore it from git") from None
    return data if isinstance(data.get("steps"), dict) else {"steps": {}}


def save_manifest(data: dict[str, Any]) -> None:
    from fdm_explorer.files import write_json

    write_json(MANIFEST, data)


def state(step: Step, manifest: dict[str, Any]) -> str:
    """``current``, ``stale`` (inputs or outputs changed since it ran), ``deferred``,
    ``never run`` or ``waiting`` (for the training step named by its ``after``)."""
    rec = manifest["steps"].get(step.name)
    if step.after is not None and step.after not in manifest["steps"]:
        return "waiting"  # for the training step whose files it reads
    if rec is None:
        return "never run"
    if rec.get("deferred"):
        return "deferred"
    ok = rec.get("inputs_sha256") == digest(step.inputs) and rec.get("outputs_sha256") == digest(
        step.outputs
    )
    return "current" if ok else "stale"


def run_step(step: Step, manifest: dict[str, Any]) -> float:
    """Run ``step``'s command; record its hashes and wall time; return the wall time."""
    cmd = [sys.executable if a == "{python}" else a for a in step.command]
    shown = " ".join("python" if a == "{python}" else a for a in step.command)
    print(f"regenerate: {step.name}: {shown}", flush=True)
    t0 = time.perf_counter()
    if step.stdout is not None:
        out = subprocess.run(cmd, cwd=ROOT, check=False, stdout=subprocess.PIPE, text=True)
        if out.returncode == 0:
            (ROOT / step.stdout).write_text(out.stdout)
    else:
        out = subprocess.run(cmd, cwd=ROOT, check=False)  # type: ignore[assignment]
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(
            f"regenerate: {step.name} failed (exit {out.returncode}) after {wall:.0f} s: {shown}"
        )
    if step.publish is not None:
        src, dst, names = step.publish
        missing = [n for n in names if not (ROOT / src / n).is_file()]
        if missing:
            raise SystemExit(f"regenerate: {step.name} wrote no {', '.join(missing)} in {src}")
        for n in names:  # a name may be a path under src, kept under dst
            (ROOT / dst / n).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(ROOT / src / n, ROOT / dst / n)
    manifest.update(load_manifest())  # another regenerate may have recorded a step meanwhile
    manifest["steps"][step.name] = {
        "command": shown + (f" > {step.stdout}" if step.stdout else ""),
        "inputs_sha256": digest(step.inputs),
        "outputs_sha256": digest(step.outputs),
        "wall_s": round(wall, 1),
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    save_manifest(manifest)
    print(f"regenerate: {step.name}: {wall:.1f} s", flush=True)
    return wall


# ------------------------------------------------------------------------------ checks


def _equal(
    name: str, shipped: dict[str, Any], got: dict[str, Any], keys: tuple[str, ...]
) -> list[str]:
    return [
        f"{name}: {k} shipped {shipped.get(k)!r}, flown {got.get(k)!r}"
        for k in keys
        if shipped.get(k) != got.get(k)
    ]


SUMMARY_KEYS = (
    "episodes",
    "capture_rate",
    "tracking_success_rate",
    "hold_ratio",
    "time_to_capture_s",
    "mar",
    "episode_return",
    "mean_distance_m",
    "final_distance_m",
    "bha_mean",
    "nz_max_abs",
    "face_share",
    "terminations",
)


def check_kinematic_agents() -> list[str]:
    """Level 3, random target: the agent and the best law on the report's test episodes."""
    from fdm_explorer.evaluation.runner import evaluate

    path = ROOT / "data" / "agents" / "sac-kinematic-level3.json"
    rep = json.loads(path.read_text())
    rows = rep["evaluations"]["random"]
    sac = rows[-1]
    law = max(
        (r for r in rows[:-1] if r["policy"] not in ("random", "uniform")),
        key=lambda r: r["tracking_success_rate"],
    )
    problems = []
    for row, kw in ((sac, {"model": str(ROOT / sac["model"])}), (law, {})):
        got = evaluate(
            row["policy"],
            level=3,
            target="random",
            episodes=rep["test_episodes"],
            seed=rep["test_seed"],
            **kw,  # type: ignore[arg-type]
        )
        problems += _equal(f"{path.name} {row['policy']}", row, got, SUMMARY_KEYS)
    return problems


def check_jsbsim_agent() -> list[str]:
    """The F-16 agent's first test episodes on JSBSim, one by one."""
    from fdm_explorer.evaluation.runner import resolve, run_episodes
    from fdm_explorer.policies.agents import load_policy

    path = ROOT / "data" / "agents" / "sac-jsbsim-level3.json"
    rep = json.loads(path.read_text())
    first = rep["first_episodes"][:4]
    sc, prof = resolve("jsbsim", level=3, scenario="explorer-f16")
    eps, _ = run_episodes(
        load_policy(path.with_suffix(".zip"), name="sac"),
        sc,
        prof,
        "jsbsim",
        len(first),
        rep["test_seed"],
    )
    return [
        p
        for i, (w, g) in enumerate(zip(first, eps, strict=True))
        for p in _equal(f"{path.name} episode {i}", w, g, tuple(w))
    ]


def check_target_faces() -> list[str]:
    """The targets' face statistics, flown again whole (a few seconds, kinematic)."""
    import tempfile

    rec = json.loads((ROOT / "data" / "f16" / "target-faces.json").read_text())
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "faces.json"
        cmd = [
            sys.executable,
            "-m",
            "fdm_explorer.studies.target_faces",
            "--scenario",
            "explorer-f16",
            "--episodes",
            "1000",
            "--seed",
            "0",
            "--json",
            str(out),
        ]
        subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        got = json.loads(out.read_text())
    return [] if got == rec else ["data/f16/target-faces.json differs from what flies now"]


CHECKS: dict[str, Callable[[], list[str]]] = {
    "kinematic-agents": check_kinematic_agents,
    "jsbsim-agent": check_jsbsim_agent,
    "target-faces": check_target_faces,
}


def check(manifest: dict[str, Any]) -> int:
    """Fly every step's fast subset again; exit status 1 on any difference, and on any
    step that is stale or never ran (its shipped files are then not what this code makes,
    or not there)."""
    problems: list[str] = []
    for step in STEPS:
        now = state(step, manifest)
        if now in ("stale", "never run"):
            print(f"regenerate --check: {step.name}: {now.upper()}", flush=True)
            problems.append(f"{step.name} is {now}: python -m fdm_explorer.reports.regenerate")
    for step in STEPS:
        if step.check is None:
            continue
        rec = manifest["steps"].get(step.name, {})
        if rec.get("deferred"):
            print(f"regenerate --check: {step.name}: DEFERRED, not checked: {rec['deferred']}")
            continue
        t0 = time.perf_counter()
        found = CHECKS[step.check]()
        wall = time.perf_counter() - t0
        print(
            f"regenerate --check: {step.name}: {'ok' if not found else 'DIFFERS'} ({wall:.1f} s)",
            flush=True,
        )
        problems += found
    for p in problems:
        print(f"  {p}")
    if problems:
        print(
            "regenerate --check: shipped data differs from what the code flies: run "
            "python -m fdm_explorer.reports.regenerate"
        )
    return 1 if problems else 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m fdm_explorer.reports.regenerate", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument(
        "steps",
        nargs="*",
        metavar="STEP",
        help=f"steps to run even if current (default: every non-training step "
        f"that is not current); one of: {', '.join(BY_NAME)}",
    )
    how = ap.add_mutually_exclusive_group()
    how.add_argument(
        "--check",
        action="store_true",
        help="fly each step's fast subset again and compare (writes nothing)",
    )
    how.add_argument("--list", action="store_true", help="each step's state")
    how.add_argument(
        "--defer",
        metavar="STEP",
        choices=list(BY_NAME),
        help="record that STEP's shipped files are older than the code",
    )
    ap.add_argument("--reason", help="with --defer: why (one line, kept in the manifest)")
    args = ap.parse_args(argv)
    unknown = [s for s in args.steps if s not in BY_NAME]
    if unknown:
        ap.error(f"unknown step {unknown[0]!r} (steps: {', '.join(BY_NAME)})")
    if not (ROOT / "scripts").is_dir():
        ap.error(
            f"{ROOT} is not a checkout of fdm-explorer (no scripts/): regenerate "
            "writes the checkout's data/"
        )
    manifest = load_manifest()
    if args.check:
        return check(manifest)
    if args.list:
        for step in STEPS:
            rec = manifest["steps"].get(step.name, {})
            extra = (
                f": {rec['deferred']}"
                if rec.get("deferred")
                else (f" (last {rec['wall_s']} s, {rec['date']})" if rec else "")
            )
            now = state(step, manifest)
            if now == "waiting":
                extra = (
                    f" for {step.after} (python -m fdm_explorer.reports.regenerate {step.after})"
                )
            print(f"{step.name:18s} {now}{extra}")
        return 0
    if args.defer:
        if not args.reason:
            ap.error("--defer needs --reason TEXT")
        rec = manifest["steps"].setdefault(args.defer, {})
        rec["deferred"] = f"{args.reason} ({datetime.now(UTC).date().isoformat()})"
        save_manifest(manifest)
        return 0
    named = set(args.steps)  # in STEPS' order, whatever the command line's: a step runs
    # after those whose outputs it reads
    chosen = [s for s in STEPS if s.name in named] or [
        s for s in STEPS if not s.trains and state(s, manifest) not in ("current", "waiting")
    ]
    total = 0.0
    for step in chosen:
        total += run_step(step, manifest)
    print(
        f"regenerate: {len(chosen)} step(s) in {total:.1f} s"
        + ("" if chosen else " (everything is current)")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
