#!/usr/bin/env python3
"""SciPy baseline for the Model C replay benchmark (replay/benches/realtime/platform.rs): the
SAME equations as replay/src/platform (tools/modelc/derive.py's M, F and sensor terms in
the form generated.rs evaluates, with the parameters substituted (which drops their zero
terms: if anything, in SciPy's favour), lambdified with CSE into plain-float math; 4.5's generalized forces and the pendulum sensors
as in model.rs), driven by the same C2 cubic spline (clamped ends) through the three base channels
(scipy.interpolate.CubicSpline; the Rust stream is the global spline to rounding), integrated
with solve_ivp RK45 and DOP853 at rtol 1e-8, atol 1e-10 from rest with the sensors settled.

SciPy steps across the samples, where the base acceleration has kinks (the spline's third
derivative jumps), so at rtol 1e-8 its global error is far above the Rust replay's, which
stops at every sample; a third run, DOP853 at rtol 1e-12, atol 1e-14 over the first second,
shows that the equations are the same.

Usage: scipy_platform.py DIR FS   (DIR holds z0.f64, phi0.f64, psi0.f64 (raw little-endian
float64 samples) and params.json (the [platform] table, serde's field names)). Prints per
method: "<method> <span s> <wall s> <rhs calls> <k>:<theta_b>,<phi_b>,<z_b> ..." at a few
samples k.
"""
import os
import sys

if os.environ.get("PYTHONHASHSEED") != "0":
    os.environ["PYTHONHASHSEED"] = "0"
    os.execv(sys.executable, [sys.executable] + sys.argv)

import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import sympy as sp  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402
from scipy.interpolate import CubicSpline  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "modelc"))
import derive as d  # noqa: E402


def main(path, fs):
    with open(os.path.join(path, "params.json")) as fh:
        p = json.load(fh)
    if p["friction"] != "none" or p["sensor"] != "pendulum":
        sys.exit("scipy_platform.py: only friction = none with the pendulum sensors is implemented")
    if p.get("spring_outer", "linear") != "linear" or p.get("spring_inner", "linear") != "linear":
        sys.exit("scipy_platform.py: only linear gimbal springs are implemented")
    u = np.stack([np.fromfile(os.path.join(path, f"{c}.f64"), dtype="<f8") for c in ("z0", "phi0", "psi0")], axis=1)
    n = len(u)
    t = np.arange(n) / fs
    # The Rust spline's ends (base_spline.rs): clamped, each slope that of the quartic through
    # the five end samples (on these uniform times the one-sided difference below).
    w = np.array([-25.0, 48.0, -36.0, 16.0, -3.0]) * fs / 12.0
    d0, dn = w @ u[:5], -(w @ u[::-1][:5])
    spline = CubicSpline(t, u, bc_type=((1, d0), (1, dn)))
    coef = spline.c  # (4, n - 1, 3), highest power first

    # The generated equations with the parameters substituted, one function of (s, v, u'').
    subs = {d.P[k]: float(p[k]) for k in d.P}
    exprs = [d.Mk[min(j, k)][max(j, k)] for j in range(5) for k in range(5)] + d.Fk
    exprs += [c for e0, cs in d.sens_k for c in [e0] + cs]
    exprs = [sp.sympify(e).xreplace(subs) for e in exprs]
    args = list(d.s_all) + list(d.v_all) + list(d.udd)
    dyn = sp.lambdify(args, exprs, modules="math", cse=True)
    outs = sp.lambdify(list(d.s_all), [sp.sympify(e).xreplace(subs) for e in d.outputs], modules="math", cse=True)

    mpl = p["m_p_kg"] * p["l_p_m"]
    calls = [0]

    def base(tt):
        i = min(max(int(tt * fs), 0), n - 2)
        tau = tt - t[i]
        a3, a2, a1, a0 = coef[:, i, :]
        return (a0 + tau * (a1 + tau * (a2 + tau * a3)), a1 + tau * (2 * a2 + tau * 3 * a3), 2 * a2 + 6 * tau * a3)

    def rhs(tt, x):
        calls[0] += 1
        uu, du, ddu = base(tt)
        q, qd = list(x[:5]), list(x[7:12])
        ep, er, epd, erd = x[5], x[6], x[12], x[13]
        r = dyn(*q, *uu, *qd, *du, *ddu)
        m = np.array(r[:25]).reshape(5, 5)
        f = np.array(r[25:30])
        la_c = p["l_a_m"] * math.cos(p["gamma0_rad"] + q[0])
        f[0] -= p["b_z_n_s_per_m"] * la_c * la_c * qd[0]
        f[1] -= p["b_o_n_m_s_per_rad"] * qd[1] + p["k_c_n_m_per_rad"] * q[3] + p["k_cd_n_m_s_per_rad"] * qd[3]
        f[2] -= p["b_i_n_m_s_per_rad"] * qd[2] + p["k_c_n_m_per_rad"] * q[4] + p["k_cd_n_m_s_per_rad"] * qd[4]
        for j, (e, ed) in ((3, (ep, epd)), (4, (er, erd))):
            f[j] -= p["b_delta_n_m_s_per_rad"] * qd[j] + p["k_k_n_m_per_rad"] * e + p["k_kd_n_m_s_per_rad"] * ed
        qdd = np.linalg.solve(m, f)
        sens = [r[30 + 6 * i] + float(np.dot(r[31 + 6 * i:36 + 6 * i], qdd)) for i in range(5)]
        f_x, f_y, f_z, wd_x, wd_y = sens
        bp, jpp = p["b_p_n_m_s_per_rad"], p["j_pp_kg_m2"]
        epdd = -wd_y - (bp * epd + mpl * (f_z * math.sin(ep) - f_x * math.cos(ep))) / jpp
        erdd = -wd_x - (bp * erd + mpl * (f_z * math.sin(er) + f_y * math.cos(er))) / jpp
        return np.concatenate([qd, [epd, erd], qdd, [epdd, erdd]])

    x0 = np.zeros(14)
    x0[5], x0[6] = -u[0, 1], -u[0, 2]
    for method, rtol, atol, m in (("RK45", 1e-8, 1e-10, n), ("DOP853", 1e-8, 1e-10, n),
                                  ("DOP853-tight", 1e-12, 1e-14, min(n, int(fs) + 1))):
        picks = sorted({m // 7, m // 3, m // 2, (5 * m) // 7, m - 1})
        calls[0] = 0
        start = time.perf_counter()
        sol = solve_ivp(rhs, (0.0, t[m - 1]), x0, method=method.split("-")[0], rtol=rtol, atol=atol,
                        t_eval=t[picks])
        wall = time.perf_counter() - start
        if not sol.success:
            sys.exit(f"{method} failed: {sol.message}")
        cols = []
        for c, k in enumerate(picks):
            s = list(sol.y[:5, c]) + list(u[k])
            cols.append(f"{k}:" + ",".join(repr(float(v)) for v in outs(*s)))
        print(f"{method} {float(t[m - 1])!r} {wall:.4f} {calls[0]} " + " ".join(cols))


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], float(sys.argv[2]))
