"""tlog files: reading frames back, the tracks a ground station sees, the figure script.

A synthetic log: the UCAV on a known circle about home (system 1 component 1), the target
flying a straight climbing line as ADSB_VEHICLE, a ground station's heartbeats from
system 255, two episodes marked by STATUSTEXT, all packed by pymavlink and written with
:class:`TlogWriter`.
"""

from __future__ import annotations

import importlib.util
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from fdm_explorer.config import OriginConfig  # noqa: E402
from fdm_explorer.core.geometry import geodetic_to_map, map_to_geodetic  # noqa: E402
from fdm_explorer.ground.mavlink import dialect  # noqa: E402
from fdm_explorer.ground.mavlink.tlog import TlogWriter, read_tlog, tlog_tracks  # noqa: E402

FIGURE_SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "examples" / "tlog_figure.py"

HOME = OriginConfig(lat_deg=47.0, lon_deg=8.5, ground_alt_m=500.0)
START_US = 1_765_650_000_000_000  # the run's wall time at its start [us since epoch]
RADIUS_M, SPEED_MPS, HEIGHT_M = 2000.0, 200.0, 3000.0
OMEGA_RPS = SPEED_MPS / RADIUS_M  # counter-clockwise seen from above
RATE_HZ, DURATION_S, EPISODE_S = 10, 20.0, 10.0
TARGET_START_M = (1000.0, -1000.0, 2800.0)  # east, north, height at t = 0
TARGET_VEL_MPS = (0.0, 100.0, 2.0)  # east, north, up: due north, climbing
LONG_TEXT = "a chunked text: " + "x" * 40 + " and its second chunk"
LONG_TEXT_S = 15.03


def ucav(t: float) -> tuple[float, float, float, float, float]:
    """East, north [m], east, north velocity [m/s], heading [deg] on the circle at ``t``."""
    a = OMEGA_RPS * t
    ve, vn = -SPEED_MPS * math.sin(a), SPEED_MPS * math.cos(a)
    return (
        RADIUS_M * math.cos(a),
        RADIUS_M * math.sin(a),
        ve,
        vn,
        math.degrees(math.atan2(ve, vn)) % 360.0,
    )


def target(t: float) -> tuple[float, float, float]:
    return tuple(p + v * t for p, v in zip(TARGET_START_M, TARGET_VEL_MPS, strict=True))


def geodetic(e: float, n: float, h: float) -> tuple[float, float, float]:
    lat, lon, alt = map_to_geodetic(np.array([e]), np.array([n]), np.array([h]), HOME)
    return float(lat[0]), float(lon[0]), float(alt[0])


def write_log(path: Path, clock_rate: float = 1.0) -> Counter:
    """The synthetic log; its clock runs ``clock_rate`` times the simulated time (1: the
    vehicle's own log; 2: a ground station's wall clock with the simulation at half
    speed). Returns the number of messages written per type."""
    m = dialect()
    links = {
        "vehicle": m.MAVLink(None, srcSystem=1, srcComponent=1),
        "gcs": m.MAVLink(None, srcSystem=255, srcComponent=190),
    }
    written: Counter = Counter()
    frames: list[tuple[float, bytes]] = []

    def put(t: float, msg, who: str = "vehicle") -> None:
        link = links[who]
        frames.append((t, msg.pack(link)))
        link.seq = (link.seq + 1) % 256
        written[msg.get_type()] += 1

    def adsb(t: float, heading_cdeg: int = 0) -> None:
        e, n, h = target(t)
        lat, lon, alt = geodetic(e, n, h)
        put(
            t,
            m.MAVLink_adsb_vehicle_message(
                0xABCDE,
                round(lat * 1e7),
                round(lon * 1e7),
                m.ADSB_ALTITUDE_TYPE_GEOMETRIC,
                round(alt * 1e3),
                heading_cdeg,
                round(math.hypot(*TARGET_VEL_MPS[:2]) * 100),
                round(TARGET_VEL_MPS[2] * 100),
                b"TARGET",
                m.ADSB_EMITTER_TYPE_HIGHLY_MANUV,
                1,
                0x1FF,
                0,
            ),
        )

    def text(t: float, body: str, ident: int = 0, seq: int = 0) -> None:
        put(t, m.MAVLink_statustext_message(m.MAV_SEVERITY_INFO, body.encode(), ident, seq))

    adsb(-0.2, heading_cdeg=65535)  # before any time (anchored to the first), heading unknown
    put(
        0.0,
        m.MAVLink_home_position_message(
            round(HOME.lat_deg * 1e7),
            round(HOME.lon_deg * 1e7),
            round(HOME.ground_alt_m * 1e3),
            0.0,
            0.0,
            0.0,
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
        ),
    )
    text(0.0, "episode 0 start seed 0")
    n_steps = round(DURATION_S * RATE_HZ)
    for k in range(n_steps + 1):
        t = k / RATE_HZ
        if k == round(EPISODE_S * RATE_HZ):
            text(t, "episode 0 end after 10.0 s")
            text(t, "episode 1 start seed 1")
        if k % RATE_HZ == 0:
            put(
                t,
                m.MAVLink_heartbeat_message(
                    m.MAV_TYPE_FIXED_WING, m.MAV_AUTOPILOT_GENERIC, 0, 0, m.MAV_STATE_ACTIVE, 3
                ),
            )
            put(t, m.MAVLink_sys_status_message(0, 0, 0, 500, 12000, -1, -1, 0, 0, 0, 0, 0, 0))
        e, n, ve, vn, hdg = ucav(t)
        lat, lon, alt = geodetic(e, n, HEIGHT_M)
        put(
            t,
            m.MAVLink_global_position_int_message(
                round(t * 1e3),
                round(lat * 1e7),
                round(lon * 1e7),
                round(alt * 1e3),
                round(HEIGHT_M * 1e3),
                round(vn * 100),
                round(ve * 100),
                0,
                round(hdg * 100),
            ),
        )
        put(
            t,
            m.MAVLink_attitude_message(
                round(t * 1e3),
                0.3 * math.sin(t),
                0.05 * math.cos(t),
                math.radians(hdg),
                0.0,
                0.0,
                0.0,
            ),
        )
        if k % (RATE_HZ // 2) == 0:
            adsb(t + 0.05)
        if k % RATE_HZ == 0:
            put(
                t + 0.07,
                m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3),
                who="gcs",
            )
        if k == round(LONG_TEXT_S * RATE_HZ):
            text(LONG_TEXT_S, LONG_TEXT[:50], ident=7, seq=0)
            text(LONG_TEXT_S + 0.01, LONG_TEXT[50:], ident=7, seq=1)
    text(DURATION_S, "episode 1 end after 10.0 s")
    frames.sort(key=lambda f: f[0])  # stable: same-time frames keep their order
    with TlogWriter(path) as log:
        for t, frame in frames:
            log.write(START_US + round(t * clock_rate * 1e6), frame)
    return written


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> tuple[Path, Counter]:
    path = tmp_path_factory.mktemp("tlog") / "flight.tlog"
    return path, write_log(path)


@pytest.fixture(scope="module")
def tracks(log):
    return tlog_tracks(log[0])


# -- read_tlog ------------------------------------------------------------------------


def test_read_tlog_gives_every_frame_with_its_stamp(log):
    path, written = log
    got = list(read_tlog(path))
    assert len(got) == sum(written.values())
    assert Counter(msg.get_type() for _, msg in got) == written
    first_us, first = got[0]
    assert first.get_type() == "ADSB_VEHICLE" and first_us == START_US - 200_000
    stamps = np.array([us for us, _ in got])
    assert np.all(np.diff(stamps) >= 0)
    assert stamps[-1] == START_US + round(DURATION_S * 1e6) + 70_000  # the last GCS heartbeat
    # the stamps come back to the microsecond (pymavlink holds them as float seconds)
    gpi = [(us, msg) for us, msg in got if msg.get_type() == "GLOBAL_POSITION_INT"]
    assert all(us == START_US + msg.time_boot_ms * 1000 for us, msg in gpi)


def test_read_tlog_skips_garbage_and_a_cut_frame(log, tmp_path):
    path, written = log
    data = path.read_bytes()
    broken = tmp_path / "broken.tlog"
    broken.write_bytes(data + b"trailing bytes, not a frame")
    assert Counter(msg.get_type() for _, msg in read_tlog(broken)) == written
    broken.write_bytes(data[:1000] + b"\xff" * 13 + data[1000:])  # inside a frame
    got = Counter(msg.get_type() for _, msg in read_tlog(broken))
    assert sum(got.values()) >= sum(written.values()) - 2 and set(got) == set(written)
    broken.write_bytes(data[:-5])  # the last frame cut short (a run killed mid-write)
    got = Counter(msg.get_type() for _, msg in read_tlog(broken))
    assert sum(got.values()) == sum(written.values()) - 1


def test_read_tlog_a_foreign_message_alone_is_no_tlog(tmp_path):
    m = dialect()
    beat = bytearray(
        m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, 0, 0, 0, 0, 3).pack(
            m.MAVLink(None, srcSystem=255, srcComponent=190)
        )
    )
    beat[7:10] = (50_000).to_bytes(3, "little")  # a message id outside the common dialect
    path = tmp_path / "foreign.tlog"
    with TlogWriter(path) as log:
        log.write(START_US, beat)
    with pytest.raises(ValueError, match="no MAVLink message"):
        read_tlog(path)
    with TlogWriter(path) as log:
        log.write(START_US, beat)
        log.write(
            START_US + 1,
            m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, 0, 0, 0, 0, 3).pack(
                m.MAVLink(None, srcSystem=255, srcComponent=190)
            ),
        )
    assert [(us, msg.get_type()) for us, msg in read_tlog(path)] == [
        (START_US, "UNKNOWN_50000"),
        (START_US + 1, "HEARTBEAT"),
    ]


def test_read_tlog_reads_signed_frames(tmp_path):
    """MAVLink 2 signed frames (13 bytes longer) are read without the key."""
    m = dialect()
    link = m.MAVLink(None, srcSystem=1, srcComponent=1)
    link.signing.secret_key, link.signing.link_id = bytes(range(32)), 1
    link.signing.sign_outgoing, link.signing.timestamp = True, 1
    path = tmp_path / "signed.tlog"
    with TlogWriter(path) as log:
        for i in range(3):
            frame = m.MAVLink_heartbeat_message(m.MAV_TYPE_FIXED_WING, 0, 0, 0, 0, 3).pack(link)
            assert frame[2] & m.MAVLINK_IFLAG_SIGNED
            log.write(START_US + i, frame)
    assert [(us, msg.get_type()) for us, msg in read_tlog(path)] == [
        (START_US + i, "HEARTBEAT") for i in range(3)
    ]


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (None, "no such file"),
        (b"", "no MAVLink message in its 0 bytes"),
        (b"time,lat,lon\n0.0,47.0,8.5\n" * 20, "no MAVLink message in its 520 bytes"),
        ("dir", "not a file"),
    ],
)
def test_read_tlog_bad_files_one_line_error(tmp_path, content, match):
    path = tmp_path / "x.tlog"
    if content == "dir":
        path.mkdir()
    elif content is not None:
        path.write_bytes(content)
    with pytest.raises(ValueError, match=match) as err:
        read_tlog(path)  # on the call, not at the first message
    assert "\n" not in str(err.value) and str(path) in str(err.value)
    with pytest.raises(ValueError, match=match):
        tlog_tracks(path)


# -- tlog_tracks ----------------------------------------------------------------------


def test_vehicle_track_is_the_circle(tracks):
    v = tracks["vehicle"]
    n = round(DURATION_S * RATE_HZ) + 1
    assert v["time_s"].shape == (n,) and v["vel_ned_mps"].shape == (n, 3)
    t = np.arange(n) / RATE_HZ
    np.testing.assert_allclose(v["time_s"], t, atol=1e-12)
    np.testing.assert_array_equal(v["time_us"], START_US + np.round(t * 1e6).astype(int))
    e, n_, _ = geodetic_to_map(v["lat_deg"], v["lon_deg"], v["alt_m"], HOME)
    expected = np.array([ucav(x) for x in t])
    # degE7: 1.1 cm of latitude, 0.8 cm of longitude at 47 deg
    np.testing.assert_allclose(e, expected[:, 0], atol=0.01)
    np.testing.assert_allclose(n_, expected[:, 1], atol=0.01)
    np.testing.assert_allclose(np.hypot(e, n_), RADIUS_M, atol=0.01)
    np.testing.assert_allclose(v["alt_m"], HOME.ground_alt_m + HEIGHT_M, atol=0.002)
    np.testing.assert_allclose(v["relative_alt_m"], HEIGHT_M, atol=0.0005)
    np.testing.assert_allclose(v["vel_ned_mps"][:, 0], expected[:, 3], atol=0.005)
    np.testing.assert_allclose(v["vel_ned_mps"][:, 1], expected[:, 2], atol=0.005)
    np.testing.assert_array_equal(v["vel_ned_mps"][:, 2], 0.0)
    np.testing.assert_allclose(v["heading_deg"], expected[:, 4], atol=0.005)


def test_attitude_track(tracks):
    a = tracks["attitude"]
    t = np.arange(round(DURATION_S * RATE_HZ) + 1) / RATE_HZ
    np.testing.assert_allclose(a["time_s"], t, atol=1e-12)
    np.testing.assert_allclose(a["roll_rad"], 0.3 * np.sin(t), atol=1e-7)  # float32
    np.testing.assert_allclose(a["pitch_rad"], 0.05 * np.cos(t), atol=1e-7)
    np.testing.assert_allclose(a["yaw_rad"], np.radians([ucav(x)[4] for x in t]), atol=1e-6)


def test_target_track_and_its_anchored_time(tracks):
    tgt = tracks["target"]
    t = np.r_[-0.2, np.arange(0.0, DURATION_S + 1e-9, 0.5) + 0.05]
    np.testing.assert_allclose(tgt["time_s"], t, atol=1e-9)
    e, n, h = geodetic_to_map(tgt["lat_deg"], tgt["lon_deg"], tgt["alt_m"], HOME)
    expected = np.array([target(x) for x in t])
    np.testing.assert_allclose(e, expected[:, 0], atol=0.01)
    np.testing.assert_allclose(n, expected[:, 1], atol=0.01)
    np.testing.assert_allclose(h, expected[:, 2], atol=0.0005)
    np.testing.assert_allclose(tgt["hor_speed_mps"], 100.0)
    np.testing.assert_allclose(tgt["climb_mps"], 2.0)
    assert np.isnan(tgt["heading_deg"][0]) and np.all(tgt["heading_deg"][1:] == 0.0)
    assert set(tgt["callsign"]) == {"TARGET"} and set(tgt["icao_address"]) == {0xABCDE}


def test_target_time_holds_on_a_ground_station_clock(tmp_path):
    """The log's clock runs at twice the simulated time: the ADS-B time, anchored to the
    latest position, is off by the clock difference over 50 ms, not over the log."""
    path = tmp_path / "gcs.tlog"
    write_log(path, clock_rate=2.0)
    tgt = tlog_tracks(path)["target"]
    t = np.r_[-0.2, np.arange(0.0, DURATION_S + 1e-9, 0.5) + 0.05]
    error = tgt["time_s"] - t
    np.testing.assert_allclose(error[1:], 0.05, atol=1e-9)
    assert error[0] == pytest.approx(-0.2)


def test_counts_per_type_and_source(log, tracks):
    _, written = log
    assert tracks["counts"] == dict(written)
    assert tracks["messages"] == sum(written.values())
    assert tracks["counts"]["GLOBAL_POSITION_INT"] == 201
    assert tracks["counts"]["HEARTBEAT"] == 21 + 21
    assert tracks["sources"][(255, 190)] == {"HEARTBEAT": 21}
    assert tracks["sources"][(1, 1)]["HEARTBEAT"] == 21
    assert set(tracks["sources"]) == {(1, 1), (255, 190)}


def test_other_systems_make_no_track(log):
    gcs = tlog_tracks(log[0], system=255, component=190)
    assert gcs["vehicle"]["time_s"].size == 0 and gcs["target"]["time_s"].size == 0
    assert gcs["statustext"]["text"].size == 0 and gcs["home"] is None
    assert gcs["counts"]["GLOBAL_POSITION_INT"] == 201  # still counted


def test_statustext_and_episodes(tracks):
    s = tracks["statustext"]
    assert list(s["text"]) == [
        "episode 0 start seed 0",
        "episode 0 end after 10.0 s",
        "episode 1 start seed 1",
        LONG_TEXT,
        "episode 1 end after 10.0 s",
    ]
    np.testing.assert_allclose(s["time_s"], [0.0, 10.0, 10.0, LONG_TEXT_S, 20.0], atol=1e-9)
    np.testing.assert_array_equal(s["episode"], [0, 0, 1, 1, 1])
    ep = tracks["episodes"]
    np.testing.assert_array_equal(ep["episode"], [0, 1])
    np.testing.assert_allclose(ep["start_s"], [0.0, 10.0], atol=1e-9)
    np.testing.assert_allclose(ep["end_s"], [10.0, 20.0], atol=1e-9)
    v = tracks["vehicle"]
    np.testing.assert_array_equal(v["episode"], np.where(v["time_s"] < EPISODE_S, 0, 1))
    tgt = tracks["target"]
    # -1 before the first start and after the last end (the ADS-B report 50 ms after it)
    np.testing.assert_array_equal(
        tgt["episode"],
        np.select(
            [tgt["time_s"] < 0.0, tgt["time_s"] < EPISODE_S, tgt["time_s"] < DURATION_S],
            [-1, 0, 1],
            -1,
        ),
    )
    assert tgt["episode"][-1] == -1
    assert tracks["home"] == pytest.approx({"lat_deg": 47.0, "lon_deg": 8.5, "alt_m": 500.0})


def test_an_unfinished_episode_has_no_end(log, tmp_path):
    data = log[0].read_bytes()
    cut = tmp_path / "cut.tlog"
    cut.write_bytes(data[: len(data) // 4])
    ep = tlog_tracks(cut)["episodes"]
    np.testing.assert_array_equal(ep["episode"], [0])
    assert np.isnan(ep["end_s"][0])


def test_a_log_ending_inside_a_chunked_text_keeps_the_chunks(tmp_path):
    m = dialect()
    link = m.MAVLink(None, srcSystem=1, srcComponent=1)
    path = tmp_path / "chunk.tlog"
    with TlogWriter(path) as log:
        log.write(
            START_US,
            m.MAVLink_statustext_message(
                m.MAV_SEVERITY_WARNING, LONG_TEXT[:50].encode(), 3, 0
            ).pack(link),
        )
    s = tlog_tracks(path)["statustext"]
    assert list(s["text"]) == [LONG_TEXT[:50]] and list(s["severity"]) == [4]
    with TlogWriter(path) as log:  # a 50-character text, then another under the same id
        for i, body in enumerate((LONG_TEXT[:50], "next")):
            log.write(
                START_US + i,
                m.MAVLink_statustext_message(m.MAV_SEVERITY_INFO, body.encode(), 3, 0).pack(link),
            )
    assert list(tlog_tracks(path)["statustext"]["text"]) == [LONG_TEXT[:50], "next"]
    assert s["time_s"][0] == 0.0  # no message with a time: the tlog time since the first


@pytest.mark.parametrize("bad", [-1, 256, 1.0, True, "1"])
def test_tracks_bad_ids_one_line_error(log, bad):
    with pytest.raises(ValueError, match=r"system must be an int in \[0, 255\]"):
        tlog_tracks(log[0], system=bad)


# -- scripts/examples/tlog_figure.py -----------------------------------------------------------


@pytest.fixture(scope="module")
def figure_script():
    """The example script, loaded from its file (scripts/ is not a package)."""
    spec = importlib.util.spec_from_file_location("tlog_figure", FIGURE_SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_figure_script_writes_a_png(figure_script, log, tmp_path, capsys):
    out = tmp_path / "flight.png"
    assert figure_script.main([str(log[0]), "--out", str(out), "--dpi", "40"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "figure written" in capsys.readouterr().out


def test_figure_map_is_metres_at_equal_aspect_with_tangent_arrows(figure_script, tracks):
    import matplotlib.pyplot as plt
    from matplotlib.quiver import Quiver

    fig = figure_script.make_figure(tracks, "title", arrow_s=5.0)
    try:
        ax_map = fig.axes[0]
        assert ax_map.get_aspect() == 1.0
        ucav_lines = [ln for ln in ax_map.lines if ln.get_label() == "UCAV"]
        assert len(ucav_lines) == 1  # episode 0 labelled; episode 1 is a second line
        runs = [
            ln
            for ln in ax_map.lines
            if ln.get_color() == figure_script.UCAV_COLOR and len(ln.get_xdata()) > 1
        ]
        assert len(runs) == 2
        x = np.concatenate([ln.get_xdata() for ln in runs])
        y = np.concatenate([ln.get_ydata() for ln in runs])
        np.testing.assert_allclose(np.hypot(x, y), RADIUS_M, atol=0.01)
        quivers = [c for c in ax_map.collections if isinstance(c, Quiver)]
        assert len(quivers) == 2
        ucav_q = quivers[0]
        assert len(ucav_q.U) == 5  # t = 0, 5, 10, 15, 20 s
        pos = ucav_q.XY
        # on the circle the heading is the tangent, counter-clockwise
        np.testing.assert_allclose(
            pos[:, 0] * ucav_q.U + pos[:, 1] * ucav_q.V,
            0.0,
            atol=1e-3 * RADIUS_M * np.hypot(ucav_q.U, ucav_q.V).max(),
        )
        assert np.all(pos[:, 0] * ucav_q.V - pos[:, 1] * ucav_q.U > 0)
        target_q = quivers[1]
        assert len(target_q.U) == 5  # 0.05, 5.05, ..., 20.05 s (t = -0.2 s: heading unknown)
        np.testing.assert_allclose(target_q.U, 0.0, atol=1e-9)  # due north
        assert np.all(target_q.V > 0)
        assert "title" in fig._suptitle.get_text()
    finally:
        plt.close(fig)


def test_figure_home_without_home_position(figure_script, tracks):
    no_home = {**tracks, "home": None}
    origin = figure_script.origin_of(no_home)
    first = geodetic(*ucav(0.0)[:2], HEIGHT_M)
    assert (origin.lat_deg, origin.lon_deg) == pytest.approx(first[:2], abs=1e-7)
    assert origin.ground_alt_m == pytest.approx(HOME.ground_alt_m, abs=0.002)


def test_figure_title_counts(figure_script, tracks):
    title = figure_script.title_of("flight.tlog", tracks, (1, 1))
    assert title.startswith(f"flight.tlog: {tracks['messages']} messages, 2 episodes")
    assert "GLOBAL_POSITION_INT 201" in title and "255/190 21" in title
    assert "1/1 (vehicle)" in title


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["missing.tlog"], "no such file"),
        (["empty.tlog"], "no MAVLink message in its 0 bytes"),
        (["text.tlog"], "no MAVLink message"),
        (
            ["LOG", "--system", "255", "--component", "190"],
            "no GLOBAL_POSITION_INT from system 255 component 190 (sources: 1/1, 255/190",
        ),
        (["LOG", "--out", "figure.xyz"], "unknown figure type '.xyz'"),
        (["LOG", "--out", "nodir/figure.png"], "no directory"),
    ],
)
def test_figure_script_bad_input_one_line(
    figure_script, log, tmp_path, capsys, monkeypatch, args, match
):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "empty.tlog").write_bytes(b"")
    (tmp_path / "text.tlog").write_text("not a log\n" * 10)
    argv = [str(log[0]) if a == "LOG" else a for a in args]
    if "--out" not in argv:
        argv += ["--out", "figure.png"]
    assert figure_script.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("tlog_figure: error: ")
    assert match in err
    assert not (tmp_path / "figure.png").exists()


def test_figure_script_bad_option_values(figure_script, log, capsys):
    for bad in (["--arrow-s", "0"], ["--system", "300"]):
        with pytest.raises(SystemExit) as exit_:
            figure_script.main([str(log[0]), "--out", "x.png", *bad])
        assert exit_.value.code == 2
    assert "must be a finite number > 0" in capsys.readouterr().err


def test_figure_script_names_the_unit_of_each_bad_value(figure_script, log, capsys):
    """The arrow spacing is in seconds, the resolution is not."""
    for bad, expected in (
        (["--arrow-s", "nan"], "nan s must be"),
        (["--dpi", "-1"], "argument --dpi: -1 must be"),
    ):
        with pytest.raises(SystemExit) as exit_:
            figure_script.main([str(log[0]), "--out", "x.png", *bad])
        assert exit_.value.code == 2
        assert expected in capsys.readouterr().err
