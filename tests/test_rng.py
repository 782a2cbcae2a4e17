"""The counter-based noise streams (autopilot/tick/rng.py): the hash against an independent
implementation, compiled against interpreted, the draws' distribution and independence,
and the promise the sensors make with them — one sensor's noise does not depend on the
others."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy import stats

from autopilot.core.messages import Measurement
from autopilot.tick import rng
from autopilot.world.sensors.presets import SensorSpec
from autopilot.world.sensors.suite import SensorSuite

N = 100_000


def _mix32_numpy(x: np.ndarray) -> np.ndarray:
    """lowbias32 in numpy's wrapping uint32 arithmetic: no masks, another implementation."""
    x = x.astype(np.uint32)
    x ^= x >> np.uint32(16)
    x *= np.uint32(0x7FEB352D)
    x ^= x >> np.uint32(15)
    x *= np.uint32(0x846CA68B)
    x ^= x >> np.uint32(16)
    return x


def _py(fn: Any) -> Any:
    return getattr(fn, "py_func", fn)  # numba's dispatcher keeps the Python function


def test_the_hash_is_lowbias32_bit_for_bit() -> None:
    xs = np.concatenate([np.arange(1000, dtype=np.uint64),
                         np.random.default_rng(3).integers(0, 2**32, 5000, dtype=np.uint64),
                         np.array([2**32 - 1, 2**31, 2**31 - 1], dtype=np.uint64)])
    want = _mix32_numpy(xs)
    got = np.array([rng.mix32(int(x)) for x in xs], dtype=np.uint64)
    assert np.array_equal(got, want.astype(np.uint64))
    # a bijection of 32 bits: no two of 100 000 consecutive inputs collide
    assert len(set(_mix32_numpy(np.arange(N)).tolist())) == N


@pytest.mark.parametrize("counter", [0, 1, 7, 2**31 - 1, 2**32, 2**32 + 5, 2**40 + 1,
                                     2**61 - 3])
def test_compiled_and_interpreted_draws_are_equal(counter: int) -> None:
    for seed in (0, 1, 2**33 + 9, -4):
        for stream in (0, 1, 0x5E4500):
            key = rng.stream_key(seed, stream)
            assert 0.0 <= key < 2.0**32 and key == int(key)
            assert rng.bits32(int(key), counter) == _py(rng.bits32)(int(key), counter)
            assert rng.normal(key, counter) == _py(rng.normal)(key, counter)
            assert rng.uniform(key, counter) == _py(rng.uniform)(key, counter)


def _normals(key: float, n: int = N, start: int = 0) -> np.ndarray:
    return np.array([rng.normal(key, c) for c in range(start, start + n)])


def test_normal_draws_are_standard_normal() -> None:
    """Mean, variance, skew and kurtosis within 4 standard errors, and a Kolmogorov–Smirnov
    test, for two streams (one of them at counters beyond 2³²)."""
    for key, start in ((rng.stream_key(0, 1), 0), (rng.stream_key(12345, 0x5E4508), 2**32)):
        z = _normals(key, start=start)
        se = 1.0 / math.sqrt(N)
        assert abs(z.mean()) < 4 * se
        assert abs(z.var() - 1.0) < 4 * math.sqrt(2.0) * se
        assert abs(stats.skew(z)) < 4 * math.sqrt(6.0) * se
        assert abs(stats.kurtosis(z)) < 4 * math.sqrt(24.0) * se
        assert stats.kstest(z, "norm").pvalue > 1e-3
        assert np.abs(z).max() < 6.9  # 32-bit uniforms: |z| ≤ √(−2 ln 2⁻³³)


def test_uniform_draws_fill_their_bins() -> None:
    u = np.array([rng.uniform(rng.stream_key(7, 3), c) for c in range(N)])
    assert u.min() > 0.0 and u.max() < 1.0
    counts, _ = np.histogram(u, bins=64, range=(0.0, 1.0))
    assert stats.chisquare(counts).pvalue > 1e-3


def test_draws_are_uncorrelated_along_a_stream_across_streams_and_across_seeds() -> None:
    """|r| < 4/√n for: lags 1, 2, 3 and 1000 of one stream (a three-axis sensor's axes are
    lags 1 and 2), neighbouring stream numbers of one seed, and one stream of neighbouring
    seeds."""
    lim = 4.0 / math.sqrt(N)
    z = _normals(rng.stream_key(0, 0x5E4500), N + 1000)
    for lag in (1, 2, 3, 1000):
        assert abs(np.corrcoef(z[:N], z[lag:lag + N])[0, 1]) < lim, lag
    others = [_normals(rng.stream_key(0, 0x5E4500 + j)) for j in (1, 2)] + \
        [_normals(rng.stream_key(s, 0x5E4500)) for s in (1, 2**32)]
    for o in others:
        assert abs(np.corrcoef(z[:N], o)[0, 1]) < lim
    assert len({rng.stream_key(s, j) for s in range(50) for j in range(50)}) == 2500


def _readings(spec: SensorSpec, seed: int, n: int = 2000) -> np.ndarray:
    """The readings (FRAME vectors) of n ticks of straight and level flight at 25 m/s."""
    dt = 0.01
    suite = SensorSuite(spec, dt, seed)
    out = []
    for k in range(n):
        m = Measurement(t_s=k * dt, h_m=100.0, v_mps=25.0, gamma_rad=0.0, alpha_rad=0.05,
                        q_radps=0.0, throttle_pos=0.3, throttle_rate_ps=0.0,
                        rho_kgm3=1.2, theta_rad=0.05, vn_mps=25.0)
        suite.read(m, (0.5, 0.0, -9.8))
        out.append(suite.frame_vec.copy())
    return np.array(out)


def test_a_sensors_noise_does_not_depend_on_the_other_sensors() -> None:
    """The same seed with the pitot and the GPS sampling at other rates: the gyros, the
    accelerometers, the AHRS and the baro read the same bits; the pitot's and GPS's do not;
    another seed changes every sensor."""
    from autopilot.tick.sensors import FRAME

    base = SensorSpec()
    other = SensorSpec(pitot_rate_hz=base.pitot_rate_hz / 2, gps_rate_hz=base.gps_rate_hz * 2)
    a, b, c = _readings(base, 4), _readings(other, 4), _readings(base, 5)
    same = [FRAME.offset[n] for n in ("gyro_p_radps", "gyro_q_radps", "gyro_r_radps",
                                      "acc_x_mps2", "acc_y_mps2", "acc_z_mps2", "baro_h_m",
                                      "ahrs_phi_rad", "ahrs_theta_rad", "ahrs_psi_rad")]
    assert np.array_equal(a[:, same], b[:, same])
    assert not np.array_equal(a[:, same], c[:, same])
    for n in ("pitot_v_mps", "gps_vn_mps"):
        j = FRAME.offset[n]
        assert not np.array_equal(a[:, j], b[:, j], equal_nan=True), n


def _noisy(amplitude: dict[str, float], kind: str = "uniform", seed: int = 7,
           n: int = 20_000) -> np.ndarray:
    """n measurements of one still truth through a [noise] table: (n, fields) array."""
    from dataclasses import astuple

    from autopilot.world.sensors.noise import AdditiveNoise

    noise = AdditiveNoise(kind, amplitude, seed)
    truth = Measurement(t_s=0.0, h_m=100.0, v_mps=25.0, gamma_rad=0.0, alpha_rad=0.05,
                        q_radps=0.0, throttle_pos=0.3, throttle_rate_ps=0.0)
    return np.array([astuple(noise.measure(truth)) for _ in range(n)]) - np.array(astuple(truth))


def test_a_noise_table_adds_its_distribution_to_its_signals_only() -> None:
    """Uniform noise within ±a with the variance a²/3, Gaussian noise of σ a, on the named
    signals and no other; the measurement vector's order is the message's."""
    from dataclasses import fields

    from autopilot.tick.plant_terms import M_FIELDS

    assert tuple(f.name for f in fields(Measurement)) == M_FIELDS
    names = list(M_FIELDS)
    u = _noisy({"h_m": 0.1, "v_mps": 0.2})
    h, v = u[:, names.index("h_m")], u[:, names.index("v_mps")]
    assert np.abs(h).max() < 0.1 and np.abs(v).max() < 0.2
    assert np.var(h) == pytest.approx(0.1**2 / 3, rel=0.05)
    assert np.var(v) == pytest.approx(0.2**2 / 3, rel=0.05)
    others = [j for j, n in enumerate(names) if n not in ("h_m", "v_mps")]
    assert not np.nan_to_num(u[:, others]).any()  # (NaN: the truth's unmeasured V̇, Ḧ)
    g = _noisy({"q_radps": 0.01}, kind="gaussian")[:, names.index("q_radps")]
    assert np.std(g) == pytest.approx(0.01, rel=0.03)
    assert stats.kstest(g / 0.01, "norm").pvalue > 1e-3


def test_a_signals_noise_does_not_depend_on_the_rest_of_the_table() -> None:
    """h_m's noise is the same with v_mps added to the table, and another seed changes it."""
    j = 1  # h_m
    alone = _noisy({"h_m": 0.1}, n=2000)[:, j]
    both = _noisy({"v_mps": 0.3, "h_m": 0.1}, n=2000)[:, j]
    other = _noisy({"h_m": 0.1}, seed=8, n=2000)[:, j]
    assert np.array_equal(alone, both) and not np.array_equal(alone, other)
