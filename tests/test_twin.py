"""The kinematic envelope (:class:`~fdm_explorer.config.KinematicEnvelope`, the F-16's twin
``f16-twin``) and agents trained on the 19-value ``aircraft`` observation."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from fdm_explorer.config import (
    G_MPS2,
    PROTECTION_KEYS,
    ROLL_PULL_KEYS,
    KinematicEnvelope,
    MapConfig,
    load_aircraft,
    load_scenario,
)
from fdm_explorer.dynamics.kinematic import KinematicDynamics, ca_step_rows

ROOT = Path(__file__).resolve().parent.parent
TWIN_TOML = ROOT / "aircraft" / "f16-twin.toml"
TWIN = tomllib.loads(TWIN_TOML.read_text())
TABLE = TWIN["kinematic"]
#: the shipped table's altitudes, and the one of the map's middle
ALTS = TABLE["altitude_m"]
MID = ALTS.index(4250.0)
#: the shipped table reduced to the whole-vector lag model: its middle altitude's tables,
#: no roll before pull, no protection
PLAIN = {
    k: (v[MID] if k in ("n_max_g", "f_tan_max_mps2", "f_tan_min_mps2") else v)
    for k, v in TABLE.items()
    if k not in ROLL_PULL_KEYS and k not in PROTECTION_KEYS and k != "altitude_m"
}
TAU = 0.4
#: a map large enough that nothing here reaches a face [m]
BIG = MapConfig(half_width_m=1e6, h_min_m=0.0, h_max_m=1e5, boundary="terminate")


def one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text
    return text


def table(base: dict | None = None, **change) -> dict:
    """A copy of ``base`` (default :data:`PLAIN`) with keys changed (None: removed)."""
    t = copy.deepcopy(PLAIN if base is None else base)
    for k, v in change.items():
        if v is None:
            del t[k]
        else:
            t[k] = v
    return t


# ------------------------------------------------------------------ validation


def test_twin_profile_loads_with_its_envelope():
    p = load_aircraft("f16-twin")
    env = p.envelope
    assert isinstance(env, KinematicEnvelope)
    assert len(env.n_max_g) == len(env.altitude_m) == len(env.f_tan_max_mps2)
    for n_max, f_max, f_min in zip(
        env.n_max_g, env.f_tan_max_mps2, env.f_tan_min_mps2, strict=True
    ):  # per altitude
        assert len(n_max) == len(env.speed_mps) == len(f_max) == len(f_min)
        assert all(len(r) == len(env.load_g) for r in f_min)
    assert env.roll_pull and env.protected
    assert load_aircraft("paper-ucav").envelope is None
    assert load_scenario("explorer-f16").aircraft == "f16-twin"


def _bad_rows(key: str, shorter: bool) -> list:
    rows = copy.deepcopy(PLAIN[key])
    if shorter:
        rows[3] = rows[3][:-1]
    else:
        rows = rows[:-1]
    return rows


BAD = {
    "unknown key": (dict(drag=1.0), "unknown key 'drag'"),
    "missing key": (dict(n_max_g=None), "missing key 'n_max_g'"),
    "speed grid": (
        dict(speed_mps=[120.0, 140.0, 140.0] + TABLE["speed_mps"][3:]),
        "kinematic.speed_mps must increase strictly",
    ),
    "load grid": (
        dict(load_g=[1.0, 3.0, 2.0] + TABLE["load_g"][3:]),
        "kinematic.load_g must increase strictly",
    ),
    "n_max length": (
        dict(n_max_g=PLAIN["n_max_g"][:-1]),
        f"kinematic.n_max_g must be a list of {len(TABLE['speed_mps'])} finite",
    ),
    "row count": (
        dict(f_tan_max_mps2=_bad_rows("f_tan_max_mps2", False)),
        "kinematic.f_tan_max_mps2 must have one row per speed",
    ),
    "row length": (
        dict(f_tan_min_mps2=_bad_rows("f_tan_min_mps2", True)),
        "kinematic.f_tan_min_mps2[3] must be a list of 8 finite numbers",
    ),
    "min > max": (
        dict(f_tan_min_mps2=[[x + 20.0 for x in r] for r in PLAIN["f_tan_min_mps2"]]),
        "f_tan_min_mps2 must be <= f_tan_max_mps2",
    ),
    "nan": (dict(n_max_g=[math.nan] + PLAIN["n_max_g"][1:]), "kinematic.n_max_g must be a list"),
    "inf": (
        dict(speed_mps=TABLE["speed_mps"][:-1] + [math.inf]),
        "kinematic.speed_mps must be a list",
    ),
    "bool in a list": (dict(load_g=[True] + TABLE["load_g"][1:]), "kinematic.load_g must be"),
    "bool lag": (dict(response_lag_s=True), "response_lag_s = True must be a number in [0, 10]"),
    "negative lag": (dict(response_lag_s=-0.1), "response_lag_s = -0.1 must be a number"),
    "string list": (dict(speed_mps="fast"), "kinematic.speed_mps must be a list"),
    "empty list": (dict(load_g=[]), "kinematic.load_g must be a list"),
}


@pytest.mark.parametrize("case", BAD)
def test_envelope_validation_is_one_line(case):
    change, words = BAD[case]
    with pytest.raises(ValueError) as exc:
        KinematicEnvelope.from_table(table(**change), "aircraft 'x':")
    assert words in one_line(exc)
    assert one_line(exc).startswith("aircraft 'x': kinematic")


def _write_profile(tmp_path: Path, kin: dict, name: str = "twin-test") -> Path:
    lines = [f"{k} = {v!r}" for k, v in TWIN.items() if k not in ("kinematic", "name")]
    lines.append("[kinematic]")
    for k, v in kin.items():
        lines.append(f"{k} = {v!r}".replace("True", "true").replace("nan", "nan"))
    lines = [ln.replace("'", '"') for ln in lines]
    path = tmp_path / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_bad_envelope_in_a_profile_file_is_one_line(tmp_path):
    """Loading a profile whose table is bad fails at load time, naming the file's profile."""
    bad = _write_profile(tmp_path, table(speed_mps=list(reversed(TABLE["speed_mps"]))))
    with pytest.raises(ValueError) as exc:
        load_aircraft(bad)
    assert "aircraft 'twin-test': kinematic.speed_mps must increase strictly" in one_line(exc)
    good = load_aircraft(_write_profile(tmp_path, table(TABLE), name="twin-ok"))
    assert good.envelope == load_aircraft("f16-twin").envelope


# ------------------------------------------------------------------ the envelope in flight


def twin_dynamics(n: int, lag: float | None = None, tab: dict | None = None) -> KinematicDynamics:
    """``n`` twins: the shipped one, or (``lag`` or ``tab`` given) the whole-vector lag
    model of ``tab`` (default the shipped table without its roll-before-pull keys)."""
    env = load_aircraft("f16-twin").envelope
    if lag is not None or tab is not None:
        tab = {k: v for k, v in (tab or PLAIN).items() if k not in ROLL_PULL_KEYS}
        env = KinematicEnvelope.from_table({**tab, "response_lag_s": lag or 0.0}, "twin")
    p = load_aircraft("f16-twin")
    return KinematicDynamics(
        n, TAU, v_max_mps=p.v_max_mps, v_min_mps=p.v_min_mps, map_cfg=BIG, clip=False, envelope=env
    )


def _envelope_at(speed: np.ndarray, load: np.ndarray, tab: dict) -> tuple[np.ndarray, ...]:
    """n_max(v) and [f_min, f_max](v, n) of an envelope table, interpolated row by row with
    ``np.interp`` (clamped at the grids' ends)."""
    sp, ld = np.array(tab["speed_mps"]), np.array(tab["load_g"])
    n_max = np.interp(speed, sp, tab["n_max_g"])
    out = []
    for key in ("f_tan_min_mps2", "f_tan_max_mps2"):
        t = np.array(tab[key])
        out.append(
            np.array(
                [
                    np.interp(v, sp, [np.interp(n, ld, row) for row in t])
                    for v, n in zip(speed, load, strict=True)
                ]
            )
        )
    return n_max, out[0], out[1]


#: the twin's table on grids that end inside the flown speeds and load factors: 160-300
#: m/s and 1-5 g (the envelope is held at the grids' ends beyond them)
INNER = {
    "speed_mps": PLAIN["speed_mps"][2:10],
    "load_g": PLAIN["load_g"][:5],
    "n_max_g": PLAIN["n_max_g"][2:10],
    **{k: [r[:5] for r in PLAIN[k][2:10]] for k in ("f_tan_max_mps2", "f_tan_min_mps2")},
}


@pytest.mark.parametrize("tab", [PLAIN, INNER], ids=["shipped", "inner grids"])
def test_twin_stays_in_its_envelope_under_random_commands(tab):
    """Random ENU commands up to 12 g, no lag: the achieved load factor never exceeds
    n_max(v) and the tangential specific force stays in [f_min, f_max] of the table (at
    the start speed of each cycle); the limits are reached (the commands go past them)."""
    n, steps = 256, 30
    dyn = twin_dynamics(n, tab=tab)
    rng = np.random.default_rng(0)
    speed0 = rng.uniform(125.0, 395.0, n)
    direc = rng.normal(size=(n, 3))
    direc[:, 2] *= 0.3
    direc /= np.linalg.norm(direc, axis=1, keepdims=True)
    dyn.reset(np.tile([0.0, 0.0, 5e4], (n, 1)), direc * speed0[:, None])
    at_n_max = at_f_edge = 0
    for _ in range(steps):
        v0 = dyn.vel_mps.copy()
        dyn.step(rng.normal(scale=12.0 * G_MPS2 / math.sqrt(3), size=(n, 3)))
        speed = np.linalg.norm(v0, axis=1)
        u = v0 / speed[:, None]
        f = dyn.acc_mps2 + [0.0, 0.0, G_MPS2]
        f_tan = (f * u).sum(axis=1)
        load = np.linalg.norm(f - f_tan[:, None] * u, axis=1) / G_MPS2
        n_max, lo, hi = _envelope_at(speed, load, tab)
        v1 = np.linalg.norm(dyn.vel_mps, axis=1)
        ok = (v1 > 120.0 + 1e-6) & (v1 < 400.0 - 1e-6)  # the speed clamp did not act
        assert ok.mean() > 0.9
        assert (load[ok] <= n_max[ok] + 1e-6).all()
        assert (f_tan[ok] >= lo[ok] - 1e-6).all() and (f_tan[ok] <= hi[ok] + 1e-6).all()
        at_n_max += int(np.isclose(load, n_max, atol=1e-6).sum())
        at_f_edge += int(
            (np.isclose(f_tan, lo, atol=1e-6) | np.isclose(f_tan, hi, atol=1e-6)).sum()
        )
    assert at_n_max > 0.5 * n * steps
    assert at_f_edge > 0.3 * n * steps


def test_twin_command_inside_the_envelope_is_flown_as_it_is():
    """A gentle level turn at 250 m/s (1.5 g, no tangential force) is inside the envelope:
    with no lag the achieved acceleration is the command."""
    dyn = twin_dynamics(1, lag=0.0)
    dyn.reset(np.array([[0.0, 0.0, 5e4]]), np.array([[250.0, 0.0, 0.0]]))
    cmd = np.array([[0.0, -G_MPS2 * math.sqrt(1.5**2 - 1.0), 0.0]])
    dyn.step(cmd)
    np.testing.assert_allclose(dyn.acc_mps2, cmd, atol=1e-9)


@pytest.mark.parametrize("lag", [0.2, 0.8, 2.0])
def test_twin_lag_is_first_order(lag):
    """A step command (inside the envelope) is reached as 1 - exp(-k tau / T) after k
    cycles; lag 0 reaches it at once."""
    dyn = twin_dynamics(1, lag=lag)
    dyn.reset(np.array([[0.0, 0.0, 5e4]]), np.array([[250.0, 0.0, 0.0]]))
    cmd = np.array([[3.0, 0.0, 0.0]])  # along the velocity: f_tan = 3 m/s^2 < f_max
    for k in range(1, 5):
        dyn.step(cmd)
        assert dyn.acc_mps2[0, 0] == pytest.approx(
            3.0 * (1.0 - math.exp(-k * TAU / lag)), rel=1e-9
        ), k
        assert np.abs(dyn.acc_mps2[0, 1:]).max() < 1e-9
    dyn.reset(np.array([[0.0, 0.0, 5e4]]), np.array([[250.0, 0.0, 0.0]]))
    dyn.step(np.zeros((1, 3)))
    assert np.abs(dyn.acc_mps2).max() < 1e-12  # a reset forgets the lagged acceleration


def test_plain_twin_lags():
    """The whole-vector lag model with the shipped response_lag_s: a step's first cycle
    gets 1 - exp(-tau / lag)."""
    lag = TABLE["response_lag_s"]
    dyn = twin_dynamics(1, lag=lag)
    dyn.reset(np.array([[0.0, 0.0, 5e4]]), np.array([[250.0, 0.0, 0.0]]))
    dyn.step(np.array([[3.0, 0.0, 0.0]]))
    assert dyn.acc_mps2[0, 0] == pytest.approx(3.0 * (1.0 - math.exp(-TAU / lag)), rel=1e-9)


# ------------------------------------------------------------------ roll before pull

ROLL_BAD = {
    "some roll keys": (dict(nz_lag_s=None), "missing key 'nz_lag_s' (roll before pull needs"),
    "out of range": (dict(roll_rate_dps=0.0), "kinematic.roll_rate_dps = 0.0 must be a number"),
    "not a number": (dict(push_max_g="2"), "kinematic.push_max_g = '2' must be a number"),
    "a bool": (dict(tangential_lag_s=True), "kinematic.tangential_lag_s = True must be"),
    "rate at n_max": (
        dict(roll_rate_at_n_max_dps=TABLE["roll_rate_dps"] + 1.0),
        "roll_rate_at_n_max_dps must be <= roll_rate_dps",
    ),
    "altitude grid": (
        dict(altitude_m=list(reversed(ALTS))),
        "kinematic.altitude_m must increase strictly",
    ),
    "tables per altitude": (
        dict(n_max_g=TABLE["n_max_g"][:-1]),
        f"kinematic.n_max_g must have one table per altitude ({len(ALTS)})",
    ),
    "one altitude's row": (
        dict(
            f_tan_max_mps2=TABLE["f_tan_max_mps2"][:1]
            + [TABLE["f_tan_max_mps2"][1][:-1]]
            + TABLE["f_tan_max_mps2"][2:]
        ),
        "kinematic.f_tan_max_mps2[1] must have one row per speed",
    ),
    "altitude min > max": (
        dict(f_tan_min_mps2=[[[x + 20.0 for x in r] for r in t] for t in TABLE["f_tan_min_mps2"]]),
        "f_tan_min_mps2[0] must be <= f_tan_max_mps2[0]",
    ),
    "altitudes without roll": (
        dict(**{k: None for k in ROLL_PULL_KEYS}),
        "kinematic.altitude_m needs the roll-before-pull keys",
    ),
    "some protection keys": (
        dict(v_protect_lead_s=None),
        "missing key 'v_protect_lead_s' (the energy protection needs",
    ),
    "protection range": (
        dict(gamma_max_at_v_min_deg=-100.0),
        "kinematic.gamma_max_at_v_min_deg = -100.0 must be a number in",
    ),
}


@pytest.mark.parametrize("case", ROLL_BAD)
def test_roll_pull_validation_is_one_line(case):
    """The shipped table with one roll-before-pull, altitude or protection key wrong."""
    change, words = ROLL_BAD[case]
    with pytest.raises(ValueError) as exc:
        KinematicEnvelope.from_table(table(TABLE, **change), "aircraft 'x':")
    assert words in one_line(exc)
    assert one_line(exc).startswith("aircraft 'x': kinematic")


def test_shipped_twin_rolls_before_it_pulls():
    """The shipped twin flies roll before pull; without its keys the same table is the
    whole-vector lag."""
    assert load_aircraft("f16-twin").envelope.roll_pull
    assert set(ROLL_PULL_KEYS) <= set(TABLE)
    assert not KinematicEnvelope.from_table(PLAIN, "x").roll_pull


def _perp_accel(dyn: KinematicDynamics, v0: np.ndarray) -> np.ndarray:
    """The flown specific force across the start velocity ``v0`` (n, 3) [m/s^2]."""
    u = v0 / np.linalg.norm(v0, axis=1, keepdims=True)
    f = dyn.acc_mps2 + [0.0, 0.0, G_MPS2]
    return f - (f * u).sum(axis=1, keepdims=True) * u


def test_twin_pulls_along_its_lift_faster_than_it_rolls():
    """From wings level at 300 m/s: 6 g asked as a pull in the vertical (along the lift)
    builds faster than the same 6 g asked as a level turn, which needs a ~80 deg roll
    first and unloads while rolling; then the turn comes. A whole-vector lag would build
    both alike (tested on it too)."""
    n = 6.0

    def fly(dyn: KinematicDynamics, cycles: int) -> list[tuple[float, float, float]]:
        dyn.reset(np.tile([0.0, 0.0, 4250.0], (2, 1)), np.array([[300.0, 0.0, 0.0]] * 2))
        out = []
        for _ in range(cycles):
            v0 = dyn.vel_mps.copy()
            lat = np.array([v0[1, 1], -v0[1, 0], 0.0]) / np.linalg.norm(v0[1, :2])
            want = lat * G_MPS2 * math.sqrt(n * n - 1.0)
            dyn.step(np.stack([[0.0, 0.0, (n - 1.0) * G_MPS2], want]))
            f = _perp_accel(dyn, v0)
            pull = (np.linalg.norm(f[0]) / G_MPS2 - 1.0) / (n - 1.0)  # fraction of the pull
            turn = float(f[1] @ want) / float(want @ want)  # ... of the turn
            out.append((pull, turn, float(np.linalg.norm(f[1])) / G_MPS2))
        return out

    got = fly(twin_dynamics(2), 10)
    for pull, turn, _ in got[:2]:
        assert pull - turn > 0.15
    assert got[0][2] < 2.0  # unloaded while rolling: under 2 g in the first cycle
    assert got[-1][1] == pytest.approx(1.0, abs=0.05)  # and then the turn is flown
    assert got[-1][2] == pytest.approx(n, rel=0.05)
    for lag in (0.2, 1.0):
        for pull, turn, _ in fly(twin_dynamics(2, lag=lag), 2):
            assert abs(pull - turn) < 0.05


def test_twin_turn_keeps_its_energy():
    """A sustained 7 g level turn at 300 m/s with no thrust or drag (f_tan tables 0): the
    specific energy ``v^2 / 2 + g h`` holds within the equivalent of 1 m/s over 20 s (the
    roll-in climbs it a little: speed for height). Lagging the whole vector tilts the
    centripetal force forward and the CA chord adds |a|^2 tau / (2 v): both would speed
    it up (the whole-vector lag of 1 s: +100 m/s, to v_max)."""
    zero = [[[0.0] * len(r) for r in t] for t in TABLE["f_tan_max_mps2"]]
    tab = {
        **TABLE,
        "f_tan_max_mps2": zero,
        "f_tan_min_mps2": zero,
        "n_max_g": [[8.0] * len(r) for r in TABLE["n_max_g"]],
    }
    p = load_aircraft("f16-twin")
    dyn = KinematicDynamics(
        1,
        TAU,
        v_max_mps=p.v_max_mps,
        v_min_mps=p.v_min_mps,
        map_cfg=BIG,
        clip=False,
        envelope=KinematicEnvelope.from_table(tab, "twin"),
    )
    dyn.reset(np.array([[0.0, 0.0, 5e4]]), np.array([[0.0, 300.0, 0.0]]))
    n = 7.0
    e0 = 0.5 * 300.0**2 + G_MPS2 * 5e4
    for _ in range(50):
        v = dyn.vel_mps[0]
        lat = np.array([v[1], -v[0], 0.0]) / math.hypot(v[0], v[1])
        dyn.step((lat * G_MPS2 * math.sqrt(n * n - 1.0))[None])
        energy = 0.5 * float(dyn.vel_mps[0] @ dyn.vel_mps[0]) + G_MPS2 * dyn.pos_m[0, 2]
        assert abs(energy - e0) < 300.0  # 1 m/s at 300 m/s
        assert abs(dyn.vel_mps[0, 2]) < 15.0  # about level
    assert math.hypot(dyn.nz[0], dyn.ny[0]) == pytest.approx(n, rel=0.02)  # it does turn


def test_roll_pull_twin_stays_in_its_envelope_under_random_commands():
    """Random ENU commands up to 12 g: the flown load factor never exceeds n_max(v) (it is
    the mean over the cycle of a load held to n_max), the speed stays in the profile's
    band, and straight flight with no command stays straight after a reset."""
    n, steps = 256, 40
    dyn = twin_dynamics(n)
    rng = np.random.default_rng(1)
    speed0 = rng.uniform(125.0, 395.0, n)
    direc = rng.normal(size=(n, 3))
    direc[:, 2] *= 0.3
    direc /= np.linalg.norm(direc, axis=1, keepdims=True)
    dyn.reset(np.tile([0.0, 0.0, 5e4], (n, 1)), direc * speed0[:, None])
    for _ in range(steps):
        v0 = dyn.vel_mps.copy()
        dyn.step(rng.normal(scale=12.0 * G_MPS2 / math.sqrt(3), size=(n, 3)))
        load = np.linalg.norm(_perp_accel(dyn, v0), axis=1) / G_MPS2
        n_max = np.interp(np.linalg.norm(v0, axis=1), TABLE["speed_mps"], TABLE["n_max_g"][-1])
        assert (load <= n_max + 1e-6).all()
        speed = np.linalg.norm(dyn.vel_mps, axis=1)
        assert (speed >= 120.0 - 1e-6).all() and (speed <= 400.0 + 1e-6).all()
        assert np.isfinite(dyn.acc_mps2).all()
    # an 11 and a 30 deg climb: within what thrust holds (g sin(gamma) < f_tan_max)
    climb = np.array([[250.0, 0.0, 50.0], [0.0, 250.0 * math.cos(math.pi / 6), 125.0]])
    dyn2 = twin_dynamics(2)
    dyn2.reset(np.tile([0.0, 0.0, 4250.0], (2, 1)), climb)
    for _ in range(3):
        a0 = dyn2.vel_mps.copy()
        dyn2.step(np.zeros((2, 3)))
        np.testing.assert_allclose(dyn2.vel_mps, a0, atol=1e-9)  # a reset is trimmed flight


@pytest.mark.parametrize("clip", [True, False])
def test_paper_profile_is_the_plain_ca_step(clip):
    """Without an envelope a step is exactly ``ca_step_rows`` on the command."""
    n = 64
    m = MapConfig(boundary="clip" if clip else "terminate")
    dyn = KinematicDynamics(n, TAU, v_max_mps=300.0, map_cfg=m, clip=clip)
    assert dyn.envelope is None
    rng = np.random.default_rng(2)
    pos = np.column_stack([rng.uniform(-7000, 7000, (n, 2)), rng.uniform(1000, 7500, n)])
    vel = rng.normal(size=(n, 3))
    vel *= 300.0 / np.linalg.norm(vel, axis=1, keepdims=True)
    dyn.reset(pos, vel)
    p_ec, v, a = dyn.p_ec.copy(), dyn.vel_mps.copy(), dyn.acc_mps2.copy()
    pos_m, nz, ny = dyn.pos_m.copy(), dyn.nz.copy(), dyn.ny.copy()
    lim = np.tile((m.half_width_m, m.h_min_m, m.h_max_m) if clip else (np.nan,) * 3, (n, 1))
    for _ in range(20):
        cmd = rng.normal(scale=60.0, size=(n, 3))
        dyn.step(cmd)
        ca_step_rows(
            p_ec,
            v,
            a,
            cmd,
            np.zeros(n),
            np.full(n, 300.0),
            TAU,
            m.earth_radius_m,
            lim,
            pos_m,
            nz,
            ny,
        )
        for mine, ref in (
            (dyn.p_ec, p_ec),
            (dyn.vel_mps, v),
            (dyn.acc_mps2, a),
            (dyn.pos_m, pos_m),
            (dyn.nz, nz),
            (dyn.ny, ny),
        ):
            assert np.array_equal(mine, ref)


def test_twin_flies_the_f16_scenario(make_env):
    """``explorer-f16`` on the kinematic back end flies the twin: an over-the-envelope pull
    at 150 m/s is held to n_max(150 m/s) once the lag has settled."""
    env = make_env(scenario=load_scenario("explorer-f16").replace(target={"model": "straight"}))
    assert env.profile.name == "f16-twin" and env.sim.ucav.envelope is not None
    h = 4250.0
    env.reset(
        seed=0,
        options={
            "ucav_state": ([0.0, 0.0, h], [150.0, 0.0, 0.0]),
            "target_state": ([3000.0, 0.0, h], [300.0, 0.0, 0.0]),
        },
    )
    for _ in range(15):
        env.step(np.array([1.0, 0.0, 0.0], dtype=np.float32))
    speed = float(np.linalg.norm(env.state()["ucav_vel_mps"]))
    n_max = float(np.interp(speed, TABLE["speed_mps"], TABLE["n_max_g"][MID]))
    nz, ny = env.sim.ucav.nz[0], env.sim.ucav.ny[0]
    assert math.hypot(nz, ny) == pytest.approx(n_max, rel=0.1)
    assert math.hypot(nz, ny) < 0.5 * math.sqrt(env.profile.n_f**2)  # far under 8 g


# ------------------------------------------------------------------ agents


class Box19(gym.Env):
    """Spaces of the ``aircraft`` observation, nothing else."""

    observation_space = spaces.Box(-1.0, 1.0, (19,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(19, np.float32), {}

    def step(self, action):
        return np.zeros(19, np.float32), 0.0, False, False, {}


@pytest.fixture(scope="module")
def model19(tmp_path_factory) -> Path:
    from stable_baselines3 import SAC

    path = tmp_path_factory.mktemp("agents") / "sac19.zip"
    SAC(
        "MlpPolicy",
        Box19(),
        policy_kwargs={"net_arch": [8, 8]},
        buffer_size=100,
        learning_starts=0,
        batch_size=8,
        device="cpu",
        seed=0,
    ).save(path)
    return path


def test_a_19_value_model_flies_the_aircraft_scenario(model19):
    from fdm_explorer.evaluation.runner import run_episodes
    from fdm_explorer.policies.agents import AgentPolicy, load_agent

    policy = AgentPolicy(load_agent(model19))
    assert policy.obs_size == 19
    assert policy.act(np.zeros(19, np.float32)).shape == (3,)
    sc = load_scenario("explorer-f16").replace(episode={"duration_s": 2.0})
    results, _ = run_episodes(policy, sc, load_aircraft("f16-twin"), "kinematic", 4, seed=0)
    assert len(results) == 4 and all(r["steps"] >= 1 for r in results)


def test_a_19_value_model_on_the_paper_scenario_is_one_line(model19):
    from fdm_explorer.evaluation.runner import check_policy_fits, run_episodes
    from fdm_explorer.policies.agents import AgentPolicy, load_agent

    policy = AgentPolicy(load_agent(model19))
    sc = load_scenario("explorer")
    with pytest.raises(ValueError) as exc:
        run_episodes(policy, sc, load_aircraft("paper-ucav"), "kinematic", 2, seed=0)
    text = one_line(exc)
    assert "takes 19 observations" in text and "gives 12" in text
    assert "explorer-f16" in text
    check_policy_fits(policy, load_scenario("explorer-f16"))  # fits: no error
    with pytest.raises(ValueError, match="observations must have shape"):
        policy.act(np.zeros(12, np.float32))


def _full_pull(dyn: KinematicDynamics, cycles: int) -> None:
    """``cycles`` of a 9 g level-turn command, kept across each new velocity."""
    for _ in range(cycles):
        v = dyn.vel_mps
        lat = np.column_stack([v[:, 1], -v[:, 0], np.zeros(len(v))])
        lat /= np.linalg.norm(lat, axis=1, keepdims=True)
        dyn.step(lat * G_MPS2 * math.sqrt(80.0))


def test_twin_load_ceiling_follows_the_altitude():
    """A full pull at 280 m/s reaches the n_max of its altitude's row (1 km, 7.5 km), and
    halfway between two grid altitudes the mean of their rows (speed held by thrust off)."""
    hs = [ALTS[0], ALTS[-1], 0.5 * (ALTS[1] + ALTS[2])]
    n = len(hs)
    zero = [[[0.0] * len(r) for r in t] for t in TABLE["f_tan_max_mps2"]]
    tab = {**TABLE, "f_tan_max_mps2": zero, "f_tan_min_mps2": zero}
    p = load_aircraft("f16-twin")
    dyn = KinematicDynamics(
        n,
        TAU,
        v_max_mps=p.v_max_mps,
        v_min_mps=p.v_min_mps,
        map_cfg=BIG,
        clip=False,
        envelope=KinematicEnvelope.from_table(tab, "twin"),
    )
    dyn.reset(np.column_stack([np.zeros(n), np.zeros(n), hs]), np.tile([0.0, 280.0, 0.0], (n, 1)))
    _full_pull(dyn, 12)
    row = [float(np.interp(280.0, TABLE["speed_mps"], r)) for r in TABLE["n_max_g"]]
    want = [row[0], row[-1], 0.5 * (row[1] + row[2])]
    got = np.hypot(dyn.nz, dyn.ny)
    np.testing.assert_allclose(got, want, rtol=0.03)
    assert got[0] - got[1] > 1.5  # the F-16 loses ~2 g of sustained pull from 1 to 7.5 km


def test_twin_energy_protection_turns_a_slow_climb_down():
    """At 150 m/s in a 30 deg climb, a full pull up: the protection (the autopilot's climb
    limit near v_min, 20 deg at 150 m/s) pushes the flight path down toward it; without its
    keys the twin pulls on up."""
    v = 150.0 * np.array([[0.0, math.cos(math.pi / 6), 0.5]] * 2)
    free = load_aircraft("f16-twin").envelope
    plain = KinematicEnvelope.from_table(
        {k: val for k, val in TABLE.items() if k not in PROTECTION_KEYS}, "twin"
    )
    assert free.protected and not plain.protected
    gam = {}
    for name, env in (("protected", free), ("free", plain)):
        p = load_aircraft("f16-twin")
        dyn = KinematicDynamics(
            2,
            TAU,
            v_max_mps=p.v_max_mps,
            v_min_mps=p.v_min_mps,
            map_cfg=BIG,
            clip=False,
            envelope=env,
        )
        dyn.reset(np.tile([0.0, 0.0, 4250.0], (2, 1)), v)
        for _ in range(8):
            u = dyn.vel_mps / np.linalg.norm(dyn.vel_mps, axis=1, keepdims=True)
            up = np.array([0.0, 0.0, 1.0]) - u[:, 2:3] * u
            up /= np.linalg.norm(up, axis=1, keepdims=True)
            dyn.step(up * 8.0 * G_MPS2)
        gam[name] = math.degrees(math.asin(dyn.vel_mps[0, 2] / np.linalg.norm(dyn.vel_mps[0])))
    assert gam["protected"] < 25.0
    assert gam["free"] > 40.0
