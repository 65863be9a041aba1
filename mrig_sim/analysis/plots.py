"""PNG plots of an analysis (``mrig-sim analyze --plots DIR``), matplotlib with the Agg backend.

Four files, named ``<bag>_<what>.png``:

* ``angle``: rotation angle, true vs estimated (Imu yaw) [rad], and their difference [rad];
* ``precession``: modal precession rate per segment, measured vs analytic (4.7) [rad/s], and
  the measured-minus-analytic difference [rad/s];
* ``energy_quadrature``: energy E and quadrature q (fractions of the gap) over time [s];
* ``drift``: drift of the rate output (input-rate equivalent) [deg/h] vs true rate [rad/s].
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .analyze import Analysis


def _pyplot():
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt  # noqa: PLC0415

    return plt


def _shade_segments(ax, analysis: Analysis) -> None:
    """Grey bands: the fit windows of the segments."""
    for k, (seg, win) in enumerate(zip(analysis.segments, analysis.windows, strict=True)):
        ax.axvspan(analysis.data.t[win[0]], seg.end, color="0.92", lw=0, zorder=0,
                   label="fit windows" if k == 0 else None)


def write_plots(analysis: Analysis, out_dir: str | Path, stem: str | None = None) -> list[Path]:
    """Write the four PNGs into ``out_dir`` (created); returns their paths."""
    plt = _pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data, rows = analysis.data, analysis.report["segments"]
    stem = stem or data.path.name
    t = data.t
    paths = []

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True,
                                   gridspec_kw={"height_ratios": [2, 1]})
    ax1.plot(t, analysis.true_angle, label="true angle (integral of the true rate)", lw=2)
    ax1.plot(t, data.yaw, "--", label="estimated angle (Imu yaw)", lw=1.2)
    ax1.set_ylabel("rotation angle [rad]")
    ax1.set_title(f"{stem}: rotation angle")
    ax2.plot(t, data.yaw - analysis.true_angle, color="C3", lw=1)
    ax2.set_ylabel("estimated - true [rad]")
    ax2.set_xlabel("time [s]")
    for ax in (ax1, ax2):
        _shade_segments(ax, analysis)
        ax.grid(alpha=0.3)
    ax1.legend(loc="best")
    paths.append(_save(fig, out / f"{stem}_angle.png", plt))

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True,
                                   gridspec_kw={"height_ratios": [2, 1]})
    idx = [r["index"] for r in rows]
    meas = np.array([r["measured_precession_rate_rad_s"] for r in rows])
    ana = np.array([r["analytic_precession_rate_rad_s"] for r in rows])
    lin = np.array([r["analytic_linear_rate_rad_s"] for r in rows])
    ax1.plot(idx, lin, "s", mfc="none", ms=10, label="eta * Omega")
    ax1.plot(idx, ana, "o", ms=7, label="analytic (4.7) on recorded r, q")
    ax1.plot(idx, meas, "x", ms=9, mew=2, label="measured (fit of theta)")
    ax1.set_ylabel("modal precession rate [rad/s]")
    ax1.legend(loc="best")
    ax1.set_title(f"{stem}: precession per constant-rate segment")
    ax2.plot(idx, meas - ana, "o-", color="C3")
    ax2.set_ylabel("measured - analytic [rad/s]")
    ax2.set_xlabel("segment")
    ax2.set_xticks(idx, [f"{i}\n{r['true_rate_rad_s']:g} rad/s" for i, r in zip(idx, rows,
                                                                                  strict=True)])
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    paths.append(_save(fig, out / f"{stem}_precession.png", plt))

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    ax1.plot(t, data.energy, lw=1)
    ax1.set_ylabel("energy E = (r^2 + q^2)/2 [gap^2]")
    ax1.set_title(f"{stem}: energy and quadrature")
    ax2.plot(t, data.quadrature, lw=1, color="C1")
    ax2.set_ylabel("quadrature q [gap]")
    ax2.set_xlabel("time [s]")
    for ax in (ax1, ax2):
        _shade_segments(ax, analysis)
        ax.grid(alpha=0.3)
    paths.append(_save(fig, out / f"{stem}_energy_quadrature.png", plt))

    fig, ax = plt.subplots(figsize=(7, 5))
    rate = np.array([r["true_rate_rad_s"] for r in rows])
    drift = np.array([r["drift_deg_h"] for r in rows])
    ana_d = np.array([r["analytic_drift_rad_s"] for r in rows]) * 180.0 / np.pi * 3600.0
    ax.plot(rate, drift, "o", ms=7, label="measured drift")
    ax.plot(rate, ana_d, "x", ms=8, label="(4.7) nonlinear term / eta")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel("true rate [rad/s]")
    ax.set_ylabel("drift (input-rate equivalent) [deg/h]")
    ax.set_title(f"{stem}: drift vs true rate")
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out / f"{stem}_drift.png", plt))
    return paths


def _save(fig, path: Path, plt) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
