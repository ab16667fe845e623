#!/usr/bin/env python3
"""SciPy baseline for the replay benchmark: Model A (MODEL.md 2.4, linear spring, no friction,
pendulum sensor) with the same parameters and equations as replay/src/tandem.rs, driven by the
sampled base angle (linear interpolation, slope as the base rate), integrated with solve_ivp
RK45 and DOP853 at rtol 1e-8, atol 1e-10, output at every sample.

Usage: scipy_tandem.py PHI0.f64 FS   (raw little-endian float64 samples). Prints per method:
"<method> <wall seconds> <q1 at the last sample>".
"""
import math
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

# MODEL.md 2.8 PROPOSED set, as replay::params::TandemParams::default()
J_F, H, J_I, J_O, J_S, J_GEAR = 3.0, 7.854, 0.003, 0.003, 0.0055, 0.0004
K, B, MFE, G = 432.0, 3.6, 0.0, 9.81
K_DELTA, B_DELTA = 0.0, 0.064
K_C, K_K = 62.8, 15.7
M_P, L_P, J_PP, H_P, B_P = 0.2, 0.25, 0.0125, 0.0, 0.0783022988
J_DELTA = 2 * J_O + J_GEAR
DJ = J_S - J_I
MU = M_P * L_P * H_P
MPL = M_P * L_P


def main(path, fs):
    phi = np.fromfile(path, dtype="<f8")
    n = len(phi)
    t = np.arange(n) / fs
    slope = np.append(np.diff(phi) * fs, 0.0)

    def rhs(tt, x):
        i = min(int(tt * fs), n - 1)
        s = slope[i]
        phi0 = phi[i] + s * (tt - t[i])
        q1, q1d, q2, q2d, q3, q3d = x
        s2, c2 = math.sin(q2), math.cos(q2)
        m11 = J_F + 2.0 * (J_I * c2 * c2 + J_S * s2 * s2)
        qr, qrd = q1 - phi0, q1d - s
        q1dd = (-K * qr - B * qrd - MFE * G * math.sin(q1) - K_C * q2 - 2 * H * c2 * q2d - 4 * DJ * s2 * c2 * q1d * q2d) / m11
        eps = q3 - q1
        q = 2 * H * c2 * q1d + 2 * DJ * s2 * c2 * q1d * q1d - K_DELTA * q2 - B_DELTA * q2d - K_K * eps
        q2dd = q / J_DELTA
        d = q3 - q1
        q3dd = (MU * (math.cos(d) * q1dd + math.sin(d) * q1d * q1d) - MPL * math.sin(q3) * G - B_P * (q3d - q1d)) / J_PP
        return [q1d, q1dd, q2d, q2dd, q3d, q3dd]

    x0 = [phi[0], 0, 0, 0, 0, 0]
    for method in ("RK45", "DOP853"):
        start = time.perf_counter()
        sol = solve_ivp(rhs, (0.0, t[-1]), x0, method=method, rtol=1e-8, atol=1e-10, t_eval=t)
        wall = time.perf_counter() - start
        if not sol.success:
            print(f"{method} failed: {sol.message}", file=sys.stderr)
            sys.exit(1)
        print(f"{method} {wall:.4f} {float(sol.y[0][-1])!r}")


if __name__ == "__main__":
    main(sys.argv[1], float(sys.argv[2]))
