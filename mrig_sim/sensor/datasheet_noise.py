"""Datasheet noise terms without physics here: bias instability (1/f) and rate random walk.

Both are added to the rate the sensor integrates (so the angle output carries their integral)
and are defined so that the Allan deviation shows the requested figure whatever the output
rate (docs/model.md section 13):

* **Bias instability** B [rad/s] (``noise.bias_instability``): flicker rate noise of
  two-sided PSD ``B^2 / (2 pi |f|)`` (IEEE Std 952; one-sided ``h_-1 / f`` with
  ``h_-1 = B^2 / pi``), whose Allan deviation is flat at ``sqrt(2 ln 2 h_-1) =
  B sqrt(2 ln 2 / pi) = 0.664 B``.  It is the sum of first-order Gauss-Markov processes with
  correlation times ``T_j`` log-spaced (``PER_DECADE`` per decade, ``Delta = ln 10 /
  PER_DECADE``) from ``T_MIN`` to ``T_MAX``, each of variance ``B^2 Delta / pi``: since
  ``Int 4 s^2 T / (1 + (2 pi f T)^2) dln T = s^2 / f`` (one-sided), the sum has the one-sided
  PSD ``B^2 / (pi f)`` for ``1/(2 pi T_MAX) << f << 1/(2 pi T_MIN)``: a flat Allan floor for
  tau ~ 1e-3 .. 2000 s.
* **Rate random walk** K [rad/s^1.5] (``noise.rate_random_walk``): a Wiener bias,
  ``db = K dW``; Allan deviation ``K sqrt(tau / 3)``.

Each process is advanced exactly over any interval dt together with its integral (the joint
Gaussian step of an Ornstein-Uhlenbeck process and its integral; for the Wiener bias
``W(dt)`` and ``Int W``), so the angle increment -- and the Allan deviation of the output --
is exact at any output rate up to the node's 5 kHz (band from 1e-4 s).
Generator: ``default_rng([seed, 3])``.
"""

from __future__ import annotations

import math

import numpy as np

T_MIN, T_MAX = 1e-4, 1e4
PER_DECADE = 3
CORRELATION_TIMES = 10.0 ** np.arange(math.log10(T_MIN), math.log10(T_MAX) + 1e-9,
                                      1.0 / PER_DECADE)
DELTA = math.log(10.0) / PER_DECADE


def _ou_step_constants(dt: float, sigma: float) -> tuple[np.ndarray, ...]:
    """Exact joint step of an OU process x (variance sigma^2, correlation times T) and of its
    integral I over dt, given x0: x1 = phi x0 + l11 z1, I = c x0 + l21 z1 + l22 z2."""
    tt = CORRELATION_TIMES
    u = dt / tt
    one_minus_phi = -np.expm1(-u)
    phi = 1.0 - one_minus_phi
    # dt - T (1 - phi) = T (u - (1 - e^-u)), by its series where it cancels
    g = np.where(u < 1e-3, tt * (u * u / 2.0 - u ** 3 / 6.0 + u ** 4 / 24.0),
                 dt - tt * one_minus_phi)
    s2 = sigma * sigma
    c11 = s2 * (1.0 - phi * phi)
    c12 = s2 * tt * one_minus_phi ** 2
    c22 = 2.0 * s2 * tt * g - s2 * (tt * one_minus_phi) ** 2      # Var[I | x0]
    l11 = np.sqrt(c11)
    l21 = np.divide(c12, l11, out=np.zeros_like(c12), where=l11 > 0)
    l22 = np.sqrt(np.maximum(c22 - l21 * l21, 0.0))
    return phi, tt * one_minus_phi, l11, l21, l22


class BiasNoise:
    """Bias instability + rate random walk as one bias process [rad/s] (see module)."""

    def __init__(self, bias_instability: float, rate_random_walk: float,
                 rng: np.random.Generator) -> None:
        self._rng = rng
        self.configure(bias_instability, rate_random_walk)
        sd = self._sigma
        count = len(CORRELATION_TIMES)
        self._gm = sd * rng.standard_normal(count) if sd > 0 else np.zeros(count)
        self._walk = 0.0

    def configure(self, bias_instability: float, rate_random_walk: float) -> None:
        """New figures (the processes keep their state, rescaled for B)."""
        old = getattr(self, "_sigma", 0.0)
        self._sigma = float(bias_instability) * math.sqrt(DELTA / math.pi)
        self._k = float(rate_random_walk)
        self._dt_key: float | None = None
        if old > 0.0 and hasattr(self, "_gm"):
            self._gm = self._gm * (self._sigma / old)

    @property
    def enabled(self) -> bool:
        return self._sigma > 0.0 or self._k > 0.0

    @property
    def bias(self) -> float:
        """Current bias [rad/s]."""
        return float(np.sum(self._gm)) + self._walk

    def advance(self, dt: float) -> float:
        """Advance by dt [s]; returns the exact angle increment Int bias dt [rad]."""
        if dt <= 0.0 or not self.enabled:
            return 0.0
        if self._dt_key != dt:
            self._consts = _ou_step_constants(dt, self._sigma)
            self._dt_key = dt
        phi, c, l11, l21, l22 = self._consts
        count = len(CORRELATION_TIMES)
        z = self._rng.standard_normal(2 * count + 2)
        z1, z2 = z[:count], z[count:2 * count]
        x0 = self._gm
        integral = float(np.sum(c * x0 + l21 * z1 + l22 * z2))
        self._gm = phi * x0 + l11 * z1
        # Wiener bias: W(dt) = sqrt(dt) za, Int_0^dt W = dt^1.5 (za / 2 + zb / sqrt(12))
        za, zb = float(z[-2]), float(z[-1])
        integral += self._walk * dt + self._k * dt ** 1.5 * (0.5 * za + zb / math.sqrt(12.0))
        self._walk += self._k * math.sqrt(dt) * za
        return integral
