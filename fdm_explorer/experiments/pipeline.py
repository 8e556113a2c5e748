"""A training pipeline: stages of ``fdm-explorer train``, each fine-tuning the last one's
best model, and the shipping of the result.

``python -m fdm_explorer.experiments.pipeline PIPELINE --out-dir DIR [--ship]`` runs each
``[[stage]]`` of ``PIPELINE`` (a TOML file, or the name of one in
``fdm_explorer/experiments/pipelines/``, e.g. ``f16``) as ``fdm-explorer train <train>
--run-dir DIR/<name>``; a stage with ``init = "previous"`` starts from the previous stage's
``best_model.zip`` (``--init-model``). A stage whose run is complete is kept; one that
stopped part-way is resumed (``--resume``). ``DIR/pipeline.json`` records every stage:
its ``command``, ``init_model`` (null for the first), ``steps`` and ``wall_s`` (its
training and validation wall time, as its run records them). ``--ship`` then runs
``scripts/make_jsbsim_agent.py`` on the last stage, which writes the shipped agent and its
report (the stages under ``"pipeline"``).
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fdm_explorer.files import write_json

ROOT = Path(__file__).resolve().parents[2]
PIPELINES = Path(__file__).with_name("pipelines")


@dataclass(frozen=True)
class Stage:
    """One training stage: its run folder's ``name``, the ``train`` arguments and whether
    it starts from the previous stage's best model."""

    name: str
    train: tuple[str, ...]
    from_previous: bool = False


def load_pipeline(source: str) -> tuple[Path, list[Stage]]:
    """The file and stages of a pipeline (a path, or a name in :data:`PIPELINES`); a
    one-line ``ValueError`` naming the file on a bad one."""
    path = Path(source) if source.endswith(".toml") else PIPELINES / f"{source}.toml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in PIPELINES.glob("*.toml")))
        raise ValueError(f"pipeline {source!r}: no such file {str(path)!r} (shipped: {known})")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"pipeline {str(path)!r}: not TOML ({exc})") from None
    stages: list[Stage] = []
    for i, s in enumerate(raw.get("stage", [])):
        name, train, init = s.get("name"), s.get("train"), s.get("init")
        if not isinstance(name, str) or not name or "/" in name:
            raise ValueError(f"pipeline {str(path)!r}: stage {i + 1} needs a folder name")
        if not isinstance(train, list) or not all(isinstance(a, str) for a in train):
            raise ValueError(
                f"pipeline {str(path)!r}: stage {name!r}: train must be a list "
                "of strings (fdm-explorer train's arguments)"
            )
        bad = {"--run-dir", "--init-model", "--resume"} & set(train)
        if bad:
            raise ValueError(
                f"pipeline {str(path)!r}: stage {name!r}: {sorted(bad)[0]} is the pipeline's to set"
            )
        if init not in (None, "previous") or (init and not stages):
            raise ValueError(
                f"pipeline {str(path)!r}: stage {name!r}: init must be "
                "'previous' (and not on the first stage)"
            )
        stages.append(Stage(name, tuple(train), init == "previous"))
    if not stages:
        raise ValueError(f"pipeline {str(path)!r}: no [[stage]]")
    if len({s.name for s in stages}) != len(stages):
        raise ValueError(f"pipeline {str(path)!r}: two stages share a name")
    return path, stages


def _run_record(run_dir: Path) -> dict[str, Any] | None:
    """The run's ``run.json`` (None if there is none yet)."""
    try:
        return json.loads((run_dir / "run.json").read_text())
    except (OSError, ValueError):
        return None


def _finished(record: dict[str, Any] | None) -> bool:
    """Whether a run's record says it trained all its steps."""
    return bool((record or {}).get("result"))  # written when model.learn returns


def stage_command(stage: Stage, run_dir: Path, init: Path | None) -> list[str]:
    """The ``fdm-explorer train`` command of ``stage`` (a resume if its run has begun)."""
    if _run_record(run_dir) is not None:
        return ["fdm-explorer", "train", "--resume", str(run_dir)]
    extra = ["--init-model", str(init)] if init is not None else []
    return ["fdm-explorer", "train", *stage.train, *extra, "--run-dir", str(run_dir)]


def run_pipeline(source: str, out_dir: Path) -> dict[str, Any]:
    """Run every stage of the pipeline into ``out_dir`` and return (and write) its record."""
    path, stages = load_pipeline(source)
    out_dir.mkdir(parents=True, exist_ok=True)
    record: dict[str, Any] = {
        "pipeline": str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path),
        "stages": [],
    }
    init = None
    for stage in stages:
        run_dir = out_dir / stage.name
        first = stage_command(stage, run_dir, init if stage.from_previous else None)
        if not _finished(_run_record(run_dir)):
            cmd = [sys.executable, "-m", "fdm_explorer.cli", *first[1:]]
            print(f"pipeline stage {stage.name}: {shlex.join(first)}", flush=True)
            t0 = time.perf_counter()
            done = subprocess.run(cmd, cwd=ROOT, check=False)
            if done.returncode != 0:
                raise SystemExit(
                    f"pipeline stage {stage.name!r} failed (exit "
                    f"{done.returncode}); run the pipeline again to resume it"
                )
            print(f"pipeline stage {stage.name}: {time.perf_counter() - t0:.0f} s", flush=True)
        run = _run_record(run_dir) or {}
        result = run.get("result") or {}
        command = run.get("command") or first  # run.json keeps it as its argv
        record["stages"].append(
            {
                "name": stage.name,
                "command": command if isinstance(command, str) else shlex.join(command),
                "init_model": run.get("init_model"),
                "steps": result.get("timesteps"),
                "wall_s": round(
                    (result.get("train_wall_s") or 0.0) + (result.get("eval_wall_s") or 0.0), 1
                ),
                "run_dir": str(run_dir),
            }
        )
        init = run_dir / "best_model.zip"
    record["wall_s"] = round(sum(s["wall_s"] for s in record["stages"]), 1)
    write_json(out_dir / "pipeline.json", record)
    return record


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("pipeline", help="a pipeline TOML file, or a shipped one's name (f16)")
    ap.add_argument("--out-dir", required=True, help="the folder of the stages' runs")
    ap.add_argument(
        "--ship",
        action="store_true",
        help="then ship the last stage with scripts/make_jsbsim_agent.py",
    )
    ap.add_argument("--episodes", type=int, default=1000, help="--ship's test episodes")
    ap.add_argument("--workers", type=int, default=2, help="--ship's evaluation processes")
    args = ap.parse_args(argv)
    try:
        load_pipeline(args.pipeline)
    except ValueError as exc:
        ap.exit(2, f"{ap.prog}: error: {exc}\n")
    out = Path(args.out_dir)
    record = run_pipeline(args.pipeline, out)
    print(f"pipeline trained in {record['wall_s']:.0f} s ({len(record['stages'])} stages)")
    if args.ship:
        last = record["stages"][-1]["run_dir"]
        cmd = [
            sys.executable,
            str(ROOT / "scripts" / "make_jsbsim_agent.py"),
            "--run",
            last,
            "--pipeline",
            str(out / "pipeline.json"),
            "--episodes",
            str(args.episodes),
            "--workers",
            str(args.workers),
        ]
        return subprocess.run(cmd, cwd=ROOT, check=False).returncode
    return 0


if __name__ == "__main__":
    sys.exit(main())
