"""Calibration as a device does it (issue 9 item 3; docs/model.md 7.4): the trims identified
from the replica's readout (pattern angle, quadrature) against the model's own answer
(``dynamics/balance.py``), for each conservative defect kind at arbitrary angles and combined."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mrig_sim.cli.main import main
from mrig_sim.dynamics import precession
from mrig_sim.dynamics.balance import balance
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.params import ParameterSet
from mrig_sim.sensor.calibration import IdentifySettings, identify_trims, measure_drift

from test_balance import CASES as MODEL_CASES

#: the balance test's cases plus the same kinds at other angles and sizes
CASES = dict(MODEL_CASES, **{
    "density_b": {"defects.density_amplitude": 3e-5, "defects.density_angle": -2.4},
    "stiffness_b": {"defects.stiffness_amplitude": 5e-5, "defects.stiffness_angle": 0.9},
    "gap_b": {"defects.gap_amplitude": 3e-4, "defects.gap_angle": -1.1},
})


def model_trims(params: ParameterSet) -> np.ndarray:
    model = GyroModel.from_parameters(params)
    return np.array(balance(model.basis, model.config).trim_voltages)


@pytest.mark.parametrize("kind", sorted(CASES))
def test_identified_trims_match_the_models(kind, monkeypatch):
    params = ParameterSet(CASES[kind])
    expected = model_trims(params)

    def forbidden(*_args, **_kwargs):
        raise AssertionError("the identification read the model's analytic drift")

    # observables only: the phase reduction (the model's answer) must not be consulted
    monkeypatch.setattr(precession, "predict_precession", forbidden)
    monkeypatch.setattr(GyroModel, "precession_prediction", property(forbidden))
    res = identify_trims(params)
    monkeypatch.undo()
    got = np.array(res.trim_voltages)
    rel = np.linalg.norm(got - expected) / np.linalg.norm(expected)
    # The routine nulls the first 2-theta harmonic of the *measured* settled drift; the model
    # nulls the first-order phase reduction F.  They differ at second order in (F/lambda)
    # (lambda ~ 300 1/s the cycle's relaxation rate): measured 2.0e-3 for delta_rho = 1e-4
    # (F = 868 rad/s), 2e-5 .. 2e-4 for the others; the bound is 1 %.
    assert rel < 1e-2, (got, expected)
    assert res.converged
    assert res.residual_drift_amplitude_rad_s <= IdentifySettings().tolerance
    assert 0.0 < res.simulated_time_s <= IdentifySettings().max_simulated_time()
    # independently: the identified trims leave the model's F a small fraction of the
    # unbalanced one (at most the 1 % trim error times the trims' authority)
    check = GyroModel.from_parameters(params.updated(
        {"excitation.trim_voltages": list(res.trim_voltages)})).precession_prediction
    before = GyroModel.from_parameters(params).precession_prediction
    assert check.drift_amplitude < 0.01 * before.drift_amplitude


def test_identify_cli_json(capsys):
    code = main(["balance", "--identify", "--json", "--quiet",
                 "--set", "defects.stiffness_amplitude=2e-5",
                 "--set", "defects.stiffness_angle=0.4"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    ident = out["identify"]
    assert ident["model_trim_voltages"] == out["trim_voltages"]
    assert ident["relative_difference"] < 1e-2
    for key in ("residual_drift_amplitude_rad_s", "simulated_time_s", "wall_time_s",
                "measurements", "converged", "trim_voltages"):
        assert key in ident


def test_measured_damping_drift_is_lynchs():
    """Independent check of the probe: a damping mismatch alone drifts at Lynch's closed form
    F = omega delta / (4 Q) (docs/model.md 7.2); the readout-measured first harmonic at zero
    trims must give it (noise sigma of the measurement 2e-4 rad/s: tolerance 1e-3 relative).
    The device trims this drift too (it cannot tell it from a split's in open loop), where
    the model's balance leaves it alone: the identified trims are then not zero."""
    params = ParameterSet({"defects.damping_mismatch": 1e-2, "defects.damping_angle": 0.3})
    model = GyroModel.from_parameters(params)
    lynch = model.coefficients.omega * 1e-2 / (4.0 * float(params["resonator.quality_factor"]))
    settings = IdentifySettings()
    measured = measure_drift(params, (0.0, 0.0, 0.0, 0.0), settings.fine, settings)
    assert measured.drift_amplitude == pytest.approx(lynch, rel=1e-3)
    res = identify_trims(params)
    assert res.converged and max(abs(t) for t in res.trim_voltages) > 1e-4
