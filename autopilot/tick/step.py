"""A burst: consecutive ticks of a flight flown in one compiled call, JSBSim stepped through its
C++ (:mod:`autopilot.world.cxx`), with no Python between the ticks.

:func:`fly_burst` does, tick for tick and in the same order and IEEE arithmetic, what
:meth:`autopilot.flight.loop.Flight.step` does for a flight that
:meth:`~autopilot.flight.loop.Flight.burst_reason` finds eligible, and stops before a tick it
leaves to Python (an observer restart, a non-finite command, a held command).  It is compiled
into the native module (:mod:`autopilot.aot.native`), or by numba's JIT when
``FLYWING_BURST=jit`` asks; never interpreted; ``FLYWING_BURST=0``: no bursts.  Why bursts,
what they cost and gain, and what they still copy: ``docs/design/compiled.md``.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
from numpy.typing import NDArray

from autopilot.core.units import FT_TO_M, M_TO_FT
from autopilot.tick import kernel
from autopilot.tick import native as _native
from autopilot.tick.additive import A_COUNT, additive_tick
from autopilot.tick.battery import BATT_SAME, BATTERY_COLUMNS, battery_row, battery_tick
from autopilot.tick.estimator import SENSOR_COLUMNS, estimator_tick, sensor_row
from autopilot.tick.fence import F_TYPES, FENCE_SAME, fence_tick
from autopilot.tick.metrics import COUNTERS_SIZE, count_tick
from autopilot.tick.nav import (
    N_PATH,
    N_PHI,
    N_SEQ,
    N_XT,
    NAV_OK,
    PATH_LINE,
    PATH_NONE,
    nav_tick,
    score_add,
)
from autopilot.tick.plant_terms import (
    ENV_INSIDE,
    M_ALPHA,
    M_BETA,
    M_GAM,
    M_H,
    M_HDD,
    M_LAT,
    M_LON,
    M_P,
    M_PHI,
    M_PSI,
    M_Q,
    M_R,
    M_RHO,
    M_T,
    M_THETA,
    M_THR,
    M_THRD,
    M_V,
    M_VD,
    M_VDOT,
    M_VE,
    M_VN,
    RAW_ORDER,
    TV_SIZE,
    envelope_code,
    measure_raw,
    truth_update,
    truth_values,
)
from autopilot.tick.reference import R_OUT, R_PREV, reference_tick
from autopilot.tick.row import ROW_HEAD, position_ne, row_head
from autopilot.tick.sensors import sensors_tick
from autopilot.tick.tecs import tecs_law_tick
from autopilot.tick.wind import W_AZ_COS, W_AZ_SIN, W_LAST, W_N_TERMS, wind_sum, wind_vector

Vec = NDArray[np.float64]

# --- layouts (Python fills and reads these by name: autopilot.flight.loop) ---
#: The measurement's and the raw reads' layouts are plant_terms' (the plant measures into the
#: same arrays).
_MT, _MH, _MV, _MGAM, _MALPHA, _MQ, _MTHR, _MTHRD, _MTHETA, _MPHI, _MPSI = (
    M_T, M_H, M_V, M_GAM, M_ALPHA, M_Q, M_THR, M_THRD, M_THETA, M_PHI, M_PSI)
_MP, _MR, _MBETA, _MRHO, _MLAT, _MLON, _MVN, _MVE, _MVD, _MHDD, _MVDOT = (
    M_P, M_R, M_BETA, M_RHO, M_LAT, M_LON, M_VN, M_VE, M_VD, M_HDD, M_VDOT)

#: Where the accelerometer's reads (JSBSim's pilot-point specific force, ft/s²) are in the raw
#: reads.
_RFX = RAW_ORDER.index("ACC_PILOT_X")

#: Lateral: [has heading (1/0), heading (rad), last aileron, last rudder].
LAT_SIZE = 4
#: Truth derivatives: prev (8), known_prev (2), known_used (2), n, has_prev, 1/dt.
#: Counters: saturated ticks, current saturated run, longest run, guard ticks, why it stopped.
C_REASON = COUNTERS_SIZE
C_SIZE = 6
#: What each flown tick leaves for the metrics: t, e_h, e_v, δe, δt (the state after it).
REC_COLS = 5

#: Why a burst stopped (counters[C_REASON]).
DONE, STOP_PYTHON, STOP_DIVERGED, STOP_JSBSIM = 0, 1, 2, 3
#: Rows: counters[C_ROWS] rows written into ``rows``; row constants: home latitude and
#: longitude (rad), the earth radius (m), cos(home latitude), the elevator's and the
#: throttle's effectiveness, has navigation columns (1/0), the navigation mode's index, has
#: sensor columns (1/0), has battery columns (1/0).
C_ROWS = 5
RC_HOME, RC_R, RC_COS, RC_EFF, RC_HAS_NAV, RC_MODE, RC_HAS_SENS = 0, 2, 3, 4, 6, 7, 8
RC_HAS_BATT = 9
RC_SIZE = 10

#: The law a burst flies: a paper scheme (kernel.scheme_tick, on the scheme's vectors) or
#: TECS (:func:`autopilot.tick.tecs.tecs_law_tick`, on the law's vectors: its rows read their
#: diagnostics from its state at ``diag_idx``).
LAW_SCHEME, LAW_TECS = 0, 1

_O = kernel.SCHEME_OUT.offset
O_DE, O_DT = _O["elevator_rad"], _O["throttle"]
_O_SAT_E, _O_SAT_T, _O_GUARD = (_O["elevator_saturated"], _O["throttle_saturated"],
                                _O["guard_active"])
_O_BAD, _O_UH, _O_UV = _O["bad_measurement"], _O["u_h_known"], _O["u_v_known"]

_compile_any, COMPILED = _native.compiler()
cxx_run: Any
cxx_get: Any
cxx_set: Any
if COMPILED == "jit":  # the intrinsics exist only where numba compiles
    from autopilot.tick import _cxx_calls

    cxx_run, cxx_get, cxx_set = _cxx_calls.cxx_run, _cxx_calls.cxx_get, _cxx_calls.cxx_set
else:  # native (the module holds the compiled burst) or interpreted (no bursts)
    def _interpreted(*args: Any) -> Any:
        raise RuntimeError("a burst runs only compiled")

    cxx_run = cxx_get = cxx_set = _interpreted


def _write_wind(t: float, wind: Vec, fns: Any, nodes: Any) -> None:
    """The scenario's wind at t (tick.wind's functions, the ones Scenario.apply calls) written
    to JSBSim when it differs from the last written (JSBSim's wind setters are not
    idempotent in the last bit)."""
    if wind[W_N_TERMS] == 0.0:
        return
    h, n, e, d = wind_sum(wind, t)
    if h == wind[W_LAST] and n == wind[W_LAST + 1] and e == wind[W_LAST + 2] \
            and d == wind[W_LAST + 3]:
        return
    wind[W_LAST], wind[W_LAST + 1], wind[W_LAST + 2], wind[W_LAST + 3] = h, n, e, d
    wn, we, wd = wind_vector(h, n, e, d, wind[W_AZ_COS], wind[W_AZ_SIN])
    cxx_set(fns[2], nodes[0], wn * M_TO_FT)
    cxx_set(fns[2], nodes[1], we * M_TO_FT)
    cxx_set(fns[2], nodes[2], wd * M_TO_FT)


def _row(row: Vec, m: Vec, raw: Vec, t1: float, de: float, dthr: float, a: float,
         r: float, out: Vec, diag: Vec, diag_idx: Any, td: Vec, ref: Vec, rc: Vec, nav: Vec,
         fr: Vec, est: Vec, batt: Vec) -> None:
    """The row of the state ``m`` at t1 into ``row``, as Flight.row makes a paper scheme's:
    the reference at t1 (``ref``'s values now), the command of the tick before, its
    diagnostics (``diag``: the scheme's outputs or TECS's state, at ``diag_idx``), the true
    derivatives of that tick (against its reference: ``ref``'s previous values)."""
    row_head(row, m, raw, t1, ref[R_OUT], ref[R_OUT + 5], de, dthr, a, r, rc[RC_EFF],
             rc[RC_EFF + 1], rc[RC_HOME], rc[RC_HOME + 1], rc[RC_COS])
    j = ROW_HEAD
    for i in range(diag_idx.shape[0]):
        row[j] = diag[diag_idx[i]]
        j += 1
    # the true derivatives (TruthDerivatives.values' function)
    p = R_PREV
    truth_values(td, ref[p + 1], ref[p + 2], ref[p + 3], ref[p + 4], ref[p + 6], ref[p + 7],
                 ref[p + 8], row[j:j + TV_SIZE])
    j += TV_SIZE
    row[j] = 1.0 if out[_O_SAT_E] != 0.0 or out[_O_SAT_T] != 0.0 else 0.0
    row[j + 1] = 1.0 if out[_O_GUARD] != 0.0 else 0.0
    j += 2
    if rc[RC_HAS_SENS] != 0.0:  # (Flight._sensor_values: the readings of the tick before)
        sensor_row(fr, est, row[j:j + SENSOR_COLUMNS])
        j += SENSOR_COLUMNS
    if rc[RC_HAS_NAV] != 0.0:  # (Flight._nav_values: the navigation of the tick before)
        if nav[N_PATH] == PATH_NONE:
            row[j], row[j + 1], row[j + 2], row[j + 4] = 0.0, 0.0, -1.0, 0.0
        else:
            row[j], row[j + 1], row[j + 2] = nav[N_XT], nav[N_PHI], nav[N_SEQ]
            row[j + 4] = 1.0 if nav[N_PATH] == PATH_LINE else 0.0
        row[j + 3] = rc[RC_MODE]
        j += 5
    if rc[RC_HAS_BATT] != 0.0:  # (Flight.row's battery columns)
        battery_row(batt, row[j:j + BATTERY_COLUMNS])


def _restore(st: Vec, out: Vec, nav: Vec, score: Vec, ss: Vec, est: Vec, save: Vec,
             navigating: bool) -> None:
    """A tick left to Python: its state as before the tick (``save``: st, out, nav, score,
    the sensors' and the estimator's states)."""
    a = st.shape[0]
    b = a + out.shape[0]
    st[:] = save[:a]
    out[:] = save[a:b]
    c = b + nav.shape[0]
    d = c + score.shape[0]
    if navigating:
        nav[:] = save[b:c]
        score[:] = save[c:d]
    e = d + ss.shape[0]
    if ss.shape[0] > 0:
        ss[:] = save[d:e]
        est[:] = save[e:e + est.shape[0]]


def _to_python(counters: Vec, rows: Any, pend: Vec, pending: bool) -> None:
    """Stop: the next tick is Python's.  The state reached is final, and Python flies on
    from it, so its pending row is the burst's to give (the caller writes only the row of
    the state after Python's tick)."""
    counters[C_REASON] = STOP_PYTHON
    if pending:
        rows[int(counters[C_ROWS])] = pend
        counters[C_ROWS] += 1.0


def _unsense(ss: Vec, est: Vec, nz: Vec, save: Vec, nsc: int, nss: int, sensing: bool,
             noisy: bool, nz_count: float) -> None:
    """A tick left to Python after its sensing: the sensor suite and the estimator (``save``
    holds them from ``nsc``, ``nss``) or the [noise] table's draw count as before it."""
    if sensing:
        ss[:] = save[nsc:nss]
        est[:] = save[nss:nss + est.shape[0]]
    if noisy:
        nz[A_COUNT] = nz_count


def fly_burst(n: int, fns: Any, fdm: int, meas_nodes: Any, cmd_nodes: Any, wind_nodes: Any,
              k0: int, dt: float, wind: Vec, raw: Vec, m: Vec, m_prev: Vec, vfilt: Vec,
              st: Vec, save: Vec, prm: Vec, out: Vec, lvec: Vec, lat: Vec, td: Vec,
              counters: Vec, env: Vec, rec: Any, log_every: int, rows: Any, pend: Vec,
              diag_idx: Any, rc: Vec, law: int, ref: Vec, sched_h: Vec, sched_v: Vec,
              phi_h: Any, gamma_h: Vec, phi_v: Any, gamma_v: Vec, nav: Vec,
              score: Vec, ss: Vec, faults: Any, fr: Vec, est: Vec,
              mest: Vec, nz: Vec, fence: Vec, batt: Vec) -> int:
    """Fly ticks k0 … k0 + n − 1 from the measurement ``m`` at k0 (the scenario of tick k0
    already applied); returns how many were flown, and why it stopped in
    ``counters[C_REASON]``.  Every array is updated as the Python objects would be; ``rec``
    (n × REC_COLS) gets each tick's metrics inputs, ``m_prev`` the measurement each last tick
    started from; ``save`` (state size + output size) is scratch.  With ``log_every`` > 0,
    the row of every state at a multiple of it goes into ``rows`` (counters[C_ROWS] of
    them) — every state but the last one reached, whose row the caller writes (a stop
    for Python gives that one too: Python flies on from it); ``pend``
    holds a row until the next tick is sure to be flown.  ``law``: LAW_SCHEME (``st``,
    ``prm``, ``out``: the compiled scheme's) or LAW_TECS (``st``, ``prm``: the TECS law's
    vectors, ``out``: the scheme's layout, as :func:`~autopilot.tick.tecs.tecs_law_tick`
    fills it).  ``ref``
    is the flight's reference state (:data:`autopilot.tick.reference.REF`, holding the
    reference at k0) with its schedules and its shaper's discretisation for dt: each tick's
    reference is sampled in it after the plant step, as Flight.step samples it.  ``nav`` is
    the navigator's vector (:data:`autopilot.tick.nav.NAV`), ``score`` the cross-track
    score's: with a path, each tick flies its L1 law and tests the item (one done, or a bad
    input: the tick is left to Python), and the bank it commands replaces the heading hold.
    With a realistic sensor suite (``ss`` not empty: :data:`autopilot.tick.sensors.SENS`,
    its ``faults``; the readings into ``fr``), the
    estimator ``est`` (:data:`autopilot.tick.estimator.EST`) turns each tick's readings into
    the estimate ``mest`` that navigation and the laws fly on; an estimator event leaves
    the tick to Python.  With a ``[noise]`` table instead (``nz`` not empty:
    :data:`autopilot.tick.additive.NOISE` and its entries) the laws fly on the truth plus
    its noise, in ``mest`` too.  ``fence`` is the geofence (:data:`autopilot.tick.fence.FENCE`
    and its zones): a change of its breaches leaves the tick to Python, which acts on it.
    ``batt`` is the battery (:data:`autopilot.tick.battery.BATT`), stepped first on the true
    state at t: a rise of its failsafe level leaves the tick (the battery untouched) to
    Python.  ``save`` holds st, out, nav, score, ss and est (scratch)."""
    counters[C_REASON] = DONE
    counters[C_ROWS] = 0.0
    pending = False
    ns = st.shape[0]
    no = ns + out.shape[0]
    nn = no + nav.shape[0]
    nsc = nn + score.shape[0]
    nss = nsc + ss.shape[0]
    sensing = ss.shape[0] > 0
    noisy = nz.shape[0] > 0
    nz_count = 0.0
    for i in range(n):
        k = k0 + i
        t = k * dt
        if i > 0:
            _write_wind(t, wind, fns, wind_nodes)
        o = R_OUT
        h_ref, hd_ref, hdd_ref, h3_ref, h4_ref = ref[o], ref[o + 1], ref[o + 2], ref[o + 3], \
            ref[o + 4]
        v_ref, vd_ref, vdd_ref, v3_ref = ref[o + 5], ref[o + 6], ref[o + 7], ref[o + 8]
        # (Flight.step: the battery first, on the true state at t)
        if battery_tick(batt, m[_MRHO], m[_MV], m[_MTHR], dt, False) != BATT_SAME:
            _to_python(counters, rows, pend, pending)
            return i
        save[:ns] = st
        save[ns:no] = out
        mm = m  # what the autopilot flies on: the truth, or the estimate
        if sensing:  # (Flight.step: the sensors read the truth, the estimator follows them)
            save[nsc:nss] = ss
            save[nss:nss + est.shape[0]] = est
            f = FT_TO_M
            sensors_tick(ss, faults, m, raw[_RFX] * f, raw[_RFX + 1] * f, raw[_RFX + 2] * f, fr)
            if estimator_tick(est, fr, mest) != 0:
                ss[:] = save[nsc:nss]
                est[:] = save[nss:nss + est.shape[0]]
                _to_python(counters, rows, pend, pending)
                return i
            mm = mest
        elif noisy:  # (Flight.step: Simulation.sense, the truth plus the [noise] table's)
            nz_count = nz[A_COUNT]
            additive_tick(nz, m, mest)
            mm = mest
        navigating = nav[N_PATH] != PATH_NONE
        fenced = fence[F_TYPES] != 0.0
        n_m = e_m = 0.0
        if fenced or navigating:
            n_m, e_m = position_ne(mm[_MLAT], mm[_MLON], rc[RC_HOME], rc[RC_HOME + 1],
                                   rc[RC_COS])
        # (Flight.step: the fence before navigation): a change of its breaches is Python's
        if fenced and fence_tick(fence, n_m, e_m, mm[_MH]) != FENCE_SAME:
            _unsense(ss, est, nz, save, nsc, nss, sensing, noisy, nz_count)
            _to_python(counters, rows, pend, pending)
            return i
        if navigating:  # (Flight.step: navigation before the autopilot)
            save[no:nn] = nav
            save[nn:nsc] = score
            if nav_tick(nav, t, n_m, e_m, mm[_MH], mm[_MVN], mm[_MVE], True) != NAV_OK:
                nav[:] = save[no:nn]
                _unsense(ss, est, nz, save, nsc, nss, sensing, noisy, nz_count)
                _to_python(counters, rows, pend, pending)
                return i
            score_add(score, t, nav[N_SEQ], nav[N_PATH] == PATH_LINE, nav[N_XT])
        if law == LAW_SCHEME:
            status = kernel.scheme_tick(
                mm[_MH], mm[_MV], mm[_MGAM], mm[_MALPHA], mm[_MQ], mm[_MTHR], mm[_MTHRD],
                mm[_MRHO], h_ref, hd_ref, hdd_ref, h3_ref, h4_ref, v_ref, vd_ref, vdd_ref,
                v3_ref, st, prm, out, -mm[_MVD], mm[_MHDD], mm[_MVDOT])
            flown = status == kernel.TICK_OK and out[_O_BAD] == 0.0
        else:
            flown = tecs_law_tick(prm, st, out, mm[_MT], mm[_MH], -mm[_MVD], mm[_MV],
                                  mm[_MVDOT], mm[_MTHETA], mm[_MPHI], mm[_MQ], h_ref, hd_ref,
                                  v_ref)
        if not flown:
            _restore(st, out, nav, score, ss, est, save, navigating)
            if noisy:
                nz[A_COUNT] = nz_count
            _to_python(counters, rows, pend, pending)
            return i
        de, dthr = out[O_DE], out[O_DT]
        a, r = lat[2], lat[3]
        if navigating:  # (Autopilot._bank: navigation's bank command)
            phi_cmd = nav[N_PHI]
            if math.isfinite(mm[_MPHI] + mm[_MP] + mm[_MR] + mm[_MV] + mm[_MBETA]
                             + mm[_MTHETA] + phi_cmd):
                a, r, _, _ = kernel.bank_law(mm[_MPHI], mm[_MP], mm[_MR], mm[_MV], phi_cmd,
                                             mm[_MBETA], mm[_MTHETA], lvec)
        else:
            has_hdg = lat[0] != 0.0
            hdg = lat[1] if has_hdg else 0.0
            if math.isfinite(mm[_MPHI] + mm[_MP] + mm[_MR] + mm[_MV] + mm[_MPSI] + mm[_MBETA]
                             + mm[_MTHETA] + hdg):
                a, r, _, _, _, _ = kernel.lateral_law(mm[_MPHI], mm[_MP], mm[_MR], mm[_MV],
                                                      mm[_MPSI], has_hdg, hdg, mm[_MBETA],
                                                      mm[_MTHETA], lvec)
        if not math.isfinite(de + dthr + a + r):
            _restore(st, out, nav, score, ss, est, save, navigating)
            if noisy:
                nz[A_COUNT] = nz_count
            _to_python(counters, rows, pend, pending)
            return i
        lat[2], lat[3] = a, r
        if pending:  # this tick is flown: the row of the state it started from is final
            rows[int(counters[C_ROWS])] = pend
            counters[C_ROWS] += 1.0
            pending = False
        truth_update(td, -m[_MVD], m[_MV], out[_O_UH], out[_O_UV])
        count_tick(counters, out[_O_SAT_E] != 0.0 or out[_O_SAT_T] != 0.0, out[_O_GUARD] != 0.0)
        cxx_set(fns[2], cmd_nodes[0], de)
        cxx_set(fns[2], cmd_nodes[1], dthr)
        cxx_set(fns[2], cmd_nodes[2], a)
        cxx_set(fns[2], cmd_nodes[3], r)
        m_prev[:] = m
        if cxx_run(fns[0], fdm) == 0:
            counters[C_REASON] = STOP_JSBSIM
            return i
        for j in range(meas_nodes.shape[0]):
            raw[j] = cxx_get(fns[1], meas_nodes[j])
        measure_raw(raw, m, vfilt)
        t1 = (k + 1) * dt
        reference_tick(ref, sched_h, sched_v, phi_h, gamma_h, phi_v, gamma_v, t1, dt)
        rec[i, 0], rec[i, 1], rec[i, 2], rec[i, 3], rec[i, 4] = (
            t1, m[_MH] - ref[o], m[_MV] - ref[o + 5], de, dthr)
        if envelope_code(m, env) != ENV_INSIDE:
            counters[C_REASON] = STOP_DIVERGED
            return i + 1
        if log_every > 0 and (k + 1) % log_every == 0 and i < n - 1:
            _row(pend, m, raw, t1, de, dthr, a, r, out, out if law == LAW_SCHEME else st,
                 diag_idx, td, ref, rc, nav, fr, est, batt)
            pending = True
    return n


_fly_burst_py = fly_burst
if COMPILED == "native":
    fly_burst = _compile_any(fly_burst)
elif COMPILED == "jit":
    from numba import njit

    _row = njit(_row)
    _write_wind = njit(_write_wind)
    _restore = njit(_restore)
    _to_python = njit(_to_python)
    _unsense = njit(_unsense)
    fly_burst = njit(nogil=True)(fly_burst)



#: Whether bursts are flown in this process: with the native module; on numba's JIT only when
#: ``FLYWING_BURST=jit`` asks (tests: the JIT compiles a burst in ~10 s, once a process).
AVAILABLE = (COMPILED == "native" and fly_burst is not _fly_burst_py) or (
    COMPILED == "jit" and os.environ.get("FLYWING_BURST", "").strip().lower() == "jit")
