"""The virtual gyro without ROS: parameters -> model -> stepper -> readout -> health.

:class:`GyroCore` is the whole sensor behind the ROS node (and usable from any Python code):

* :meth:`GyroCore.validate` checks a parameter update as a whole (atomic; nothing changes on
  error) and :meth:`GyroCore.prepare` builds the model for it -- pure, thread-safe, and the
  only slow part (a geometry change re-solves the eigenproblem; run it off the timer thread);
* :meth:`GyroCore.apply` swaps the prepared model in between two steps;
* :meth:`GyroCore.advance` integrates ``dt`` seconds under a true rate held or ramped over the
  step, :meth:`GyroCore.sample` reads the sensor output, :meth:`GyroCore.health` classifies it;
* :meth:`GyroCore.reset` re-initialises the standing wave and zeroes the angle estimate.

Noise: white rate noise of density ``noise.angle_random_walk`` [rad/s^0.5] is added to the
angle estimate as a random walk, from a ``numpy`` generator seeded with ``seed``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.params import ParameterSet
from mrig_sim.params.schema import SPECS_BY_NAME

from .readout import GyroReadout, Health, Reading, assess_health

STRUCTURE_NAMES = frozenset(n for n, s in SPECS_BY_NAME.items() if s.group == "structure")
#: floor of the reported rate variance [(rad/s)^2]
VARIANCE_FLOOR = 1e-12
#: time constant of the running mean square of the model drift [s]
DRIFT_AVERAGING_TIME = 1.0


@dataclass(frozen=True)
class Sample:
    """One output of the sensor: the reading (noise included) and the truth beside it."""

    time: float
    reading: Reading
    true_rate: float
    true_angle: float
    ideal_rate: float          # noise-free rate output (instantaneous precession / eta)
    drift: float               # ideal_rate - true_rate [rad/s]
    rate_variance: float       # model variance of the z rate output [(rad/s)^2]
    angle_variance: float      # model variance of the yaw estimate [rad^2]
    status: str                # stepper status: ok | contact


class GyroCore:
    """See the module docstring.  Not thread-safe: call from one thread (the node's timer)."""

    def __init__(self, params: Mapping[str, object] | None = None,
                 model: GyroModel | None = None) -> None:
        """``model`` (optional): the model already built for ``params`` (not re-built)."""
        self._params = params if isinstance(params, ParameterSet) else ParameterSet(params)
        self._model = model if model is not None else GyroModel.from_parameters(self._params)
        self._stepper = SlowFlowStepper(self._model.flow, self._model.initial_state(),
                                        self._model.max_step)
        self._readout = GyroReadout(self._model.coefficients.eta,
                                    self._model.coefficients.mode_number, self._stepper.state)
        self._rng = np.random.default_rng(int(self._params["seed"]))
        self.time = 0.0
        self.true_angle = 0.0
        self._noise_angle = 0.0
        self._drift_ms = 0.0
        self._since_reset = 0.0
        self._last_rate = 0.0

    # -- parameters ------------------------------------------------------------------------
    @property
    def params(self) -> ParameterSet:
        return self._params

    @property
    def model(self) -> GyroModel:
        return self._model

    @property
    def state(self) -> np.ndarray:
        return self._stepper.state

    @property
    def status(self) -> str:
        return self._stepper.status

    def validate(self, updates: Mapping[str, object]) -> ParameterSet:
        """The parameter set after ``updates`` (raises ParameterError, changes nothing)."""
        new = self._params.updated(updates)
        if "rate_input.profile" in updates:
            from .profiles import parse_profile  # noqa: PLC0415

            parse_profile(str(new["rate_input.profile"]), duration=None)
        return new

    @staticmethod
    def needs_rebuild(old: ParameterSet, new: ParameterSet) -> bool:
        """True when the change touches the eigenproblem (slow: do it off the timer thread)."""
        return bool(old.changed_names(new) & STRUCTURE_NAMES)

    def prepare(self, new: ParameterSet) -> GyroModel:
        """Build the model for ``new`` (pure; safe to call from a worker thread)."""
        return self._model.retuned(new)

    def apply(self, new: ParameterSet, model: GyroModel | None = None) -> None:
        """Swap in ``new`` (and its prepared ``model``) between two steps."""
        model = model if model is not None else self.prepare(new)
        old = self._params
        self._params, self._model = new, model
        self._stepper.set_flow(model.flow)
        self._stepper.max_step = model.max_step
        if model.coefficients.eta != self._readout.eta:
            self._readout.set_eta(model.coefficients.eta)
        if new["seed"] != old["seed"]:
            self._rng = np.random.default_rng(int(new["seed"]))

    # -- running -----------------------------------------------------------------------------
    def reset(self) -> None:
        """Re-initialise the standing wave (initial.* parameters) and zero the angle estimate."""
        self._stepper.reset(self._model.initial_state())
        self._readout.reset(self._stepper.state, self.time)
        self._noise_angle = 0.0
        self._since_reset = 0.0
        self._drift_ms = 0.0
        self.true_angle = 0.0

    def advance(self, dt: float, rate: float, rate_end: float | None = None) -> str:
        """Integrate ``dt`` [s] with the true rate ``rate`` [rad/s] (ramped to ``rate_end``)."""
        r1 = rate if rate_end is None else rate_end
        status = self._stepper.step(dt, rate, r1)
        self.time += dt
        self._since_reset += dt
        self.true_angle += 0.5 * (rate + r1) * dt
        self._last_rate = r1
        arw = float(self._params["noise.angle_random_walk"])
        if arw > 0.0 and dt > 0.0:
            self._noise_angle += arw * math.sqrt(dt) * float(self._rng.standard_normal())
        return status

    def sample(self) -> Sample:
        """The sensor output now (call after :meth:`advance`)."""
        x = self._stepper.state
        eta = self._model.coefficients.eta
        rate = self._last_rate
        ideal = self._stepper.precession_rate(rate) / eta
        if not math.isfinite(ideal):
            ideal = 0.0          # amplitude exactly zero: the pattern angle is undefined
        reading = self._readout.update(x, self.time, ideal, self._noise_angle)
        drift = ideal - rate
        weight = 1.0 - math.exp(-self._readout_dt() / DRIFT_AVERAGING_TIME)
        self._drift_ms += weight * (drift * drift - self._drift_ms)
        arw = float(self._params["noise.angle_random_walk"])
        dt_out = 1.0 / float(self._params["publish_rate"])
        rate_var = arw * arw / dt_out + self._drift_ms + VARIANCE_FLOOR
        angle_var = (arw * arw * self._since_reset + self._drift_ms * self._since_reset ** 2
                     + VARIANCE_FLOOR)
        return Sample(time=self.time, reading=reading, true_rate=rate,
                      true_angle=self.true_angle, ideal_rate=ideal, drift=drift,
                      rate_variance=rate_var, angle_variance=angle_var,
                      status=self._stepper.status)

    def _readout_dt(self) -> float:
        return 1.0 / float(self._params["publish_rate"])

    def health(self, sample: Sample) -> Health:
        """OK / WARN / ERROR for a sample (see :func:`~mrig_sim.sensor.readout.assess_health`)."""
        return assess_health(sample.reading, sample.status, self._model.rest_growth_rate)

