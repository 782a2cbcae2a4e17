"""TECS as a controller object: ArduPlane's AP_TECS and AP_PitchController (the port in
:mod:`autopilot.tick.ap_tecs` / :mod:`autopilot.tick.ap_pitch`, run by
:func:`autopilot.tick.tecs.tecs_law_tick`) on two vectors this object owns.

Pure control code (no JSBSim, MAVLink or Rerun).  The arithmetic is all in the tick function;
this module keeps the vectors, turns a :class:`Measurement` into the tick's arguments and its
outputs into a :class:`Command` and a diagnostics record.  A burst
(:mod:`autopilot.tick.step`) flies the same function on the same vectors, in place.

What TECS does, in ArduPilot's terms, and how flywing maps its measurement, servo and rates
onto it, is in docs/tecs.md and :mod:`autopilot.tick.tecs`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autopilot.core.messages import Command, LongitudinalReference, Measurement
from autopilot.tick.ap_pitch import PitchParams, pack_pitch_params
from autopilot.tick.ap_tecs import P_THR_CRUISE, PlaneParams, TecsParams, pack_params
from autopilot.tick.kernel import OUT_SIZE, SCHEME_OUT
from autopilot.tick.tecs import (
    DIAG_INDEX,
    DIAGNOSTICS,
    TECS_RATE_HZ,
    new_law_state,
    pack_law,
    tecs_law_tick,
)

__all__ = ["DIAG_FIELDS", "TECS_RATE_HZ", "TecsDiagnostics", "TecsLaw", "law_vector"]

#: The logged diagnostics' fields, in the order of their values.
DIAG_FIELDS = tuple(name for name, _ in DIAGNOSTICS)
_O_DE, _O_DT = SCHEME_OUT["elevator_rad"], SCHEME_OUT["throttle"]
_O_SAT_E, _O_SAT_T = SCHEME_OUT["elevator_saturated"], SCHEME_OUT["throttle_saturated"]


@dataclass(frozen=True, slots=True)
class TecsDiagnostics:
    """One tick's diagnostics: :data:`DIAG_FIELDS`' values (SI; energies per unit mass, J/kg)
    and the flags every controller reports."""

    values: tuple[float, ...]
    elevator_saturated: bool = False
    throttle_saturated: bool = False
    bad_measurement: bool = False
    guard_active: bool = False  # TECS has no guard
    u_h_known: float = 0.0  # TECS has no model: nothing known is given to observers
    u_v_known: float = 0.0

    def __getitem__(self, field: str) -> float:
        """The value of one of :data:`DIAG_FIELDS`."""
        return self.values[DIAG_FIELDS.index(field)]

    @property
    def saturated(self) -> bool:
        """Either longitudinal actuator at a controller limit this tick."""
        return self.elevator_saturated or self.throttle_saturated


def law_vector(tecs: TecsParams, plane: PlaneParams, pitch: PitchParams, dt_s: float,
               elevator_trim_rad: float, elevator_limit_rad: float,
               follow_trajectory: bool = True) -> np.ndarray:
    """The tick's parameter vector for these parameters (ArduPilot's units) at flywing's
    tick ``dt_s`` (s), the elevator servo trimmed at ``elevator_trim_rad``; the height demand
    follows the reference's trajectory unless ``follow_trajectory`` is False (then
    upstream's HDEM_TCONST lag)."""
    return pack_law(pack_params(tecs, plane, follow_trajectory),
                    pack_pitch_params(pitch, plane), dt_s, elevator_trim_rad,
                    elevator_limit_rad)


class TecsLaw:
    """TECS and the pitch controller: one control tick from a Measurement to δe, δt.

    ``prm`` (from :func:`law_vector`) and ``st`` are the tick function's vectors; a burst flies
    them in place.  A measurement with a non-finite value the law reads holds the last command
    (``bad_measurement``).
    """

    def __init__(self, prm: np.ndarray) -> None:
        self.prm = np.array(prm, dtype=np.float64)
        self.st = new_law_state()
        self.out = np.zeros(OUT_SIZE)
        self.last = Command(0.0, float(self.prm[P_THR_CRUISE]))

    def reconfigure(self, prm: np.ndarray) -> None:
        """New parameters from the next tick on (states kept; the vector is changed in place,
        so a burst holding it flies them too)."""
        self.prm[:] = prm

    def update(self, m: Measurement, ref: LongitudinalReference
               ) -> tuple[Command, TecsDiagnostics]:
        """One control tick."""
        if not tecs_law_tick(self.prm, self.st, self.out, m.t_s, m.h_m, -m.vd_mps, m.v_mps,
                             m.v_dot_mps2, m.theta_rad, m.phi_rad, m.q_radps, ref.h_m,
                             ref.h_dot_mps, ref.v_mps):
            return self.last, self.diagnostics(bad_measurement=True)
        self.last = Command(float(self.out[_O_DE]), float(self.out[_O_DT]))
        return self.last, self.diagnostics()

    def diagnostics(self, bad_measurement: bool = False) -> TecsDiagnostics:
        """The diagnostics of the tick just flown (its saturation flags included)."""
        return TecsDiagnostics(tuple(self.st[DIAG_INDEX].tolist()),
                               elevator_saturated=bool(self.out[_O_SAT_E] != 0.0),
                               throttle_saturated=bool(self.out[_O_SAT_T] != 0.0),
                               bad_measurement=bad_measurement)
