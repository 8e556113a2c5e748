"""The autopilot's fast loop compiled: :meth:`FastLoop.fly`'s 120 Hz loop as one numba
kernel that calls JSBSim's C++ directly (``FGFDMExec::Run``,
``SGPropertyNode::getDoubleValue`` / ``setDoubleValue``), so an FDM step costs the FDM's
own time and no Python.

The kernel does the Python loop's arithmetic in the same order on the same doubles (no
fastmath), so a trajectory is bit-for-bit the Python loop's (``tests/test_jsbsim_native.py``).
The C++ objects are read from the Cython objects and checked by :func:`native_pointers`
against the Python API before use; where anything does not hold (another jsbsim build, no
numba, ``FDM_EXPLORER_NO_JIT=1``, ``FDM_EXPLORER_PYTHON_LOOP=1``) the back end flies the
Python loop (:func:`native_available` says why). docs/benchmarks.md gives its cost."""

from __future__ import annotations

import ctypes
import math
import os
from typing import Any

import jsbsim
import numpy as np

from fdm_explorer.config import G_MPS2
from fdm_explorer.core.jit import JIT_ENABLED

try:  # pragma: no cover - exercised by whichever configuration runs
    import numba
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic
except ImportError:  # pragma: no cover
    numba = None

#: Set to 1 to fly the Python loop whatever is available (A/B timing, debugging).
PYTHON_LOOP_ENV = "FDM_EXPLORER_PYTHON_LOOP"
M_PER_FT = 0.3048
INV_G = 1.0 / G_MPS2
#: Mangled C++ symbols of the jsbsim extension module.
SYMBOLS = {
    "run": "_ZN6JSBSim9FGFDMExec3RunEv",
    "get": "_ZNK14SGPropertyNode14getDoubleValueEv",
    "set": "_ZN14SGPropertyNode14setDoubleValueEd",
    "sim_time": "_ZNK6JSBSim9FGFDMExec10GetSimTimeEv",
}
#: Word (8 bytes) of the Cython objects holding the C++ pointer: after the object header
#: (refcount, type) an FGFDMExec holds baseptr then thisptr; an FGPropertyNode its
#: vtable then its SGSharedPtr (one pointer).
EXEC_WORD = 3
NODE_WORD = 3

_functions: dict[str, int] | None = None
_why_not: str | None = None


def _word(obj: Any, k: int) -> int:
    return ctypes.c_uint64.from_address(id(obj) + 8 * k).value


def _find_functions() -> dict[str, int] | None:
    """The C++ entry points' addresses, or None (with the reason kept) when unusable."""
    global _functions, _why_not
    if _functions is not None or _why_not is not None:
        return _functions
    if os.environ.get(PYTHON_LOOP_ENV, "") not in ("", "0"):
        _why_not = f"{PYTHON_LOOP_ENV} is set"
    elif numba is None or not JIT_ENABLED:
        _why_not = "numba is off (not installed, or FDM_EXPLORER_NO_JIT)"
    else:
        try:
            lib = ctypes.CDLL(jsbsim._jsbsim.__file__)
            _functions = {
                k: ctypes.cast(getattr(lib, s), ctypes.c_void_p).value or 0
                for k, s in SYMBOLS.items()
            }
        except (AttributeError, OSError) as exc:
            _why_not = f"jsbsim {jsbsim.__version__} does not export its C++ methods ({exc})"
        else:
            if not all(_functions.values()):
                _functions, _why_not = None, "a C++ method's address is null"
    return _functions


def native_available() -> tuple[bool, str]:
    """``(True, "")`` when the compiled loop can be used, else ``(False, why)``."""
    ok = _find_functions() is not None
    return ok, "" if ok else str(_why_not)


def native_pointers(fdm: Any, nodes: list[Any]) -> tuple[int, list[int]] | None:
    """The C++ ``FGFDMExec*`` of ``fdm`` and ``SGPropertyNode*`` of each of ``nodes``
    (None entries give 0), each checked against the Python API (module docstring); None
    when a check fails or the compiled loop is unavailable."""
    fns = _find_functions()
    if fns is None:
        return None
    exec_ptr = _word(fdm, EXEC_WORD)
    if exec_ptr == 0 or _word(fdm, EXEC_WORD - 1) != exec_ptr:
        return None
    sim_time = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_uint64)(fns["sim_time"])
    if sim_time(exec_ptr) != fdm.get_sim_time():
        return None
    get = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_uint64)(fns["get"])
    pm = fdm.get_property_manager()
    ptrs = []
    for node in nodes:
        if node is None:
            ptrs.append(0)
            continue
        p = _word(node, NODE_WORD)
        twin = pm.get_node(node.get_fully_qualified_name(), False)
        if p == 0 or twin is None or _word(twin, NODE_WORD) != p:
            return None
        ptrs.append(p)
    named = [q for q in ptrs if q]
    if len(set(named)) != len(named):  # distinct properties, distinct C++ nodes
        return None
    for node, p in zip(nodes, ptrs, strict=True):
        if node is None:
            continue
        value = node.get_double_value()
        if not (get(p) == value or (value != value and get(p) != get(p))):
            return None
    return exec_ptr, ptrs


if numba is not None:  # pragma: no branch

    @intrinsic
    def _run(typingctx: Any, fn: Any, this: Any) -> Any:
        """``((FGFDMExec*) this)->Run()`` through the address ``fn`` (result ignored)."""

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            ptr = ir.IntType(8).as_pointer()
            f = builder.inttoptr(args[0], ir.FunctionType(ir.IntType(8), [ptr]).as_pointer())
            builder.call(f, [builder.inttoptr(args[1], ptr)])
            return context.get_dummy_value()

        return types.none(types.int64, types.int64), codegen

    @intrinsic
    def _get(typingctx: Any, fn: Any, this: Any) -> Any:
        """``((SGPropertyNode*) this)->getDoubleValue()`` through the address ``fn``."""

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            ptr = ir.IntType(8).as_pointer()
            f = builder.inttoptr(args[0], ir.FunctionType(ir.DoubleType(), [ptr]).as_pointer())
            return builder.call(f, [builder.inttoptr(args[1], ptr)])

        return types.float64(types.int64, types.int64), codegen

    @intrinsic
    def _set(typingctx: Any, fn: Any, this: Any, value: Any) -> Any:
        """``((SGPropertyNode*) this)->setDoubleValue(value)`` through ``fn`` (result ignored)."""

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            ptr = ir.IntType(8).as_pointer()
            fnty = ir.FunctionType(ir.IntType(8), [ptr, ir.DoubleType()])
            f = builder.inttoptr(args[0], fnty.as_pointer())
            builder.call(f, [builder.inttoptr(args[1], ptr), args[2]])
            return context.get_dummy_value()

        return types.none(types.int64, types.int64, types.float64), codegen

    _jit = numba.njit(cache=True, nogil=True)
else:  # pragma: no cover

    def _jit(fn: Any) -> Any:
        return fn


# The kernel: FastLoop.fly's loop body, block for block (same expressions, same order).
# Pointers ``ptr``: FGFDMExec, then the nodes of bank, nz, ny, beta, vt [fps], h-agl [ft],
# q, roll-surface lift (0: none), then the setters of aileron, elevator, rudder, throttle,
# speed brake. ``fn``: the addresses of Run, getDoubleValue, setDoubleValue. ``p``: the
# constants of FastLoop.native_constants; ``s``: its state (in and out).


@_jit
def _read(
    get: int, ptr: np.ndarray, inv_w: float
) -> tuple[float, float, float, float, float, float, float]:
    lift = _get(get, ptr[8]) if ptr[8] != 0 else 0.0
    return (
        _get(get, ptr[1]),
        _get(get, ptr[2]),
        _get(get, ptr[3]),
        _get(get, ptr[4]),
        _get(get, ptr[5]) * M_PER_FT,
        lift * inv_w,
        _get(get, ptr[6]) * M_PER_FT,
    )


@_jit
def _roll(
    p: np.ndarray, bank: float, nz: float, nz_pred: float, ail_auth: float
) -> tuple[float, float, float]:
    """(bank error [rad], aileron, headroom authority): the roll block of FastLoop.fly."""
    pi = math.pi
    if p[0] != 0.0:  # vertical mode
        err = p[3]
        ail = p[4]
    else:
        err = p[1] - bank
        err = err - 2.0 * pi if err > pi else err + 2.0 * pi if err < -pi else err
        ail = p[2] * err
    ail_drop, inv_nf1, ail_per_room, ail_free_room, lim_hi = p[5], p[6], p[7], p[8], p[18]
    load = ((nz if nz >= 0.0 else -nz) - 1.0) * inv_nf1
    ail_max = 1.0 - ail_drop * (0.0 if load < 0.0 else 1.0 if load > 1.0 else load)
    room = lim_hi - nz_pred
    room = 1.0 if room >= ail_free_room else 0.0 if room < 0.0 else ail_per_room * room
    ail_back = p[34]
    ail_auth = room if room < ail_auth + ail_back else ail_auth + ail_back
    ail_max = ail_auth if ail_auth < ail_max else ail_max
    ail = -ail_max if ail < -ail_max else ail_max if ail > ail_max else ail
    return err, ail, ail_auth


@_jit
def _pitch(
    p: np.ndarray, err: float, nz: float, nz_pred: float, nz_ref: float, integ: float
) -> tuple[float, float, float]:
    """(nz reference, integrator, elevator): the pitch block of FastLoop.fly."""
    nz_base, nz_excess, unload_p, nz_step = p[9], p[10], p[11], p[12]
    kp, ki_dt, klim, ff, int_lim, lim_hi = p[13], p[14], p[15], p[16], p[17], p[18]
    lim_lo = -lim_hi
    c = math.cos(err)
    nzt = nz_base + nz_excess * c**unload_p if nz_excess > 0.0 and c > 0.0 else nz_base
    nzt = lim_hi if nzt > lim_hi else nzt
    nz_ref = (
        nz_ref - nz_step
        if nzt < nz_ref - nz_step
        else nz_ref + nz_step
        if nzt > nz_ref + nz_step
        else nzt
    )
    e = nz_ref - nz
    u = ff * (nz_ref - 1.0) + kp * e + integ
    if nz_pred > lim_hi:
        u -= klim * (nz_pred - lim_hi)
        if e < 0.0:
            integ += ki_dt * e
    elif nz_pred < lim_lo:
        u += klim * (lim_lo - nz_pred)
        if e > 0.0:
            integ += ki_dt * e
    elif (u < 1.0 or e < 0.0) and (u > -1.0 or e > 0.0):
        integ += ki_dt * e
    integ = -int_lim if integ < -int_lim else int_lim if integ > int_lim else integ
    elev = 1.0 if u < -1.0 else -1.0 if u > 1.0 else -u
    return nz_ref, integ, elev


@_jit
def _speed(
    p: np.ndarray, v_now: float, nz_ref: float, ref: float, t_int: float
) -> tuple[float, float, float, float]:
    """(speed reference, throttle integrator, throttle, speed brake): FastLoop.fly's
    speed block."""
    speed_kp, speed_ki_dt, ref_step, ref_lo, ref_hi = p[24], p[25], p[26], p[27], p[28]
    ref += ref_step
    ref = ref_lo if ref < ref_lo else ref_hi if ref > ref_hi else ref
    v_err = ref - v_now
    thr = t_int + speed_kp * v_err
    if 0.0 < thr < 1.0 or (thr >= 1.0) != (v_err > 0.0):
        t_int += speed_ki_dt * v_err
        t_int = 0.0 if t_int < 0.0 else 1.0 if t_int > 1.0 else t_int
    thr = 0.0 if thr < 0.0 else 1.0 if thr > 1.0 else thr
    if v_now < ref_lo:
        thr = 1.0
    sb = 1.0 if v_err < p[29] and nz_ref < p[30] else 0.0
    return ref, t_int, thr, sb


@_jit
def fly_kernel(
    ptr: np.ndarray, fn: np.ndarray, p: np.ndarray, s: np.ndarray, n_steps: int
) -> tuple[float, float, float, float, bool, int, float, float]:
    """``n_steps`` FDM steps of FastLoop.fly; returns ``(nz_max, nz_min, ny_max, ny_min,
    stopped, steps done, last speed, first speed)`` and leaves the loop state in ``s``."""
    run, get, put = fn[0], fn[1], fn[2]
    lead, rate_a, inv_dt, q_lead, beta_kp = p[19], p[20], p[21], p[22], p[23]
    min_h, inv_w = p[31], p[32]
    nz_ref, integ, nz_prev, nz_rate, t_int, ref = s[0], s[1], s[2], s[3], s[4], s[5]
    ail_auth = s[6]
    thr_last = sb_last = -1.0
    bank, nz, ny, beta, v_now, direct, height = _read(get, ptr, inv_w)
    nz_hi = nz_lo = nz
    ny_hi = ny_lo = ny
    v_start = v_now
    stopped = False
    n_done = 0
    for _ in range(n_steps):
        n_done += 1
        nz_lim = nz - direct if direct < 0.0 else nz
        nz_rate += rate_a * ((nz_lim - nz_prev) * inv_dt - nz_rate)
        nz_prev = nz_lim
        nz_pred = nz_lim + lead * nz_rate
        if q_lead > 0.0:
            building = v_now * _get(get, ptr[7]) * INV_G - nz_lim
            if building > 0.0:
                nz_pred += q_lead * building
        err, ail, ail_auth = _roll(p, bank, nz, nz_pred, ail_auth)
        nz_ref, integ, elev = _pitch(p, err, nz, nz_pred, nz_ref, integ)
        rud = beta_kp * beta
        rud = -1.0 if rud < -1.0 else 1.0 if rud > 1.0 else rud
        ref, t_int, thr, sb = _speed(p, v_now, nz_ref, ref, t_int)
        _set(put, ptr[9], ail)
        _set(put, ptr[10], elev)
        _set(put, ptr[11], rud)
        if thr != thr_last:
            _set(put, ptr[12], thr)
            thr_last = thr
        if sb != sb_last:
            _set(put, ptr[13], sb)
            sb_last = sb
        _run(run, ptr[0])
        bank, nz, ny, beta, v_now, direct, height = _read(get, ptr, inv_w)
        if nz > nz_hi:
            nz_hi = nz
        elif nz < nz_lo:
            nz_lo = nz
        if ny > ny_hi:
            ny_hi = ny
        elif ny < ny_lo:
            ny_lo = ny
        if not height > min_h:
            stopped = True
            break
    s[0], s[1], s[2], s[3], s[4], s[5] = nz_ref, integ, nz_prev, nz_rate, t_int, ref
    s[6] = ail_auth
    return nz_hi, nz_lo, ny_hi, ny_lo, stopped, n_done, v_now, v_start


class NativeLoop:
    """One aircraft's compiled fast loop: its C++ pointers, checked (:func:`native_pointers`).

    Build it with :meth:`build` (None when unavailable); :meth:`fly` is
    ``autopilot.fly(n_steps, io)`` of the aircraft's :class:`LoopIO`, compiled."""

    def __init__(self, ptrs: np.ndarray, fns: np.ndarray, keep: list[Any]) -> None:
        self.ptrs = ptrs
        self.fns = fns
        self._keep = keep  # the Python objects that own the C++ ones the pointers reach
        self._p = np.zeros(0)  # the constants, the fixed ones written for _for
        self._for: tuple[Any, Any, float] | None = None  # (autopilot, its gains, min height)
        self._s = np.zeros(7)

    @classmethod
    def build(cls, fdm: Any, read_nodes: list[Any], write_nodes: list[Any]) -> NativeLoop | None:
        """``read_nodes``: bank, nz, ny, beta, vt, h-agl, q, lift (None: no lift);
        ``write_nodes``: aileron, elevator, rudder, throttle, speed brake."""
        fns = _find_functions()
        found = native_pointers(fdm, [*read_nodes, *write_nodes])
        if fns is None or found is None or any(p == 0 for p in found[1][:7] + found[1][8:]):
            return None
        ptrs = np.array([found[0], *found[1]], dtype=np.int64)
        return cls(
            ptrs,
            np.array([fns["run"], fns["get"], fns["set"]], dtype=np.int64),
            [fdm, *read_nodes, *write_nodes],
        )

    def fly(
        self, autopilot: Any, n_steps: int, inv_weight: float, min_height_m: float
    ) -> tuple[float, float, float, float, bool]:
        """What ``autopilot.fly(n_steps, io)`` returns, and the same autopilot state after."""
        key = (autopilot, autopilot.gains, min_height_m)
        if (
            self._for is None
            or any(a is not b for a, b in zip(key[:2], self._for[:2], strict=True))
            or key[2] != self._for[2]
        ):
            self._p = np.array(autopilot.native_constants(n_steps, inv_weight, min_height_m))
            self._for = key
        p, s = self._p, self._s
        autopilot.native_fill(p, n_steps, inv_weight)
        s[:] = autopilot.native_state()
        nz_hi, nz_lo, ny_hi, ny_lo, stopped, n_done, v_now, v_start = fly_kernel(
            self.ptrs, self.fns, p, s, n_steps
        )
        autopilot.native_finish(s, n_done, v_now, v_start)
        return nz_hi, nz_lo, ny_hi, ny_lo, bool(stopped)
