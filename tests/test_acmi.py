"""Tacview ACMI recordings: what :class:`AcmiRecorder` writes, read back with
:func:`read_acmi`, against the simulation that was flown."""

from __future__ import annotations

import dataclasses
import math
import zipfile
from datetime import UTC, datetime

import numpy as np
import pytest

from fdm_explorer.config import G_MPS2, load_aircraft, load_scenario
from fdm_explorer.core.geometry import map_to_geodetic
from fdm_explorer.ground.acmi import EPISODE_GAP_S, AcmiRecorder, read_acmi
from fdm_explorer.ground.telemetry import EpisodeSampler
from fdm_explorer.policies.baselines import make_baseline
from fdm_explorer.sim.engine import TrackingSim

REF_TIME = datetime(2026, 1, 2, 3, 4, 5, tzinfo=UTC)
SAMPLE_HZ = 20.0  # the sampler's rate (the MAVLink stream's)
# Written to 1e-7 deg (1.1 cm of latitude) and 1 cm: half of that plus float noise.
LONLAT_TOL_DEG = 6e-8
ALT_TOL_M = 0.006


def short(duration_s: float = 8.0, **changes):
    return load_scenario("explorer").replace(episode={"duration_s": duration_s}, **changes)


def fly(
    rec,
    scenario,
    *,
    dynamics="kinematic",
    profile="paper-ucav",
    episodes=1,
    action=None,
    ucav_state=None,
    what="pursuit on kinematic",
):
    """Fly ``episodes`` episodes of one aircraft into ``rec`` (samples at SAMPLE_HZ);
    returns per episode ``(metrics, ends)``, ``ends`` the step-end states
    ``(time_s, ucav_pos, target_pos, target_vel, flight_state or None)``."""
    prof = load_aircraft(profile)
    sim = TrackingSim(scenario, prof, dynamics, 1)
    policy = make_baseline("pursuit", scenario, prof, seed=0)
    sampler = EpisodeSampler(scenario.origin)
    out = []
    try:
        for k in range(episodes):
            kw = {} if ucav_state is None else {"ucav_state": ucav_state}
            obs = sim.reset(np.random.default_rng([0, k]), **kw)
            sampler.start(sim, k)
            rec.begin_episode(k, scenario, f"{what} {k}")
            rec.sample(sampler.at(0.0))
            ends, n, metrics = [], 1, None
            while metrics is None:
                res = sim.step(policy.act(obs) if action is None else np.asarray(action))
                sampler.advance(sim)
                state = getattr(sim.ucav, "flight_state", None)
                ends.append(
                    (
                        sampler.time_s,
                        sim.ucav.pos_m[0].copy(),
                        sim.target.pos_m[0].copy(),
                        sim.target.vel_mps[0].copy(),
                        None if state is None else state(0),
                    )
                )
                while n / SAMPLE_HZ <= sampler.time_s + 1e-9:
                    rec.sample(sampler.at(n / SAMPLE_HZ))
                    n += 1
                metrics = res.episode_metrics.get(0)
                obs = res.obs
            rec.end_episode(k, metrics)
            out.append((metrics, ends))
    finally:
        close = getattr(sim.ucav, "close", None)
        if close is not None:
            close()
    return out


def ucav_and_target(data):
    """The (UCAV, target) objects of each episode, in id order."""
    obj = data["objects"]
    ids = sorted(obj)
    return [(obj[a], obj[b]) for a, b in zip(ids[::2], ids[1::2], strict=True)]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """One 8 s pursuit episode (kinematic) at 10 Hz: (path, parsed, scenario, flown); the
    map's ground 900 m above sea level, west of Greenwich."""
    path = tmp_path_factory.mktemp("acmi") / "pursuit.acmi"
    sc = short(origin={"lat_deg": 36.6, "lon_deg": -115.7, "ground_alt_m": 900.0})
    with AcmiRecorder(path, title="Pursuit, level 3", reference_time=REF_TIME) as rec:
        flown = fly(rec, sc)
    return path, read_acmi(path), sc, flown


def test_header_and_global_properties(recorded):
    path, data, sc, _ = recorded
    raw = path.read_bytes()
    text = raw.decode("utf-8")  # UTF-8, no byte-order mark, \n line ends
    assert not text.startswith("\ufeff") and "\r" not in text
    lines = text.split("\n")
    assert lines[:2] == ["FileType=text/acmi/tacview", "FileVersion=2.2"]
    assert text.endswith("\n")
    assert data["header"] == {"FileType": "text/acmi/tacview", "FileVersion": "2.2"}
    g = data["global"]
    assert g["ReferenceTime"] == "2026-01-02T03:04:05Z"
    assert g["DataSource"] == "fdm-explorer"
    assert g["Title"] == "Pursuit, level 3"
    assert "Title=Pursuit\\, level 3" in text
    # whole degrees near the data (the map origin)
    assert (g["ReferenceLongitude"], g["ReferenceLatitude"]) == ("-116", "37")
    # the header (global lines) comes before the first time frame
    first_frame = next(i for i, line in enumerate(lines) if line.startswith("#"))
    assert any(line.startswith("0,ReferenceLongitude=") for line in lines[:first_frame])


def test_frames_increase_and_samples_are_decimated(recorded):
    _, data, sc, flown = recorded
    frames = data["frames"]
    assert frames[0] == 0.0
    assert (np.diff(frames) > 0).all()
    ((ucav, target),) = ucav_and_target(data)
    times = [s[0] for s in ucav.states]
    end = flown[0][1][-1][0]
    assert end == pytest.approx(sc.episode.duration_s)
    # 10 Hz of the 20 Hz samples: 0, 0.1, ..., 8.0, first and last kept
    assert times == pytest.approx([k / 10.0 for k in range(81)], abs=1e-9)
    assert [s[0] for s in target.states] == times


def test_positions_match_the_simulation_at_step_ends(recorded):
    _, data, sc, flown = recorded
    ((ucav, target),) = ucav_and_target(data)
    by_time = {round(s[0], 3): s for s in ucav.states}
    t_by_time = {round(s[0], 3): s for s in target.states}
    _, ends = flown[0]
    assert len(ends) == 20  # 8 s at tau = 0.4 s
    for t, pos, tpos, _, _ in ends:
        for states, p in ((by_time, pos), (t_by_time, tpos)):
            lat, lon, alt = map_to_geodetic(
                np.array([p[0]]), np.array([p[1]]), np.array([p[2]]), sc.origin
            )
            s = states[round(t, 3)]
            assert s[1] == pytest.approx(float(lon[0]), abs=LONLAT_TOL_DEG)
            assert s[2] == pytest.approx(float(lat[0]), abs=LONLAT_TOL_DEG)
            assert s[3] == pytest.approx(float(alt[0]), abs=ALT_TOL_M)
        assert by_time[round(t, 3)][3] == pytest.approx(900.0 + pos[2], abs=ALT_TOL_M)


def test_the_target_points_along_its_velocity(recorded):
    """A point mass has no attitude: wings level, nose along the velocity (course from
    north clockwise, flight-path angle)."""
    _, data, _, flown = recorded
    ((_, target),) = ucav_and_target(data)
    by_time = {round(s[0], 3): s for s in target.states}
    for t, _, _, vel_enu, _ in flown[0][1]:
        ve, vn, vu = vel_enu
        s = by_time[round(t, 3)]
        assert s[4] == 0.0
        assert s[5] == pytest.approx(math.degrees(math.atan2(vu, math.hypot(ve, vn))), abs=0.006)
        assert 0.0 <= s[6] < 360.0
        yaw_error = math.remainder(s[6] - math.degrees(math.atan2(ve, vn)), 360.0)
        assert yaw_error == pytest.approx(0.0, abs=0.006)


def test_objects_are_named_coloured_and_removed_at_the_end(recorded):
    _, data, _, flown = recorded
    ((ucav, target),) = ucav_and_target(data)
    assert ucav.props["Name"] == "F-16C" and target.props["Color"] == "Red"
    assert ucav.props["Type"] == target.props["Type"] == "Air+FixedWing"
    assert ucav.props["Color"] == "Blue" and ucav.props["Coalition"] != target.props["Coalition"]
    assert ucav.removed_s == target.removed_s == ucav.states[-1][0]
    start, end = data["events"][0], data["events"][-1]
    assert (start["type"], start["time_s"]) == ("Bookmark", 0.0)
    assert start["text"] == "Episode 0: pursuit on kinematic 0"
    m = flown[0][0]
    assert end["type"] == "Message" and end["time_s"] == ucav.removed_s
    assert f"({m['termination']})" in end["text"]
    assert ("not captured" in end["text"]) == (not m["captured"])
    assert f"hold ratio {m['hold_ratio']:.3f}" in end["text"] or not m["captured"]


def test_a_right_turn_rolls_right_and_turns_the_heading_clockwise(tmp_path):
    """A level turn at constant lateral command (right): roll > 0, the heading rises, and
    the bank is the one of a coordinated level turn, atan(V psi_dot / g), from the file's
    own heading rate and airspeed."""
    path = tmp_path / "turn.acmi"
    sc = short(4.0)
    with AcmiRecorder(path, reference_time=REF_TIME) as rec:
        fly(rec, sc, action=[0.3, 0.0, 0.0], ucav_state=([0.0, 0.0, 4000.0], [0.0, 250.0, 0.0]))
    data = read_acmi(path)
    ((ucav, _),) = ucav_and_target(data)
    st = ucav.states[5:]  # (the first cycle starts from zero acceleration)
    yaw = np.unwrap(np.radians([s[6] for s in st]))
    rate = np.diff(yaw) / np.diff([s[0] for s in st])
    assert (rate > 0).all()  # clockwise from north: right
    tas = float(ucav.props["TAS"])
    bank = math.degrees(math.atan(tas * float(np.mean(rate)) / G_MPS2))
    rolls = [s[4] for s in st]
    assert min(rolls) > 5.0
    assert np.mean(rolls) == pytest.approx(bank, abs=0.5)
    assert max(abs(s[5]) for s in st) < 0.5  # level


def test_angles_are_written_in_their_ranges(tmp_path):
    """Roll in (-180, 180], yaw in [0, 360) whatever turn count the sample carries."""
    sc = short(0.8)
    sim = TrackingSim(sc, load_aircraft("paper-ucav"), "kinematic", 1)
    sim.reset(np.random.default_rng(0))
    sampler = EpisodeSampler(sc.origin)
    sampler.start(sim, 0)
    s = sampler.at(0.0)
    path = tmp_path / "angles.acmi"
    with AcmiRecorder(path, reference_time=REF_TIME) as rec:
        rec.begin_episode(0, sc, "p")
        for k, (roll, yaw) in enumerate(
            ((1.5 * math.pi, -0.5 * math.pi), (-3.0, 2.5 * math.pi), (0.25, -4.0 * math.pi))
        ):
            rec.sample(dataclasses.replace(s, time_s=float(k), roll_rad=roll, yaw_rad=yaw))
        rec.end_episode(0, {})
    ((ucav, _),) = ucav_and_target(read_acmi(path))
    assert [a for st in ucav.states for a in (st[4], st[6])] == pytest.approx(
        [-90.0, 270.0, math.degrees(-3.0), 90.0, math.degrees(0.25), 0.0], abs=0.006
    )


def test_episodes_follow_each_other_with_new_objects(tmp_path):
    path = tmp_path / "three.acmi"
    sc = short(2.0)
    with AcmiRecorder(path, reference_time=REF_TIME) as rec:
        flown = fly(rec, sc, episodes=3, what="pursuit, kinematic")
    data = read_acmi(path)
    pairs = ucav_and_target(data)
    assert len(pairs) == 3 and len(data["objects"]) == 6
    bookmarks = [e for e in data["events"] if e["type"] == "Bookmark"]
    messages = [e for e in data["events"] if e["type"] == "Message"]
    assert [b["text"] for b in bookmarks] == [
        f"Episode {k}: pursuit, kinematic {k}" for k in range(3)
    ]
    prev_end = None
    for k, ((ucav, target), (_, ends)) in enumerate(zip(pairs, flown, strict=True)):
        start = ucav.states[0][0]
        assert bookmarks[k]["time_s"] == start
        if prev_end is not None:
            assert start == pytest.approx(prev_end + EPISODE_GAP_S, abs=1e-9)
        duration = ucav.states[-1][0] - start
        assert duration == pytest.approx(ends[-1][0], abs=1e-9)
        assert ucav.removed_s == target.removed_s == ucav.states[-1][0]
        assert messages[k]["time_s"] == ucav.removed_s
        assert messages[k]["text"].startswith(f"Episode {k} ended")
        assert messages[k]["ids"] == [min(data["objects"]) + 2 * k]
        prev_end = ucav.removed_s
    assert (np.diff(data["frames"]) > 0).all()


def test_rate_keeps_first_and_last_samples(tmp_path):
    """At 3 Hz of 20 Hz samples: the first sample due at each point of the grid 0, 1/3,
    2/3, ... s, and the last one of the 2.4 s episode (off the grid) kept; above the sample
    rate every sample is."""
    for rate, want in (
        (3.0, [0.0, 0.35, 0.7, 1.0, 1.35, 1.7, 2.0, 2.35, 2.4]),
        (50.0, [k / SAMPLE_HZ for k in range(49)]),
    ):
        path = tmp_path / f"r{rate:g}.acmi"
        with AcmiRecorder(path, rate_hz=rate, reference_time=REF_TIME) as rec:
            fly(rec, short(2.4))
        ((ucav, _),) = ucav_and_target(read_acmi(path))
        assert [s[0] for s in ucav.states] == pytest.approx(want, abs=1e-9)


def test_text_properties_are_escaped(tmp_path):
    path = tmp_path / "esc.acmi"
    title = "a, b\nc, ünïcode ✈ \\"
    with AcmiRecorder(
        path, title=title, aircraft="F-16C, Block 50", author="Ann, Bob", reference_time=REF_TIME
    ) as rec:
        fly(rec, short(0.8), what="pursuit | kinematic, seed 0")
    text = path.read_text(encoding="utf-8")
    assert "0,Title=a\\, b c\\, ünïcode ✈ \\ \n" in text
    data = read_acmi(path)
    assert data["global"]["Title"] == "a, b c, ünïcode ✈ \\ "
    assert data["global"]["Author"] == "Ann, Bob"
    ((ucav, _),) = ucav_and_target(data)
    assert ucav.props["Name"] == "F-16C, Block 50"
    assert ucav.props["Pilot"] == "pursuit | kinematic, seed 0 0"
    assert data["events"][0]["text"] == "Episode 0: pursuit / kinematic, seed 0 0"


def test_end_message_uses_only_the_metrics_present(tmp_path):
    path = tmp_path / "m.acmi"
    sc = short(0.8)
    with AcmiRecorder(path, reference_time=REF_TIME) as rec:
        rec.begin_episode(0, sc, "x")
        rec.end_episode(0, {})
        rec.begin_episode(1, sc, "y")
        rec.end_episode(
            1,
            {
                "termination": "crashed",
                "captured": True,
                "hold_ratio": 0.5,
                "time_to_capture_s": 2.0,
            },
        )
        rec.begin_episode(2, sc, "z")
        rec.end_episode(
            2,
            {
                "termination": "time_limit",
                "captured": False,
                "hold_ratio": 0.0,
                "final_distance_m": 4321.4,
            },
        )
    events = read_acmi(path)["events"]
    assert [e["text"] for e in events if e["type"] == "Message"] == [
        "Episode 0 ended",
        "Episode 1 ended (crashed): captured at 2.0 s, hold ratio 0.500",
        "Episode 2 ended (time_limit): not captured, final distance 4321 m",
    ]


def test_crash_and_leaving_the_map_are_events(tmp_path):
    rec_path = tmp_path / "ev.acmi"
    sc = short(0.8)
    prof = load_aircraft("paper-ucav")
    sim = TrackingSim(sc, prof, "kinematic", 1)
    sim.reset(np.random.default_rng(0))
    sampler = EpisodeSampler(sc.origin)
    sampler.start(sim, 0)
    with AcmiRecorder(rec_path, reference_time=REF_TIME) as rec:
        for k, word in enumerate(("out_of_bounds", "crashed")):
            sampler.episode = k
            rec.begin_episode(k, sc, "p")
            rec.sample(sampler.at(0.0))
            rec.end_episode(k, {"termination": word})
    data = read_acmi(rec_path)
    ids = sorted(data["objects"])
    kinds = [
        (e["type"], e["ids"]) for e in data["events"] if e["type"] in ("LeftArea", "Destroyed")
    ]
    assert kinds == [("LeftArea", [ids[0]]), ("Destroyed", [ids[2]])]


def test_close_ends_an_open_episode(tmp_path):
    path = tmp_path / "open.acmi"
    sc = short(0.8)
    prof = load_aircraft("paper-ucav")
    sim = TrackingSim(sc, prof, "kinematic", 1)
    sim.reset(np.random.default_rng(0))
    sampler = EpisodeSampler(sc.origin)
    sampler.start(sim, 4)
    with AcmiRecorder(path, reference_time=REF_TIME) as rec:
        rec.begin_episode(4, sc, "p")
        rec.sample(sampler.at(0.0))
        sim.step(np.zeros(3))
        sampler.advance(sim)
        rec.sample(sampler.at(0.05))  # not due at 10 Hz: written at the end
    data = read_acmi(path)
    ((ucav, target),) = ucav_and_target(data)
    assert [s[0] for s in ucav.states] == [0.0, 0.05]
    assert ucav.removed_s == target.removed_s == 0.05
    assert data["events"][-1]["text"] == "Episode 4 interrupted"
    rec.close()  # (twice is fine)


def test_misuse_is_a_one_line_error(tmp_path):
    sc = short(0.8)
    prof = load_aircraft("paper-ucav")
    sim = TrackingSim(sc, prof, "kinematic", 1)
    sim.reset(np.random.default_rng(0))
    sampler = EpisodeSampler(sc.origin)
    sampler.start(sim, 0)
    with AcmiRecorder(tmp_path / "x.acmi", reference_time=REF_TIME) as rec:
        with pytest.raises(ValueError, match="sample of episode 0 while no episode"):
            rec.sample(sampler.at(0.0))
        rec.begin_episode(0, sc, "p")
        with pytest.raises(ValueError, match="has not ended"):
            rec.begin_episode(1, sc, "p")
        sim.step(np.zeros(3))
        sampler.advance(sim)
        rec.sample(sampler.at(0.2))
        sampler.episode = 1
        with pytest.raises(ValueError, match="sample of episode 1 while episode 0"):
            rec.sample(sampler.at(0.3))
        sampler.episode = 0
        with pytest.raises(ValueError, match="time order"):
            rec.sample(sampler.at(0.1))
        with pytest.raises(ValueError, match="end of episode 3 while episode 0"):
            rec.end_episode(3, {})


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"rate_hz": 0.0}, "rate_hz = 0.0: must be a finite number > 0"),
        ({"rate_hz": float("nan")}, "rate_hz = nan"),
        ({"reference_time": datetime(2026, 1, 1)}, "timezone-aware"),
    ],
)
def test_bad_arguments(tmp_path, kwargs, match):
    with pytest.raises(ValueError, match=match) as info:
        AcmiRecorder(tmp_path / "a.acmi", **kwargs)
    assert "\n" not in str(info.value)
    assert not (tmp_path / "a.acmi").exists()


@pytest.mark.parametrize("where", ["missing/dir/a.acmi", "."])
def test_an_unwritable_path_is_named(tmp_path, where):
    path = tmp_path / where
    with pytest.raises(ValueError, match="cannot write the ACMI recording") as info:
        AcmiRecorder(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_zip_acmi_is_a_zip_holding_the_text(tmp_path):
    path = tmp_path / "run.zip.acmi"
    with AcmiRecorder(path, reference_time=REF_TIME) as rec:
        fly(rec, short(0.8))
    with zipfile.ZipFile(path) as zf:
        assert zf.namelist() == ["run.txt.acmi"]
        assert zf.read("run.txt.acmi").startswith(b"FileType=text/acmi/tacview\n")
    ((ucav, _),) = ucav_and_target(read_acmi(path))
    assert len(ucav.states) == 9


def test_read_acmi_of_another_writer(tmp_path):
    """CRLF, a byte-order mark, comments, the 3- and 9-field transforms, empty fields
    (unchanged), multi-line text and an escaped comma."""
    text = (
        "\ufeffFileType=text/acmi/tacview\r\nFileVersion=2.1\r\n"
        "// a comment\r\n"
        "0,ReferenceLongitude=-116,ReferenceLatitude=36\r\n"
        "0,Comments=two\\\r\nlines\r\n"
        "#0\r\n"
        "a1,T=0.5|0.25|6000,Name=Foo\\, Bar\r\n"
        "#1.5\r\n"
        "a1,T=0.6|||10|-5|90|1|2|91\r\n"
        "#2\r\n"
        "a1,T=||6100\r\n"
        "-a1\r\n"
        "0,Event=Destroyed|a1|\r\n"
    )
    path = tmp_path / "other.acmi"
    path.write_bytes(text.encode("utf-8"))
    data = read_acmi(path)
    assert data["header"]["FileVersion"] == "2.1"
    assert data["global"]["Comments"] == "two\nlines"
    obj = data["objects"][0xA1]
    assert obj.props["Name"] == "Foo, Bar"
    assert obj.states == [
        (0.0, -115.5, 36.25, 6000.0, None, None, None),
        (1.5, pytest.approx(-115.4), 36.25, 6000.0, 10.0, -5.0, 90.0),
        (2.0, pytest.approx(-115.4), 36.25, 6100.0, 10.0, -5.0, 90.0),
    ]
    assert (obj.first_s, obj.removed_s) == (0.0, 2.0)
    assert data["events"] == [{"time_s": 2.0, "type": "Destroyed", "ids": [0xA1], "text": ""}]
    assert data["frames"] == [0.0, 1.5, 2.0]


@pytest.mark.parametrize(
    "content, match",
    [
        (b"hello\n", "expected the header line 'FileType=...'"),
        (b"FileType=text/acmi/tacview\nFileVersion=1.0\n", "only 2.x"),
        (b"FileType=text/acmi/tacview\nFileVersion=2.2\n#x\n", "line 3: bad time frame"),
        (b"FileType=text/acmi/tacview\nFileVersion=2.2\n#0\nzz,T=1|2\n", "bad object id"),
        (b"FileType=text/acmi/tacview\nFileVersion=2.2\n#0\n1,T=1|2\n", "has 2 fields"),
        (b"\xff\xfeF\x00", "not UTF-8"),
        (b"", "no 'FileType="),
    ],
)
def test_read_acmi_rejects_what_is_not_acmi(tmp_path, content, match):
    path = tmp_path / "bad.acmi"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=match) as info:
        read_acmi(path)
    assert "\n" not in str(info.value)


@pytest.mark.jsbsim
def test_jsbsim_attitude_is_the_fdm_s(tmp_path):
    """JSBSim flies its own attitude: at each step end the file holds the FDM's Euler
    angles (degrees; roll in (-180, 180], yaw in [0, 360)) and the positions."""
    pytest.importorskip("jsbsim")
    path = tmp_path / "f16.acmi"
    sc = short(2.0)
    with AcmiRecorder(path, reference_time=REF_TIME) as rec:
        ((_, ends),) = fly(rec, sc, dynamics="jsbsim", profile="f16", what="pursuit on jsbsim")
    ((ucav, _),) = ucav_and_target(read_acmi(path))
    by_time = {round(s[0], 3): s for s in ucav.states}
    for t, pos, _, _, fs in ends:
        s = by_time[round(t, 3)]
        lat, lon, alt = map_to_geodetic(
            np.array([pos[0]]), np.array([pos[1]]), np.array([pos[2]]), sc.origin
        )
        assert s[1:3] == pytest.approx((float(lon[0]), float(lat[0])), abs=LONLAT_TOL_DEG)
        assert s[3] == pytest.approx(float(alt[0]), abs=ALT_TOL_M)
        want = (
            math.degrees(math.remainder(fs["roll_rad"], 2 * math.pi)),
            math.degrees(fs["pitch_rad"]),
        )
        assert s[4:6] == pytest.approx(want, abs=0.006)
        assert 0.0 <= s[6] < 360.0
        yaw_error = math.remainder(s[6] - math.degrees(fs["yaw_rad"]), 360.0)
        assert yaw_error == pytest.approx(0.0, abs=0.006)
