"""Allan deviation of the rate output and its IEEE 952 noise terms (``mrig-sim allan``).

* Input: a rosbag2 bag (``/imu`` angular_velocity.z, recorded parameters from custom_data) or a
  ``simulate --csv`` file (column ``estimated_rate_rad_s``; parameters from ``--config/--set``).
* Allan deviation: overlapping (``allantools.oadev``, frequency data at the sample rate),
  octave-spaced tau from one sample to a tenth of the record.
* Fit (IEEE Std 952 terms): ``sigma^2(tau) = 3 Q^2/tau^2 + N^2/tau + (0.664 B)^2 + K^2 tau/3`` by
  non-negative least squares on the relative deviations, N the angle random walk
  [rad/s^0.5], B the bias instability [rad/s] (flat floor / 0.664, the flicker-noise
  constant sqrt(2 ln 2 / pi)), K the rate random walk [rad/s^1.5].
* Prediction from the parameters: the thermomechanical ARW (:mod:`mrig_sim.dynamics.noise`,
  open loop under the pump) and ``noise.angle_random_walk`` add in quadrature; the readout
  chain's angle noise (variance s_a, correlation rho = exp(-2 pi B tau), see
  :mod:`mrig_sim.sensor.pickoff`) adds ``s_a (6 - 8 rho + 2 rho^2) / (2 tau^2)``
  (-> 3 s_a / tau^2, white phase noise); the datasheet terms add (0.664 B)^2 and K^2 tau / 3.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import allantools
import numpy as np
from scipy.optimize import nnls

#: rad/s -> deg/h
DEG_H = 180.0 / math.pi * 3600.0
#: flat floor of the Allan deviation of flicker rate noise per unit bias instability
FLICKER_FLOOR = math.sqrt(2.0 * math.log(2.0) / math.pi)      # 0.664


@dataclass(frozen=True)
class AllanResult:
    """Overlapping Allan deviation and the fitted noise terms (SI and datasheet units)."""

    tau: np.ndarray                  # [s]
    adev: np.ndarray                 # [rad/s]
    arw: float                       # N [rad/s^0.5]
    bias_instability: float          # B [rad/s]
    rrw: float                       # K [rad/s^1.5]
    predicted: np.ndarray | None = None   # predicted adev at tau [rad/s]
    predicted_arw: float = math.nan       # predicted white-rate term N [rad/s^0.5]

    def summary(self) -> dict:
        out = {"tau_s": self.tau.tolist(), "adev_rad_s": self.adev.tolist(),
               "arw_deg_rt_h": self.arw * 180.0 / math.pi * 60.0,
               "bias_instability_deg_h": self.bias_instability * DEG_H,
               "rrw_deg_h_rt_h": self.rrw * DEG_H * 60.0,
               "arw_rad_rt_s": self.arw, "bias_instability_rad_s": self.bias_instability,
               "rrw_rad_s_rt_s": self.rrw}
        if self.predicted is not None:
            out["predicted_adev_rad_s"] = self.predicted.tolist()
            out["predicted_arw_rad_rt_s"] = self.predicted_arw
            out["predicted_arw_deg_rt_h"] = self.predicted_arw * 180.0 / math.pi * 60.0
        return out


def allan_deviation(rate: np.ndarray, sample_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping ADEV of a rate record [rad/s] sampled at ``sample_rate`` [Hz]."""
    rate = np.asarray(rate, dtype=float)
    if rate.size < 16 or not np.all(np.isfinite(rate)):
        raise ValueError("allan: need at least 16 finite rate samples")
    n_max = rate.size // 10
    m = np.unique(np.round(2.0 ** np.arange(0.0, math.log2(max(n_max, 1)) + 1e-9, 0.5)))
    taus = m / sample_rate
    tau, adev, _, _ = allantools.oadev(rate, rate=sample_rate, data_type="freq", taus=taus)
    keep = adev > 0
    return np.asarray(tau)[keep], np.asarray(adev)[keep]


def fit_terms(tau: np.ndarray, adev: np.ndarray) -> tuple[float, float, float]:
    """(N, B, K) of ``sigma^2 = 3 Q^2/tau^2 + N^2/tau + (0.664 B)^2 + K^2 tau/3``.

    Non-negative least squares on the relative deviations; the white angle (quantisation-
    like) term Q takes the readout's angle noise so that it is not read as ARW."""
    basis = np.column_stack([3.0 / tau ** 2, 1.0 / tau, np.ones_like(tau), tau / 3.0])
    coef, _ = nnls(basis / adev[:, None] ** 2, np.ones_like(tau))
    _, n2, b2, k2 = coef
    return math.sqrt(n2), math.sqrt(b2) / FLICKER_FLOOR, math.sqrt(k2)


def predicted_adev(params: Mapping[str, object], tau: np.ndarray) -> tuple[np.ndarray, float]:
    """ADEV [rad/s] predicted from the parameters (white terms and datasheet terms) and the
    predicted ARW N [rad/s^0.5] (thermomechanical and datasheet white rate noise)."""
    from mrig_sim.dynamics.model import GyroModel  # noqa: PLC0415
    from mrig_sim.dynamics.noise import predicted_thermal_arw  # noqa: PLC0415
    from mrig_sim.sensor.pickoff import PickoffChain  # noqa: PLC0415

    model = GyroModel.from_parameters(params)
    var = np.zeros_like(tau, dtype=float)
    arw2 = float(params["noise.angle_random_walk"]) ** 2
    amp = math.nan
    if params["noise.thermomechanical"]:
        pred = predicted_thermal_arw(model.flow, model.config.geometry.gap,
                                     float(params["environment.temperature"]),
                                     model.coefficients.modal_mass)
        amp = pred["amplitude"]
        thermal = pred["open_loop"]
        if model.control is not None:       # whole-angle loops (docs/model.md 17.7)
            from mrig_sim.dynamics.control_design import whole_angle_arw  # noqa: PLC0415
            from mrig_sim.dynamics.noise import slow_flow_diffusion  # noqa: PLC0415

            closed = whole_angle_arw(model, slow_flow_diffusion(
                model.system, model.config.geometry.gap,
                float(params["environment.temperature"]), model.coefficients.modal_mass))
            amp, thermal = closed["amplitude"], closed["closed_loop"]
        arw2 += thermal ** 2
    var += arw2 / tau
    var += (FLICKER_FLOOR * float(params["noise.bias_instability"])) ** 2
    var += float(params["noise.rate_random_walk"]) ** 2 * tau / 3.0
    coeffs = model.coefficients
    chain = PickoffChain.from_parameters(params, coeffs.omega, model.system.nu,
                                         coeffs.mode_number)
    if math.isfinite(amp) and chain.channel_variance > 0.0:
        # angle noise sigma_a^2 = var_channel / (R eta)^2 with correlation exp(-2 pi B tau):
        # sigma^2(tau) = <(x(t+2tau) - 2x(t+tau) + x(t))^2> / (2 tau^2)
        s_a = chain.channel_variance / (amp * amp * coeffs.eta ** 2)
        rho = np.exp(-2.0 * math.pi * chain.bandwidth * tau)
        var += s_a * (6.0 - 8.0 * rho + 2.0 * rho * rho) / (2.0 * tau ** 2)
    return np.sqrt(var), math.sqrt(arw2)


def read_rate_record(path: str | Path) -> tuple[np.ndarray, np.ndarray, dict | None]:
    """(t [s], rate [rad/s], recorded parameters or None) from a bag or a CSV file."""
    p = Path(path)
    if p.is_file() and p.suffix.lower() == ".csv":
        with p.open(newline="") as fh:
            rows = list(csv.DictReader(fh))
        if not rows or "estimated_rate_rad_s" not in rows[0]:
            raise ValueError(f"{path}: a CSV needs the columns t_s and estimated_rate_rad_s "
                             f"(mrig-sim simulate --csv)")
        t = np.array([float(r["t_s"]) for r in rows])
        rate = np.array([float(r["estimated_rate_rad_s"]) for r in rows])
        return t, rate, None
    from .bagdata import read_bag  # noqa: PLC0415

    bag = read_bag(p)
    return bag.t, bag.rate_out, dict(bag.parameters)


def analyse(t: np.ndarray, rate: np.ndarray, params: Mapping[str, object] | None,
            skip: float = 0.0) -> AllanResult:
    """ADEV of the record after ``skip`` seconds, fitted terms and the prediction."""
    sel = t >= t[0] + skip
    t, rate = t[sel], rate[sel]
    if t.size < 16:
        raise ValueError("allan: need at least 16 samples after --skip")
    dt = np.diff(t)
    sample_rate = 1.0 / float(np.median(dt))
    tau, adev = allan_deviation(rate[1:], sample_rate)   # sample 0: no interval behind it
    n, b, k = fit_terms(tau, adev)
    pred, pred_arw = predicted_adev(params, tau) if params is not None else (None, math.nan)
    return AllanResult(tau=tau, adev=adev, arw=n, bias_instability=b, rrw=k, predicted=pred,
                       predicted_arw=pred_arw)


def plot(result: AllanResult, path: str | Path, title: str = "") -> Path:
    """Log-log plot of the ADEV, the fitted terms and the predicted curve."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, ax = plt.subplots(figsize=(7, 5))
    tau = result.tau
    ax.loglog(tau, result.adev * DEG_H, "o-", label="simulated (overlapping ADEV)")
    fit = np.sqrt(result.arw ** 2 / tau + (FLICKER_FLOOR * result.bias_instability) ** 2
                  + result.rrw ** 2 * tau / 3.0)
    ax.loglog(tau, fit * DEG_H, "--", label="fit: ARW, bias instability, RRW")
    if result.predicted is not None:
        ax.loglog(tau, result.predicted * DEG_H, "-", label="predicted from the parameters")
    ax.set_xlabel("tau [s]")
    ax.set_ylabel("Allan deviation [deg/h]")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title(title or f"ARW {result.arw * 180 / math.pi * 60:.3g} deg/sqrt(h)")
    ax.legend()
    out = Path(path)
    fig.savefig(out, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return out
