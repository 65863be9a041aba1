"""What the figure modules share: the paper's constants, run settings, the run context, labels,
point summaries and the matplotlib helpers (Agg backend, imported lazily).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mrig_sim.dynamics.model import GyroModel
from mrig_sim.params import ParameterSet
from mrig_sim.resonator.reduction import ModalCoefficients

if TYPE_CHECKING:
    from types import ModuleType

    from matplotlib.figure import Figure

#: figure numbers ``mrig-sim figures`` reproduces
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


class MeasureOptions:
    """Picklable ``settings.measure_options``."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings

    def __call__(self, first: bool) -> dict:
        return self.settings.measure_options(first)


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
                          "settings": MeasureOptions(self.settings),
                          "points": [(dict(u), float(r)) for u, r in points]})


def defect_label(p: ParameterSet) -> str:
    """'d_rho = ..., d_E = ...' or 'ideal disk'."""
    parts = []
    if p["defects.density_amplitude"]:
        parts.append(f"d_rho = {p['defects.density_amplitude']:.3g}")
    if p["defects.stiffness_amplitude"]:
        parts.append(f"d_E = {p['defects.stiffness_amplitude']:.3g}")
    return ", ".join(parts) if parts else "ideal disk"


def point_label(p: ParameterSet, coeffs: ModalCoefficients) -> str:
    """W [V], dW [V], sigma1 and Q of an operating point, for titles."""
    mode = p["excitation.detuning_mode"]
    sigma = (f"sigma1 = {coeffs.detuning:.3e} (tongue centre)" if mode == "tongue_center"
             else f"sigma1 = {coeffs.detuning:.3e}")
    return (f"W = {p['excitation.dc_voltage']:g} V, dW = {p['excitation.ac_voltage']:g} V, "
            f"{sigma}, Q = {p['resonator.quality_factor']:g}")


def pyplot() -> ModuleType:
    """matplotlib.pyplot on the Agg backend (imported on first use)."""
    import matplotlib  # noqa: PLC0415 - keep the CLI start-up light

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    return plt


def mhz(hz: np.ndarray | float) -> np.ndarray:
    """[Hz] -> [MHz]."""
    return np.asarray(hz, dtype=float) / 1e6


def footer(fig: Figure, text: str) -> None:
    """A small grey note at the bottom left of ``fig``."""
    fig.text(0.01, 0.005, text, fontsize=7, ha="left", va="bottom", color="0.3", wrap=True)


def save_figure(fig: Figure, path: Path) -> None:
    """Write ``fig`` as a PNG (110 dpi) and close it."""
    fig.savefig(path, dpi=110)
    pyplot().close(fig)


def rates(points: list[dict]) -> np.ndarray:
    """The measured mean rates [rad/s] of sweep points."""
    return np.array([p["rate"] for p in points])


def point_notes(points: list[dict], key: str | None = None) -> list[dict]:
    """The figures.json rows of sweep points (rates [rad/s], windows [s]), plus ``key``."""
    keep = ("omega_rad_s", "rate", "eta_rate", "ratio", "eq47", "half_turns", "window_s",
            "locked", "status", "r_mean", "rq_mean", "q_abs_max")
    out = []
    for p in points:
        row = {k: p[k] for k in keep}
        if key:
            row[key] = p["updates"].get(key)
        out.append(row)
    return out


def window_text(points: list[dict]) -> str:
    """Footer text: measuring windows [s] and half-turn counts of the oscillating points."""
    w = [p["window_s"] for p in points if p["status"] == "ok"]
    n = [p["half_turns"] for p in points if p["status"] == "ok"]
    if not w:
        return "no oscillating point"
    return (f"windows {min(w):.2f}-{max(w):.2f} s, N = {min(n)}-{max(n)} half-turns "
            f"(N = 0: no whole half-turn within {max(w):.0f} s)")
