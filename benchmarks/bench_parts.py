"""µs per tick of each part of a control tick, on inputs recorded from the paper mission.

    python benchmarks/bench_parts.py [--record-s 20] [--repeats 7]

The paper mission is flown for ``--record-s`` simulated seconds with
ccntsm-hsmo (through the throttle fault at 15 s) while a recorder around the
scheme keeps every tick's measurement and reference.  Then:

``compiled`` — the parts of the compiled kernel (autopilot/tick/kernel.py),
    each replayed on the recorded inputs **inside a compiled loop**, so the
    figure is the part's own cost with no Python call around it:
    ``f_G`` (the generated Lie terms), ``hsmo_altitude`` (order 5),
    ``hsmo_velocity`` (order 4), ``law_ccntsm`` (guarded inversion included)
    and ``scheme_tick`` (all of them, with limits and bookkeeping);
``native_vs_jit`` — ``Scheme.update`` and one ``Flight.step`` with the kernel compiled ahead
    of time (autopilot/aot/native.py: no dispatcher between Python and the code) and with
    numba's JIT, in fresh processes run alternately, and the ratios (this process itself
    runs on the JIT: its compiled loops call the kernel from numba code);
``python_boundary`` — what a tick pays to reach the kernel from Python:
    ``Scheme.update`` on the recorded inputs (argument passing, the diagnostics
    object, the command), and the same ``Scheme.update`` run interpreted
    (``NUMBA_DISABLE_JIT=1`` in a subprocess: the same source in CPython, which
    is what the compiled kernel saves);
``plant`` — JSBSim's ``run()``, ``measure()`` and ``set_command`` in flight;
``runner`` — the runner's other per-tick parts, each called alone in a
    flight's state (reference, lateral hold, wind and faults, truth
    derivatives, metrics, envelope) and one whole ``Flight.step``;
``bridge`` — ``TelemetryStreamer.on_tick`` per control tick on a flight's state,
    streaming to a loopback receiver process (it builds the telemetry and ticks the
    bridge when a stream is due or a poll is), with the streams joined into datagrams
    (as flown) and, interleaved, one datagram per packet (the bridge before);
``logging`` — one row as ``fly`` logs it (``Flight.row`` into the CSV block writer,
    inline), the build alone, and per control tick with rows at 1 kHz and at 100 Hz (the
    CLI's default);
``python_calls`` — exact counts of Python-level calls per tick, per row and per
    ``on_tick`` (deterministic: comparable across hosts and loads);
``floor`` — an experiment, not flywing's tick: JSBSim's ``run()``, the 22
    property reads, one compiled ``scheme_tick`` call and the 4 command writes,
    nothing else, against the bare step in the same run — the least a tick
    driven through JSBSim's Python API can cost.

Every figure is the least disturbed of ``--repeats`` (CPU time; other load only
adds time), with the spread.  Parts timed alone run with warm caches, so they
add up to less than a real tick; the difference is reported as ``glue``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from typing import Any

import numpy as np
from _common import (
    CONTROLLER,
    PAPER_MISSION,
    REPO_ROOT,
    LoopbackReceiver,
    emit,
    load_average,
    now_ns,
    per_call_us,
    per_call_us_fresh,
    say,
    telemetry_streamer,
)
from numba import njit

from autopilot.controllers.paper.scheme import Scheme
from autopilot.core.messages import Measurement
from autopilot.flight.loop import Flight
from autopilot.mission.mission import Mission, load_mission
from autopilot.tick import kernel

# --------------------------------------------------------------------------- recording


class _SchemeRecorder:
    """Stands in for a Flight's scheme: keeps (measurement, reference) and delegates."""

    def __init__(self, inner: Scheme) -> None:
        self.inner = inner
        self.log: list[tuple[Measurement, Any]] = []

    def update(self, m: Measurement, ref: Any) -> Any:
        self.log.append((m, ref))
        return self.inner.update(m, ref)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def record(mission: Mission, record_s: float) -> tuple[Flight, list[tuple[Measurement, Any]]]:
    """Fly ``record_s`` seconds and return the flight and every tick's scheme inputs."""
    fl = Flight(mission, CONTROLLER)
    rec = _SchemeRecorder(fl.scheme)
    fl.autopilot.controller = rec  # type: ignore[assignment]
    n = round(record_s / mission.dt_s)
    while fl.k < n:
        if not fl.step():
            raise RuntimeError(f"the recorded flight diverged at {fl.t_s} s: {fl.diverged}")
    fl.autopilot.controller = rec.inner
    return fl, rec.log


def tick_arguments(log: list[tuple[Measurement, Any]]) -> np.ndarray:
    """The 20 float arguments of kernel.scheme_tick for every recorded tick (the 17 of the
    measurement and reference, then the measured Ḣ, Ḧ, V̇ the default configuration reads),
    shape (n, 20)."""
    return np.array([
        (m.h_m, m.v_mps, m.gamma_rad, m.alpha_rad, m.q_radps, m.throttle_pos,
         m.throttle_rate_ps, m.rho_kgm3, r.h_m, r.h_dot_mps, r.h_ddot_mps2, r.h_dddot_mps3,
         r.h_d4_mps4, r.v_mps, r.v_dot_mps2, r.v_ddot_mps3, r.v_d3_mps4, -m.vd_mps,
         m.h_ddot_mps2, m.v_dot_mps2) for m, r in log])


# --------------------------------------------------------------------------- compiled loops
#
# Replays of the recorded inputs inside compiled code: each part is called as
# scheme_tick calls it, with no Python in between.  `_replay` runs the real
# scheme_tick and keeps what each part was given at every tick.


@njit(cache=True)
def _replay(args: np.ndarray, st: np.ndarray, prm: np.ndarray, out: np.ndarray,
            law_in: np.ndarray, obs_in: np.ndarray, z0: np.ndarray) -> int:
    """Run scheme_tick over ``args``; keep the law's inputs and the observers' (y, u) per tick."""
    consts = kernel.lie_constants(prm)
    z0[:] = st[:kernel.S_UHN]
    n = args.shape[0]
    for i in range(n):
        a = args[i]
        lt = kernel.lie_terms(a[1], a[2], a[3], a[4], a[5], a[6], a[7], consts)
        prev_has, prev_e, prev_t = st[kernel.S_HAS_PREV], st[kernel.S_PREV_E], st[kernel.S_PREV_T]
        sat_e, sat_t, u_hn, u_vn = (st[kernel.S_SAT_E], st[kernel.S_SAT_T], st[kernel.S_UHN],
                                    st[kernel.S_UVN])
        if kernel.scheme_tick(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9],
                              a[10], a[11], a[12], a[13], a[14], a[15], a[16], st, prm,
                              out, a[17], a[18], a[19]) != kernel.TICK_OK:
            return i
        row = law_in[i]
        row[0], row[1], row[2], row[3] = out[2], out[4], out[5], out[6]
        row[4], row[5], row[6] = out[3], out[8], out[9]
        row[7], row[8] = lt[3] - a[12], lt[8] - a[16]
        row[9], row[10], row[11], row[12] = lt[4], lt[5], lt[9], lt[10]
        row[13], row[14] = out[7], out[10]
        row[15], row[16], row[17], row[18] = prev_has, prev_e, prev_t, sat_e
        row[19], row[20], row[21] = sat_t, u_hn, u_vn
        obs_in[i, 0], obs_in[i, 1], obs_in[i, 2], obs_in[i, 3] = out[2], out[24], out[3], out[25]
    return n


@njit(cache=True)
def _loop_lie(args: np.ndarray, prm: np.ndarray) -> float:
    consts = kernel.lie_constants(prm)
    acc = 0.0
    for i in range(args.shape[0]):
        a = args[i]
        acc += kernel.lie_terms(a[1], a[2], a[3], a[4], a[5], a[6], a[7], consts)[3]
    return acc


@njit(cache=True)
def _loop_hsmo(z0: np.ndarray, ys: np.ndarray, us: np.ndarray, blk: np.ndarray, dt: float
               ) -> float:
    n = z0.shape[0]
    z, new, c = z0.copy(), np.empty(n), np.empty(n)
    for i in range(ys.shape[0]):
        kernel.observer_step(z, new, c, ys[i], us[i], dt, 0.0, blk)
    return z[0]


@njit(cache=True)
def _loop_law(law_in: np.ndarray, lp: np.ndarray, dt: float) -> float:
    acc = 0.0
    for i in range(law_in.shape[0]):
        r = law_in[i]
        acc += kernel.ccntsm_compute(
            r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10], r[11], r[12],
            r[13], r[14], dt, r[15] != 0.0, r[16], r[17], r[18], r[19], r[20], r[21], lp)[0]
    return acc


@njit(cache=True)
def _loop_tick(args: np.ndarray, st: np.ndarray, prm: np.ndarray, out: np.ndarray) -> int:
    bad = 0
    for i in range(args.shape[0]):
        a = args[i]
        bad += kernel.scheme_tick(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9],
                                  a[10], a[11], a[12], a[13], a[14], a[15], a[16], st, prm, out,
                                  a[17], a[18], a[19])
    return bad


def _compiled_us(fn: Any, n: int, repeats: int) -> dict[str, Any]:
    """µs per replayed tick of a compiled loop ``fn()`` over ``n`` ticks."""
    def batch() -> int:
        fn()
        return n
    return per_call_us(batch, repeats)


def time_compiled(fl: Flight, log: list[tuple[Measurement, Any]], args: np.ndarray,
                  repeats: int) -> dict[str, Any]:
    """The kernel's parts inside compiled loops, on the recorded ticks."""
    scheme = Scheme(CONTROLLER, fl.params, fl.config, fl.dt_s)
    scheme._init_observers(*log[0])  # the state the flight's scheme started from
    st0 = scheme._st.copy()
    prm = scheme._prm
    n = args.shape[0]
    law_in = np.zeros((n, 22))
    obs_in = np.zeros((n, 4))
    z0 = np.zeros(kernel.S_UHN)
    done = _replay(args, st0.copy(), prm, np.zeros(kernel.OUT_SIZE), law_in, obs_in, z0)
    if done != n:
        raise RuntimeError(f"the replay stopped at tick {done} of {n}")
    zh0 = z0[kernel.S_ZH:kernel.S_ZH + kernel.N_H].copy()
    zv0 = z0[kernel.S_ZV:kernel.S_ZV + kernel.N_V].copy()
    blk_h = prm[kernel.P_OBS_H:kernel.P_OBS_H + kernel.OBS_BLOCK]
    blk_v = prm[kernel.P_OBS_V:kernel.P_OBS_V + kernel.OBS_BLOCK]
    lp = prm[kernel.P_CCNTSM:kernel.P_CCNTSM + kernel.CCNTSM_SIZE]
    dt = fl.dt_s
    ys_h, us_h = obs_in[:, 0].copy(), obs_in[:, 1].copy()
    ys_v, us_v = obs_in[:, 2].copy(), obs_in[:, 3].copy()
    out = np.zeros(kernel.OUT_SIZE)
    parts = {
        "f_G": _compiled_us(lambda: _loop_lie(args, prm), n, repeats),
        "hsmo_altitude": _compiled_us(lambda: _loop_hsmo(zh0, ys_h, us_h, blk_h, dt), n,
                                      repeats),
        "hsmo_velocity": _compiled_us(lambda: _loop_hsmo(zv0, ys_v, us_v, blk_v, dt), n,
                                      repeats),
        "law_ccntsm": _compiled_us(lambda: _loop_law(law_in, lp, dt), n, repeats),
        "scheme_tick": _compiled_us(lambda: _loop_tick(args, st0.copy(), prm, out), n, repeats),
    }
    return {"ticks_replayed": n, "us_per_tick": parts}


# --------------------------------------------------------------------------- python side

_INTERPRETED = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
import bench_parts as bp
from autopilot.mission.mission import load_mission
from autopilot.controllers.paper.scheme import Scheme
fl, log = bp.record(load_mission(sys.argv[2]), float(sys.argv[3]))
best = 1e9
for _ in range(int(sys.argv[4])):
    s = Scheme(bp.CONTROLLER, fl.params, fl.config, fl.dt_s)
    c0 = time.process_time_ns()
    for m, r in log:
        s.update(m, r)
    best = min(best, (time.process_time_ns() - c0) / 1e3 / len(log))
print(json.dumps({"cpu_us": best}))
"""


def time_scheme_update(fl: Flight, log: list[tuple[Measurement, Any]], repeats: int
                       ) -> dict[str, Any]:
    """µs per Scheme.update on the recorded ticks, a fresh scheme each repeat."""
    def make() -> Any:
        s = Scheme(CONTROLLER, fl.params, fl.config, fl.dt_s)

        def batch() -> int:
            upd = s.update
            for m, r in log:
                upd(m, r)
            return len(log)
        return batch

    return per_call_us_fresh(make, repeats)


def time_python_boundary(fl: Flight, log: list[tuple[Measurement, Any]], repeats: int,
                         record_s: float) -> dict[str, Any]:
    """Scheme.update compiled (as flown) and interpreted (NUMBA_DISABLE_JIT=1, subprocess)."""
    compiled = time_scheme_update(fl, log, repeats)
    say("bench_parts: Scheme.update interpreted (NUMBA_DISABLE_JIT=1) …")
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    res = subprocess.run(
        [sys.executable, "-c", _INTERPRETED, str(REPO_ROOT / "benchmarks"), str(PAPER_MISSION),
         str(min(record_s, 5.0)), str(max(2, repeats // 2))],
        env=env, capture_output=True, text=True, timeout=600, check=True)
    interp = json.loads(res.stdout.strip().splitlines()[-1])["cpu_us"]
    return {
        "scheme_update_compiled": compiled,
        "scheme_update_interpreted_cpu_us": round(interp, 3),
        "compiled_speedup": round(interp / compiled["cpu_min_us"], 1),
    }


def time_flight_step(mission: Mission, repeats: int) -> dict[str, Any]:
    """µs per Flight.step (no logging), 5000 ticks of a fresh flight each repeat."""
    def make_flight() -> Any:
        f = Flight(mission, CONTROLLER)

        def batch() -> int:
            for _ in range(5000):
                f.step()
            return 5000
        return batch

    return per_call_us_fresh(make_flight, max(3, repeats // 2))


_PATH = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
import bench_parts as bp
from autopilot.tick import kernel
from autopilot.mission.mission import load_mission
mission = load_mission(sys.argv[2])
fl, log = bp.record(mission, float(sys.argv[3]))
repeats = int(sys.argv[4])
print(json.dumps({"kernel": kernel.COMPILED,
                  "scheme_update": bp.time_scheme_update(fl, log, repeats),
                  "flight_step": bp.time_flight_step(mission, repeats)}))
"""


def time_native_vs_jit(repeats: int, record_s: float) -> dict[str, Any]:
    """Scheme.update and Flight.step with the native kernel (autopilot/aot/native.py, built first
    if need be) and with numba's JIT, each in fresh processes run alternately (two each; the
    least disturbed CPU figure of each path), and their ratios."""
    built = subprocess.run([sys.executable, "-m", "autopilot.aot.native", "build"], cwd=REPO_ROOT,
                           env=dict(os.environ, FLYWING_NATIVE="1"), capture_output=True,
                           text=True, check=False)
    if built.returncode != 0:
        return {"skipped": built.stderr.strip()}
    runs: dict[str, list[dict[str, Any]]] = {"native": [], "jit": []}
    for _ in range(2):
        for path, switch in (("native", "nobuild"), ("jit", "0")):
            res = subprocess.run(
                [sys.executable, "-c", _PATH, str(REPO_ROOT / "benchmarks"),
                 str(PAPER_MISSION), str(min(record_s, 10.0)), str(repeats)],
                env=dict(os.environ, FLYWING_NATIVE=switch), capture_output=True, text=True,
                timeout=900, check=True, cwd=REPO_ROOT)
            got = json.loads(res.stdout.strip().splitlines()[-1])
            if got["kernel"] != path:
                raise RuntimeError(f"the {path} run used the {got['kernel']} kernel")
            runs[path].append(got)
    out: dict[str, Any] = {}
    for part in ("scheme_update", "flight_step"):
        best = {path: min(runs[path], key=lambda g: g[part]["cpu_min_us"])[part]
                for path in runs}
        out[part] = {**{f"{path}_cpu_min_us": best[path]["cpu_min_us"] for path in best},
                     **{f"{path}_wall_median_us": best[path]["median_us"] for path in best},
                     "jit_over_native_cpu": round(best["jit"]["cpu_min_us"]
                                                  / best["native"]["cpu_min_us"], 2)}
    out["note"] = ("each run records its own inputs; the native runs import numba too (this "
                   "script's replay loops need it) but call the native module's functions "
                   "(checked: kernel.COMPILED)")
    return out


def time_plant_and_runner(mission: Mission, repeats: int) -> dict[str, Any]:
    """The plant's and the runner's per-tick parts, each alone in a flight's state."""
    fl = Flight(mission, CONTROLLER)
    for _ in range(2000):
        fl.step()
    m, ref, cmd = fl.measurement, fl.ref, fl.command
    plant = fl.plant
    reps = 20000

    def loop(fn: Any) -> dict[str, Any]:
        def batch() -> int:
            for _ in range(reps):
                fn()
            return reps
        return per_call_us(batch, repeats)

    lateral_vec = fl.autopilot.lateral_gains.vector()
    out = {
        "plant": {
            "jsbsim_run": loop(plant._fdm.run),
            "measure": loop(plant.measure),
            "set_command": loop(lambda: plant.set_command(cmd)),
        },
        "runner": {
            "reference_sample": loop(lambda: fl.reference.sample(fl.t_s, 0.0)),
            "lateral_hold": loop(lambda: kernel.lateral_law(
                m.phi_rad, m.p_radps, m.r_radps, m.v_mps, m.psi_rad, True, 0.0, m.beta_rad,
                m.theta_rad, lateral_vec)),
            "wind_and_faults": loop(fl.sim.apply_scenario),
            "truth_derivatives": loop(lambda: fl.sim.truth_derivs.update(m, ref, (0.0, 0.0))),
            "metrics_add": loop(lambda: fl.metrics.add(fl.t_s, 0.1, 0.1, 0.0, 0.5)),
            "envelope_check": loop(lambda: fl.envelope.violation(m, 0.0)),
        },
    }

    out["flight_step"] = time_flight_step(mission, repeats)
    parts = sum(v["cpu_min_us"] for grp in ("plant", "runner") for v in out[grp].values())
    out["sum_of_parts_alone_cpu_us"] = round(parts, 3)
    return out


def time_floor(mission: Mission, repeats: int) -> dict[str, Any]:
    """The least a tick driven from Python can cost, against the bare step, in one run.

    ``floor_loop``: JSBSim's ``run()``, the 26 property reads a measurement
    needs, one call of the compiled ``scheme_tick`` (its measured Ḣ, Ḧ, V̇ taken crudely
    from the velocity and the body specific force: the same cost to the kernel, not
    flywing's arithmetic) and the 4 command writes —
    nothing else (no reference, lateral hold, metrics, events, logging).  Not
    flywing's tick: an experiment that bounds what any design keeping
    JSBSim's Python API could reach.  ``floor_with_bridge``: the same with the
    MAVLink bridge ticked as ``fly --mavlink`` does (the goal is with telemetry).
    ``bare``: ``run()`` alone, interleaved.
    """
    fl = Flight(mission, CONTROLLER)
    for _ in range(10):
        fl.step()
    plant, scheme, ref = fl.plant, fl.scheme, fl.ref
    gets = plant._meas_getters
    se, st_, sa, sr = plant._cmd_setters
    run = plant._fdm.run
    stv, prm, out = scheme._st, scheme._prm, scheme._out
    tick = kernel.scheme_tick
    ft, slug = 0.3048, 515.378818
    h_ref, v_ref = ref.h_m, ref.v_mps
    n = 5000

    def bare() -> int:
        for _ in range(n):
            run()
        return n

    streamer_cls, _why = telemetry_streamer()
    rx = LoopbackReceiver() if streamer_cls is not None else None
    streamer = streamer_cls([rx.url]) if streamer_cls is not None and rx is not None else None

    def loop(with_bridge: bool) -> Any:
        """The floor loop; with_bridge: plus the bridge as fly --mavlink ticks it."""
        on_tick = streamer.on_tick if streamer is not None else None

        def batch() -> int:
            for _ in range(n):
                (_t, h, vt, _vn, _ve, vd, _wn, _we, _wd, alpha, q, thr, thr_rate, _th, _phi,
                 _psi, _p, _r, _beta, rho, _lat, _lon, fx, _fy, fz, grav) = [g() for g in gets]
                tick(h * ft, vt * ft, 0.0, alpha, q, thr, thr_rate, rho * slug, h_ref, 0.0,
                     0.0, 0.0, 0.0, v_ref, 0.0, 0.0, 0.0, stv, prm, out, -vd * ft,
                     -(fz + grav) * ft, fx * ft)
                se(out[0])
                st_(out[1])
                sa(0.0)
                sr(0.0)
                run()
                if with_bridge and on_tick is not None:
                    fl.sim.k += 1  # the streamer ticks the bridge by the flight's tick count
                    on_tick(fl)
            return n
        return batch

    floor, floor_with_bridge = loop(False), loop(True)

    f_runs, fb_runs, b_runs = [], [], []
    for _ in range(repeats):  # interleaved, and the aircraft re-trimmed so it stays airborne
        plant.reset(fl.ic)
        f_runs.append(per_call_us(floor, 1, warmup=0)["cpu_min_us"])
        if streamer is not None:
            plant.reset(fl.ic)
            fb_runs.append(per_call_us(floor_with_bridge, 1, warmup=0)["cpu_min_us"])
        plant.reset(fl.ic)
        b_runs.append(per_call_us(bare, 1, warmup=0)["cpu_min_us"])
    if streamer is not None and rx is not None:
        streamer.close()
        rx.stop()
    f, b = min(f_runs), min(b_runs)
    out_: dict[str, Any] = {"floor_loop_cpu_us": round(f, 3), "bare_step_cpu_us": round(b, 3),
                            "floor_vs_bare": round(f / b, 2)}
    if fb_runs:
        out_["floor_with_bridge_cpu_us"] = round(min(fb_runs), 3)
        out_["floor_with_bridge_vs_bare"] = round(min(fb_runs) / b, 2)
    return out_


def time_bridge(mission: Mission, repeats: int) -> dict[str, Any]:
    """TelemetryStreamer.on_tick per control tick, on a flight's state, to a receiver process.

    A flight is stepped 2 s; then the tick count is advanced by hand and ``on_tick`` called
    for 10 simulated seconds (the streams, the polls and the telemetry as in flight, no
    timer around each call).  Interleaved with the same loop sending one datagram per
    packet (``mavlink_bridge.bridge.coalesce`` replaced by a list of the packets: the
    bridge before the streams shared datagrams), and with the loop alone (no streamer).
    """
    streamer_cls, why = telemetry_streamer()
    if streamer_cls is None:
        return {"unavailable": why}
    from mavlink_bridge import bridge as bridge_mod

    fl = Flight(mission, CONTROLLER)
    for _ in range(2000):
        fl.step()
    k0 = fl.sim.k
    n = round(10.0 / fl.dt_s)
    joined = getattr(bridge_mod, "coalesce", None)  # None: a bridge from before it

    def one_per_packet(packets: list[bytes], limit: int = 0) -> list[bytes]:
        return list(packets)

    def run(variant: str) -> tuple[float, dict[str, int]]:
        rx = LoopbackReceiver()
        ts = streamer_cls([rx.url])
        if joined is not None:
            bridge_mod.coalesce = joined if variant == "joined" else one_per_packet  # type: ignore[assignment]
        on_tick = ts.on_tick if variant != "loop_only" else (lambda _f: None)
        sim = fl.sim
        try:
            sim.k = k0
            on_tick(fl)  # the bridge is built at the first call: not timed
            c0 = now_ns()[1]
            for _ in range(n):
                sim.k += 1
                on_tick(fl)
            cpu = (now_ns()[1] - c0) / 1e3 / n
        finally:
            if joined is not None:
                bridge_mod.coalesce = joined
            ts.close()
            counts = rx.stop()
            sim.k = k0
        return cpu, counts

    res: dict[str, list[float]] = ({"joined": [], "one_per_packet": [], "loop_only": []}
                                   if joined is not None else {"as_built": [], "loop_only": []})
    counts: dict[str, dict[str, int]] = {}
    for _ in range(repeats):
        for v in res:
            cpu, counts[v] = run(v)
            res[v].append(cpu)
    loop = min(res["loop_only"])
    out: dict[str, Any] = {
        f"on_tick_cpu_us_per_control_tick_{v}": round(min(r) - loop, 3)
        for v, r in res.items() if v != "loop_only"}
    out["all_repeats_cpu_us_incl_loop"] = {v: [round(x, 3) for x in r] for v, r in res.items()}
    out["received"] = {v: c for v, c in counts.items() if v != "loop_only"}
    out["control_ticks"] = n
    return out


def time_logging(fl: Flight, repeats: int) -> dict[str, Any]:
    """One logged row as ``fly`` writes it: ``Flight.row()`` handed to the CSV block writer
    (inline: its share of the block conversion, bulk cleaning, compiled formatting and file
    write included), and the build alone; per tick at 1 kHz and at 100 Hz rows."""
    import tempfile
    from pathlib import Path

    from autopilot.output.rowlog import CsvBlockWriter

    row = fl.row
    n = 8192  # two blocks

    def build() -> int:
        for _ in range(n):
            row()
        return n

    with tempfile.TemporaryDirectory(prefix="bench_parts") as d:
        def make() -> Any:
            def batch() -> int:
                w = CsvBlockWriter(Path(d) / "t.csv", fl.schema)
                write = w.write
                for _ in range(n):
                    write(row())
                w.close()
                return n
            return batch

        whole = per_call_us_fresh(make, repeats)
    built = per_call_us(build, repeats)
    per_row = whole["cpu_min_us"]
    rate = 1.0 / fl.dt_s
    return {"row_build": built, "row_block_writer_inline": whole,
            "per_tick_cpu_us_rows_at_control_rate": round(per_row, 3),
            "per_tick_cpu_us_rows_at_100_hz": round(per_row * 100.0 / rate, 3),
            "note": "every row of one flight state: the true derivatives' values are formed "
                    "for the first only (in flight, once a row, ~0.1 of a bare step more); "
                    "the position is computed once a tick in flight anyway (navigation)"}


def count_calls(mission: Mission) -> dict[str, Any]:
    """Python-level calls (``sys.setprofile``'s 'call' and 'c_call' events) per
    ``Flight.step``, per row (``Flight.row`` after a step) and per ``on_tick`` of the
    telemetry streamer: exact counts, the same on a loaded host as on a quiet one (JSBSim's
    property reads are Cython methods, not counted here; measure() makes 26 a tick)."""
    fl = Flight(mission, CONTROLLER)
    for _ in range(2000):
        fl.step()
    counts = {"call": 0, "c_call": 0}

    def prof(_frame: Any, event: str, _arg: Any) -> None:
        if event in counts:
            counts[event] += 1

    def per_call(fn: Any, n: int) -> dict[str, float]:
        for k in counts:
            counts[k] = 0
        sys.setprofile(prof)
        try:
            for _ in range(n):
                fn()
        finally:
            sys.setprofile(None)
        return {k: round(v / n, 2) for k, v in counts.items()}

    out: dict[str, Any] = {"flight_step": per_call(fl.step, 1000)}

    def step_row() -> None:
        fl.step()
        fl.row()

    both = per_call(step_row, 1000)
    out["row"] = {k: round(both[k] - out["flight_step"][k], 2) for k in both}
    streamer_cls, _why = telemetry_streamer()
    if streamer_cls is not None:
        rx = LoopbackReceiver()
        ts = streamer_cls([rx.url])
        ts.on_tick(fl)

        def tick() -> None:
            fl.sim.k += 1
            ts.on_tick(fl)

        out["on_tick_per_control_tick"] = per_call(tick, 10000)
        ts.close()
        rx.stop()
    return out


#: The sections, in the order they run (``--only`` picks some).
SECTIONS = ("compiled", "python_boundary", "native_vs_jit", "plant_runner", "floor", "bridge",
            "logging", "calls")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--record-s", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--only", metavar="A,B", help=f"only these sections: {','.join(SECTIONS)}")
    a = ap.parse_args()
    if kernel.COMPILED != "jit":  # the compiled loops call the kernel from numba code
        os.execve(sys.executable, [sys.executable, *sys.argv],
                  dict(os.environ, FLYWING_NATIVE="0"))
    load0 = load_average()
    mission = load_mission(PAPER_MISSION)
    only = set(a.only.split(",")) if a.only else set(SECTIONS)
    if only - set(SECTIONS):
        raise SystemExit(f"bench_parts: --only takes {','.join(SECTIONS)}")
    say(f"bench_parts: recording {a.record_s} s of the paper mission …")
    fl, log = record(mission, a.record_s)
    args = tick_arguments(log)
    figures: dict[str, Any] = {}
    if "compiled" in only:
        say("bench_parts: compiled parts …")
        figures["compiled"] = time_compiled(fl, log, args, a.repeats)
    if "python_boundary" in only:
        say("bench_parts: Scheme.update …")
        figures["python_boundary"] = time_python_boundary(fl, log, a.repeats, a.record_s)
    if "native_vs_jit" in only:
        say("bench_parts: Scheme.update and Flight.step, native kernel and JIT …")
        figures["native_vs_jit"] = time_native_vs_jit(a.repeats, a.record_s)
    if "plant_runner" in only:
        say("bench_parts: plant and runner …")
        figures.update(time_plant_and_runner(mission, a.repeats))
    if "floor" in only:
        say("bench_parts: the floor of a Python-driven tick …")
        figures["floor"] = time_floor(mission, a.repeats)
    if "bridge" in only:
        say("bench_parts: bridge …")
        figures["bridge"] = time_bridge(mission, a.repeats)
    if "logging" in only:
        say("bench_parts: logging …")
        figures["logging"] = time_logging(fl, a.repeats)
    if "calls" in only:
        figures["python_calls"] = count_calls(mission)
    if "plant_runner" in only and "python_boundary" in only:
        tick = figures["flight_step"]["cpu_min_us"]
        scheme = figures["python_boundary"]["scheme_update_compiled"]["cpu_min_us"]
        alone = figures["sum_of_parts_alone_cpu_us"] + scheme
        figures["glue_cpu_us"] = round(tick - alone, 3)
        figures["note"] = ("flight_step = one Flight.step (no logging, no bridge); glue = "
                           "flight_step − (Scheme.update + the plant's and runner's parts "
                           "timed alone)")
    emit("bench_parts", "µs per tick of each part of a ccntsm-hsmo control tick", figures, load0,
         "python benchmarks/bench_parts.py")


if __name__ == "__main__":
    main()
