"""Longitudinal controllers behind one interface, and the registry that names them.

``from autopilot import controllers; controllers.get("ccntsm-hsmo")`` gives a
:class:`~autopilot.controllers.base.ControllerSpec`; :func:`names` lists every
registered controller (the CLI's choices, ``--controller all``).  The paper's
four schemes are registered by :mod:`autopilot.controllers.paper.registry`, the TECS baseline by
:mod:`autopilot.controllers.tecs.registry`; see
:mod:`autopilot.controllers.base` for how to add one.
"""

from autopilot.controllers.base import (
    ControllerSpec,
    Diagnostics,
    LongitudinalController,
    get,
    names,
    register,
    unregister,
)
from autopilot.controllers.paper import registry as _paper  # noqa: F401  (registers the paper's schemes)
from autopilot.controllers.tecs import registry as _tecs  # noqa: F401  (registers the TECS baseline)

__all__ = ["ControllerSpec", "Diagnostics", "LongitudinalController", "get", "names",
           "register", "unregister"]
