"""Measurement: the ideal pumped disk's scale factor from the full fast ODE (issue 8 item 8).

First-order averaging gives exactly eta Omega for the ideal disk (docs/model.md section 7).
The full modal ODE at the Table 1 parameters costs ~30 s of wall time per simulated ms
(DOP853, rtol 1e-10, 4.5 MHz), too slow to resolve a 1e-6 scale-factor change, so this script
measures on the scaled problem of test/test_dynamics_averaging.py (Q and e scaled so that the
small parameter eps = e P1 ~ 1e-3..4e-3, base rate Omega/omega = 2e-4 .. 1e-3) and prints the
relative deviation SF - 1 of the full ODE's mean precession rate from eta Omega for each
(eps, rate); the scaling in eps and rate extrapolates it to the real eps ~ 7.5e-5 and
Omega/omega ~ 3.5e-7 (10 rad/s).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))

from test_dynamics_averaging import compare, scaled  # noqa: E402

from mrig_sim.dynamics.precession import ideal_coefficients, pumped_standing_wave  # noqa: E402
from mrig_sim.dynamics.slow_flow import SlowFlow  # noqa: E402
from mrig_sim.dynamics.system import ModalSystem  # noqa: E402
from mrig_sim.resonator.parameters import Defects, Excitation, Geometry, Material  # noqa: E402
from mrig_sim.resonator.reduction import modal_coefficients, reduce_structure  # noqa: E402


def main() -> None:
    basis = reduce_structure(Geometry(), Material(), 3)
    for eps in (4e-3, 2e-3, 1e-3):
        base = modal_coefficients(basis, 2000.0, Excitation(10.0, 4.0), Defects())
        scale = eps / (base.electrostatic * base.voltage_squared[1])
        coeffs = scaled(basis, damping=eps / 8.0, electro_scale=scale, dc=10.0, ac=4.0)
        ideal = SlowFlow.from_system(ModalSystem.from_coefficients(
            ideal_coefficients(basis, coeffs)))
        x0 = pumped_standing_wave(ideal)
        for rate_hat in (1e-3, 5e-4):
            tau = 3000.0
            avg, full, system = compare(coeffs, x0, rate_hat, tau, samples=301)
            t = np.linspace(0.0, tau, 301)
            sl = slice(50, None)
            slope_full = np.polyfit(t[sl], full["theta"][sl], 1)[0]
            slope_avg = np.polyfit(t[sl], avg["theta"][sl], 1)[0]
            ref = system.eta * rate_hat
            print(f"eps {eps:.0e} rate/omega {rate_hat:.0e}: full SF - 1 = "
                  f"{slope_full / ref - 1:+.3e}, averaged SF - 1 = {slope_avg / ref - 1:+.3e}, "
                  f"r = {full['r'][-1]:.4f}", flush=True)


if __name__ == "__main__":
    main()
