"""Seeded sensor noise: a deterministic function of time that both engines evaluate identically
(the Python twin of ``src/sensors.cpp``). Beyond the paper: the controller reads its currents
through sensors with noise, i_meas = i + sigma n(t) (see "Sensor noise" in :mod:`bracing.problem`).

Channel c (a joint) of the noise is a uniform cubic B-spline through values xi_c(m) ~ N(0, 1) at
the knots m dt (m an integer), scaled to a mean square of 1 over time:

    n_c(t) = S sum_{j=-1..2} xi_c(m + j) w_j(f),   s = t / dt,  m = floor(s),  f = s - m,
    w_-1 = (1 - f)^3 / 6,  w_0 = (3 f^3 - 6 f^2 + 4) / 6,  w_1 = (-3 f^3 + 3 f^2 + 3 f + 1) / 6,
    w_2 = f^3 / 6,   S = sqrt(315 / 151)

(151/315 is the integral of the squared cubic B-spline: the mean of sum w_j^2 over f). n is
C^2 in t, so both integrators step through it as through any smooth input; its spectrum is flat
up to about 1 / (2 dt) and falls off beyond. The knot values come from splitmix64 (Steele et
al.), all integer arithmetic modulo 2^64, and Box-Muller:

    h1 = mix(mix(seed) xor (c K1) xor (m K2)),  h2 = mix(h1),
    u1 = ((h1 >> 11) + 1) 2^-53  in (0, 1],   u2 = (h2 >> 11) 2^-53  in [0, 1),
    xi = sqrt(-2 ln u1) cos(2 pi u2),

so the integers are the same bit for bit in C++ and here; log, cos and sqrt may differ in their
last bit between libm and Python's math (tests/test_seek.py holds the two engines' noise to
1e-15).
"""

from __future__ import annotations

import math

_MASK = (1 << 64) - 1
_GOLDEN = 0x9E3779B97F4A7C15
#: the channel and knot multipliers of the hash (odd 64-bit constants)
K1, K2 = 0xD1B54A32D192ED03, 0x9E3779B97F4A7C15
#: the scale that makes the B-spline's mean square 1
SCALE = math.sqrt(315.0 / 151.0)


def mix(x: int) -> int:
    """splitmix64's output function of x + the golden gamma (modulo 2^64)."""
    x = (x + _GOLDEN) & _MASK
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _MASK
    return x ^ (x >> 31)


def knot_value(seed: int, channel: int, m: int) -> float:
    """xi_c(m) ~ N(0, 1) of channel ``channel`` at knot ``m`` (any integer) [-]."""
    h1 = mix(mix(seed & _MASK) ^ ((channel * K1) & _MASK) ^ ((m * K2) & _MASK))
    h2 = mix(h1)
    u1 = ((h1 >> 11) + 1) * 2.0 ** -53
    u2 = (h2 >> 11) * 2.0 ** -53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


class SensorNoise:
    """n_c(t) for the channels 0..count-1 of one seed (knot values cached)."""

    def __init__(self, seed: int, count: int, dt_s: float) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"noise_dt_s: must be > 0 s, got {dt_s}")
        self.seed, self.count, self.dt_s = int(seed), int(count), float(dt_s)
        self._knots: dict[int, list[float]] = {}

    def _values(self, m: int) -> list[float]:
        row = self._knots.get(m)
        if row is None:
            if len(self._knots) > 4096:
                self._knots.clear()
            row = self._knots[m] = [knot_value(self.seed, c, m) for c in range(self.count)]
        return row

    def at(self, t_s: float) -> list[float]:
        """(n_0(t), ..., n_{count-1}(t)) at t [s], each of mean square 1 [-]."""
        s = t_s / self.dt_s
        m = math.floor(s)
        f = s - m
        f2 = f * f
        f3 = f2 * f
        g = 1.0 - f
        w = (g * g * g / 6.0, (3.0 * f3 - 6.0 * f2 + 4.0) / 6.0,
             (-3.0 * f3 + 3.0 * f2 + 3.0 * f + 1.0) / 6.0, f3 / 6.0)
        rows = [self._values(m + j) for j in (-1, 0, 1, 2)]
        return [SCALE * (w[0] * rows[0][c] + w[1] * rows[1][c] + w[2] * rows[2][c]
                         + w[3] * rows[3][c]) for c in range(self.count)]
