"""Under the floor of a Python-driven tick: a compiled loop that drives JSBSim's C++ through
the jsbsim wheel's own library, against the bare step and the Python tick, in one run.

    python benchmarks/bench_compiled_tick.py [--duration 65] [--repeats 5]

An experiment for issue 16 (item 4: "if you find a way under the floor, measure it first"),
not flywing's tick.  The jsbsim wheel exports JSBSim's C++ symbols from its ``_jsbsim.so``
(``JSBSim::FGFDMExec::Run()``, ``SGPropertyNode::getDoubleValue()`` and
``setDoubleValue(double)``), so numba-compiled code can call them through ctypes function
pointers, with no JSBSim build: the C++ objects are the ones the Python wrappers hold (the
pointer is read from the Cython object; the layout is checked, see :func:`_cxx_pointers`).

Sections:

``io_floor`` — JSBSim's ``run()``, the 26 property reads of a measurement and the 4 command
    writes, per step: from Python (the bound getters flywing uses) and from one compiled
    loop, against the bare step (``plant.advance``) in the same run;
``tick`` — the paper mission's whole control tick with ccntsm-hsmo compiled into one loop:
    wind and fault writes, flywing's measurement arithmetic (a copy of
    ``FlywingPlant.measure``), the compiled scheme (``kernel.scheme_tick``), the heading hold
    (``kernel.lateral_law``), the command writes, ``Run()``, the 26 reads (the measurement
    is :func:`autopilot.tick.step._measure`, which mirrors it), and a row of 48
    values written into a preallocated block **every tick**; against ``Flight.step`` (no
    logging, no bridge) and the bare step in the same run.  ``compiled_no_rows`` is the same
    loop keeping only h, V, δe and δt; ``row_every_tick_us`` the difference (what the row
    costs in compiled code).  The reference, wind and faults
    the compiled loop uses are the ones a Python flight of the same mission produced, tick by
    tick (the reference shaper, the scenario and the navigator are not compiled here), and
    the compiled flight is compared with that Python flight: the largest differences of
    altitude, airspeed and the two commands over the whole flight.

This process runs the kernel on numba's JIT (``FLYWING_NATIVE=0``: compiled code can call
JIT functions, not the ahead-of-time module), so its ``Flight.step`` is the JIT one — about
1.2× the native one (``bench_parts.py --only native_vs_jit``).  The function pointers are
constants of the compiled code, valid in this process only: nothing is cached on disk.
Nothing is asserted; the figures are the median of ``--repeats`` (CPU time) with the least.
"""

from __future__ import annotations

import os

os.environ["FLYWING_NATIVE"] = "0"  # before autopilot is imported (see the docstring)

import argparse
import ctypes
import math
import statistics
import time
from typing import Any

import jsbsim
import numba
import numpy as np
from _common import CONTROLLER, PAPER_MISSION, emit, load_average, say

from autopilot.core.messages import Command
from autopilot.flight.loop import Flight
from autopilot.mission.mission import load_mission
from autopilot.tick import kernel
from autopilot.tick import step as burst
from autopilot.world import properties as P  # noqa: N812 (as jsbsim_plant.py names it)
from autopilot.world.plant import (
    MEASURED,
    FlywingPlant,
    InitialState,
)

_SO = ctypes.CDLL(jsbsim._jsbsim.__file__)


def _fn(symbol: str, restype: Any, *argtypes: Any) -> Any:
    address = ctypes.cast(getattr(_SO, symbol), ctypes.c_void_p).value
    return ctypes.CFUNCTYPE(restype, *argtypes)(address)


RUN = _fn("_ZN6JSBSim9FGFDMExec3RunEv", ctypes.c_bool, ctypes.c_void_p)
GET = _fn("_ZNK14SGPropertyNode14getDoubleValueEv", ctypes.c_double, ctypes.c_void_p)
SET = _fn("_ZN14SGPropertyNode14setDoubleValueEd", ctypes.c_bool, ctypes.c_void_p,
          ctypes.c_double)

_COMMANDS = (P.ELEVATOR_CMD, P.THROTTLE_CMD, P.AILERON_CMD, P.RUDDER_CMD)
_SCENARIO = (P.WIND_N, P.WIND_E, P.WIND_D, P.ELEVATOR_EFF, P.THROTTLE_EFF)
ROW_COLS = 48


def _word(obj: object, offset: int) -> int:
    return int(ctypes.c_void_p.from_address(id(obj) + offset).value or 0)


def _cxx_pointers(plant: FlywingPlant) -> tuple[int, Any, Any, Any]:
    """The C++ FGFDMExec and the property nodes (measured, commands, scenario) behind the
    plant's Python wrappers.

    jsbsim 1.3's Cython layout: FGFDMExec is (PyObject head, baseptr, thisptr, …) with
    baseptr == thisptr; FGPropertyNode is (head, vtable, SGSharedPtr) — the vtable word is the
    same for every node, the node pointer differs.  Both are checked here, and every node's
    value read through its pointer must equal the Python wrapper's: a different layout raises
    instead of calling through a wrong pointer.
    """
    fdm = plant._fdm
    if _word(fdm, 16) != _word(fdm, 24) or not _word(fdm, 24):
        raise RuntimeError("jsbsim.FGFDMExec's layout is not the one this experiment knows")
    nodes = [plant._node[p.name] for p in MEASURED]
    if len({_word(n, 16) for n in nodes}) != 1 or len({_word(n, 24) for n in nodes}) != len(
            nodes):
        raise RuntimeError("jsbsim.FGPropertyNode's layout is not the one this experiment knows")

    def ptrs(props: Any) -> Any:
        out = np.array([_word(plant._node[p.name], 24) for p in props], dtype=np.int64)
        for p, addr in zip(props, out, strict=True):
            node = plant._node[p.name]
            if GET(int(addr)) != node.get_double_value():
                raise RuntimeError(f"the C++ read of {p.name} differs from the Python one")
        return out

    return _word(fdm, 24), ptrs(MEASURED), ptrs(_COMMANDS), ptrs(_SCENARIO)


# ------------------------------------------------------------------------------ io floor
@numba.njit(cache=False)
def _io_loop(n: int, fdm: int, meas: Any, cmds: Any, raw: Any) -> float:
    s = 0.0
    for _ in range(n):
        RUN(fdm)
        for i in range(meas.size):
            raw[i] = GET(meas[i])
        for j in range(cmds.size):
            SET(cmds[j], 0.0)
        s += raw[1]
    return s


# ------------------------------------------------------------------------------ the tick
# the measurement is autopilot/tick/step.py's (its layout: Measurement's fields in order)
M_SIZE = burst.M_SIZE
M_VD, M_HDD, M_VDOT = (burst.M_FIELDS.index("vd_mps"), burst.M_FIELDS.index("h_ddot_mps2"),
                       burst.M_FIELDS.index("v_dot_mps2"))
_measure = burst._measure
ROW_STATE = 16  # the row's first 16 columns: t … ρ, then the commands


@numba.njit(cache=False)
def _fly(k0: int, n: int, fdm: int, meas: Any, cmds: Any, scen: Any, scen_k: Any, ref: Any,
         heading: float, st: Any, prm: Any, out: Any, lvec: Any, m: Any, vfilt: Any,
         raw: Any, block: Any, de_i: int, dt_i: int, rows: bool) -> int:
    """Ticks k0 … n−1 from the measurement m at k0; with ``rows``, a row of t_{k+1} into
    block[k + 1] every tick (block[:, 1], [:, 2], [:, 15], [:, 16] — h, V, δe, δt — always);
    the tick it stopped at (n: all flown)."""
    last = np.full(scen.size, np.nan)
    a, r = 0.0, 0.0
    for k in range(k0, n):
        for j in range(scen.size):  # the scenario's wind and faults of tick k, where changed
            if scen_k[k, j] != last[j]:
                SET(scen[j], scen_k[k, j])
                last[j] = scen_k[k, j]
        status = kernel.scheme_tick(
            m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[14],
            ref[k, 0], ref[k, 1], ref[k, 2], ref[k, 3], ref[k, 4],
            ref[k, 5], ref[k, 6], ref[k, 7], ref[k, 8], st, prm, out,
            -m[M_VD], m[M_HDD], m[M_VDOT])
        if status != kernel.TICK_OK:
            return k
        de, dthr = out[de_i], out[dt_i]
        if math.isfinite(m[9] + m[11] + m[12] + m[2] + m[10] + m[13] + m[8] + heading):
            a, r, _, _, _, _ = kernel.lateral_law(m[9], m[11], m[12], m[2], m[10], True,
                                                  heading, m[13], m[8], lvec)
        SET(cmds[0], de)
        SET(cmds[1], dthr)
        SET(cmds[2], a)
        SET(cmds[3], r)
        if not RUN(fdm):
            return k
        for i in range(meas.size):
            raw[i] = GET(meas[i])
        _measure(raw, m, vfilt)
        row = block[k + 1]  # the row of t_{k+1}: state, references, commands, diagnostics
        if not rows:
            row[1], row[2], row[15], row[16] = m[1], m[2], de, dthr
            continue
        for i in range(ROW_STATE):
            row[i] = m[i]
        row[15], row[16], row[17], row[18] = de, dthr, a, r
        for i in range(9):
            row[19 + i] = ref[k, i]
        for i in range(min(out.size, ROW_COLS - 28)):
            row[28 + i] = out[i]
    return n


def _python_record(n: int) -> dict[str, Any]:
    """A Python flight of n ticks: the reference, wind and faults each tick used, and the
    state and commands it flew (the compiled flight is compared with these)."""
    fl = Flight(load_mission(PAPER_MISSION), CONTROLLER)
    nodes = [fl.plant._node[p.name] for p in _SCENARIO]
    ref = np.empty((n, 9))
    scen = np.empty((n, len(_SCENARIO)))
    hv = np.empty((n + 1, 2))
    cmd = np.empty((n, 2))
    hv[0] = fl.measurement.h_m, fl.measurement.v_mps
    for k in range(n):
        r = fl.ref
        ref[k] = (r.h_m, r.h_dot_mps, r.h_ddot_mps2, r.h_dddot_mps3, r.h_d4_mps4, r.v_mps,
                  r.v_dot_mps2, r.v_ddot_mps3, r.v_d3_mps4)
        if not fl.step():
            raise RuntimeError(f"the Python flight ended at tick {k}: {fl.diverged}")
        scen[k] = [node.get_double_value() for node in nodes]
        hv[k + 1] = fl.measurement.h_m, fl.measurement.v_mps
        cmd[k] = fl.command.elevator_rad, fl.command.throttle
    return {"ref": ref, "scen": scen, "hv": hv, "cmd": cmd,
            "heading": float(fl.heading_ref_rad or 0.0)}


def _compiled_flight(rec: dict[str, Any], n: int, rows: bool = True
                     ) -> tuple[float, dict[str, float]]:
    """The compiled flight from tick 1 (tick 0, the observers' start, flown by Python as the
    Python flight did): CPU µs per tick and its largest differences from the Python flight."""
    fl = Flight(load_mission(PAPER_MISSION), CONTROLLER)
    fl.step()
    plant, sch = fl.plant, fl.scheme
    fdm, meas, cmds, scen = _cxx_pointers(plant)
    s = fl.measurement
    m = np.array([getattr(s, f) for f in burst.M_FIELDS])
    vfilt = np.array(plant._last_v, dtype=np.float64)
    block = np.zeros((n + 1, ROW_COLS))
    raw = np.empty(meas.size)
    args = (fdm, meas, cmds, scen, rec["scen"], rec["ref"], rec["heading"], sch._st, sch._prm,
            sch._out, fl.autopilot.lateral_gains.vector(), m, vfilt, raw, block,
            kernel.SCHEME_OUT["elevator_rad"], kernel.SCHEME_OUT["throttle"], rows)
    c0 = time.process_time_ns()
    last = _fly(1, n, *args)
    us = (time.process_time_ns() - c0) / 1e3 / max(1, n - 1)
    if last != n:
        raise RuntimeError(f"the compiled flight stopped at tick {last}")
    hv, cm = rec["hv"][: n + 1], rec["cmd"][:n]
    diff = {
        "max_abs_dh_m": float(np.max(np.abs(block[2:, 1] - hv[2:, 0]))),
        "max_abs_dv_mps": float(np.max(np.abs(block[2:, 2] - hv[2:, 1]))),
        "max_abs_d_elevator_rad": float(np.max(np.abs(block[2:, 15] - cm[1:, 0]))),
        "max_abs_d_throttle": float(np.max(np.abs(block[2:, 16] - cm[1:, 1]))),
        "ticks_identical_h_v_commands": int(np.sum(
            (block[2:, 1] == hv[2:, 0]) & (block[2:, 2] == hv[2:, 1])
            & (block[2:, 15] == cm[1:, 0]) & (block[2:, 16] == cm[1:, 1]))),
        "ticks_compared": n - 1,
    }
    return us, diff


def _python_flight_us(n: int) -> float:
    fl = Flight(load_mission(PAPER_MISSION), CONTROLLER)
    fl.step()
    step = fl.step
    c0 = time.process_time_ns()
    for _ in range(n - 1):
        step()
    return (time.process_time_ns() - c0) / 1e3 / (n - 1)


def _bare_us(plant: FlywingPlant, n: int) -> float:
    ic = InitialState()
    plant.reset(ic)
    plant.set_command(Command(0.0, ic.throttle_pos))
    c0 = time.process_time_ns()
    plant.advance(n)
    return (time.process_time_ns() - c0) / 1e3 / n


def _stat(xs: list[float]) -> dict[str, float]:
    return {"median_us": round(statistics.median(xs), 3), "min_us": round(min(xs), 3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=65.0, help="simulated s of the tick run")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    load0 = load_average()
    mission = load_mission(PAPER_MISSION)
    n = round(args.duration / mission.dt_s)

    say("io floor …")
    plant = FlywingPlant(Flight(mission, CONTROLLER).plant_params, dt_s=mission.dt_s)
    plant.reset(InitialState())
    fdm, meas, cmds, _ = _cxx_pointers(plant)
    raw = np.empty(meas.size)
    _io_loop(10, fdm, meas, cmds, raw)
    getters, setters, run = plant._meas_getters, plant._cmd_setters, plant._fdm.run
    chunk = 1000
    io: dict[str, list[float]] = {"bare": [], "python": [], "compiled": []}
    for _ in range(args.repeats):
        io["bare"].append(_bare_us(plant, chunk))
        plant.reset(InitialState())
        c0 = time.process_time_ns()
        for _ in range(chunk):
            run()
            [g() for g in getters]
            for s in setters:
                s(0.0)
        io["python"].append((time.process_time_ns() - c0) / 1e3 / chunk)
        plant.reset(InitialState())
        c0 = time.process_time_ns()
        _io_loop(chunk, fdm, meas, cmds, raw)
        io["compiled"].append((time.process_time_ns() - c0) / 1e3 / chunk)
    bare_io = statistics.median(io["bare"])

    say(f"recording a Python flight of {n} ticks …")
    rec = _python_record(n)
    say("compiling the tick …")
    _compiled_flight(rec, min(n, 200))  # compiles _fly (not timed)
    tick: dict[str, list[float]] = {"bare": [], "python_flight_step": [], "compiled": [],
                                    "compiled_no_rows": []}
    diff: dict[str, float] = {}
    for i in range(args.repeats):
        say(f"repeat {i + 1}/{args.repeats}")
        tick["bare"].append(_bare_us(plant, chunk))
        us, diff = _compiled_flight(rec, n)
        tick["compiled"].append(us)
        tick["compiled_no_rows"].append(_compiled_flight(rec, n, rows=False)[0])
        tick["python_flight_step"].append(_python_flight_us(n))
        tick["bare"].append(_bare_us(plant, chunk))
    bare = statistics.median(tick["bare"])
    comp = statistics.median(tick["compiled"])
    py = statistics.median(tick["python_flight_step"])
    figures = {
        "io_floor": {
            **{k: _stat(v) for k, v in io.items()},
            "python_vs_bare": round(statistics.median(io["python"]) / bare_io, 2),
            "compiled_vs_bare": round(statistics.median(io["compiled"]) / bare_io, 2),
        },
        "tick": {
            **{k: _stat(v) for k, v in tick.items()},
            "compiled_vs_bare": round(comp / bare, 2),
            "python_flight_step_vs_bare": round(py / bare, 2),
            "python_over_compiled": round(py / comp, 2),
            "compiled_x_realtime": round(mission.dt_s * 1e6 / comp, 1),
            "python_x_realtime": round(mission.dt_s * 1e6 / py, 1),
            "row_every_tick_us": round(comp - statistics.median(tick["compiled_no_rows"]), 3),
            "ticks": n,
            "against_the_python_flight": diff,
        },
    }
    emit("bench_compiled_tick", "µs per step/tick: JSBSim driven from compiled code through "
         "the wheel's C++ symbols, against Python and the bare step", figures, load0,
         "python benchmarks/bench_compiled_tick.py",
         notes=["CPU time per step or tick; median of repeats, and the least disturbed",
                "the compiled tick logs a 48-value row every tick; Flight.step logs none",
                "the reference, wind and faults of the compiled flight are the Python "
                "flight's, recorded tick by tick: the shaper, scenario and navigator are not "
                "compiled here"])


if __name__ == "__main__":
    main()
