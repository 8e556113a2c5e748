"""A picture of what a ground station sees, made from a MAVLink ``.tlog`` only.

Reads the log with :func:`fdm_explorer.ground.mavlink.tlog.tlog_tracks` and draws three panels:

* **map**: the UCAV's GLOBAL_POSITION_INT track and the target's ADSB_VEHICLE track,
  east/north of home [m] (HOME_POSITION, else the first position less its relative
  altitude), converted with the project's pymap3d conversion and drawn at equal aspect;
  start (circle) and end (square) of each episode, a heading arrow every ``--arrow-s``;
* **altitude** of both (MSL) against the vehicle's time, home's altitude dashed;
* **attitude**: the UCAV's roll and pitch from ATTITUDE.

Episode starts (STATUSTEXT ``"episode N start"``) are dotted lines; tracks break between
episodes. The title counts the messages per type and per source (system/component).

Usage::

    python scripts/examples/tlog_figure.py PATH.tlog --out FIGURE.png [--arrow-s S]
        [--system 1] [--component 1]
"""

from __future__ import annotations

import argparse
import math
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from fdm_explorer.cli.options import int_in, positive_number
from fdm_explorer.config import OriginConfig
from fdm_explorer.core.geometry import geodetic_to_map
from fdm_explorer.ground.mavlink.tlog import tlog_tracks

#: Heading arrows per track when ``--arrow-s`` is not given (about).
AUTO_ARROWS = 12
#: Heading arrow length, as a fraction of the map's larger side.
ARROW_FRACTION = 0.06
#: Smallest map side [m] an arrow length is taken from (a track standing still).
MIN_MAP_SPAN_M = 100.0
UCAV_COLOR, TARGET_COLOR = "tab:blue", "tab:red"
TITLE_WIDTH_CHARS = 130


def nice_step_s(duration_s: float, count: int = AUTO_ARROWS) -> float:
    """A round step (1, 2 or 5 x 10^k s) giving about ``count`` steps in ``duration_s``."""
    raw = max(duration_s, 1e-3) / count
    power = 10.0 ** math.floor(math.log10(raw))
    return next(m * power for m in (1.0, 2.0, 5.0, 10.0) if m * power >= raw)


def every_s(time_s: np.ndarray, step_s: float) -> np.ndarray:
    """Indices of the first sample at or after each multiple of ``step_s`` (and the first):
    the same instants for every track."""
    if time_s.size == 0:
        return np.zeros(0, dtype=int)
    bins = np.floor(time_s / step_s)
    return np.flatnonzero(np.r_[True, bins[1:] != bins[:-1]])


def segments(episode: np.ndarray) -> list[np.ndarray]:
    """Index runs of one episode each (a track breaks where its episode changes)."""
    if episode.size == 0:
        return []
    cuts = np.flatnonzero(episode[1:] != episode[:-1]) + 1
    return np.split(np.arange(episode.size), cuts)


def origin_of(tracks: dict[str, Any]) -> OriginConfig:
    """Home: HOME_POSITION, else the first position less its height above home."""
    home = tracks["home"]
    if home is not None:
        return OriginConfig(home["lat_deg"], home["lon_deg"], home["alt_m"])
    v = tracks["vehicle"]
    return OriginConfig(
        float(v["lat_deg"][0]),
        float(v["lon_deg"][0]),
        float(v["alt_m"][0] - v["relative_alt_m"][0]),
    )


def title_of(name: str, tracks: dict[str, Any], vehicle: tuple[int, int]) -> str:
    counts = sorted(tracks["counts"].items(), key=lambda kv: (-kv[1], kv[0]))
    sources = sorted(tracks["sources"].items())
    lines = [
        f"{name}: {tracks['messages']} messages, {len(tracks['episodes']['episode'])} episodes"
    ]
    lines += textwrap.wrap(", ".join(f"{k} {n}" for k, n in counts), TITLE_WIDTH_CHARS)
    lines.append(
        "sources: "
        + ", ".join(
            f"{s}/{c}{' (vehicle)' if (s, c) == vehicle else ''} {sum(per.values())}"
            for (s, c), per in sources
        )
    )
    return "\n".join(lines)


def finish_map(ax_map: Any, origin: OriginConfig) -> None:
    """The map panel's legend entries (start, end, home), axes and title."""
    ax_map.plot([], [], "o", color="0.3", mfc="white", label="start")
    ax_map.plot([], [], "s", color="0.3", label="end")
    ax_map.plot(0.0, 0.0, "k+", ms=10, label="home")
    ax_map.set_aspect("equal", adjustable="datalim")
    ax_map.set_xlabel("east of home [m]")
    ax_map.set_ylabel("north of home [m]")
    ax_map.set_title(f"map (home {origin.lat_deg:.5f}, {origin.lon_deg:.5f} deg)")
    ax_map.grid(True, alpha=0.3)
    ax_map.legend(loc="best", fontsize=8)


def make_figure(tracks: dict[str, Any], title: str, arrow_s: float | None = None) -> Any:
    """The three-panel figure of ``tracks`` (from :func:`tlog_tracks`); ``arrow_s`` [s]
    between heading arrows (None: about :data:`AUTO_ARROWS` per track)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    v, att, tgt = tracks["vehicle"], tracks["attitude"], tracks["target"]
    origin = origin_of(tracks)
    v_e, v_n, _ = geodetic_to_map(v["lat_deg"], v["lon_deg"], v["alt_m"], origin)
    t_e, t_n, _ = geodetic_to_map(tgt["lat_deg"], tgt["lon_deg"], tgt["alt_m"], origin)
    # headings: the UCAV's own where known, else its course over the ground
    v_hdg = np.where(
        np.isnan(v["heading_deg"]),
        np.degrees(np.arctan2(v["vel_ned_mps"][:, 1], v["vel_ned_mps"][:, 0])),
        v["heading_deg"],
    )
    if arrow_s is None:
        times = np.r_[v["time_s"], tgt["time_s"]]
        arrow_s = nice_step_s(float(np.ptp(times)))
    all_e, all_n = np.r_[v_e, t_e], np.r_[v_n, t_n]
    span_m = max(float(np.ptp(all_e)), float(np.ptp(all_n)), MIN_MAP_SPAN_M)
    arrow_m = ARROW_FRACTION * span_m

    fig = plt.figure(figsize=(14, 7.5), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=(1.1, 1.0))
    ax_map = fig.add_subplot(grid[:, 0])
    ax_alt = fig.add_subplot(grid[0, 1])
    ax_att = fig.add_subplot(grid[1, 1], sharex=ax_alt)

    for name, color, e, n, hdg, track in (
        ("UCAV", UCAV_COLOR, v_e, v_n, v_hdg, v),
        ("target (ADS-B)", TARGET_COLOR, t_e, t_n, tgt["heading_deg"], tgt),
    ):
        for k, run in enumerate(segments(track["episode"])):
            label = name if k == 0 else None
            ax_map.plot(e[run], n[run], color=color, lw=1.2, label=label)
            ax_map.plot(e[run[0]], n[run[0]], "o", color=color, ms=7, mfc="white")
            if track["episode"][run[0]] >= 0:
                ax_map.annotate(
                    f"ep {track['episode'][run[0]]}",
                    (e[run[0]], n[run[0]]),
                    xytext=(5, 5),
                    textcoords="offset points",
                    fontsize=7,
                    color=color,
                )
            ax_map.plot(e[run[-1]], n[run[-1]], "s", color=color, ms=7)
            ax_alt.plot(track["time_s"][run], track["alt_m"][run], color=color, label=label)
        at = every_s(track["time_s"], arrow_s)
        at = at[np.isfinite(hdg[at])]
        if at.size:
            rad = np.radians(hdg[at])
            ax_map.quiver(
                e[at],
                n[at],
                arrow_m * np.sin(rad),
                arrow_m * np.cos(rad),
                color=color,
                angles="xy",
                scale_units="xy",
                scale=1.0,
                width=0.004,
                label=f"{name} heading every {arrow_s:g} s",
            )
    finish_map(ax_map, origin)

    ax_alt.axhline(origin.ground_alt_m, color="k", ls="--", lw=0.8, label="home")
    ax_alt.set_ylabel("altitude MSL [m]")
    ax_alt.legend(loc="best", fontsize=8)
    for k, run in enumerate(segments(att["episode"])):
        ax_att.plot(
            att["time_s"][run],
            np.degrees(att["roll_rad"][run]),
            color="tab:purple",
            label="roll" if k == 0 else None,
        )
        ax_att.plot(
            att["time_s"][run],
            np.degrees(att["pitch_rad"][run]),
            color="tab:green",
            label="pitch" if k == 0 else None,
        )
    ax_att.set_ylabel("attitude [deg]")
    ax_att.set_xlabel("vehicle time [s] (time_boot_ms)")
    if att["time_s"].size:
        ax_att.legend(loc="best", fontsize=8)
    for ax in (ax_alt, ax_att):
        ax.grid(True, alpha=0.3)
        for episode, start_s in zip(
            tracks["episodes"]["episode"], tracks["episodes"]["start_s"], strict=True
        ):
            ax.axvline(start_s, color="0.5", ls=":", lw=0.8)
            if ax is ax_alt:
                ax.annotate(
                    f"ep {episode}",
                    (start_s, 1.0),
                    xycoords=("data", "axes fraction"),
                    fontsize=7,
                    va="top",
                    ha="left",
                    color="0.4",
                )
    fig.suptitle(title, fontsize=9)
    return fig


def check_out(out: Path) -> None:
    """One-line ``ValueError`` unless matplotlib can write a figure to ``out``."""
    from matplotlib.figure import Figure

    kinds = Figure().canvas.get_supported_filetypes()
    kind = out.suffix.lower().lstrip(".")
    if kind not in kinds:
        raise ValueError(
            f"--out {str(out)!r}: unknown figure type {out.suffix or '(none)'!r} "
            f"(allowed: {', '.join(sorted(kinds))})"
        )
    if not out.parent.is_dir():
        raise ValueError(f"--out {str(out)!r}: no directory {str(out.parent)!r}")


def run(args: argparse.Namespace) -> None:
    check_out(args.out)
    tracks = tlog_tracks(args.tlog, args.system, args.component)
    if tracks["vehicle"]["time_s"].size == 0:
        seen = ", ".join(f"{s}/{c}" for s, c in sorted(tracks["sources"])) or "none"
        raise ValueError(
            f"tlog {str(args.tlog)!r}: no GLOBAL_POSITION_INT from system "
            f"{args.system} component {args.component} (sources: {seen}; "
            "--system/--component choose the vehicle)"
        )
    title = title_of(Path(args.tlog).name, tracks, (args.system, args.component))
    fig = make_figure(tracks, title, args.arrow_s)
    try:
        fig.savefig(args.out, dpi=args.dpi)
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tlog", type=Path, help="the .tlog file")
    parser.add_argument("--out", type=Path, required=True, help="the figure (.png, .pdf, ...)")
    parser.add_argument(
        "--arrow-s",
        type=positive_number("s"),
        default=None,
        metavar="S",
        help="seconds between heading arrows (default: about "
        f"{AUTO_ARROWS} per track, a round number)",
    )
    parser.add_argument("--system", type=int_in(0, 255), default=1, help="the vehicle's system id")
    parser.add_argument(
        "--component", type=int_in(0, 255), default=1, help="the vehicle's component id"
    )
    parser.add_argument("--dpi", type=positive_number(), default=120.0, help="figure resolution")
    args = parser.parse_args(argv)
    try:
        run(args)
    except ValueError as exc:  # bad input: the tlog, the options
        print(f"tlog_figure: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except OSError as exc:  # the file system refused
        print(f"tlog_figure: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    print(f"figure written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
