"""JSBSim's C++ objects behind a :class:`~autopilot.world.plant.FlywingPlant`, for
compiled code that steps the plant without Python (:mod:`autopilot.tick.step`).

The jsbsim wheel's extension module exports JSBSim's C++ symbols; three are used:
``JSBSim::FGFDMExec::Run()``, ``SGPropertyNode::getDoubleValue() const`` and
``SGPropertyNode::setDoubleValue(double)``.  The objects are the very ones the plant's Python
wrappers hold — one simulation, two ways in — so a compiled burst of ticks and a Python tick
see and change the same JSBSim state.

Where the C++ pointers sit in the Cython wrappers is jsbsim's private layout (1.3:
``FGFDMExec`` = object head, ``baseptr``, ``thisptr``, …; ``FGPropertyNode`` = head, its
vtable, the node pointer).  :func:`handles` checks it before anything is called through a
pointer read from it — the object sizes, ``baseptr == thisptr``, one vtable word shared by
every node and distinct node pointers — and then that every node read through C++ gives what
the Python wrapper gives.  Any mismatch (another jsbsim) gives ``None`` and the reason: the
flight then runs its ticks in Python, as before.  ``FLYWING_BURST=0`` switches it off.
"""

from __future__ import annotations

import ctypes
import importlib
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from autopilot.world import properties as P  # noqa: N812 - short catalogue alias

if TYPE_CHECKING:
    from autopilot.world.plant import FlywingPlant

ENV_SWITCH = "FLYWING_BURST"
_SYMBOLS = ("_ZN6JSBSim9FGFDMExec3RunEv", "_ZNK14SGPropertyNode14getDoubleValueEv",
            "_ZN14SGPropertyNode14setDoubleValueEd")
_HEAD = 16  # PyObject_HEAD on a 64-bit CPython
_EXEC_SIZE, _NODE_SIZE = _HEAD + 24, _HEAD + 16
#: The command properties, in the order a burst writes them (as ``set_command``).
COMMANDS = (P.ELEVATOR_CMD, P.THROTTLE_CMD, P.AILERON_CMD, P.RUDDER_CMD)
#: The wind properties (towards N, E, D; ft/s), as ``set_wind`` writes them.
WIND = (P.WIND_N, P.WIND_E, P.WIND_D)

I64 = NDArray[np.int64]


@dataclass(frozen=True)
class CxxHandles:
    """Addresses for :mod:`autopilot.tick.step`, valid in this process while the plant lives.

    fns: (Run, getDoubleValue, setDoubleValue); fdm: the FGFDMExec; measured, commands, wind:
    the property nodes of the plant's measurement (in ``MEASURED``'s order), of
    :data:`COMMANDS` and of :data:`WIND`.
    """

    fns: I64
    fdm: int
    measured: I64
    commands: I64
    wind: I64


def switched_off() -> bool:
    """``FLYWING_BURST=0`` (or off/no/false)."""
    return os.environ.get(ENV_SWITCH, "").strip().lower() in ("0", "off", "no", "false")


def _word(obj: object, offset: int) -> int:
    return int(ctypes.c_void_p.from_address(id(obj) + offset).value or 0)


def handles(plant: FlywingPlant) -> tuple[CxxHandles | None, str]:
    """The plant's C++ addresses, or None and why they cannot be used (see the module)."""
    from autopilot.world.plant import MEASURED

    if switched_off():
        return None, f"switched off ({ENV_SWITCH}=0)"
    import jsbsim

    try:
        lib = ctypes.CDLL(importlib.import_module("jsbsim._jsbsim").__file__)
        addrs = [int(ctypes.cast(getattr(lib, s), ctypes.c_void_p).value or 0)
                 for s in _SYMBOLS]
    except (AttributeError, ImportError, OSError) as e:
        return None, f"jsbsim's library does not export what a burst calls ({e})"
    fdm = plant._fdm
    if (type(fdm).__basicsize__ != _EXEC_SIZE or jsbsim.FGPropertyNode.__basicsize__ != _NODE_SIZE
            or _word(fdm, _HEAD) != _word(fdm, _HEAD + 8) or not _word(fdm, _HEAD + 8)):
        return None, f"jsbsim {jsbsim.__version__}'s object layout is not the one known here"
    nodes = {name: plant._node[name] for name in plant._node}
    if (len({_word(n, _HEAD) for n in nodes.values()}) != 1
            or len({_word(n, _HEAD + 8) for n in nodes.values()}) != len(nodes)
            or not all(_word(n, _HEAD + 8) for n in nodes.values())):
        return None, f"jsbsim {jsbsim.__version__}'s property nodes are not laid out as known"
    get = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_void_p)(addrs[1])

    def ptrs(props: Any) -> I64:
        return np.array([_word(plant._node[p.name], _HEAD + 8) for p in props], dtype=np.int64)

    measured = ptrs(MEASURED)
    for p, addr in zip(MEASURED, measured, strict=True):
        py = plant._node[p.name].get_double_value()
        c = get(int(addr))
        if not (c == py or (c != c and py != py)):  # NaN reads as NaN both ways
            return None, f"{p.name} read through C++ ({c!r}) differs from Python ({py!r})"
    return CxxHandles(np.array(addrs, dtype=np.int64), _word(fdm, _HEAD + 8), measured,
                      ptrs(COMMANDS), ptrs(WIND)), ""
