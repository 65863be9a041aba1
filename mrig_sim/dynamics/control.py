"""Whole-angle control loops: amplitude (pump-depth) and quadrature (2n-harmonic DC) control.

Physics and derivation: docs/model.md section 17.  Two actuators the four electrode groups can
really produce (the 24-electrode layout has no n-th rim harmonic, so no direct force on the
mode pair exists; every electrode force is a stiffness, static or pumped):

* **amplitude loop** -- every group's meander coefficient ``c_g = 2 V_g dW_g + dW_g^2`` is
  shifted by the same ``u_A c_bar`` at constant mean ``V_g^2``: the uniform pumped part of
  ``V^2(phi, t)`` is scaled by ``1 + u_A`` (``u_A`` dimensionless);
* **quadrature loop** -- antisymmetric DC pairs ``dP0 = (d_c, d_s, -d_c, -d_s)`` [V^2] give the
  2n rim harmonic ``v_c cos 2n phi + v_s sin 2n phi`` (``v = 2 A_1 d``), placed at 45 deg (modal)
  to the pattern: ``(v_c, v_s) = u_Q (-sin 2 theta, cos 2 theta)`` couples the pattern axis to
  the orthogonal axis in phase with the displacement, which is what creates quadrature.

Both forces are ``-e dV^2 grad Phi`` of the co-energy, kept to fourth order in ``q`` (the
quartic co-energy of docs/model.md 3.3/3.8) and averaged exactly over the fast phase by the
same machinery as the rest of the slow flow (:func:`actuator_fields`: linear 4x4 plus cubic
4x20 per actuator).

Loop states (extra state components) ``c = (r_f, q_f, u_A, u_Q, z_0, z_c, z_s)``: the
demodulator's first-order low-pass of the major semi-axis r and of the quadrature q (bandwidth
``control.filter_bandwidth``), the two integrators (pure integral control, with
conditional-integration anti-windup at the saturation limits), and the damping identification
(``control.damping_compensation``, docs/model.md 17.8): an LMS fit
``u_req(theta) ~ z_0 + z_c cos 2 theta + z_s sin 2 theta`` of the pump command the amplitude
loop needs, whose 2-theta part is the damping anisotropy; its drift is cancelled by a pumped
2n-harmonic coupling (meander coefficients ``c_g + (e_c, e_s, -e_c, -e_s)``) placed at 45 deg
(modal) to the pattern.  The identification states stay constant with compensation off.

:func:`control_derivatives` is the whole control law as one pure numba function of float
arrays (the slow state and the :data:`LOOP_STATES` loop states as one array, so the compiled
kernel, the stepper and the batch runs carry ``4 + LOOP_STATES`` components without naming
them);
the compiled kernel calls it in :func:`mrig_sim.dynamics.terms.controlled_flow_rhs`, the
pure-Python reference stepper in :func:`controlled_rhs`, design and validation code through
the tuple form :func:`control_rhs`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numba import njit

from .slow_flow import MONOMIALS, SlowFlow
from .system import ModalSystem

#: layout of the packed parameter array of :func:`control_derivatives` (before the fields)
P_SETPOINT, P_KA, P_KQ, P_WF, P_UA_LO, P_UA_HI, P_UQ_MAX, P_AMP_ON, P_QUAD_ON = range(9)
P_FIELDS = 9
FIELD_SIZE = 16 + 4 * len(MONOMIALS)          # linear 4x4 + cubic 4x20 per actuator
#: fields (pump, DC cos, DC sin, pumped cos, pumped sin), then the compensation scalars
P_DC_ON = P_FIELDS + 5 * FIELD_SIZE           # damping compensation switch (0/1)
P_ID_RATE = P_DC_ON + 1                       # identification rate gamma [1/s]
P_GA_INV = P_DC_ON + 2                        # 1/G_A0: r error -> required pump command
P_DC_GAIN = P_DC_ON + 3                       # u_D per unit identified 2-theta amplitude
P_UD_MAX = P_DC_ON + 4                        # |u_D| limit [1]
P_ID_GATE = P_DC_ON + 5                       # identify only while |r_f - r_set| < this
P_QFF = P_DC_ON + 6                           # quadrature feed-forward per unit u_D [V^2]
PACKED_SIZE = P_DC_ON + 7
#: the identification adapts only while the filtered amplitude is within this fraction of the
#: set-point (the start-up transient of u_A is no damping signature)
IDENTIFICATION_GATE = 1e-3
#: number of loop states (r_f, q_f, u_A, u_Q, z_0, z_c, z_s): the one count of the loops'
#: state that the compiled kernel (terms.CONTROLLED_STATES), the stepper and the batch runs use
LOOP_STATES = 7


@njit(cache=True)
def control_derivatives(y, p, out):
    """The control law: added slow-flow derivatives and loop-state derivatives [1/s].

    ``y`` (4 + LOOP_STATES,): the slow state x = (a, m, b, n), then the loop states (r_f,
    q_f, u_A, u_Q, z_0, z_c, z_s): filtered major semi-axis and quadrature [gap fraction],
    pump command [1], quadrature command [V^2], the damping identification's fit of the
    required pump command [1]; ``p`` the packed array of :meth:`ControlLaw.packed`.  Writes
    the loop states' derivatives into ``out[4:]`` (``out`` not ``y``; ``out[:4]`` untouched)
    and returns the actuators' (dx0, .., dx3).  One array, no slices: the kernel's RK4 stage
    arrays are passed as they are.
    The ONE PLACE of the law: a new loop state is a new entry of ``y``/``out`` here, in
    :data:`LOOP_STATES` and in :meth:`ControlLaw.initial_loop_state`; the kernel, the stepper
    and the batch runs carry ``4 + LOOP_STATES`` components without naming them.
    Plain arithmetic only (numba-compatible, no Python objects, no allocation).
    """
    x0, x1, x2, x3 = y[0], y[1], y[2], y[3]
    c0, c1, c2, c3, c4, c5, c6 = y[4], y[5], y[6], y[7], y[8], y[9], y[10]
    ar = 0.5 * (x0 + x3)
    ai = 0.5 * (x2 - x1)
    br = 0.5 * (x0 - x3)
    bi = 0.5 * (x2 + x1)
    abs_a = math.sqrt(ar * ar + ai * ai)
    abs_b = math.sqrt(br * br + bi * bi)
    r = abs_a + abs_b
    q = abs_a - abs_b
    pr = ar * br - ai * bi          # A B: 2 theta = arg(A B)
    pi_ = ar * bi + ai * br
    nab = math.sqrt(pr * pr + pi_ * pi_)
    cos2, sin2 = 1.0, 0.0
    if nab > 0.0:
        cos2, sin2 = pr / nab, pi_ / nab
    lo, hi, qmax = p[P_UA_LO], p[P_UA_HI], p[P_UQ_MAX]
    w_a = min(max(c2, lo), hi) * p[P_AMP_ON]
    # damping identification (LMS on the required pump command) and compensation (17.8);
    # off (p[P_DC_ON] == 0): skipped, the identification states stand still (no cost)
    err = u_d = 0.0
    u_q_in = c3
    if p[P_DC_ON] != 0.0:
        u_req = min(max(c2, lo), hi) + (p[P_SETPOINT] - c0) * p[P_GA_INV]
        if abs(c0 - p[P_SETPOINT]) <= p[P_ID_GATE]:
            err = (u_req - (c4 + c5 * cos2 + c6 * sin2)) * p[P_ID_RATE]
        udm = p[P_UD_MAX]
        u_d = min(max(p[P_DC_GAIN] * (c5 * sin2 - c6 * cos2), -udm), udm)
        # the feed-forward that cancels the compensation's own quadrature drive
        u_q_in = c3 + p[P_QFF] * u_d
    y_c, y_s = -u_d * sin2, u_d * cos2
    u_q = min(max(u_q_in, -qmax), qmax) * p[P_QUAD_ON]
    w_c, w_s = -u_q * sin2, u_q * cos2
    bpc, bps = P_FIELDS + 3 * FIELD_SIZE, P_FIELDS + 4 * FIELD_SIZE
    mono = (x0*x0*x0, x0*x0*x1, x0*x0*x2, x0*x0*x3, x0*x1*x1, x0*x1*x2, x0*x1*x3, x0*x2*x2,
                x0*x2*x3, x0*x3*x3, x1*x1*x1, x1*x1*x2, x1*x1*x3, x1*x2*x2, x1*x2*x3,
                x1*x3*x3, x2*x2*x2, x2*x2*x3, x2*x3*x3, x3*x3*x3)
    ba, bc, bs = P_FIELDS, P_FIELDS + FIELD_SIZE, P_FIELDS + 2 * FIELD_SIZE
    d0 = d1 = d2 = d3 = 0.0
    if w_a != 0.0 or u_q != 0.0:
        for i in range(4):
            ra, rc, rs = ba + 4 * i, bc + 4 * i, bs + 4 * i
            acc = ((w_a * p[ra] + w_c * p[rc] + w_s * p[rs]) * x0
                   + (w_a * p[ra + 1] + w_c * p[rc + 1] + w_s * p[rs + 1]) * x1
                   + (w_a * p[ra + 2] + w_c * p[rc + 2] + w_s * p[rs + 2]) * x2
                   + (w_a * p[ra + 3] + w_c * p[rc + 3] + w_s * p[rs + 3]) * x3)
            ca, cc, cs = ba + 16 + 20 * i, bc + 16 + 20 * i, bs + 16 + 20 * i
            for k in range(20):
                acc += (w_a * p[ca + k] + w_c * p[cc + k] + w_s * p[cs + k]) * mono[k]
            if i == 0:
                d0 = acc
            elif i == 1:
                d1 = acc
            elif i == 2:
                d2 = acc
            else:
                d3 = acc
    if u_d != 0.0:                      # the compensation's pumped coupling (17.8)
        for i in range(4):
            rpc, rps = bpc + 4 * i, bps + 4 * i
            acc = ((y_c * p[rpc] + y_s * p[rps]) * x0 + (y_c * p[rpc + 1] + y_s * p[rps + 1]) * x1
                   + (y_c * p[rpc + 2] + y_s * p[rps + 2]) * x2
                   + (y_c * p[rpc + 3] + y_s * p[rps + 3]) * x3)
            cpc, cps = bpc + 16 + 20 * i, bps + 16 + 20 * i
            for k in range(20):
                acc += (y_c * p[cpc + k] + y_s * p[cps + k]) * mono[k]
            if i == 0:
                d0 += acc
            elif i == 1:
                d1 += acc
            elif i == 2:
                d2 += acc
            else:
                d3 += acc
    wf = p[P_WF]
    d_a = p[P_KA] * (p[P_SETPOINT] - c0) * p[P_AMP_ON]
    if (c2 >= hi and d_a > 0.0) or (c2 <= lo and d_a < 0.0):
        d_a = 0.0                       # anti-windup: hold the integrator at the limit
    d_q = -p[P_KQ] * c1 * p[P_QUAD_ON]
    if (c3 >= qmax and d_q > 0.0) or (c3 <= -qmax and d_q < 0.0):
        d_q = 0.0
    out[4], out[5], out[6], out[7] = wf * (r - c0), wf * (q - c1), d_a, d_q
    out[8], out[9], out[10] = err, 2.0 * err * cos2, 2.0 * err * sin2
    return d0, d1, d2, d3


def control_rhs(*args) -> tuple[float, ...]:
    """``(x0..x3, c_0..c_{LOOP_STATES-1}, p) -> (dx0..dx3, dc_0..)`` [1/s]: the control law of
    :func:`control_derivatives` as a tuple of floats (design, validation and the full fast
    ODE; the integrators call :func:`control_derivatives` itself)."""
    y = np.array(args[:-1], dtype=float)
    if y.shape != (4 + LOOP_STATES,):
        raise ValueError(f"control_rhs: 4 + {LOOP_STATES} states expected, got {y.size}")
    out = np.empty(4 + LOOP_STATES)
    d = control_derivatives(y, args[-1], out)
    return tuple(d) + tuple(out[4:].tolist())




def controlled_substep(flow_rhs, law: ControlLaw):
    """``(x0..x3, c_0.., r0, slope, h) -> 4 + LOOP_STATES new components``: one classical RK4
    sub-step of length h [s] of :func:`controlled_rhs` (base rate r0 + slope t over it), in
    Python floats (the reference path; the stepper adds noise and checks contact after it, as
    in the open loop)."""
    f = controlled_rhs(flow_rhs, law)

    def sub(*args):
        y, (r0, slope, h) = args[:-3], args[-3:]
        hh = 0.5 * h
        rm = r0 + slope * hh
        k0 = f(*y, r0)
        k1 = f(*[v + hh * k for v, k in zip(y, k0)], rm)
        k2 = f(*[v + hh * k for v, k in zip(y, k1)], rm)
        k3 = f(*[v + h * k for v, k in zip(y, k2)], r0 + slope * h)
        s = h / 6.0
        return tuple(v + s * (a + 2.0 * (b + c) + d) for v, a, b, c, d in zip(
            y, k0, k1, k2, k3))

    return sub


def controlled_rhs(flow_rhs, law: ControlLaw):
    """``(x0..x3, c_0.., rate) -> 4 + LOOP_STATES derivatives`` [1/s]: the slow flow
    ``flow_rhs`` (the stepper's field: compiled polynomial or the exact kernel) plus
    :func:`control_derivatives`, summed as the kernel's
    :func:`~mrig_sim.dynamics.terms.controlled_flow_rhs` sums them.  The one place where the
    reference stepper calls the control law."""
    packed = law.packed
    ctrl = control_derivatives
    y, out = np.empty(4 + LOOP_STATES), np.empty(4 + LOOP_STATES)

    def rhs(*args):
        x0, x1, x2, x3 = args[:4]
        y[:] = args[:-1]
        d0, d1, d2, d3 = flow_rhs(x0, x1, x2, x3, args[-1])
        e0, e1, e2, e3 = ctrl(y, packed, out)
        return (d0 + e0, d1 + e1, d2 + e2, d3 + e3, *out[4:].tolist())

    return rhs


# -- actuator fields -------------------------------------------------------------------------
def _quartic(system: ModalSystem) -> ModalSystem:
    return replace(system, electrostatics_model="quartic")


def actuator_fields(system: ModalSystem) -> tuple[SlowFlow, SlowFlow, SlowFlow]:
    """Averaged fields of the three actuator inputs (quartic co-energy), as SlowFlows whose
    ``linear`` / ``cubic`` are d(dx/dt)/du [1/s per unit input]: pump scale u_A [1], and the
    2n rim harmonic's DC cos / sin amplitudes v_c, v_s [V^2] (docs/model.md 17.1).

    Each is the difference of two re-averaged quartic flows, exact because the flow is linear
    in the V^2 harmonics."""
    from mrig_sim.resonator.electrostatics import ElectrodeChannel  # noqa: PLC0415

    base = _quartic(system)
    p0, p1, p2 = system.voltage_squared
    pumped = replace(base, voltage_squared=(p0, 2.0 * p1, 2.0 * p2),
                     meander_harmonics=tuple(2.0 * v for v in system.meander_harmonics))
    cos_ch = replace(base, channels=tuple(base.channels) + (
        ElectrodeChannel(2, False, (1.0, 0.0, 0.0)),))
    sin_ch = replace(base, channels=tuple(base.channels) + (
        ElectrodeChannel(2, True, (1.0, 0.0, 0.0)),))
    f0 = SlowFlow.from_system(base)
    out = []
    for other in (pumped, cos_ch, sin_ch):
        f1 = SlowFlow.from_system(other)
        out.append(replace(f0, linear=f1.linear - f0.linear,
                           coriolis=np.zeros((4, 4)), cubic=f1.cubic - f0.cubic))
    return out[0], out[1], out[2]


def compensation_fields(system: ModalSystem) -> tuple[SlowFlow, SlowFlow]:
    """Averaged fields of the pumped 2n rim harmonic (cos, sin) whose time profile is the
    uniform pumped part V^2(t) - P0 [1/s per unit input: fraction of the uniform pumped part]:
    the damping compensation's actuator (docs/model.md 17.8; quartic co-energy)."""
    from mrig_sim.resonator.electrostatics import ElectrodeChannel  # noqa: PLC0415

    base = _quartic(system)
    _, p1, p2 = system.voltage_squared
    f0 = SlowFlow.from_system(base)
    out = []
    for sine in (False, True):
        ch = ElectrodeChannel(2, sine, (0.0, p1, p2), tuple(system.meander_harmonics))
        f1 = SlowFlow.from_system(replace(base, channels=tuple(base.channels) + (ch,)))
        out.append(replace(f0, linear=f1.linear - f0.linear,
                           coriolis=np.zeros((4, 4)), cubic=f1.cubic - f0.cubic))
    return out[0], out[1]


def full_control_force(system: ModalSystem, c: float, s: float, psi: float, u_a: float,
                       v_c: float, v_s: float, y_c: float = 0.0,
                       y_s: float = 0.0) -> tuple[float, float]:
    """The actuators' modal force (left-hand side of M q'' + ... , tau time) at q = (C, S):
    ``-e [u_A dV^2(psi) (E2 q + grad P_e) + v_c grad Phi_2c + v_s grad Phi_2s]`` (quartic
    co-energy), for the fast modal ODE (validation, ``--model full``)."""
    from .system import cubic_force_tensor  # noqa: PLC0415

    q = np.array([c, s])
    e = system.electrostatic
    dv2 = float(system.voltage_squared_at(psi)) - system.voltage_squared[0]
    cub = np.einsum("ijkl,j,k,l->i", system.electrostatic_cubic, q, q, q)
    force = u_a * dv2 * (system.electrostatic_quadratic @ q + cub)
    from mrig_sim.resonator.electrostatics import ElectrodeChannel  # noqa: PLC0415

    cos_ch = ElectrodeChannel(2, False, (1.0, 0.0, 0.0))
    sin_ch = ElectrodeChannel(2, True, (1.0, 0.0, 0.0))
    hc, hs = cos_ch.hessian, sin_ch.hessian
    tc, ts = cubic_force_tensor(cos_ch.quartic), cubic_force_tensor(sin_ch.quartic)
    force = force + v_c * (hc @ q + np.einsum("ijkl,j,k,l->i", tc, q, q, q))
    force = force + v_s * (hs @ q + np.einsum("ijkl,j,k,l->i", ts, q, q, q))
    if y_c != 0.0 or y_s != 0.0:    # damping compensation: pumped 2n harmonic (17.8)
        force = force + dv2 * (y_c * (hc @ q + np.einsum("ijkl,j,k,l->i", tc, q, q, q))
                               + y_s * (hs @ q + np.einsum("ijkl,j,k,l->i", ts, q, q, q)))
    return -e * float(force[0]), -e * float(force[1])


#: share of the mean meander coefficient c_bar reserved for the damping compensation's group
#: meander differences (taken off both ends of the pump command's range)
COMPENSATION_SHARE = 0.25


# -- the configured law ----------------------------------------------------------------------
def electrode_harmonic_weight(coverage: float) -> float:
    """A_1 = 2 sin(pi c / 4) / (pi c): weight of a group's V^2 in the 2n rim harmonic (n = 3,
    docs/model.md 3.8)."""
    return 2.0 * math.sin(math.pi * coverage / 4.0) / (math.pi * coverage)


@dataclass(frozen=True)
class ControlLaw:
    """One configuration of the whole-angle loops (build with :func:`build_control`).

    Attributes:
        setpoint: amplitude set-point r_set [gap fraction].
        amplitude_gain, quadrature_gain: loop integral rates k_A, k_Q [1/s] (the closed-loop
            rates at low gain; docs/model.md 17.3).
        filter_rate: demodulator low-pass corner omega_f [1/s].
        amplitude_dc_gain, quadrature_dc_gain: G_A0 = d r / d u_A [1], G_Q0 = d q / d u_Q
            [1/V^2] of the open plant at the operating point (from the parameters).
        quadrature_rate: open-plant quadrature relaxation rate lambda_q [1/s] (< 0).
        pump_limits: (lo, hi) of u_A; quadrature_limit: max |u_Q| [V^2] (voltage range).
        operating_point: x* = r_set (cos beta, sin beta, 0, 0) and u_A* of the ideal disk.
        fields: (pump, cos, sin) actuator fields (SlowFlow, quartic co-energy).
        group_dc, group_meander, group_mean_v2: per group W_g + t_g [V], c_g [V^2], P0_g [V^2].
        harmonic_weight: A_1; voltage_max: top of the voltage range [V].
        amplitude_on, quadrature_on: loop switches.
        compensation: None, or the damping compensation (docs/model.md 17.8):
            (fields (pumped cos, pumped sin), identification rate gamma [1/s], 1/G_A0,
            compensation gain (u_D per unit identified 2-theta amplitude), |u_D| limit,
            G_d = du_A*/d(damping fraction), quadrature feed-forward [V^2 per unit u_D]).
    """

    setpoint: float
    amplitude_gain: float
    quadrature_gain: float
    filter_rate: float
    amplitude_dc_gain: float
    quadrature_dc_gain: float
    quadrature_rate: float
    pump_limits: tuple[float, float]
    quadrature_limit: float
    operating_point: np.ndarray
    operating_pump: float
    fields: tuple[SlowFlow, SlowFlow, SlowFlow]
    group_dc: tuple[float, ...]
    group_meander: tuple[float, ...]
    group_mean_v2: tuple[float, ...]
    harmonic_weight: float
    voltage_max: float
    amplitude_on: bool = True
    quadrature_on: bool = True
    compensation: tuple | None = None

    @property
    def packed(self) -> np.ndarray:
        """The float array ``p`` of :func:`control_derivatives` (cached)."""
        if "_packed" not in self.__dict__:
            p = np.zeros(PACKED_SIZE)
            p[P_SETPOINT] = self.setpoint
            p[P_KA] = self.amplitude_gain / self.amplitude_dc_gain
            p[P_KQ] = self.quadrature_gain / self.quadrature_dc_gain
            p[P_WF] = self.filter_rate
            p[P_UA_LO], p[P_UA_HI] = self.pump_limits
            p[P_UQ_MAX] = self.quadrature_limit
            p[P_AMP_ON] = 1.0 if self.amplitude_on else 0.0
            p[P_QUAD_ON] = 1.0 if self.quadrature_on else 0.0
            for j, f in enumerate(self.fields):
                base = P_FIELDS + j * FIELD_SIZE
                p[base:base + 16] = f.linear.reshape(16)
                p[base + 16:base + FIELD_SIZE] = f.cubic.reshape(4 * len(MONOMIALS))
            if self.compensation is not None:
                fields, gamma, ga_inv, gain, u_max = self.compensation[:5]
                for j, f in enumerate(fields):
                    base = P_FIELDS + (3 + j) * FIELD_SIZE
                    p[base:base + 16] = f.linear.reshape(16)
                    p[base + 16:base + FIELD_SIZE] = f.cubic.reshape(4 * len(MONOMIALS))
                p[P_DC_ON], p[P_ID_RATE], p[P_GA_INV] = 1.0, gamma, ga_inv
                p[P_DC_GAIN], p[P_UD_MAX] = gain, u_max
                p[P_ID_GATE] = IDENTIFICATION_GATE * self.setpoint
                p[P_QFF] = self.compensation[6]
            object.__setattr__(self, "_packed", p)
        return self.__dict__["_packed"]

    def with_gains(self, amplitude_gain: float | None = None,
                   quadrature_gain: float | None = None) -> ControlLaw:
        """The same law with other gains [1/s]."""
        return replace(self, amplitude_gain=self.amplitude_gain if amplitude_gain is None
                       else float(amplitude_gain), quadrature_gain=self.quadrature_gain
                       if quadrature_gain is None else float(quadrature_gain))

    def spectral_radius(self, flow: SlowFlow) -> float:
        """1.25 x the largest |eigenvalue| [1/s] of the closed-loop Jacobian of ``flow`` plus
        the loops at the operating point (the sub-step rule's rho for the loop states; the
        2-norm would depend on the units of the commands)."""
        from .control_design import closed_loop_jacobian  # noqa: PLC0415

        return 1.25 * float(np.max(np.abs(np.linalg.eigvals(closed_loop_jacobian(flow,
                                                                                  self)))))

    def initial_loop_state(self, x: np.ndarray) -> np.ndarray:
        """(r_f, q_f, u_A, u_Q, z_0, z_c, z_s) at power-on: the filters at the current r, q,
        the pump command at the predicted operating value u_A* (feed-forward), the quadrature
        command 0, the damping identification at (u_A*, 0, 0) (no anisotropy known)."""
        from .orbital import orbital_elements  # noqa: PLC0415

        el = orbital_elements(np.asarray(x, dtype=float))
        return np.array([el.major, el.quadrature, self.operating_pump, 0.0,
                         self.operating_pump, 0.0, 0.0])

    def compensation_command(self, x: np.ndarray, loop: np.ndarray) -> float:
        """Damping-compensation command u_D [fraction of the uniform pumped part] after
        saturation (0 without compensation); its pumped 2n harmonic sits at
        (-sin 2 theta, cos 2 theta) u_D (docs/model.md 17.8)."""
        if self.compensation is None:
            return 0.0
        from .orbital import orbital_elements  # noqa: PLC0415

        two_theta = 2.0 * orbital_elements(np.asarray(x, dtype=float)).wrapped_angle
        gain, u_max = self.compensation[3], self.compensation[4]
        u_d = gain * (float(loop[5]) * math.sin(two_theta)
                      - float(loop[6]) * math.cos(two_theta))
        return min(max(u_d, -u_max), u_max)

    def identified_damping(self, loop: np.ndarray) -> tuple[float, float]:
        """(delta, modal axis 2 n phi_d / 2 [rad]) of the damping mismatch identified so far
        (docs/model.md 17.8; nan without compensation)."""
        if self.compensation is None:
            return math.nan, math.nan
        g_d = self.compensation[5] if len(self.compensation) > 5 else math.nan
        zc, zs = float(loop[5]), float(loop[6])
        return 2.0 * math.hypot(zc, zs) / abs(g_d), 0.5 * math.atan2(zs * g_d, zc * g_d)

    def commands(self, loop: np.ndarray, x: np.ndarray | None = None) -> tuple[float, float]:
        """Actuator commands (u_A [1], u_Q [V^2]) after saturation (with the damping
        compensation's quadrature feed-forward when the slow state ``x`` is given)."""
        lo, hi = self.pump_limits
        u_a = min(max(float(loop[2]), lo), hi) if self.amplitude_on else 0.0
        qm = self.quadrature_limit
        u_q = float(loop[3])
        if self.compensation is not None and x is not None:
            u_q += self.compensation[6] * self.compensation_command(x, loop)
        u_q = min(max(u_q, -qm), qm) if self.quadrature_on else 0.0
        return u_a, u_q

    def saturated(self, loop: np.ndarray) -> list[str]:
        """Names of the loops at a saturation limit (empty: none)."""
        out = []
        lo, hi = self.pump_limits
        if self.amplitude_on and not lo < float(loop[2]) < hi:
            out.append("amplitude")
        if self.quadrature_on and not abs(float(loop[3])) < self.quadrature_limit:
            out.append("quadrature")
        if self.compensation is not None and len(loop) > 6:
            gain, u_max = self.compensation[3], self.compensation[4]
            if abs(gain) * math.hypot(float(loop[5]), float(loop[6])) >= u_max:
                out.append("damping compensation")
        return out

    def group_voltages(self, x: np.ndarray, loop: np.ndarray) -> tuple[list[float],
                                                                        list[float]]:
        """(DC voltage W_g [V], meander amplitude dW_g [V]) of the four groups that realise
        the current commands: V_g^2(t) = W_g^2 + c_g' M(t), mean P0_g' = W_g^2 + c_g'/2."""
        from .orbital import orbital_elements  # noqa: PLC0415

        u_a, u_q = self.commands(loop, x)
        two_theta = 2.0 * orbital_elements(np.asarray(x, dtype=float)).wrapped_angle
        d_c = -u_q * math.sin(two_theta) / (2.0 * self.harmonic_weight)
        d_s = u_q * math.cos(two_theta) / (2.0 * self.harmonic_weight)
        c_bar = float(np.mean(self.group_meander))
        u_d = self.compensation_command(x, loop) if len(loop) > 6 else 0.0
        e_c = -u_d * math.sin(two_theta) * c_bar / (2.0 * self.harmonic_weight)
        e_s = u_d * math.cos(two_theta) * c_bar / (2.0 * self.harmonic_weight)
        dc, ac = [], []
        for g, (p0, cg) in enumerate(zip(self.group_mean_v2, self.group_meander)):
            p0n = p0 + (d_c, d_s, -d_c, -d_s)[g]
            cn = cg + u_a * c_bar + (e_c, e_s, -e_c, -e_s)[g]
            w = math.sqrt(max(p0n - 0.5 * cn, 0.0))
            dc.append(w)
            ac.append(math.sqrt(max(p0n + 0.5 * cn, 0.0)) - w)
        return dc, ac


def group_levels(dc_voltage: float, ac_voltage: float, trims, isotropic_pump: bool = False
                 ) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """Per group: DC level W + t_g [V], meander coefficient c_g = 2 V dW + dW^2 [V^2] (all
    equal to their mean with ``isotropic_pump``) and mean V^2 P0_g = V^2 + c_g / 2 [V^2]
    (exact 0/1 meander)."""
    levels = tuple(dc_voltage + float(t) for t in trims)
    meander = tuple(2.0 * v * ac_voltage + ac_voltage * ac_voltage for v in levels)
    if isotropic_pump:
        meander = (float(np.mean(meander)),) * len(levels)
    return levels, meander, tuple(v * v + 0.5 * c for v, c in zip(levels, meander))


def build_control(model, params) -> ControlLaw | None:
    """The control law of ``params`` for ``model`` (None in ``open_loop``).

    Raises :class:`~mrig_sim.params.errors.ParameterError` naming the parameter when the
    loops cannot run: mode number other than 3, no pump, a set-point no pump inside the
    voltage range reaches."""
    from mrig_sim.params.errors import ParameterError  # noqa: PLC0415

    if params["control.mode"] != "whole_angle":
        if params["control.damping_compensation"]:
            raise ParameterError("control.damping_compensation: true needs control.mode "
                                 "'whole_angle' (it acts through the amplitude loop)")
        return None
    if model.coefficients.mode_number != 3:
        raise ParameterError("control.mode: 'whole_angle' needs resonator.mode_number 3 (the "
                             "24-electrode groups make the 2n harmonic only for n = 3)")
    ex = model.config.excitation
    if ex.ac_voltage <= 0.0:
        raise ParameterError("control.mode: 'whole_angle' needs a pump "
                             "(excitation.ac_voltage > 0), got 0")
    return make_law(model.system, model.ideal_flow,
                    group_levels(ex.dc_voltage, ex.ac_voltage, ex.trim_voltages,
                                 ex.isotropic_pump),
                    model.config.electrode_coverage,
                    setpoint=float(params["control.amplitude_setpoint"]),
                    amplitude_gain=float(params["control.amplitude_gain"]),
                    quadrature_gain=float(params["control.quadrature_gain"]),
                    filter_rate=2.0 * math.pi * float(params["control.filter_bandwidth"]),
                    damping_compensation=bool(params["control.damping_compensation"]),
                    identification_rate=float(params["control.identification_rate"]))


def make_law(system: ModalSystem, ideal: SlowFlow, levels, coverage: float, *,
             setpoint: float, amplitude_gain: float, quadrature_gain: float,
             filter_rate: float, damping_compensation: bool = False,
             identification_rate: float = 1.0) -> ControlLaw:
    """The law for one modal system (``levels`` from :func:`group_levels`; ``ideal`` the slow
    flow of the same system without defects; rates in 1/s).  Saturation limits from the
    voltage range [0, 200] V: the quadrature pairs get half of the smallest group's DC V^2,
    the pump command the rest (docs/model.md 17.2)."""
    from mrig_sim.params.errors import ParameterError  # noqa: PLC0415
    from mrig_sim.params.schema import SPECS_BY_NAME  # noqa: PLC0415

    from .control_design import operating_point  # noqa: PLC0415

    dc, meander, mean_v2 = levels
    vmax = float(SPECS_BY_NAME["excitation.dc_voltage"].maximum)
    c_bar = float(np.mean(meander))
    headroom = 0.5 * min(v * v for v in dc)
    weight = electrode_harmonic_weight(coverage)
    lo = -min(meander) / c_bar
    hi = min(2.0 * (min(v * v for v in dc) - headroom) / c_bar,
             2.0 * (vmax * vmax - headroom - max(p + 0.5 * c for p, c in
                                                   zip(mean_v2, meander))) / c_bar)
    if damping_compensation:    # headroom for the pumped 2n harmonic (17.8)
        lo, hi = lo + COMPENSATION_SHARE, hi - COMPENSATION_SHARE
    fields = actuator_fields(system)
    found = operating_point(ideal, fields, setpoint, (lo, hi))
    if found is None:
        raise ParameterError(
            f"control.amplitude_setpoint: {setpoint:g} of the gap is not a pumped amplitude "
            f"that any pump command in [{lo:.3g}, {hi:.3g}] (the voltage range) holds; "
            "lower it or raise excitation.ac_voltage")
    x_star, u_star, g_a, g_q, lam_q = found
    law = ControlLaw(
        setpoint=setpoint, amplitude_gain=amplitude_gain, quadrature_gain=quadrature_gain,
        filter_rate=filter_rate, amplitude_dc_gain=g_a, quadrature_dc_gain=g_q,
        quadrature_rate=lam_q, pump_limits=(lo, hi), quadrature_limit=2.0 * weight * headroom,
        operating_point=x_star, operating_pump=u_star, fields=fields, group_dc=dc,
        group_meander=meander, group_mean_v2=mean_v2, harmonic_weight=weight,
        voltage_max=vmax)
    if not damping_compensation:
        return law
    from .control_design import compensation_design  # noqa: PLC0415

    comp = compensation_fields(system)
    g_d, k_f, g_comp, q_ff = compensation_design(ideal, law, comp)
    # u_D cancels the identified drift k_F (z_c sin 2t - z_s cos 2t): u_D = -drift / G_comp;
    # |e_g| <= COMPENSATION_SHARE c_bar per group: |u_D| <= 2 A_1 COMPENSATION_SHARE
    return replace(law, compensation=(comp, float(identification_rate), 1.0 / g_a,
                                      -k_f / g_comp, 2.0 * weight * COMPENSATION_SHARE, g_d,
                                      q_ff))


def full_controlled_rhs(system: ModalSystem, law: ControlLaw, tau: float, y,
                        rate_hat: float) -> np.ndarray:
    """d/dtau of y = (C, S, C', S', r_f, q_f, u_A, u_Q, z_0, z_c, z_s): the fast modal ODE with the actuator
    forces of the loops, the loops driven by the osculating slow state
    (a = C cos psi - C'/nu sin psi, ...) -- what a demodulator with the drive reference sees
    before its low-pass (validation, ``--model full``)."""
    c, s, dc, ds = (float(v) for v in y[:4])
    nu = system.nu
    psi = nu * tau
    cp, sp = math.cos(psi), math.sin(psi)
    x = (c * cp - dc / nu * sp, c * sp + dc / nu * cp, s * cp - ds / nu * sp,
         s * sp + ds / nu * cp)
    loop = [float(v) for v in y[4:]]
    d = control_rhs(*x, *loop, law.packed)
    u_a, u_q = law.commands(np.array(loop), np.array(x))
    ar, ai = 0.5 * (x[0] + x[3]), 0.5 * (x[2] - x[1])
    br, bi = 0.5 * (x[0] - x[3]), 0.5 * (x[2] + x[1])
    two_theta = math.atan2(ar * bi + ai * br, ar * br - ai * bi)
    u_d = law.compensation_command(np.array(x), np.array(loop))
    f_c, f_s = full_control_force(system, c, s, psi, u_a, -u_q * math.sin(two_theta),
                                  u_q * math.cos(two_theta), -u_d * math.sin(two_theta),
                                  u_d * math.cos(two_theta))
    out = np.empty(4 + LOOP_STATES)
    out[:4] = system.full_rhs(tau, y[:4], rate_hat)
    mi = system.mass_inverse
    out[2] -= mi[0, 0] * f_c + mi[0, 1] * f_s
    out[3] -= mi[1, 0] * f_c + mi[1, 1] * f_s
    out[4:] = np.array(d[4:]) / system.omega
    return out
