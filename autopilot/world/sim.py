"""The simulated world of one flight: the JSBSim plant, the mission's scenario, the sensors,
the truth, and the envelope past which the flight counts as diverged.

The autopilot never sees this object: it receives :meth:`Simulation.sense`'s
measurement, and its commands come back through :meth:`Simulation.step`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from autopilot.core.messages import Command, LongitudinalReference, Measurement
from autopilot.model.params import AircraftParams
from autopilot.tick.plant_terms import TV_SIZE, truth_reset, truth_update, truth_values
from autopilot.tick.row import position_ne
from autopilot.world.envelope import Envelope
from autopilot.world.plant import FlywingPlant, InitialState
from autopilot.world.scenario import EventFn, Fault, Scenario, WindTerm
from autopilot.world.sensors.base import Noise, SensorModel, Sensors, sensor_model_for
from autopilot.world.sensors.presets import SensorSpec, spec_for
from autopilot.world.sensors.suite import SensorFault, SensorFrame, SensorSuite


def initial_state(ini: Mapping[str, float]) -> InitialState:
    """A mission's [initial] table (h_m, v_mps, gamma_deg, alpha_deg, q_radps, throttle_pos,
    throttle_rate_ps, heading_deg, and home's lat_deg, lon_deg) as a plant initial state
    (paper §5.1 where absent; home 47° N 8° E)."""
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
        lat_rad=math.radians(ini["lat_deg"]) if "lat_deg" in ini else base.lat_rad,
        lon_rad=math.radians(ini["lon_deg"]) if "lon_deg" in ini else base.lon_rad,
    )


@dataclass(frozen=True, slots=True)
class WorldSpec:
    """What the world of one flight is made of: the control period (s), the seed of its
    sensor noise and turbulence, the plant's initial state, the wind terms, the actuator
    faults, the additive noise and the sensor suite (a mission's parts: ``Mission.world()``)."""

    dt_s: float
    seed: int
    initial: InitialState = field(default_factory=InitialState)
    wind: tuple[WindTerm, ...] = ()
    faults: tuple[Fault, ...] = ()
    noise: Noise = field(default_factory=Noise)
    sensors: Sensors = field(default_factory=Sensors)


class TruthDerivatives:
    """True ė_h … e_h⁽³⁾, ė_v, ë_v and the lumped disturbances D_h, D_v, tick by tick.

    Backward differences of the true Ḣ (−v_down) and V at the control rate
    (each difference lags half a tick), minus the reference's derivatives;
    D = e⁽ⁿ⁾ − (f − ref⁽ⁿ⁾ + g·u), with the known input the observers were
    given one tick earlier (where the differences are centred).  For plots
    and tests against D̂; the controller never sees them.
    """

    def __init__(self, dt_s: float) -> None:
        #: The chain's state (autopilot.tick.plant_terms.TD_SIZE): a burst advances it in place.
        self.td = truth_reset(dt_s)
        # the reference of the last update; the values are computed when first read (most
        # ticks of a flight logged at 100 Hz never read them, and the chain must still advance)
        self._ref: LongitudinalReference | None = None
        self._out = np.zeros(TV_SIZE)
        self._values: tuple[float, ...] | None = (0.0,) * 7

    @property
    def values(self) -> tuple[float, ...]:
        """(ė_h, ë_h, e_h⁽³⁾, ė_v, ë_v, D_h, D_v) of the last update."""
        vals = self._values
        if vals is None:
            ref = self._ref
            assert ref is not None
            truth_values(self.td, ref.h_dot_mps, ref.h_ddot_mps2, ref.h_dddot_mps3,
                         ref.h_d4_mps4, ref.v_dot_mps2, ref.v_ddot_mps3, ref.v_d3_mps4,
                         self._out)
            vals = self._values = tuple(self._out.tolist())
        return vals

    def update(self, m: Measurement, ref: LongitudinalReference,
               known_now: tuple[float, float]) -> None:
        """Add the true state of one tick, its reference, and the known input (u_h, u_v)
        the controller computed this tick."""
        # Ḣ is the inertial climb rate (vertical wind moves γ_air)
        truth_update(self.td, -m.vd_mps, m.v_mps, known_now[0], known_now[1])
        self.advanced(ref)

    def advanced(self, ref: LongitudinalReference) -> None:
        """The chain was advanced (by :meth:`update`, or by a burst in place); ``ref`` is the
        reference of its last tick."""
        self._ref = ref
        self._values = None


class Simulation:
    """Plant + scenario + sensors + truth for one flight, stepped in lockstep.

    sensors: the sensor model (default: the mission's, :func:`sensor_model_for`)
    seed: seeds the sensor noise and JSBSim's turbulence (default: the mission's).
    """

    def __init__(self, world: WorldSpec, params: AircraftParams, seed: int | None = None,
                 sensors: SensorModel | None = None, envelope: Envelope | None = None,
                 event: EventFn | None = None) -> None:
        self.world = world
        self.params = params
        self.dt_s = world.dt_s
        self.seed = world.seed if seed is None else seed
        self.sensors: SensorModel = sensors or sensor_model_for(world.noise, self.seed)
        #: The realistic sensor suite (None: ``sensors`` gives the measurement directly).
        self.suite: SensorSuite | None = None
        self.sensor_spec: SensorSpec | None = None
        if sensors is None and world.sensors.preset != "ideal":
            self.sensor_spec = spec_for(world.sensors.preset, dict(world.sensors.overrides))
            self.suite = SensorSuite(self.sensor_spec, self.dt_s, self.seed,
                                     world.sensors.faults)
        self._sensor_faults = list(world.sensors.faults)
        #: How many actuator and sensor faults the mission itself schedules (the rest: live).
        self._mission_faults = (len(world.faults), len(world.sensors.faults))
        self._mission_wind = len(world.wind)
        self.envelope = envelope or Envelope()
        self.ic = world.initial
        #: The envelope's limits over this flight's terrain, as its compiled test reads them.
        self.env_vec = self.envelope.vector(self.ic.terrain_m)
        self.scenario = Scenario(world.wind, world.faults)
        self._event: EventFn = event or (lambda _text, _level: None)
        self.plant = FlywingPlant(params, dt_s=self.dt_s)
        #: The true state at the current tick.
        self.state: Measurement = self.plant.reset(
            self.ic, headwind_mps=self.scenario.headwind(0.0),
            wind_ned_mps=self.scenario.wind_ned(0.0))
        self.scenario.start(self.plant, self.seed)
        self.truth_derivs = TruthDerivatives(self.dt_s)
        self.k = 0
        # position_ne's last answer, for the measurement object it was computed from
        self._pos_of: Measurement | None = None
        self._pos = (0.0, 0.0)
        self._pos_home: tuple[float, float, float] | None = None
        self._cos_lat0 = 1.0

    @property
    def t_s(self) -> float:
        """Simulated time of the current tick (s)."""
        return self.k * self.dt_s

    def apply_scenario(self) -> None:
        """Write the scenario's wind and faults at the current time to the plant."""
        t = self.k * self.dt_s
        self.scenario.apply(t, self.plant, self._event)
        while self._sensor_faults and self._sensor_faults[0].at_s <= t:
            self._event(f"sensor fault: {self._sensor_faults.pop(0).label()}", "warn")

    def inject(self, fault: Fault | SensorFault) -> None:
        """A fault from now on, as a mission's [[fault]] or [[sensor_fault]] at this tick would
        be (applied and announced from the next tick; ``fault.at_s`` is replaced by now).
        Raises ValueError for a sensor fault on a flight without a realistic sensor suite."""
        self.check_injectable(fault)
        t = self.k * self.dt_s
        if isinstance(fault, Fault):
            self.scenario.add_fault(replace(fault, at_s=t))
            return
        assert self.suite is not None  # (check_injectable)
        fault = replace(fault, at_s=t)
        self.suite.add_fault(fault)
        self._sensor_faults.append(fault)
        self._sensor_faults.sort(key=lambda f: f.at_s)

    def inject_wind(self, term: WindTerm) -> None:
        """A wind step or a turbulence from now on, as a mission's [[wind]] table at this tick
        would be (``term.at_s`` replaced by now; applied and announced from the next tick)."""
        self.scenario.add_wind(replace(term, at_s=self.k * self.dt_s))

    @property
    def injected_wind(self) -> list[WindTerm]:
        """The wind terms injected so far, in time order, as a mission file would hold them."""
        return sorted(self.scenario.wind[self._mission_wind:], key=lambda w: w.at_s)

    def check_injectable(self, fault: Fault | SensorFault) -> None:
        """ValueError when ``fault`` cannot be injected into this flight (a sensor fault on
        ideal sensors)."""
        if isinstance(fault, SensorFault) and self.suite is None:
            raise ValueError("this flight's sensors are ideal (no [sensors] preset): there is no "
                             f"sensor to fail ({fault.kind})")

    @property
    def injected(self) -> list[Fault | SensorFault]:
        """The faults injected so far, in time order, as a mission file would schedule them
        (a sensor fault with its duration once it has ended): those the scenario and the
        suite hold beyond the mission's own."""
        n_faults, n_sensor = self._mission_faults
        live: list[Fault | SensorFault] = [*self.scenario.faults[n_faults:]]
        if self.suite is not None:
            live += self.suite.faults[n_sensor:]
        return sorted(live, key=lambda f: f.at_s)

    def sensor_fault_active(self, kind: str) -> bool:
        """A sensor fault of ``kind`` acts now (never on ideal sensors)."""
        return self.active_sensor_fault(kind) is not None

    def active_sensor_fault(self, kind: str) -> SensorFault | None:
        """The latest sensor fault of ``kind`` acting now (None: none, or ideal sensors)."""
        return None if self.suite is None else self.suite.acting(kind, self.k * self.dt_s)

    def end_sensor_faults(self, kind: str) -> int:
        """End the active sensor faults of ``kind`` now; how many there were (0 without a
        realistic suite)."""
        return 0 if self.suite is None else self.suite.end_faults(kind, self.k * self.dt_s)

    @property
    def next_sensor_fault_s(self) -> float:
        """When the next sensor fault starts (s; inf: none left to announce)."""
        return self._sensor_faults[0].at_s if self._sensor_faults else math.inf

    def sense_frame(self) -> SensorFrame:
        """The realistic sensors' readings now (only with a realistic preset)."""
        assert self.suite is not None
        self.sense_frame_vec()
        return self.suite.frame()

    def sense_frame_vec(self) -> NDArray[np.float64]:
        """The realistic sensors' readings now as the suite's frame vector
        (autopilot.tick.sensors.FRAME; only with a realistic preset)."""
        suite = self.suite
        assert suite is not None
        suite.tick(self.plant.m_vec, *self.plant.specific_force())
        return suite.frame_vec

    def sense(self) -> Measurement:
        """What the autopilot measures now (the sensor model applied to the true state)."""
        return self.sensors.measure(self.state)

    def step(self, cmd: Command) -> Measurement:
        """Hold ``cmd`` over one control tick; the true state at the new tick."""
        self.state = self.plant.step(cmd)
        self.k += 1
        return self.state

    def violation(self) -> str | None:
        """None while the true state is inside the envelope, else the cause in words."""
        # the plant's measurement vector is the state's (both are its last measure())
        return self.envelope.violation_of(self.plant.m_vec, self.env_vec)

    @property
    def home_lat_lon_cos(self) -> tuple[float, float, float]:
        """Home's latitude and longitude (rad) and the cosine of its latitude."""
        home = self.plant.home
        if home is not self._pos_home:
            self._pos_home, self._cos_lat0 = home, math.cos(home[0])
        return home[0], home[1], self._cos_lat0

    def position_ne(self, m: Measurement) -> tuple[float, float]:
        """Position north and east of home (m), flat-earth about home on the planet's sphere.

        The last answer is kept: a logged row and the next tick's navigation ask for the
        same (ideal) measurement's position.
        """
        if m is self._pos_of:
            return self._pos
        lat0, lon0, cos0 = self.home_lat_lon_cos
        pos = self._pos = position_ne(m.lat_rad, m.lon_rad, lat0, lon0, cos0)
        self._pos_of = m
        return pos
