"""Parameter rules of the ``mrig_gyro`` node beyond the schema (a mixin of GyroNode).

* Unknown and empty names: the pre-set callback refuses them with a reason that names them
  (rclpy 7.1.6 alone answers ``Invalid access to undeclared parameter(s): []``, and accepts and
  declares the empty name ``''``).
* Per-value checks with the schema's messages before rclpy's descriptor checks.
* The model rule (issue 14 items 2 and 5): a change the running eigen-solution covers is built
  in the callback (~2 ms) and must keep the compute budget
  (:func:`mrig_sim.sensor.budget.check_node_budget`); a structure change is pre-checked by
  scaling (:func:`mrig_sim.sensor.budget.structure_precheck`: pull-in, non-finite frequency,
  budget) and built in the worker afterwards. rclpy replaces the reason of a *successful*
  answer by ``''``, so "pending" cannot be said in the answer: it is logged and shown in
  /diagnostics ("pending parameter change"); a failed rebuild reverts the values that are still
  the latest accepted ones (published on /parameter_events) and leaves an ERROR in /diagnostics
  until the next good model or ``~/reset``.
"""

from __future__ import annotations

import numpy as np
from rclpy.parameter import Parameter

from mrig_sim.params import SPECS_BY_NAME, ParameterError, ParameterSet, validate_value
from mrig_sim.sensor.budget import structure_precheck
from mrig_sim.sensor.core import STRUCTURE_NAMES

#: first words of the reason of an accepted structure change (the answer before the rebuild)
PENDING_NOTE = "accepted, pending"
#: node parameters that do not change the model
NODE_ONLY_NAMES = frozenset(n for n, s in SPECS_BY_NAME.items() if s.group == "node")
#: node parameters that enter the predicted step cost
COST_NODE_NAMES = frozenset({"publish_rate", "rate_input.max_rate"})


def unknown_names_reason(names: list[str]) -> str:
    """The rejection of a request naming parameters the node does not have."""
    shown = ", ".join("'' (the empty name)" if not n else repr(n) for n in names)
    return (f"unknown parameter{'s' if len(names) > 1 else ''} {shown}: not declared by "
            f"mrig_gyro ('mrig-sim params' lists the names); nothing was changed")


class ParameterRules:
    """Methods of GyroNode that check parameter requests (see the module docstring)."""

    def _pre_set_parameters(self, parameters: list[Parameter]) -> list[Parameter]:
        """Per-value checks with the schema's messages, before rclpy's descriptor checks.

        rclpy would refuse a wrong type with a reason that does not name the parameter and a
        NaN / out-of-range value with its own wording; here every schema value is checked by
        :func:`mrig_sim.params.validate_value` first. An invalid value is replaced by the
        current one (so that rclpy's checks pass) and the reason is kept for the on-set
        callback, which then rejects the whole request with it. Integers for float parameters
        become doubles (``ros2 param set /mrig_gyro excitation.dc_voltage 12`` works).
        A request naming an undeclared parameter (or the empty name, which rclpy 7.1.6 would
        accept and declare) is rejected here with a reason that names it: the request is
        replaced by a no-op (``publish_rate`` at its current value) that the on-set callback
        then refuses, so nothing changes. (rclpy's own refusal says ``Invalid access to
        undeclared parameter(s): []``, without the name.)
        """
        self._pre_reject = None
        unknown = [p.name for p in parameters if not p.name or not self.has_parameter(p.name)]
        if unknown:
            self._pre_reject = unknown_names_reason(unknown)
            return [Parameter("publish_rate", value=self.get_parameter("publish_rate").value)]
        out = []
        for p in parameters:
            spec = SPECS_BY_NAME.get(p.name)
            if spec is None:
                out.append(p)
                continue
            try:
                value = validate_value(spec, p.value)
            except ParameterError as exc:
                if self._pre_reject is None:
                    self._pre_reject = str(exc)
                out.append(Parameter(p.name, value=self.get_parameter(p.name).value))
                continue
            if spec.kind == "float" and p.type_ != Parameter.Type.DOUBLE:
                p = Parameter(p.name, value=float(value))
            if spec.kind == "float_array" and p.type_ != Parameter.Type.DOUBLE_ARRAY:
                p = Parameter(p.name, value=list(value))
            out.append(p)
        return out

    def _model_rule(self, new: ParameterSet) -> tuple[str, str]:
        """(pending note, rejection reason) of a model change to ``new``, checked before the
        answer: a change the running eigen-solution covers is built here (~2 ms) and must keep
        the compute budget; a structure change is pre-checked by scaling
        (:func:`~mrig_sim.sensor.budget.structure_precheck`) and then built in the worker:
        it is reported pending (log, /diagnostics), and a failure is reported (ERROR in
        /diagnostics, an error log, the parameters reverted on /parameter_events)."""
        core = self._core
        if core.needs_rebuild(core.params, new):
            why = structure_precheck(core.model, core.params, new)
            if why:
                return "", why
            # rclpy (7.1.6) answers a successful request with reason '' whatever the callback
            # says: the pending state is shown in /diagnostics ("pending parameter change")
            # and in the log, a failure by an ERROR there and the revert on /parameter_events
            names = ", ".join(sorted(core.params.changed_names(new) & STRUCTURE_NAMES))
            return (f"{PENDING_NOTE}: {names}: the model is rebuilt off the publishing thread; "
                    f"if the rebuild fails the change is reverted and /diagnostics reports "
                    f"ERROR"), ""
        changed = core.params.changed_names(new)
        model_names = changed - NODE_ONLY_NAMES
        if not (model_names or changed & COST_NODE_NAMES):
            return "", ""
        try:
            model = core.prepare(new) if model_names else core.model
            core.check_budget(model, new)
        except ParameterError as exc:
            return "", str(exc)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            return "", f"{', '.join(sorted(changed))}: {exc}"
        self._prepared = (new, model)
        return "", ""

    def _rebuild_failed(self, params, exc: Exception) -> None:
        """A structure change could not be solved: keep running, revert the parameters.

        Reverted are the values of ``params`` (the set the failed rebuild was for) that are
        still the latest accepted ones; changes accepted after it (other names, or a newer
        value of the same name) stay."""
        applied, target = self._applied, self._target
        failed = sorted(applied.changed_names(params))
        names = [n for n in failed if target[n] == params[n]]
        try:
            new_target = target.updated({n: applied[n] for n in names})
        except ParameterError:
            new_target = applied
            names = sorted(applied.changed_names(target))
        self._rebuild_error = (f"parameter change {', '.join(f'{n}={params[n]!r}' for n in failed)}"
                               f" not applied{' and reverted' if names else ' (superseded)'}"
                               f" (model rebuild failed: {exc})")
        self.get_logger().error(self._rebuild_error)
        self._target = new_target
        self._pending_note = ""
        if names:
            self._reverting = True
            try:
                self.set_parameters([Parameter(n, value=applied[n]) for n in names])
            finally:
                self._reverting = False
