"""The paper's Figs. 17, 18, 20, 21, 22 and 23 reproduced with our model (``mrig-sim figures``).

Each figure is a PNG (matplotlib, Agg backend) with labelled axes in SI units and a title that
states the parameters; :func:`make_figures` also writes ``figures.json`` next to the PNGs with
the key numbers of every figure (read it back with :func:`figure_notes`) so that the docs can
quote them.

* **Fig. 17** -- transition curves of the principal parametric tongue of the ideal disk, from
  the closed form of eq. (4.12) (:func:`mrig_sim.dynamics.analytic.tongue_margin`,
  :func:`~mrig_sim.dynamics.analytic.transition_ac_voltage`) over a grid of pump frequencies
  Lambda/2pi = (2 + sigma1) f: (a) the smallest W that destabilises rest for several dW,
  (b) the smallest dW for several W.
* **Fig. 18** -- amplitude-frequency response (max |C| of the single-mode steady state, as a
  fraction of the gap) from :func:`~mrig_sim.dynamics.analytic.frequency_response`, stable
  branches solid, unstable dashed, for several W at fixed dW and several dW at fixed W.
* **Fig. 20** -- the slow-flow limit cycle (a, m, b, n versus t) at the paper's point
  (W = 10 V, dW = 4 V, sigma1 = -6.5e-4, Omega = 10 rad/s) if our model oscillates there,
  otherwise at our working point (the pump at the tongue centre), with the reason on the figure.
* **Figs. 21-23** -- precession rate of the pumped standing wave versus Omega, dW, W, d_E and
  d_rho.  The paper continued the limit cycle with Matcont; here **continuation is a parameter
  sweep of simulated limit cycles**: each point of a sweep starts from the previous point's
  final state (the basis of the Ritz reduction is reused across the sweep), settles, and the
  mean modal rate d theta/dt is the total unwrapped angle over an integer number N of
  half-turns of theta (theta has period pi, and with defects the rate is non-uniform with that
  period) divided by the time they took; N and the window are reported per point.  Without a
  single half-turn within the longest window the pattern is *locked in* (rate 0) when its
  instantaneous rate has also died out.

The defective-disk curves are compared with the first-order phase reduction of the defect on
the pumped limit-cycle family (:func:`mrig_sim.dynamics.analytic.phase_reduction`,
d theta/dt = eta Omega + F(theta)), which predicts the measured mean rates and the lock-in.

Run times on 2 cores (``--jobs 2``, Table 1 defaults): all figures about 70 s, ``--quick``
about 16 s (``--only 17,18 --quick`` about 5 s); each run stores its own in ``figures.json``
(``timing_s``, per task in ``timing_s.task_seconds``).

Layout: one module per figure (``fig17_transition_curves`` ... ``fig23_rate_vs_defects``),
:mod:`.common` (constants, settings, context, plotting helpers), :mod:`.tasks` (worker
processes), :mod:`.operating_point`, :mod:`.registry` (figure number -> plan/draw, the
driver).  The numerics live in :mod:`mrig_sim.dynamics.tongue`,
:mod:`mrig_sim.dynamics.frequency_response` and :mod:`mrig_sim.dynamics.limit_cycle`.
"""

from __future__ import annotations

from mrig_sim.analysis.figures.common import (
    FIG17_VOLTAGES,
    FIGURES,
    FILE_NAMES,
    NOTES_FILE,
    PAPER_CAPTIONS,
)
from mrig_sim.analysis.figures.registry import PLANS, figure_notes, make_figures, parse_only

__all__ = ["FIG17_VOLTAGES", "FIGURES", "FILE_NAMES", "NOTES_FILE", "PAPER_CAPTIONS", "PLANS",
           "figure_notes", "make_figures", "parse_only"]
