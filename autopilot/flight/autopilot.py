"""The autopilot core: one tick from (measurement, setpoint) to actuator commands.

    measurement ─┬─▶ longitudinal controller (registered: CCNTSM+HSMO, …) ─▶ δe, δt
    setpoint ────┤
                 └─▶ guidance (heading hold; navigation: a bank) ─▶ lateral loop ─▶ δa, δr

No JSBSim, no MAVLink, no clock: everything it uses arrives in the two
messages (SI units, radians) or is its own explicit state.  The simulation
(:mod:`autopilot.world.sim`) and the loop (:mod:`autopilot.flight.loop`) feed it.
"""

from __future__ import annotations

import math
from typing import Any

from autopilot.controllers.base import LongitudinalController
from autopilot.controllers.lateral import LateralGains
from autopilot.core.messages import Command, Measurement, Setpoint
from autopilot.guidance.heading import HeadingHold
from autopilot.tick.kernel import bank_law, lateral_law


class Autopilot:
    """Guidance → a registered longitudinal controller → the lateral loop.

    ``step`` returns the command to hold over the next tick and the
    longitudinal controller's diagnostics record for this tick.  A lateral
    input that is not finite holds the last lateral command.
    """

    def __init__(self, controller: LongitudinalController,
                 lateral: LateralGains | None = None,
                 guidance: HeadingHold | None = None) -> None:
        self.controller = controller
        self.guidance = guidance or HeadingHold()
        self.lateral_gains = lateral or LateralGains()
        self._last_lateral = (0.0, 0.0)

    @property
    def controller(self) -> LongitudinalController:
        """The longitudinal controller flying."""
        return self._controller

    @controller.setter
    def controller(self, controller: LongitudinalController) -> None:
        self._controller, self._update = controller, controller.update  # bound once a flight

    @property
    def guidance(self) -> HeadingHold:
        """The lateral guidance stage."""
        return self._guidance

    @guidance.setter
    def guidance(self, guidance: HeadingHold) -> None:
        self._guidance, self._heading_command = guidance, guidance.heading_command

    @property
    def lateral_gains(self) -> LateralGains:
        """The lateral loop's gains (assign a new LateralGains to change them)."""
        return self._lateral

    @lateral_gains.setter
    def lateral_gains(self, gains: LateralGains) -> None:
        self._lateral, self._lateral_vec = gains, gains.vector()

    def step(self, m: Measurement, sp: Setpoint) -> tuple[Command, Any]:
        """One control tick (see the class docstring)."""
        lon, diag = self._update(m, sp.reference)
        if sp.bank_rad is not None:  # navigation's bank command, no heading loop
            return Command(lon.elevator_rad, lon.throttle, *self._bank(m, sp.bank_rad)), diag
        hdg = self._heading_command(m, sp)  # None: hold the wings level
        if math.isfinite(m.phi_rad + m.p_radps + m.r_radps + m.v_mps + m.psi_rad
                         + m.beta_rad + m.theta_rad + (hdg if hdg is not None else 0.0)):
            a, r, _, _, _, _ = lateral_law(
                m.phi_rad, m.p_radps, m.r_radps, m.v_mps, m.psi_rad, hdg is not None,
                hdg if hdg is not None else 0.0, m.beta_rad, m.theta_rad, self._lateral_vec)
            self._last_lateral = (a, r)
        else:
            a, r = self._last_lateral
        return Command(lon.elevator_rad, lon.throttle, a, r), diag

    def _bank(self, m: Measurement, phi_cmd_rad: float) -> tuple[float, float]:
        """Aileron and rudder holding the bank ``phi_cmd_rad`` (the last ones on bad input)."""
        if math.isfinite(m.phi_rad + m.p_radps + m.r_radps + m.v_mps + m.beta_rad
                         + m.theta_rad + phi_cmd_rad):
            a, r, _, _ = bank_law(m.phi_rad, m.p_radps, m.r_radps, m.v_mps, phi_cmd_rad,
                                  m.beta_rad, m.theta_rad, self._lateral_vec)
            self._last_lateral = (a, r)
        return self._last_lateral
