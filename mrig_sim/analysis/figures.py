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
"""

from __future__ import annotations

import json
import math
import os
import textwrap
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from mrig_sim.dynamics import analytic
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.orbital import (
    PatternAngleUnwrapper,
    orbital_elements_array,
    rim_amplitude_array,
)
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.params import ParameterSet
from mrig_sim.resonator.reduction import ModalCoefficients

#: figure numbers this module reproduces
FIGURES = (17, 18, 20, 21, 22, 23)
NOTES_FILE = "figures.json"

#: the paper's operating point (Figs. 20-23)
PAPER_DC = 10.0
PAPER_AC = 4.0
PAPER_DETUNING = -6.5e-4
PAPER_RATE = 10.0
#: d_rho of the "defective disk" when the configuration has no defect of its own
DEFECT_DENSITY = 3e-7

FIG17_VOLTAGES = (1.0, 5.0, 10.0, 15.0, 20.0)
FIG18_DC_LIST = (1.0, 5.0, 10.0, 20.0)      # panel (a), at FIG18_AC
FIG18_AC = 10.0
FIG18_AC_LIST = (5.0, 10.0, 15.0, 20.0)     # panel (b), at FIG18_DC
FIG18_DC = 10.0
FIG23_RATES = (5.0, 10.0, 20.0)

PAPER_CAPTIONS = {
    17: "Transition curves in the region of the main parametric resonance. Variation of the "
        "variable voltage component",
    18: "Amplitude-frequency characteristics for a parametrically excited resonator",
    20: "Integration results of the system in slow variables (W = 10 V, dW = 4 V, "
        "sigma1 = -6.5e-4, Omega = 10 rad/s)",
    21: "Dependence of the precession frequency on the angular velocity (W = 10 V, dW = 4 V, "
        "sigma1 = -6.5e-4)",
    22: "Dependence of the precession frequency on the magnitude of the (a) variable component "
        "and (b) constant component of the electric field (Omega = 10 rad/s, sigma1 = -6.5e-4)",
    23: "Dependence of the precession frequency on the parameter (a) d_E and (b) d_rho "
        "(W = 10 V, dW = 4 V, sigma1 = -6.5e-4)",
}

FILE_NAMES = {
    17: "fig17_transition_curves.png",
    18: "fig18_frequency_response.png",
    20: "fig20_limit_cycle.png",
    21: "fig21_rate_vs_omega.png",
    22: "fig22_rate_vs_voltage.png",
    23: "fig23_rate_vs_defects.png",
}

CONTINUATION_NOTE = ("continuation = parameter sweep of simulated limit cycles (each point starts "
                     "from the previous one's final state); rate = total unwrapped modal angle "
                     "over N half-turns / their duration")


@dataclass(frozen=True)
class Settings:
    """Grid sizes and run lengths (``quick`` = coarse grids and short runs)."""

    quick: bool
    tongue_points: int          # pump-frequency grid of Fig. 17
    frf_coarse: int             # detuning grid to locate the branches of Fig. 18
    frf_fine: int               # detuning grid over the branches
    settle_first: float         # [s] settling of the first point of a sweep (from rest)
    settle_next: float          # [s] settling of later points (from the previous limit cycle)
    half_turns: int             # N: half-turns of theta averaged over
    max_window: float           # [s] longest measuring window
    sample_dt: float            # [s] sampling of theta
    lockin_iterations: int
    omega_grid: tuple[float, ...]
    ac_points: int
    dc_points: int
    defect_points: int

    @classmethod
    def make(cls, quick: bool) -> Settings:
        if quick:
            return cls(quick=True, tongue_points=61, frf_coarse=16, frf_fine=36,
                       settle_first=0.4, settle_next=0.15, half_turns=2, max_window=6.0,
                       sample_dt=1e-3, lockin_iterations=5,
                       omega_grid=(1.0, 3.0, 5.5, 10.0, 20.0), ac_points=4, dc_points=4,
                       defect_points=4)
        return cls(quick=False, tongue_points=241, frf_coarse=30, frf_fine=110,
                   settle_first=0.6, settle_next=0.25, half_turns=4, max_window=40.0,
                   sample_dt=1e-3, lockin_iterations=10,
                   omega_grid=(0.5, 1.0, 2.0, 3.0, 4.0, 4.5, 5.0, 5.25, 5.5, 6.0, 7.0, 8.0,
                               10.0, 12.5, 15.0, 20.0, 25.0, 30.0),
                   ac_points=15, dc_points=16, defect_points=13)

    def measure_options(self, first: bool) -> dict:
        return {"settle": self.settle_first if first else self.settle_next,
                "half_turns": self.half_turns, "max_window": self.max_window,
                "sample_dt": self.sample_dt}


# ----------------------------------------------------------------------------- analytic helpers

def pump_frequency_hz(coeffs: ModalCoefficients, detuning: float | np.ndarray) -> np.ndarray:
    """Lambda / 2 pi = (2 + sigma1) f [Hz]."""
    return (2.0 + np.asarray(detuning, dtype=float)) * coeffs.omega / (2.0 * math.pi)


def _with(coeffs: ModalCoefficients, dc: float, ac: float, detuning: float) -> ModalCoefficients:
    return replace(coeffs.with_voltages(dc, ac), detuning=detuning)


def tongue_margin_at(coeffs: ModalCoefficients, dc: float, ac: float, detuning: float) -> float:
    """Eq. (4.12) margin of the rest state (> 0: unstable, inside the tongue)."""
    return analytic.tongue_margin(_with(coeffs, dc, ac, detuning))


def tongue_center(coeffs: ModalCoefficients, dc: float, ac: float) -> float:
    """sigma1 at the tongue centre (delta = 0): 2 sqrt(1 - e P0) - 2."""
    p0 = coeffs.with_voltages(dc, ac).voltage_squared[0]
    return 2.0 * math.sqrt(1.0 - coeffs.electrostatic * p0) - 2.0


def tongue_edges(coeffs: ModalCoefficients, dc: float, ac: float) -> tuple[float, float]:
    """(sigma_low, sigma_high) where the rest state changes stability (nan if below threshold)."""
    center = tongue_center(coeffs, dc, ac)

    def margin(s: float) -> float:
        return tongue_margin_at(coeffs, dc, ac, s)

    if margin(center) <= 0.0:
        return math.nan, math.nan
    span = 2.0 * coeffs.electrostatic * coeffs.with_voltages(dc, ac).voltage_squared[1] + 1e-9
    lo, hi = center - span, center + span
    while margin(lo) > 0.0:
        lo -= span
    while margin(hi) > 0.0:
        hi += span
    return (float(brentq(margin, lo, center, xtol=1e-15)),
            float(brentq(margin, center, hi, xtol=1e-15)))


def transition_dc_voltage(coeffs: ModalCoefficients, ac: float, detuning: float,
                          dc_max: float = 60.0, samples: int = 241) -> float:
    """Smallest W [V] that destabilises rest at pump detuning ``detuning`` and AC voltage ``ac``.

    Same closed form (4.12) as :func:`~mrig_sim.dynamics.analytic.transition_ac_voltage`, with W
    as the unknown; ``nan`` when no W up to ``dc_max`` does.
    """
    grid = np.linspace(0.0, dc_max, samples)
    values = [tongue_margin_at(coeffs, w, ac, detuning) for w in grid]
    for lo, hi, m_lo, m_hi in zip(grid[:-1], grid[1:], values[:-1], values[1:], strict=True):
        if m_lo <= 0.0 < m_hi:
            return float(brentq(lambda w: tongue_margin_at(coeffs, w, ac, detuning), lo, hi,
                                xtol=1e-10))
    return math.nan


def closed_form_threshold_ac(coeffs: ModalCoefficients, dc: float) -> float:
    """dW with e P1 = 2/Q (nu = 1): P1 = 4 W dW/pi + 2 dW^2/pi, solved for dW >= 0."""
    target = 2.0 * coeffs.damping / coeffs.electrostatic      # P1 = 2 / (Q e)
    # (2/pi) dW^2 + (4 W/pi) dW - target = 0
    a, b = 2.0 / math.pi, 4.0 * dc / math.pi
    return (-b + math.sqrt(b * b + 4.0 * a * target)) / (2.0 * a)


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


# ----------------------------------------------------------------------- limit-cycle measurement

#: lock-in test of :func:`measure_precession`: every LOCK_CHECK_S seconds, the pattern counts as
#: standing still when both its instantaneous rate and its mean rate since the previous check
#: are below LOCK_RATE_FRACTION |eta Omega|; two such checks in a row end the window early
LOCK_CHECK_S = 1.0
LOCK_RATE_FRACTION = 1e-4


def _wrapped_angle(x: np.ndarray) -> float:
    a, m, b, n = x
    return 0.5 * math.atan2(2.0 * (a * b + m * n), a * a + m * m - b * b - n * n)


def measure_precession(model: GyroModel, rate: float, state: np.ndarray | None = None, *,
                       settle: float = 0.5, half_turns: int = 4, max_window: float = 40.0,
                       sample_dt: float = 1e-3) -> dict:
    """Mean modal precession rate of the limit cycle at base rate ``rate`` [rad/s].

    Integrates the slow flow (:class:`SlowFlowStepper`, the node's integrator) from ``state``
    (default: the model's initial standing wave) for ``settle`` seconds, then measures until the
    unwrapped modal angle theta has advanced by ``half_turns`` x pi or ``max_window`` seconds
    passed (or earlier once the pattern stands still, see :data:`LOCK_CHECK_S`).  ``rate`` is
    ``N pi / t_N`` with N the number of whole half-turns completed and t_N the (interpolated)
    time they took: an integer number of periods of the rate's non-uniformity, so its mean is
    exact.  With no whole half-turn the rate is the total
    angle over the window (``half_turns`` 0), unless the pattern is ``locked`` (instantaneous
    rate below 1e-3 |eta Omega| and less than pi/2 of motion): then it is the final
    instantaneous rate (about 0).

    Keys: rate, eta_rate, ratio (rate / eta_rate), eq47 (eq. 4.7 with the cycle mean of r q),
    half_turns, window_s, settle_s, locked, status (ok | decayed | contact), r_mean, rq_mean,
    q_abs_max, amplitude_max, final_state.
    """
    x0 = model.initial_state() if state is None else np.asarray(state, dtype=float)
    stepper = SlowFlowStepper(model.flow, x0, model.max_step)
    coeffs = model.coefficients
    eta_rate = coeffs.eta * rate
    out = {"omega_rad_s": float(rate), "eta_rate": float(eta_rate), "rate": math.nan,
           "ratio": math.nan, "eq47": math.nan, "half_turns": 0, "window_s": 0.0,
           "settle_s": float(settle), "locked": False, "status": "ok", "r_mean": math.nan,
           "rq_mean": math.nan, "q_abs_max": math.nan, "amplitude_max": math.nan,
           "final_state": None}
    for _ in range(max(1, round(settle / sample_dt))):
        if stepper.step(sample_dt, rate) != "ok":
            out["status"] = "contact"
            return out
    x = stepper.state
    if float(x @ x) < 1e-12:
        out["status"] = "decayed"
        return out
    n_max = max(2, round(max_window / sample_dt))
    xs = np.empty((n_max + 1, 4))
    xs[0] = x
    unwrap = PatternAngleUnwrapper(_wrapped_angle(x))
    theta0 = unwrap.value
    target = half_turns * math.pi
    check = max(1, round(LOCK_CHECK_S / sample_dt))
    still = 0
    last_check = theta0
    small = LOCK_RATE_FRACTION * max(abs(eta_rate), 1e-3)
    k = 0
    for k in range(1, n_max + 1):
        if stepper.step(sample_dt, rate) != "ok":
            out["status"] = "contact"
            return out
        x = stepper.state
        xs[k] = x
        theta = unwrap.update(_wrapped_angle(x))
        if abs(theta - theta0) >= target:
            break
        if k % check == 0:      # locked in: standing still at two consecutive checks
            moved = abs(theta - last_check)
            last_check = theta
            quiet = moved < small * LOCK_CHECK_S and abs(stepper.precession_rate(rate)) < small
            still = still + 1 if quiet else 0
            if still >= 2:
                break
    xs = xs[:k + 1]
    if float(xs[-1] @ xs[-1]) < 1e-12:
        out["status"] = "decayed"
        return out
    el = orbital_elements_array(xs)
    theta = el["theta"] - el["theta"][0]
    total = float(theta[-1])
    turns = int(abs(total) // math.pi)
    if turns >= 1:
        level = turns * math.pi
        j = int(np.argmax(np.abs(theta) >= level))
        a0, a1 = abs(theta[j - 1]), abs(theta[j])
        t_n = (j - 1 + (level - a0) / (a1 - a0)) * sample_dt
        mean_rate = math.copysign(level, total) / t_n
        sl = slice(0, j + 1)
    else:
        t_n = k * sample_dt
        mean_rate = total / t_n
        sl = slice(None)
    rq = el["r"][sl] * el["q"][sl]
    rq_mean = float(np.mean(rq))
    inst = stepper.precession_rate(rate)
    locked = (turns == 0 and abs(total) < 0.5 * math.pi
              and abs(inst) < 1e-3 * max(abs(eta_rate), 1e-3))
    if locked:      # the mean over the window would only measure the approach to the lock angle
        mean_rate = inst
    amp = rim_amplitude_array(xs)
    out.update(rate=float(mean_rate),
               ratio=float(mean_rate / eta_rate) if eta_rate != 0 else math.nan,
               eq47=float(analytic.free_precession_rate(coeffs, rate, 1.0, rq_mean)),
               half_turns=turns, window_s=float(t_n), locked=bool(locked),
               r_mean=float(np.mean(el["r"][sl])), rq_mean=rq_mean,
               q_abs_max=float(np.max(np.abs(el["q"][sl]))), amplitude_max=float(np.max(amp)),
               final_state=[float(v) for v in stepper.state], instantaneous_rate=float(inst))
    return out


def _run_chain(payload: dict) -> list[dict]:
    """One continuation sweep: points run in order, each from the previous final state."""
    params = ParameterSet(payload["params"])
    basis = payload.get("basis")
    opts = payload["settings"]
    state = None
    results = []
    for updates, rate in payload["points"]:
        model = GyroModel.from_parameters(params.updated(updates), basis=basis)
        basis = model.basis
        res = measure_precession(model, rate, state, **opts(first=state is None))
        res["updates"] = dict(updates)
        results.append(res)
        state = res["final_state"] if res["status"] == "ok" else None
    return results


def _run_lockin(payload: dict) -> dict:
    """Bisection of the lock-in threshold |Omega| of the defective disk (rate 0 below it)."""
    model = GyroModel.from_parameters(ParameterSet(payload["params"]), basis=payload["basis"])
    opts = dict(payload["settings"](first=True))
    opts["half_turns"] = 1

    def rotating(omega: float) -> bool:
        return measure_precession(model, omega, **opts)["half_turns"] >= 1

    lo, hi = 0.0, float(payload["omega_max"])
    if not rotating(hi):
        return {"lower_rad_s": hi, "upper_rad_s": math.inf, "window_s": opts["max_window"]}
    for _ in range(payload["iterations"]):
        mid = 0.5 * (lo + hi)
        if rotating(mid):
            hi = mid
        else:
            lo = mid
    return {"lower_rad_s": lo, "upper_rad_s": hi, "window_s": opts["max_window"]}


class _Options:
    """Picklable ``settings.measure_options``."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings

    def __call__(self, first: bool) -> dict:
        return self.settings.measure_options(first)


def _run_task(task: tuple[str, dict]) -> tuple[object, float]:
    """Run one task; returns (result, CPU-side wall time [s])."""
    t0 = time.perf_counter()
    kind, payload = task
    if kind == "chain":
        result = _run_chain(payload)
    elif kind == "lockin":
        result = _run_lockin(payload)
    elif kind == "frf":
        result = frf_branches(payload["coeffs"], payload["dc"], payload["ac"],
                              payload["coarse"], payload["fine"])
    else:
        raise ValueError(f"unknown task kind {kind!r}")
    return result, time.perf_counter() - t0


# ------------------------------------------------------------------------------- context / plan

@dataclass
class Context:
    """Shared state of one ``make_figures`` run."""

    params: ParameterSet
    settings: Settings
    base: GyroModel               # the configuration as given (basis reused everywhere)
    operating: ParameterSet | None = None
    operating_info: dict | None = None
    sweep_grids: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def basis(self):
        return self.base.basis

    @property
    def coeffs(self) -> ModalCoefficients:
        return self.base.coefficients

    def model(self, updates: Mapping[str, object]) -> GyroModel:
        return GyroModel.from_parameters(self.params.updated(updates), basis=self.basis)

    @property
    def ideal(self) -> ParameterSet:
        return self.operating.updated({"defects.density_amplitude": 0.0,
                                       "defects.stiffness_amplitude": 0.0})

    @property
    def defective(self) -> ParameterSet:
        p = self.operating
        if p["defects.density_amplitude"] or p["defects.stiffness_amplitude"]:
            return p
        return p.updated({"defects.density_amplitude": DEFECT_DENSITY})

    def chain(self, params: ParameterSet, points: Iterable[tuple[Mapping, float]]) -> tuple:
        return ("chain", {"params": params.as_dict(), "basis": self.basis,
                          "settings": _Options(self.settings),
                          "points": [(dict(u), float(r)) for u, r in points]})


def _defect_label(p: ParameterSet) -> str:
    parts = []
    if p["defects.density_amplitude"]:
        parts.append(f"d_rho = {p['defects.density_amplitude']:.3g}")
    if p["defects.stiffness_amplitude"]:
        parts.append(f"d_E = {p['defects.stiffness_amplitude']:.3g}")
    return ", ".join(parts) if parts else "ideal disk"


def _point_label(p: ParameterSet, coeffs: ModalCoefficients) -> str:
    mode = p["excitation.detuning_mode"]
    sigma = (f"sigma1 = {coeffs.detuning:.3e} (tongue centre)" if mode == "tongue_center"
             else f"sigma1 = {coeffs.detuning:.3e}")
    return (f"W = {p['excitation.dc_voltage']:g} V, dW = {p['excitation.ac_voltage']:g} V, "
            f"{sigma}, Q = {p['resonator.quality_factor']:g}")


def _sustains(model: GyroModel, amplitude: float, settings: Settings) -> dict:
    """Does a standing wave started at ``amplitude`` survive 0.5 s (Omega = PAPER_RATE)?"""
    x0 = model.initial_state() * (amplitude / model.initial_amplitude)
    stepper = SlowFlowStepper(model.flow, x0, model.max_step)
    status = "ok"
    for _ in range(round(0.5 / settings.sample_dt)):
        status = stepper.step(settings.sample_dt, PAPER_RATE)
        if status != "ok":
            break
    x = stepper.state
    amp = float(math.sqrt(x @ x))
    if status == "ok" and amp < 1e-6:
        status = "decayed"
    return {"initial_amplitude": amplitude, "status": status, "amplitude_after_0.5s": amp}


def find_operating_point(ctx: Context) -> None:
    """The paper's point if our model oscillates there, else our working point (see Fig. 20)."""
    paper = ctx.params.updated({"excitation.dc_voltage": PAPER_DC,
                                "excitation.ac_voltage": PAPER_AC,
                                "excitation.detuning_mode": "fixed",
                                "excitation.detuning": PAPER_DETUNING})
    m = GyroModel.from_parameters(paper, basis=ctx.basis)
    c = m.coefficients
    branches = analytic.frequency_response(c, [PAPER_DETUNING], max_amplitude=10.0)
    trials = [_sustains(m, a, ctx.settings) for a in (m.initial_amplitude, 0.5, 0.9)]
    info = {
        "paper_point": {"dc_voltage_V": PAPER_DC, "ac_voltage_V": PAPER_AC,
                        "detuning": PAPER_DETUNING, "omega_rad_s": PAPER_RATE,
                        "pump_frequency_hz": float(pump_frequency_hz(c, PAPER_DETUNING))},
        "paper_rest_growth_rate_per_s": float(m.rest_growth_rate),
        "paper_transition_ac_voltage_V": float(analytic.transition_ac_voltage(
            c, PAPER_DC, PAPER_DETUNING)),
        "paper_frf_branches": [{"amplitude": b.amplitude, "stable": b.stable} for b in branches],
        "paper_trials": trials,
    }
    alive = [t for t in trials if t["status"] == "ok"]
    if alive:
        op = paper.updated({"initial.amplitude": alive[0]["initial_amplitude"]})
        info["uses_paper_point"] = True
        info["reason"] = "our model oscillates at the paper's point"
    else:
        op = ctx.params
        if GyroModel.from_parameters(op, basis=ctx.basis).rest_growth_rate <= 0.0:
            op = op.updated({"excitation.detuning_mode": "tongue_center"})
        info["uses_paper_point"] = False
        gap_branch = [b for b in branches if b.amplitude >= 1.0]
        beyond = ", ".join(f"{b.amplitude:.2f} ({'stable' if b.stable else 'unstable'})"
                           for b in gap_branch)
        info["reason"] = (
            f"paper point outside the derived tongue: rest growth rate "
            f"{m.rest_growth_rate:.0f} 1/s, transition dW "
            f"{info['paper_transition_ac_voltage_V']:.1f} V at sigma1 = {PAPER_DETUNING:.2g} "
            f"(our tongue at W = {PAPER_DC:g} V, dW = {PAPER_AC:g} V: sigma1 "
            f"{tongue_edges(c, PAPER_DC, PAPER_AC)[0]:.3g} .. "
            f"{tongue_edges(c, PAPER_DC, PAPER_AC)[1]:.3g}); started at amplitude 0.9 it decays"
            + (f" (its steady states there have amplitudes {beyond} of the gap)" if gap_branch
               else "") + "; shown instead: our working point")
    om = GyroModel.from_parameters(op, basis=ctx.basis)
    info["operating_point"] = {
        "dc_voltage_V": op["excitation.dc_voltage"], "ac_voltage_V": op["excitation.ac_voltage"],
        "detuning_mode": op["excitation.detuning_mode"], "detuning": om.coefficients.detuning,
        "pump_frequency_hz": float(pump_frequency_hz(om.coefficients, om.coefficients.detuning)),
        "rest_growth_rate_per_s": float(om.rest_growth_rate)}
    ctx.operating = op
    ctx.operating_info = info


# ------------------------------------------------------------------------------------- plotting

def _pyplot():
    import matplotlib  # noqa: PLC0415 - keep the CLI start-up light

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    return plt


def _mhz(hz: np.ndarray | float) -> np.ndarray:
    return np.asarray(hz, dtype=float) / 1e6


def _footer(fig, text: str) -> None:
    fig.text(0.01, 0.005, text, fontsize=7, ha="left", va="bottom", color="0.3", wrap=True)


def _save(fig, path: Path) -> None:
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)


# ------------------------------------------------------------------------------------- figure 17

def plan_17(ctx: Context) -> dict:
    return {}


def tongue_outline(coeffs: ModalCoefficients, dc: float | None, ac: float | None,
                   top: float, points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Both edges of the tongue versus the free voltage (the one given as ``None``).

    Returns (voltages, sigma_low, sigma_high, threshold): the free voltage runs from the
    threshold (tip of the tongue, where both edges meet at its centre) to ``top``, densest near
    the tip.  Edges from the closed form (4.12) (:func:`tongue_edges`).
    """
    if ac is None:
        threshold = analytic.starting_ac_voltage(coeffs, dc)
    else:
        threshold = _threshold_dc(coeffs, ac)
    if not math.isfinite(threshold) or threshold >= top:
        return np.array([]), np.array([]), np.array([]), threshold
    volts = threshold + (top - threshold) * np.linspace(0.0, 1.0, points) ** 2
    volts[0] = threshold * (1.0 + 1e-9) + 1e-12
    lo, hi = [], []
    for v in volts:
        edge = tongue_edges(coeffs, dc if dc is not None else v, ac if ac is not None else v)
        lo.append(edge[0])
        hi.append(edge[1])
    return volts, np.array(lo), np.array(hi), threshold


def draw_17(ctx: Context, results: dict, path: Path) -> dict:
    plt = _pyplot()
    c = ctx.coeffs
    s = ctx.settings
    top_ac, top_dc = 40.0, 60.0
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    notes: dict = {"curves_dc": {}, "curves_ac": {}}
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, ac in enumerate(FIG17_VOLTAGES):
        volts, lo, hi, th = tongue_outline(c, None, ac, top_dc, s.tongue_points)
        if len(volts):
            x = _mhz(pump_frequency_hz(c, np.concatenate([lo[::-1], hi])))
            axes[0].plot(x, np.concatenate([volts[::-1], volts]), color=colors[i],
                         label=f"dW = {ac:g} V")
        notes["curves_dc"][f"{ac:g}"] = {
            "threshold_dc_voltage_V": th,
            "tip_pump_hz": float(pump_frequency_hz(c, lo[0])) if len(volts) else None}
    sig_grid = None
    for i, dc in enumerate(FIG17_VOLTAGES):
        volts, lo, hi, th = tongue_outline(c, dc, None, top_ac, s.tongue_points)
        if not len(volts):
            notes["curves_ac"][f"{dc:g}"] = {"threshold_ac_voltage_V": th}
            continue
        x = _mhz(pump_frequency_hz(c, np.concatenate([lo[::-1], hi])))
        axes[1].plot(x, np.concatenate([volts[::-1], volts]), color=colors[i],
                     label=f"W = {dc:g} V")
        # the same curve from analytic.transition_ac_voltage on a pump-frequency grid
        sig_grid = np.linspace(lo[-1], hi[0], max(8, s.tongue_points // 12))
        tr = np.array([analytic.transition_ac_voltage(c, dc, x_, ac_max=top_ac)
                       for x_ in sig_grid])
        axes[1].plot(_mhz(pump_frequency_hz(c, sig_grid)), tr, ".", color=colors[i], ms=4)
        w20 = tongue_edges(c, dc, 20.0)
        notes["curves_ac"][f"{dc:g}"] = {
            "threshold_ac_voltage_V": th, "tip_detuning": float(lo[0]),
            "tip_pump_hz": float(pump_frequency_hz(c, lo[0])),
            "closed_form_ac_voltage_V": closed_form_threshold_ac(c, dc),
            "edges_hz_at_dW_20V": [float(pump_frequency_hz(c, w20[0])),
                                   float(pump_frequency_hz(c, w20[1]))]
            if math.isfinite(w20[0]) else None,
            "transition_grid_min_V": float(np.nanmin(tr)) if np.any(np.isfinite(tr))
            else None}
    paper_hz = _mhz(pump_frequency_hz(c, PAPER_DETUNING))
    f_hz = c.omega / (2 * math.pi)
    for ax, top in ((axes[0], top_dc), (axes[1], top_ac)):
        ax.axvline(paper_hz, color="k", ls=":", lw=1)
        ax.text(paper_hz, 0.98 * top, " paper sigma1 = -6.5e-4", fontsize=7, va="top",
                rotation=90)
        ax.axvline(_mhz(2.0 * f_hz), color="0.6", ls="--", lw=0.8)
        ax.set_xlabel("pump frequency Lambda/2pi [MHz]")
        ax.ticklabel_format(axis="x", useOffset=False)
        ax.set_ylim(0, top)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    axes[0].set_ylabel("DC voltage W [V]")
    axes[0].set_title("(a) tongues in (Lambda, W) for several dW", fontsize=10)
    axes[1].set_ylabel("AC voltage dW [V]")
    axes[1].set_title("(b) tongues in (Lambda, dW) for several W "
                      "(dots: transition_ac_voltage)", fontsize=10)
    dc, ac = ctx.params["excitation.dc_voltage"], ctx.params["excitation.ac_voltage"]
    e = c.electrostatic
    center = tongue_center(c, dc, ac)
    lo, hi = tongue_edges(c, dc, ac)
    wide_lo, wide_hi = tongue_edges(c, dc, 20.0)
    th = analytic.starting_ac_voltage(c, dc)
    notes.update({
        "mechanical_frequency_hz": f_hz, "twice_frequency_hz": 2.0 * f_hz,
        "electrostatic_per_V2": e, "damping_1_over_Q": c.damping,
        "at": {"dc_voltage_V": dc, "ac_voltage_V": ac},
        "tongue_center_detuning": center,
        "tongue_center_minus_eP0": -e * c.with_voltages(dc, ac).voltage_squared[0],
        "tongue_center_hz": float(pump_frequency_hz(c, center)),
        "tongue_edges_detuning": [lo, hi],
        "tongue_edges_hz": [float(pump_frequency_hz(c, lo)), float(pump_frequency_hz(c, hi))],
        "tongue_width_detuning": hi - lo,
        "tongue_width_hz": float(pump_frequency_hz(c, hi) - pump_frequency_hz(c, lo)),
        "tongue_width_hz_at_dW_20V": float(pump_frequency_hz(c, wide_hi)
                                           - pump_frequency_hz(c, wide_lo)),
        "tongue_edges_hz_at_dW_20V": [float(pump_frequency_hz(c, wide_lo)),
                                      float(pump_frequency_hz(c, wide_hi))],
        "threshold_ac_voltage_V": th,
        "closed_form_threshold_ac_voltage_V": closed_form_threshold_ac(c, dc),
        "paper_detuning_pump_hz": float(pump_frequency_hz(c, PAPER_DETUNING)),
        "paper_detuning_transition_ac_voltage_V": float(
            analytic.transition_ac_voltage(c, dc, PAPER_DETUNING)),
        "paper_axis_range_hz": [9.04e6, 9.06e6],
    })
    fig.suptitle(f"Fig. 17 (our model): transition curves of the principal parametric tongue, "
                 f"ideal disk, Q = {ctx.params['resonator.quality_factor']:g}, "
                 f"f = {f_hz / 1e6:.6f} MHz\n"
                 f"W = {dc:g} V, dW = {ac:g} V: centre {notes['tongue_center_hz'] / 1e6:.6f} MHz,"
                 f" width {notes['tongue_width_hz']:.0f} Hz; threshold dW {th:.3f} V at W = "
                 f"{dc:g} V (eq. 4.12)", fontsize=10)
    _footer(fig, "inside a tongue the rest state is unstable and oscillations build up "
                 "(closed form 4.12, pump detuning fixed); dashed grey: 2f; dotted: the paper's "
                 "sigma1; the tongues lean to low frequency because the mean of V^2 (P0) grows "
                 "with W and dW")
    fig.tight_layout(rect=(0, 0.03, 1, 0.93))
    _save(fig, path)
    return notes


# ------------------------------------------------------------------------------------- figure 18

def plan_18(ctx: Context) -> dict:
    s = ctx.settings
    tasks = {}
    for dc in FIG18_DC_LIST:
        tasks[("a", dc)] = ("frf", {"coeffs": ctx.coeffs, "dc": dc, "ac": FIG18_AC,
                                    "coarse": s.frf_coarse, "fine": s.frf_fine})
    for ac in FIG18_AC_LIST:
        tasks[("b", ac)] = ("frf", {"coeffs": ctx.coeffs, "dc": FIG18_DC, "ac": ac,
                                    "coarse": s.frf_coarse, "fine": s.frf_fine})
    return tasks


def _draw_branches(ax, coeffs, branches, color, label) -> dict:
    ax.plot([], [], "-", color=color, label=label)
    stable_pts = [p for br in branches for p in br if p.stable]
    for br in branches:
        if len(br) == 1:
            p = br[0]
            ax.plot(_mhz(pump_frequency_hz(coeffs, p.detuning)), p.amplitude,
                    "o" if p.stable else "x", color=color, ms=3)
            continue
        start = 0
        for k in range(1, len(br) + 1):        # runs of equal stability, drawn as one line
            if k == len(br) or br[k].stable != br[start].stable:
                run = br[start:min(k + 1, len(br))]
                ax.plot(_mhz(pump_frequency_hz(coeffs, [p.detuning for p in run])),
                        [p.amplitude for p in run], "-" if br[start].stable else "--",
                        color=color)
                start = k
    if not stable_pts:
        return {"peak_amplitude": math.nan, "stable_range_hz": None,
                "unstable_points": sum(len(b) for b in branches)}
    peak = max(stable_pts, key=lambda p: p.amplitude)
    sig = [p.detuning for p in stable_pts]
    return {"peak_amplitude": peak.amplitude,
            "peak_pump_hz": float(pump_frequency_hz(coeffs, peak.detuning)),
            "stable_range_hz": [float(pump_frequency_hz(coeffs, min(sig))),
                                float(pump_frequency_hz(coeffs, max(sig)))]}


def draw_18(ctx: Context, results: dict, path: Path) -> dict:
    plt = _pyplot()
    c = ctx.coeffs
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    notes: dict = {"a": {}, "b": {}}
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for panel, ax, keys in (("a", axes[0], FIG18_DC_LIST), ("b", axes[1], FIG18_AC_LIST)):
        for i, v in enumerate(keys):
            dc, ac = (v, FIG18_AC) if panel == "a" else (FIG18_DC, v)
            color = colors[i % len(colors)]
            label = f"W = {dc:g} V" if panel == "a" else f"dW = {ac:g} V"
            info = _draw_branches(ax, c, results[(panel, v)], color, label)
            lo, hi = tongue_edges(c, dc, ac)
            if math.isfinite(lo):
                ax.plot(_mhz(pump_frequency_hz(c, [lo, hi])), [0.0, 0.0], "--", color=color,
                        lw=2.5)
                info["tongue_hz"] = [float(pump_frequency_hz(c, lo)),
                                     float(pump_frequency_hz(c, hi))]
            info.update(dc_voltage_V=dc, ac_voltage_V=ac,
                        center_pump_hz=float(pump_frequency_hz(c, tongue_center(c, dc, ac))))
            notes[panel][f"{v:g}"] = info
        ax.axvline(_mhz(pump_frequency_hz(c, PAPER_DETUNING)), color="k", ls=":", lw=1)
        ax.set_xlabel("pump frequency Lambda/2pi [MHz]")
        ax.set_ylabel("steady amplitude max|C| [gap fraction]")
        ax.ticklabel_format(axis="x", useOffset=False)
        ax.set_ylim(-0.03, 1.05)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    axes[0].set_title(f"(a) dW = {FIG18_AC:g} V, several W", fontsize=10)
    axes[1].set_title(f"(b) W = {FIG18_DC:g} V, several dW", fontsize=10)
    # amplitude at the configured working point (tongue centre)
    dc, ac = ctx.params["excitation.dc_voltage"], ctx.params["excitation.ac_voltage"]
    center = tongue_center(c, dc, ac)
    at_center = analytic.frequency_response(_with(c, dc, ac, center), [center])
    notes["working_point"] = {
        "dc_voltage_V": dc, "ac_voltage_V": ac, "detuning": center,
        "pump_hz": float(pump_frequency_hz(c, center)),
        "amplitudes": [{"amplitude": p.amplitude, "stable": p.stable} for p in at_center]}
    notes["paper_axis_range_hz"] = [9.02e6, 9.06e6]
    fig.suptitle(f"Fig. 18 (our model): amplitude-frequency response of the pumped ideal disk "
                 f"on a fixed base, Q = {ctx.params['resonator.quality_factor']:g} "
                 f"(eqs. 4.13-4.14)\nsolid: stable, dashed: unstable (thick dashed at 0: rest "
                 f"unstable inside the tongue); dotted: the paper's sigma1 = -6.5e-4",
                 fontsize=10)
    _footer(fig, "single-mode steady states (S = 0) from the averaged slow flow, stability from "
                 "its 4-D Jacobian; branches above the gap (amplitude > 1) are not drawn")
    fig.tight_layout(rect=(0, 0.03, 1, 0.92))
    _save(fig, path)
    return notes


# ------------------------------------------------------------------------------------- figure 20

def plan_20(ctx: Context) -> dict:
    return {}


def draw_20(ctx: Context, results: dict, path: Path) -> dict:
    plt = _pyplot()
    op = ctx.operating
    info = ctx.operating_info
    model = GyroModel.from_parameters(op, basis=ctx.basis)
    c = model.coefficients
    rate = PAPER_RATE
    dt = 1e-3
    eta_rate = c.eta * rate
    period = 2.0 * math.pi / abs(eta_rate)      # the state returns after theta advances 2 pi
    duration = 0.05 + 2.0 * period
    stepper = SlowFlowStepper(model.flow, model.initial_state(), model.max_step)
    n = round(duration / dt)
    xs = np.empty((n + 1, 4))
    xs[0] = stepper.state
    for i in range(n):
        stepper.step(dt, rate)
        xs[i + 1] = stepper.state
    t = np.arange(n + 1) * dt
    el = orbital_elements_array(xs)
    settle = t >= 0.05
    measured = float((el["theta"][-1] - el["theta"][settle][0]) / (t[-1] - t[settle][0]))
    fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True,
                             gridspec_kw={"height_ratios": [2, 1]})
    for k, name in enumerate("ambn"):
        axes[0].plot(t, xs[:, k], label=name)
    axes[0].set_ylabel("slow amplitudes [gap fraction]")
    axes[0].legend(ncol=4, fontsize=8, loc="upper right")
    axes[0].grid(alpha=0.3)
    axes[1].plot(t, el["r"], label="r (major semi-axis)")
    axes[1].plot(t, el["q"] * 100.0, label="q x 100 (quadrature)")
    ax2 = axes[1].twinx()
    ax2.plot(t, el["theta"], color="0.4", ls="--", label="theta")
    ax2.set_ylabel("modal angle theta [rad]")
    axes[1].set_ylabel("[gap fraction]")
    axes[1].set_xlabel("t [s]")
    axes[1].legend(fontsize=8, loc="center left")
    axes[1].grid(alpha=0.3)
    status = stepper.status
    where = ("the paper's point" if info["uses_paper_point"]
             else "our working point (pump at the tongue centre)")
    fig.suptitle(f"Fig. 20 (our model): slow-flow limit cycle at {where}, Omega = {rate:g} rad/s,"
                 f" {_defect_label(op)}\n{_point_label(op, c)}", fontsize=10)
    text = (f"measured modal rate {measured:.6f} rad/s, eta Omega = {eta_rate:.6f} rad/s; "
            f"state period 2pi/|rate| = {period:.3f} s (theta advances 2 pi)")
    if not info["uses_paper_point"]:
        text = "\n".join(textwrap.wrap("NOT the paper's point: " + info["reason"], 150)) \
            + "\n" + text
    fig.text(0.5, 0.905, text, ha="center", va="top", fontsize=8, color="darkred"
             if not info["uses_paper_point"] else "black")
    _footer(fig, "averaged slow flow (4.18) in Cartesian slow amplitudes, integrated with the "
                 "node's RK4 stepper from the configured initial standing wave")
    fig.tight_layout(rect=(0, 0.03, 1, 0.83))
    _save(fig, path)
    return {"uses_paper_point": info["uses_paper_point"], "reason": info["reason"],
            "status": status, "omega_rad_s": rate, "measured_rate": measured,
            "eta_rate": eta_rate, "state_period_s": period, "duration_s": duration,
            "r_final": float(el["r"][-1]), "q_final": float(el["q"][-1]),
            "max_abs_C": float(np.max(np.hypot(xs[:, 0], xs[:, 1])))}


# ---------------------------------------------------------------------------------- figure 21

def plan_21(ctx: Context) -> dict:
    grid = ctx.settings.omega_grid
    pts = [({}, w) for w in grid]
    s = ctx.settings
    tasks = {"ideal": ctx.chain(ctx.ideal, pts), "defective": ctx.chain(ctx.defective, pts),
             "lockin": ("lockin", {"params": ctx.defective.as_dict(), "basis": ctx.basis,
                                   "settings": _Options(s), "omega_max": max(grid),
                                   "iterations": s.lockin_iterations})}
    return tasks


def _rates(points: list[dict]) -> np.ndarray:
    return np.array([p["rate"] for p in points])


def _adler_epsilon(points: list[dict]) -> tuple[float, float, int]:
    """Fit eps of rate = sign sqrt((eta Omega)^2 - eps^2) over rotating points: mean, std, n."""
    eps2 = [p["eta_rate"] ** 2 - p["rate"] ** 2 for p in points
            if p["status"] == "ok" and p["half_turns"] >= 1]
    if not eps2:
        return math.nan, math.nan, 0
    eps = np.sqrt(np.maximum(eps2, 0.0))
    return float(np.mean(eps)), float(np.std(eps)), len(eps)


def _point_notes(points: list[dict], key: str | None = None) -> list[dict]:
    keep = ("omega_rad_s", "rate", "eta_rate", "ratio", "eq47", "half_turns", "window_s",
            "locked", "status", "r_mean", "rq_mean", "q_abs_max")
    out = []
    for p in points:
        row = {k: p[k] for k in keep}
        if key:
            row[key] = p["updates"].get(key)
        out.append(row)
    return out


def _window_text(points: list[dict]) -> str:
    w = [p["window_s"] for p in points if p["status"] == "ok"]
    n = [p["half_turns"] for p in points if p["status"] == "ok"]
    if not w:
        return "no oscillating point"
    return (f"windows {min(w):.2f}-{max(w):.2f} s, N = {min(n)}-{max(n)} half-turns "
            f"(N = 0: no whole half-turn within {max(w):.0f} s)")


def phase_reduction_for(params: ParameterSet, basis) -> analytic.PhaseReduction | None:
    """Phase reduction (:func:`mrig_sim.dynamics.analytic.phase_reduction`) of the defects of
    ``params`` on the pumped ideal-disk limit-cycle family at the same voltages and detuning
    mode; ``None`` when the ideal disk has no stable steady state inside the gap there."""
    ideal = GyroModel.from_parameters(params.updated({"defects.density_amplitude": 0.0,
                                                      "defects.stiffness_amplitude": 0.0}),
                                      basis=basis)
    perturbed = GyroModel.from_parameters(params, basis=ideal.basis)
    c = ideal.coefficients
    stable = [p for p in analytic.frequency_response(c, [c.detuning]) if p.stable]
    if not stable:
        return None
    p = max(stable, key=lambda b: b.amplitude)
    steady = p.amplitude * np.array([math.cos(p.phase), math.sin(p.phase), 0.0, 0.0])
    return analytic.phase_reduction(ideal.flow, perturbed.flow, steady)


def _drift_amplitude(red: analytic.PhaseReduction | None) -> float:
    return float(np.max(np.abs(red.drift))) if red is not None else math.nan


def draw_21(ctx: Context, results: dict, path: Path) -> dict:
    plt = _pyplot()
    ideal, defect, lock = results["ideal"], results["defective"], results["lockin"]
    model = GyroModel.from_parameters(ctx.ideal, basis=ctx.basis)
    c = model.coefficients
    omega = np.array(ctx.settings.omega_grid)
    fine = np.linspace(0.0, omega.max(), 400)
    eps, eps_sd, eps_n = _adler_epsilon(defect)
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    ax = axes[0]
    ax.plot(fine, c.eta * fine, "k-", lw=1, label="eta Omega (free, q = 0)")
    ax.plot(omega, _rates(ideal), "o", color="C0", ms=5, label="measured, ideal disk")
    ax.plot(omega, [p["eq47"] for p in ideal], "+", color="C0", ms=9,
            label="eq. 4.7 with cycle-mean r q, ideal")
    ax.plot(omega, _rates(defect), "s", color="C3", ms=5,
            label=f"measured, {_defect_label(ctx.defective)}")
    ax.plot(omega, [p["eq47"] for p in defect], "x", color="C3", ms=7,
            label="eq. 4.7 with cycle-mean r q, defective")
    red = phase_reduction_for(ctx.defective, ctx.basis)
    if red is not None:
        ax.plot(fine, [red.mean_rate(w) for w in fine], "--", color="C3", lw=1,
                label=f"phase reduction dtheta/dt = eta Omega + F(theta), max|F| = "
                      f"{_drift_amplitude(red):.3f} rad/s")
    if math.isfinite(lock["upper_rad_s"]):
        ax.axvspan(0.0, lock["upper_rad_s"], color="C3", alpha=0.08)
    ax.set_xlabel("base rate Omega [rad/s]")
    ax.set_ylabel("modal precession rate d theta/dt [rad/s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("(a) precession rate (shaded: defective disk locked in)", fontsize=10)
    ax = axes[1]
    ax.axhline(1.0, color="k", lw=1)
    ax.plot(omega, [p["ratio"] for p in ideal], "o-", color="C0", label="ideal disk")
    ax.plot(omega, [p["ratio"] for p in defect], "s-", color="C3",
            label=_defect_label(ctx.defective))
    ax.set_xlabel("base rate Omega [rad/s]")
    ax.set_ylabel("measured rate / (eta Omega)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("(b) ratio to eta Omega", fontsize=10)
    fig.suptitle(f"Fig. 21 (our model): precession rate vs base rate, "
                 f"{_point_label(ctx.operating, GyroModel.from_parameters(ctx.operating, basis=ctx.basis).coefficients)}"
                 f"\n{'paper point' if ctx.operating_info['uses_paper_point'] else 'working point (paper point does not oscillate in our model, see Fig. 20)'}"
                 f"; eta = {c.eta:.6f}", fontsize=10)
    _footer(fig, CONTINUATION_NOTE + "; defective: " + _window_text(defect)
            + f"; lock-in |Omega| in [{lock['lower_rad_s']:.3f}, {lock['upper_rad_s']:.3f}] "
            f"rad/s (bisection, {lock['window_s']:.0f} s windows; phase reduction "
            f"{red.lock_in_rate if red is not None else math.nan:.3f} rad/s; Adler fit "
            f"eps = {eps:.3f} rad/s)")
    fig.tight_layout(rect=(0, 0.04, 1, 0.92))
    _save(fig, path)
    ideal_ratios = [p["ratio"] for p in ideal if p["status"] == "ok"]
    return {
        "eta": c.eta, "omega_grid_rad_s": list(omega),
        "ideal": _point_notes(ideal), "defective": _point_notes(defect),
        "defect": _defect_label(ctx.defective),
        "ideal_ratio_min": float(np.min(ideal_ratios)) if ideal_ratios else math.nan,
        "ideal_ratio_max": float(np.max(ideal_ratios)) if ideal_ratios else math.nan,
        "adler_epsilon_rad_s": eps, "adler_epsilon_std_rad_s": eps_sd, "adler_points": eps_n,
        "adler_lockin_omega_rad_s": eps / abs(c.eta) if math.isfinite(eps) else math.nan,
        "lockin_omega_rad_s": [lock["lower_rad_s"], lock["upper_rad_s"]],
        "lockin_window_s": lock["window_s"],
        "split_hz": _split_hz(ctx.defective, ctx.basis),
        "phase_reduction_drift_amplitude_rad_s": _drift_amplitude(red),
        "phase_reduction_lockin_omega_rad_s": red.lock_in_rate if red is not None else None,
        "phase_reduction_rates": [red.mean_rate(w) if red is not None else math.nan
                                  for w in omega],
    }


def _split_hz(params: ParameterSet, basis) -> float:
    f1, f2 = GyroModel.from_parameters(params, basis=basis).coefficients.linear_frequencies()
    return (f2 - f1) / (2.0 * math.pi)


# ---------------------------------------------------------------------------------- figure 22

def _threshold_dc(coeffs: ModalCoefficients, ac: float) -> float:
    """Smallest W [V] for which the tongue-centre pump at ``ac`` sustains oscillations."""
    def f(w: float) -> float:
        return analytic.starting_ac_voltage(coeffs, w) - ac

    if f(0.0) <= 0.0:
        return 0.0
    hi = 1.0
    while f(hi) > 0.0:
        hi *= 2.0
        if hi > 200.0:
            return math.nan
    return float(brentq(f, 0.0, hi, xtol=1e-9))


def _centre_amplitude(coeffs: ModalCoefficients, dc: float, ac: float) -> float:
    """Stable steady amplitude with the pump at the tongue centre (nan: none inside the gap)."""
    sigma = tongue_center(coeffs, dc, ac)
    amps = [p.amplitude for p in analytic.frequency_response(_with(coeffs, dc, ac, sigma),
                                                              [sigma]) if p.stable]
    return max(amps) if amps else math.nan


def _gap_limit(inside: Callable[[float], bool], good: float, bad: float) -> float:
    """Bisection between a voltage whose steady state lies inside the gap and one beyond it."""
    if inside(bad):
        return bad
    for _ in range(14):
        mid = 0.5 * (good + bad)
        if inside(mid):
            good = mid
        else:
            bad = mid
    return good


def _sweep_grids(ctx: Context) -> tuple[np.ndarray, np.ndarray]:
    """dW grid at the working W and W grid at the working dW for Fig. 22.

    From just above the threshold (or, with the pump at the tongue centre, from where the
    stable steady amplitude comes back inside the gap) to where it reaches 0.9 of the gap.
    """
    if ctx.sweep_grids is not None:
        return ctx.sweep_grids
    op = ctx.operating
    dc, ac = op["excitation.dc_voltage"], op["excitation.ac_voltage"]
    s = ctx.settings
    c = ctx.coeffs
    ac_lo = max(1.1 * analytic.starting_ac_voltage(c, dc), 0.1)
    ac_hi = max(10.0, 2.5 * ac)
    dc_lo = max(1.1 * _threshold_dc(c, ac), 0.5)
    dc_hi = max(20.0, 2.0 * dc)
    if op["excitation.detuning_mode"] == "tongue_center":
        def ok(v: float) -> bool:
            return _centre_amplitude(c, *v) <= 0.9      # nan compares False

        if ok((dc, ac)):
            ac_hi = _gap_limit(lambda v: ok((dc, v)), ac, ac_hi)
            dc_lo = _gap_limit(lambda v: ok((v, ac)), dc, dc_lo)
    ctx.sweep_grids = (np.linspace(ac_lo, ac_hi, s.ac_points),
                       np.linspace(dc_lo, dc_hi, s.dc_points))
    return ctx.sweep_grids


def plan_22(ctx: Context) -> dict:
    ac_grid, dc_grid = _sweep_grids(ctx)
    tasks = {}
    for name, p in (("ideal", ctx.ideal), ("defective", ctx.defective)):
        tasks[("ac", name)] = ctx.chain(p, [({"excitation.ac_voltage": float(v)}, PAPER_RATE)
                                            for v in ac_grid])
        tasks[("dc", name)] = ctx.chain(p, [({"excitation.dc_voltage": float(v)}, PAPER_RATE)
                                            for v in dc_grid])
    return tasks


def draw_22(ctx: Context, results: dict, path: Path) -> dict:
    plt = _pyplot()
    ac_grid, dc_grid = _sweep_grids(ctx)
    c = ctx.coeffs
    eta_rate = c.eta * PAPER_RATE
    op = ctx.operating
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    notes: dict = {"eta_rate": eta_rate, "omega_rad_s": PAPER_RATE}
    for ax, key, grid, xlabel, fixed in (
            (axes[0], "ac", ac_grid, "AC voltage dW [V]",
             f"W = {op['excitation.dc_voltage']:g} V"),
            (axes[1], "dc", dc_grid, "DC voltage W [V]",
             f"dW = {op['excitation.ac_voltage']:g} V")):
        ax.axhline(eta_rate, color="k", lw=1, label="eta Omega (free, q = 0)")
        for name, color, marker in (("ideal", "C0", "o"), ("defective", "C3", "s")):
            pts = results[(key, name)]
            label = "ideal disk" if name == "ideal" else _defect_label(ctx.defective)
            ax.plot(grid, _rates(pts), marker + ("-" if name == "ideal" else ""), color=color,
                    ms=4 if name == "ideal" else 6, label=f"measured, {label}")
            name_key = "excitation.ac_voltage" if key == "ac" else "excitation.dc_voltage"
            if name == "ideal":
                ax.plot(grid, [p["eq47"] for p in pts], "+", color=color, ms=8,
                        label=f"eq. 4.7 with cycle-mean r q, {label}")
            else:
                reds = [phase_reduction_for(ctx.defective.updated({name_key: float(v)}),
                                            ctx.basis) for v in grid]
                pred = [r.mean_rate(PAPER_RATE) if r is not None else math.nan for r in reds]
                ax.plot(grid, pred, "--", color="k", lw=1,
                        label=f"phase reduction eta Omega + F(theta), mean, {label}")
                notes[f"{key}_defective_phase_reduction_rate"] = pred
                notes[f"{key}_defective_drift_amplitude_rad_s"] = [_drift_amplitude(r)
                                                                   for r in reds]
            bad = [g for g, p in zip(grid, pts, strict=True) if p["status"] != "ok"]
            for g in bad:
                ax.axvline(g, color=color, alpha=0.3, lw=4)
            notes[f"{key}_{name}"] = _point_notes(pts, name_key)
            if name == "defective":
                notes[f"{key}_defective_adler_epsilon"] = [
                    math.sqrt(max(p["eta_rate"] ** 2 - p["rate"] ** 2, 0.0))
                    if p["status"] == "ok" and p["half_turns"] >= 1 else math.nan for p in pts]
        ax.set_xlabel(xlabel)
        ax.set_ylabel("modal precession rate d theta/dt [rad/s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
        ax.set_title(f"({'a' if key == 'ac' else 'b'}) versus {xlabel.split(' [')[0]}, {fixed}"
                     " (grey bands: no oscillation / contact)", fontsize=9)
    mode = ("pump at the tongue centre" if op["excitation.detuning_mode"] == "tongue_center"
            else f"sigma1 = {op['excitation.detuning']:.3g}")
    fig.suptitle(f"Fig. 22 (our model): precession rate vs excitation voltages, Omega = "
                 f"{PAPER_RATE:g} rad/s, {mode}, Q = {op['resonator.quality_factor']:g}"
                 f"\n{'paper point' if ctx.operating_info['uses_paper_point'] else 'working point (the paper sigma1 = -6.5e-4 lies outside our tongue)'}",
                 fontsize=10)
    _footer(fig, CONTINUATION_NOTE + "; defective: "
            + _window_text(results[("ac", "defective")] + results[("dc", "defective")]))
    fig.tight_layout(rect=(0, 0.04, 1, 0.92))
    _save(fig, path)
    for key in ("ac", "dc"):
        r = [p["ratio"] for p in results[(key, "ideal")] if p["status"] == "ok"]
        rd = [p["ratio"] for p in results[(key, "defective")] if p["status"] == "ok"]
        notes[f"{key}_ideal_ratio_range"] = [min(r), max(r)] if r else None
        notes[f"{key}_defective_ratio_range"] = [min(rd), max(rd)] if rd else None
    notes["ac_grid_V"] = list(ac_grid)
    notes["dc_grid_V"] = list(dc_grid)
    return notes


# ---------------------------------------------------------------------------------- figure 23

def _defect_grids(ctx: Context) -> dict[str, np.ndarray]:
    n = ctx.settings.defect_points
    return {"defects.stiffness_amplitude": np.linspace(0.0, 1.5e-5, n),
            "defects.density_amplitude": np.linspace(0.0, 1.5e-6, n)}


def plan_23(ctx: Context) -> dict:
    tasks = {}
    for name, grid in _defect_grids(ctx).items():
        for w in FIG23_RATES:
            tasks[(name, w)] = ctx.chain(ctx.ideal, [({name: float(d)}, w) for d in grid])
    return tasks


def draw_23(ctx: Context, results: dict, path: Path) -> dict:
    plt = _pyplot()
    grids = _defect_grids(ctx)
    c = ctx.coeffs
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    notes: dict = {}
    for ax, (name, grid), label in zip(axes, grids.items(), ("d_E", "d_rho"), strict=True):
        sub: dict = {}
        kappas = []
        for i, w in enumerate(FIG23_RATES):
            pts = results[(name, w)]
            ref = pts[0]["rate"] if grid[0] == 0.0 else c.eta * w
            dev = _rates(pts) - ref
            color = f"C{i}"
            ax.plot(grid, dev, "o-", color=color, ms=4, label=f"Omega = {w:g} rad/s")
            kap = [math.sqrt(max(p["eta_rate"] ** 2 - p["rate"] ** 2, 0.0)) / d
                   for p, d in zip(pts, grid, strict=True)
                   if d > 0 and p["status"] == "ok" and p["half_turns"] >= 1]
            kappas += kap
            locked = [float(d) for p, d in zip(pts, grid, strict=True) if p["locked"]]
            sub[f"{w:g}"] = {"deviation_rad_s": list(dev), "ideal_rate": ref,
                             "points": _point_notes(pts, name),
                             "first_locked_defect": min(locked) if locked else None}
        reds = [phase_reduction_for(ctx.ideal.updated({name: float(d)}), ctx.basis)
                for d in grid]
        drift = [_drift_amplitude(r) for r in reds]
        top = reds[-1]
        fine = np.linspace(0.0, grid[-1], 301)
        for i, w in enumerate(FIG23_RATES):
            pred = [(r.mean_rate(w) if r is not None else math.nan) - c.eta * w for r in reds]
            sub[f"{w:g}"]["phase_reduction_deviation_rad_s"] = pred
            if top is not None and grid[-1] > 0:      # F is linear in the defect amplitude
                line = [replace(top, drift=top.drift * (d / grid[-1])).mean_rate(w) - c.eta * w
                        for d in fine]
                ax.plot(fine, line, "--", color=f"C{i}", lw=1)
        sub["phase_reduction_drift_amplitude_rad_s"] = drift
        nz = [(f, d) for f, d in zip(drift, grid, strict=True) if d > 0 and math.isfinite(f)]
        if nz:
            sub["phase_reduction_drift_per_unit_defect_rad_s"] = float(nz[-1][0] / nz[-1][1])
        if kappas:
            sub["adler_kappa_rad_s"] = float(np.median(kappas))
            sub["adler_kappa_spread"] = [float(np.min(kappas)), float(np.max(kappas))]
        ax.set_xlabel(f"defect amplitude {label} [1]")
        ax.set_ylabel("rate - ideal-disk rate [rad/s] (> 0: slower, eta < 0)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        per_unit = sub.get("phase_reduction_drift_per_unit_defect_rad_s", math.nan)
        ax.set_title(f"({'a' if label == 'd_E' else 'b'}) versus {label} (dashed: phase "
                     f"reduction, max|F| = {per_unit:.3g} rad/s x {label})", fontsize=9)
        sub["grid"] = list(grid)
        sub["split_hz_at_max"] = _split_hz(ctx.ideal.updated({name: float(grid[-1])}),
                                           ctx.basis)
        notes[label] = sub
    op = ctx.operating
    fig.suptitle(f"Fig. 23 (our model): deviation of the precession rate from the ideal disk vs "
                 f"defects, {_point_label(op, GyroModel.from_parameters(op, basis=ctx.basis).coefficients)}"
                 f"\n(defect angles {op['defects.stiffness_angle']:g}, "
                 f"{op['defects.density_angle']:g} rad; -eta Omega: locked in)", fontsize=10)
    _footer(fig, CONTINUATION_NOTE + "; " + _window_text(
        [p for v in results.values() for p in v]))
    fig.tight_layout(rect=(0, 0.04, 1, 0.92))
    _save(fig, path)
    return notes


PLANS: dict[int, tuple[Callable, Callable]] = {
    17: (plan_17, draw_17), 18: (plan_18, draw_18), 20: (plan_20, draw_20),
    21: (plan_21, draw_21), 22: (plan_22, draw_22), 23: (plan_23, draw_23)}


# --------------------------------------------------------------------------------------- driver

def parse_only(text: str | None) -> tuple[int, ...]:
    """``"17,18"`` -> (17, 18); ``None`` -> every figure.  ValueError on unknown numbers."""
    if text is None or not text.strip():
        return FIGURES
    out = []
    for part in text.split(","):
        part = part.strip().lower().removeprefix("fig").removeprefix(".").strip()
        if not part:
            continue
        try:
            number = int(part)
        except ValueError:
            raise ValueError(f"--only: {part!r} is not a figure number; expected a "
                             f"comma-separated list of {', '.join(map(str, FIGURES))}") from None
        if number not in FIGURES:
            raise ValueError(f"--only: no figure {number}; available: "
                             f"{', '.join(map(str, FIGURES))}")
        if number not in out:
            out.append(number)
    return tuple(sorted(out))


def _json_safe(obj: object) -> object:
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _json_safe(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


#: rough relative cost of a task kind, to start the long ones first
_COST = {"lockin": 3.0, "chain": 1.0, "frf": 0.5}


def _run_all(tasks: dict, jobs: int) -> tuple[dict, dict]:
    """Run every task (in ``jobs`` worker processes); returns (results, seconds per task)."""
    if not tasks:
        return {}, {}
    keys = sorted(tasks, key=lambda k: -_COST[tasks[k][0]] * max(
        1, len(tasks[k][1].get("points", ()))))
    if jobs <= 1 or len(keys) == 1:
        done = {k: _run_task(tasks[k]) for k in keys}
    else:
        with ProcessPoolExecutor(max_workers=min(jobs, len(keys))) as pool:
            futures = {k: pool.submit(_run_task, tasks[k]) for k in keys}
            done = {k: f.result() for k, f in futures.items()}
    return {k: v[0] for k, v in done.items()}, {k: v[1] for k, v in done.items()}


def make_figures(params: ParameterSet, out_dir: str | os.PathLike, only: Iterable[int] = FIGURES,
                 quick: bool = False, jobs: int | None = None,
                 log: Callable[[str], None] | None = None) -> dict:
    """Write the PNGs of ``only`` and ``figures.json`` into ``out_dir``; return the notes."""
    t_start = time.perf_counter()
    only = tuple(sorted(set(only)))
    for number in only:
        if number not in PLANS:
            raise ValueError(f"no figure {number}; available: {', '.join(map(str, FIGURES))}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = max(1, min(2, os.cpu_count() or 1)) if jobs is None else max(1, int(jobs))
    settings = Settings.make(quick)
    say = log or (lambda _msg: None)
    base = GyroModel.from_parameters(params)
    ctx = Context(params=params, settings=settings, base=base)
    timing: dict = {}
    if any(n >= 20 for n in only):
        t0 = time.perf_counter()
        find_operating_point(ctx)
        timing["operating_point"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    all_tasks = {}
    for number in only:
        for key, task in PLANS[number][0](ctx).items():
            all_tasks[(number, key)] = task
    done, task_seconds = _run_all(all_tasks, jobs)
    timing["tasks_wall"] = time.perf_counter() - t0
    timing["tasks_cpu"] = float(sum(task_seconds.values()))
    timing["task_seconds"] = {f"{n}:{k if isinstance(k, str) else '/'.join(map(str, k))}": v
                              for (n, k), v in task_seconds.items()}
    notes: dict = {"generator": "mrig-sim figures", "quick": quick, "jobs": jobs,
                   "method": {"continuation": CONTINUATION_NOTE,
                              "settle_s": [settings.settle_first, settings.settle_next],
                              "half_turns": settings.half_turns,
                              "max_window_s": settings.max_window,
                              "sample_dt_s": settings.sample_dt},
                   "figures": {}, "captions": {}, "files": {}}
    for number in only:
        t0 = time.perf_counter()
        results = {key: res for (n, key), res in done.items() if n == number}
        path = out / FILE_NAMES[number]
        notes["figures"][str(number)] = PLANS[number][1](ctx, results, path)
        notes["files"][str(number)] = FILE_NAMES[number]
        notes["captions"][str(number)] = PAPER_CAPTIONS[number]
        timing[f"draw_{number}"] = time.perf_counter() - t0
        say(f"Fig. {number}: {path}")
    c = base.coefficients
    notes["model"] = {"frequency_hz": c.omega / (2 * math.pi), "omega_rad_s": c.omega,
                      "eta": c.eta, "quality_factor": params["resonator.quality_factor"],
                      "electrostatic_per_V2": c.electrostatic,
                      "cubic_total_A8": c.cubic_total}
    notes["parameters"] = {k: v for k, v in params.as_dict().items()
                           if isinstance(v, (int, float, str, bool))}
    if ctx.operating_info is not None:
        notes["operating"] = ctx.operating_info
    timing["total"] = time.perf_counter() - t_start
    notes["timing_s"] = timing
    notes = _json_safe(notes)
    (out / NOTES_FILE).write_text(json.dumps(notes, indent=1, allow_nan=False) + "\n")
    say(f"notes: {out / NOTES_FILE} ({timing['total']:.1f} s)")
    return notes


def figure_notes(out_dir: str | os.PathLike) -> dict:
    """The key numbers of every figure written to ``out_dir`` (its ``figures.json``)."""
    return json.loads((Path(out_dir) / NOTES_FILE).read_text())
