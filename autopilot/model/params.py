"""Physical parameters of the paper's flying wing (docs/model.md#plant), in SI units.

One frozen, validated object shared by the reference ODE, the error dynamics,
the controllers and the tests that compare the JSBSim XML against it.  Vary it
with :func:`dataclasses.replace`; the constructor refuses values that make no
physical sense, naming the field and the allowed range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Literal

DragReading = Literal["printed", "book"]
PropArea = Literal["printed", "aerosonde"]

#: The paper prints CD = 0.0437 + CL²/0.43 (docs/model.md#op-drag).
K_IND_PRINTED = 0.43
#: Aerosonde book form CL²/(π·e·AR), e = 0.9, AR = b²/S.
OSWALD_E = 0.9
#: Propeller disc area S_p as the paper's Table 1 prints it (m²) ...
PROP_AREA_PRINTED_M2 = 0.20
#: ... and the Aerosonde value it rounds (m²): 1.35 % more thrust (docs/model.md#op-prop-area).
PROP_AREA_AEROSONDE_M2 = 0.2027


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class AircraftParams:
    """The flying wing's mass, geometry, aerodynamics, thrust law and engine lag.

    Longitudinal values are the paper's (Table 1, eq. 1-3); lateral-directional
    values are the Aerosonde set of Beard & McLain that the paper's model comes
    from (used only by the 6-DoF JSBSim model and the lateral hold).
    """

    mass_kg: float = 13.5  # m, paper Table 1
    iyy_kgm2: float = 1.135  # pitch inertia, paper Table 1
    ixx_kgm2: float = 0.8244  # Aerosonde
    izz_kgm2: float = 1.759  # Aerosonde
    ixz_kgm2: float = 0.1204  # Aerosonde
    wing_area_m2: float = 0.55  # S
    chord_m: float = 0.18994  # mean aerodynamic chord c
    span_m: float = 2.8956  # b (Aerosonde)
    prop_area_m2: float = PROP_AREA_PRINTED_M2  # Sp, propeller disc area, paper Table 1
    c_prop: float = 1.0  # Cp, thrust coefficient (paper's C_T)
    k_motor_mps: float = 80.0  # KT, motor constant: KT·δT is a speed in m/s
    rho_kgm3: float = 1.2682  # paper's constant air density
    g_mps2: float = 9.81
    # Aerodynamics (angles in rad)
    cl0: float = 0.28
    cl_alpha: float = 3.45  # per rad
    cd0: float = 0.0437
    k_ind: float = K_IND_PRINTED  # CD = cd0 + CL²/k_ind
    cm0: float = -0.02338
    cm_alpha: float = -0.38  # per rad
    cm_de: float = -0.5  # per rad of elevator
    # Engine lag δ̈T = −2ξωn δ̇T − ωn² δT + ωn² δt  (docs/model.md#op-lag: a choice)
    zeta: float = 0.7
    omega_n_radps: float = 20.0
    # Lateral-directional (Aerosonde), rates non-dimensionalised with b/2V
    cy_beta: float = -0.98
    cy_dr: float = -0.17
    cl_beta: float = -0.12
    cl_p: float = -0.26
    cl_r: float = 0.14
    cl_da: float = 0.08
    cl_dr: float = 0.105
    cn_beta: float = 0.25
    cn_p: float = 0.022
    cn_r: float = -0.35
    cn_da: float = 0.06
    cn_dr: float = -0.032
    # Actuator travel (a choice: the paper gives none)
    elevator_limit_rad: float = math.radians(25.0)
    aileron_limit_rad: float = math.radians(25.0)
    rudder_limit_rad: float = math.radians(25.0)

    def __post_init__(self) -> None:
        for name in (
            "mass_kg", "iyy_kgm2", "ixx_kgm2", "izz_kgm2", "wing_area_m2", "chord_m",
            "span_m", "prop_area_m2", "c_prop", "k_motor_mps", "rho_kgm3", "g_mps2",
            "k_ind", "omega_n_radps", "zeta", "elevator_limit_rad", "aileron_limit_rad",
            "rudder_limit_rad",
        ):
            _positive(name, getattr(self, name))
        for f in fields(self):
            v = getattr(self, f.name)
            if not math.isfinite(v):
                raise ValueError(f"{f.name} must be finite, got {v!r}")
        if self.cl_alpha <= 0.0:
            raise ValueError(f"cl_alpha must be > 0 (lift grows with alpha), got {self.cl_alpha}")
        if self.cm_alpha >= 0.0:
            raise ValueError(
                f"cm_alpha must be < 0 (static pitch stability), got {self.cm_alpha}"
            )
        if self.cm_de == 0.0:
            raise ValueError("cm_de must be non-zero: the elevator must produce a moment")
        if self.ixx_kgm2 * self.izz_kgm2 <= self.ixz_kgm2**2:
            raise ValueError("inertia tensor not positive definite: need ixx*izz > ixz^2")
        if self.elevator_limit_rad > math.radians(60.0):
            raise ValueError("elevator_limit_rad must be in (0, 60°]")

    @property
    def aspect_ratio(self) -> float:
        """b²/S, dimensionless."""
        return self.span_m**2 / self.wing_area_m2

    @property
    def drag_reading(self) -> str:
        """'printed' when k_ind is the paper's 0.43, 'book' when it is π·e·AR, else 'custom'."""
        if math.isclose(self.k_ind, K_IND_PRINTED, rel_tol=1e-9):
            return "printed"
        if math.isclose(self.k_ind, book_k_ind(self), rel_tol=1e-9):
            return "book"
        return "custom"


def book_k_ind(p: AircraftParams | None = None) -> float:
    """π·e·AR for the given geometry (≈ 43.1 for the Aerosonde)."""
    p = p or AircraftParams()
    return math.pi * OSWALD_E * p.aspect_ratio


def params_for(reading: DragReading = "printed", prop_area: PropArea = "printed",
               **overrides: float) -> AircraftParams:
    """Parameters with the chosen induced-drag reading ('printed' 0.43 or 'book' π·e·AR) and
    propeller disc area ('printed' 0.20 m² or 'aerosonde' 0.2027 m²)."""
    if reading not in ("printed", "book"):
        raise ValueError(f"drag reading must be 'printed' or 'book', got {reading!r}")
    if prop_area not in ("printed", "aerosonde"):
        raise ValueError(f"prop_area must be 'printed' or 'aerosonde', got {prop_area!r}")
    if prop_area == "aerosonde":
        overrides = {"prop_area_m2": PROP_AREA_AEROSONDE_M2, **overrides}
    base = AircraftParams(**overrides)
    if reading == "book":
        from dataclasses import replace

        return replace(base, k_ind=book_k_ind(base))
    return base
