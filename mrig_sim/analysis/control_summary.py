"""Per-segment summary of ``resonator/control`` for ``mrig-sim analyze`` (issue 9 item 7).

:func:`control_stats` condenses the loop states recorded in a segment's fit window: how well
the amplitude loop holds its set-point and the quadrature loop nulls q (filtered values, gap
fractions), and how often a loop sat at its limit. ``None`` when the bag has no
``resonator/control`` messages in the window (bags of older versions).
"""

from __future__ import annotations

import numpy as np

from .bagdata import BagData

#: the fields the summary needs (names of mrig_sim/sensor/control_row.py)
NEEDED = ("mode", "amplitude_error", "quadrature_filtered", "saturated_amplitude",
          "saturated_quadrature")


def control_stats(data: BagData, t_lo: float, t_hi: float) -> dict | None:
    """Summary of the control rows stamped in [t_lo, t_hi] [s from the first sample]:
    ``samples``, ``whole_angle_fraction`` (rows with mode whole_angle), and over the
    whole_angle rows the mean and RMS amplitude error and the mean and largest |.| of the
    filtered quadrature [gap fractions], the fraction of rows with each loop saturated."""
    c = data.control
    if not c or any(k not in c for k in NEEDED):
        return None
    t = (c["stamp_ns"] - data.t0_ns) / 1e9
    sel = (t >= t_lo - 1e-9) & (t <= t_hi + 1e-9)
    if not np.any(sel):
        return None
    closed = sel & (c["mode"] == 1.0)
    out: dict = {"samples": int(np.sum(sel)),
                 "whole_angle_fraction": float(np.sum(closed) / np.sum(sel))}
    if not np.any(closed):
        return out | {"amplitude_error_mean": None, "amplitude_error_rms": None,
                      "quadrature_mean": None, "quadrature_abs_max": None,
                      "amplitude_saturated_fraction": None,
                      "quadrature_saturated_fraction": None}
    err, q = c["amplitude_error"][closed], c["quadrature_filtered"][closed]
    return out | {
        "amplitude_error_mean": float(np.mean(err)),
        "amplitude_error_rms": float(np.sqrt(np.mean(err * err))),
        "quadrature_mean": float(np.mean(q)),
        "quadrature_abs_max": float(np.max(np.abs(q))),
        "amplitude_saturated_fraction": float(np.mean(c["saturated_amplitude"][closed])),
        "quadrature_saturated_fraction": float(np.mean(c["saturated_quadrature"][closed])),
    }


def control_lines(segments: list[dict]) -> list[str]:
    """Text lines of ``analyze`` for the segments that ran whole_angle."""
    lines = []
    for r in segments:
        st = r.get("control")
        if not st or st.get("amplitude_error_mean") is None:
            continue
        lines.append(
            f"segment {r['index']} control (resonator/control, {st['samples']} rows): "
            f"amplitude error mean {st['amplitude_error_mean']:+.3e} rms "
            f"{st['amplitude_error_rms']:.3e}, quadrature mean {st['quadrature_mean']:+.3e} "
            f"max |q| {st['quadrature_abs_max']:.3e} (gap); saturated: amplitude "
            f"{st['amplitude_saturated_fraction']:.0%}, quadrature "
            f"{st['quadrature_saturated_fraction']:.0%}")
    return lines
