"""The battery's per-tick step, written once: the pack's charge, voltage and current from
the power the motor draws, and its monitor's failsafe level (:func:`battery_tick`).

The battery is one vector, :data:`BATT`: the pack (cells, capacity, internal resistance, the
propulsion's efficiency, the avionics' draw), the propeller law's constants, the monitor's
thresholds (ArduPilot's BATT_LOW_* / BATT_CRT_*), then its state.
:class:`autopilot.world.battery.Battery` packs it.  The flight and a burst
(:mod:`autopilot.tick.step`) call :func:`battery_tick` at the start of every tick on the
true state at t; a change of the failsafe level is decided in Python (the event, the
action), at the tick it happens, and a burst leaves that tick to Python.

The model (docs/battery.md):

* power: the paper's thrust law T = ½ρ·Sp·Cp·(Ve² − V²), Ve = KT·δT, is momentum
  theory's actuator disk, whose power is T·(V + Ve)/2 (the thrust times the mean speed of
  the air through the disk); the pack gives that over the propulsion's efficiency (motor,
  controller and the propeller's profile losses), plus the avionics, and nothing while the
  thrust is ≤ 0 (no regeneration);
* voltage: the cells' open-circuit voltage from a LiPo resting-voltage curve of the state
  of charge (:data:`OCV_SOC`, :data:`OCV_V`), less the current through the pack's internal
  resistance (V = Voc − I·R with P = V·I, solved for I); a draw beyond the pack's
  maximum power (Voc²/4R) is held at it;
* charge: the current integrated over the tick (rectangle rule on the state at t).

The pack does not change the thrust: the paper's law has no voltage in it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from autopilot.tick import native as _native
from autopilot.tick.kernel import Layout

Vec = NDArray[np.float64]

_compile, COMPILED = _native.compiler()

#: The battery vector: the pack (cells in series; capacity, A·h; internal resistance of the
#: pack, Ω; the propulsion's efficiency, electrical to disk power; the avionics' draw, W),
#: the propeller law's ½·Sp·Cp (m²) and KT (m/s), the monitor's thresholds (V, A·h left;
#: 0: that check off), the low-voltage timer (s), which voltage the monitor checks (0: the
#: terminal voltage, 1: the resting voltage, sag compensated: ArduPilot's BATT_FS_VOLTSRC),
#: then the state: charge used (A·h), energy used (W·h), terminal voltage (V), current (A),
#: resting voltage (V), electrical power (W), how long the voltage has been below the low
#: and the critical threshold (s), the failsafe level (LEVEL_*), the level the flight last
#: acted on, and whether the pack is modelled at all (0: no battery).
BATT = Layout("battery", (
    ("cells", 1), ("capacity_ah", 1), ("r_ohm", 1), ("efficiency", 1), ("avionics_w", 1),
    ("half_sp_cp_m2", 1), ("k_motor_mps", 1),
    ("low_v", 1), ("crt_v", 1), ("low_ah", 1), ("crt_ah", 1), ("low_timer_s", 1),
    ("sag_comp", 1),
    ("used_ah", 1), ("energy_wh", 1), ("v", 1), ("i_a", 1), ("v_rest", 1), ("p_w", 1),
    ("low_for_s", 1), ("crt_for_s", 1), ("level", 1), ("acted", 1), ("on", 1)))
B_CELLS, B_CAP, B_R, B_EFF, B_AVIONICS = (BATT["cells"], BATT["capacity_ah"], BATT["r_ohm"],
                                          BATT["efficiency"], BATT["avionics_w"])
B_HALF_SPCP, B_KT = BATT["half_sp_cp_m2"], BATT["k_motor_mps"]
B_LOW_V, B_CRT_V, B_LOW_AH, B_CRT_AH = (BATT["low_v"], BATT["crt_v"], BATT["low_ah"],
                                        BATT["crt_ah"])
B_TIMER, B_SAG = BATT["low_timer_s"], BATT["sag_comp"]
B_USED, B_ENERGY, B_V, B_I, B_V_REST, B_P = (BATT["used_ah"], BATT["energy_wh"], BATT["v"],
                                             BATT["i_a"], BATT["v_rest"], BATT["p_w"])
B_LOW_FOR, B_CRT_FOR, B_LEVEL, B_ACTED, B_ON = (BATT["low_for_s"], BATT["crt_for_s"],
                                                BATT["level"], BATT["acted"], BATT["on"])

#: The row's battery columns (autopilot.core.signals.BATTERY_SIGNALS): V, A, mAh used, level.
BATTERY_COLUMNS = 4

#: The monitor's failsafe levels (ArduPilot's AP_BattMonitor: they only ever rise).
LEVEL_OK, LEVEL_LOW, LEVEL_CRITICAL = 0, 1, 2
#: What :func:`battery_tick` returns.
BATT_SAME, BATT_CHANGED = 0, 1

#: A LiPo cell's resting (open-circuit) voltage against its state of charge: a typical
#: discharge chart's points (4.20 V full; 3.7 V nominal near half; the knee below 10 %).
OCV_SOC = (0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
OCV_V = (3.27, 3.61, 3.69, 3.73, 3.77, 3.79, 3.82, 3.87, 3.92, 3.98, 4.06, 4.20)


@_compile
def cell_ocv(soc: float) -> float:
    """A cell's resting voltage (V) at state of charge ``soc`` (0 … 1, clipped)."""
    if soc <= OCV_SOC[0]:
        return OCV_V[0]
    for j in range(1, len(OCV_SOC)):
        if soc <= OCV_SOC[j]:
            w = (soc - OCV_SOC[j - 1]) / (OCV_SOC[j] - OCV_SOC[j - 1])
            return OCV_V[j - 1] + w * (OCV_V[j] - OCV_V[j - 1])
    return OCV_V[len(OCV_V) - 1]


@_compile
def pack_current(v_oc: float, r_ohm: float, p_w: float) -> float:
    """The current (A) that draws ``p_w`` from a pack of resting voltage ``v_oc`` and
    internal resistance ``r_ohm``: the smaller root of R·I² − Voc·I + P = 0 (held at the
    pack's maximum power, I = Voc/2R, beyond it)."""
    if p_w <= 0.0:
        return 0.0
    if r_ohm <= 0.0:
        return p_w / v_oc
    disc = v_oc * v_oc - 4.0 * r_ohm * p_w
    if disc <= 0.0:
        return v_oc / (2.0 * r_ohm)
    return 2.0 * p_w / (v_oc + math.sqrt(disc))  # (the smaller root, without cancellation)


@_compile
def disk_power_w(half_sp_cp_m2: float, k_motor_mps: float, rho: float, tas_mps: float,
                 throttle_pos: float) -> float:
    """The propeller's power (W) at airspeed ``tas_mps`` and throttle position δT: the thrust
    of the paper's law times the mean speed through the disk, (V + KT·δT)/2; 0 at a thrust
    ≤ 0."""
    ve = k_motor_mps * throttle_pos
    thrust = half_sp_cp_m2 * rho * (ve * ve - tas_mps * tas_mps)
    if thrust <= 0.0:
        return 0.0
    return thrust * 0.5 * (tas_mps + ve)


@_compile
def battery_tick(bv: Vec, rho: float, tas_mps: float, throttle_pos: float, dt: float,
                 commit_change: bool) -> int:
    """One tick of the pack ``bv`` (:data:`BATT`) drawing the motor's power at the true state
    (ρ kg/m³, V m/s, δT) for ``dt`` s: the voltage, current and power at t, then the charge
    and energy used over the tick, and the monitor's level.  BATT_CHANGED when the level
    rose above the one the flight last acted on (``bv[B_ACTED]``); then, unless
    ``commit_change``, ``bv`` is left as it was (a burst leaves that tick to Python)."""
    if bv[B_ON] == 0.0:
        return BATT_SAME
    cells = bv[B_CELLS]
    cap = bv[B_CAP]
    soc = 1.0 - bv[B_USED] / cap
    v_oc = cells * cell_ocv(soc)
    p = disk_power_w(bv[B_HALF_SPCP], bv[B_KT], rho, tas_mps, throttle_pos) / bv[B_EFF] \
        + bv[B_AVIONICS]
    r = bv[B_R]
    i = pack_current(v_oc, r, p)
    v = v_oc - i * r
    checked = v_oc if bv[B_SAG] != 0.0 else v
    left_ah = cap - bv[B_USED]
    low_for = bv[B_LOW_FOR] + dt if bv[B_LOW_V] > 0.0 and checked < bv[B_LOW_V] else 0.0
    crt_for = bv[B_CRT_FOR] + dt if bv[B_CRT_V] > 0.0 and checked < bv[B_CRT_V] else 0.0
    timer = bv[B_TIMER]
    level = bv[B_LEVEL]
    if (crt_for > timer and bv[B_CRT_V] > 0.0) or (bv[B_CRT_AH] > 0.0
                                                   and left_ah < bv[B_CRT_AH]):
        level = max(level, LEVEL_CRITICAL)
    elif (low_for > timer and bv[B_LOW_V] > 0.0) or (bv[B_LOW_AH] > 0.0
                                                     and left_ah < bv[B_LOW_AH]):
        level = max(level, LEVEL_LOW)
    changed = level > bv[B_ACTED]
    if changed and not commit_change:
        return BATT_CHANGED
    bv[B_V], bv[B_I], bv[B_V_REST], bv[B_P] = v, i, v_oc, v * i
    bv[B_USED] += i * dt / 3600.0
    bv[B_ENERGY] += v * i * dt / 3600.0
    bv[B_LOW_FOR], bv[B_CRT_FOR], bv[B_LEVEL] = low_for, crt_for, level
    return BATT_CHANGED if changed else BATT_SAME


@_compile
def battery_row(bv: Vec, out: Vec) -> None:
    """The battery's row columns (:data:`BATTERY_COLUMNS`) into ``out``: the terminal voltage
    (V), the current (A), the charge used (mAh) and the monitor's level."""
    out[0], out[1], out[2], out[3] = bv[B_V], bv[B_I], bv[B_USED] * 1000.0, bv[B_LEVEL]
