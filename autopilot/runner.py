"""The lockstep loop: measurement → autopilot → command → JSBSim step, one tick at a time.

Nothing advances unless the loop steps it; simulated time is the one clock
everything is stamped with.  The loop runs as fast as the CPU allows, or
paced to the wall clock (``speed`` × real time).  A flight that leaves the
envelope or produces non-finite values stops cleanly at that tick and is
reported with its time and cause; everything logged up to then is kept.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.control.kernel import lateral_law
from autopilot.control.lateral import LateralGains
from autopilot.control.params import params_for
from autopilot.control.reference import (
    LongitudinalReference,
    LongitudinalShaper,
    PaperReference,
    ShaperParams,
)
from autopilot.control.scheme import Scheme, SchemeConfig, config_named, with_gains
from autopilot.messages import Command, Measurement
from autopilot.metrics import OnlineMetrics
from autopilot.mission import Mission
from autopilot.plant.jsbsim_plant import FlywingPlant, InitialState
from autopilot.sinks.base import Sink

#: CSV / row columns, in order (SI units, radians).
COLUMNS: tuple[str, ...] = (
    "t_s", "h_m", "h_ref_m", "v_mps", "v_ref_mps", "gamma_rad", "alpha_rad", "q_radps",
    "theta_rad", "phi_rad", "psi_rad", "x_n_m", "y_e_m", "throttle_pos", "throttle_rate_ps",
    "elevator_cmd_rad", "throttle_cmd", "aileron_cmd_rad", "rudder_cmd_rad", "elevator_eff",
    "throttle_eff", "wind_along_mps", "wind_n_mps", "wind_e_mps", "wind_d_mps", "e_h_m",
    "e_v_mps", "e_h_dot_hat", "e_h_ddot_hat", "e_h_dddot_hat", "d_h_hat", "e_v_dot_hat",
    "e_v_ddot_hat", "d_v_hat", "s_h", "s_v", "u_hn", "u_vn", "det_g", "e_h_dot_true",
    "e_h_ddot_true", "e_h_dddot_true", "e_v_dot_true", "e_v_ddot_true", "d_h_true", "d_v_true",
    "saturated", "guard",
)

EARTH_R_M = 6371000.0  # the flywing planet's radius (aircraft/flywing/flywing-planet.xml)


@dataclass(frozen=True, slots=True)
class Envelope:
    """Limits past which a flight counts as diverged (SI)."""

    v_min_mps: float = 8.0
    v_max_mps: float = 60.0
    gamma_max_rad: float = math.radians(60.0)
    alpha_min_rad: float = math.radians(-20.0)
    alpha_max_rad: float = math.radians(35.0)
    h_min_above_terrain_m: float = 0.5
    h_max_m: float = 5000.0

    def violation(self, m: Measurement, terrain_m: float) -> str | None:
        """None inside the envelope, else the cause in words."""
        if not math.isfinite(m.h_m + m.v_mps + m.gamma_rad + m.alpha_rad + m.q_radps
                             + m.throttle_pos + m.throttle_rate_ps + m.theta_rad + m.phi_rad):
            return "non-finite state"
        if not self.v_min_mps <= m.v_mps <= self.v_max_mps:
            return f"airspeed {m.v_mps:.2f} m/s outside [{self.v_min_mps}, {self.v_max_mps}]"
        if abs(m.gamma_rad) > self.gamma_max_rad:
            return f"flight-path angle {math.degrees(m.gamma_rad):.1f} deg beyond ±60"
        if not self.alpha_min_rad <= m.alpha_rad <= self.alpha_max_rad:
            return f"angle of attack {math.degrees(m.alpha_rad):.1f} deg outside [-20, 35]"
        if m.h_m < terrain_m + self.h_min_above_terrain_m:
            return f"altitude {m.h_m:.2f} m: ground contact"
        if m.h_m > self.h_max_m:
            return f"altitude {m.h_m:.1f} m above {self.h_max_m} m"
        return None


@dataclass
class FlightResult:
    """What one controller's flight produced."""

    controller: str
    config: str
    rows: list[tuple[float, ...]]
    events: list[tuple[float, str, str]]
    diverged: bool
    divergence_time_s: float | None
    divergence_cause: str | None
    sim_time_s: float
    wall_time_s: float
    dt_s: float
    saturated_s: float
    longest_saturation_s: float
    guard_s: float
    metrics: OnlineMetrics | None = None
    csv_path: Path | None = None

    def column(self, name: str) -> np.ndarray:
        """One logged column as an array."""
        i = COLUMNS.index(name)
        return np.array([r[i] for r in self.rows])


class ReferenceSource:
    """H_d, V_d and derivatives for a mission, or for ground-station targets.

    ``set_target`` replaces the schedule by a held target (a ground station's
    setpoint); the shaper then takes the reference there within its limits.
    """

    def __init__(self, mission: Mission, h0_m: float, v0_mps: float,
                 shaper: ShaperParams | None = None) -> None:
        self.mission = mission
        self._paper: PaperReference | None = None
        self._shaper: LongitudinalShaper | None = None
        self._target: tuple[float, float] | None = None
        self._params = shaper or ShaperParams()
        if mission.reference_kind == "paper":
            self._paper = PaperReference("paper-smoothed" if mission.shaped else "paper-exact",
                                         self._params)
        else:
            self._shaper = LongitudinalShaper(self._params, h0_m, v0_mps)
        self._last: LongitudinalReference | None = None

    def set_target(self, h_m: float | None, v_mps: float | None) -> None:
        """Hold (h, v) from now on, reached through the shaper (None keeps the current one)."""
        base = self._last or self.sample(0.0, 0.0)
        held = self._target or (base.h_m, base.v_mps)
        if self._target is None and (self._shaper is None or not self.mission.shaped):
            # the first ground-station target: start the shaper where the reference is now
            self._shaper = LongitudinalShaper(self._params, base.h_m, base.v_mps,
                                              base.h_dot_mps, base.v_dot_mps2)
            self._paper = None
        self._target = (h_m if h_m is not None else held[0],
                        v_mps if v_mps is not None else held[1])

    @property
    def target(self) -> tuple[float, float] | None:
        """The held ground-station target, if any."""
        return self._target

    def sample(self, t_s: float, dt_s: float) -> LongitudinalReference:
        """The reference at t_s (called once per tick, t increasing)."""
        if self._paper is not None:
            ref = self._paper.update(t_s)
        elif self._target is None and not self.mission.shaped:
            ref = _unshaped(self.mission, t_s)
        else:
            assert self._shaper is not None
            if self._target is not None:
                h_t, v_t = self._target
            else:
                ms = self.mission
                assert ms.altitude is not None and ms.airspeed is not None
                h_t, v_t = ms.altitude.value(t_s), ms.airspeed.value(t_s)
            ref = self._shaper.update(h_t, v_t, dt_s) if dt_s > 0.0 else self._shaper.output()
        self._last = ref
        return ref


def _unshaped(ms: Mission, t: float) -> LongitudinalReference:
    assert ms.altitude is not None and ms.airspeed is not None
    h, v = ms.altitude.value(t), ms.airspeed.value(t)
    eps = 1e-6
    hd = (ms.altitude.value(t + eps) - h) / eps if ms.altitude.kind != "steps" else 0.0
    vd = (ms.airspeed.value(t + eps) - v) / eps if ms.airspeed.kind != "steps" else 0.0
    return LongitudinalReference(h, hd, 0.0, 0.0, 0.0, v, vd, 0.0, 0.0)


def scheme_config_for(
    mission: Mission, config: str | SchemeConfig | None = None
) -> SchemeConfig:
    """The mission's configuration ('default' / 'paper-exact', CLI overrides it) with its gains.

    A :class:`SchemeConfig` given explicitly is used as it is (ablations, tests).
    """
    if isinstance(config, SchemeConfig):
        return config
    cfg = config_named(config or mission.config)
    if mission.gains:
        cfg = with_gains(cfg, dict(mission.gains))
    return cfg


def initial_state(mission: Mission) -> InitialState:
    """The mission's [initial] table as a plant initial state (paper §5.1 by default)."""
    ini = mission.initial
    base = InitialState()
    return replace(
        base,
        h_m=ini.get("h_m", base.h_m),
        v_mps=ini.get("v_mps", base.v_mps),
        gamma_rad=math.radians(ini["gamma_deg"]) if "gamma_deg" in ini else base.gamma_rad,
        alpha_rad=math.radians(ini["alpha_deg"]) if "alpha_deg" in ini else base.alpha_rad,
        q_radps=ini.get("q_radps", base.q_radps),
        throttle_pos=ini.get("throttle_pos", base.throttle_pos),
        throttle_rate_ps=ini.get("throttle_rate_ps", base.throttle_rate_ps),
        heading_rad=math.radians(ini.get("heading_deg", 0.0)),
    )


TickHook = Callable[["Flight", Measurement, Command], None]


@cache
def warm_up_kernel() -> None:
    """Compile the control kernel (or load it from numba's cache) once per process.

    numba compiles on the first call; without this the first tick of the first
    flight would stall for that (~4 s on a machine that has not compiled it yet,
    ~0.2 s to load it from the cache), inside a paced or served flight.  Each
    compiled function is called once here with the argument types a flight uses.
    """
    p = params_for("printed")
    ref = LongitudinalShaper(ShaperParams(), 100.0, 25.0).update(100.0, 25.0, 0.001)
    m = Measurement(0.0, 100.0, 25.0, 0.0, 0.08, 0.0, 0.54, 0.0)
    Scheme("ccntsm-hsmo", p, config_named("default"), 0.001).update(m, ref)
    lateral_law(0.0, 0.0, 0.0, 25.0, 0.0, True, 0.0, 0.0, 0.0, LateralGains().vector())


class Flight:
    """One controller flying one mission, stepped tick by tick (``fly`` and ``serve`` share it)."""

    def __init__(
        self,
        mission: Mission,
        controller: str,
        config: str | SchemeConfig | None = None,
        seed: int | None = None,
        envelope: Envelope | None = None,
    ) -> None:
        warm_up_kernel()
        self.mission = mission
        self.controller = controller
        self.params = params_for(mission.drag)  # type: ignore[arg-type]
        self.config = scheme_config_for(mission, config)
        self.dt_s = mission.dt_s
        self.plant = FlywingPlant(self.params, dt_s=self.dt_s)
        self.ic = initial_state(mission)
        self.scheme = Scheme(controller, self.params, self.config, self.dt_s)
        self._lateral = LateralGains()
        self._lateral_vec = self._lateral.vector()
        self.envelope = envelope or Envelope()
        self.rng = np.random.default_rng(mission.seed if seed is None else seed)
        self._noise = any(a > 0.0 for a in mission.noise.amplitude.values())
        self.heading_ref_rad: float | None = (
            math.radians(mission.heading_deg) if mission.heading_deg is not None
            else self.ic.heading_rad)
        self.k = 0
        self.events: list[tuple[float, str, str]] = []
        self._announced: set[object] = set()
        self._wind_now: tuple[float, tuple[float, float, float]] | None = None
        self._wind_varies = any(w.kind == "sine" for w in mission.wind)
        self._next_wind_s = 0.0  # the next wind step to announce (0: look at the first tick)
        self._faults_now = (1.0, 1.0)
        self._next_fault_s = min((f.at_s for f in mission.faults), default=math.inf)
        self.measurement = self.plant.reset(self.ic, headwind_mps=self._headwind(0.0),
                                            wind_ned_mps=self._wind_ned(0.0))
        for w in mission.wind:
            if w.kind == "turbulence":
                self.plant.set_turbulence(w.severity, w.wind_at_6m_mps,
                                          mission.seed if seed is None else seed)
        self.reference = ReferenceSource(mission, self.measurement.h_m, self.measurement.v_mps)
        self.ref = self.reference.sample(0.0, 0.0)
        after_s = float(mission.expect_for(controller).get("after_s", mission.score_from_s))
        self.metrics = OnlineMetrics(
            [mission.score_from_s, after_s, *(te for te, _ in mission.events())],
            mission.settle_band_h_m, mission.settle_band_v_mps,
        )
        self.metrics.add(0.0, self.measurement.h_m - self.ref.h_m,
                         self.measurement.v_mps - self.ref.v_mps, 0.0, 0.0, commanded=False)
        self.command = Command(0.0, self.ic.throttle_pos)
        self.diag: Any = None
        self.diverged: str | None = None
        self._prev_truth: tuple[float, ...] | None = None
        self._known_prev = (0.0, 0.0)
        self.truth_derivs = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self.saturated_ticks = 0
        self.guard_ticks = 0
        self._sat_run = 0
        self.longest_sat_ticks = 0

    @property
    def lateral_gains(self) -> LateralGains:
        """The lateral hold's gains (assign a new LateralGains to change them)."""
        return self._lateral

    @lateral_gains.setter
    def lateral_gains(self, gains: LateralGains) -> None:
        self._lateral, self._lateral_vec = gains, gains.vector()

    @property
    def t_s(self) -> float:
        """Simulated time of the current tick (s)."""
        return self.k * self.dt_s

    def _headwind(self, t: float) -> float:
        h = 0.0
        for w in self.mission.wind:
            h += w.headwind(t)
        return h

    def _wind_ned(self, t: float) -> tuple[float, float, float]:
        n = e = d = 0.0
        for w in self.mission.wind:
            a, b, c = w.ned(t)
            n, e, d = n + a, e + b, d + c
        return (n, e, d)

    def event(self, text: str, level: str = "info") -> None:
        """Record a mission/ground-station event at the current simulated time."""
        self.events.append((self.t_s, text, level))

    def _apply_disturbances(self, t: float) -> None:
        """Write the mission's wind and faults at t to the plant (only what changed).

        A sine wind changes every tick; steps and faults only at their times, so
        those are looked at only when t reaches the next of them.
        """
        ms = self.mission
        if ms.wind and (self._wind_varies or t >= self._next_wind_s):
            if t >= self._next_wind_s:
                for i, w in enumerate(ms.wind):
                    if w.kind == "step" and t >= w.at_s and ("wind", i) not in self._announced:
                        self._announced.add(("wind", i))
                        self.event(f"wind step: headwind {w.headwind_mps:g} m/s, "
                                   f"NED {w.ned_mps} m/s")
                self._next_wind_s = min((w.at_s for w in ms.wind if w.kind == "step"
                                         and w.at_s > t), default=math.inf)
            wind = (self._headwind(t), self._wind_ned(t))
            if wind != self._wind_now:
                self.plant.set_wind(wind[0], None, wind[1])
                self._wind_now = wind
        if t < self._next_fault_s:
            return
        eff = {"elevator": 1.0, "throttle": 1.0}
        for i, f in enumerate(ms.faults):
            if t >= f.at_s:
                eff[f.surface] = f.effectiveness
                if i not in self._announced:
                    self._announced.add(i)
                    self.event(f"{f.surface} fault: {100 * (1 - f.effectiveness):.0f} % "
                               "effectiveness lost", "warn")
        self._next_fault_s = min((f.at_s for f in ms.faults if f.at_s > t), default=math.inf)
        faults = (eff["elevator"], eff["throttle"])
        if faults != self._faults_now:
            self.plant.set_faults(elevator_eff=faults[0], throttle_eff=faults[1])
            self._faults_now = faults

    def _noisy(self, m: Measurement) -> Measurement:
        amp = self.mission.noise.amplitude
        if not amp:
            return m
        gauss = self.mission.noise.kind == "gaussian"
        changes = {}
        for k, a in amp.items():
            if a > 0.0:
                n = self.rng.normal(0.0, a) if gauss else self.rng.uniform(-a, a)
                changes[k] = getattr(m, k) + float(n)
        return replace(m, **changes)

    def step(self) -> bool:
        """One tick; False once the flight has diverged (then nothing more is stepped)."""
        if self.diverged is not None:
            return False
        t = self.k * self.dt_s
        self._apply_disturbances(t)
        m_true = self.measurement
        ref = self.ref  # the reference at t (sampled when the state at t was reached)
        cmd, diag = self.scheme.update(self._noisy(m_true) if self._noise else m_true, ref)
        mt = m_true
        hdg = self.heading_ref_rad  # None: hold the wings level
        if math.isfinite(mt.phi_rad + mt.p_radps + mt.r_radps + mt.v_mps + mt.psi_rad
                         + mt.beta_rad + mt.theta_rad + (hdg if hdg is not None else 0.0)):
            # autopilot.control.lateral.lateral_hold without its object wrapping
            a, r, _, _, _, _ = lateral_law(
                mt.phi_rad, mt.p_radps, mt.r_radps, mt.v_mps, mt.psi_rad, hdg is not None,
                hdg if hdg is not None else 0.0, mt.beta_rad, mt.theta_rad, self._lateral_vec)
        else:  # hold the last lateral command
            a, r = self.command.aileron_rad, self.command.rudder_rad
        cmd = Command(cmd.elevator_rad, cmd.throttle, a, r)
        self.command, self.diag = cmd, diag
        self._truth_derivatives(m_true, ref)
        if diag.elevator_saturated or diag.throttle_saturated:
            self.saturated_ticks += 1
            self._sat_run += 1
            self.longest_sat_ticks = max(self.longest_sat_ticks, self._sat_run)
        else:
            self._sat_run = 0
        if diag.guard_active:
            self.guard_ticks += 1
        if diag.bad_measurement:
            self.event("non-finite measurement or estimate: last good command held", "warn")
        m = self.measurement = self.plant.step(cmd)
        self.k += 1
        ref = self.ref = self.reference.sample(self.k * self.dt_s, self.dt_s)
        self.metrics.add(self.k * self.dt_s, m.h_m - ref.h_m, m.v_mps - ref.v_mps,
                         cmd.elevator_rad, cmd.throttle)
        cause = self.envelope.violation(m, self.ic.terrain_m)
        if cause is not None:
            self.diverged = cause
            self.event(f"diverged: {cause}", "error")
            return False
        return True

    def _truth_derivatives(self, m: Measurement, ref: LongitudinalReference) -> None:
        """True ė_h … e_h⁽⁴⁾, ė_v … e_v⁽³⁾ and the lumped disturbances D_h, D_v.

        Backward differences of the true Ḣ (−v_down) and V at the control rate
        (each difference lags half a tick), minus the reference's derivatives;
        D = e⁽ⁿ⁾ − (f − ref⁽ⁿ⁾ + g·u), with the known input the observers were
        given one tick earlier (where the differences are centred).  For plots
        and tests against D̂; the controller never sees them.
        """
        hd, v = -m.vd_mps, m.v_mps  # Ḣ is the inertial climb rate (vertical wind moves γ_air)
        prev = self._prev_truth
        inv = 1.0 / self.dt_s
        if prev is None:
            raw = (hd, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0)
        else:
            h2 = (hd - prev[0]) * inv
            h3 = (h2 - prev[1]) * inv
            h4 = (h3 - prev[2]) * inv
            v1 = (v - prev[4]) * inv
            v2 = (v1 - prev[5]) * inv
            v3 = (v2 - prev[6]) * inv
            raw = (hd, h2, h3, h4, v, v1, v2, v3)
        self._prev_truth = raw
        u_h, u_v = self._known_prev
        d = self.diag
        self._known_prev = (d.u_h_known, d.u_v_known) if d is not None else (0.0, 0.0)
        if self.k < 4:  # the difference chain is not filled yet
            self.truth_derivs = (hd - ref.h_dot_mps, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            return
        e_h4 = raw[3] - ref.h_d4_mps4
        e_v3 = raw[7] - ref.v_d3_mps4
        self.truth_derivs = (
            hd - ref.h_dot_mps, raw[1] - ref.h_ddot_mps2, raw[2] - ref.h_dddot_mps3,
            raw[5] - ref.v_dot_mps2, raw[6] - ref.v_ddot_mps3, e_h4 - u_h, e_v3 - u_v,
        )

    def row(self) -> tuple[float, ...]:
        """The current time t as a row of :data:`COLUMNS`.

        State and reference are those at t; the commands, wind, faults, observer
        estimates, sliding variables and true derivatives are those of the tick
        that produced this state (set or computed at t − dt, acting over the step).
        """
        m, ref, c, d = self.measurement, self.ref, self.command, self.diag
        tr = self.plant.truth()
        lat0, lon0, _ = self.plant.home
        x_n = (m.lat_rad - lat0) * EARTH_R_M
        y_e = (m.lon_rad - lon0) * EARTH_R_M * math.cos(lat0)
        td = self.truth_derivs
        dv = d if d is not None else None
        return (
            self.t_s, m.h_m, ref.h_m, m.v_mps, ref.v_mps, m.gamma_rad, m.alpha_rad, m.q_radps,
            m.theta_rad, m.phi_rad, m.psi_rad, x_n, y_e, m.throttle_pos, m.throttle_rate_ps,
            c.elevator_rad, c.throttle, c.aileron_rad, c.rudder_rad, tr.elevator_eff,
            tr.throttle_eff, tr.wind_along_mps, tr.wind_n_mps, tr.wind_e_mps, tr.wind_d_mps,
            m.h_m - ref.h_m, m.v_mps - ref.v_mps,
            dv.e_h_dot_hat if dv else 0.0, dv.e_h_ddot_hat if dv else 0.0,
            dv.e_h_dddot_hat if dv else 0.0, dv.d_h_hat if dv else 0.0,
            dv.e_v_dot_hat if dv else 0.0, dv.e_v_ddot_hat if dv else 0.0,
            dv.d_v_hat if dv else 0.0, dv.s_h if dv else 0.0, dv.s_v if dv else 0.0,
            dv.u_hn if dv else 0.0, dv.u_vn if dv else 0.0, dv.det_g if dv else 0.0,
            td[0], td[1], td[2], td[3], td[4], td[5], td[6],
            1.0 if dv and dv.saturated else 0.0, 1.0 if dv and dv.guard_active else 0.0,
        )


#: The CSV header line and the format of a row: 9 significant digits per value, the one format
#: of every timeseries.csv (one ``%`` per row: a third of the cost of the csv module's cells).
CSV_HEADER = ",".join(COLUMNS) + "\n"
_CSV_ROW = ",".join(["%.9g"] * len(COLUMNS)) + "\n"


def csv_line(row: tuple[float, ...]) -> str:
    """A row of :data:`COLUMNS` as one CSV line (with its newline)."""
    return _CSV_ROW % row


def _clean(row: tuple[float, ...]) -> tuple[float, ...]:
    """No NaN or inf ever reaches a file: non-finite values are written as 0 (flagged)."""
    if math.isfinite(sum(row)):  # one pass decides the common case (overflow → slow path)
        return row
    return tuple(v if math.isfinite(v) else 0.0 for v in row)


def fly(
    mission: Mission,
    controller: str,
    config: str | SchemeConfig | None = None,
    log_rate_hz: float | None = None,
    seed: int | None = None,
    speed: float | None = None,
    sinks: Sequence[Sink] = (),
    on_tick: TickHook | None = None,
    progress: Callable[[float], None] | None = None,
    csv_path: Path | None = None,
    keep_rows: bool = True,
) -> FlightResult:
    """Fly ``mission`` with ``controller`` to its end (or divergence) and return the result.

    log_rate_hz: rows per simulated second (default and maximum: the control rate).
    speed: None = as fast as possible, else paced to ``speed`` × the wall clock.
    sinks: receive begin / log_tick / log_event / end (see :mod:`autopilot.sinks.base`).
    on_tick: called after every tick (the MAVLink bridge hooks in here).
    csv_path: stream the logged rows to this CSV file as they are made.
    keep_rows: also keep them in ``FlightResult.rows``; with False (and a CSV) a
        flight of any length runs in constant memory — the summary comes from
        :class:`~autopilot.metrics.OnlineMetrics`, fed at every tick.
    """
    fl = Flight(mission, controller, config, seed)
    rate = 1.0 / fl.dt_s
    if log_rate_hz is not None and not (math.isfinite(log_rate_hz) and log_rate_hz > 0):
        raise ValueError(f"log rate must be > 0 Hz, got {log_rate_hz}")
    every = max(1, round(rate / min(log_rate_hz or rate, rate)))
    n_ticks = round(mission.duration_s / fl.dt_s)
    meta = {"mission": mission.name, "config": fl.config.label, "drag": mission.drag,
            "dt_s": fl.dt_s}
    for s in sinks:
        s.begin(controller, meta)
    first = _clean(fl.row())
    rows: list[tuple[float, ...]] = [first] if keep_rows else []
    fh = None
    if csv_path is not None:
        fh = Path(csv_path).open("w", newline="", encoding="utf-8")  # noqa: SIM115 - closed below
        fh.write(CSV_HEADER)
        fh.write(csv_line(first))
    t_wall0 = time.perf_counter()
    for s in sinks:
        s.log_tick(dict(zip(COLUMNS, first, strict=True)))
    try:
        _loop(fl, n_ticks, every, keep_rows, rows, fh, sinks, on_tick, speed, progress,
              t_wall0)
    finally:
        if fh is not None:
            fh.close()
        for s in sinks:
            s.end()
    wall = time.perf_counter() - t_wall0
    return FlightResult(
        controller=controller,
        config=fl.config.label,
        rows=rows,
        events=fl.events,
        diverged=fl.diverged is not None,
        divergence_time_s=fl.t_s if fl.diverged is not None else None,
        divergence_cause=fl.diverged,
        sim_time_s=fl.t_s,
        wall_time_s=wall,
        dt_s=fl.dt_s,
        saturated_s=fl.saturated_ticks * fl.dt_s,
        longest_saturation_s=fl.longest_sat_ticks * fl.dt_s,
        guard_s=fl.guard_ticks * fl.dt_s,
        metrics=fl.metrics,
        csv_path=csv_path,
    )


def _loop(
    fl: Flight, n_ticks: int, every: int, keep_rows: bool, rows: list[tuple[float, ...]],
    fh: Any, sinks: Sequence[Sink], on_tick: TickHook | None, speed: float | None,
    progress: Callable[[float], None] | None, t_wall0: float,
) -> None:
    """The lockstep loop of :func:`fly` (tick, log, pace) until the end or a divergence."""
    n_events = 0
    while fl.k < n_ticks:
        alive = fl.step()
        if on_tick is not None:
            on_tick(fl, fl.measurement, fl.command)
        if fl.k % every == 0 or not alive:
            r = _clean(fl.row())
            if keep_rows:
                rows.append(r)
            if fh is not None:
                fh.write(csv_line(r))
            if sinks:
                d = dict(zip(COLUMNS, r, strict=True))
                for s in sinks:
                    s.log_tick(d)
        while n_events < len(fl.events):
            t_e, text, level = fl.events[n_events]
            for s in sinks:
                s.log_event(t_e, text, level)
            n_events += 1
        if speed is not None:
            lag = fl.t_s / speed - (time.perf_counter() - t_wall0)
            if lag > 0.0:
                time.sleep(lag)
        if progress is not None and fl.k % 1000 == 0:
            progress(fl.k / n_ticks)
        if not alive:
            break
