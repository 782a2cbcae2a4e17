"""The flight's battery: the simulated pack and its monitor's thresholds, as a record (a
mission's ``[battery]`` table, the BATT_* parameters) and as the vector the tick steps
(:mod:`autopilot.tick.battery`).

The default pack is a 6S LiPo of 16 A·h (≈ 355 W·h), sized for about an hour of level
flight of the paper's 13.5 kg wing at 25 m/s (≈ 350 W: docs/battery.md): the internal
resistance is a pack of good cells and its wiring (≈ 3 mΩ a cell), the efficiency a motor
(≈ 85 %), its controller (≈ 97 %) and a propeller's profile losses (≈ 85 %) together.  These
are typical values, not a measured pack's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from autopilot.core.parameters import BATTERY_PARAMS
from autopilot.model.params import AircraftParams
from autopilot.tick.battery import (
    B_AVIONICS,
    B_CAP,
    B_CELLS,
    B_CRT_AH,
    B_CRT_V,
    B_EFF,
    B_HALF_SPCP,
    B_KT,
    B_LOW_AH,
    B_LOW_V,
    B_ON,
    B_R,
    B_SAG,
    B_TIMER,
    B_USED,
    B_V,
    B_V_REST,
    BATT,
    cell_ocv,
)

#: The pack's own keys in a mission's [battery] table (besides the BATT_* parameters), with
#: their ranges and defaults.
PACK_KEYS: dict[str, tuple[float, float, float]] = {
    "cells": (1.0, 14.0, 6.0),  # LiPo cells in series
    "resistance_ohm": (0.0, 1.0, 0.02),  # the pack's internal resistance and wiring
    "efficiency": (0.1, 1.0, 0.70),  # electrical power to the propeller disk's power
    "avionics_w": (0.0, 500.0, 5.0),  # what the rest draws
    "charge": (0.0, 1.0, 1.0),  # the state of charge at the start (1: full)
}


def battery_values(values: Mapping[str, float]) -> dict[str, float]:
    """BATTERY_PARAMS values by name, the missing ones at their defaults; ValueError names a
    bad one (its range; the actions and the voltage source are whole numbers)."""
    v = {p.name: p.default for p in BATTERY_PARAMS}
    v.update(BATTERY_PARAMS.check(values))
    for name in ("BATT_FS_VOLTSRC", "BATT_FS_LOW_ACT", "BATT_FS_CRT_ACT"):
        if v[name] not in (0.0, 1.0):
            raise ValueError(f"{name} must be 0 or 1, got {v[name]:g}")
    if v["BATT_CRT_VOLT"] > 0.0 and v["BATT_CRT_VOLT"] > v["BATT_LOW_VOLT"] > 0.0:
        raise ValueError(f"BATT_CRT_VOLT ({v['BATT_CRT_VOLT']:g} V) must not be above "
                         f"BATT_LOW_VOLT ({v['BATT_LOW_VOLT']:g} V)")
    return v


@dataclass(frozen=True, slots=True)
class Battery:
    """A pack (``pack``: :data:`PACK_KEYS`, missing ones at their defaults) and its
    monitor's BATTERY_PARAMS ``values``; ``enabled`` False (the default: a mission without
    a [battery] table, the paper's among them): the flight has no battery."""

    pack: Mapping[str, float] = field(default_factory=dict)
    values: Mapping[str, float] = field(default_factory=dict)
    enabled: bool = False

    def __post_init__(self) -> None:
        pack = {k: d for k, (_, _, d) in PACK_KEYS.items()}
        for k, x in self.pack.items():
            if k not in PACK_KEYS:
                raise ValueError(f"unknown battery key {k!r}; known: {', '.join(PACK_KEYS)}")
            lo, hi, _ = PACK_KEYS[k]
            if not (isinstance(x, (int, float)) and math.isfinite(x) and lo <= x <= hi):
                raise ValueError(f"battery {k} must be in [{lo:g}, {hi:g}], got {x!r}")
            pack[k] = float(x)
        if pack["cells"] != int(pack["cells"]):
            raise ValueError(f"battery cells must be a whole number, got {pack['cells']:g}")
        object.__setattr__(self, "pack", pack)
        object.__setattr__(self, "values", battery_values(self.values))

    def with_values(self, values: Mapping[str, float]) -> Battery:
        """This battery with some BATTERY_PARAMS changed (ValueError: a bad one)."""
        return Battery(self.pack, {**self.values, **values}, self.enabled)

    @property
    def capacity_ah(self) -> float:
        """BATT_CAPACITY in A·h."""
        return self.values["BATT_CAPACITY"] / 1000.0

    def vector(self, aircraft: AircraftParams) -> NDArray[np.float64]:
        """The pack at the start, as the tick steps it (:data:`autopilot.tick.battery.BATT`),
        drawing the power of ``aircraft``'s propeller law."""
        bv = np.zeros(BATT.size)
        self.configure(bv, aircraft)
        p = self.pack
        bv[B_USED] = (1.0 - p["charge"]) * self.capacity_ah
        bv[B_V] = bv[B_V_REST] = p["cells"] * cell_ocv(p["charge"])
        return bv

    def configure(self, bv: NDArray[np.float64], aircraft: AircraftParams) -> None:
        """Write this battery's pack and thresholds into ``bv``, keeping its state (a
        parameter changed in flight)."""
        p, v = self.pack, self.values
        bv[B_ON] = 1.0 if self.enabled else 0.0
        bv[B_CELLS], bv[B_CAP], bv[B_R] = p["cells"], self.capacity_ah, p["resistance_ohm"]
        bv[B_EFF], bv[B_AVIONICS] = p["efficiency"], p["avionics_w"]
        bv[B_HALF_SPCP] = 0.5 * aircraft.prop_area_m2 * aircraft.c_prop
        bv[B_KT] = aircraft.k_motor_mps
        bv[B_LOW_V], bv[B_CRT_V] = v["BATT_LOW_VOLT"], v["BATT_CRT_VOLT"]
        bv[B_LOW_AH], bv[B_CRT_AH] = v["BATT_LOW_MAH"] / 1000.0, v["BATT_CRT_MAH"] / 1000.0
        bv[B_TIMER], bv[B_SAG] = v["BATT_LOW_TIMER"], v["BATT_FS_VOLTSRC"]


__all__ = ["PACK_KEYS", "Battery", "battery_values"]
