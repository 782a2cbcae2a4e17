"""The one-page interface of a longitudinal controller, and the registry that names them.

A controller turns (measurement, longitudinal reference) into elevator and
throttle commands once per control tick.  To add one, write a module with

* its own typed configuration record (validated, built from a named
  configuration and parameter overrides),
* a class with ``update(measurement, reference) -> (Command, diagnostics)``
  and ``reconfigure(config)``, whose diagnostics record carries the common
  flags of :class:`Diagnostics` plus whatever the law wants logged,
* a :class:`ControllerSpec`: its name, its parameters (with metadata, see
  :mod:`autopilot.core.parameters`), its logged signals (see :mod:`autopilot.core.signals`)
  and the functions that build it,

and call :func:`register` with the spec.  The CLI's choices, ``--controller
all``, mission ``controllers``, MAVLink parameters, CSV columns and reports
all read the registry.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from autopilot.core.messages import Command, LongitudinalReference, Measurement
from autopilot.core.parameters import ParamTable
from autopilot.core.signals import Signal
from autopilot.model.params import AircraftParams


@runtime_checkable
class Diagnostics(Protocol):
    """What the simulation reads from every controller's per-tick diagnostics record.

    ``u_h_known`` (m/s⁴) and ``u_v_known`` (m/s³) are the model-based known
    inputs f + G·u the controller's observers were given (0 for a law that has
    no model); the logged true lumped disturbances are taken relative to them.
    (u_v_known: m/s⁴, the unit of e_v⁽³⁾.)
    """

    elevator_saturated: bool  # δe at a controller limit this tick
    throttle_saturated: bool  # δt at a controller limit this tick
    guard_active: bool  # a safety guard of the law acted (e.g. a damped inverse)
    bad_measurement: bool  # the measurement could not be used: the last command is held
    u_h_known: float
    u_v_known: float


@runtime_checkable
class LongitudinalController(Protocol):
    """A registered longitudinal controller: one instance flies one flight."""

    name: str
    config: Any

    def update(self, m: Measurement, ref: LongitudinalReference) -> tuple[Command, Any]:
        """One control tick: the commands to hold over the next tick, and diagnostics."""
        ...

    def reconfigure(self, config: Any) -> None:
        """Use a new configuration from the next tick on (states kept)."""
        ...


@dataclass(frozen=True)
class ControllerSpec:
    """What the registry knows of a controller.

    named_config(name): the controller's configuration record for a named
        configuration ('default', 'paper-exact'); ValueError for an unknown name.
    with_params(config, overrides): a new record with parameter overrides applied
        (names from ``parameters``); raises ValueError naming the parameter and the
        rule, and leaves ``config`` as it was.
    build(aircraft, config, dt_s): a new controller instance.
    param_values(config): the current value of every parameter in ``parameters``.
    diag_values(diag): the values of ``signals`` for one diagnostics record
        (``diag`` None before the first tick: zeros).
    """

    name: str
    description: str
    parameters: ParamTable
    signals: tuple[Signal, ...]
    named_config: Callable[[str], Any]
    with_params: Callable[[Any, Mapping[str, float]], Any]
    build: Callable[[AircraftParams, Any, float], LongitudinalController]
    param_values: Callable[[Any], dict[str, float]]
    diag_values: Callable[[Any], tuple[float, ...]]
    #: The configuration record's type: an instance of it passed as ``config`` is used as it is.
    config_type: type | None = None
    #: Shown in result files ("paper-exact" / "default" / the controller's own label).
    config_label: Callable[[Any], str] = str
    #: Its whole tick is compiled (autopilot/tick/step.py: a paper scheme; TECS's energy loops stay
    #: in Python): such a flight takes a fraction of another's, so a batch starts the others
    #: first (the longest first: the cores stay busy to the end).
    compiled_tick: bool = False

    def __post_init__(self) -> None:
        if not self.name or not all(c.isalnum() or c in "-_" for c in self.name):
            raise ValueError(f"controller name {self.name!r}: letters, digits, '-' and '_'")
        names = [s.name for s in self.signals]
        if len(set(names)) != len(names):
            raise ValueError(f"controller {self.name}: a signal declared twice in {names}")

    def own_params(self, overrides: Mapping[str, float]) -> dict[str, float]:
        """The overrides that are parameters of this controller (a mission's [controller]
        table may hold those of every controller it flies)."""
        return {k: v for k, v in overrides.items() if k in self.parameters}

    def make_config(self, name: str, overrides: Mapping[str, float] | None = None) -> Any:
        """The named configuration with parameter overrides applied."""
        cfg = self.named_config(name)
        return self.with_params(cfg, overrides) if overrides else cfg

    def config_for(self, config: Any, overrides: Mapping[str, float] | None = None) -> Any:
        """``config`` as this controller's record: a name is built with the overrides, a
        record of :attr:`config_type` is used as it is."""
        if isinstance(config, str):
            return self.make_config(config, overrides)
        if self.config_type is not None and isinstance(config, self.config_type):
            return config
        raise ValueError(f"controller {self.name}: configuration must be a name or a "
                         f"{getattr(self.config_type, '__name__', 'record')}, got {config!r}")


_REGISTRY: dict[str, ControllerSpec] = {}


def register(spec: ControllerSpec) -> ControllerSpec:
    """Add a controller to the registry.

    ValueError if the name is taken (or is ``all``, which means every controller), if a
    parameter would shadow a vehicle parameter, or a signal a column of every flight.
    """
    from autopilot.core.parameters import ENVELOPE_PARAMS
    from autopilot.core.signals import FLAG_SIGNALS, STATE_SIGNALS, TRUTH_SIGNALS

    if spec.name in _REGISTRY or spec.name == "all":
        raise ValueError(f"a controller named {spec.name!r} is already registered"
                         if spec.name != "all" else "'all' means every controller: not a name")
    clash = sorted(set(spec.parameters.names) & set(ENVELOPE_PARAMS.names))
    if clash:
        raise ValueError(f"controller {spec.name}: parameters {clash} are vehicle parameters")
    base = {s.name for s in (*STATE_SIGNALS, *TRUTH_SIGNALS, *FLAG_SIGNALS)}
    clash = sorted({s.name for s in spec.signals} & base)
    if clash:
        raise ValueError(f"controller {spec.name}: signals {clash} are columns of every flight")
    _REGISTRY[spec.name] = spec
    return spec


def unregister(name: str) -> None:
    """Remove a controller (tests that register their own)."""
    _REGISTRY.pop(name, None)


def names() -> tuple[str, ...]:
    """Registered controller names, in registration order."""
    return tuple(_REGISTRY)


def get(name: str) -> ControllerSpec:
    """The controller called ``name``, or ValueError listing the registered ones."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; registered: {', '.join(_REGISTRY)}"
                         ) from None
