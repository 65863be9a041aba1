"""Validated physical parameter objects of the resonator (SI units).

Each object validates itself against the shared schema (:mod:`mrig_sim.params.schema`), so a
value that a ROS ``set_parameters`` call would reject is rejected here too, with the same
message naming the parameter and its allowed range.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace

from mrig_sim.params import SPECS_BY_NAME, ParameterSet, validate_value
from mrig_sim.params.values import check_geometry, check_group_voltages


def _validate(obj: object, prefix: str) -> None:
    for f in fields(obj):
        spec = SPECS_BY_NAME[f"{prefix}.{f.name}"]
        object.__setattr__(obj, f.name, validate_value(spec, getattr(obj, f.name)))


@dataclass(frozen=True)
class Geometry:
    """Annular disk: outer radius a, inner radius b, capacitive gap d, height h [m]."""

    outer_radius: float = 420e-6
    inner_radius: float = 210e-6
    gap: float = 270e-9
    height: float = 40e-6

    def __post_init__(self) -> None:
        _validate(self, "geometry")
        check_geometry(self.outer_radius, self.inner_radius, self.gap)


@dataclass(frozen=True)
class Material:
    """Isotropic linear-elastic material: E0 [Pa], Poisson's ratio nu [1], rho0 [kg/m^3]."""

    youngs_modulus: float = 170e9
    poisson_ratio: float = 0.266
    density: float = 2329.0

    def __post_init__(self) -> None:
        _validate(self, "material")


@dataclass(frozen=True)
class Excitation:
    """Electrode voltages V(t) = W + dW M(t) (M a 0/1 meander) and the pump detuning.

    Attributes:
        dc_voltage: W [V].
        ac_voltage: dW [V].
        detuning: sigma1, pump Lambda = (2 + sigma1) omega (used in ``fixed`` mode).
        detuning_mode: ``tongue_center`` or ``fixed``.
        trim_voltages: DC trims of the four electrode groups [V] (group g at W + trim_g;
            electrode j at 15 deg j belongs to group j mod 4; docs/model.md section 3.8).
    """

    dc_voltage: float = 10.0
    ac_voltage: float = 4.0
    detuning: float = -6.5e-4
    detuning_mode: str = "tongue_center"
    trim_voltages: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    isotropic_pump: bool = False    # per-group meander amplitude: equal pump on every group

    def __post_init__(self) -> None:
        _validate(self, "excitation")
        check_group_voltages(self.dc_voltage, self.trim_voltages)

    def derived(self, **changes: object) -> Excitation:
        """This excitation with ``changes`` that are derived values, not user input, so not
        checked against the schema's ranges (e.g. a resolved tongue-centre detuning held as
        ``fixed``, or W +- a difference step at the top of the voltage range)."""
        out = object.__new__(Excitation)
        for f in fields(self):
            object.__setattr__(out, f.name, changes.pop(f.name, getattr(self, f.name)))
        if changes:
            raise TypeError(f"Excitation has no field(s) {sorted(changes)}")
        return out


@dataclass(frozen=True)
class Defects:
    """Defects of the disk and its electrodes (docs/model.md sections 3.1-3.4).

    rho = rho0 [1 + density_amplitude cos(2 n phi + density_angle)],
    E = E0 [1 + stiffness_amplitude cos(2 n phi + stiffness_angle)] (eqs. 2.5-2.6),
    d(phi) = d [1 + gap_amplitude cos(2 n phi + gap_angle)] (gap between rim and electrodes),
    principal damping axes 1/Q (1 +- damping_mismatch/2), the more strongly damped one at the
    physical angle ``damping_angle`` on the disk; angles in rad.
    """

    density_amplitude: float = 0.0
    density_angle: float = 0.0
    stiffness_amplitude: float = 0.0
    stiffness_angle: float = 0.0
    damping_mismatch: float = 0.0
    damping_angle: float = 0.0
    gap_amplitude: float = 0.0
    gap_angle: float = 0.0

    def __post_init__(self) -> None:
        _validate(self, "defects")


def temperature_scales(params: Mapping[str, object]) -> tuple[float, float]:
    """(E(T)/E0, Q(T)/Q0) = 1 + tc (T - T_ref) for the temperature parameters."""
    dt = float(params["environment.temperature"]) - float(
        params["environment.reference_temperature"])
    return (1.0 + float(params["material.youngs_modulus_tc"]) * dt,
            1.0 + float(params["resonator.quality_factor_tc"]) * dt)


@dataclass(frozen=True)
class ResonatorConfig:
    """Everything the resonator stage needs, grouped by cost of a change.

    ``geometry``, ``material`` and ``mode_number`` define the eigenproblem (expensive);
    ``quality_factor``, ``electrode_coverage``, ``excitation``, ``defects`` and
    ``electrostatics_model`` only change the modal coefficients (cheap).
    """

    geometry: Geometry = Geometry()
    material: Material = Material()
    mode_number: int = 3
    quality_factor: float = 68230.0
    electrode_coverage: float = 1.0
    excitation: Excitation = Excitation()
    defects: Defects = Defects()
    electrostatics_model: str = "exact"

    def __post_init__(self) -> None:
        for attr, name in (("mode_number", "resonator.mode_number"),
                           ("quality_factor", "resonator.quality_factor"),
                           ("electrode_coverage", "electrodes.coverage"),
                           ("electrostatics_model", "electrostatics.model")):
            object.__setattr__(self, attr, validate_value(SPECS_BY_NAME[name],
                                                          getattr(self, attr)))

    @classmethod
    def from_parameters(cls, params: Mapping[str, object]) -> ResonatorConfig:
        """Build from dotted names (a :class:`ParameterSet` or any mapping; defaults fill in)."""
        p = params if isinstance(params, ParameterSet) else ParameterSet(
            {k: v for k, v in params.items()})

        def group(prefix: str, klass: type) -> object:
            return klass(**{f.name: p[f"{prefix}.{f.name}"] for f in fields(klass)})

        e_scale, q_scale = temperature_scales(p)       # E(T), Q(T) (docs/model.md 14)
        material = group("material", Material)
        if e_scale != 1.0:
            material = Material(youngs_modulus=material.youngs_modulus * e_scale,
                                poisson_ratio=material.poisson_ratio, density=material.density)
        excitation = group("excitation", Excitation)
        if e_scale != 1.0 and excitation.detuning_mode == "fixed":
            # a fixed pump keeps its physical frequency (2 + sigma1) omega(T_ref) while the
            # natural frequency moves as sqrt(E): the trim goes stale
            # (replace: the trims and the pump mode are kept)
            excitation = replace(excitation,
                                 detuning=(2.0 + excitation.detuning) / e_scale ** 0.5 - 2.0)
        return cls(geometry=group("geometry", Geometry), material=material,
                   mode_number=p["resonator.mode_number"],
                   quality_factor=p["resonator.quality_factor"] * q_scale,
                   electrode_coverage=p["electrodes.coverage"],
                   excitation=excitation, defects=group("defects", Defects),
                   electrostatics_model=p["electrostatics.model"])

    def structure_key(self) -> tuple:
        """What the eigenproblem depends on (a change of it re-solves the modes)."""
        return (self.geometry.outer_radius, self.geometry.inner_radius, self.geometry.height,
                self.geometry.gap, self.material, self.mode_number)
