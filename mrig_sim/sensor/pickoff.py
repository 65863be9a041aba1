"""The pick-off chain: electrode current -> amplifier + ADC -> demodulator -> (a, m, b, n) estimate.

What the sensor really measures (docs/model.md section 12):

* **Transduction.**  Two pick-off electrodes of angular width ``dphi = 2 pi / 24 x coverage``
  (one of the paper's 24), DC-biased at ``readout.bias_voltage`` ``V_b``, sit at the antinodes of
  C (phi = 0) and S (phi = pi / 2n).  Their capacitance to the rim is
  ``eps0 h a Int dphi' / (d - d x(phi'))``; to first order in ``x`` the current is
  ``i_C = V_b eps0 h a w / d * dC/dt`` with the effective width ``w = (2/n) sin(n dphi / 2)``
  (the mode shape averaged over the electrode).  With ``C = a cos psi + m sin psi`` the current
  amplitude is ``G sqrt(a^2 + m^2)``, ``G = V_b eps0 h a w omega nu / d`` [A per gap fraction].
* **Amplifier and ADC.**  White input current noise ``i_n`` (``readout.current_noise_density``)
  plus the quantisation noise of a ``readout.adc_bits`` ADC of full scale +-``I_FS``
  (``readout.adc_full_scale``) sampling at ``f_s``: step ``2 I_FS / 2^bits``, variance
  step^2 / 12 spread over ``f_s / 2`` (valid while the amplifier noise dithers the converter),
  so ``S_i = i_n^2 + step^2 / (6 f_s)`` [A^2/Hz, one-sided].  A current amplitude above ``I_FS``
  clips: the data is not valid.
* **Demodulation.**  ``a = LPF[-2 i_C sin psi] / G`` and ``m = LPF[2 i_C cos psi] / G`` with the
  drive phase ``psi`` (the pump PLL's reference), likewise b, n from ``i_S``.  The product
  with ``2 sin psi`` moves the white noise to baseband with the one-sided PSD ``2 S_i / G^2``
  per channel, independent between the four channels.  The low-pass is first order with the
  -3 dB bandwidth ``B`` (``readout.bandwidth``): noise bandwidth ``pi B / 2``.  Sampled at the
  output interval ``dt`` the channel noise is exactly the AR(1) process
  ``n_k = phi n_(k-1) + sqrt(var (1 - phi^2)) z``, ``phi = exp(-2 pi B dt)``,
  ``var = S_i pi B / G^2`` -- the same statistics at any output rate.  The filter's signal lag
  (1/(2 pi B), 1.6 ms at 100 Hz) is not applied to the slow state: the slow state itself moves
  on the slow flow's time scales (~ms), and the lag is left out so that noise-free runs stay
  the model's exact output.  (The AR(1) recursion itself is
  :func:`mrig_sim.sensor.readout_kernel.channel_noise`.)
* **Angle.**  The estimator is the same as for the true state (pattern angle of the estimated
  (a, m, b, n), :mod:`mrig_sim.dynamics.orbital`); for a standing wave of amplitude r the
  angle error is ``n_b / r``: the output noise grows as the amplitude falls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


#: vacuum permittivity [F/m] (CODATA 2018)
EPSILON_0 = 8.8541878128e-12
#: electrodes in the paper's layout (one of them is a pick-off)
ELECTRODES = 24
#: the readout's amplitude floor is at least this many channel noise deviations
FLOOR_SNR = 10.0
#: cap of the demodulated channel variance [gap fraction^2] (see channel_variance)
MAX_CHANNEL_VARIANCE = 1.0


@dataclass(frozen=True)
class PickoffChain:
    """Numbers of the readout chain for one parameter set (see the module docstring).

    Attributes:
        gain: G, current amplitude per unit slow amplitude (gap fraction) [A].
        current_psd: S_i, one-sided input-referred current PSD [A^2/Hz] (0: noise off).
        bandwidth: B, -3 dB bandwidth of the demodulator low-pass [Hz].
        full_scale: I_FS, ADC full scale as current amplitude [A].
    """

    gain: float
    current_psd: float
    bandwidth: float
    full_scale: float

    @classmethod
    def from_parameters(cls, params, omega: float, nu: float, mode_number: int) -> PickoffChain:
        """From the parameter set and the model's omega [rad/s], nu and n."""
        coverage = float(params["electrodes.coverage"])
        width = 2.0 * math.pi / ELECTRODES * coverage
        effective = 2.0 / mode_number * math.sin(mode_number * width / 2.0)
        gain = (float(params["readout.bias_voltage"]) * EPSILON_0
                * float(params["geometry.height"]) * float(params["geometry.outer_radius"])
                * effective * omega * nu / float(params["geometry.gap"]))
        full_scale = float(params["readout.adc_full_scale"])
        psd = 0.0
        if params["noise.readout"]:
            step = 2.0 * full_scale / 2.0 ** int(params["readout.adc_bits"])
            psd = (float(params["readout.current_noise_density"]) ** 2
                   + step * step / (6.0 * float(params["readout.adc_sample_rate"])))
        return cls(gain=gain, current_psd=psd, bandwidth=float(params["readout.bandwidth"]),
                   full_scale=full_scale)

    @property
    def channel_psd(self) -> float:
        """One-sided PSD of each demodulated slow amplitude [1/Hz]: 2 S_i / G^2.

        G^2 is floored at 1e-300 A^2: a gain that underflows (e.g. readout.bias_voltage or a
        dimension near 1e-300) gives an astronomically noisy, never a non-finite, channel --
        the output is then flagged decayed and is clipped noise."""
        return 2.0 * self.current_psd / max(self.gain * self.gain, 1e-300)

    @property
    def channel_variance(self) -> float:
        """Variance of each demodulated slow amplitude after the low-pass: PSD pi B / 2
        [gap fraction^2], capped at MAX_CHANNEL_VARIANCE (a channel noisier than the gap carries
        no information; the cap keeps estimates finite, and the amplitude floor FLOOR_SNR x its
        root then flags every sample decayed)."""
        return min(self.channel_psd * math.pi * self.bandwidth / 2.0, MAX_CHANNEL_VARIANCE)

    def correlation(self, dt: float) -> float:
        """Correlation of the channel noise between samples dt [s] apart: exp(-2 pi B dt)."""
        return math.exp(-2.0 * math.pi * self.bandwidth * dt)

    @property
    def settling_time(self) -> float:
        """Five time constants of the low-pass [s]: the start-up window."""
        return 5.0 / (2.0 * math.pi * self.bandwidth)

    def amplitude_floor(self, minimum: float) -> float:
        """Smallest major semi-axis [gap fraction] the readout trusts."""
        return max(minimum, FLOOR_SNR * math.sqrt(self.channel_variance))

    def clipped(self, state) -> bool:
        """True when a pick-off current amplitude exceeds the ADC full scale."""
        a, m, b, n = (float(v) for v in state)
        return self.gain * max(math.hypot(a, m), math.hypot(b, n)) > self.full_scale

    def angle_variance(self, amplitude: float, eta: float) -> float:
        """Per-sample variance [rad^2] of the rotation-angle estimate at major axis r."""
        return self.channel_variance / (amplitude * amplitude * eta * eta)
