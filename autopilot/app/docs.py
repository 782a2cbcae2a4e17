"""The generated parts of the documentation: parameter and signal tables, from the
declarations in :mod:`autopilot.core.parameters`, :mod:`autopilot.core.signals` and the controller
registry.  ``python tools/gen_docs.py`` writes them; a test fails when they drift."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from autopilot import controllers
from autopilot.controllers.base import ControllerSpec
from autopilot.core.parameters import (
    BATTERY_PARAMS,
    ENVELOPE_PARAMS,
    FAILSAFE_PARAMS,
    NAV_PARAMS,
    SIM_PARAMS,
    ParamTable,
)
from autopilot.core.signals import (
    BATTERY_SIGNALS,
    FLAG_SIGNALS,
    NAV_SIGNALS,
    SENSOR_SIGNALS,
    STATE_SIGNALS,
    TRUTH_SIGNALS,
    markdown_table,
)

REPO = Path(__file__).resolve().parents[2]
T = TypeVar("T")
BEGIN, END = "<!-- generated: parameters (python tools/gen_docs.py) -->", "<!-- end generated -->"


def _by_declaration(declared: Callable[[ControllerSpec], T]) -> list[tuple[str, T]]:
    """("Controllers `a`, `b`", what they declare) for each distinct declaration, in
    registration order (the paper's four schemes share one parameter table)."""
    groups: list[tuple[list[str], T]] = []
    for name in controllers.names():
        value = declared(controllers.get(name))
        for names, seen in groups:
            if seen == value:
                names.append(name)
                break
        else:
            groups.append(([name], value))
    return [(f"Controllers {', '.join(f'`{n}`' for n in names)}", value)
            for names, value in groups]


def _tables() -> list[tuple[str, ParamTable]]:
    """(title, table) for each distinct parameter table, then the envelope."""
    return [*_by_declaration(lambda spec: spec.parameters),
            ("Vehicle: the setpoint envelope a ground station may ask for", ENVELOPE_PARAMS),
            ("Navigation: L1 guidance, waypoints, loiter, RTL (docs/navigation.md)", NAV_PARAMS),
            ("Failsafes: the geofence and GPS loss (docs/failsafes.md)", FAILSAFE_PARAMS),
            ("Battery: the pack and its monitor's failsafes, with a [battery] table "
             "(docs/battery.md)", BATTERY_PARAMS),
            ("Simulation (`flywing serve`): faults set live, from that moment "
             "(docs/mavlink.md)", SIM_PARAMS)]


def parameters_markdown() -> str:
    """Every parameter table, with a heading per table (for README and docs/parameters.md)."""
    parts = []
    for title, table in _tables():
        parts.append(f"**{title}**\n\n{table.markdown()}")
    return "\n".join(parts)


def parameters_doc() -> str:
    """The whole of docs/parameters.md."""
    return (
        "# Parameters\n\n"
        "Generated from the declarations in the code (`autopilot/core/parameters.py` and each\n"
        "controller's module) by `python tools/gen_docs.py`; a test fails when this file\n"
        "drifts from them. These are the names ground stations see (PARAM_VALUE, PARAM_SET:\n"
        "at most 16 characters) and the keys of a mission's `[controller]` table. A value\n"
        "outside its range is refused with the range in the message, and the old value is\n"
        "kept; the controllers' own rules (Hurwitz conditions, exponents) then apply too.\n"
        "`default` is flywing's configuration, `paper-exact` the paper's.\n\n"
        + parameters_markdown()
    )


def signals_doc() -> str:
    """The whole of docs/signals.md: every logged column, the base ones and each controller's."""
    parts = [
        "# Logged signals\n\n"
        "Generated from `autopilot/core/signals.py` and the controllers' declarations by\n"
        "`python tools/gen_docs.py`. A flight's `timeseries.csv` has the state columns,\n"
        "then its controller's own, then the truth and the flags, in this order; the\n"
        "state `h_m`, `v_mps`, … is the true state.\n\n",
        "## State, reference, commands, scenario\n\n" + markdown_table(STATE_SIGNALS),
    ]
    for title, signals in _by_declaration(lambda spec: spec.signals):
        parts.append(f"## {title}\n\n" + markdown_table(signals))
    parts.append("## Truth (never fed back)\n\n" + markdown_table(TRUTH_SIGNALS))
    parts.append("## Flags\n\n" + markdown_table(FLAG_SIGNALS))
    parts.append("## Sensors and estimates\n\nLogged only by flights with a realistic "
                 "`[sensors]` preset, after the flags; `h_m`, `v_mps` … stay the true state.\n\n"
                 + markdown_table(SENSOR_SIGNALS))
    parts.append("## Navigation\n\nLogged only by flights that navigate (a mission with "
                 "`[[nav]]` items or `[navigation].file`, or `flywing fly --nav`), last; the "
                 "position is `x_n_m`, `y_e_m` above.\n\n" + markdown_table(NAV_SIGNALS))
    parts.append("## Battery\n\nLogged only by flights with a `[battery]` (docs/battery.md), "
                 "last: the pack as the tick that produced the state drew it.\n\n"
                 + markdown_table(BATTERY_SIGNALS))
    return "\n".join(parts)


def readme_with_parameters(readme: str) -> str:
    """``readme`` with the text between the generated-parameters markers replaced."""
    if BEGIN not in readme or END not in readme:
        raise ValueError(f"README has no generated parameter section ({BEGIN} … {END})")
    head, rest = readme.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n\n{parameters_markdown()}\n{END}{tail}"


def generated_files() -> dict[Path, str]:
    """Every generated file and the text it must have."""
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    return {
        REPO / "docs" / "parameters.md": parameters_doc(),
        REPO / "docs" / "signals.md": signals_doc(),
        REPO / "README.md": readme_with_parameters(readme),
    }
