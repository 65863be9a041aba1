"""Symbolic phi-integrals of the disk's energies for the two-mode Ritz ansatz (sympy).

Written from the deformation map; nothing from ``mrig_sim`` is used.  Ansatz (``d = 1``)::

    u = U(r) (C cos n phi + S sin n phi),   v = V(r) (C sin n phi - S cos n phi)

The deformed position ``p = (r + u) e_r + v e_phi`` has, with ``de_r/dphi = e_phi`` and
``de_phi/dphi = -e_r``, the tangent vectors (components on e_r, e_phi)::

    dp/dr   = (1 + u_r, v_r),        dp/dphi = (u_phi - v, r + u + v_phi)

so the metric is ``G = J^T J`` and the Green-Lagrange tensor in the coordinate basis is
``(G - diag(1, r^2)) / 2``; its physical components are ``E_rr = E_11``,
``E_rphi = E_12 / r``, ``E_phiphi = E_22 / r^2``.  Plane-stress energy per unit volume::

    W = e(phi) E0 / (2 (1 - nu^2)) [E_rr^2 + E_pp^2 + 2 nu E_rr E_pp + 2 (1 - nu) E_rp^2]

The phi-integral of every term (a polynomial in cos(n phi), sin(n phi), times the weight
``1``, ``cos 2 n phi`` or ``sin 2 n phi``) is done by ``sympy.integrate`` over one period of
``theta = n phi`` (the same integral over ``phi`` in [0, 2 pi] for integer n), monomial by
monomial (cached).  The result for each power ``C^i S^j`` is a sympy expression in
``U, Up, V, Vp, r, n, nu`` (``Up = dU/dr``); :func:`energy_tables` returns them lambdified.
"""

from __future__ import annotations

import functools

import sympy as sp

r, n, nu = sp.symbols("r n nu", positive=True)
U, Up, V, Vp = sp.symbols("U Up V Vp", real=True)
C, S, Cd, Sd = sp.symbols("C S Cd Sd", real=True)
cs, sn, t = sp.symbols("cs sn t", real=True)       # cos(theta), sin(theta), theta
WEIGHTS = {"ideal": sp.Integer(1), "cos": cs ** 2 - sn ** 2, "sin": 2 * cs * sn}


@functools.lru_cache(maxsize=None)
def _mean_monomial(a: int, b: int) -> sp.Expr:
    """(1 / 2 pi) int_0^{2 pi} cos^a sin^b dtheta, by sympy."""
    return sp.integrate(sp.cos(t) ** a * sp.sin(t) ** b, (t, 0, 2 * sp.pi)) / (2 * sp.pi)


ri = sp.Symbol("ri", positive=True)                  # 1 / r (keeps everything polynomial)
_FIELD_GENS = (U, Up, V, Vp, n, nu, ri)


def _phi_integral(poly: sp.Poly, k: int) -> dict:
    """int_0^{2 pi} dphi of a Poly in (q_1..q_k, cs, sn, *_FIELD_GENS), grouped by q-powers.

    Returns {exponents of q_1..q_k: coefficient expression in U, Up, V, Vp, n, nu, ri}.
    """
    out: dict = {}
    for monom, coeff in poly.terms():
        mean = _mean_monomial(monom[k], monom[k + 1])
        if mean != 0:
            rest = sp.Mul(*(g ** e for g, e in zip(_FIELD_GENS, monom[k + 2:])))
            key = monom[:k]
            out[key] = out.get(key, 0) + 2 * sp.pi * mean * coeff * rest
    return out


def _fields():
    c1 = C * cs + S * sn            # C cos + S sin
    s1 = C * sn - S * cs            # C sin - S cos
    u, u_r, u_p = U * c1, Up * c1, -n * U * s1
    v, v_r, v_p = V * s1, Vp * s1, n * V * c1
    return u, u_r, u_p, v, v_r, v_p


@functools.lru_cache(maxsize=None)
def green_lagrange() -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """(E_rr, E_pp, E_rp) physical components of the Green-Lagrange strain of the ansatz."""
    u, u_r, u_p, v, v_r, v_p = _fields()
    jac = sp.Matrix([[1 + u_r, u_p - v], [v_r, r + u + v_p]])
    metric = jac.T * jac
    e_coord = (metric - sp.diag(1, r ** 2)) / 2
    return (sp.expand(e_coord[0, 0]), sp.expand(e_coord[1, 1] / r ** 2),
            sp.expand(e_coord[0, 1] / r))


def _poly(expr: sp.Expr, qgens: tuple) -> sp.Poly:
    return sp.Poly(sp.expand(sp.expand(expr).subs(r, 1 / ri)), *qgens, cs, sn, *_FIELD_GENS)


@functools.lru_cache(maxsize=None)
def strain_energy_tables() -> dict:
    """{weight: {order: {(i, j): expr}}}: phi-integral of r W, the factor E0/(2 (1 - nu^2))
    removed, with ``ri = 1/r``.

    ``order`` 2, 3, 4 is the power of (C, S); the strain energy is then
    ``h E0 / (2 (1 - nu^2)) int_b^a expr dr`` times ``C^i S^j``.
    """
    err, epp, erp = (_poly(e, (C, S)) for e in green_lagrange())
    density = err ** 2 + epp ** 2 + 2 * nu * err * epp + 2 * (1 - nu) * erp ** 2
    by_order: dict = {k: [] for k in range(9)}
    for monom, coeff in density.terms():
        by_order[monom[0] + monom[1]].append((monom, coeff))
    assert not by_order[0] and not by_order[1]   # no energy or stress in the reference state
    out = {}
    for wname, weight in WEIGHTS.items():
        wpoly = _poly(weight, (C, S))
        out[wname] = {}
        for k in (2, 3, 4):
            part = sp.Poly.from_dict(dict(by_order[k]), *density.gens) if by_order[k] else \
                sp.Poly(0, *density.gens)
            table = _phi_integral(part * wpoly, 2)
            out[wname][k] = {key: sp.expand(val / ri) for key, val in table.items()}  # r W
    return out


@functools.lru_cache(maxsize=None)
def kinetic_tables() -> dict:
    """{weight: {"mass": {(i, j): expr}, "coriolis": {(i, j, k, l): expr}}}.

    ``mass``: phi-integral of r (u^2 + v^2) (powers of C, S): kinetic energy
    ``(h rho0 / 2) int expr dr`` with C, S replaced by their rates.
    ``coriolis``: phi-integral of r (u v_dot - v u_dot), powers of (C, S, Cd, Sd): the kinetic
    energy term ``Omega h rho0 int expr dr`` of a frame rotating at Omega about +z
    (|w_dot + Omega z x (X + w)|^2 / 2 has the cross term Omega (u v_dot - v u_dot) after the
    terms with z x X, which vanish for n >= 1, are dropped).
    """
    u, _, _, v, _, _ = _fields()
    ud = u.subs({C: Cd, S: Sd}, simultaneous=True)
    vd = v.subs({C: Cd, S: Sd}, simultaneous=True)
    out = {}
    for wname, weight in WEIGHTS.items():
        mass = _phi_integral(_poly((u ** 2 + v ** 2) * weight, (C, S)), 2)
        cor = _phi_integral(_poly((u * vd - v * ud) * weight, (C, S, Cd, Sd)), 4)
        out[wname] = {"mass": {k: sp.expand(val / ri) for k, val in mass.items()},
                      "coriolis": {k: sp.expand(val / ri) for k, val in cor.items()}}
    return out


@functools.lru_cache(maxsize=None)
def lambdified(expr_key: tuple) -> object:
    """Cached numpy function (U, Up, V, Vp, r, n, nu) of one table entry.

    ``expr_key`` is ("strain", weight, order, (i, j)) or ("mass" | "coriolis", weight, None,
    exponents); a missing entry is identically zero.
    """
    kind, wname, order, monom = expr_key
    if kind == "strain":
        expr = strain_energy_tables()[wname][order].get(monom, sp.Integer(0))
    else:
        expr = kinetic_tables()[wname][kind].get(monom, sp.Integer(0))
    expr = sp.sympify(expr).subs(ri, 1 / r)
    return sp.lambdify((U, Up, V, Vp, r, n, nu), expr, "numpy")


def rim_moments() -> tuple[sp.Expr, sp.Expr]:
    """int_0^{2 pi} x^2 dphi and int x^4 dphi for x = C cos n phi + S sin n phi (electrodes)."""
    x = C * cs + S * sn
    m2 = _phi_integral(_poly(x ** 2, (C, S)), 2)
    m4 = _phi_integral(_poly(x ** 4, (C, S)), 2)
    to_expr = lambda tab: sp.expand(sum(v * C ** i * S ** j for (i, j), v in tab.items()))  # noqa: E731
    return to_expr(m2), to_expr(m4)
