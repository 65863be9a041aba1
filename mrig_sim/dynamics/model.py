"""One configured gyro model: resonator reduction + modal coefficients + slow flow.

:class:`GyroModel` is what the node and the batch command hold.  :meth:`GyroModel.retuned`
applies new parameter values: a change of geometry, material or mode number re-solves the
eigenproblem (tens of milliseconds), anything else only recombines the stored Ritz integrals
and re-averages (about a millisecond).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from mrig_sim.resonator.parameters import ResonatorConfig
from mrig_sim.resonator.reduction import (
    ModalCoefficients,
    ReducedBasis,
    modal_coefficients,
    reduce_structure,
)

from .orbital import state_for_standing_wave
from .precession import PrecessionPrediction, gyroscopic_scale_correction, predict_precession
from .slow_flow import SlowFlow, rest_growth_rate
from .system import ModalSystem


def check_resolved_detuning(detuning: float, mode: str) -> None:
    """Refuse a pump detuning sigma1 [1] outside the schema's ``excitation.detuning`` range
    (the averaged slow flow treats sigma1 as a small parameter): in ``tongue_center``
    mode sigma1 is resolved from the electrostatic softening e P0 / k, which a geometry or
    voltage change can push far beyond it (e.g. outer radius 87 mm at W = 61 V: -0.55, the
    disk then pulls into contact).  Raises ParameterError naming the parameters."""
    from mrig_sim.params.errors import ParameterError  # noqa: PLC0415
    from mrig_sim.params.schema import SPECS_BY_NAME  # noqa: PLC0415

    spec = SPECS_BY_NAME["excitation.detuning"]
    if mode == "tongue_center" and not spec.minimum <= detuning <= spec.maximum:
        raise ParameterError(
            f"excitation.dc_voltage: the electrostatic softening puts the tongue centre "
            f"(excitation.detuning_mode 'tongue_center') at sigma1 = {detuning:.3g}, outside "
            f"the averaged model's excitation.detuning range {spec.range_text()}; lower "
            f"excitation.dc_voltage or shrink the disk (geometry.*)")


@dataclass(frozen=True)
class GyroModel:
    """Everything derived from one parameter set (immutable; build a new one to change)."""

    config: ResonatorConfig
    basis: ReducedBasis
    coefficients: ModalCoefficients
    system: ModalSystem
    flow: SlowFlow
    initial_amplitude: float
    initial_pattern_angle: float
    max_step: float
    control: object = None          # ControlLaw of control.mode whole_angle (None: open loop)

    @classmethod
    def from_parameters(cls, params: Mapping[str, object],
                        basis: ReducedBasis | None = None) -> GyroModel:
        """Build from dotted parameter names; reuse ``basis`` if the structure matches."""
        config = ResonatorConfig.from_parameters(params)
        if basis is None or (basis.geometry, basis.material, basis.mode_number) != (
                config.geometry, config.material, config.mode_number):
            basis = reduce_structure(config.geometry, config.material, config.mode_number)
        coeffs = modal_coefficients(basis, config.quality_factor, config.excitation,
                                    config.defects, config.electrode_coverage,
                                    config.electrostatics_model)
        check_resolved_detuning(coeffs.detuning, config.excitation.detuning_mode)
        system = ModalSystem.from_coefficients(coeffs)
        # second-order scale factor of the pumped disk on the slow flow's Coriolis term
        # (docs/model.md section 7; cached per parameter set, shared with the prediction)
        flow = SlowFlow.from_system(system).with_gyroscopic_scale(
            1.0 + gyroscopic_scale_correction(basis, coeffs))
        model = cls(config=config, basis=basis, coefficients=coeffs, system=system,
                    flow=flow,
                    initial_amplitude=float(params["initial.amplitude"]),
                    initial_pattern_angle=float(params["initial.pattern_angle"]),
                    max_step=float(params["integration.max_step"]))
        if (params.get("control.mode", "open_loop") == "whole_angle"
                or params.get("control.damping_compensation", False)):
            from .control import build_control  # noqa: PLC0415

            object.__setattr__(model, "control", build_control(model, params))
        return model

    def retuned(self, params: Mapping[str, object]) -> GyroModel:
        """A model for new parameter values, reusing the Ritz integrals when possible."""
        return GyroModel.from_parameters(params, basis=self.basis)

    def initial_state(self) -> np.ndarray:
        """Slow state of the configured initial standing wave (q = 0)."""
        return state_for_standing_wave(self.initial_amplitude, self.initial_pattern_angle,
                                       self.coefficients.mode_number)

    @cached_property
    def ideal_flow(self) -> SlowFlow:
        """Slow flow of the same voltages, Q, coverage and pump frequency without defects
        (and with the trims' rotation-invariant part only)."""
        from .precession import ideal_coefficients  # noqa: PLC0415

        return SlowFlow.from_system(ModalSystem.from_coefficients(
            ideal_coefficients(self.basis, self.coefficients)))

    @cached_property
    def rest_growth_rate(self) -> float:
        """Growth rate [1/s] of small oscillations (> 0: the pump sustains them)."""
        return rest_growth_rate(self.system)

    @property
    def scale_factor_correction(self) -> float:
        """eta_eff/eta - 1 [1] the slow flow's Coriolis term carries (second order, 0 without
        a pumped standing wave; docs/model.md section 7)."""
        return self.flow.eta / self.coefficients.eta - 1.0

    @property
    def readout_eta(self) -> float:
        """eta_eff = eta (1 + c): the gyroscopic coefficient the readout is calibrated on
        (modal angle -> rotation angle), so that the ideal pumped disk reads the true angle."""
        return float(self.flow.eta)

    @cached_property
    def precession_prediction(self) -> PrecessionPrediction:
        """Adler reduction of the defects on the pumped limit cycle (analytic, ~5 ms); under
        whole_angle control the first-order closed-loop law (Lynch's damping drift plus the gap
        harmonic's, docs/model.md 17.5 and 17.9)."""
        if self.control is not None:
            from .control_design import whole_angle_prediction  # noqa: PLC0415

            return whole_angle_prediction(self)
        return predict_precession(self.basis, self.coefficients, self.flow)
