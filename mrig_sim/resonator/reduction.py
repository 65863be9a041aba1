"""Ritz reduction of the disk to two modal coordinates C, S (paper section 2, eq. 2.19).

Displacements (paper eq. 2.14-2.15, ``d`` the gap, ``n`` the mode number)::

    u = d U(r) [C cos(n phi) + S sin(n phi)],    v = d V(r) [C sin(n phi) - S cos(n phi)]

so ``C = 1`` puts the rim (``U(a) = 1``) on the electrodes.  The energies are integrated over
``phi`` exactly (trapezoidal rule on ``8 n`` points: every integrand is a trigonometric
polynomial of degree <= 6 n) and over ``r`` by Gauss-Legendre quadrature with the eigenfunctions
of :mod:`mrig_sim.resonator.eigen`.  Dividing Lagrange's equations by ``m d^2 omega^2``
(``m`` the ideal modal mass, ``omega`` the ideal natural frequency, ``tau = omega t``) gives the
dimensionless modal equations (docs/model.md, section 3)::

    M q'' + (1/Q) q' + (Omega/omega) Gamma q' + K q
        - e V^2(tau) [q + (3/2) |q|^2 q] + grad P4(q) = 0,        q = (C, S)

with ``M``, ``K`` the 2x2 mass and stiffness matrices (identity for the ideal disk),
``Gamma = 2 eta [[0, 1], [-1, 0]]`` the gyroscopic matrix, ``e`` the electrostatic coefficient
per V^2, ``V^2(tau) = P0 + P1 sin(Lambda t) + P2 cos(2 Lambda t)`` (first meander harmonic,
eq. 2.8) and ``P4`` the quartic geometric (Green-Lagrange) energy.

Density and stiffness defects enter linearly, so the reduction is computed once per
structure for the ideal disk and for unit ``cos 2n phi`` / ``sin 2n phi`` harmonics
(:class:`ReducedBasis`); :func:`modal_coefficients` then combines them with the current
defects, voltages and Q without any quadrature (cheap enough to run between two steps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .eigen import ModeShape, solve_modes
from .electrostatics import (  # noqa: F401 - re-exported (public names of this module before)
    GAP_PHI_POINTS_PER_N,
    ElectrodeChannel,
    damping_matrix,
    electrostatic_forms,
    exact_hessian_at_rest,
    exact_meander_harmonics,
    group_voltage_harmonics,
    isotropic_cubic,
    meander_voltage_harmonics,
    voltage_harmonics,
)
from .parameters import Defects, Excitation, Geometry, Material, ResonatorConfig

EPSILON_0 = 8.8541878128e-12  # vacuum permittivity [F/m]
RADIAL_POINTS = 48            # Gauss-Legendre points over [b, a]


def _symmetric_bilinear(x: dict, y: dict, nu: float) -> np.ndarray:
    """B(X, Y)/D of two in-plane strain tensors (components rr, pp, rp; tensor shear)."""
    return (x["rr"] * y["rr"] + x["pp"] * y["pp"] + nu * (x["rr"] * y["pp"] + x["pp"] * y["rr"])
            + 2.0 * (1.0 - nu) * x["rp"] * y["rp"])


@dataclass(frozen=True)
class HarmonicSet:
    """A quantity for the ideal disk (``ideal``) and its change per unit defect harmonic.

    ``value(amplitude, angle) = ideal + amplitude (cos(angle) cos_part - sin(angle) sin_part)``
    represents a weight ``1 + amplitude cos(2 n phi + angle)``.
    """

    ideal: np.ndarray
    cos_part: np.ndarray
    sin_part: np.ndarray

    def value(self, amplitude: float, angle: float) -> np.ndarray:
        return self.ideal + amplitude * (math.cos(angle) * self.cos_part
                                         - math.sin(angle) * self.sin_part)


@dataclass(frozen=True)
class ReducedBasis:
    """Per-structure results of the Ritz reduction (dimensionless unless stated).

    Attributes:
        mode: the solved :class:`ModeShape`.
        modal_mass: m = pi h rho0 T6 [kg], T6 = int_b^a r (U^2 + V^2) dr.
        t6: T6 [m^2].
        eta: gyroscopic coefficient 2 int r U V dr / T6 (sign: see docs/model.md).
        mass: M / m for unit density harmonics.
        stiffness: K / (m omega^2) for unit stiffness harmonics.
        gyroscopic: Gamma for unit density harmonics (the harmonic parts vanish).
        cubic_energy: P3 coefficients (C^3, C^2 S, C S^2, S^3) for unit stiffness harmonics;
            zero by symmetry, kept as a check.
        quartic: P4 coefficients (C^4, C^3 S, C^2 S^2, C S^3, S^4) for unit stiffness
            harmonics, scaled by d^2 / (m omega^2).
        electrostatic_per_volt2: e = coverage-free eps0 h a pi / (m d^3 omega^2) [1/V^2].
    """

    geometry: Geometry
    material: Material
    mode: ModeShape
    modal_mass: float
    t6: float
    eta: float
    mass: HarmonicSet
    stiffness: HarmonicSet
    gyroscopic: HarmonicSet
    cubic_energy: HarmonicSet
    quartic: HarmonicSet
    electrostatic_per_volt2: float
    radial_integrals: dict = field(default_factory=dict)

    @property
    def omega(self) -> float:
        return self.mode.omega

    @property
    def mode_number(self) -> int:
        return self.mode.mode_number


def reduce_structure(geometry: Geometry, material: Material, mode_number: int,
                     mode: ModeShape | None = None) -> ReducedBasis:
    """Solve the eigenproblem (unless ``mode`` is given) and compute the Ritz integrals."""
    n = int(mode_number)
    if mode is None:
        mode = solve_modes(geometry, material, n)
    a, b, d, h = geometry.outer_radius, geometry.inner_radius, geometry.gap, geometry.height
    nu, e0, rho0 = material.poisson_ratio, material.youngs_modulus, material.density

    xg, wg = np.polynomial.legendre.leggauss(RADIAL_POINTS)
    r = 0.5 * (a - b) * xg + 0.5 * (a + b)
    wr = 0.5 * (a - b) * wg
    n_phi = 8 * n
    phi = 2.0 * math.pi * np.arange(n_phi) / n_phi
    wphi = 2.0 * math.pi / n_phi
    uu, du, vv, dv = mode.evaluate(r)
    rr = r[:, None]
    weight = (wr * r)[:, None] * wphi          # r dr dphi
    c, s = np.cos(n * phi)[None, :], np.sin(n * phi)[None, :]
    uu, du, vv, dv = (z[:, None] for z in (uu, du, vv, dv))

    # displacement per unit C / S (in units of d) and their gradients (physical components)
    disp = {"C": (uu * c, vv * s), "S": (uu * s, -vv * c)}
    grad = {
        "C": {"rr": du * c, "rp": -(n * uu + vv) * s / rr, "pr": dv * s,
              "pp": (uu + n * vv) * c / rr},
        "S": {"rr": du * s, "rp": (n * uu + vv) * c / rr, "pr": -dv * c,
              "pp": (uu + n * vv) * s / rr},
    }

    def linear_strain(hh: dict) -> dict:
        return {"rr": hh["rr"], "pp": hh["pp"], "rp": 0.5 * (hh["rp"] + hh["pr"])}

    def gram(h1: dict, h2: dict) -> dict:
        """H1^T H2 + H2^T H1 (symmetric) as strain components."""
        return {"rr": 2.0 * (h1["rr"] * h2["rr"] + h1["pr"] * h2["pr"]),
                "pp": 2.0 * (h1["rp"] * h2["rp"] + h1["pp"] * h2["pp"]),
                "rp": h1["rr"] * h2["rp"] + h1["pr"] * h2["pp"]
                + h2["rr"] * h1["rp"] + h2["pr"] * h1["pp"]}

    lin = {k: linear_strain(grad[k]) for k in "CS"}
    gc, gs = grad["C"], grad["S"]
    half = {key: {comp: 0.5 * val for comp, val in gram(h1, h2).items()}
            for key, (h1, h2) in {"cc": (gc, gc), "ss": (gs, gs)}.items()}
    q_cc, q_ss = half["cc"], half["ss"]          # H^T H for one coordinate
    q_cs = gram(gc, gs)                          # H_c^T H_s + H_s^T H_c

    harmonics = {"ideal": np.ones_like(phi)[None, :], "cos": np.cos(2 * n * phi)[None, :],
                 "sin": np.sin(2 * n * phi)[None, :]}
    stiff_d = e0 / (1.0 - nu * nu)

    def integrate(field_: np.ndarray, harmonic: str) -> float:
        return float(np.sum(field_ * harmonics[harmonic] * weight))

    t6 = float(np.sum(wr * r * (mode.evaluate(r)[0] ** 2 + mode.evaluate(r)[2] ** 2)))
    t_uv = float(np.sum(wr * r * mode.evaluate(r)[0] * mode.evaluate(r)[2]))
    m = math.pi * h * rho0 * t6
    omega2 = mode.omega ** 2
    names = ("C", "S")

    def per_harmonic(builder) -> HarmonicSet:
        parts = {key: np.asarray(builder(key)) for key in ("ideal", "cos", "sin")}
        return HarmonicSet(parts["ideal"], parts["cos"], parts["sin"])

    def mass_matrix(harm: str) -> np.ndarray:
        return np.array([[h * rho0 * integrate(disp[i][0] * disp[j][0] + disp[i][1] * disp[j][1],
                                               harm) / m for j in names] for i in names])

    def stiffness_matrix(harm: str) -> np.ndarray:
        return np.array([[h * stiff_d * integrate(_symmetric_bilinear(lin[i], lin[j], nu), harm)
                          / (m * omega2) for j in names] for i in names])

    def gyro_matrix(harm: str) -> np.ndarray:
        g = np.array([[h * rho0 * integrate(disp[i][0] * disp[j][1] - disp[j][0] * disp[i][1],
                                            harm) for j in names] for i in names])
        return -2.0 * g / m

    def cubic(harm: str) -> np.ndarray:
        # P3 = (h d^3 / 2) int B(C e_c + S e_s, C^2 Qcc + C S Qcs + S^2 Qss), unscaled check
        def bb(x, y):
            return integrate(_symmetric_bilinear(x, y, nu), harm)
        ec, es = lin["C"], lin["S"]
        return 0.5 * h * stiff_d * np.array([
            bb(ec, q_cc), bb(ec, q_cs) + bb(es, q_cc), bb(ec, q_ss) + bb(es, q_cs), bb(es, q_ss)
        ]) / (m * omega2)

    def quartic(harm: str) -> np.ndarray:
        def bb(x, y):
            return integrate(_symmetric_bilinear(x, y, nu), harm)
        coeffs = 0.125 * h * stiff_d * np.array([
            bb(q_cc, q_cc), 2.0 * bb(q_cc, q_cs), 2.0 * bb(q_cc, q_ss) + bb(q_cs, q_cs),
            2.0 * bb(q_cs, q_ss), bb(q_ss, q_ss)])
        return coeffs * d * d / (m * omega2)

    electro = EPSILON_0 * h * a * math.pi / (m * d ** 3 * omega2)
    return ReducedBasis(
        geometry=geometry, material=material, mode=mode, modal_mass=m, t6=t6,
        eta=2.0 * t_uv / t6,
        mass=per_harmonic(mass_matrix), stiffness=per_harmonic(stiffness_matrix),
        gyroscopic=per_harmonic(gyro_matrix), cubic_energy=per_harmonic(cubic),
        quartic=per_harmonic(quartic), electrostatic_per_volt2=electro,
        radial_integrals={"T6_m2": t6, "T_UV_m2": t_uv},
    )


@dataclass(frozen=True)
class ModalCoefficients:
    """Every coefficient of the dimensionless modal equations for one configuration.

    Equations (tau = omega t, q = (C, S), J = [[0, 1], [-1, 0]])::

        mass q'' + D q' + (Omega/omega) 2 eta J q' + stiffness q
            - electrostatic V^2(tau) [E2 q + grad P_e(q)] + grad P4(q) = 0
        V^2(tau) = P0 + P1 sin((2 + detuning) tau) + P2 cos(2 (2 + detuning) tau)

    with ``D`` = :attr:`damping_matrix` (``damping`` I without mismatch) and ``E2``,
    ``P_e`` the electrostatic forms of :func:`electrostatic_forms` (``q + 1.5 |q|^2 q`` for
    a uniform gap).

    Attributes:
        omega: ideal natural angular frequency [rad/s] (time unit of tau).
        mode_number: n.
        mass, stiffness: 2x2 matrices (identity for the ideal disk).
        damping: 1/Q.
        eta: gyroscopic coefficient.
        electrostatic: e * coverage [1/V^2].
        voltage_squared: (P0, P1, P2) [V^2].
        quartic: (C^4, C^3 S, C^2 S^2, C S^3, S^4) coefficients of P4.
        detuning: sigma1 actually used (resolved from ``tongue_center``).
        damping_mismatch, damping_angle: delta and the physical angle of the more strongly
            damped axis (see :func:`damping_matrix`).
        gap_amplitude, gap_angle: g and phi_g of the gap harmonic.
        electrostatics_model: ``exact`` (co-energy integrated exactly over the rim, first
            order in g; exact meander) or ``quartic`` (the paper's truncation).
        meander_harmonics: (P3, P5, P7) [V^2] of sin(3 Lambda t), sin(5 Lambda t), ...
            (exact meander only; empty for the paper's first-harmonic expansion).
        trim_voltages: DC trims of the four electrode groups [V]; ``voltage_squared`` and
            ``meander_harmonics`` are then the mean over the groups.
        coverage: ``electrodes.coverage`` (the trims' rim harmonics depend on it).
        electrode_channels: the rim harmonics of V^2 the trims create
            (:class:`~mrig_sim.resonator.electrostatics.ElectrodeChannel`; empty for equal
            trims): force ``-e sum_m v_m(tau) grad Phi_m(q)`` (docs/model.md 3.8).
    """

    omega: float
    mode_number: int
    modal_mass: float
    mass: np.ndarray
    stiffness: np.ndarray
    damping: float
    eta: float
    electrostatic: float
    voltage_squared: tuple[float, float, float]
    quartic: np.ndarray
    detuning: float
    damping_mismatch: float = 0.0
    damping_angle: float = 0.0
    gap_amplitude: float = 0.0
    gap_angle: float = 0.0
    electrostatics_model: str = "quartic"
    meander_harmonics: tuple[float, ...] = ()
    trim_voltages: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    coverage: float = 1.0
    electrode_channels: tuple[ElectrodeChannel, ...] = ()
    isotropic_pump: bool = False        # excitation.isotropic_pump (docs/model.md 17.4)

    def with_voltages(self, dc_voltage: float, ac_voltage: float,
                      trim_voltages: tuple[float, ...] | None = None) -> ModalCoefficients:
        """The same coefficients for other voltages (meander of this electrostatics model;
        the detuning is kept; the trims too unless ``trim_voltages`` is given)."""
        trims = self.trim_voltages if trim_voltages is None else tuple(trim_voltages)
        volt2, higher, channels = group_voltage_harmonics(
            self.electrostatics_model, dc_voltage, ac_voltage, trims, self.mode_number,
            self.coverage, self.isotropic_pump)
        return replace(self, voltage_squared=volt2, meander_harmonics=higher,
                       trim_voltages=trims, electrode_channels=channels)

    @property
    def static_trim_matrix(self) -> np.ndarray:
        """sum_m P0_m H_m [V^2]: static linear electrostatic stiffness of the trims' rim
        harmonics (2x2, traceless; H_m the Hessian of Phi_m at rest)."""
        out = np.zeros((2, 2))
        for ch in self.electrode_channels:
            out += ch.voltage_squared[0] * ch.hessian
        return out

    @property
    def mass_inverse(self) -> np.ndarray:
        return np.linalg.inv(self.mass)

    @property
    def damping_matrix(self) -> np.ndarray:
        """D (2x2): damping with the mismatch, (1/Q)[I + (delta/2) R(2 n phi_d)]."""
        return damping_matrix(1.0 / self.damping, self.damping_mismatch, self.damping_angle,
                              self.mode_number)

    @property
    def electrostatic_forms(self) -> tuple[np.ndarray, np.ndarray]:
        """(E2, P_e coefficients) of the electrostatic co-energy with the gap harmonic.

        ``exact``: E2 is the Hessian at rest of the exact co-energy (first order in g) and
        P_e the fourth-order part (used for the reported A8e only: the exact force replaces
        it in the equations)."""
        e2, pe = electrostatic_forms(self.mode_number, self.gap_amplitude, self.gap_angle)
        if self.electrostatics_model == "exact":
            e2 = exact_hessian_at_rest(self.gap_amplitude, self.gap_angle)
        return e2, pe

    @property
    def static_softening(self) -> float:
        """e P0 tr(E2)/2: mean reduction of the dimensionless linear stiffness by the mean
        voltage (e P0 for a uniform gap)."""
        e2 = self.electrostatic_forms[0]
        return self.electrostatic * self.voltage_squared[0] * 0.5 * float(np.trace(e2))

    @property
    def static_stiffness_matrix(self) -> np.ndarray:
        """K - e P0 E2: linear stiffness with the static electrostatic part (2x2)."""
        e2 = self.electrostatic_forms[0]
        return self.stiffness - self.electrostatic * (self.voltage_squared[0] * e2
                                                      + self.static_trim_matrix)

    @property
    def cubic_geometric(self) -> float:
        """A8g: cubic force coefficient of the isotropic part of P4 (= 4 x C^4 coefficient
        for the ideal disk).  The isotropic part is the average of P4 over rotations of
        (C, S): C^4 and S^4 average to (3/8)(C^2+S^2)^2, C^2 S^2 to (1/8)(C^2+S^2)^2."""
        return isotropic_cubic(self.quartic)

    @property
    def cubic_electrostatic(self) -> float:
        """A8e = -(3/2) e P0 (softening) for a uniform gap; the isotropic part of
        -e P0 grad P_e with a gap harmonic."""
        return -self.electrostatic * self.voltage_squared[0] * isotropic_cubic(
            self.electrostatic_forms[1])

    @property
    def cubic_total(self) -> float:
        """A8 = A8g + A8e: coefficient of C (C^2 + S^2) in the averaged-out static force."""
        return self.cubic_geometric + self.cubic_electrostatic

    def linear_frequencies(self, include_electrostatic: bool = False) -> tuple[float, float]:
        """The two linear mode frequencies on a fixed base, ascending [rad/s]."""
        k = self.static_stiffness_matrix if include_electrostatic else self.stiffness
        lam = np.sort(np.linalg.eigvals(np.linalg.solve(self.mass, k)).real)
        if lam[0] <= 0.0:
            raise ValueError("the electrostatic softening exceeds the mechanical stiffness "
                             "(pull-in): lower excitation.dc_voltage")
        return tuple(float(self.omega * math.sqrt(v)) for v in lam)

    def principal_axis(self) -> float:
        """Physical angle on the disk [rad, in [-pi/(2n), pi/(2n))] of the lower mode's antinode.

        0 for a degenerate pair (no defects), where every axis is principal.
        """
        lam, vec = np.linalg.eig(np.linalg.solve(self.mass, self.stiffness))
        if abs(lam[0] - lam[1]) <= 1e-12 * abs(lam[0] + lam[1]):
            return 0.0
        v = vec[:, int(np.argmin(lam.real))].real
        modal = math.atan2(v[1], v[0])
        modal = (modal + math.pi / 2) % math.pi - math.pi / 2     # defined modulo pi
        return modal / self.mode_number

    def named(self) -> dict[str, float]:
        """Coefficients by name (docs/model.md lists the paper's labels A1..A26)."""
        p0, p1, p2 = self.voltage_squared
        e = self.electrostatic
        q = self.quartic
        return {
            "mass_defect_cc": float(self.mass[0, 0] - 1.0),
            "mass_defect_cs": float(self.mass[0, 1]),
            "mass_defect_ss": float(self.mass[1, 1] - 1.0),
            "stiffness_defect_cc": float(self.stiffness[0, 0] - 1.0),
            "stiffness_defect_cs": float(self.stiffness[0, 1]),
            "stiffness_defect_ss": float(self.stiffness[1, 1] - 1.0),
            "damping": self.damping,
            "damping_mismatch": self.damping_mismatch,
            "eta": self.eta,
            "gyroscopic_per_rad_s": 2.0 * self.eta / self.omega,
            "electrostatic_per_volt2": e,
            "static_electrostatic": -e * p0,
            "pump_lambda": -e * p1,
            "pump_2lambda": -e * p2,
            "cubic_electrostatic": -1.5 * e * p0,
            "cubic_pump_lambda": -1.5 * e * p1,
            "cubic_pump_2lambda": -1.5 * e * p2,
            "cubic_geometric": self.cubic_geometric,
            "cubic_total": self.cubic_total,
            "quartic_c4": float(q[0]), "quartic_c3s": float(q[1]), "quartic_c2s2": float(q[2]),
            "quartic_cs3": float(q[3]), "quartic_s4": float(q[4]),
            "detuning": self.detuning,
        }


def tongue_center_detuning(mass: np.ndarray, stiffness: np.ndarray,
                           softening: float | np.ndarray) -> float:
    """sigma1 that puts the pump at twice the mean electrostatically softened frequency.

    ``softening`` is e P0 (uniform gap) or the matrix e P0 E2."""
    soft = softening * np.eye(2) if np.ndim(softening) == 0 else np.asarray(softening)
    lam = np.linalg.eigvals(np.linalg.solve(mass, stiffness - soft)).real
    mean = float(np.mean(lam))
    if mean <= 0.0:
        raise ValueError("the electrostatic softening exceeds the mechanical stiffness "
                         "(pull-in): lower excitation.dc_voltage")
    return 2.0 * math.sqrt(mean) - 2.0


def modal_coefficients(basis: ReducedBasis, quality_factor: float, excitation: Excitation,
                       defects: Defects, electrode_coverage: float = 1.0,
                       electrostatics_model: str = "exact") -> ModalCoefficients:
    """Combine a :class:`ReducedBasis` with Q, voltages and defects (no quadrature: cheap)."""
    if electrostatics_model not in ("exact", "quartic"):
        raise ValueError(f"electrostatics.model must be 'exact' or 'quartic', got "
                         f"{electrostatics_model!r}")
    dr, pr = defects.density_amplitude, defects.density_angle
    de, pe = defects.stiffness_amplitude, defects.stiffness_angle
    mass = basis.mass.value(dr, pr)
    stiffness = basis.stiffness.value(de, pe)
    quartic = basis.quartic.value(de, pe)
    gyro = basis.gyroscopic.value(dr, pr)
    trims = tuple(excitation.trim_voltages)
    volt2, higher, channels = group_voltage_harmonics(
        electrostatics_model, excitation.dc_voltage, excitation.ac_voltage, trims,
        basis.mode_number, electrode_coverage, excitation.isotropic_pump)
    if electrostatics_model == "exact":
        e2 = exact_hessian_at_rest(defects.gap_amplitude, defects.gap_angle)
    else:
        e2 = electrostatic_forms(basis.mode_number, defects.gap_amplitude, defects.gap_angle)[0]
    e = basis.electrostatic_per_volt2 * electrode_coverage
    trim_static = sum((ch.voltage_squared[0] * ch.hessian for ch in channels), np.zeros((2, 2)))
    if excitation.detuning_mode == "tongue_center":
        detuning = tongue_center_detuning(mass, stiffness, e * (volt2[0] * e2 + trim_static))
    else:
        detuning = excitation.detuning
    return ModalCoefficients(
        omega=basis.omega, mode_number=basis.mode_number, modal_mass=basis.modal_mass,
        mass=mass, stiffness=stiffness, damping=1.0 / quality_factor,
        eta=float(0.5 * gyro[0, 1]), electrostatic=e, voltage_squared=volt2, quartic=quartic,
        detuning=detuning, damping_mismatch=defects.damping_mismatch,
        damping_angle=defects.damping_angle, gap_amplitude=defects.gap_amplitude,
        gap_angle=defects.gap_angle, electrostatics_model=electrostatics_model,
        meander_harmonics=higher, trim_voltages=trims, coverage=float(electrode_coverage),
        electrode_channels=channels, isotropic_pump=bool(excitation.isotropic_pump))


def coefficients_for(config: ResonatorConfig,
                     basis: ReducedBasis | None = None) -> tuple[ReducedBasis, ModalCoefficients]:
    """Reduce (unless ``basis`` matches the structure) and build the modal coefficients."""
    if basis is None or (basis.geometry, basis.material, basis.mode_number) != (
            config.geometry, config.material, config.mode_number):
        basis = reduce_structure(config.geometry, config.material, config.mode_number)
    return basis, modal_coefficients(basis, config.quality_factor, config.excitation,
                                     config.defects, config.electrode_coverage,
                                     config.electrostatics_model)
