"""Counter-based noise: every random draw of a flight is a pure function of a stream's key
and a counter, computed where it is used, inside the compiled tick.

A stream is one source of noise (the gyro's white noise, the baro's, one signal of a
``[noise]`` table, …); its key comes from the mission's seed and the stream's number
(:func:`stream_key`).  Draw ``c`` of a stream is :func:`normal` (or :func:`uniform`) of
(key, c): no generator state, nothing drawn ahead, and no order between streams — a
sensor's noise is the same whatever the other sensors are, how fast they sample, or
whether a tick is flown in a burst or in Python.  A stream that draws ``n`` values a tick
uses counters ``n·k … n·k + n − 1`` at tick ``k``.

The hash is a 32-bit integer finaliser of the xorshift-multiply kind (two rounds of
xor-shift and odd multiplier, the constants of C. Wellons' "lowbias32", 2018), applied three
times to mix the counter's two 32-bit halves with the key.  Every product is masked to 32
bits at once, so Python's integers and the compiled 64-bit ones (which wrap) give the same
bits: the interpreted and compiled draws are equal.  Normals come from two uniforms by the
Box–Muller transform; a uniform has 32 bits, so a normal's magnitude is at most
√(−2 ln 2⁻³³) ≈ 6.8 (P(|z| > 6.8) ≈ 10⁻¹¹ for a true normal).  The statistical checks
(moments, Kolmogorov–Smirnov, correlation between counters, keys and seeds) are in
``tests/test_rng.py``.  Not cryptographic, and not meant to be.
"""

from __future__ import annotations

import math

from autopilot.tick import native as _native

_compile, COMPILED = _native.compiler()

#: The low 32 bits.
M32 = 0xFFFFFFFF
#: 2⁻³², the step of a 32-bit uniform.
_U32 = 1.0 / 4294967296.0


@_compile
def mix32(x: int) -> int:
    """A 32-bit avalanche hash of ``x``'s low 32 bits (a bijection of [0, 2³²))."""
    x &= M32
    x ^= x >> 16
    x = (x * 0x7FEB352D) & M32
    x ^= x >> 15
    x = (x * 0x846CA68B) & M32
    x ^= x >> 16
    return x


@_compile
def bits32(key: int, counter: int) -> int:
    """32 random bits: draw ``counter`` (≥ 0, < 2⁶⁴) of the stream ``key``."""
    h = mix32((counter & M32) ^ key)
    h = mix32(h ^ ((counter >> 32) & M32) ^ 0x68E31DA4)
    return mix32(h + key)


@_compile
def uniform(key: float, counter: int) -> float:
    """A uniform draw in (0, 1): draw ``counter`` of the stream ``key`` (a key is an integer
    below 2³², carried as a float in the state vectors)."""
    return (bits32(int(key), counter) + 0.5) * _U32


@_compile
def normal(key: float, counter: int) -> float:
    """A standard normal draw: draw ``counter`` of the stream ``key`` (Box–Muller on the
    stream's uniforms 2·counter and 2·counter + 1)."""
    u1 = uniform(key, 2 * counter)
    u2 = uniform(key, 2 * counter + 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


def stream_key(seed: int, stream: int) -> float:
    """The key of stream number ``stream`` (≥ 0) of a flight seeded ``seed`` (any integer:
    all its bits count, up to 64), as the float the state vectors carry."""
    s = seed & 0xFFFFFFFFFFFFFFFF
    h = mix32(mix32(s & M32) ^ ((s >> 32) & M32))
    return float(mix32(h ^ mix32(stream + 0x9E3779B9)))


__all__ = ["COMPILED", "bits32", "mix32", "normal", "stream_key", "uniform"]
