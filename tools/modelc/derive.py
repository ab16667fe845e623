#!/usr/bin/env python3
"""Model C's equations of motion (MODEL.md 4.2-4.6), derived with sympy, emitted as Rust.

Usage: python3 tools/modelc/derive.py [OUT]   (default OUT: replay/src/platform/generated.rs)
Then `cargo fmt --all`. tools/modelc/check.sh re-runs this and diffs against the committed file.

Conventions (exactly MODEL.md 4.2-4.5):
* Axes right-handed, x longitudinal, y transverse, z up; gravity -g Z. R_x, R_y right-hand.
* Base B: origin (0, 0, z0) in N, R_NB = R_y(phi0) R_x(psi0) (pitch first, then roll about the
  pitched x). Upper base U parallel to B. Arm A: R_BA = R_y(-gamma), gamma = gamma0 + q_a.
  Outer gimbal O: R_UO = R_y(q_o) about y_U through G; inner gimbal I: R_OI = R_x(q_i);
  gyro X float: R_IX = R_x(beta_x), inertia diag(J_o, J_i, J_s), spin -z_X;
  gyro Y float: R_IY = R_y(beta_y), inertia diag(J_i, J_o, J_s), spin +z_Y (opposite spins).
* Positions in B components from O_B: r_G = [L_a (cos g - cos g0), 0, h_0 + L_a (sin g - sin g0)],
  arm centre r_A0 + (L_a/2) x_A with r_A0 = [-L_a cos g0, 0, h_0 - d_U - L_a sin g0],
  U at r_G - c_U z_B, O at r_G - e_O z_O, I at r_G - e z_I, sensor pivot P = r_G + r_s (r_s in I).
* T = sum 1/2 m |v|^2 (A, U, O, I) + sum 1/2 w^T J w (A, O, I, X, Y; w in body axes)
      + H (w_X . (-z_X) + w_Y . z_Y);
  V = g sum m Z.r + 1/2 k_z dz^2 - F_0 dz + 1/2 k_O q_o^2 + 1/2 k_I q_i^2 + 1/2 k_d (bx^2 + by^2),
  dz = L_a (sin g - sin g0), F_0 = g (m_U + m_O + m_I + m_a/2).
* The base pose u = [z0, phi0, psi0] and its rates and accelerations are plain symbols: with
  s = [q, u] and v = [q', u'], T is a function of (s, v) and
  d/dt dT/dq'_j = sum_k d^2T/dq'_j ds_k v_k + sum_k d^2T/dq'_j dv_k a_k, a = [q'', u''].
  The Lagrange equations are written M(q, u) q'' = F(q, q', u, u', u'') + Q, with M_jk =
  d^2T/dq'_j dq'_k and F_j = dT/dq_j - dV/dq_j - sum_k d^2T/dq'_j ds_k v_k - sum_u M_ju u''_u.
  Q (4.5's generalized forces, with the per-axis options) is added in model.rs.
* What is printed is the same M, F and sensor terms in Kane's form (see "evaluation form"
  below: partial velocities and accelerations in B axes, gimbal rates from their parents'),
  asserted equal to the Lagrange terms at random points before the file is written.
* Sensor quantities, affine in q'' (evaluated after the 5x5 solve, 4.6): the specific force
  f = a_P + g Z in I axes, and w'_x, w'_y (time derivatives of w_I's I-axis components);
  each as a value at q'' = 0 plus a 5-vector of coefficients of q''.
* Energy T_2 + V (T_2: T without the H terms), outputs theta_b = asin(-Z.x_I),
  phi_b = atan2(Z.y_I, Z.z_I), z_b = Z.r_G(N) - h_0, and w_I.
Determinism: the script re-executes itself with PYTHONHASHSEED=0; the printer below is the
only one used, so the same sympy version gives byte-identical output.
"""

import os
import sys

if os.environ.get("PYTHONHASHSEED") != "0":
    os.environ["PYTHONHASHSEED"] = "0"
    os.execv(sys.executable, [sys.executable] + sys.argv)

import sympy as sp  # noqa: E402

S = sp.Symbol
# Parameters: named after the PlatformParams fields they are read from.
P = {n: S(n) for n in """l_a_m gamma0_rad h0_m d_u_m m_a_kg j_a1_kg_m2 j_a2_kg_m2 j_a3_kg_m2
m_u_kg c_u_m k_z_n_per_m m_o_kg e_o_m j_ox_kg_m2 j_oy_kg_m2 j_oz_kg_m2 k_o_n_m_per_rad m_i_kg e_m
j_ix_kg_m2 j_iy_kg_m2 j_iz_kg_m2 k_i_n_m_per_rad h_n_m_s j_i_kg_m2 j_o_kg_m2 j_s_kg_m2
k_delta_n_m_per_rad x_s_m y_s_m z_s_m g_m_per_s2""".split()}
globals().update(P)

q = sp.symbols("q_a q_o q_i beta_x beta_y")
u = sp.symbols("z0 phi0 psi0")
qd = sp.symbols("q_a_d q_o_d q_i_d beta_x_d beta_y_d")
ud = sp.symbols("z0_d phi0_d psi0_d")
qdd = sp.symbols("q_a_dd q_o_dd q_i_dd beta_x_dd beta_y_dd")
udd = sp.symbols("z0_dd phi0_dd psi0_dd")
s_all = list(q) + list(u)
v_all = list(qd) + list(ud)
a_all = list(qdd) + list(udd)
q_a, q_o, q_i, b_x, b_y = q
z0, phi0, psi0 = u


def rx(a):
    c, s = sp.cos(a), sp.sin(a)
    return sp.Matrix([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a):
    c, s = sp.cos(a), sp.sin(a)
    return sp.Matrix([[c, 0, s], [0, 1, 0], [-s, 0, c]])


ex, ey, ez = sp.Matrix([1, 0, 0]), sp.Matrix([0, 1, 0]), sp.Matrix([0, 0, 1])
gam = gamma0_rad + q_a
R_NB = ry(phi0) * rx(psi0)
R_BA = ry(-gam)
R_BO = ry(q_o)
R_OI = rx(q_i)
R_BI = R_BO * R_OI
R_NI = R_NB * R_BI

# Angular velocities in body axes.
w_B = sp.Matrix([ud[2], ud[1] * sp.cos(psi0), -ud[1] * sp.sin(psi0)])
w_A = R_BA.T * w_B - qd[0] * ey
w_O = R_BO.T * w_B + qd[1] * ey
w_I = R_OI.T * w_O + qd[2] * ex
w_X = rx(b_x).T * w_I + qd[3] * ex
w_Y = ry(b_y).T * w_I + qd[4] * ey

# Positions in B components from O_B, then in N.
r_G = sp.Matrix([l_a_m * (sp.cos(gam) - sp.cos(gamma0_rad)), 0,
                 h0_m + l_a_m * (sp.sin(gam) - sp.sin(gamma0_rad))])
r_A0 = sp.Matrix([-l_a_m * sp.cos(gamma0_rad), 0, h0_m - d_u_m - l_a_m * sp.sin(gamma0_rad)])
x_A = R_BA * ex
r_A = r_A0 + l_a_m / 2 * x_A
r_U = r_G - c_u_m * ez
r_O = r_G - e_o_m * (R_BO * ez)
r_I = r_G - e_m * (R_BI * ez)
r_P = r_G + R_BI * sp.Matrix([x_s_m, y_s_m, z_s_m])


def in_n(r):
    return sp.Matrix([0, 0, z0]) + R_NB * r


def rate(e):
    """d/dt of an expression in (s, v): sum de/ds v (the v-dependence needs a, see accel)."""
    return sum(sp.diff(e, si) * vi for si, vi in zip(s_all, v_all))


def accel(e):
    """d/dt of an expression in (s, v)."""
    return rate(e) + sum(sp.diff(e, vi) * ai for vi, ai in zip(v_all, a_all))


def vel(r):
    rn = in_n(r)
    return sp.Matrix([rate(c) for c in rn])


half = sp.Rational(1, 2)
T2 = 0
for m, r in [(m_a_kg, r_A), (m_u_kg, r_U), (m_o_kg, r_O), (m_i_kg, r_I)]:
    vv = vel(r)
    T2 += half * m * (vv.T * vv)[0]
for w, J in [
    (w_A, (j_a1_kg_m2, j_a2_kg_m2, j_a3_kg_m2)),
    (w_O, (j_ox_kg_m2, j_oy_kg_m2, j_oz_kg_m2)),
    (w_I, (j_ix_kg_m2, j_iy_kg_m2, j_iz_kg_m2)),
    (w_X, (j_o_kg_m2, j_i_kg_m2, j_s_kg_m2)),
    (w_Y, (j_i_kg_m2, j_o_kg_m2, j_s_kg_m2)),
]:
    T2 += half * sum(Jk * wk**2 for Jk, wk in zip(J, w))
T = T2 + h_n_m_s * (-w_X[2] + w_Y[2])

dz = l_a_m * (sp.sin(gam) - sp.sin(gamma0_rad))
f0 = g_m_per_s2 * (m_u_kg + m_o_kg + m_i_kg + m_a_kg / 2)
V = g_m_per_s2 * sum(m * in_n(r)[2] for m, r in
                     [(m_a_kg, r_A), (m_u_kg, r_U), (m_o_kg, r_O), (m_i_kg, r_I)])
V += (half * k_z_n_per_m * dz**2 - f0 * dz + half * k_o_n_m_per_rad * q_o**2
      + half * k_i_n_m_per_rad * q_i**2 + half * k_delta_n_m_per_rad * (b_x**2 + b_y**2))

# Lagrange equations M q'' = F (+ Q).
p_mom = [sp.diff(T, qd[j]) for j in range(5)]
M = [[sp.diff(p_mom[j], qd[k]) for k in range(5)] for j in range(5)]
F = []
for j in range(5):
    fj = sp.diff(T, q[j]) - sp.diff(V, q[j]) - rate(p_mom[j])
    fj -= sum(sp.diff(p_mom[j], ud[k]) * udd[k] for k in range(3))
    F.append(fj)

# Sensor quantities, affine in q''.
Zn = sp.Matrix([0, 0, 1])
a_P = sp.Matrix([accel(c) for c in vel(r_P)])
f_I = R_NI.T * (a_P + g_m_per_s2 * Zn)
wd = [accel(w_I[0]), accel(w_I[1])]


def affine(e):
    coef = [sp.diff(e, a) for a in qdd]
    e0 = e.subs({a: 0 for a in qdd})
    return e0, coef


sens = [affine(c) for c in list(f_I) + wd]

x_I = R_NI * ex
y_I = R_NI * ey
z_I = R_NI * ez
outputs = [sp.asin(-x_I[2]), sp.atan2(y_I[2], z_I[2]), in_n(r_G)[2] - h0_m]


# ----------------------------------------------------------------------------- evaluation form
# The same equations in the form that is evaluated (Kane's identity for the Lagrange equations
# with q' as the generalized speeds: d/dt dT/dq'_j - dT/dq_j = sum_b m_b P_bj . a_b
# + W_bj . (J_b alpha_b + w_b x (J_b w_b + h_b)), P_bj = dv_b/dq'_j, W_bj = dw_b/dq'_j), with
# every vector in B axes (dot products are frame-free) and each gimbal's w, alpha from its
# parent's: 641 binary operations in the printed `dynamics` against 1503 for the expanded
# Lagrange terms.
# check_forms() below asserts that both forms agree at random points before anything is written.
TRI = [(j, k) for j in range(5) for k in range(j, 5)]
z_B = R_NB.T * Zn
w_B_m = sp.Matrix(w_B)
alpha_B = sp.Matrix([accel(c) for c in w_B])


def child(R_pc, w_p, alpha_p, rate_, axis):
    """A body turning by `rate_` about `axis` (its own axes) relative to its parent R_pc:
    w and alpha (at q'' = 0) in its axes."""
    w_r = R_pc.T * w_p
    return w_r + rate_ * axis, R_pc.T * alpha_p + w_r.cross(rate_ * axis)


wk_A, al_A = child(R_BA, w_B_m, alpha_B, -qd[0], ey)
wk_O, al_O = child(R_BO, w_B_m, alpha_B, qd[1], ey)
wk_I, al_I = child(R_OI, wk_O, al_O, qd[2], ex)
wk_X, al_X = child(rx(b_x), wk_I, al_I, qd[3], ex)
wk_Y, al_Y = child(ry(b_y), wk_I, al_I, qd[4], ey)


def point_kin(r):
    """A point at r(q) (B components): its partial velocities and acceleration at q'' = 0, in
    B axes (a = z0'' z_B + r'' + 2 w_B x r' + alpha_B x r + w_B x (w_B x r))."""
    P_ = [sp.Matrix([sp.diff(c, q[j]) for c in r]) for j in range(5)]
    rd = sum((P_[j] * qd[j] for j in range(5)), sp.zeros(3, 1))
    rdd = sum((sp.Matrix([sp.diff(c, q[k]) for c in P_[j]]) * qd[j] * qd[k]
               for j in range(5) for k in range(5)), sp.zeros(3, 1))
    a = (udd[0] * z_B + rdd + 2 * w_B_m.cross(rd) + alpha_B.cross(r)
         + w_B_m.cross(w_B_m.cross(r)))
    return P_, a


Mk = [[sp.Integer(0)] * 5 for _ in range(5)]
Fk = [-sp.diff(V, q[j]) for j in range(5)]
for m, r in [(m_a_kg, r_A), (m_u_kg, r_U), (m_o_kg, r_O), (m_i_kg, r_I)]:
    P_, a = point_kin(r)
    for j in range(5):
        Fk[j] -= m * (P_[j].T * a)[0]
        for k in range(j, 5):
            Mk[j][k] += m * (P_[j].T * P_[k])[0]
for w, al, J, h in [
    (wk_A, al_A, (j_a1_kg_m2, j_a2_kg_m2, j_a3_kg_m2), 0),
    (wk_O, al_O, (j_ox_kg_m2, j_oy_kg_m2, j_oz_kg_m2), 0),
    (wk_I, al_I, (j_ix_kg_m2, j_iy_kg_m2, j_iz_kg_m2), 0),
    (wk_X, al_X, (j_o_kg_m2, j_i_kg_m2, j_s_kg_m2), -h_n_m_s),
    (wk_Y, al_Y, (j_i_kg_m2, j_o_kg_m2, j_s_kg_m2), h_n_m_s),
]:
    Jm = sp.diag(*J)
    W_ = [sp.Matrix([sp.diff(c, qd[j]) for c in w]) for j in range(5)]
    torque = Jm * al + w.cross(Jm * w + h * ez)
    for j in range(5):
        Fk[j] -= (W_[j].T * torque)[0]
        for k in range(j, 5):
            Mk[j][k] += (W_[j].T * Jm * W_[k])[0]
P_P, a_P0 = point_kin(r_P)
f_I0 = R_BI.T * (a_P0 + g_m_per_s2 * z_B)
sens_k = [(f_I0[i], [(R_BI.T * P_P[k])[i] for k in range(5)]) for i in range(3)]
sens_k += [(al_I[i], sens[3 + i][1]) for i in range(2)]


def check_forms(points=3, tol=1e-12):
    """Both forms (Lagrange's expanded terms above, the evaluation form) at random points."""
    import random
    rng = random.Random(20)
    syms = list(P.values()) + s_all + v_all + list(udd)
    pairs = [(M[j][k], Mk[j][k]) for j, k in TRI] + list(zip(F, Fk))
    pairs += [(a, b) for (a0, ac), (b0, bc) in zip(sens, sens_k) for a, b in [(a0, b0)] + list(zip(ac, bc))]
    for _ in range(points):
        at = {x: sp.Float(rng.uniform(-0.7, 0.7), 30) for x in syms}
        for a, b in pairs:
            va, vb = sp.sympify(a).evalf(30, subs=at), sp.sympify(b).evalf(30, subs=at)
            if abs(va - vb) > tol * (1 + abs(va)):
                raise SystemExit(f"derive.py: the evaluation form differs from Lagrange's: {va} vs {vb}")


# ----------------------------------------------------------------------------- printer
def num(x):
    f = float(x)
    if f == int(f) and abs(f) < 1e15:
        return f"{int(f)}.0"
    return repr(f)


ATOM, MUL, NEG, ADD = 3, 2, 1.5, 1


def pr(e):
    """A Rust expression for e (f64 arithmetic only), with the parentheses precedence needs."""
    return _pr(e)[0]


def _wrap(e, level):
    s_, lv = _pr(e)
    return s_ if lv >= level else f"({s_})"


def _pr(e):
    if e.is_Symbol:
        return e.name, ATOM
    if e.is_Number:
        return (num(e), ATOM) if e >= 0 else (f"-{num(-e)}", NEG)
    if e.is_Add:
        terms = sorted(e.args, key=sp.default_sort_key)
        out = _pr(terms[0])[0]
        for t_ in terms[1:]:
            c, _ = t_.as_coeff_Mul()
            if c < 0:
                out += " - " + _wrap(-t_, MUL)
            else:
                out += " + " + _pr(t_)[0]
        return out, ADD
    if e.is_Mul:
        c, _ = e.as_coeff_Mul()
        if c < 0:
            return "-" + _wrap(-e, MUL), NEG
        num_f, den_f = [], []
        for f in sorted(e.args, key=sp.default_sort_key):
            if f.is_Pow and f.exp.is_Number and f.exp < 0:
                den_f.append(f.base ** (-f.exp))
            else:
                num_f.append(f)
        n = " * ".join(_wrap(f, MUL) for f in num_f) if num_f else "1.0"
        if den_f:
            d = sp.Mul(*den_f, evaluate=False) if len(den_f) > 1 else den_f[0]
            return f"{n} / {_wrap(d, ATOM)}", MUL
        return n, MUL
    if e.is_Pow:
        b, x = e.base, e.exp
        if x == sp.Rational(1, 2):
            return f"{_wrap(b, ATOM)}.sqrt()", ATOM
        if x.is_Integer and x > 0:
            if x == 2:
                return f"{_wrap(b, MUL)} * {_wrap(b, MUL)}", MUL
            return f"{_wrap(b, ATOM)}.powi({int(x)})", ATOM
        if x.is_Integer and x < 0:
            return f"1.0 / {_wrap(b ** (-x), ATOM)}", MUL
        return f"{_wrap(b, ATOM)}.powf({pr(x)})", ATOM
    fn = {sp.sin: "sin", sp.cos: "cos", sp.asin: "asin"}
    if e.func in fn:
        return f"{_wrap(e.args[0], ATOM)}.{fn[e.func]}()", ATOM
    if e.func == sp.atan2:
        return f"{_wrap(e.args[0], ATOM)}.atan2({pr(e.args[1])})", ATOM
    raise ValueError(f"cannot print {e.func}: {e}")


# Each angle's sine and cosine come from one call of crate::trig::sin_cos (inlined polynomials
# for the small angles these are; bound in the prelude).
ANGLES = [("gam", gam), ("gamma0", gamma0_rad), ("q_o", q_o), ("q_i", q_i), ("beta_x", b_x),
          ("beta_y", b_y), ("phi0", phi0), ("psi0", psi0)]
TRIG = {}
for name_, ang in ANGLES:
    TRIG[sp.sin(ang)] = S(f"sin_{name_}")
    TRIG[sp.cos(ang)] = S(f"cos_{name_}")


def emit_body(targets, exprs):
    """CSE over exprs; lines binding the temporaries and assigning targets."""
    exprs = [sp.sympify(e).xreplace(TRIG) for e in exprs]
    reps, red = sp.cse(exprs, symbols=sp.numbered_symbols("t"), order="canonical", optimizations="basic")
    lines = [f"let {s_} = {pr(e)};" for s_, e in reps]
    if targets is None:
        lines.append(pr(red[0]) if len(red) == 1 else "[" + ", ".join(pr(e) for e in red) + "]")
    else:
        lines += [f"{t} = {pr(e)};" for t, e in zip(targets, red)]
    used = set()
    for e in [e for _, e in reps] + list(red):
        used |= {s_.name for s_ in e.free_symbols}
    for name_, ang in ANGLES:
        if f"sin_{name_}" in used or f"cos_{name_}" in used:
            used |= {s_.name for s_ in ang.free_symbols}
    return lines, used


def prelude(used, with_v=True, with_a=False):
    lines = []
    for n in P:
        if n in used:
            lines.append(f"let {n} = p.{n};")
    for i, s_ in enumerate(s_all):
        if s_.name in used:
            lines.append(f"let {s_.name} = s[{i}];")
    if with_v:
        for i, s_ in enumerate(v_all):
            if s_.name in used:
                lines.append(f"let {s_.name} = v[{i}];")
    if with_a:
        for i, s_ in enumerate(udd):
            if s_.name in used:
                lines.append(f"let {s_.name} = udd[{i}];")
    for name_, ang in ANGLES:
        if f"sin_{name_}" in used or f"cos_{name_}" in used:
            lines.append(f"let (sin_{name_}, cos_{name_}) = sin_cos({pr(ang)});")
    return lines


def function(doc, sig, targets, exprs, ret, with_v=True, with_a=False):
    body, used = emit_body(targets, exprs)
    out = [f"/// {d}" for d in doc]
    out.append(sig + " {")
    out += ["    " + ln for ln in prelude(used, with_v, with_a)]
    out += ["    " + ln for ln in body]
    if ret:
        out.append("    " + ret)
    out.append("}")
    return "\n".join(out)


tri = TRI
dyn_targets = [f"out.m[{j}][{k}]" for j, k in tri] + [f"out.f[{j}]" for j in range(5)]
dyn_exprs = [Mk[j][k] for j, k in tri] + Fk
names = ["f_x", "f_y", "f_z", "wd_x", "wd_y"]
for i in range(5):
    dyn_targets.append(f"out.sensor0[{i}]")
    dyn_exprs.append(sens_k[i][0])
    for k in range(5):
        dyn_targets.append(f"out.sensor_qdd[{i}][{k}]")
        dyn_exprs.append(sens_k[i][1][k])

funcs = [
    function(
        ["The mass matrix (upper triangle, then mirrored), F of M q'' = F + Q, and the sensor",
         "quantities [f_x, f_y, f_z, w'_x, w'_y] as `sensor0 + sensor_qdd * q''`.",
         "`s` = [q_a, q_o, q_i, beta_x, beta_y, z0, phi0, psi0], `v` = its rates, `udd` = u''."],
        "pub fn dynamics(p: &PlatformParams, s: &[f64; 8], v: &[f64; 8], udd: &[f64; 3], "
        "out: &mut Dynamics)",
        dyn_targets, dyn_exprs,
        "for j in 0..5 { for k in 0..j { out.m[j][k] = out.m[k][j]; } }",
        with_a=True),
    function(["E = T_2 + V (MODEL.md 4.10 check 1): T without the rotor terms, plus V."],
             "pub fn energy(p: &PlatformParams, s: &[f64; 8], v: &[f64; 8]) -> f64",
             None, [T2 + V], None),
    function(["The bed's pitch theta_b, roll phi_b and the vertical displacement z_b of G (4.3)."],
             "pub fn outputs(p: &PlatformParams, s: &[f64; 8]) -> [f64; 3]",
             None, outputs, None, with_v=False),
    function(["The inner gimbal's absolute angular velocity in its own axes."],
             "pub fn omega_i(s: &[f64; 8], v: &[f64; 8]) -> [f64; 3]",
             None, list(w_I), None),
]

HEADER = """// @generated by tools/modelc/derive.py (sympy {ver}): do not edit by hand.
// Regenerate: python3 tools/modelc/derive.py && cargo fmt --all
// (tools/modelc/check.sh checks that this file is the generator's output).
//! Model C's equations of motion (MODEL.md 4.4-4.6), derived by Lagrange's equations of the
//! 2nd kind with sympy, evaluated in Kane's equivalent form (body vectors in base axes, the
//! generator checks both forms agree) and printed with common-subexpression elimination.

use crate::platform::params::PlatformParams;
use crate::trig::sin_cos;

/// What [`dynamics`] evaluates at one (q, q', u, u', u'').
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Dynamics {{
    /// M(q, u), symmetric.
    pub m: [[f64; 5]; 5],
    /// F with M q'' = F + Q (gyroscopic, centripetal, potential and base-acceleration terms).
    pub f: [f64; 5],
    /// [f_x, f_y, f_z, w'_x, w'_y] at q'' = 0 ...
    pub sensor0: [f64; 5],
    /// ... and their coefficients of q''.
    pub sensor_qdd: [[f64; 5]; 5],
}}
"""


def main():
    check_forms()
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(
        os.path.dirname(__file__), "..", "..", "replay", "src", "platform", "generated.rs")
    text = HEADER.format(ver=sp.__version__) + "\n" + "\n\n".join(funcs) + "\n"
    with open(out, "w") as fh:
        fh.write(text)


if __name__ == "__main__":
    main()
