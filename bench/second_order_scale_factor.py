"""Measurement: the ideal pumped disk's second-order scale factor (issue 8 item 8).

First-order averaging gives exactly eta Omega for the ideal disk; the full modal ODE
precesses at eta_eff Omega = eta (1 + c) Omega (docs/model.md section 7).  This script prints,
in one run:

1. Table 1 defaults (exact and quartic electrostatics): c from the model (leading order, the
   averaged flow's left null vector), c from the full ODE's periodic orbit (all orders:
   Newton shooting + adjoint Floquet vector), the quartic closed form, and the cost of each;
2. c over the operating point (W, dW, Q) at Table 1 (leading order);
3. the scaled problem of test/test_dynamics_averaging.py (e P1 = eps, 1/Q = eps/8 and eps/4):
   c predicted and measured by a direct long integration of the full ODE (DOP853, rtol
   1e-10) from its own periodic orbit, over 8 relaxation times 2Q; the rate from the
   stroboscopic pattern angle over the second half (and the last quarter) of the run.
   The full ODE at the real parameters costs ~30 s of wall time per simulated ms, too slow to
   resolve 1e-5, hence the scaled problem for the direct check.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))

from test_dynamics_averaging import scaled  # noqa: E402

from mrig_sim.dynamics.analytic import circular_components  # noqa: E402
from mrig_sim.dynamics.model import GyroModel  # noqa: E402
from mrig_sim.dynamics.orbital import orbital_elements_array  # noqa: E402
from mrig_sim.dynamics.precession import (  # noqa: E402
    gyroscopic_scale_correction,
    ideal_coefficients,
    ideal_limit_cycle,
)
from mrig_sim.dynamics.scale_factor import (  # noqa: E402
    periodic_orbit_scale_factor,
    scale_factor_correction,
)
from mrig_sim.dynamics.system import ModalSystem  # noqa: E402
from mrig_sim.params import ParameterSet  # noqa: E402
from mrig_sim.resonator.parameters import Defects, Excitation, Geometry, Material  # noqa: E402
from mrig_sim.resonator.reduction import modal_coefficients, reduce_structure  # noqa: E402


def closed_form(coeffs, steady) -> float:
    """c of the quartic model: (r^2/(8 nu^2)) [A8 + (k2/2) cos 2phi - 2 e P1 (1 + 3r^2/4)
    sin phi / r^2] (docs/model.md section 7)."""
    big_a, big_b = circular_components(steady)
    r = abs(big_a) + abs(big_b)
    phi = math.atan2((big_b * big_a.conjugate()).imag, (big_b * big_a.conjugate()).real)
    nu = 1.0 + 0.5 * coeffs.detuning
    e = coeffs.electrostatic
    _, p1, p2 = coeffs.voltage_squared
    return r * r / (8 * nu * nu) * (coeffs.cubic_total - 0.75 * e * p2 * math.cos(2 * phi)
                                    - 2 * e * p1 * (1 + 0.75 * r * r) * math.sin(phi) / (r * r))


def table1() -> None:
    print("1. Table 1 defaults")
    for model in ("exact", "quartic"):
        gyro = GyroModel.from_parameters(ParameterSet({"electrostatics.model": model}))
        c = gyro.coefficients
        t0 = time.perf_counter()
        ideal, steady, w0 = ideal_limit_cycle(gyro.basis, c)   # cached by the model build
        lead = scale_factor_correction(ideal, steady, w0)
        t_lead = time.perf_counter() - t0
        t0 = time.perf_counter()
        orbit = periodic_orbit_scale_factor(ideal.system, steady)
        t_orbit = time.perf_counter() - t0
        extra = f", closed form {closed_form(c, steady):.6e}" if model == "quartic" else ""
        print(f"  {model:<8} c = {lead:.6e} (leading order, {t_lead * 1e3:.2f} ms), "
              f"all orders {orbit.correction:.6e} (rel. diff {orbit.correction / lead - 1:+.1e},"
              f" direct projection {orbit.direct:.6e}, {t_orbit:.2f} s){extra}; "
              f"r = {gyro.precession_prediction.cycle_amplitude:.4f}", flush=True)


def operating_point() -> None:
    print("2. c over the operating point (exact electrostatics, leading order)")
    base = ParameterSet({})
    for name, values in (("excitation.dc_voltage", (8.0, 10.0, 14.0)),
                         ("excitation.ac_voltage", (2.5, 4.0, 5.0)),
                         ("resonator.quality_factor", (30000.0, 68230.0, 150000.0))):
        row = []
        for v in values:
            gyro = GyroModel.from_parameters(base.updated({name: v}))
            row.append(f"{v:g}: {gyro.scale_factor_correction:.4e} "
                       f"(r {gyro.precession_prediction.cycle_amplitude:.3f})")
        print(f"  {name:<26} " + ", ".join(row), flush=True)
    gyro = GyroModel.from_parameters(base.updated({"excitation.ac_voltage": 1.0}))
    print(f"  below threshold (dW = 1 V): c = {gyro.scale_factor_correction:g}")
    t0 = time.perf_counter()
    for k in range(20):
        gyroscopic_scale_correction(gyro.basis, replace_q(gyro, 60000.0 + k))
    print(f"  uncached cost (new parameter set each call): "
          f"{(time.perf_counter() - t0) / 20 * 1e3:.1f} ms per call")


def replace_q(gyro: GyroModel, q: float):
    from dataclasses import replace  # noqa: PLC0415
    return replace(gyro.coefficients, damping=1.0 / q)


def direct(basis, eps: float, ratio: float, rate_hat: float = 1e-3) -> None:
    base = modal_coefficients(basis, 2000.0, Excitation(10.0, 4.0), Defects())
    coeffs = scaled(basis, damping=eps * ratio, dc=10.0, ac=4.0,
                    electro_scale=eps / (base.electrostatic * base.voltage_squared[1]))
    system = ModalSystem.from_coefficients(ideal_coefficients(basis, coeffs))
    ideal, steady, w0 = ideal_limit_cycle(basis, coeffs)
    lead = scale_factor_correction(ideal, steady, w0)
    orbit = periodic_orbit_scale_factor(system, steady)
    nu = system.nu
    period = 2 * math.pi / nu
    tau_end = 8 * 2.0 / (eps * ratio)
    taus = period * np.arange(int(tau_end / period) + 1)
    t0 = time.perf_counter()
    sol = solve_ivp(lambda t, y: system.full_rhs(t, y, rate_hat), (0.0, taus[-1]),
                    orbit.orbit, t_eval=taus, rtol=1e-10, atol=1e-13, method="DOP853")
    wall = time.perf_counter() - t0
    c, s = np.cos(nu * taus), np.sin(nu * taus)
    yc, ys, dyc, dys = sol.y
    theta = orbital_elements_array(np.stack(
        [yc * c - dyc / nu * s, yc * s + dyc / nu * c, ys * c - dys / nu * s,
         ys * s + dys / nu * c], axis=1))["theta"]
    ref = system.eta * rate_hat
    out = []
    for frac in (0.5, 0.75):
        i = int(frac * len(taus))
        out.append((theta[-1] - theta[i]) / (taus[-1] - taus[i]) / ref - 1.0)
    print(f"  eps {eps:.0e}, 1/Q = eps/{1 / ratio:.0f}: c leading {lead:.5e}, all orders "
          f"{orbit.correction:.5e}; full ODE {tau_end:.0f} tau ({wall:.0f} s): second half "
          f"{out[0]:.5e}, last quarter {out[1]:.5e} (last quarter / all orders - 1 = "
          f"{out[1] / orbit.correction - 1:+.1e})", flush=True)


def main() -> None:
    table1()
    operating_point()
    print("3. scaled problem, direct full ODE from its periodic orbit (Omega/omega = 1e-3)")
    basis = reduce_structure(Geometry(), Material(), 3)
    direct(basis, 8e-3, 0.25)
    direct(basis, 4e-3, 0.125)
    for eps in (2e-3, 1e-3):
        base = modal_coefficients(basis, 2000.0, Excitation(10.0, 4.0), Defects())
        coeffs = scaled(basis, damping=eps / 8, dc=10.0, ac=4.0,
                        electro_scale=eps / (base.electrostatic * base.voltage_squared[1]))
        ideal, steady, w0 = ideal_limit_cycle(basis, coeffs)
        orbit = periodic_orbit_scale_factor(ideal.system, steady)
        print(f"  eps {eps:.0e}, 1/Q = eps/8: c leading {scale_factor_correction(ideal, steady, w0):.5e}"
              f", all orders {orbit.correction:.5e} (no direct run: 2Q = {16 / eps:.0f} tau)")


if __name__ == "__main__":
    main()
