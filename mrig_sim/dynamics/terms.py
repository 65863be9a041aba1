"""The slow flow's right-hand side as numba term functions: ONE PLACE for new terms.

Every term of ``dx/dt`` for ``x = (a, m, b, n)`` [1/s] that the compiled kernel
(:mod:`mrig_sim.dynamics.kernel`) integrates is a ``@njit`` function of floats and a packed
coefficient vector (no Python objects, so a parameter change is new data, never a recompile):

* :func:`polynomial_rhs`: the quartic model, ``omega L0 x + Omega L1 x + omega N(x)`` (linear,
  Coriolis and cubic parts; trims enter through the coefficients), summed in exactly the order
  of the pure-Python field of :func:`mrig_sim.dynamics.stepper.compile_rhs` (same bits);
* :func:`~mrig_sim.dynamics.exact_electrostatics.exact_flow_rhs`: the exact electrostatic model
  (its polynomial part, the fast-phase mean of the exact force, the trims' rim harmonics);
* :func:`flow_rhs`: the sum the integrator calls.  A new term (e.g. the control loops'
  ``control_derivatives(...)``, a pure numba-compatible function of floats/arrays) is added
  at the marked call site in :func:`flow_rhs` with its coefficients appended to the packed
  vector (:func:`pack_flow`); nothing else in the kernel changes (docs/model.md section 8.3).
  A term with a state of its own (an integrator of a loop) extends the state the kernel
  carries in the same place: :func:`controlled_flow_rhs` (the whole-angle loops,
  :data:`CONTROLLED_STATES` = 4 + ``control.LOOP_STATES`` components as one array).

Packed vector (:func:`pack_flow`): ``[kind, body...]`` with kind 0 (quartic: lin 4x4, cor 4x4,
cub 4x20, row-major) or 1 (exact: the layout of
:func:`~mrig_sim.dynamics.exact_electrostatics.pack_coefficients`).  Coefficients below
``ZERO_TOLERANCE`` times the largest of their kind are set to exact zeros (quadrature
round-off of zeros the symmetry imposes), as in the pure-Python field.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .control import LOOP_STATES, control_derivatives
from .exact_electrostatics import exact_flow_rhs

#: relative size below which a coefficient is quadrature round-off of an exact zero
ZERO_TOLERANCE = 1e-11
#: kinds of the packed vector
QUARTIC, EXACT = 0.0, 1.0
#: the 20 cubic monomials x_i x_j x_k, i <= j <= k (order of slow_flow.MONOMIALS)
_MONO = np.array([(i, j, k) for i in range(4) for j in range(i, 4) for k in range(j, 4)],
                 dtype=np.int64)
#: central-difference step of the exact model's Jacobian (as SlowFlow.jacobian)
JACOBIAN_STEP = 1e-6
#: components of the controlled kernel's state: the slow state (a, m, b, n) and the loop states
CONTROLLED_STATES = 4 + LOOP_STATES


def cleaned(arr: np.ndarray) -> np.ndarray:
    """``arr`` with entries <= ZERO_TOLERANCE x its largest magnitude set to 0 (contiguous)."""
    out = np.array(arr, dtype=float)
    out[np.abs(out) <= ZERO_TOLERANCE * max(float(np.max(np.abs(out))), 1e-300)] = 0.0
    return np.ascontiguousarray(out)


def pack_flow(flow) -> np.ndarray:
    """The packed coefficient vector of a :class:`~mrig_sim.dynamics.slow_flow.SlowFlow`."""
    if flow.exact is not None:
        return np.ascontiguousarray(np.concatenate([[EXACT], flow.exact_coefficients()]))
    return np.ascontiguousarray(np.concatenate(
        [[QUARTIC], np.ravel(cleaned(flow.linear)), np.ravel(cleaned(flow.coriolis)),
         np.ravel(cleaned(flow.cubic))]), dtype=np.float64)


@numba.njit(cache=True, fastmath=False, inline="always")
def _polynomial_row(r: int, x0: float, x1: float, x2: float, x3: float, rate: float,
                    c: np.ndarray) -> float:
    x = (x0, x1, x2, x3)
    acc = -0.0                   # -0.0 + t == t for every t: the first term unchanged
    any_term = False
    for k in range(4):
        v = c[4 * r + k]
        if v != 0.0:
            acc = acc + v * x[k]
            any_term = True
    cs = -0.0
    any_cor = False
    for k in range(4):
        v = c[16 + 4 * r + k]
        if v != 0.0:
            cs = cs + v * x[k]
            any_cor = True
    if any_cor:
        acc = acc + rate * cs
        any_term = True
    for j in range(20):
        v = c[32 + 20 * r + j]
        if v != 0.0:
            acc = acc + v * (x[_MONO[j, 0]] * x[_MONO[j, 1]] * x[_MONO[j, 2]])
            any_term = True
    return acc if any_term else 0.0


@numba.njit(cache=True, fastmath=False)
def polynomial_rhs(x0: float, x1: float, x2: float, x3: float, rate: float,
                   c: np.ndarray) -> tuple[float, float, float, float]:
    """Quartic-model field [1/s]; ``c`` = lin (16), cor (16), cub (80).  Zero coefficients are
    skipped and the sum runs left to right as in compile_rhs (bit-identical)."""
    return (_polynomial_row(0, x0, x1, x2, x3, rate, c), _polynomial_row(1, x0, x1, x2, x3, rate, c),
            _polynomial_row(2, x0, x1, x2, x3, rate, c), _polynomial_row(3, x0, x1, x2, x3, rate, c))


@numba.njit(cache=True, fastmath=False)
def flow_rhs(x0: float, x1: float, x2: float, x3: float, rate: float,
             coef: np.ndarray) -> tuple[float, float, float, float]:
    """dx/dt [1/s] of the packed flow ``coef`` (:func:`pack_flow`) at base rate ``rate``."""
    body = coef[1:]
    if coef[0] == 0.0:
        d0, d1, d2, d3 = polynomial_rhs(x0, x1, x2, x3, rate, body)
    else:
        d0, d1, d2, d3 = exact_flow_rhs(x0, x1, x2, x3, rate, body)
    # ---- ONE PLACE for new stateless terms (docs/model.md 8.3): add e.g.
    #      c0, c1, c2, c3 = new_term(x0, x1, x2, x3, rate, <its coefficients>)
    #      d0 += c0; ...   (its coefficients appended to the packed vector by pack_flow)
    #      Terms with a state of their own go into controlled_flow_rhs below.
    return d0, d1, d2, d3


@numba.njit(cache=True, fastmath=False, inline="always")
def controlled_flow_rhs(y: np.ndarray, rate: float, coef: np.ndarray, law: np.ndarray,
                        out: np.ndarray) -> None:
    """The field [1/s] of the slow flow plus the whole-angle loops, written into ``out``:
    ``y`` = (a, m, b, n, loop states) (:data:`CONTROLLED_STATES` components; the loop states
    those of :func:`~mrig_sim.dynamics.control.control_derivatives`), ``law`` the packed
    array of :attr:`mrig_sim.dynamics.control.ControlLaw.packed`.  The one place where the
    kernel adds the loops (terms with a state of their own extend the loop states in
    ``control_derivatives`` and :data:`~mrig_sim.dynamics.control.LOOP_STATES`; nothing here
    names them): ``flow_rhs + the actuators' part`` for the slow state (the sum in the order
    of the reference's :func:`~mrig_sim.dynamics.control.controlled_rhs`, so the same bits),
    and the loop states' derivatives.  ``out`` must not be ``y``."""
    d0, d1, d2, d3 = flow_rhs(y[0], y[1], y[2], y[3], rate, coef)
    e0, e1, e2, e3 = control_derivatives(y, law, out)
    out[0], out[1], out[2], out[3] = d0 + e0, d1 + e1, d2 + e2, d3 + e3


@numba.njit(cache=True, fastmath=False)
def flow_jacobian(x: np.ndarray, rate: float, coef: np.ndarray) -> np.ndarray:
    """d(rhs)/dx (4x4) [1/s] by central differences (step 1e-6; the quartic field is cubic,
    so the difference is exact up to round-off ~1e-10 relative)."""
    jac = np.empty((4, 4))
    hk = JACOBIAN_STEP
    for k in range(4):
        xp = x.copy()
        xm = x.copy()
        xp[k] += hk
        xm[k] -= hk
        fp = flow_rhs(xp[0], xp[1], xp[2], xp[3], rate, coef)
        fm = flow_rhs(xm[0], xm[1], xm[2], xm[3], rate, coef)
        for r in range(4):
            jac[r, k] = (fp[r] - fm[r]) / (2.0 * hk)
    return jac


@numba.njit(cache=True, fastmath=False)
def stiffness(x0: float, x1: float, x2: float, x3: float, rate: float,
              coef: np.ndarray) -> float:
    """rho = 1.25 ||J||_2 [1/s] at the state (the stepper's sub-step bound).  NaN when J is not
    finite (e.g. a difference quotient across the gap): the stepper then uses max_step, as
    it did with numpy's norm of a non-finite J, and the contact check decides."""
    jac = flow_jacobian(np.array([x0, x1, x2, x3]), rate, coef)
    for r in range(4):
        for k in range(4):
            if not math.isfinite(jac[r, k]):
                return math.nan
    return 1.25 * np.linalg.norm(jac, 2)
