"""The one loop: sense → autopilot → actuate → plant step → log, paced or as fast as the CPU
allows.  ``flywing fly``, ``flywing serve`` and batch runs all call :func:`run`.

A :class:`Flight` is one controller flying one mission: the simulation
(:mod:`autopilot.world.sim`), the autopilot core (:mod:`autopilot.flight.autopilot`), the
flight's reference, its events, online metrics and saturation statistics.
Nothing advances unless the loop steps it; simulated time is the one clock
everything is stamped with.  A flight that leaves the envelope or produces
non-finite values stops cleanly at that tick with its time and cause.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import cache
from typing import Any, Protocol

import numpy as np

from autopilot import controllers
from autopilot.controllers.base import ControllerSpec, LongitudinalController
from autopilot.controllers.lateral import LateralGains
from autopilot.controllers.paper.scheme import Scheme
from autopilot.controllers.tecs.registry import TecsController
from autopilot.core.frames import EARTH_R_M
from autopilot.core.messages import Command, Measurement, Setpoint
from autopilot.core.signals import SENSOR_SIGNALS, Schema, clean_row, flight_schema
from autopilot.core.sink import Sink
from autopilot.flight.autopilot import Autopilot
from autopilot.flight.metrics import OnlineMetrics
from autopilot.flight.navmetrics import CAPTURE_S, NavScore
from autopilot.guidance.fence import (
    ACTION_GUIDED,
    ACTION_GUIDED_THR,
    ACTION_RTL,
    Fence,
    breach_text,
)
from autopilot.guidance.heading import HeadingHold
from autopilot.guidance.navigator import NAV_MODES, Navigator, NavOutput, NavParams
from autopilot.guidance.reference import ReferenceSource
from autopilot.guidance.shaping import LongitudinalShaper, ShaperParams
from autopilot.mission.mission import Mission
from autopilot.model.params import params_for
from autopilot.tick import kernel
from autopilot.tick import step as burst
from autopilot.tick import tecs as tecs_tick
from autopilot.tick.battery import (
    B_ACTED,
    B_CAP,
    B_LEVEL,
    B_USED,
    B_V,
    BATT_CHANGED,
    BATTERY_COLUMNS,
    LEVEL_CRITICAL,
    battery_row,
    battery_tick,
)
from autopilot.tick.estimator import SENSOR_COLUMNS, sensor_row
from autopilot.tick.fence import F_BREACHED, F_TYPES, FENCE_CHANGED, fence_breaches, fence_tick
from autopilot.tick.kernel import lateral_law
from autopilot.tick.metrics import C_GUARD, C_LONGEST, C_SAT, count_tick
from autopilot.tick.plant_terms import M_SIZE
from autopilot.tick.row import ROW_HEAD, row_head
from autopilot.tick.sensors import FAULT_COLS, FRAME
from autopilot.tick.wind import W_AZ_COS
from autopilot.world import cxx
from autopilot.world.battery import Battery
from autopilot.world.envelope import Envelope, FlightEnvelope
from autopilot.world.estimation import NavigationFilter
from autopilot.world.failures import Failure, NotModelledError, ends, faults_for
from autopilot.world.plant import FlywingPlant, InitialState
from autopilot.world.scenario import Fault, WindTerm
from autopilot.world.sensors.base import IdealSensors, SensorModel
from autopilot.world.sensors.noise import AdditiveNoise
from autopilot.world.sensors.suite import SensorFault, SensorFrame
from autopilot.world.sim import Simulation

#: How often the minimum ground speed's airspeed is brought up to date (s, simulated).
MIN_GS_PERIOD_S = 1.0


class ExitStatus(enum.Enum):
    """How a flight ended."""

    COMPLETED = "completed"  # flew to the end of its mission (or its duration)
    DIVERGED = "diverged"  # left the envelope (the reason says how)
    STOPPED = "stopped"  # stopped from outside (Ctrl-C, a stop request) before its end


@dataclass(frozen=True, slots=True)
class Outcome:
    """The exit status of a flight, with the reason and time for a divergence."""

    status: ExitStatus
    reason: str | None = None
    t_s: float | None = None


class EventLog:
    """A flight's events (t_s, text, level), in order; readers keep their own cursor."""

    def __init__(self) -> None:
        self.items: list[tuple[float, str, str]] = []
        self._told: set[int] = set()

    def add(self, t_s: float, text: str, level: str = "info", notify: bool = True) -> None:
        """Record an event at simulated time ``t_s``; ``notify=False``: it was already told to
        whoever caused it (a ground station's refused request), so it is not relayed again."""
        if not notify:
            self._told.add(len(self.items))
        self.items.append((t_s, text, level))

    def to_relay(self, cursor: int) -> tuple[list[tuple[float, str, str]], int]:
        """Like :meth:`since`, without the events added with ``notify=False``."""
        n = len(self.items)
        return [e for i, e in enumerate(self.items[cursor:n], cursor) if i not in self._told], n

    def since(self, cursor: int) -> tuple[list[tuple[float, str, str]], int]:
        """The events after ``cursor`` and the cursor to pass next time."""
        n = len(self.items)
        return (self.items[cursor:n] if cursor < n else []), n

    def __len__(self) -> int:
        return len(self.items)


@cache
def warm_up_kernel() -> None:
    """Compile the control kernel (or load it from numba's cache) once per process.

    numba compiles on the first call; without this the first tick of the first
    flight would stall for that (~4 s on a machine that has not compiled it yet,
    ~0.2 s to load it from the cache), inside a paced or served flight.  Each
    compiled function is called once here with the argument types a flight uses.  Nothing
    to do with the native kernel (autopilot/aot/native.py: compiled ahead of time) or interpreted.
    """
    from autopilot.tick import kernel

    if kernel.COMPILED != "jit":
        return
    from autopilot.controllers.paper.scheme import Scheme, config_named

    p = params_for("printed")
    ref = LongitudinalShaper(ShaperParams(), 100.0, 25.0).update(100.0, 25.0, 0.001)
    m = Measurement(0.0, 100.0, 25.0, 0.0, 0.08, 0.0, 0.54, 0.0)
    Scheme("ccntsm-hsmo", p, config_named("default"), 0.001).update(m, ref)
    lateral_law(0.0, 0.0, 0.0, 25.0, 0.0, True, 0.0, 0.0, 0.0, LateralGains().vector())


class Flight:
    """One controller flying one mission, stepped tick by tick.

    controller: a registered name (:func:`autopilot.controllers.names`);
    config: a configuration name ('default' / 'paper-exact', default: the
    mission's) or the controller's own configuration record (used as it is);
    sensors: a sensor model in place of the mission's;
    nav_columns: log the navigation columns (default: when the mission has [[nav]] items;
    a served flight that may be sent somewhere passes True).
    """

    def __init__(
        self,
        mission: Mission,
        controller: str,
        config: Any = None,
        seed: int | None = None,
        envelope: Envelope | None = None,
        sensors: SensorModel | None = None,
        nav_columns: bool | None = None,
    ) -> None:
        warm_up_kernel()
        self.spec: ControllerSpec = controllers.get(controller)
        self.mission = mission
        self.controller = controller
        self.params = params_for(mission.drag, mission.prop_area)  # type: ignore[arg-type]
        own = self.spec.own_params(mission.gains)
        self.config = self.spec.config_for(config or mission.config, own)
        ignored = sorted(set(mission.gains) - set(own))
        self.dt_s = mission.dt_s
        self.log = EventLog()
        #: What the plant flies: the nominal parameters changed by the mission's [aircraft]
        #: table (the controller keeps the nominal ones: model error).
        self.plant_params = (replace(self.params, **mission.aircraft) if mission.aircraft
                             else self.params)
        self.sim = Simulation(mission.world(), self.plant_params, seed, sensors, envelope,
                              event=self.event)
        self.autopilot = Autopilot(self.spec.build(self.params, self.config, self.dt_s))
        self._autopilot_step = self.autopilot.step
        #: The estimator between a realistic sensor suite and the autopilot (None: the
        #: sensor model gives the autopilot its measurement directly).
        self.estimator: NavigationFilter | None = None
        self._framed = False  # a sensor frame was read (the first tick on)
        self._sensor_cols = np.zeros(SENSOR_COLUMNS)
        if self.sim.suite is not None and self.sim.sensor_spec is not None:
            self.estimator = NavigationFilter(self.sim.sensor_spec, self.dt_s, event=self.event)
        # the paper's configuration keeps ideal surfaces, whatever the mission says
        self.servos = mission.servos == "servo" and self.spec.config_label(self.config) \
            != "paper-exact"
        self.sim.plant.set_servo_model(self.servos)
        # the ideal model returns the truth itself: skip its call on the hot path
        self._ideal_sensors = (type(self.sim.sensors) is IdealSensors
                               and self.estimator is None)
        #: The mission executor (home: the start point); idle (heading hold) without items.
        self.navigator = Navigator(self.sim.plant.home[2], FlightEnvelope(),
                                   NavParams.from_values(mission.nav_params))
        self.navigator.set_rally(mission.rally)
        self.nav_out: NavOutput = self.navigator.last
        #: The geofence and the GPS-loss failsafe (FAILSAFE_PARAMS), the vector the tick
        #: tests (autopilot.tick.fence), the breaches so far and the last one's time (s) and
        #: bits (FENCE_STATUS).
        self.fence: Fence = mission.fence
        self.fence_vec = self.fence.vector(self.sim.plant.home[2])
        self.fence_breach_count = 0
        self.fence_breach_t_s = math.nan
        self.fence_breach_bits = 0
        #: The battery (its pack and monitor, BATTERY_PARAMS) and the vector the tick steps
        #: (autopilot.tick.battery), drawing the power of the plant's propeller law.
        self.battery: Battery = mission.battery
        self.batt_vec = self.battery.vector(self.plant_params)
        self._batt_cols = np.zeros(BATTERY_COLUMNS)
        #: When dead reckoning began (s; None: the estimator has a fix), and whether the
        #: GPS-loss failsafe's RTL was taken in this loss.
        self._reckoning_since_s: float | None = None
        self.gps_failsafe = False
        self._nav_pushed: tuple[float | None, float | None] = (None, None)
        #: The minimum ground speed's airspeed (m/s; None: not computed yet), its next update
        #: (s), and the airspeed target it raises when navigation set none (m/s).
        self._gs_floor: float | None = None
        self._next_gs_s = 0.0
        self._gs_base: float | None = None
        self._nav_logged = 0
        self.nav_columns = bool(mission.nav) if nav_columns is None else nav_columns
        #: The cross-track score of the legs ([expect] xtrack_*), while navigating.
        self.nav_score = NavScore(float(mission.expect_for(controller).get(
            "xtrack_capture_s", CAPTURE_S)))
        self.schema: Schema = flight_schema(self.spec.signals, self.estimator is not None,
                                            self.nav_columns, self.battery.enabled)
        self._diag_values = self.spec.diag_values
        self.heading_ref_rad: float | None = (
            math.radians(mission.heading_deg) if mission.heading_deg is not None
            else self.sim.ic.heading_rad)
        m0 = self.sim.state
        self.reference = ReferenceSource(mission.reference_spec(), m0.h_m, m0.v_mps)
        self.ref = self.reference.sample(0.0, 0.0)
        self.navigator.cruise_airspeed_mps = self.ref.v_mps
        after_s = float(mission.expect_for(controller).get("after_s", mission.score_from_s))
        self.metrics = OnlineMetrics(
            [mission.score_from_s, after_s, *(te for te, _ in mission.events())],
            mission.settle_band_h_m, mission.settle_band_v_mps,
        )
        self.metrics.add(0.0, m0.h_m - self.ref.h_m, m0.v_mps - self.ref.v_mps, 0.0, 0.0,
                         commanded=False)
        self.command = Command(0.0, self.sim.ic.throttle_pos)
        self.diag: Any = None
        self.diverged: str | None = None
        if ignored:
            self.event(f"[controller] {', '.join(ignored)} not parameters of {controller}: "
                       "ignored", "warn")
        if mission.nav:
            m0 = self.sim.state  # (where the first item starts from: a takeoff's track)
            self.navigator.advanced(0.0, *self.sim.position_ne(m0), m0.h_m, m0.vn_mps,
                                    m0.ve_mps)
            self.navigator.load_mission(mission.nav)
            self.navigator.start_mission(0)
            self._log_nav()
        #: The actuator counters (autopilot.tick.metrics.C_SAT …; a burst's C_SIZE, its
        #: reason and rows after them), counted by tick.metrics.count_tick here and in bursts.
        self.counters = np.zeros(burst.C_SIZE)
        self._row_head = np.zeros(ROW_HEAD)  # Flight.row's computed columns
        #: The burst's arrays (made when first asked), or why this flight has none.
        self._burst: _Burst | str | None = None
        #: How many ticks were flown in bursts (the rest, one by one in :meth:`step`).
        self.burst_ticks = 0

    # -- what the rest of the program reads ------------------------------------------------
    @property
    def k(self) -> int:
        """Index of the current tick."""
        return self.sim.k

    @property
    def t_s(self) -> float:
        """Simulated time of the current tick (s)."""
        return self.sim.t_s

    @property
    def frame(self) -> SensorFrame | None:
        """The realistic sensors' readings of the current tick (None: no suite, or before the
        first tick)."""
        suite = self.sim.suite
        return suite.frame() if suite is not None and self._framed else None

    @property
    def measurement(self) -> Measurement:
        """The true state at the current tick."""
        return self.sim.state

    @property
    def estimate(self) -> Measurement:
        """What the vehicle believes: the estimator's estimate of the last tick with realistic
        sensors, else the true state (as :attr:`measurement`)."""
        if self.estimator is not None and self._framed:
            return Measurement(*self.estimator.out_vec.tolist())
        return self.sim.state

    @property
    def plant(self) -> FlywingPlant:
        """The JSBSim plant (tests and the MAVLink adapter read its home and truth)."""
        return self.sim.plant

    @property
    def ic(self) -> InitialState:
        """The initial state the plant started from."""
        return self.sim.ic

    @property
    def envelope(self) -> Envelope:
        """The divergence envelope."""
        return self.sim.envelope

    @property
    def scheme(self) -> LongitudinalController:
        """The longitudinal controller instance flying."""
        return self.autopilot.controller

    @property
    def events(self) -> list[tuple[float, str, str]]:
        """Every event so far: (t_s, text, level)."""
        return self.log.items

    @property
    def truth_derivs(self) -> tuple[float, ...]:
        """(ė_h, ë_h, e_h⁽³⁾, ė_v, ë_v, D_h, D_v) true, of the last tick."""
        return self.sim.truth_derivs.values

    @property
    def lateral_gains(self) -> LateralGains:
        """The lateral loop's gains (assign a new LateralGains to change them)."""
        return self.autopilot.lateral_gains

    @lateral_gains.setter
    def lateral_gains(self, gains: LateralGains) -> None:
        self.autopilot.lateral_gains = gains

    @property
    def bank_model(self) -> bool:
        """The longitudinal controller models the bank in f and G (docs/navigation.md); only
        the paper's schemes can (others: always False)."""
        return bool(getattr(self.scheme, "bank_model", False))

    @bank_model.setter
    def bank_model(self, on: bool) -> None:
        if not hasattr(self.scheme, "bank_model"):
            raise ValueError(f"{self.controller} has no bank model (only the paper's schemes)")
        self.scheme.bank_model = on

    def outcome(self, stopped: bool = False) -> Outcome:
        """The flight's exit status as it stands."""
        if self.diverged is not None:
            return Outcome(ExitStatus.DIVERGED, self.diverged, self.t_s)
        return Outcome(ExitStatus.STOPPED if stopped else ExitStatus.COMPLETED)

    def event(self, text: str, level: str = "info", notify: bool = True) -> None:
        """Record a mission/ground-station event at the current simulated time (see
        :meth:`EventLog.add` for ``notify``)."""
        self.log.add(self.sim.t_s, text, level, notify)

    @property
    def injected(self) -> list[Fault | SensorFault]:
        """The faults injected into this flight so far, in time order, as a mission file would
        schedule them (:attr:`Simulation.injected`)."""
        return self.sim.injected

    def inject(self, fault: Fault | SensorFault) -> None:
        """A mission fault from now on (its ``at_s`` replaced by now: :meth:`Simulation.inject`;
        ValueError for a sensor fault on ideal sensors, nothing changed)."""
        self.sim.inject(fault)

    def end_sensor_faults(self, kind: str) -> int:
        """End the active sensor faults of ``kind`` now (an event says so); how many."""
        n = self.sim.end_sensor_faults(kind)
        if n:
            self.event(f"sensor fault ended: {kind} ({n})", notify=False)
        return n

    def inject_wind(self, term: WindTerm) -> None:
        """A wind step or turbulence from now on (:meth:`Simulation.inject_wind`)."""
        self.sim.inject_wind(term)

    def inject_failure(self, failure: Failure) -> str:
        """Fail (or, type 'ok', restore) a unit from now on, as the mission fault(s) it is
        (:mod:`autopilot.world.failures`), through :meth:`inject`; logged as an event.
        Returns the words for it; raises ValueError (nothing changed) when it is not
        modelled (NotModelledError), or the flight has no sensor to fail."""
        if failure.type == "ok":
            kinds, surface = ends(failure.unit)
            if not kinds and surface is None:
                raise NotModelledError(f"{failure.unit} has no modelled failure to end")
            n = sum(self.sim.end_sensor_faults(kind) for kind in kinds)
            if surface is not None:
                self.inject(Fault(surface, 0.0, 1.0))
            text = (f"failure ended: {failure.unit}"
                    + (f" ({n} sensor fault{'s' * (n != 1)} ended)" if kinds else ""))
        else:
            faults = faults_for(failure)
            for f in faults:  # (all checked before any is injected: nothing is changed)
                self.sim.check_injectable(f)
            for f in faults:
                self.inject(f)
            labels = [f.label() if isinstance(f, SensorFault)
                      else f"{f.surface} effectiveness {f.effectiveness:g}" for f in faults]
            text = f"failure injected: {failure.label()} ({', '.join(labels)})"
        self.event(text, "warn", notify=False)  # (the bridge's ACK and STATUSTEXT say it)
        return text

    def reconfigure(self, config: Any) -> None:
        """Fly with a new configuration record of the controller from the next tick on."""
        self.autopilot.controller.reconfigure(config)
        self.config = config

    @property
    def saturated_ticks(self) -> int:
        """Ticks with an actuator at a controller limit."""
        return int(self.counters[C_SAT])

    @property
    def longest_sat_ticks(self) -> int:
        """The longest run of saturated ticks."""
        return int(self.counters[C_LONGEST])

    @property
    def guard_ticks(self) -> int:
        """Ticks with the gain guard active."""
        return int(self.counters[C_GUARD])

    # -- one tick ---------------------------------------------------------------------------
    def step(self) -> bool:
        """One tick; False once the flight has diverged (then nothing more is stepped)."""
        if self.diverged is not None:
            return False
        sim = self.sim
        sim.apply_scenario()
        m_true = sim.state
        if battery_tick(self.batt_vec, m_true.rho_kgm3, m_true.v_mps, m_true.throttle_pos,
                        self.dt_s, True) == BATT_CHANGED:
            self._battery_changed()
        ref = self.ref  # the reference at t (sampled when the state at t was reached)
        if self._ideal_sensors:
            m = m_true
        elif self.estimator is not None:
            self._framed = True
            m = Measurement(*self.estimator.tick(sim.sense_frame_vec()).tolist())
        else:
            m = sim.sense()
        nav = self.navigator
        n_m, e_m = sim.position_ne(m)
        if self.estimator is not None:
            self._gps_failsafe_tick(sim.t_s)
        fv = self.fence_vec
        if fv[F_TYPES] != 0.0 and fence_tick(fv, n_m, e_m, m.h_m) == FENCE_CHANGED:
            self._fence_changed(int(fence_breaches(fv, n_m, e_m, m.h_m)), sim.t_s)
        out = self.nav_out = nav.update(sim.k * self.dt_s, n_m, e_m, m.h_m, m.vn_mps, m.ve_mps)
        if nav.min_ground_speed_mps is not None and sim.t_s >= self._next_gs_s:
            if self._gs_floor is None:  # (the airspeed target it raises when nav set none)
                self._gs_base = self.ref.v_mps
            self._gs_floor = nav.min_ground_speed_mps + self.known_headwind_mps()
            self._next_gs_s = sim.t_s + MIN_GS_PERIOD_S
        if self._nav_targets() != self._nav_pushed:
            self._push_nav_targets()
        if len(nav.history) > self._nav_logged:
            self._log_nav()
        if out.path is not None:
            self.nav_score.add(sim.k * self.dt_s, out.seq, out.path[0] == "line", out.xtrack_m)
        cmd, diag = self._autopilot_step(m, Setpoint(ref, self.heading_ref_rad,
                                                     out.phi_cmd_rad))
        self.command, self.diag = cmd, diag
        sim.truth_derivs.update(m_true, ref, (diag.u_h_known, diag.u_v_known))
        count_tick(self.counters, diag.elevator_saturated or diag.throttle_saturated,
                   diag.guard_active)
        if diag.bad_measurement:
            self.event("non-finite measurement or estimate: last good command held", "warn")
        m = sim.step(cmd)
        t = sim.k * self.dt_s
        ref = self.ref = self.reference.sample(t, self.dt_s)
        self.metrics.add(t, m.h_m - ref.h_m, m.v_mps - ref.v_mps, cmd.elevator_rad,
                         cmd.throttle)
        cause = sim.violation()
        if cause is not None:
            self.diverged = cause
            self.event(f"diverged: {cause}", "error")
            return False
        return True

    # -- bursts: many ticks in one compiled call (autopilot/tick/step.py) ---------------------
    def burst_reason(self) -> str:
        """'' when the next ticks can be flown as a burst (:meth:`step_burst`), else why not
        (for ``benchmarks`` and tests; the loop only asks whether it is empty)."""
        b = self._burst
        if b is None:
            b = self._burst = _Burst.for_flight(self)
        if isinstance(b, str):
            return b
        if self.diverged is not None:
            return "the flight has diverged"
        why = b.law_ready(self)
        if why:
            return why
        nav = self.navigator
        if self._nav_targets() != self._nav_pushed or len(nav.history) > self._nav_logged:
            return "navigation has news for the flight (its targets, its events)"
        if nav.min_ground_speed_mps is not None and self.sim.t_s >= self._next_gs_s:
            return "the minimum ground speed's airspeed is due (once a second)"
        if self._gps_rtl_due_s() <= self.sim.t_s:
            return "the GPS-loss failsafe is due (FS_GPS_TIMEOUT)"
        if type(self.autopilot.guidance) is not HeadingHold:
            return "another lateral guidance"
        return ""

    def step_burst(self, n: int, log_every: int = 0) -> bool:
        """Up to ``n`` ticks (at least one) as :meth:`step` would fly them, in one compiled
        call; False once the flight has diverged.  Stops early at the tick before a
        scheduled fault or wind step, and where the compiled tick leaves a tick to Python
        (which then flies it); call only when :meth:`burst_reason` is ''.  With
        ``log_every`` > 0 the rows of the states at its multiples, all but the last state
        reached, are made in the burst: :meth:`burst_rows` (raw, as :meth:`row` builds them)."""
        b = self._burst
        assert isinstance(b, _Burst)
        sim = self.sim
        sim.apply_scenario()
        n = max(1, min(n, b.ticks_before_scenario_change(sim)))
        if self.navigator.min_ground_speed_mps is not None:  # (its tick is Python's)
            n = max(1, min(n, b.ticks_before(sim, self._next_gs_s)))
        n = max(1, min(n, b.ticks_before(sim, self._gps_rtl_due_s())))
        k0 = sim.k
        b.load(self)
        done = b.fly(n, k0, self.autopilot._lateral_vec, self.fence_vec, self.batt_vec,
                     log_every)
        reason = int(b.counters[burst.C_REASON])
        if done:
            b.store(self, k0, done)
            self.burst_ticks += done
        if reason == burst.STOP_PYTHON:
            return self.step()
        if reason == burst.STOP_JSBSIM:
            raise RuntimeError("JSBSim stopped (run() returned False)")
        if reason == burst.STOP_DIVERGED:
            cause = sim.violation()
            if cause is None:
                raise RuntimeError("a burst's envelope disagrees with Envelope.violation at "
                                   f"t = {self.t_s} s: autopilot/tick/step.py is out of step")
            self.diverged = cause
            self.event(f"diverged: {cause}", "error")
            return False
        return True

    def bursts_make_rows(self) -> bool:
        """Whether this flight's bursts make its logged rows (every flight that flies bursts:
        the paper's schemes and TECS)."""
        self.burst_reason()  # (makes the burst's arrays, or says why there are none)
        return isinstance(self._burst, _Burst)

    def burst_rows(self) -> Any:
        """The rows the last :meth:`step_burst` made (an array, rows × columns)."""
        b = self._burst
        assert isinstance(b, _Burst)
        return b.rows[:int(b.counters[burst.C_ROWS])]

    # -- the geofence and the GPS-loss failsafe -----------------------------------------------
    def set_fence(self, fence: Fence) -> None:
        """Fly with ``fence`` from the next tick (its zones, return point, FENCE_* and
        FS_GPS_TIMEOUT values); a breach it finds at once is acted on then."""
        self.fence = fence
        self.fence_vec = fence.vector(self.plant.home[2])

    def _fence_changed(self, bits: int, t_s: float) -> None:
        """The fence's breaches changed to ``bits``: a new breach is announced and acted on
        (FENCE_ACTION), the end of all breaches announced."""
        fv = self.fence_vec
        new = bits & ~int(fv[F_BREACHED])
        fv[F_BREACHED] = float(bits)
        if not new:
            if bits == 0:
                self.event("fence: inside again (the mode flown is kept)")
            return
        self.fence_breach_count += 1
        self.fence_breach_t_s, self.fence_breach_bits = t_s, bits
        nav, action = self.navigator, self.fence.action
        text = f"fence breached ({breach_text(new)})"
        if action in (ACTION_GUIDED, ACTION_GUIDED_THR):
            rp = self.fence.return_point_ne_m
            if self.fence.values["FENCE_RET_RALLY"] == 1.0 and nav.rally:
                rp = nav.rtl_point()[:2]
            n, e = rp if rp is not None else (0.0, 0.0)
            try:
                nav.goto(n, e, self.fence.return_alt_msl_m(self.plant.home[2]))
                text += f": GUIDED to the return point {n:.0f} m N, {e:.0f} m E"
            except ValueError as exc:
                nav.return_to_launch()
                text += f": RTL (the return point cannot be flown: {exc})"
        elif action == ACTION_RTL:
            if nav.mode != "RTL":
                nav.return_to_launch()
            text += ": RTL"
        else:
            text += ": reported only (FENCE_ACTION 0)"
        self.event(text, "warn")

    def set_battery(self, battery: Battery) -> None:
        """Fly with ``battery``'s pack and thresholds from the next tick (its charge, its
        timers and its failsafe level kept)."""
        self.battery = battery
        battery.configure(self.batt_vec, self.plant_params)

    def _battery_changed(self) -> None:
        """The battery monitor's level rose: announce it and act (BATT_FS_LOW_ACT,
        BATT_FS_CRT_ACT)."""
        bv = self.batt_vec
        level = int(bv[B_LEVEL])
        bv[B_ACTED] = float(level)
        name = "critical" if level == LEVEL_CRITICAL else "low"
        act = self.battery.values["BATT_FS_CRT_ACT" if level == LEVEL_CRITICAL
                                  else "BATT_FS_LOW_ACT"]
        left_mah = (bv[B_CAP] - bv[B_USED]) * 1000.0
        text = f"battery {name}: {bv[B_V]:.2f} V, {left_mah:.0f} mAh left"
        nav = self.navigator
        if act == 1.0:
            if nav.mode != "RTL":
                nav.return_to_launch()
            text += ": RTL"
        else:
            text += f": reported only (BATT_FS_{'CRT' if level == LEVEL_CRITICAL else 'LOW'}" \
                    "_ACT 0)"
        self.event(text, "error" if level == LEVEL_CRITICAL else "warn")

    def _gps_rtl_due_s(self) -> float:
        """When the GPS-loss failsafe's RTL is due (s; inf: not in this loss)."""
        t0, timeout = self._reckoning_since_s, self.fence.gps_timeout_s
        if t0 is None or timeout is None or self.gps_failsafe:
            return math.inf
        return t0 + timeout

    def _gps_failsafe_tick(self, t_s: float) -> None:
        """Follow the estimator's dead reckoning: its start and end, and RTL once it has
        lasted FS_GPS_TIMEOUT (the estimator announces the loss and the return itself)."""
        assert self.estimator is not None
        if self.estimator.dead_reckoning:
            if self._reckoning_since_s is None:
                self._reckoning_since_s = t_s
            if t_s >= self._gps_rtl_due_s():
                self.gps_failsafe = True
                timeout = self.fence.gps_timeout_s
                self.navigator.return_to_launch()
                self.event(f"GPS failsafe: no fix for {timeout:g} s (FS_GPS_TIMEOUT): RTL on "
                           f"dead reckoning (uncertainty {self.estimator.position_sigma_m:.0f} "
                           "m)", "warn")
        elif self._reckoning_since_s is not None:
            self._reckoning_since_s = None
            if self.gps_failsafe:
                self.gps_failsafe = False
                self.event("GPS failsafe over: the fix is back; RTL is kept (AUTO resumes "
                           "the mission)")

    def known_headwind_mps(self) -> float:
        """The headwind along the track the vehicle knows (m/s, airspeed − ground speed): the
        estimator's on realistic sensors, else the truth's."""
        if self.estimator is not None and self._framed:
            return self.estimator.wind_along_mps
        return self.plant.truth().wind_along_mps

    def _nav_targets(self) -> tuple[float | None, float | None]:
        """Navigation's altitude and airspeed targets, the airspeed raised to hold the
        minimum ground speed (its airspeed of the last once-a-second update: the known
        headwind plus that speed, within the envelope's airspeed limit)."""
        nav = self.navigator
        v = nav.speed_target_mps
        if self._gs_floor is not None:
            base = v if v is not None else self._gs_base
            assert base is not None  # (set with the first floor)
            v = (min(max(base, self._gs_floor), nav.envelope.airspeed_max_mps)
                 if nav.min_ground_speed_mps is not None else base)  # (None: a reset)
        return nav.alt_target_msl_m, v

    def _push_nav_targets(self) -> None:
        """Navigation's new altitude/airspeed targets into the reference shaper."""
        (h0, v0) = self._nav_pushed
        h, v = self._nav_targets()
        self.reference.set_target(h if h != h0 else None, v if v != v0 else None)
        self._nav_pushed = (h, v)

    def _log_nav(self) -> None:
        """The navigator's new events into the flight's event log."""
        hist = self.navigator.history
        for _t, ev in hist[self._nav_logged:]:
            if ev.kind == "reached":
                text = f"[nav] item {ev.seq} reached"
            elif ev.kind == "current":
                text = f"[nav] item {ev.seq} ({self.navigator.mission[ev.seq].kind})" \
                    if 0 <= ev.seq < len(self.navigator.mission) else f"[nav] item {ev.seq}"
            elif ev.kind == "mode":
                text = f"[nav] mode {ev.text}"
            elif ev.kind == "mission_end":
                text = f"[nav] mission complete (item {ev.seq})"
            else:
                text = f"[nav] {ev.text}"
            self.event(text)
        self._nav_logged = len(hist)

    def row(self) -> tuple[float, ...]:
        """The current time t as a row of :attr:`schema` (non-finite values not yet cleaned).

        State and reference are those at t; the commands, wind, faults, controller
        diagnostics and true derivatives are those of the tick that produced this
        state (set or computed at t − dt, acting over the step).
        """
        sim = self.sim
        plant, ref, c, d = sim.plant, self.ref, self.command, self.diag
        if not plant.raw_current:  # (the state's own reads: measure() again at the same t)
            plant.measure()
        if d is not None:
            sat = 1.0 if d.elevator_saturated or d.throttle_saturated else 0.0
            guard = 1.0 if d.guard_active else 0.0
        else:
            sat = guard = 0.0
        head = self._row_head
        eff_e, eff_t = plant.effectiveness()
        # sim.state is the plant's last measurement: its vector is plant.m_vec
        row_head(head, plant.m_vec, plant.raw, sim.k * self.dt_s, ref.h_m, ref.v_mps,
                 c.elevator_rad, c.throttle, c.aileron_rad, c.rudder_rad, eff_e, eff_t,
                 *sim.home_lat_lon_cos)
        row = (*head.tolist(), *self._diag_values(d), *sim.truth_derivs.values, sat, guard)
        # the optional column groups (absent in most flights: no call for them then)
        if self.estimator is not None:
            row += self._sensor_values()
        if self.nav_columns:
            row += self._nav_values()
        if self.battery.enabled:
            battery_row(self.batt_vec, self._batt_cols)
            row += tuple(self._batt_cols.tolist())
        return row

    def _nav_values(self) -> tuple[float, ...]:
        """The navigation columns (none unless :attr:`nav_columns`)."""
        if not self.nav_columns:
            return ()
        o, nav = self.nav_out, self.navigator
        if o.phi_cmd_rad is None:
            return (0.0, 0.0, float(o.seq), float(NAV_MODES.index(nav.mode)), 0.0)
        leg = 1.0 if o.path is not None and o.path[0] == "line" else 0.0
        return (o.xtrack_m, o.phi_cmd_rad, float(o.seq), float(NAV_MODES.index(nav.mode)), leg)

    def _sensor_values(self) -> tuple[float, ...]:
        """The sensor and estimate columns (none without a realistic suite)."""
        est, suite = self.estimator, self.sim.suite
        if est is None or suite is None:
            return ()
        if not self._framed:
            return (math.nan,) * len(SENSOR_SIGNALS)
        out = self._sensor_cols
        sensor_row(suite.frame_vec, est.vec, out)
        return tuple(out.tolist())


#: Called after every tick (the MAVLink bridge hooks in here).  A hook that acts only at some
#: ticks may say which with a ``next_tick(flight) -> int`` method (the next tick index at which
#: it must be called); :func:`run` then flies the ticks before it as bursts.  The hooks of
#: :mod:`autopilot.app.serve` are such objects: pass the object, not its bound ``on_tick``.
TickHook = Callable[[Flight], None]

#: The most ticks one burst flies (a bound on the arrays it fills); paced or stoppable flights:
#: at most BURST_PACED_S of simulated time a burst, so pacing and a stop request act as soon.
BURST_MAX_TICKS = 4096
BURST_PACED_S = 0.01
#: A paced flight (``speed``) hands its writers' rows to their files at least this often (s of
#: wall time): ``tail -f`` on its CSV shows the flight as it flies.
FLUSH_WALL_S = 0.5


class RowWriter(Protocol):
    """Where logged rows go (a CSV file, a list): one call per row, in time order."""

    def write(self, row: tuple[float, ...]) -> None:
        """Take one cleaned row of the flight's schema."""
        ...


def run(
    fl: Flight,
    n_ticks: int | None,
    log_every: int = 1,
    writers: Sequence[RowWriter] = (),
    sinks: Sequence[Sink] = (),
    on_tick: TickHook | None = None,
    speed: float | None = None,
    progress: Callable[[float], None] | None = None,
    stop: Callable[[], bool] | None = None,
    min_sleep_s: float = 0.0,
) -> Outcome:
    """Step ``fl`` until ``n_ticks`` (None: until stopped or diverged).

    Every ``log_every``-th tick (and the last) becomes a row for ``writers`` and
    ``sinks``; events go to the sinks as they happen; ``on_tick`` runs after every
    tick; ``speed`` paces to that many times the wall clock (None: as fast as
    possible; it sleeps only when ahead by more than ``min_sleep_s``); ``stop`` is asked after
    every tick or burst (a stoppable flight's bursts are at most BURST_PACED_S of simulated
    time) and ends the flight as STOPPED.
    The first row (the initial state) is the caller's to log.
    """
    if log_every < 1:
        raise ValueError(f"log_every must be ≥ 1, got {log_every}")
    n_events = 0
    t_wall0 = time.perf_counter()
    end = n_ticks if n_ticks is not None else math.inf
    logging = bool(writers or sinks)
    # writers that clean their rows in bulk (autopilot.output.rowlog) take them as built
    raw = [w.write for w in writers if getattr(w, "takes_raw_rows", False)]
    cleaned = [w.write for w in writers if not getattr(w, "takes_raw_rows", False)]
    clean_needed = bool(cleaned or sinks)
    row = fl.row
    stopped = False
    sim = fl.sim  # its k is the flight's tick (read here without the property's call)
    # bursts (Flight.step_burst) fly the ticks between two that Python must see: a logged
    # row, the hook's next tick (a hook that cannot say which: every tick), the progress
    # line; when paced or stoppable, a few ticks at a time
    hook_next: Callable[[Flight], int] | None = getattr(on_tick, "next_tick", None)
    bursts = on_tick is None or hook_next is not None
    burst_cap = BURST_MAX_TICKS
    if speed is not None or stop is not None:
        burst_cap = max(1, min(burst_cap, round(BURST_PACED_S / fl.dt_s)))
    last_tick = n_ticks if n_ticks is not None else 1 << 62
    # the rows of a burst made in it when every writer takes arrays and no sink needs dicts
    arrays = [w.write_array for w in writers if hasattr(w, "write_array")]
    rows_in_bursts = (logging and not sinks and len(arrays) == len(writers)
                      and fl.bursts_make_rows())
    burst_log = log_every if rows_in_bursts else 0
    # a paced flight's rows reach their files at least every FLUSH_WALL_S of wall time
    flushes = [w.flush for w in writers if hasattr(w, "flush")] if speed is not None else []
    flushed_at = t_wall0
    while sim.k < end:
        n = 1
        if bursts and not fl.burst_reason():
            k = sim.k
            lim = min(last_tick, k + burst_cap)
            if logging and not rows_in_bursts:
                lim = min(lim, (k // log_every + 1) * log_every)
            if hook_next is not None:
                lim = min(lim, hook_next(fl))
            if progress is not None and n_ticks:
                lim = min(lim, (k // 1000 + 1) * 1000)
            n = lim - k
        if n > 1:
            alive = fl.step_burst(n, burst_log)
            if burst_log:
                made = fl.burst_rows()
                if len(made):
                    for write_array in arrays:
                        write_array(made)
        else:
            alive = fl.step()
        if on_tick is not None:
            on_tick(fl)
        if logging and (sim.k % log_every == 0 or not alive):
            r = row()
            for write in raw:
                write(r)
            if clean_needed:
                r = clean_row(r)
                for write in cleaned:
                    write(r)
                if sinks:
                    d = fl.schema.as_dict(r)
                    for s in sinks:
                        s.log_tick(d)
        if sinks and n_events < len(fl.log):
            new, n_events = fl.log.since(n_events)
            for t_e, text, level in new:
                for s in sinks:
                    s.log_event(t_e, text, level)
        if speed is not None:
            now = time.perf_counter()
            lag = sim.k * fl.dt_s / speed - (now - t_wall0)
            if flushes and now - flushed_at >= FLUSH_WALL_S:
                for flush in flushes:
                    flush()
                flushed_at = now
            if lag > min_sleep_s:
                time.sleep(lag)
        if progress is not None and n_ticks and sim.k % 1000 == 0:
            progress(sim.k / n_ticks)
        if not alive:
            break
        if stop is not None and stop():
            stopped = True
            break
    return fl.outcome(stopped=stopped and sim.k < end)


class _Burst:
    """A flight's arrays for :func:`autopilot.tick.step.fly_burst` (its layouts), and the moves
    between them and the flight's Python objects before and after a burst."""

    @classmethod
    def for_flight(cls, fl: Flight) -> _Burst | str:
        """The arrays of ``fl``, or why it cannot fly bursts at all."""
        if not burst.AVAILABLE:
            return "bursts need the compiled kernel (native or numba's JIT)"
        if (not fl._ideal_sensors and fl.estimator is None
                and type(fl.sim.sensors) is not AdditiveNoise):
            return "a sensor model of its own (Python) sits between the plant and the autopilot"
        if type(fl.autopilot.controller) not in (Scheme, TecsController):
            return f"{fl.controller} is neither one of the paper's schemes nor TECS"
        if any(w.kind not in ("constant", "sine", "step", "turbulence")
               for w in fl.mission.wind):
            return "a wind term a burst does not know"
        handles, why = cxx.handles(fl.plant)
        if handles is None:
            return why
        return cls(fl, handles)

    def __init__(self, fl: Flight, handles: cxx.CxxHandles) -> None:
        self.h = handles
        ctl = self.controller = fl.autopilot.controller  # for_flight checked its type
        #: A paper scheme's compiled law, or TECS's: either flown on its own vectors, in place.
        self.scheme = ctl if type(ctl) is Scheme else None
        self.tecs = ctl.law if isinstance(ctl, TecsController) else None
        if self.scheme is not None:
            self.law, self.st, self.prm, self.out = (
                burst.LAW_SCHEME, self.scheme._st, self.scheme._prm, self.scheme._out)
        else:
            tecs = self.tecs
            assert tecs is not None
            self.law, self.st, self.prm, self.out = burst.LAW_TECS, tecs.st, tecs.prm, tecs.out
        self.dt = fl.dt_s
        self.wind = fl.sim.scenario.vec  # the scenario's own terms, flown in place
        # the plant's own arrays: a burst measures into them in place
        plant = fl.plant
        self.raw, self.m, self.vfilt = plant.raw, plant.m_vec, plant.vfilt
        self.m_prev = np.zeros(M_SIZE)
        #: The navigator and the cross-track score, flown on their own vectors.
        self.nav, self.score = fl.navigator, fl.nav_score
        #: The sensor suite and the estimator, flown on their own vectors (none: empty ones).
        self.suite, self.estimator = fl.sim.suite, fl.estimator
        if self.suite is not None and self.estimator is not None:
            self.ss, self.est = self.suite.vec, self.estimator.vec
            self.fr, self.mest = self.suite.frame_vec, self.estimator.out_vec
            self.faults = self.suite.fault_table
        else:
            self.ss, self.est = np.zeros(0), np.zeros(0)
            self.fr, self.mest = np.zeros(FRAME.size), np.zeros(M_SIZE)
            self.faults = np.zeros((0, FAULT_COLS))
        sensors = fl.sim.sensors
        #: A [noise] table's vector, advanced in place (none: an empty one).
        self.nz = sensors.vec if type(sensors) is AdditiveNoise else np.zeros(0)
        self.save = np.zeros(len(self.st) + kernel.OUT_SIZE + len(self.nav.vec)
                             + len(self.score.vec) + len(self.ss) + len(self.est))
        self.lat = np.zeros(burst.LAT_SIZE)
        self.td = fl.sim.truth_derivs.td  # the chain's own state, advanced in place
        self.counters = fl.counters  # the flight's own counters, counted in place
        self.env = fl.sim.env_vec  # the limits Simulation.violation tests, the same array
        self.rec = np.zeros((0, burst.REC_COLS))
        n_cols = len(fl.schema)
        self.rows = np.zeros((0, n_cols))
        self.pend = np.zeros(n_cols)
        #: A row's diagnostics: a scheme's are in its outputs, TECS's in its state.
        self.diag_idx = (np.array([kernel.SCHEME_OUT[s.name] for s in fl.spec.signals],
                                  dtype=np.int64)
                         if self.scheme is not None else tecs_tick.DIAG_INDEX)
        self.rc = np.zeros(burst.RC_SIZE)
        #: The flight's reference, sampled in a burst on its own state, with the shaper's
        #: discretisation for the flight's dt.
        self.reference = fl.reference
        self.ref_disc = fl.reference.discretisation(fl.dt_s)

    def law_ready(self, fl: Flight) -> str:
        """'' when the law can fly the next tick in a burst, else why not."""
        if fl.autopilot.controller is not self.controller:
            return "the controller changed"
        sch = self.scheme
        if sch is not None and (not sch._initialised or sch.bank_model):
            return "the controller is starting its observers or models the bank"
        return ""

    def ticks_before(self, sim: Simulation, t_next: float) -> int:
        """How many ticks from now (this one included) come before the first tick at or
        after ``t_next`` (s); at least 1 << 62 when it is not finite."""
        if not math.isfinite(t_next):
            return 1 << 62
        dt, k = self.dt, sim.k
        j = max(k + 1, math.ceil(t_next / dt))  # the first tick at or after t_next
        while j - 1 > k and (j - 1) * dt >= t_next:
            j -= 1
        while j * dt < t_next:
            j += 1
        return j - k

    def ticks_before_scenario_change(self, sim: Simulation) -> int:
        """How many ticks from now (this one included) come before the next scheduled fault,
        sensor fault or wind step (their ticks are flown in Python, which announces them)."""
        scen = sim.scenario
        t_next = min(scen._next_fault_s, sim.next_sensor_fault_s)
        if scen.wind:
            t_next = min(t_next, scen._next_wind_s)
        return self.ticks_before(sim, t_next)

    def load(self, fl: Flight) -> None:
        """The flight's state into the arrays (the measurement only when Python changed it)."""
        ap = fl.autopilot
        self.wind = fl.sim.scenario.vec  # (a wind term added live makes a new vector)
        self.wind[W_AZ_COS:W_AZ_COS + 2] = fl.plant.azimuth_cs  # the headwind's azimuth
        hdg = fl.heading_ref_rad
        self.lat[:] = (0.0 if hdg is None else 1.0, 0.0 if hdg is None else hdg,
                       *ap._last_lateral)
        home, rc = fl.plant.home, self.rc
        rc[burst.RC_HOME], rc[burst.RC_HOME + 1] = home[0], home[1]
        rc[burst.RC_R], rc[burst.RC_COS] = EARTH_R_M, math.cos(home[0])
        # the faults change between bursts only (a burst ends before a scheduled one)
        rc[burst.RC_EFF], rc[burst.RC_EFF + 1] = fl.plant.effectiveness()
        rc[burst.RC_HAS_NAV] = 1.0 if fl.nav_columns else 0.0
        rc[burst.RC_MODE] = NAV_MODES.index(fl.navigator.mode)
        rc[burst.RC_HAS_SENS] = 1.0 if len(self.ss) else 0.0
        rc[burst.RC_HAS_BATT] = 1.0 if fl.battery.enabled else 0.0
        if self.suite is not None and len(self.ss):  # (a fault injected live: a new table)
            self.faults = self.suite.fault_table
        fl.navigator.sync()  # (the navigator's vector, flown in place)

    def fly(self, n: int, k0: int, lateral_vec: Any, fence_vec: Any, batt_vec: Any,
            log_every: int) -> int:
        """Ticks k0 … k0 + n − 1 (burst.fly_burst) with the lateral gains', the fence's and
        the battery's vectors, rows at multiples of ``log_every`` (0: none); how many were
        flown."""
        if self.rec.shape[0] < n:
            self.rec = np.zeros((n, burst.REC_COLS))
        if log_every > 0 and self.rows.shape[0] < n // log_every + 1:
            self.rows = np.zeros((n // log_every + 1, self.rows.shape[1]))
        h, ref = self.h, self.reference
        phi_h, g_h, phi_v, g_v = self.ref_disc
        return int(burst.fly_burst(
            n, h.fns, h.fdm, h.measured, h.commands, h.wind, k0, self.dt, self.wind, self.raw,
            self.m, self.m_prev, self.vfilt, self.st, self.save, self.prm, self.out,
            lateral_vec, self.lat, self.td, self.counters, self.env, self.rec,
            log_every, self.rows, self.pend, self.diag_idx, self.rc,
            self.law, ref.state, ref.sched_h, ref.sched_v, phi_h, g_h, phi_v, g_v,
            self.nav.vec, self.score.vec, self.ss, self.faults, self.fr, self.est,
            self.mest, self.nz, fence_vec, batt_vec))

    def store(self, fl: Flight, k0: int, done: int) -> None:
        """The arrays back into the flight's objects after ``done`` (≥ 1) ticks flown, as
        :meth:`Flight.step` would have left them."""
        sim, plant, dt = fl.sim, fl.plant, self.dt
        k_end = k0 + done
        sim.k = k_end
        plant.raw_current = True
        sim.state = Measurement(*self.m.tolist())
        if self.scheme is not None:
            lon, fl.diag = self.scheme.last_output()
        else:
            law = self.tecs
            assert law is not None
            lon = law.last = Command(float(self.out[burst.O_DE]), float(self.out[burst.O_DT]))
            fl.diag = law.diagnostics()
        a, r = float(self.lat[2]), float(self.lat[3])
        fl.autopilot._last_lateral = (a, r)
        fl.command = Command(lon.elevator_rad, lon.throttle, a, r)
        # (the chain's td and the reference's state were advanced in place)
        sim.truth_derivs.advanced(fl.reference.previous())
        fl.ref = fl.reference.advanced()
        fl.metrics.add_block(self.rec[:done])
        fl._framed = fl._framed or bool(len(self.ss))
        # what navigation flew on at the last tick: the truth, or the estimate
        prev = Measurement(*(self.mest if len(self.ss) or len(self.nz)
                             else self.m_prev).tolist())
        n_m, e_m = sim.position_ne(prev)
        if math.isfinite(n_m + e_m + prev.h_m):  # (Navigator.update keeps its last good ones)
            fl.navigator.advanced((k_end - 1) * dt, n_m, e_m, prev.h_m, prev.vn_mps,
                                  prev.ve_mps)
        fl.nav_out = fl.navigator.last
