"""Which parameter sets the real-time node admits: the compute budget and a physics pre-check.

:func:`check_node_budget` raises :class:`~mrig_sim.params.ParameterError` when the predicted
integration cost of a model (:func:`mrig_sim.dynamics.budget.predicted_step_cost`) cannot keep
real time; the message names the parameters responsible: every non-default tuning / run / node
value that, set back to its default alone, brings the cost within the budget (or, if none does,
every non-default value that enters the cost).

:func:`structure_precheck` predicts, without solving the eigenproblem, what a change of
geometry / material does when the shape of the problem (b/a, Poisson's ratio, mode number) is
unchanged: the in-plane eigenproblem is then the same up to scale, so (docs/model.md, Compute
budget and admission)

    omega'  = omega (a / a') sqrt(E' rho / (E rho'))
    e'      = e (a' / a) (E / E') (d / d')^3 (coverage' / coverage)

exactly (e = electrostatic stiffness per V^2 relative to the modal stiffness).  It rejects a
static pull-in (e' P0' >= the smallest eigenvalue of M^-1 K) and a set whose linear slow-flow
rates, scaled with omega (and e), exceed the budget 10-fold; everything else is checked exactly
when the worker has built the model.
"""

from __future__ import annotations

import math

import numpy as np

from mrig_sim.dynamics.budget import (
    NODE_SUBSTEPS_PER_SECOND,
    RHO_MARGIN,
    node_budget_problem,
    predicted_step_cost,
)
from mrig_sim.params import ParameterError, ParameterSet
from mrig_sim.params.schema import SPECS_BY_NAME
from mrig_sim.resonator.reduction import meander_voltage_harmonics

#: groups whose values are varied to find the parameters responsible for a budget excess
_CHEAP_GROUPS = ("tuning", "run", "node")
#: the scaled stiffness estimate of a structure change rejects only beyond this x the budget
PRECHECK_MARGIN = 10.0
#: node parameters that enter the predicted cost
_NODE_COST_NAMES = ("publish_rate", "rate_input.max_rate")


def model_cost(model, params):
    """Predicted :class:`~mrig_sim.dynamics.budget.StepCost` of ``model`` under ``params``."""
    law = getattr(model, "control", None)
    return predicted_step_cost(model.flow, model.initial_state(), model.max_step,
                               float(params["rate_input.max_rate"]),
                               law.spectral_radius(model.flow) if law is not None else 0.0)


def budget_problem(model, params) -> str:
    """'' when ``model`` keeps real time at ``params['publish_rate']``, else why not."""
    return node_budget_problem(model_cost(model, params), float(params["publish_rate"]))


def _show(name: str, params) -> str:
    return f"{name}={params[name]!r}"


def _responsible(model, params: ParameterSet) -> list[str]:
    changed = [s.name for s in SPECS_BY_NAME.values()
               if s.group in _CHEAP_GROUPS and params[s.name] != s.default]
    culprits = []
    for name in changed:
        try:
            trial = params.updated({name: SPECS_BY_NAME[name].default})
            trial_model = model if SPECS_BY_NAME[name].group == "node" else model.retuned(trial)
        except (ParameterError, ValueError, ArithmeticError, np.linalg.LinAlgError):
            continue
        if not budget_problem(trial_model, trial):
            culprits.append(name)
    if culprits:
        return culprits
    cost_groups = ("tuning", "run", "structure")
    return [n for n in changed if SPECS_BY_NAME[n].group in cost_groups
            or n in _NODE_COST_NAMES] or ["integration.max_step"]


def check_node_budget(model, params: ParameterSet) -> None:
    """Raise ParameterError naming the parameters when ``model`` cannot keep real time."""
    cost = model_cost(model, params)
    why = node_budget_problem(cost, float(params["publish_rate"]))
    if not why:
        return
    names = _responsible(model, params)
    hint = ""
    if (cost.limited_by == "max_step" and "integration.max_step" in names
            and cost.substeps_per_second > NODE_SUBSTEPS_PER_SECOND):
        hint = (f"; allowed here: integration.max_step >= {1.0 / NODE_SUBSTEPS_PER_SECOND:g} s")
    raise ParameterError(", ".join(_show(n, params) for n in names)
                         + f": rejected by the node's compute budget: this parameter set {why}"
                         + hint)


def _shape(params) -> tuple:
    return (float(params["geometry.inner_radius"]) / float(params["geometry.outer_radius"]),
            float(params["material.poisson_ratio"]), int(params["resonator.mode_number"]))


def predicted_scaling(old, new) -> tuple[float, float] | None:
    """(omega'/omega, e'/e) of a structure change of unchanged shape (None if the shape
    changed: b/a, Poisson's ratio or mode number).  Overflow gives inf, never an exception."""
    if _shape(old) != _shape(new):
        return None

    def pair(name):    # numpy floats: overflow gives inf, not OverflowError
        return np.float64(old[name]), np.float64(new[name])

    a0, a1 = pair("geometry.outer_radius")
    e0, e1 = pair("material.youngs_modulus")
    r0, r1 = pair("material.density")
    d0, d1 = pair("geometry.gap")
    c0, c1 = pair("electrodes.coverage")
    with np.errstate(all="ignore"):
        omega_ratio = float((a0 / a1) * np.sqrt((e1 / e0) * (r0 / r1)))
        e_ratio = float((a1 / a0) * (e0 / e1) * (d0 / d1) ** 3 * (c1 / c0))
    return omega_ratio, e_ratio


def structure_precheck(model, old, new) -> str:
    """Predicted problem of a structure change from ``old`` (running ``model``) to ``new``.

    Returns '' when nothing can be predicted to fail (including: the shape changed, so only
    the worker's exact build can tell) or the reason, naming the parameters.
    """
    scaling = predicted_scaling(old, new)
    if scaling is None:
        return ""
    omega_ratio, e_ratio = scaling
    names = [n for n in ("geometry.outer_radius", "geometry.inner_radius", "geometry.gap",
                         "material.youngs_modulus", "material.density") if old[n] != new[n]]
    shown = ", ".join(_show(n, new) for n in names)
    coeffs = model.coefficients
    with np.errstate(all="ignore"):
        p0 = meander_voltage_harmonics(float(new["excitation.dc_voltage"]),
                                       float(new["excitation.ac_voltage"]))[0]
        softening = coeffs.electrostatic * e_ratio * p0
        stiff = float(np.min(np.linalg.eigvals(np.linalg.solve(coeffs.mass,
                                                               coeffs.stiffness)).real))
        omega = coeffs.omega * omega_ratio
    if not (math.isfinite(omega) and omega > 0.0):
        return (f"{shown}: the natural frequency would be {omega:.3g} rad/s (not a finite "
                f"positive number)")
    if not math.isfinite(softening) or softening >= stiff:
        return (f"{shown}: the electrostatic softening would be {softening:.3g} of the "
                f"mechanical stiffness (static pull-in at >= {stiff:.3g}); lower "
                f"excitation.dc_voltage or choose a stiffer / wider-gap resonator")
    # the linear part (damping, detuning, pump) is omega x a dimensionless matrix whose
    # electrostatic entries scale with e: an estimate of the new stiffness (not a bound, so it
    # rejects only beyond PRECHECK_MARGIN x the budget; the worker's model is checked exactly)
    with np.errstate(all="ignore"):
        rho_lower = (RHO_MARGIN * float(np.linalg.norm(model.flow.linear, 2)) * omega_ratio
                     * min(1.0, e_ratio))
    if not math.isfinite(rho_lower) or \
            rho_lower * 2.0 > PRECHECK_MARGIN * NODE_SUBSTEPS_PER_SECOND:
        return (f"{shown}: rejected by the node's compute budget: the slow flow's stiffness "
                f"would be about {rho_lower:.3g} 1/s (the damping and detuning rates scale "
                f"with the natural frequency, {omega:.3g} rad/s), more than "
                f"{NODE_SUBSTEPS_PER_SECOND:.0e} RK4 sub-steps per simulated second")
    return ""
