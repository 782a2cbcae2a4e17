"""The JSBSim plant adapter: the only module that imports ``jsbsim``.

It loads ``aircraft/flywing`` quietly, sets initial conditions from SI values,
takes commands in radians and [0, 1], applies wind and actuator faults, steps
JSBSim by whole fixed steps (lockstep: nothing advances unless :meth:`step`
is called) and hands back one :class:`~autopilot.core.messages.Measurement` in SI
units, with the disturbance/fault :class:`~autopilot.core.messages.Truth` apart.

Default step: 1 ms.  The paper's observers need about a millisecond or less
(docs/model.md#op-discretisation), the throttle lag has ωn·dt = 0.02 at ωn = 20 rad/s, and the
fastest longitudinal mode of the airframe (short period, ~10 rad/s) is
resolved a hundred times over; JSBSim costs a few µs per step at this size.

World: ``aircraft/flywing/flywing-planet.xml``, a non-rotating spherical Earth
with g = 9.81 m/s² at sea level and no J2, so JSBSim's equations of motion
carry no Coriolis or centrifugal terms that the paper's eq. 1 lacks.

Air density: JSBSim's standard atmosphere is shifted by a temperature offset
so that sea-level density equals the paper's ρ = 1.2682 kg/m³; density then
falls with altitude as a real atmosphere's does (−1.2 % at 120 m).  The
density is reported in every measurement, as air data would, and the
controller and the reference ODE use it.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import jsbsim
import numpy as np
from numpy.typing import NDArray

from autopilot.core.messages import Command, Measurement, Truth
from autopilot.core.units import FT_TO_M, M_TO_FT, SLUGFT3_TO_KGM3
from autopilot.model.params import AircraftParams
from autopilot.tick.plant_terms import M_SIZE, RAW_ORDER, RAW_SIZE, measure_raw, vfilt_reset
from autopilot.tick.wind import wind_vector
from autopilot.world import properties as P  # noqa: N812 - short catalogue alias

AIRCRAFT = "flywing"
DEFAULT_DT_S = 0.001
#: Non-rotating sphere with surface gravity 9.81 m/s² (the paper's flat-Earth world).
PLANET_FILE = "flywing-planet.xml"


def find_root_dir() -> Path:
    """JSBSim root holding ``aircraft/flywing``: the installed package data, else the repo."""
    here = Path(__file__).resolve().parent.parent  # autopilot/
    for cand in (here / "_data", here.parent):
        if (cand / "aircraft" / AIRCRAFT / f"{AIRCRAFT}.xml").is_file():
            return cand
    raise FileNotFoundError(
        f"cannot find aircraft/{AIRCRAFT}/{AIRCRAFT}.xml under {here / '_data'} or {here.parent}"
    )


def aircraft_root(root: Path, mass_kg: float, iyy_kgm2: float
                  ) -> tempfile.TemporaryDirectory[str]:
    """A JSBSim root (a temporary directory, removed with the returned object) holding a copy
    of ``root``'s aircraft with its empty mass (kg) and pitch inertia (kg·m²) replaced.

    JSBSim reads mass and inertia only from the aircraft file (no property writes them), so
    a plant whose parameters differ there flies a copy; every other number is the file's.
    """
    tmp = tempfile.TemporaryDirectory(prefix="flywing-aircraft-")
    dst = Path(tmp.name) / "aircraft" / AIRCRAFT
    shutil.copytree(root / "aircraft" / AIRCRAFT, dst)
    xml = dst / f"{AIRCRAFT}.xml"
    text = xml.read_text(encoding="utf-8")
    for tag, value in (("emptywt", mass_kg), ("iyy", iyy_kgm2)):
        text, n = re.subn(rf'(<{tag} unit="KG(?:\*M2)?">)[^<]*(</{tag}>)',
                          rf"\g<1> {float(value)!r} \g<2>", text)
        if n != 1:
            tmp.cleanup()
            raise RuntimeError(f"{xml}: expected one <{tag}> in SI units, found {n}")
    xml.write_text(text, encoding="utf-8")
    return tmp


class PlantInputError(ValueError):
    """A command, wind or fault value the plant refuses (never passed to JSBSim)."""


def _finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise PlantInputError(f"{name} must be finite, got {value!r}")
    return v


def _in_range(name: str, value: float, lo: float, hi: float) -> float:
    v = _finite(name, value)
    if not lo <= v <= hi:
        raise PlantInputError(f"{name} must be in [{lo}, {hi}], got {v}")
    return v


@dataclass(frozen=True, slots=True)
class InitialState:
    """Initial condition in SI units (angles in rad); the paper's §5.1 by default."""

    h_m: float = 15.0
    v_mps: float = 25.0  # true airspeed
    gamma_rad: float = math.radians(5.0)  # air-relative flight-path angle
    alpha_rad: float = 0.0
    q_radps: float = 0.0
    throttle_pos: float = 0.4
    throttle_rate_ps: float = 0.0
    heading_rad: float = 0.0  # true heading, 0 = north
    lat_rad: float = math.radians(47.0)
    lon_rad: float = math.radians(8.0)
    terrain_m: float = 0.0  # terrain elevation, MSL

    def validate(self) -> InitialState:
        """Refuse non-finite or out-of-envelope values, naming the field."""
        _in_range("h_m", self.h_m, -100.0, 10000.0)
        _in_range("v_mps", self.v_mps, 5.0, 80.0)
        _in_range("gamma_rad", self.gamma_rad, -math.pi / 3, math.pi / 3)
        _in_range("alpha_rad", self.alpha_rad, -math.pi / 6, math.pi / 6)
        _in_range("q_radps", self.q_radps, -5.0, 5.0)
        _in_range("throttle_pos", self.throttle_pos, 0.0, 1.0)
        _in_range("throttle_rate_ps", self.throttle_rate_ps, -50.0, 50.0)
        _in_range("heading_rad", self.heading_rad, -2 * math.pi, 2 * math.pi)
        _in_range("lat_rad", self.lat_rad, -math.pi / 2, math.pi / 2)
        _in_range("lon_rad", self.lon_rad, -math.pi, math.pi)
        _in_range("terrain_m", self.terrain_m, -500.0, 9000.0)
        if self.h_m <= self.terrain_m:
            raise PlantInputError(f"h_m ({self.h_m}) must be above terrain_m ({self.terrain_m})")
        return self


class FlywingPlant:
    """JSBSim flying wing stepped in lockstep, in SI units.

    Parameters
    ----------
    params: the aircraft parameters; ``k_ind``, ``prop_area_m2``, ``zeta``,
        ``omega_n_radps``, ``cl_alpha``, ``cd0``, ``cm0``, ``cm_alpha``, ``cm_de`` and
        ``k_motor_mps`` are written to the model's properties, ``mass_kg`` and
        ``iyy_kgm2`` into a copy of the aircraft file when they differ from it (a
        mission's ``[aircraft]`` table: :func:`aircraft_root`); everything else must
        match the XML (checked by the test suite).
    dt_s: the fixed JSBSim step (s).
    root_dir: JSBSim root directory (default: :func:`find_root_dir`).
    verbose: let JSBSim print to the console.
    """

    def __init__(
        self,
        params: AircraftParams | None = None,
        dt_s: float = DEFAULT_DT_S,
        root_dir: str | os.PathLike[str] | None = None,
        verbose: bool = False,
    ) -> None:
        self.params = params or AircraftParams()
        dt = _finite("dt_s", dt_s)
        if not 1e-5 <= dt <= 0.02:
            raise PlantInputError(f"dt_s must be in [1e-5, 0.02] s, got {dt}")
        self.dt_s = dt
        if not verbose:
            jsbsim.FGJSBBase().debug_lvl = 0
        self._root = Path(root_dir) if root_dir is not None else find_root_dir()
        #: A copy of the aircraft with this plant's mass and Iyy (None: the file's own).
        self._copy: tempfile.TemporaryDirectory[str] | None = None
        xml = AircraftParams()
        if (self.params.mass_kg, self.params.iyy_kgm2) != (xml.mass_kg, xml.iyy_kgm2):
            self._copy = aircraft_root(self._root, self.params.mass_kg, self.params.iyy_kgm2)
            self._root = Path(self._copy.name)
        self._verbose = verbose
        self._load()
        self._set_azimuth(0.0)
        self._home = (0.0, 0.0, 0.0)
        self._initialised = False
        #: The V̇ filter's state (autopilot.tick.plant_terms.VFILT_SIZE), the raw reads of
        #: the last measure() and the measurement it made (M_FIELDS): arrays a burst flies on
        #: in place.
        self.vfilt = vfilt_reset()
        self.raw = np.zeros(RAW_SIZE)
        self.m_vec = np.zeros(M_SIZE)

    def _load(self) -> None:
        """A new JSBSim instance with the planet and the aircraft (about 2 ms)."""
        root = self._root
        self._fdm = jsbsim.FGFDMExec(str(root), None)
        if not self._verbose:
            self._fdm.set_debug_level(0)
        planet = root / "aircraft" / AIRCRAFT / PLANET_FILE
        if not self._fdm.load_planet(str(planet), False):
            raise RuntimeError(f"JSBSim could not load the planet {planet}")
        # dt before the model: JSBSim's FCS components (the servo actuators' lag and rate
        # limit) take the frame time when they are built
        self._fdm.set_dt(self.dt_s)
        if not self._fdm.load_model(AIRCRAFT):
            raise RuntimeError(f"JSBSim could not load {AIRCRAFT} from {root}")
        self._fdm.set_dt(self.dt_s)
        pm = self._fdm.get_property_manager()
        self._node: dict[str, Any] = {}
        for p in _ALL_PROPS:
            node = pm.get_node(p.name, True)
            if node is None:
                raise RuntimeError(f"JSBSim has no property {p.name} ({p.unit})")
            self._node[p.name] = node
        # Bound getters for the per-tick measurement, in the order measure() reads them:
        # one C call per value, no dictionary look-up or property name on the hot path.
        self._meas_getters = tuple(self._node[p.name].get_double_value for p in MEASURED)
        self._truth_getters = tuple(self._node[p.name].get_double_value for p in _TRUTH)
        self._eff_getters = tuple(self._node[p.name].get_double_value for p in
                                  (P.ELEVATOR_EFF, P.THROTTLE_EFF))
        self._sf_getters = tuple(self._node[p.name].get_double_value for p in _SPECIFIC_FORCE)
        #: Whether ``raw`` holds what measure() read with no JSBSim frame run since.
        #: truth() and specific_force() take what they share with it from there: those
        #: properties change only in run(), so a second read would return the same floats.
        self.raw_current = False
        self._cmd_setters = tuple(self._node[p.name].set_double_value for p in
                                  (P.ELEVATOR_CMD, P.THROTTLE_CMD, P.AILERON_CMD, P.RUDDER_CMD))
        self._wind_setters = tuple(self._node[p.name].set_double_value for p in
                                   (P.WIND_N, P.WIND_E, P.WIND_D))

    # -- small helpers --------------------------------------------------------
    def _get(self, p: P.Prop) -> float:
        return float(self._node[p.name].get_double_value())

    def _set(self, p: P.Prop, value: float) -> None:
        self._node[p.name].set_double_value(float(value))

    def _apply_params(self) -> None:
        p = self.params
        self._set(P.INDUCED_DRAG_K, p.k_ind)
        self._set(P.PROP_AREA, p.prop_area_m2)
        self._set(P.LAG_ZETA, p.zeta)
        self._set(P.LAG_WN, p.omega_n_radps)
        self._set(P.CL_ALPHA, p.cl_alpha)
        self._set(P.CD0, p.cd0)
        self._set(P.CM0, p.cm0)
        self._set(P.CM_ALPHA, p.cm_alpha)
        self._set(P.CM_DE, p.cm_de)
        self._set(P.K_MOTOR, p.k_motor_mps)

    def _match_sea_level_density(self) -> None:
        """Temperature offset that makes JSBSim's sea-level density the paper's ρ."""
        # ρ = P/(R T): with sea-level pressure unchanged, T_sl' = T_sl · ρ_std/ρ_target.
        self._set(P.DELTA_T, 0.0)
        self._fdm["ic/h-sl-ft"] = 0.0
        self._fdm.run_ic()
        rho_std = self._get(P.RHO) * SLUGFT3_TO_KGM3
        t_sl_r = float(self._fdm["atmosphere/T-sl-R"])
        self._set(P.DELTA_T, t_sl_r * (rho_std / self.params.rho_kgm3 - 1.0))

    # -- public API -------------------------------------------------------------
    @property
    def sim_time_s(self) -> float:
        """Simulated time since the last reset (s)."""
        return self._get(P.SIM_TIME)

    def reset(
        self,
        ic: InitialState | None = None,
        headwind_mps: float = 0.0,
        wind_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0),
        cmd: Command | None = None,
    ) -> Measurement:
        """Put the aircraft at ``ic`` (SI), healthy actuators, already flying in the given
        steady wind (``ic.v_mps`` is airspeed) with ``cmd`` applied (default: δe = 0,
        δt = ``ic.throttle_pos``); return the measurement at t = 0.

        A second reset loads a new JSBSim instance (JSBSim keeps its multistep
        integrators' history across ``run_ic``), so a reset plant flies bit for bit
        like a new one.  In a steady horizontal wind the flight is the calm-air one
        to 1e-7 m/s; a vertical wind leaves a ~2 mm/s offset per m/s in the first
        step (JSBSim's IC takes no vertical wind when it primes its integrators).
        """
        ic = (ic or InitialState()).validate()
        if self._initialised:
            self._load()
            self._initialised = False
        self._apply_params()
        self._match_sea_level_density()
        # The IC is given as attitude + body-axis *ground* velocity, computed here from
        # the air-relative state and the wind: JSBSim's own IC wind setters depend on
        # the previous IC and ignore vertical wind, so they are not used.
        self._set_azimuth(ic.heading_rad)
        wn, we, wd = self._wind_ned(headwind_mps, wind_ned_mps)
        theta, psi, gam, v = ic.gamma_rad + ic.alpha_rad, ic.heading_rad, ic.gamma_rad, ic.v_mps
        gn = v * math.cos(gam) * math.cos(psi) + wn  # ground velocity, NED
        ge = v * math.cos(gam) * math.sin(psi) + we
        gd = -v * math.sin(gam) + wd
        ct, st, cp, sp = math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
        x1, y1 = cp * gn + sp * ge, -sp * gn + cp * ge  # NED → body for φ = 0: Ry(θ)·Rz(ψ)
        u, w = ct * x1 - st * gd, st * x1 + ct * gd
        for prop, val in (
            (P.IC_TERRAIN, ic.terrain_m * M_TO_FT),
            (P.IC_LAT, ic.lat_rad),
            (P.IC_LON, ic.lon_rad),
            (P.IC_H_SL, ic.h_m * M_TO_FT),
            (P.IC_PHI, 0.0),
            (P.IC_THETA, theta),
            (P.IC_PSI, psi),
            (P.IC_U, u * M_TO_FT),
            (P.IC_V, y1 * M_TO_FT),
            (P.IC_W, w * M_TO_FT),
            (P.IC_P, 0.0),
            (P.IC_Q, ic.q_radps),
            (P.IC_R, 0.0),
        ):
            self._set(prop, val)
        for prop, val in (
            (P.TURB_TYPE, 0.0),
            (P.ELEVATOR_EFF, 1.0), (P.THROTTLE_EFF, 1.0),
            (P.THROTTLE_POS, ic.throttle_pos), (P.THROTTLE_RATE, ic.throttle_rate_ps),
        ):
            self._set(prop, val)
        self.set_command(cmd or Command(elevator_rad=0.0, throttle=ic.throttle_pos))
        # run_ic copies the IC's horizontal wind into the atmosphere and primes the
        # integrators with the forces it finds: give it the true horizontal wind so that
        # the first steps are not started from calm-air accelerations.
        self._fdm["ic/vw-mag-fps"] = math.hypot(wn, we) * M_TO_FT
        self._fdm["ic/vw-dir-deg"] = math.degrees(math.atan2(we, wn))
        if not self._fdm.run_ic():
            raise RuntimeError("JSBSim refused the initial condition")
        self.set_wind(headwind_mps, ic.heading_rad, wind_ned_mps)
        # One frame without integration so that airspeed, α, β and the forces see the wind.
        self._fdm.suspend_integration()
        self._fdm.run()
        self._fdm.resume_integration()
        # run_ic and that frame evaluate the FCS with dt = 0; restore the throttle states.
        self._set(P.THROTTLE_POS, ic.throttle_pos)
        self._set(P.THROTTLE_RATE, ic.throttle_rate_ps)
        self._home = (ic.lat_rad, ic.lon_rad, ic.terrain_m)
        self._initialised = True
        self.vfilt[:] = vfilt_reset()
        return self.measure()

    @property
    def home(self) -> tuple[float, float, float]:
        """(lat rad, lon rad, alt MSL m) of the home point (terrain under the start)."""
        return self._home

    def set_command(self, cmd: Command) -> None:
        """Write actuator commands (refused if not finite; travel is clipped by the model)."""
        vals = (cmd.elevator_rad, cmd.throttle, cmd.aileron_rad, cmd.rudder_rad)
        if not math.isfinite(sum(vals)):  # one check decides in the common case
            for name, v in zip(("elevator_rad", "throttle", "aileron_rad", "rudder_rad"), vals,
                               strict=True):
                _finite(name, v)
            raise PlantInputError(f"commands too large: {vals}")
        se, st, sa, sr = self._cmd_setters
        se(float(vals[0]))
        st(float(vals[1]))
        sa(float(vals[2]))
        sr(float(vals[3]))

    def set_faults(self, elevator_eff: float = 1.0, throttle_eff: float = 1.0) -> None:
        """Remaining actuator effectiveness in [0, 1] (1 = healthy, 0.8 = the paper's 20 % loss)."""
        self._set(P.ELEVATOR_EFF, _in_range("elevator_eff", elevator_eff, 0.0, 1.0))
        self._set(P.THROTTLE_EFF, _in_range("throttle_eff", throttle_eff, 0.0, 1.0))

    def set_wind(
        self,
        headwind_mps: float = 0.0,
        azimuth_rad: float | None = None,
        ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        """Steady wind: an along-path headwind plus an extra 3-D vector (towards N, E, D).

        ``headwind_mps`` > 0 blows against an aircraft flying towards ``azimuth_rad``
        (default: the initial heading), so airspeed = ground speed + headwind, as
        the paper's ``V = V_n + d_w``.
        """
        if azimuth_rad is not None:
            self._set_azimuth(_finite("azimuth_rad", azimuth_rad))
        wn, we, wd = self._wind_ned(headwind_mps, ned_mps)
        sn, se, sd = self._wind_setters
        sn(wn * M_TO_FT)
        se(we * M_TO_FT)
        sd(wd * M_TO_FT)

    @property
    def azimuth_cs(self) -> tuple[float, float]:
        """(cos, sin) of the azimuth a headwind blows against."""
        return self._az_cos, self._az_sin

    def _set_azimuth(self, azimuth_rad: float) -> None:
        """The direction a headwind is taken against (rad), with its cosine and sine."""
        self._wind_azimuth_rad = azimuth_rad
        self._az_cos, self._az_sin = math.cos(azimuth_rad), math.sin(azimuth_rad)

    def _wind_ned(
        self, headwind_mps: float, ned_mps: tuple[float, float, float]
    ) -> tuple[float, float, float]:
        """Validated wind vector (towards N, E, D; m/s) from a headwind and an extra vector."""
        if len(ned_mps) != 3:
            raise PlantInputError(f"ned_mps must have 3 components, got {len(ned_mps)}")
        w = headwind_mps
        e = ned_mps
        # one comparison chain decides the common case; the slow path names the culprit
        if not (-60.0 <= w <= 60.0 and -60.0 <= e[0] <= 60.0 and -60.0 <= e[1] <= 60.0
                and -60.0 <= e[2] <= 60.0):
            _in_range("headwind_mps", headwind_mps, -60.0, 60.0)
            for i, v in enumerate(ned_mps):
                _in_range(f"ned_mps[{i}]", v, -60.0, 60.0)
        return wind_vector(float(w), float(e[0]), float(e[1]), float(e[2]), self._az_cos,
                           self._az_sin)

    def set_turbulence(
        self, severity: int = 0, wind_at_6m_mps: float = 0.0, seed: int | None = None
    ) -> None:
        """JSBSim's Milspec (Dryden) turbulence: severity 0 (off) … 7, wind at 20 ft (m/s).

        ``seed`` (≥ 0) seeds JSBSim's own random generator, so a mission's seed
        fixes its gusts too.
        """
        if severity not in range(8):
            raise PlantInputError(f"turbulence severity must be an integer 0..7, got {severity!r}")
        if seed is not None:
            if seed < 0:
                raise PlantInputError(f"turbulence seed must be ≥ 0, got {seed}")
            # JSBSim treats seeds 0 and 1 alike; shift so every mission seed differs
            self._fdm["simulation/randomseed"] = float(seed + 2)
        w20 = _in_range("wind_at_6m_mps", wind_at_6m_mps, 0.0, 40.0)
        self._set(P.TURB_TYPE, 3.0 if severity > 0 else 0.0)
        self._set(P.TURB_SEVERITY, float(severity))
        self._set(P.TURB_W20, w20 * M_TO_FT)

    def step(self, cmd: Command | None = None, n_steps: int = 1) -> Measurement:
        """Apply ``cmd`` (if given) and advance JSBSim by ``n_steps`` fixed steps."""
        if not self._initialised:
            raise RuntimeError("call reset() before step()")
        if cmd is not None:
            self.set_command(cmd)
        self.raw_current = False
        run = self._fdm.run
        for _ in range(n_steps):
            if not run():
                raise RuntimeError("JSBSim stopped (run() returned False)")
        return self.measure()

    def advance(self, n_steps: int = 1) -> None:
        """Advance by ``n_steps`` without building a measurement (hot loops, benchmarks)."""
        self.raw_current = False
        run = self._fdm.run
        for _ in range(n_steps):
            run()

    def measure(self) -> Measurement:
        """The autopilot's measurement at the current time, SI units: JSBSim's properties
        read into :attr:`raw` and turned into a measurement by
        :func:`autopilot.tick.plant_terms.measure_raw` (Ḧ from the specific force and gravity,
        V̇ with its wind share filtered; see there), the one a burst computes too."""
        self.raw[:] = [g() for g in self._meas_getters]
        self.raw_current = True
        measure_raw(self.raw, self.m_vec, self.vfilt)
        return Measurement(*self.m_vec.tolist())

    def set_servo_model(self, servo: bool) -> None:
        """Surfaces through the servo model (lag, rate limit, deadband) or ideal (the paper)."""
        self._fdm["fcs/flywing/servo-model"] = 1.0 if servo else 0.0

    def specific_force(self) -> tuple[float, float, float]:
        """The specific force at the pilot point, body axes (m/s²): what an accelerometer
        there reads (total non-gravitational force / mass; level flight: z ≈ −g)."""
        if self.raw_current:  # what measure() read, no frame since
            fx, fy, fz = self.raw[_I_FX:_I_FX + 3].tolist()
            return (fx * FT_TO_M, fy * FT_TO_M, fz * FT_TO_M)
        x, y, z = [g() * FT_TO_M for g in self._sf_getters]
        return (x, y, z)

    def effectiveness(self) -> tuple[float, float]:
        """(elevator, throttle) effectiveness now, as set_faults wrote them (at any time:
        read now, never kept)."""
        ge, gt = self._eff_getters
        return ge(), gt()

    def truth(self) -> Truth:
        """Wind, faults and local gravity (for logging and tests only)."""
        if self.raw_current:  # the wind, ψ and gravity as measure() read them, no frame since
            raw = self.raw
            wn, we, wd, psi, grav = (float(raw[_I_WN]), float(raw[_I_WN + 1]),
                                     float(raw[_I_WN + 2]), float(raw[_I_PSI]),
                                     float(raw[_I_GRAV]))
        else:
            wn, we, wd, psi, grav = [g() for g in self._truth_getters]
        e_eff, t_eff = self.effectiveness()
        wn, we, wd = wn * FT_TO_M, we * FT_TO_M, wd * FT_TO_M
        # positional, in Truth's field order: one is built for every logged row
        return Truth(wn, we, wd, -(wn * math.cos(psi) + we * math.sin(psi)), e_eff, t_eff,
                     grav * FT_TO_M)

    def state_vector(self, m: Measurement | None = None) -> NDArray[np.float64]:
        """The paper's state [H, V, γ, α, q, δT, δ̇T] (SI) at the current time."""
        m = m or self.measure()
        return np.array(
            [m.h_m, m.v_mps, m.gamma_rad, m.alpha_rad, m.q_radps, m.throttle_pos,
             m.throttle_rate_ps]
        )

    def property(self, name: str) -> float:
        """Raw JSBSim property value (JSBSim units; for tests and diagnostics)."""
        return float(self._fdm[name])

    def with_params(self, **changes: float) -> AircraftParams:
        """A copy of this plant's parameters with changes (convenience for tests)."""
        return replace(self.params, **changes)


_ALL_PROPS = [v for v in vars(P).values() if isinstance(v, P.Prop)]
#: What measure() reads, in the order autopilot.tick.plant_terms.measure_raw takes it.
MEASURED = tuple(getattr(P, name) for name in RAW_ORDER)
#: What truth() reads when measure()'s values are stale, in its order.
_TRUTH = (P.TOTAL_WIND_N, P.TOTAL_WIND_E, P.TOTAL_WIND_D, P.PSI, P.GRAVITY)
_SPECIFIC_FORCE = (P.ACC_PILOT_X, P.ACC_PILOT_Y, P.ACC_PILOT_Z)
#: Where truth() and specific_force() find their values in a measure()'s reads.
_I_WN, _I_PSI, _I_GRAV = (MEASURED.index(P.TOTAL_WIND_N), MEASURED.index(P.PSI),
                          MEASURED.index(P.GRAVITY))
_I_FX = MEASURED.index(P.ACC_PILOT_X)
if (MEASURED[_I_WN:_I_WN + 3] != _TRUTH[:3]
        or MEASURED[_I_FX:_I_FX + 3] != _SPECIFIC_FORCE):
    raise RuntimeError("MEASURED: the wind and the specific force must be read in order")
