"""Every logged signal, declared once: name (with its unit suffix), unit, meaning, source.

The CSV header and row format, the keys a sink receives and the Rerun series
are all derived from these declarations.  A flight's :class:`Schema` is the
base signals with the flying controller's own diagnostics spliced in (see
:mod:`autopilot.controllers`): CCNTSM brings ``s_h`` and ``u_hn``, a PD law
brings its own, and nothing is written for a controller that does not have it.

Row layout: :data:`STATE_SIGNALS` (state, reference, commands, scenario
truth, tracking errors), then the controller's signals, then
:data:`TRUTH_SIGNALS` (what the observers estimate, and the lumped
disturbances, from the true state) and :data:`FLAG_SIGNALS`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Literal

#: Where a signal comes from.
Source = Literal["time", "state", "reference", "command", "scenario", "controller", "truth",
                 "flag", "sensor", "estimate"]
#: How a plotted signal is drawn (see :mod:`autopilot.output.sinks.rerun_sink`).
Role = Literal["value", "command", "estimate", "truth", "flag"]


@dataclass(frozen=True, slots=True)
class Plot:
    """Where a signal is plotted in the Rerun views.

    group: entity path segment under ``/<controller>/`` (or ``/truth/`` when shared);
    label: legend text (plain: the viewer's font drops combining marks);
    shared: the same for every controller flown (a command or a truth of the
    mission): plotted once; color: a shared series' colour (None: light grey).
    """

    group: str
    label: str
    role: Role = "value"
    shared: bool = False
    color: tuple[int, int, int] | None = None


@dataclass(frozen=True, slots=True)
class Signal:
    """One logged column.  ``name`` ends in its unit (``h_m``, ``v_mps``) where it has one."""

    name: str
    unit: str  # SI unit as text ("m", "m/s", "rad", "1" for dimensionless)
    description: str
    source: Source
    plot: Plot | None = None
    #: Sent to ground stations as NAMED_VALUE_FLOAT under this name (≤ 10 characters).
    mavlink: str | None = None

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ValueError(f"signal name must be an identifier, got {self.name!r}")
        if self.mavlink is not None and not (0 < len(self.mavlink) <= 10
                                             and self.mavlink.isascii()):
            raise ValueError(f"{self.name}: a MAVLink name has 1-10 ASCII characters, "
                             f"got {self.mavlink!r}")


def _sig(name: str, unit: str, description: str, source: Source, group: str | None = None,
         label: str | None = None, role: Role = "value", shared: bool = False,
         color: tuple[int, int, int] | None = None) -> Signal:
    plot = Plot(group, label or name, role, shared, color) if group is not None else None
    return Signal(name, unit, description, source, plot)


#: The colour of a shared series (a command, a truth the controllers' estimates are drawn on).
SHARED_GREY = (200, 200, 200)
#: Colours of shared truths plotted together (none is one of the first four controllers').
SHARED_COLORS = (SHARED_GREY, (188, 189, 34), (23, 190, 207), (227, 119, 194))

#: The state, reference, commands and scenario truth: the head of every row.
STATE_SIGNALS: tuple[Signal, ...] = (
    _sig("t_s", "s", "simulated time", "time"),
    _sig("h_m", "m", "altitude above mean sea level (true)", "state", "altitude", "H"),
    _sig("h_ref_m", "m", "altitude reference H_d", "reference", "altitude", "H_d", "command",
         shared=True),
    _sig("v_mps", "m/s", "true airspeed (true)", "state", "airspeed", "V"),
    _sig("v_ref_mps", "m/s", "airspeed reference V_d", "reference", "airspeed", "V_d",
         "command", shared=True),
    _sig("gamma_rad", "rad", "air-relative flight-path angle", "state", "attitude", "γ"),
    _sig("alpha_rad", "rad", "angle of attack", "state", "attitude", "α"),
    _sig("q_radps", "rad/s", "body pitch rate", "state", "attitude", "q"),
    _sig("theta_rad", "rad", "pitch attitude", "state", "attitude", "θ"),
    _sig("phi_rad", "rad", "roll attitude", "state", "attitude", "φ"),
    _sig("psi_rad", "rad", "heading (true), 0 = north, positive east", "state", "attitude", "ψ"),
    _sig("x_n_m", "m", "position north of home", "state", "position", "x north"),
    _sig("y_e_m", "m", "position east of home", "state", "position", "y east"),
    _sig("throttle_pos", "1", "engine throttle position δT in [0, 1]", "state", "controls", "δT"),
    _sig("throttle_rate_ps", "1/s", "throttle position rate dδT/dt", "state", "controls",
         "dδT/dt"),
    _sig("elevator_cmd_rad", "rad", "elevator command δe (trailing edge down +)", "command",
         "controls", "δe"),
    _sig("throttle_cmd", "1", "throttle command δt in [0, 1]", "command", "controls", "δt"),
    _sig("aileron_cmd_rad", "rad", "aileron command δa", "command", "controls", "δa"),
    _sig("rudder_cmd_rad", "rad", "rudder command δr", "command", "controls", "δr"),
    _sig("elevator_eff", "1", "remaining elevator effectiveness (fault truth)", "scenario",
         "environment", "elevator eff.", "truth", True, SHARED_COLORS[1]),
    _sig("throttle_eff", "1", "remaining throttle effectiveness (fault truth)", "scenario",
         "environment", "throttle eff.", "truth", True, SHARED_COLORS[2]),
    _sig("wind_along_mps", "m/s", "headwind along the track (airspeed − ground speed)",
         "scenario", "environment", "headwind", "truth", True, SHARED_COLORS[0]),
    _sig("wind_n_mps", "m/s", "wind velocity towards north", "scenario", "environment",
         "wind N", "truth", True, SHARED_COLORS[1]),
    _sig("wind_e_mps", "m/s", "wind velocity towards east", "scenario", "environment", "wind E",
         "truth", True, SHARED_COLORS[2]),
    _sig("wind_d_mps", "m/s", "wind velocity towards down", "scenario", "environment", "wind D",
         "truth", True, SHARED_COLORS[3]),
    _sig("e_h_m", "m", "altitude tracking error H − H_d (true state)", "state", "tracking",
         "e_h"),
    _sig("e_v_mps", "m/s", "airspeed tracking error V − V_d (true state)", "state", "tracking",
         "e_v"),
)

#: The true derivatives the observers estimate and the lumped disturbances (never fed back).
TRUTH_SIGNALS: tuple[Signal, ...] = (
    _sig("e_h_dot_true", "m/s", "true ė_h", "truth", "observer_h", "ė_h true", "truth"),
    _sig("e_h_ddot_true", "m/s^2", "true ë_h", "truth", "observer_h", "ë_h true", "truth"),
    _sig("e_h_dddot_true", "m/s^3", "true e_h⁽³⁾", "truth", "observer_h", "d³e_h/dt³ true",
         "truth"),
    _sig("e_v_dot_true", "m/s^2", "true ė_v", "truth", "observer_v", "ė_v true", "truth"),
    _sig("e_v_ddot_true", "m/s^3", "true ë_v", "truth", "observer_v", "ë_v true", "truth"),
    _sig("d_h_true", "m/s^4", "true lumped altitude disturbance D_h = e_h⁽⁴⁾ − (f1 + G₁·u)",
         "truth", "disturbance", "D_h true", "truth", shared=True),
    _sig("d_v_true", "m/s^4", "true lumped airspeed disturbance D_v = e_v⁽³⁾ − (f2 + G₂·u)",
         "truth", "disturbance", "D_v true", "truth", shared=True),
)

#: Status flags, 0 or 1.
FLAG_SIGNALS: tuple[Signal, ...] = (
    _sig("saturated", "1", "a longitudinal command at a controller limit this tick", "flag",
         "status", "saturated", "flag"),
    _sig("guard", "1", "the inversion guard (damped G⁻¹) acted this tick", "flag", "status",
         "guard", "flag"),
)

#: What the sensors read and the estimator made of it: logged only for flights with a
#: realistic sensor preset (``h_m``, ``v_mps`` … stay the true state).
SENSOR_SIGNALS: tuple[Signal, ...] = (
    _sig("h_meas_m", "m", "barometric altitude as the baro reads it", "sensor", "altitude",
         "H baro", "estimate"),
    _sig("h_est_m", "m", "estimated altitude (baro + accelerometers + GPS)", "estimate",
         "altitude", "H est", "estimate"),
    _sig("hdot_est_mps", "m/s", "estimated climb rate", "estimate"),
    _sig("v_meas_mps", "m/s", "airspeed as the pitot reads it", "sensor", "airspeed",
         "V pitot", "estimate"),
    _sig("v_est_mps", "m/s", "estimated true airspeed (pitot + accelerometers)", "estimate",
         "airspeed", "V est", "estimate"),
    _sig("gamma_est_rad", "rad", "estimated flight-path angle asin(Ḣ/V)", "estimate"),
    _sig("alpha_est_rad", "rad", "estimated angle of attack θ − γ", "estimate"),
    _sig("theta_meas_rad", "rad", "pitch attitude as the AHRS gives it", "sensor"),
    _sig("q_meas_radps", "rad/s", "pitch rate as the gyro reads it", "sensor"),
    _sig("gps_valid", "1", "1 while the GPS has a fix", "sensor", "status", "GPS fix", "flag"),
    _sig("pitot_failed", "1", "1 while the estimator has declared the pitot failed", "estimate",
         "status", "pitot failed", "flag"),
)


#: Navigation: logged only for flights that navigate (mission [[nav]] items, or asked for).
#: Position is x_n_m / y_e_m above.
NAV_SIGNALS: tuple[Signal, ...] = (
    _sig("xtrack_m", "m", "cross-track error: right of the active leg (> 0), or outside the "
         "loiter circle (> 0); 0 when not navigating", "state", "navigation", "cross-track"),
    _sig("phi_cmd_rad", "rad", "bank command of the L1 guidance (0 when not navigating)",
         "command", "attitude", "φ_cmd", "command"),
    _sig("nav_seq", "1", "active mission item (-1: none)", "state", "navigation", "item",
         "flag"),
    _sig("nav_mode", "1", "navigation mode: 0 GUIDED, 1 AUTO, 2 LOITER, 3 RTL "
         "(autopilot.guidance.navigator.NAV_MODES)", "state", "navigation", "mode", "flag"),
    _sig("nav_leg", "1", "1 on a straight waypoint leg, 0 on a circle or not navigating",
         "flag"),
)


def signal(name: str, unit: str, description: str, group: str | None = None,
           label: str | None = None, role: Role = "value", mavlink: str | None = None) -> Signal:
    """A controller's own diagnostic signal (``source = "controller"``).

    group/label/role: where and how Rerun plots it (no group: not plotted);
    mavlink: its NAMED_VALUE_FLOAT name for ground stations (None: not sent).
    """
    plot = Plot(group, label or name, role) if group is not None else None
    return Signal(name, unit, description, "controller", plot, mavlink)


class Schema:
    """The columns of one flight's rows, in order, and their one CSV format.

    Rows are tuples of floats in :attr:`names` order; every value is written
    with 9 significant digits (``%.9g``), one ``%`` per row.
    """

    def __init__(self, signals: Iterable[Signal]) -> None:
        self.signals: tuple[Signal, ...] = tuple(signals)
        self.names: tuple[str, ...] = tuple(s.name for s in self.signals)
        dup = sorted({n for n in self.names if self.names.count(n) > 1})
        if dup:
            raise ValueError(f"signal names declared twice: {dup}")
        self._index = {n: i for i, n in enumerate(self.names)}
        self.csv_header = ",".join(self.names) + "\n"
        #: The ``%`` format of one row as a CSV line (with its newline).
        self.row_format = ",".join(["%.9g"] * len(self.names)) + "\n"

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Position of a column (KeyError naming the known columns if absent)."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"no column {name!r}; columns: {', '.join(self.names)}") from None

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def csv_line(self, row: tuple[float, ...]) -> str:
        """A row as one CSV line (with its newline)."""
        return self.row_format % row

    def as_dict(self, row: Sequence[float]) -> dict[str, float]:
        """A row as {column: value} (what sinks receive)."""
        return dict(zip(self.names, row, strict=True))


#: The battery's columns, in a flight with a [battery] (autopilot.tick.battery): the pack as
#: the tick that produced the state drew it.
BATTERY_SIGNALS: tuple[Signal, ...] = (
    _sig("batt_v", "V", "the battery's terminal voltage", "state", "battery", "V batt"),
    _sig("batt_a", "A", "the battery's current", "state", "battery", "I batt"),
    _sig("batt_mah", "mAh", "the charge drawn from the battery so far", "state", "battery",
         "used"),
    _sig("batt_level", "1", "the battery monitor's failsafe level: 0 ok, 1 low, 2 critical",
         "flag", "battery", "level", "flag"),
)


def flight_schema(controller_signals: Sequence[Signal], sensors: bool = False,
                  nav: bool = False, battery: bool = False) -> Schema:
    """The schema of a flight by a controller that logs ``controller_signals``; with
    ``sensors``, the realistic sensors' and the estimator's columns at the end, then with
    ``nav`` the navigation columns, then with ``battery`` the battery's."""
    return Schema((*STATE_SIGNALS, *controller_signals, *TRUTH_SIGNALS, *FLAG_SIGNALS,
                   *(SENSOR_SIGNALS if sensors else ()), *(NAV_SIGNALS if nav else ()),
                   *(BATTERY_SIGNALS if battery else ())))


def clean_row(row: tuple[float, ...]) -> tuple[float, ...]:
    """No NaN or inf ever reaches a file: non-finite values are written as 0 (flagged)."""
    if math.isfinite(sum(row)):  # one pass decides the common case (overflow → slow path)
        return row
    return tuple(v if math.isfinite(v) else 0.0 for v in row)


def markdown_table(signals: Iterable[Signal]) -> str:
    """A Markdown table of signals (name, unit, source, description), for the docs."""
    lines = ["| column | unit | source | description |", "|---|---|---|---|"]
    lines += [f"| `{s.name}` | {s.unit} | {s.source} | {s.description} |" for s in signals]
    return "\n".join(lines) + "\n"
