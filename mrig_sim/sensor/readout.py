"""Sensor readout: pattern angle -> rotation-angle estimate and rate output, and health.

The sensor measures the modal pattern angle ``theta`` (continuously unwrapped, period pi).  For
the ideal linear disk ``dtheta/dt = eta Omega``, so the rotation-angle estimate relative to the
last reset is ``(theta - theta_0) / eta``; with ``eta < 0`` in this model's sign convention a
positive rotation about +z gives a positive estimate.  The rate output over an output interval
is the change of the angle estimate divided by the interval (what a rate-integrating gyro's
electronics does), so summing ``rate * dt`` reproduces the angle output exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mrig_sim.dynamics.orbital import orbital_elements_array, rim_amplitude_array

#: rim maximum (major semi-axis r) above this fraction of the gap raises a warning
NEAR_GAP_FRACTION = 0.8
#: major semi-axis below this (fraction of the gap) is "low amplitude"
LOW_AMPLITUDE = 0.01
#: major semi-axis below this at the end of a run means the oscillation decayed
DECAYED_AMPLITUDE = 1e-3


@dataclass(frozen=True)
class Reading:
    """One readout sample (dimensionless amplitudes are fractions of the gap)."""

    major: float               # r
    quadrature: float          # q
    energy: float              # E
    momentum: float            # K = r q
    modal_angle: float         # theta, unwrapped [rad]
    physical_angle: float      # theta / n: antinode angle on the disk (case frame) [rad]
    estimated_angle: float     # rotation estimate since reset [rad]
    estimated_rate: float      # rate output over the last interval [rad/s]
    contact_amplitude: float   # rim maximum over rim and fast phase = r (orientation-free)


def readout_arrays(states: np.ndarray, times: np.ndarray, eta: float,
                   first_rate: float = 0.0) -> dict[str, np.ndarray]:
    """The noise-free readout of a whole run at once (``--model full``; the averaged model's
    readout with its noise and validity is :mod:`mrig_sim.sensor.readout_kernel`).

    ``states`` (N, 4) at ``times`` (N,) [s]; the estimate is zeroed at the first sample;
    ``first_rate`` [rad/s] is the rate output of the first sample.  Returns the orbital
    elements (``r``, ``q``, ``E``, ``K``, unwrapped ``theta``) plus ``estimated_angle``,
    ``estimated_rate`` and ``contact_amplitude``.
    """
    out = orbital_elements_array(states)
    estimated = (out["theta"] - out["theta"][0]) / eta
    rate = np.empty_like(estimated)
    rate[0] = first_rate
    if len(times) > 1:
        rate[1:] = np.diff(estimated) / np.diff(times)
    out["estimated_angle"] = estimated
    out["estimated_rate"] = rate
    out["contact_amplitude"] = rim_amplitude_array(states)
    return out


@dataclass(frozen=True)
class Health:
    """Level (``OK``, ``WARN``, ``ERROR``) and the reasons."""

    level: str
    messages: tuple[str, ...]

    @property
    def message(self) -> str:
        return "; ".join(self.messages) if self.messages else "resonator oscillating normally"


def assess_health(reading: Reading, stepper_status: str, rest_growth_rate: float,
                  validity: str = "ok") -> Health:
    """Health of the resonator from a reading, the integrator status, the pump margin and
    the data-valid state (``ok`` or why not: start-up, decayed, clipped, contact)."""
    if stepper_status == "contact" or not math.isfinite(reading.major):
        return Health("ERROR", ("contact: the rim reached the electrodes (rim amplitude r >= 1); "
                                "call ~/reset after lowering the voltages",))
    msgs = []
    if reading.contact_amplitude > NEAR_GAP_FRACTION:
        msgs.append(f"amplitude {reading.contact_amplitude:.3f} of the gap is above "
                    f"{NEAR_GAP_FRACTION}")
    if reading.major < LOW_AMPLITUDE:
        msgs.append(f"low amplitude {reading.major:.2e} of the gap: the pattern angle is "
                    f"ill-defined")
    if rest_growth_rate < 0.0:
        msgs.append(f"pump below threshold (small oscillations decay at "
                    f"{-rest_growth_rate:.1f} 1/s)")
    if validity != "ok":
        msgs.append(f"data not valid ({validity})" + (
            ": the rate output is readout noise, not a rate" if validity == "decayed" else ""))
    return Health("WARN" if msgs else "OK", tuple(msgs))
