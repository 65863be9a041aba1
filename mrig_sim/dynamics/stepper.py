"""Stepping API of the slow flow, used by the ROS node and the batch command.

:class:`SlowFlowStepper` advances the slow state ``x = (a, m, b, n)`` by ``dt`` seconds of
physical time with classical RK4 on sub-steps no longer than ``max_step`` and no longer than
``STABILITY_FRACTION / rho`` (``rho`` a bound of the Jacobian's spectral radius), with the base
rate held or linearly interpolated over the step.  It is deterministic (no adaptive error
control: the same inputs give the same bits) and allocates nothing per sub-step: the vector
field is compiled once per parameter set into straight-line Python (``compile_rhs``) with the
coefficients inlined.

Parameter changes: build a new :class:`~mrig_sim.dynamics.slow_flow.SlowFlow` (about a
millisecond) and call :meth:`SlowFlowStepper.set_flow` between two steps.

Status: ``ok``; ``contact`` once the rim reaches the electrodes (the major semi-axis r of the
orbit, the rim maximum over the rim and the fast phase, >= 1; orientation-invariant): the state is frozen at the first sub-step that reached the gap and further steps
do nothing until :meth:`reset`.

Noise (:meth:`SlowFlowStepper.set_diffusion`, physics in :mod:`mrig_sim.dynamics.noise`): with
a diffusion matrix B the stepper integrates the additive SDE ``dx = f dt + B dW`` by adding
``B sqrt(h) z`` after each RK4 sub-step (z standard normal from the given generator, drawn
once per call for all its sub-steps).  Without it the stepper is the deterministic ODE above.

Compute budget (:mod:`mrig_sim.dynamics.budget`): ``step(..., max_substeps=N)`` integrates at
most N sub-steps of the planned length; if the step needs more, only the first ``N h`` seconds
of it are integrated, the rest is skipped (the state stands still over it, like a clamped clock
jump), :attr:`time` still advances by the whole ``dt``, the step returns ``overrun`` (the
status stays ``ok``) and :attr:`overruns` / :attr:`skipped_time` count it.

Paths: :meth:`SlowFlowStepper.step` runs the numba kernel
(:func:`mrig_sim.dynamics.kernel.integrate_step`, the same arithmetic on the same random
numbers, bit-identical: ``test/test_kernel.py``; with the whole-angle loops
:func:`mrig_sim.dynamics.kernel.run_controlled_substeps`, ``test/test_kernel_control.py``) unless ``use_kernel=False`` or a feature of
the flow is not in the kernel (:func:`kernel_unsupported`); then it runs the pure-Python
reference loop below and says so once (a warning naming the reason; :attr:`path`).
"""

from __future__ import annotations

import math
import os
import warnings

import numpy as np

from . import kernel as _kernel

from .control import LOOP_STATES, ControlLaw, controlled_rhs, controlled_substep
from .errors import NonFiniteInputError
from .orbital import rim_amplitude
from .slow_flow import MONOMIALS, SlowFlow
from .terms import stiffness

#: sub-step bound as a fraction of 1/rho (RK4 local error ~ (h rho)^5 / 120)
STABILITY_FRACTION = 0.5
#: relative size below which a coefficient is quadrature round-off of an exact zero
ZERO_TOLERANCE = 1e-11


def compile_rhs(flow: SlowFlow):
    """Straight-line Python for ``(x0, x1, x2, x3, rate) -> (dx0, dx1, dx2, dx3)`` [1/s].

    Coefficients smaller than ``ZERO_TOLERANCE`` times the largest of their kind are exact
    zeros of the averaged equations up to quadrature round-off and are dropped.  The tests
    check the compiled field against :meth:`SlowFlow.rhs`.
    """
    kernel = flow.kernel()
    if kernel is not None:          # exact electrostatics: the numba-compiled field
        return kernel
    lin, cor, cub = flow.linear, flow.coriolis, flow.cubic
    tol_l = ZERO_TOLERANCE * max(float(np.max(np.abs(lin))), 1e-300)
    tol_c = ZERO_TOLERANCE * max(float(np.max(np.abs(cor))), 1e-300)
    tol_n = ZERO_TOLERANCE * max(float(np.max(np.abs(cub))), 1e-300)
    lines = ["def rhs(x0, x1, x2, x3, rate):"]
    used = sorted({j for j in range(len(MONOMIALS)) if np.any(np.abs(cub[:, j]) > tol_n)})
    for j in used:
        i0, i1, i2 = MONOMIALS[j]
        lines.append(f"    p{j} = x{i0} * x{i1} * x{i2}")
    outs = []
    for row in range(4):
        terms = []
        for col in range(4):
            if abs(lin[row, col]) > tol_l:
                terms.append(f"{float(lin[row, col])!r} * x{col}")
        cterms = [f"{float(cor[row, col])!r} * x{col}" for col in range(4)
                  if abs(cor[row, col]) > tol_c]
        if cterms:
            terms.append("rate * (" + " + ".join(cterms) + ")")
        terms += [f"{float(cub[row, j])!r} * p{j}" for j in used if abs(cub[row, j]) > tol_n]
        lines.append(f"    d{row} = " + (" + ".join(terms) if terms else "0.0"))
        outs.append(f"d{row}")
    lines.append("    return " + ", ".join(outs))
    namespace: dict = {}
    exec(compile("\n".join(lines), "<mrig_sim slow flow>", "exec"), namespace)  # noqa: S102
    return namespace["rhs"]


_NO_FIELD = np.zeros(0)
_NO_DIFFUSION = np.zeros((4, 4))
_NO_NORMALS = np.zeros((0, 4))


#: flow attributes naming terms the compiled kernel does not have (none today: the
#: whole-angle loops are in it, :func:`mrig_sim.dynamics.terms.controlled_flow_rhs`)
KERNEL_MISSING_TERMS: tuple[str, ...] = ()


def kernel_unsupported(flow: SlowFlow) -> str | None:
    """Why the compiled kernel cannot integrate ``flow`` (None: it can).

    A term the kernel does not have yet (a flow attribute listed in
    :data:`KERNEL_MISSING_TERMS`, until it is added at the seam of
    :func:`mrig_sim.dynamics.terms.flow_rhs`) is named here, so the stepper falls back to
    the reference instead of giving a wrong result.
    """
    for name in KERNEL_MISSING_TERMS:
        if getattr(flow, name, None) is not None:
            return f"the flow has '{name}' terms, which the compiled kernel does not have"
    return None


def _counter(index: int, cast, doc: str) -> property:
    """A property over ``self._counters[index]`` (the array the kernel updates in place)."""

    def get(self):
        return cast(self._counters[index])

    def set_(self, value) -> None:
        self._counters[index] = value

    return property(get, set_, doc=doc)


class SlowFlowStepper:
    """Deterministic fixed-step RK4 integrator of the slow flow (see module docstring)."""

    def __init__(self, flow: SlowFlow, state: np.ndarray, max_step: float = 2.5e-4,
                 use_kernel: bool | None = None) -> None:
        """``use_kernel`` None: the kernel unless the environment sets
        ``MRIG_SIM_STEPPER=reference`` (a switch to compare the two paths in a whole
        program, e.g. the node)."""
        self._flow = flow
        self._rhs = compile_rhs(flow)
        self.max_step = float(max_step)
        self._rho_key: tuple[float, float] | None = None
        self._rho = 0.0
        #: [time, substeps, overruns, skipped_time, status (0 ok, 1 contact)], kernel-shared
        self._counters = np.zeros(5)
        self._x = self._checked_state(state)
        self._xa = np.array(self._x)
        self._cache = np.zeros(4)           # the kernel's sub-step bound cache
        self._diffusion: np.ndarray | None = None      # SDE noise (set_diffusion)
        self._noise_rng: np.random.Generator | None = None
        self._mult = None                               # multiplicative noise (set_multiplicative)
        if use_kernel is None:
            use_kernel = os.environ.get("MRIG_SIM_STEPPER", "kernel") != "reference"
        self._want_kernel = bool(use_kernel)
        self._warned = False
        self._control = None                            # whole-angle loops (set_control)
        self._crhs = None
        self._csub = None
        self._law_packed = _NO_FIELD
        self._la = np.zeros(LOOP_STATES)    # loop states (control.LOOP_STATES), kernel-shared
        self._control_rho = 0.0
        self._select_path()

    # -- loop states and counters (arrays shared with the kernel) ----------------------------
    @property
    def _loop(self) -> tuple[float, ...]:
        return tuple(self._la.tolist())

    @_loop.setter
    def _loop(self, value) -> None:
        self._la[:] = value

    time = _counter(0, float, "Simulated time [s].")
    substeps = _counter(1, int, "RK4 sub-steps integrated so far.")
    overruns = _counter(2, int, "Steps cut short by max_substeps.")
    skipped_time = _counter(3, float, "Seconds of the cut steps that were not integrated [s].")

    @property
    def status(self) -> str:
        """``ok`` or ``contact``."""
        return "contact" if self._counters[4] == 1.0 else "ok"

    @status.setter
    def status(self, value: str) -> None:
        self._counters[4] = 1.0 if value == "contact" else 0.0

    @property
    def path(self) -> str:
        """``kernel`` or ``reference (<reason>)``: which integrator :meth:`step` runs."""
        return "kernel" if self._use_kernel else f"reference ({self._why_reference})"

    def _select_path(self) -> None:
        reason = None if self._want_kernel else "use_kernel=False"
        if reason is None:
            reason = kernel_unsupported(self._flow)
            if reason is None and self._mult is not None:
                reason = kernel_unsupported(self._mult[3])
            if reason is not None and not self._warned:
                warnings.warn(f"SlowFlowStepper: the pure-Python reference integrates this "
                              f"flow ({reason})", RuntimeWarning, stacklevel=3)
                self._warned = True
        self._use_kernel = reason is None
        self._why_reference = reason or ""


    @staticmethod
    def _checked_state(state: np.ndarray) -> tuple[float, float, float, float]:
        x = tuple(float(v) for v in np.asarray(state, dtype=float).reshape(4))
        if not all(math.isfinite(v) for v in x):
            raise NonFiniteInputError(f"state must be finite, got {x}")
        return x

    @property
    def flow(self) -> SlowFlow:
        return self._flow

    @property
    def state(self) -> np.ndarray:
        """Current (a, m, b, n) as a new array."""
        return np.array(self._x)

    @property
    def state_tuple(self) -> tuple[float, float, float, float]:
        """Current (a, m, b, n) as a tuple of floats (no array allocation)."""
        return self._x

    def set_flow(self, flow: SlowFlow) -> None:
        """Swap in the vector field of new parameters (takes effect at the next step)."""
        self._rhs = compile_rhs(flow)
        self._rho_key = None
        self._cache[0] = 0.0
        self._flow = flow
        if self._control is not None:
            self._crhs = controlled_rhs(self._rhs, self._control)
            self._csub = controlled_substep(self._rhs, self._control)
        self._select_path()

    def set_control(self, law: ControlLaw | None, loop_state: np.ndarray | None = None) -> None:
        """Whole-angle loops (:mod:`mrig_sim.dynamics.control`) or None (open loop).

        ``loop_state`` (``control.LOOP_STATES`` values: r_f, q_f, u_A, u_Q, z_0, z_c, z_s;
        a shorter one is completed from the law's power-on state, e.g. (r_f, q_f, u_A, u_Q)
        with the identification at power-on): kept when None and a law was already
        running, else the law's power-on state at the current slow state."""
        if law is None:
            self._control, self._crhs, self._csub, self._control_rho = None, None, None, 0.0
            self._law_packed = _NO_FIELD
            self._select_path()
            return
        if loop_state is None:
            loop_state = (self._loop if self._control is not None
                          else law.initial_loop_state(np.array(self._x)))
        loop_state = np.asarray(loop_state, dtype=float).reshape(-1)
        if loop_state.size < LOOP_STATES:       # the rest at the law's power-on values
            loop_state = np.concatenate([loop_state, law.initial_loop_state(
                np.array(self._x))[loop_state.size:]])
        loop = tuple(float(v) for v in loop_state.reshape(LOOP_STATES))
        if not all(math.isfinite(v) for v in loop):
            raise NonFiniteInputError(f"loop state must be finite, got {loop}")
        self._control, self._loop = law, loop
        self._crhs = controlled_rhs(self._rhs, law)
        self._csub = controlled_substep(self._rhs, law)
        self._control_rho = law.spectral_radius(self._flow)
        self._law_packed = law.packed
        self._select_path()

    @property
    def control(self) -> ControlLaw | None:
        """The running control law (None: open loop)."""
        return self._control

    @property
    def loop_state(self) -> np.ndarray:
        """(r_f, q_f, u_A, u_Q, z_0, z_c, z_s) of the loops (zeros in open loop)."""
        return np.array(self._loop)

    def set_diffusion(self, diffusion: np.ndarray | None,
                      rng: np.random.Generator | None = None) -> None:
        """Additive noise ``B dW`` (B: 4x4 [1/s^0.5]) from ``rng``; None (or all zero): none."""
        if diffusion is None or not np.any(diffusion):
            self._diffusion, self._noise_rng = None, None
            return
        if rng is None:
            raise ValueError("a diffusion needs a random generator (seeded)")
        self._diffusion = np.array(diffusion, dtype=float).reshape(4, 4)
        self._diffusion_t = np.ascontiguousarray(self._diffusion.T)
        self._noise_rng = rng
        self._scaled_key = None

    def set_multiplicative(self, sensitivity: SlowFlow | None, sigma: float = 0.0,
                           rng: np.random.Generator | None = None) -> None:
        """Stratonovich noise ``g(x) o sigma dW`` with ``g`` the vector field ``sensitivity``
        (e.g. dF/dW of the DC voltage) and sigma [unit of the parameter s^0.5]; integrated by
        Heun's predictor-corrector after each RK4 sub-step.  None or sigma = 0: none."""
        if sensitivity is None or sigma <= 0.0:
            self._mult = None
            return
        if rng is None:
            raise ValueError("multiplicative noise needs a random generator (seeded)")
        self._mult = (compile_rhs(sensitivity), float(sigma), rng, sensitivity)
        self._select_path()

    def _noise_increments(self, count: int, h: float) -> list[list[float]] | None:
        """B sqrt(h) z for ``count`` sub-steps of length h [s] (None without noise): the
        normals z drawn as a (count, 4) block, ``w_j = sum_k z_k (B^T sqrt h)_kj`` summed
        left to right in Python (the kernel's order; no BLAS, so the same bits)."""
        if self._diffusion is None:
            return None
        if self._scaled_key != h:
            self._scaled, self._scaled_key = (self._diffusion_t * math.sqrt(h)).tolist(), h
        (s00, s01, s02, s03), (s10, s11, s12, s13), (s20, s21, s22, s23), (
            s30, s31, s32, s33) = self._scaled
        return [[z0 * s00 + z1 * s10 + z2 * s20 + z3 * s30,
                 z0 * s01 + z1 * s11 + z2 * s21 + z3 * s31,
                 z0 * s02 + z1 * s12 + z2 * s22 + z3 * s32,
                 z0 * s03 + z1 * s13 + z2 * s23 + z3 * s33]
                for z0, z1, z2, z3 in self._noise_rng.standard_normal((count, 4)).tolist()]

    def reset(self, state: np.ndarray, time: float | None = None) -> None:
        """New state (and optionally time); clears a ``contact`` status."""
        self._x = self._checked_state(state)
        self._xa[:] = self._x
        self.status = "ok"
        self._rho_key = None
        self._cache[0] = 0.0

        if self._control is not None:
            self._loop = tuple(float(v) for v in self._control.initial_loop_state(state))
        if time is not None:
            self.time = float(time)

    def substep_for(self, rate: float) -> float:
        """Sub-step length [s] used at the current state and rate.

        ``h = min(max_step, STABILITY_FRACTION / rho)`` with ``rho`` = 1.25 x the 2-norm of the
        Jacobian at the current state, re-evaluated whenever |x|^2 or |rate| moved by more
        than 10 % since the last evaluation (so it costs nothing on a steady limit cycle).
        """
        amp2 = sum(v * v for v in self._x)
        key = self._rho_key
        if (key is None or abs(amp2 - key[0]) > 0.1 * max(key[0], 1e-12)
                or abs(abs(rate) - key[1]) > 0.1 * max(key[1], 1.0)):
            # the kernel's own function (numba: the same bits on both paths)
            self._rho = float(stiffness(*self._x, rate, self._flow.packed()))
            self._rho_key = (amp2, abs(rate))
        rho = max(self._rho, self._control_rho)
        return min(self.max_step, STABILITY_FRACTION / rho) if rho > 0 else self.max_step

    def step(self, dt: float, rate: float, rate_end: float | None = None,
             max_substeps: int | None = None) -> str:
        """Advance by ``dt`` [s] with base rate ``rate`` [rad/s] (linearly to ``rate_end``).

        ``max_substeps``: the compute budget of this step (see the module docstring; None:
        unlimited).  Returns the status after the step (``ok``, ``contact``, or ``overrun``
        when the budget cut the step short).  Raises
        :class:`NonFiniteInputError` for a non-finite ``dt`` or rate, ``ValueError`` for
        ``dt < 0``; nothing changes then.
        """
        r_end = rate if rate_end is None else rate_end
        if not (math.isfinite(dt) and math.isfinite(rate) and math.isfinite(r_end)):
            raise NonFiniteInputError(f"dt and rates must be finite, got dt={dt!r}, "
                                      f"rate={rate!r}, rate_end={r_end!r}")
        if dt < 0.0:
            raise ValueError(f"dt must be >= 0, got {dt!r}")
        if self._use_kernel:
            return self._kernel_step(dt, rate, r_end, max_substeps)
        if self.status == "contact" or dt == 0.0:
            self.time += dt
            return self.status
        h_max = self.substep_for(max(abs(rate), abs(r_end)))
        count = max(1, math.ceil(dt / h_max - 1e-9)) if h_max > 0.0 else math.inf
        h = dt / count
        skipped = 0.0
        if max_substeps is not None and count > max_substeps:     # the compute budget
            count, h = int(max_substeps), h_max
            skipped = dt - count * h
        slope = (r_end - rate) / dt
        if self._crhs is not None:
            return self._step_controlled(dt, rate, slope, count, h, skipped)
        f = self._rhs
        noise = self._noise_increments(count, h)
        mult = self._mult
        if mult is not None:                    # Stratonovich (Heun) increments
            g = mult[0]
            dws = (mult[1] * math.sqrt(h) * mult[2].standard_normal(count)).tolist()
        x0, x1, x2, x3 = self._x
        for i in range(count):
            r0 = rate + slope * (i * h)
            rm = r0 + slope * 0.5 * h
            r1 = r0 + slope * h
            k0 = f(x0, x1, x2, x3, r0)
            hh = 0.5 * h
            k1 = f(x0 + hh * k0[0], x1 + hh * k0[1], x2 + hh * k0[2], x3 + hh * k0[3], rm)
            k2 = f(x0 + hh * k1[0], x1 + hh * k1[1], x2 + hh * k1[2], x3 + hh * k1[3], rm)
            k3 = f(x0 + h * k2[0], x1 + h * k2[1], x2 + h * k2[2], x3 + h * k2[3], r1)
            s = h / 6.0
            y0 = x0 + s * (k0[0] + 2.0 * (k1[0] + k2[0]) + k3[0])
            y1 = x1 + s * (k0[1] + 2.0 * (k1[1] + k2[1]) + k3[1])
            y2 = x2 + s * (k0[2] + 2.0 * (k1[2] + k2[2]) + k3[2])
            y3 = x3 + s * (k0[3] + 2.0 * (k1[3] + k2[3]) + k3[3])
            if noise is not None:               # additive SDE increment (dynamics/noise.py)
                w = noise[i]
                y0, y1, y2, y3 = y0 + w[0], y1 + w[1], y2 + w[2], y3 + w[3]
            if mult is not None:                # multiplicative noise (dynamics/noise.py)
                dw = dws[i]
                a0, a1, a2, a3 = g(y0, y1, y2, y3, 0.0)
                b0, b1, b2, b3 = g(y0 + a0 * dw, y1 + a1 * dw, y2 + a2 * dw, y3 + a3 * dw, 0.0)
                hd = 0.5 * dw
                y0, y1 = y0 + hd * (a0 + b0), y1 + hd * (a1 + b1)
                y2, y3 = y2 + hd * (a2 + b2), y3 + hd * (a3 + b3)
            # rim maximum r = |A| + |B| (major semi-axis) >= 1: contact (also NaN)
            if not (math.hypot(y0 + y3, y2 - y1) + math.hypot(y0 - y3, y2 + y1) < 2.0):
                at_gap = True
                if all(math.isfinite(v) for v in (y0, y1, y2, y3)):
                    x0, x1, x2, x3 = y0, y1, y2, y3     # the first state at the gap
                else:       # not finite: refine this sub-step (see _refined_substep)
                    (x0, x1, x2, x3), at_gap = self._refined_substep((x0, x1, x2, x3), h,
                                                                     r0, slope)
                    self._rho_key = None
                if not at_gap:
                    continue
                self._x = (x0, x1, x2, x3)
                self._xa[:] = self._x
                self.time += (i + 1) * h
                self.status = "contact"
                self.substeps += i + 1
                return self.status
            x0, x1, x2, x3 = y0, y1, y2, y3
        self._x = (x0, x1, x2, x3)
        self._xa[:] = self._x
        self.time += dt
        self.substeps += count
        if skipped > 0.0:
            self.overruns += 1
            self.skipped_time += skipped
            return "overrun"
        return self.status

    def _kernel_step(self, dt: float, rate: float, r_end: float,
                     max_substeps: int | None) -> str:
        """:meth:`step` by the kernel: plan (numba), the normals drawn here with numpy as the
        reference draws them, the sub-steps (numba)."""
        counters = self._counters
        if counters[4] == 1.0 or dt == 0.0:
            counters[0] += dt
            return self.status
        coef = self._flow.packed()
        count, h, skipped = _kernel.plan_step(self._xa, self._cache, coef, self.max_step, dt,
                                              rate, r_end,
                                              -1 if max_substeps is None else int(max_substeps),
                                              self._control_rho)
        if count < 0:
            raise NonFiniteInputError(f"the slow flow's stiffness is not finite at {self._x}")
        diff, mult = self._diffusion, self._mult
        if diff is None:
            diff_t, z = _NO_DIFFUSION, _NO_NORMALS
        else:
            diff_t, z = self._diffusion_t, self._noise_rng.standard_normal((count, 4))
        if mult is None:
            gcoef, dws = _NO_FIELD, _NO_FIELD
        else:
            gcoef, dws = mult[3].packed(), mult[1] * math.sqrt(h) * mult[2].standard_normal(count)
        if self._control is None:
            code = _kernel.run_substeps(self._xa, self._cache, counters, coef, gcoef, count, h,
                                        skipped, dt, rate, r_end, diff_t, z, dws)
        else:           # the whole-angle loops (kernel.run_controlled_substeps)
            code = _kernel.run_controlled_substeps(self._xa, self._la, self._cache, counters,
                                                   coef, self._law_packed, gcoef, count, h,
                                                   skipped, dt, rate, r_end, diff_t, z, dws)
        xa = self._xa
        self._x = (float(xa[0]), float(xa[1]), float(xa[2]), float(xa[3]))
        return ("ok", "contact", "overrun")[code]

    def _step_controlled(self, dt: float, rate: float, slope: float, count: int, h: float,
                         skipped: float) -> str:
        """:meth:`step` with the whole-angle loops: RK4 on the 4 + ``control.LOOP_STATES``
        components (slow state and loop states) of :func:`~mrig_sim.dynamics.control.controlled_rhs`; the additive and
        multiplicative noise act on the slow state as in the open loop.  A non-finite
        sub-step (outside RK4's stability region) freezes the last finite state as
        ``contact``."""
        sub = self._csub
        noise = self._noise_increments(count, h)
        mult = self._mult
        if mult is not None:
            g = mult[0]
            dws = (mult[1] * math.sqrt(h) * mult[2].standard_normal(count)).tolist()
        x0, x1, x2, x3 = self._x
        c = self._loop
        for i in range(count):
            y0, y1, y2, y3, *z = sub(x0, x1, x2, x3, *c, rate + slope * (i * h), slope, h)
            if noise is not None:
                w = noise[i]
                y0, y1, y2, y3 = y0 + w[0], y1 + w[1], y2 + w[2], y3 + w[3]
            if mult is not None:
                dw = dws[i]
                y = (y0, y1, y2, y3)
                a = g(*y, 0.0)
                b = g(*(y[j] + a[j] * dw for j in range(4)), 0.0)
                y0, y1, y2, y3 = (y[j] + 0.5 * dw * (a[j] + b[j]) for j in range(4))
            # one test for all (a sum of finite floats that is not finite: inf/nan inside)
            finite = math.isfinite(y0 + y1 + y2 + y3 + sum(z))
            if not finite or not (math.hypot(y0 + y3, y2 - y1)
                                  + math.hypot(y0 - y3, y2 + y1) < 2.0):
                if finite:
                    x0, x1, x2, x3 = y0, y1, y2, y3
                    c = tuple(z)
                self._x, self._loop = (x0, x1, x2, x3), c
                self.time += (i + 1) * h
                self.status = "contact"
                self.substeps += i + 1
                return self.status
            x0, x1, x2, x3 = y0, y1, y2, y3
            c = tuple(z)
        self._x, self._loop = (x0, x1, x2, x3), c
        self.time += dt
        self.substeps += count
        if skipped > 0.0:
            self.overruns += 1
            self.skipped_time += skipped
            return "overrun"
        return self.status

    def _refined_substep(self, x: tuple[float, float, float, float], h: float, r0: float,
                         slope: float) -> tuple[tuple[float, float, float, float], bool]:
        """Redo one sub-step of length ``h`` from ``x`` in 2, 4, 8, ... RK4 pieces after it
        gave a non-finite state (RK4 outside its stability region, or a stage beyond the
        gap where the exact electrostatic force is undefined).  Returns (state, at_gap):
        the end state with at_gap False, or the first (finite) piece end at the gap (or
        the last finite one, when 2^20 pieces still fail) with at_gap True."""
        f = self._rhs
        for level in range(1, 21):
            pieces = 2 ** level
            hp = h / pieces
            y = x
            ok = True
            for k in range(pieces):
                ra = r0 + slope * k * hp
                rm, rb = ra + slope * 0.5 * hp, ra + slope * hp
                x0, x1, x2, x3 = y
                k0 = f(x0, x1, x2, x3, ra)
                hh = 0.5 * hp
                k1 = f(x0 + hh * k0[0], x1 + hh * k0[1], x2 + hh * k0[2], x3 + hh * k0[3], rm)
                k2 = f(x0 + hh * k1[0], x1 + hh * k1[1], x2 + hh * k1[2], x3 + hh * k1[3], rm)
                k3 = f(x0 + hp * k2[0], x1 + hp * k2[1], x2 + hp * k2[2], x3 + hp * k2[3],
                       rb)
                z = tuple(y[j] + hp / 6.0 * (k0[j] + 2.0 * (k1[j] + k2[j]) + k3[j])
                          for j in range(4))
                if not all(math.isfinite(v) for v in z):
                    ok = False
                    break
                y = z
                if rim_amplitude(np.array(y)) >= 1.0:
                    return y, True
            if ok:
                return y, False
        return y, True

    def precession_rate(self, rate: float) -> float:
        """Instantaneous modal pattern-angle rate d theta/dt [rad/s] at the current state.

        ``theta = arg(A B) / 2`` with the circular components A, B (see
        :func:`mrig_sim.dynamics.analytic.instantaneous_precession_rate`, same formula, with
        the compiled field).  NaN when A or B is zero (no pattern).
        """
        a, m, b, n = self._x
        if self._crhs is not None:
            da, dm, db, dn = self._crhs(a, m, b, n, *self._loop, rate)[:4]
        else:
            da, dm, db, dn = self._rhs(a, m, b, n, rate)
        big_a, big_b = complex(a + n, b - m), complex(a - n, b + m)
        if big_a == 0 or big_b == 0:
            return math.nan
        return 0.5 * ((complex(da + dn, db - dm) / big_a).imag
                      + (complex(da - dn, db + dm) / big_b).imag)

    def contact_amplitude(self) -> float:
        """Rim maximum over the rim and the fast phase (major semi-axis r) [gap fraction]."""
        return rim_amplitude(np.array(self._x))
