"""Benchmark: eigenproblem + Ritz reduction, and `mrig-sim modes` end to end.

Targets (issue 2): `mrig-sim modes` end to end < 1 s; eigenproblem + coefficients < 0.3 s
(they are re-run whenever the node's geometry changes).  Prints medians over repeated runs and
the ratio to each target (< 1 meets it).  Machines here are shared: read the ratios.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

from mrig_sim.resonator.parameters import Excitation, Geometry, Material, Defects
from mrig_sim.resonator.reduction import modal_coefficients, reduce_structure


def main() -> None:
    runs = []
    for b in (200e-6, 210e-6, 220e-6, 205e-6, 215e-6, 210e-6, 208e-6):
        t0 = time.perf_counter()
        basis = reduce_structure(Geometry(inner_radius=b), Material(), 3)
        modal_coefficients(basis, 68230.0, Excitation(), Defects())
        runs.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    for _ in range(200):
        modal_coefficients(basis, 68230.0, Excitation(dc_voltage=11.0), Defects(1e-6, 0.3))
    retune = (time.perf_counter() - t0) / 200
    cli = []
    for _ in range(5):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "mrig_sim.cli", "modes", "--json"], check=True,
                       capture_output=True)
        cli.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "pass"], check=True)
    bare = time.perf_counter() - t0
    eig = statistics.median(runs)
    end = statistics.median(cli)
    print(f"eigenproblem + reduction + coefficients: median {eig * 1e3:7.1f} ms "
          f"(min {min(runs) * 1e3:.1f}, max {max(runs) * 1e3:.1f}); target 300 ms, "
          f"ratio {eig / 0.3:.3f}")
    print(f"coefficients only (voltages/defects change): {retune * 1e6:7.1f} us")
    print(f"mrig-sim modes end to end:                median {end * 1e3:7.1f} ms; target 1000 ms, "
          f"ratio {end:.3f} (bare interpreter start {bare * 1e3:.0f} ms)")


if __name__ == "__main__":
    main()
