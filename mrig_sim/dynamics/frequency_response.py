"""Branches of the amplitude-frequency response (Fig. 18) of the pumped ideal disk.

:func:`frf_branches` scans the pump detuning sigma1 [1] with
:func:`mrig_sim.dynamics.analytic.frequency_response` (single-mode steady states, amplitude as
a fraction of the gap, stability from the slow flow's Jacobian) and links the points into
continuous branches, closed at the tongue edges of :mod:`mrig_sim.dynamics.tongue`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mrig_sim.dynamics import analytic
from mrig_sim.dynamics.tongue import tongue_center, tongue_edges
from mrig_sim.resonator.reduction import ModalCoefficients


def frf_branches(coeffs: ModalCoefficients, dc: float, ac: float, coarse: int,
                 fine: int) -> list[list[analytic.BranchPoint]]:
    """Branches of the amplitude-frequency response at (W, dW), each a list ordered in sigma1.

    A coarse detuning scan locates where nonzero steady states inside the gap exist; a fine
    scan over that interval (clustered at the tongue edges, where the branches leave the rest
    state with a square-root law) is split into branches by continuity of the phase and the
    amplitude.  A branch ending next to a tongue edge is closed with the edge point (amplitude
    0, where it bifurcates from rest).
    """
    c = coeffs.with_voltages(dc, ac)
    center = tongue_center(coeffs, dc, ac)
    width = coeffs.electrostatic * coeffs.with_voltages(dc, ac).voltage_squared[1]
    lo, hi = center - 40.0 * width - 3.0 * abs(center), center + 2.0 * width
    grid = np.linspace(lo, hi, coarse)
    found = sorted({p.detuning for p in analytic.frequency_response(c, grid)})
    if not found:
        return []
    step = grid[1] - grid[0]
    s_lo, s_hi = max(lo, found[0] - step), min(hi, found[-1] + step)
    parts = [np.linspace(s_lo, s_hi, fine)]
    edges = [e for e in tongue_edges(coeffs, dc, ac) if math.isfinite(e)]
    span = (s_hi - s_lo) / fine
    for e in edges:
        offsets = span * np.array([1e-3, 1e-2, 0.05, 0.15, 0.35, 0.7])
        parts += [e - offsets, e + offsets]
    sig = np.unique(np.concatenate(parts))
    branches = _track(analytic.frequency_response(c, sig[(sig >= s_lo) & (sig <= s_hi)]))
    for br in branches:
        for end, pos in ((br[0], 0), (br[-1], len(br))):
            near = [e for e in edges if abs(end.detuning - e) <= 1.5 * span]
            if near and end.amplitude < 0.25:
                br.insert(pos, analytic.BranchPoint(near[0], 0.0, end.phase, end.stable))
                break
    return branches


def _track(points: Sequence[analytic.BranchPoint], tol: float = 0.25) -> list[list]:
    """Link branch points of consecutive detunings by nearest (phase mod pi, amplitude)."""
    by_sigma: dict[float, list] = {}
    for p in points:
        by_sigma.setdefault(p.detuning, []).append(p)
    branches: list[list] = []
    open_: list[list] = []
    for sigma in sorted(by_sigma):
        pts = by_sigma[sigma]
        pairs = []
        for bi, br in enumerate(open_):
            last = br[-1]
            for pi_, p in enumerate(pts):
                dphase = abs((p.phase - last.phase + 0.5 * math.pi) % math.pi - 0.5 * math.pi)
                pairs.append((dphase / math.pi + 0.5 * abs(p.amplitude - last.amplitude),
                              bi, pi_))
        used_b: set = set()
        taken: set = set()
        still_open = []
        for d, bi, pi_ in sorted(pairs):
            if d > tol or bi in used_b or pi_ in taken:
                continue
            open_[bi].append(pts[pi_])
            used_b.add(bi)
            taken.add(pi_)
            still_open.append(open_[bi])
        for pi_, p in enumerate(pts):
            if pi_ not in taken:
                br = [p]
                branches.append(br)
                still_open.append(br)
        open_ = still_open
    return branches
