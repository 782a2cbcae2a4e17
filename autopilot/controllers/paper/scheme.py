"""The paper's four schemes — an observer and a law each — behind one controller interface.

``ccntsm-hsmo`` (the paper's), ``ccntsm-eso``, ``cndi-hsmo``, ``cndi-eso``.
One tick: measurement → error dynamics (f1, f2, G at the measured state and
air density) → the observers' estimates for this tick → law → actuator
limits → command; then the observers advance with this tick's measurement and
the known input f + G·u of the command actually applied over the next tick.

Two configurations (docs/model.md#configurations), every difference named in
:class:`SchemeConfig` and switchable one by one:

``paper-exact``
    The paper's equations and gains, nothing added: L_oh = 50, L_ov = 150,
    plain G⁻¹, no anti-windup or |u_n| bound, no controller-side limits (the
    airframe's own travel limits still act in the plant).
``default`` (flywing)
    * observer gains sized from the disturbance rates the faults produce
      (``L_oh`` = 2000, ``L_ov`` = 10000; the paper's Assumption 1 needs
      L ≥ |Ḋ|, and a 20 % throttle step moves D_v by ~3e3 m/s³ at once);
    * a damped inverse of G when the scaled det G is small (δT → 0);
    * actuator limits in the controller (δe within its travel, δt in
      [throttle_min, 1], throttle_min = 0.05 keeps δT, hence det G, off zero)
      with conditional integration and a bound on the u_n integrators.

Never NaN: a non-finite measurement holds the last good command and raises
``bad_measurement``; the observers are not fed that tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from autopilot.controllers.paper.ccntsm import (
    FLYWING_CCNTSM,
    PAPER_EXACT_CCNTSM,
    CcntsmConfig,
    ccntsm_params,
)
from autopilot.controllers.paper.cndi import cndi_params
from autopilot.controllers.paper.eso import ESO_ALT_PAPER, ESO_VEL_PAPER, EsoParams, eso_block
from autopilot.controllers.paper.gains import (
    FLYWING_GUARD,
    PAPER_CCNTSM_GAINS,
    PAPER_CNDI_GAINS,
    PAPER_EXACT_GUARD,
    CcntsmGains,
    CndiGains,
    InversionGuard,
)
from autopilot.controllers.paper.hsmo import HSMO_ALT_PAPER, HSMO_VEL_PAPER, HsmoParams, hsmo_block
from autopilot.core.messages import Command, LongitudinalReference, Measurement
from autopilot.model.lie import error_dynamics, param_constants
from autopilot.model.lie_generated import PARAM_FIELDS
from autopilot.model.params import AircraftParams
from autopilot.tick import kernel
from autopilot.tick.kernel import scheme_tick

#: The paper's four schemes: name → (law, observer).  The controller registry
#: (:mod:`autopilot.controllers.paper.registry`) registers each under its name.
SCHEMES: dict[str, tuple[str, str]] = {
    "ccntsm-hsmo": ("ccntsm", "hsmo"),
    "ccntsm-eso": ("ccntsm", "eso"),
    "cndi-hsmo": ("cndi", "hsmo"),
    "cndi-eso": ("cndi", "eso"),
}


@dataclass(frozen=True, slots=True)
class SchemeConfig:
    """Every gain and engineering choice of a scheme (see the module docstring).

    elevator_limit_rad: controller-side δe travel (None: no limit in the controller).
    throttle_min, throttle_max: controller-side δt range (None: no limit).
    """

    label: str
    hsmo_h: HsmoParams
    hsmo_v: HsmoParams
    eso_h: EsoParams = ESO_ALT_PAPER
    eso_v: EsoParams = ESO_VEL_PAPER
    ccntsm_gains: CcntsmGains = PAPER_CCNTSM_GAINS
    ccntsm: CcntsmConfig = FLYWING_CCNTSM
    cndi_gains: CndiGains = PAPER_CNDI_GAINS
    cndi_guard: InversionGuard = FLYWING_GUARD
    elevator_limit_rad: float | None = math.radians(25.0)
    throttle_min: float | None = 0.05
    throttle_max: float | None = 1.0
    #: Derivatives of e_h taken from the measurement (0: the paper, the observer estimates
    #: all; 1: Ḣ; 2: Ḣ and Ḧ) — the altitude observer then has order 5 − measured_h.
    measured_h: int = 0
    #: Derivatives of e_v taken from the measurement (0 or 1: V̇); observer order 4 − it.
    measured_v: int = 0

    def __post_init__(self) -> None:
        if self.measured_h not in (0, 1, 2) or self.measured_v not in (0, 1):
            raise ValueError(f"measured_h must be 0, 1 or 2 and measured_v 0 or 1, got "
                             f"{self.measured_h}, {self.measured_v}")
        if self.elevator_limit_rad is not None and not 0.0 < self.elevator_limit_rad <= 1.0:
            raise ValueError(
                f"elevator_limit_rad must be in (0, 1] rad, got {self.elevator_limit_rad}"
            )
        lo = self.throttle_min if self.throttle_min is not None else 0.0
        hi = self.throttle_max if self.throttle_max is not None else 1.0
        if not 0.0 <= lo < hi <= 1.0:
            raise ValueError(f"need 0 ≤ throttle_min < throttle_max ≤ 1, got {lo}, {hi}")


def paper_exact_config() -> SchemeConfig:
    """The paper's equations and gains, nothing added."""
    return SchemeConfig(
        label="paper-exact",
        hsmo_h=HSMO_ALT_PAPER,
        hsmo_v=HSMO_VEL_PAPER,
        ccntsm=PAPER_EXACT_CCNTSM,
        cndi_guard=PAPER_EXACT_GUARD,
        elevator_limit_rad=None,
        throttle_min=None,
        throttle_max=None,
    )


def full_order_config() -> SchemeConfig:
    """flywing's first default (up to issue #12): the paper's laws and full-order observers
    with the named safety choices and HSMO gains sized for the step faults
    (L_oh = 2000, L_ov = 10000).  Flies the paper's faults on ideal sensors only."""
    return SchemeConfig(
        label="full-order",
        hsmo_h=replace(HSMO_ALT_PAPER, lipschitz=2000.0),
        hsmo_v=replace(HSMO_VEL_PAPER, lipschitz=10000.0),
    )


def default_config() -> SchemeConfig:
    """flywing's default: the paper's laws with the named safety choices, Ḣ, Ḧ and V̇ from
    the sensors (the accelerometers through the estimator, docs/sensors.md) and the HSMOs
    reduced to estimating what no sensor sees — e_h⁽³⁾, D_h and V̈, D_v — with Levant's
    gains of order 3 and L_oh = 2000, L_ov = 60000.  Chosen so that one configuration flies
    the paper's faults on ideal sensors and on the beard-mclain suite (README, "Sensors")."""
    return SchemeConfig(
        label="default",
        hsmo_h=HsmoParams.levant(3, 2000.0),
        hsmo_v=HsmoParams.levant(3, 60000.0),
        measured_h=2,
        measured_v=1,
    )


#: The named configurations.
CONFIG_NAMES = ("default", "paper-exact", "full-order")


def config_named(name: str) -> SchemeConfig:
    """'default', 'paper-exact' or 'full-order'."""
    if name == "default":
        return default_config()
    if name == "paper-exact":
        return paper_exact_config()
    if name == "full-order":
        return full_order_config()
    raise ValueError(f"configuration must be one of {CONFIG_NAMES}, got {name!r}")


@dataclass(slots=True)
class TickDiagnostics:
    """Per-tick diagnostics (SI): estimates, sliding variables, flags."""

    e_h_m: float = 0.0
    e_v_mps: float = 0.0
    e_h_dot_hat: float = 0.0
    e_h_ddot_hat: float = 0.0
    e_h_dddot_hat: float = 0.0
    d_h_hat: float = 0.0
    e_v_dot_hat: float = 0.0
    e_v_ddot_hat: float = 0.0
    d_v_hat: float = 0.0
    s_h: float = 0.0
    s_v: float = 0.0
    u_heq: float = 0.0
    u_veq: float = 0.0
    u_hn: float = 0.0
    u_vn: float = 0.0
    det_g: float = 0.0
    elevator_raw_rad: float = 0.0
    throttle_raw: float = 0.0
    elevator_saturated: bool = False
    throttle_saturated: bool = False
    guard_active: bool = False
    bad_measurement: bool = False
    u_h_known: float = 0.0  # f1 − H_d⁽⁴⁾ + g11 δe + g12 δt fed to the altitude observer (m/s⁴)
    u_v_known: float = 0.0  # f2 − V_d⁽³⁾ + g21 δe + g22 δt fed to the airspeed observer (m/s³)

    @property
    def saturated(self) -> bool:
        """Either longitudinal actuator at a controller limit this tick."""
        return self.elevator_saturated or self.throttle_saturated


if tuple(f.name for f in fields(TickDiagnostics)) != kernel.DIAG_FIELDS:  # pragma: no cover
    raise ImportError("TickDiagnostics' fields differ from kernel.DIAG_FIELDS, the order "
                      "scheme_tick writes them in: change both together")
_OUT_DE, _OUT_DT = kernel.SCHEME_OUT["elevator_rad"], kernel.SCHEME_OUT["throttle"]
_OUT_DIAG = kernel.SCHEME_OUT[kernel.DIAG_FIELDS[0]]
_OUT_FLAGS = tuple(kernel.SCHEME_OUT[f.name] for f in fields(TickDiagnostics)
                   if f.type in ("bool", bool))


def _check_against_airframe(config: SchemeConfig, params: AircraftParams) -> None:
    """The controller may not plan with more elevator travel than the airframe has."""
    lim = config.elevator_limit_rad
    if lim is not None and lim > params.elevator_limit_rad + 1e-12:
        raise ValueError(
            f"elevator limit {math.degrees(lim):.1f} deg exceeds the airframe's travel of "
            f"{math.degrees(params.elevator_limit_rad):.1f} deg (ELEV_LIM_DEG)"
        )


def scheme_params(
    name: str, params: AircraftParams, config: SchemeConfig, dt_s: float
) -> NDArray[np.float64]:
    """The parameter vector :func:`autopilot.tick.kernel.scheme_tick` reads
    (:data:`autopilot.tick.kernel.SCHEME_PARAMS`, packed by name)."""
    law_name, obs_name = SCHEMES[name]
    c = config
    if obs_name == "hsmo":
        blocks = (hsmo_block(c.hsmo_h, dt_s), hsmo_block(c.hsmo_v, dt_s))
    else:
        blocks = (eso_block(c.eso_h, dt_s), eso_block(c.eso_v, dt_s))
    obs_h, obs_v = (np.pad(b, (0, kernel.OBS_BLOCK - b.size)) for b in blocks)
    lim = c.elevator_limit_rad
    return kernel.SCHEME_PARAMS.pack(
        consts=param_constants(params),
        law=kernel.LAW_CCNTSM if law_name == "ccntsm" else kernel.LAW_CNDI,
        observer=kernel.OBS_HSMO if obs_name == "hsmo" else kernel.OBS_ESO,
        dt_s=dt_s,
        elevator_limit_rad=lim if lim else math.inf,
        throttle_min=c.throttle_min if c.throttle_min is not None else -math.inf,
        throttle_max=c.throttle_max if c.throttle_max is not None else math.inf,
        ccntsm=ccntsm_params(c.ccntsm_gains, c.ccntsm),
        cndi=cndi_params(c.cndi_gains, c.cndi_guard),
        observer_h=obs_h, observer_v=obs_v,
        measured_h=float(c.measured_h if obs_name == "hsmo" else 0),
        measured_v=float(c.measured_v if obs_name == "hsmo" else 0),
    )


def _check_orders(config: SchemeConfig, obs_kind: str) -> None:
    """The relative degrees fix the observers' orders: 5 for altitude, 4 for airspeed, less
    the derivatives measured instead of observed."""
    h, v = (config.hsmo_h, config.hsmo_v) if obs_kind == "hsmo" else (config.eso_h, config.eso_v)
    # the ESO schemes keep the paper's full-order ESO (measured derivatives are an HSMO mode)
    mh, mv = (config.measured_h, config.measured_v) if obs_kind == "hsmo" else (0, 0)
    for label, n, full, m in ((f"{obs_kind}_h", h.order, kernel.N_H, mh),
                              (f"{obs_kind}_v", v.order, kernel.N_V, mv)):
        want = full - m
        if n != want:
            raise ValueError(f"{label} must have order {want} (e⁽{full - 1}⁾ = f + G·u + D, "
                             f"{m} derivative(s) measured), got {n}")


class Scheme:
    """Observer + law for altitude and airspeed: one of the paper's four schemes.

    ``update`` is the whole tick, one call of the compiled
    :func:`autopilot.tick.kernel.scheme_tick`; the object holds the observers'
    and the law's explicit state in one vector and the last applied command.
    """

    def __init__(
        self, name: str, params: AircraftParams, config: SchemeConfig, dt_s: float
    ) -> None:
        if name not in SCHEMES:
            raise ValueError(f"controller must be one of {tuple(SCHEMES)}, got {name!r}")
        if not (math.isfinite(dt_s) and 0.0 < dt_s <= 0.05):
            raise ValueError(f"dt_s must be in (0, 0.05] s, got {dt_s}")
        self.name = name
        self.params = params
        _check_against_airframe(config, params)
        self._law_name, self._obs_kind = SCHEMES[name]
        _check_orders(config, self._obs_kind)
        self.config = config
        self.dt_s = dt_s
        self._prm = scheme_params(name, params, config, dt_s)
        self._lift = self._prm[_CL0:_K_IND + 1].copy()  # (CL0, CLα, CD0, k_ind) unbanked
        #: Model the bank in f and G (lift's vertical share L·cos φ; docs/navigation.md):
        #: False (the default) leaves it to the observers as disturbance.
        self.bank_model = False
        self._st = np.zeros(kernel.STATE_SIZE)
        self._out = np.zeros(kernel.OUT_SIZE)
        self._last: Command | None = None
        self._initialised = False

    @property
    def law_name(self) -> str:
        """'ccntsm' or 'cndi'."""
        return self._law_name

    @property
    def observer_states(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(altitude, airspeed) observer states (ê, ê̇, …, D̂) as they stand now."""
        st = self._st
        return (tuple(st[kernel.S_ZH:kernel.S_ZH + kernel.N_H].tolist()),
                tuple(st[kernel.S_ZV:kernel.S_ZV + kernel.N_V].tolist()))

    @property
    def switching_integrators(self) -> tuple[float, float]:
        """CCNTSM's (u_hn m/s⁴, u_vn m/s³) for the next tick (0 for CNDI)."""
        return float(self._st[kernel.S_UHN]), float(self._st[kernel.S_UVN])

    def reconfigure(self, config: SchemeConfig) -> None:
        """Swap gains/limits at the next tick; observer and integrator states are kept."""
        _check_against_airframe(config, self.params)
        _check_orders(config, self._obs_kind)
        self._prm = scheme_params(self.name, self.params, config, self.dt_s)
        self._lift = self._prm[_CL0:_K_IND + 1].copy()
        self.config = config

    def _init_observers(self, m: Measurement, ref: LongitudinalReference) -> None:
        """Start the observers at the measured errors with the derivatives the model gives."""
        ed = error_dynamics(_state(m), self.params, m.rho_kgm3)
        st = self._st
        st[kernel.S_ZH:kernel.S_ZH + kernel.N_H] = (
            m.h_m - ref.h_m, ed.h_dot - ref.h_dot_mps, ed.h_ddot - ref.h_ddot_mps2,
            ed.h_dddot - ref.h_dddot_mps3, 0.0)
        st[kernel.S_ZV:kernel.S_ZV + kernel.N_V] = (
            m.v_mps - ref.v_mps, ed.v_dot - ref.v_dot_mps2, ed.v_ddot - ref.v_ddot_mps3, 0.0)
        self._initialised = True

    def update(self, m: Measurement, ref: LongitudinalReference) -> tuple[Command, TickDiagnostics]:
        """One control tick: the command to apply over the next ``dt_s`` and diagnostics.

        A bad measurement holds the last command (``bad_measurement``); a
        non-finite reference is the caller's error and raises ValueError.
        """
        if not self._initialised:
            if not kernel.measurement_ok(m.h_m, m.v_mps, m.gamma_rad, m.alpha_rad, m.q_radps,
                                         m.throttle_pos, m.throttle_rate_ps, m.rho_kgm3):
                return self._hold(), TickDiagnostics(bad_measurement=True)
            _check_reference(ref)
            self._init_observers(m, ref)
        if self.bank_model:
            self._bank(m.phi_rad)
        status = scheme_tick(
            m.h_m, m.v_mps, m.gamma_rad, m.alpha_rad, m.q_radps, m.throttle_pos,
            m.throttle_rate_ps, m.rho_kgm3, ref.h_m, ref.h_dot_mps, ref.h_ddot_mps2,
            ref.h_dddot_mps3, ref.h_d4_mps4, ref.v_mps, ref.v_dot_mps2, ref.v_ddot_mps3,
            ref.v_d3_mps4, self._st, self._prm, self._out,
            -m.vd_mps, m.h_ddot_mps2, m.v_dot_mps2,
        )
        if status != kernel.TICK_OK:
            if status == kernel.TICK_BAD_REFERENCE:
                _check_reference(ref)
                raise ValueError(f"reference values too large (their sum overflows): {ref}")
            if status == kernel.TICK_OBSERVER_FAILED:  # start the observers afresh next tick
                self._st[:kernel.S_UHN] = 0.0
                self._initialised = False
            return self._hold(), TickDiagnostics(bad_measurement=True)
        return self.last_output()

    def last_output(self) -> tuple[Command, TickDiagnostics]:
        """The command and diagnostics the last tick wrote to the output vector (a tick here
        or a burst's, autopilot/tick/step.py); the command is also the one a bad tick holds."""
        o: list[Any] = self._out.tolist()
        cmd = self._last = Command(o[_OUT_DE], o[_OUT_DT])
        for i in _OUT_FLAGS:
            o[i] = o[i] != 0.0
        return cmd, TickDiagnostics(*o[_OUT_DIAG:])  # the fields in kernel.DIAG_FIELDS' order

    def _bank(self, phi_rad: float) -> None:
        """Write the bank into the model's constants for this tick: the 3-D point mass with a
        steady bank φ has γ̇ = (L·cos φ + T sin α·cos φ)/(mV) − g cos γ/V, i.e. the paper's
        model with CL scaled by cos φ; k_ind by cos²φ keeps the induced drag CL²/k_ind as it
        was (the thrust's share T sin α·(1 − cos φ), under 1 % of L, stays unmodelled).
        Exactly the unbanked constants at φ = 0; a non-finite φ counts as level."""
        c = math.cos(phi_rad) if math.isfinite(phi_rad) else 1.0
        cl0, cla, _cd0, k = self._lift
        prm = self._prm
        prm[_CL0], prm[_CL0 + 1], prm[_K_IND] = cl0 * c, cla * c, k * c * c

    def _hold(self) -> Command:
        if self._last is not None:
            return self._last
        return Command(elevator_rad=0.0, throttle=0.5)


#: Where the lift and drag constants sit in a scheme's parameter vector.
_CL0 = kernel.P_CONSTS + PARAM_FIELDS.index("cl0")
_K_IND = kernel.P_CONSTS + PARAM_FIELDS.index("k_ind")
if PARAM_FIELDS[_CL0 - kernel.P_CONSTS + 1] != "cl_alpha":  # Scheme._bank writes it there
    raise RuntimeError("PARAM_FIELDS: cl_alpha must follow cl0")


def _check_reference(ref: LongitudinalReference) -> None:
    """Raise ValueError naming the first non-finite field of the reference."""
    for name in ref.__slots__:
        value = getattr(ref, name)
        if not math.isfinite(value):
            raise ValueError(f"reference {name} must be finite, got {value!r}")


def _state(m: Measurement) -> tuple[float, float, float, float, float, float, float]:
    return (m.h_m, m.v_mps, m.gamma_rad, m.alpha_rad, m.q_radps, m.throttle_pos,
            m.throttle_rate_ps)


def make_scheme(
    name: str, params: AircraftParams, config: SchemeConfig | str = "default", dt_s: float = 0.001
) -> Scheme:
    """Build one of :data:`SCHEMES` with a configuration (object or 'default'/'paper-exact')."""
    cfg = config_named(config) if isinstance(config, str) else config
    return Scheme(name, params, cfg, dt_s)
