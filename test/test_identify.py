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
from mrig_sim.sensor.calibration import IdentifySettings, identify_trims

from test_balance import CASES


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
