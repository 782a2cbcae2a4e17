"""The world's per-tick arithmetic (autopilot/tick/plant_terms.py) against independent
computations: the measurement from JSBSim's raw reads checked with rotation matrices and
vector norms instead of the expanded formulas, the V̇ filter against its difference equation
stepped here, and the envelope's test at and just beyond each of its bounds.  The plant, the
envelope and a burst all call these functions, so these checks hold for all three."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.core.units import FT_TO_M, SLUGFT3_TO_KGM3
from autopilot.tick import plant_terms as pt
from autopilot.world.envelope import Envelope


def _rot_body_to_ned(phi: float, theta: float, psi: float) -> np.ndarray:
    """R = Rz(ψ)·Ry(θ)·Rx(φ): body-axis vectors to NED (aerospace 3-2-1 order)."""
    cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                              math.cos(psi), math.sin(psi))
    rx = np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]])
    ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
    rz = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _raw(rng: np.random.Generator, t: float) -> np.ndarray:
    raw = np.zeros(pt.RAW_SIZE)
    names = pt.RAW_ORDER
    val = dict(SIM_TIME=t, H_SL=rng.uniform(0, 3000), VT=rng.uniform(30, 120),
               VN=rng.normal(0, 60), VE=rng.normal(0, 60), VD=rng.normal(0, 10),
               TOTAL_WIND_N=rng.normal(0, 20), TOTAL_WIND_E=rng.normal(0, 20),
               TOTAL_WIND_D=rng.normal(0, 3), ALPHA=rng.uniform(-0.3, 0.5), Q=rng.normal(),
               THROTTLE_POS=rng.uniform(), THROTTLE_RATE=rng.normal(),
               THETA=rng.uniform(-1.2, 1.2), PHI=rng.uniform(-1.5, 1.5),
               PSI=rng.uniform(-3, 3), P=rng.normal(), R=rng.normal(),
               BETA=rng.uniform(-0.3, 0.3), RHO=rng.uniform(0.0015, 0.0024),
               LAT=rng.uniform(-1, 1), LON=rng.uniform(-3, 3), ACC_PILOT_X=rng.normal(0, 10),
               ACC_PILOT_Y=rng.normal(0, 10), ACC_PILOT_Z=rng.normal(-32, 10),
               GRAVITY=rng.uniform(31.5, 32.5))
    for i, n in enumerate(names):
        raw[i] = val[n]
    return raw


def test_the_measurement_is_the_physics_of_its_raw_reads() -> None:
    rng = np.random.default_rng(26)
    m = np.zeros(pt.M_SIZE)
    vf = pt.vfilt_reset()
    idx = {n: i for i, n in enumerate(pt.RAW_ORDER)}
    for k in range(400):
        raw = _raw(rng, 0.001 * k)
        pt.measure_raw(raw, m, vf)
        g = lambda n, raw=raw: float(raw[idx[n]])  # noqa: E731
        f = np.array([g("ACC_PILOT_X"), g("ACC_PILOT_Y"), g("ACC_PILOT_Z")])
        # Ḧ: the specific force rotated to NED, its down component, plus gravity, upward
        down = (_rot_body_to_ned(g("PHI"), g("THETA"), g("PSI")) @ f)[2]
        assert m[pt.M_HDD] == pytest.approx(-(down + g("GRAVITY")) * FT_TO_M, abs=1e-9)
        # γ of the air-relative velocity
        vel = np.array([g("VN"), g("VE"), g("VD")]) * FT_TO_M
        air = vel - np.array([g("TOTAL_WIND_N"), g("TOTAL_WIND_E"), g("TOTAL_WIND_D")]) * FT_TO_M
        assert m[pt.M_GAM] == pytest.approx(math.atan2(-air[2], np.linalg.norm(air[:2])),
                                            abs=1e-12)
        # units at the edge, and the pass-through values
        assert m[pt.M_H] == pytest.approx(g("H_SL") * 0.3048, rel=1e-15)
        assert m[pt.M_V] == pytest.approx(g("VT") * 0.3048, rel=1e-15)
        assert m[pt.M_RHO] == pytest.approx(g("RHO") * 515.3788183931961, rel=1e-15)
        assert (m[pt.M_VN], m[pt.M_VE], m[pt.M_VD]) == pytest.approx(tuple(vel), rel=1e-15)
        for name, j in (("ALPHA", pt.M_ALPHA), ("THETA", pt.M_THETA), ("PHI", pt.M_PHI),
                        ("PSI", pt.M_PSI), ("BETA", pt.M_BETA), ("Q", pt.M_Q),
                        ("LAT", pt.M_LAT), ("THROTTLE_POS", pt.M_THR)):
            assert m[j] == g(name)
    assert pytest.approx(14.593902937206364 / 0.3048 ** 3, rel=1e-15) == SLUGFT3_TO_KGM3


def test_v_dot_is_the_inertial_share_plus_the_filtered_wind_share() -> None:
    """V̇ = a_w + w with a_w the specific force along the wind-axis x (a unit vector built
    here from α, β) less g·sin γ, and w a first-order filter (τ = V_DOT_WIND_TAU_S) of
    (ΔV/Δt − a_w); a repeated time leaves the filter as it was."""
    rng = np.random.default_rng(31)
    m = np.zeros(pt.M_SIZE)
    vf = pt.vfilt_reset()
    idx = {n: i for i, n in enumerate(pt.RAW_ORDER)}
    w, last_t, last_v = 0.0, -math.inf, math.nan
    t = 0.0
    for k in range(300):
        t += 0.0 if k % 11 == 5 else 0.002
        raw = _raw(rng, t)
        pt.measure_raw(raw, m, vf)
        g = lambda n, raw=raw: float(raw[idx[n]])  # noqa: E731
        a, b = g("ALPHA"), g("BETA")
        x_wind = np.array([math.cos(a) * math.cos(b), math.sin(b), math.sin(a) * math.cos(b)])
        f = np.array([g("ACC_PILOT_X"), g("ACC_PILOT_Y"), g("ACC_PILOT_Z")])
        a_w = (f @ x_wind) * FT_TO_M - g("GRAVITY") * FT_TO_M * math.sin(m[pt.M_GAM])
        v = g("VT") * FT_TO_M
        if t > last_t:
            if math.isfinite(last_v):
                dt = t - last_t
                w += ((v - last_v) / dt - a_w - w) * min(1.0, dt / pt.V_DOT_WIND_TAU_S)
            last_t, last_v = t, v
        assert m[pt.M_VDOT] == pytest.approx(a_w + w, rel=1e-9, abs=1e-9), k
        assert (vf[0], vf[2]) == pytest.approx((last_t, w), rel=1e-9, abs=1e-9)


def _code(env: Envelope, terrain: float, **state: float) -> int:
    base = dict(h_m=100.0, v_mps=25.0, gamma_rad=0.0, alpha_rad=0.05, q_radps=0.0,
                throttle_pos=0.5, throttle_rate_ps=0.0, theta_rad=0.0, phi_rad=0.0)
    base.update(state)
    m = np.zeros(pt.M_SIZE)
    for name, v in base.items():
        m[pt.M_FIELDS.index(name)] = v
    return int(pt.envelope_code(m, env.vector(terrain)))


@pytest.mark.parametrize(("state", "code"), [
    ({}, pt.ENV_INSIDE),
    ({"v_mps": 8.0}, pt.ENV_INSIDE), ({"v_mps": 60.0}, pt.ENV_INSIDE),  # bounds are inside
    ({"v_mps": math.nextafter(8.0, 0.0)}, pt.ENV_AIRSPEED),
    ({"v_mps": math.nextafter(60.0, 99.0)}, pt.ENV_AIRSPEED),
    ({"gamma_rad": math.radians(60.0)}, pt.ENV_INSIDE),
    ({"gamma_rad": -math.nextafter(math.radians(60.0), 9.0)}, pt.ENV_GAMMA),
    ({"alpha_rad": math.radians(-20.0)}, pt.ENV_INSIDE),
    ({"alpha_rad": math.nextafter(math.radians(35.0), 9.0)}, pt.ENV_ALPHA),
    ({"h_m": 3.5}, pt.ENV_INSIDE), ({"h_m": math.nextafter(3.5, 0.0)}, pt.ENV_GROUND),
    ({"h_m": 5000.0}, pt.ENV_INSIDE), ({"h_m": 5000.01}, pt.ENV_CEILING),
    ({"theta_rad": math.nan}, pt.ENV_NONFINITE), ({"q_radps": math.inf}, pt.ENV_NONFINITE),
    # the first bound passed is the one named: non-finite, airspeed, γ, α, ground, ceiling
    ({"v_mps": 5.0, "gamma_rad": 2.0, "h_m": -1.0}, pt.ENV_AIRSPEED),
    ({"gamma_rad": 2.0, "alpha_rad": 1.0}, pt.ENV_GAMMA),
])
def test_the_envelope_test_at_and_beyond_each_bound(state: dict[str, float], code: int) -> None:
    env = Envelope()
    assert _code(env, 3.0, **state) == code
    from autopilot.core.messages import Measurement

    base = dict(h_m=100.0, v_mps=25.0, gamma_rad=0.0, alpha_rad=0.05, q_radps=0.0,
                throttle_pos=0.5, throttle_rate_ps=0.0)
    said = env.violation(Measurement(t_s=0.0, **(base | state)), 3.0)  # the Python API
    assert (said is None) == (code == pt.ENV_INSIDE), said


def test_the_envelope_says_which_bound_in_words() -> None:
    env = Envelope()
    m = np.zeros(pt.M_SIZE)
    m[pt.M_V] = 7.5
    assert env.cause(pt.ENV_AIRSPEED, m) == "airspeed 7.50 m/s outside [8.0, 60.0]"
    m[pt.M_H] = 1.25
    assert env.cause(pt.ENV_GROUND, m) == "altitude 1.25 m: ground contact"


def test_the_true_derivatives_are_backward_differences_less_the_reference() -> None:
    """On Ḣ = sin t and V = 25 + t³/6 at 1 kHz the chain's Ḧ, H⁽³⁾, V̇, V̈ are numpy's
    repeated backward differences of the samples, the values subtract the reference's
    derivatives, and D subtracts the known input of the tick before."""
    from autopilot.core.messages import LongitudinalReference, Measurement
    from autopilot.world.sim import TruthDerivatives

    dt = 1e-3
    td = TruthDerivatives(dt)
    t = np.arange(200) * dt
    hd, v = np.sin(t), 25.0 + t ** 3 / 6.0
    ref = LongitudinalReference(0.0, 0.1, 0.2, 0.3, 0.4, 25.0, 0.5, 0.6, 0.7)
    known = [(0.01 * k, -0.02 * k) for k in range(len(t))]
    for k in range(len(t)):
        td.update(Measurement(float(t[k]), 100.0, float(v[k]), 0.0, 0.0, 0.0, 0.5, 0.0,
                              vd_mps=-float(hd[k])), ref,
                  known[k])
        if k < 4:
            assert td.values[1:] == (0.0,) * 6
    d1h, d2h, d3h = (np.diff(hd, n) / dt ** n for n in (1, 2, 3))
    d1v, d2v, d3v = (np.diff(v, n) / dt ** n for n in (1, 2, 3))
    e = td.values
    assert e[0] == pytest.approx(hd[-1] - 0.1, abs=1e-12)
    assert e[1] == pytest.approx(d1h[-1] - 0.2, rel=1e-6)
    assert e[2] == pytest.approx(d2h[-1] - 0.3, rel=1e-4)
    assert e[3] == pytest.approx(d1v[-1] - 0.5, rel=1e-6)
    assert e[4] == pytest.approx(d2v[-1] - 0.6, rel=1e-4)
    assert e[5] == pytest.approx(d3h[-1] - 0.4 - known[-2][0], rel=1e-3, abs=1e-3)
    assert e[6] == pytest.approx(d3v[-1] - 0.7 - known[-2][1], rel=1e-3, abs=1e-3)


def test_the_wind_is_its_terms_summed_as_the_mission_file_says() -> None:
    """A constant, a sine from its start and a step from its time, written out here from
    the mission format's words (docs: [[wind]]), against Scenario's sum; turbulence adds
    nothing to the steady wind; the vector JSBSim gets puts the headwind against the
    azimuth."""
    from autopilot.tick.wind import wind_vector
    from autopilot.world.scenario import Scenario, WindTerm

    terms = (WindTerm("constant", headwind_mps=2.0, ned_mps=(0.5, -0.25, 0.1)),
             WindTerm("sine", amplitude_mps=3.0, omega_radps=1.3, phase_rad=0.4, start_s=2.0),
             WindTerm("step", headwind_mps=-1.5, ned_mps=(0.0, 4.0, 0.0), at_s=5.0),
             WindTerm("turbulence", severity=3, wind_at_6m_mps=5.0))
    sc = Scenario(terms, ())
    for t in np.linspace(0.0, 10.0, 1001):
        want_h = 2.0 + (3.0 * math.sin(1.3 * t + 0.4) if t >= 2.0 else 0.0) \
            + (-1.5 if t >= 5.0 else 0.0)
        want_ned = (0.5, -0.25 + (4.0 if t >= 5.0 else 0.0), 0.1)
        assert sc.headwind(float(t)) == pytest.approx(want_h, abs=1e-12), t
        assert sc.wind_ned(float(t)) == pytest.approx(want_ned, abs=1e-12), t
    az = 0.7
    wn, we, wd = wind_vector(3.0, 1.0, 2.0, -0.5, math.cos(az), math.sin(az))
    # a headwind blows against the nose: towards the azimuth's opposite
    assert (wn, we, wd) == pytest.approx((1.0 - 3.0 * math.cos(az), 2.0 - 3.0 * math.sin(az),
                                          -0.5), abs=1e-15)


def test_the_counters_count_saturated_ticks_their_longest_run_and_guard_ticks() -> None:
    """Against itertools.groupby over a random pattern of saturated and guarded ticks."""
    import itertools

    from autopilot.tick.metrics import C_GUARD, C_LONGEST, C_SAT, COUNTERS_SIZE, count_tick

    rng = np.random.default_rng(9)
    sat = (rng.random(5000) < 0.3).tolist()
    guard = (rng.random(5000) < 0.1).tolist()
    c = np.zeros(COUNTERS_SIZE)
    for s, g in zip(sat, guard, strict=True):
        count_tick(c, s, g)
    runs = [len(list(grp)) for key, grp in itertools.groupby(sat) if key]
    assert c[C_SAT] == sum(sat) and c[C_GUARD] == sum(guard) and c[C_LONGEST] == max(runs)


def test_the_rows_head_is_the_state_the_command_the_wind_and_the_errors() -> None:
    """row_head's columns against the schema's names, each from its definition: position
    north/east on the sphere (radius EARTH_R_M) about home, the headwind as minus the
    wind's component along the heading, feet to metres at the edge."""
    from autopilot.controllers.paper import registry
    from autopilot.core.frames import EARTH_R_M
    from autopilot.core.signals import flight_schema
    from autopilot.tick.row import ROW_HEAD, row_head

    names = flight_schema(registry.CCNTSM_SIGNALS).names[:ROW_HEAD]
    rng = np.random.default_rng(4)
    raw = _raw(rng, 1.0)
    m = np.zeros(pt.M_SIZE)
    pt.measure_raw(raw, m, pt.vfilt_reset())
    row = np.zeros(ROW_HEAD)
    lat0, lon0 = m[pt.M_LAT] - 1e-4, m[pt.M_LON] + 2e-4
    row_head(row, m, raw, 1.0, 101.0, 24.0, -0.05, 0.4, 0.01, 0.0, 0.8, 1.0, lat0, lon0,
             math.cos(lat0))
    got = dict(zip(names, row.tolist(), strict=True))
    psi = m[pt.M_PSI]
    wn, we = raw[pt.RAW_ORDER.index("TOTAL_WIND_N")] * FT_TO_M, \
        raw[pt.RAW_ORDER.index("TOTAL_WIND_E")] * FT_TO_M
    assert got["t_s"] == 1.0 and got["h_m"] == m[pt.M_H]
    assert got["x_n_m"] == pytest.approx(1e-4 * EARTH_R_M, rel=1e-9)
    assert got["y_e_m"] == pytest.approx(-2e-4 * EARTH_R_M * math.cos(lat0), rel=1e-9)
    assert got["e_h_m"] == pytest.approx(m[pt.M_H] - 101.0, abs=1e-12)
    assert got["e_v_mps"] == pytest.approx(m[pt.M_V] - 24.0, abs=1e-12)
    along = np.array([math.cos(psi), math.sin(psi)]) @ np.array([wn, we])
    assert got["wind_along_mps"] == pytest.approx(-along, abs=1e-12)
    wd = raw[pt.RAW_ORDER.index("TOTAL_WIND_D")] * FT_TO_M
    assert (got["wind_n_mps"], got["wind_e_mps"], got["wind_d_mps"]) == (wn, we, wd)
    for name, j in (("gamma_rad", pt.M_GAM), ("alpha_rad", pt.M_ALPHA), ("q_radps", pt.M_Q),
                    ("theta_rad", pt.M_THETA), ("phi_rad", pt.M_PHI), ("psi_rad", pt.M_PSI),
                    ("throttle_pos", pt.M_THR), ("throttle_rate_ps", pt.M_THRD),
                    ("v_mps", pt.M_V)):
        assert got[name] == m[j], name
    assert (got["h_ref_m"], got["v_ref_mps"], got["aileron_cmd_rad"],
            got["rudder_cmd_rad"], got["throttle_eff"]) == (101.0, 24.0, 0.01, 0.0, 1.0)
    assert (got["elevator_cmd_rad"], got["throttle_cmd"], got["elevator_eff"]) == (-0.05, 0.4, 0.8)
