#!/usr/bin/env python3
"""Oracle for exponential and peak-hold averaging: each segment's spectra by SciPy's own csd
and welch on that segment alone (nperseg = its length, one segment), folded by the recursive
definitions in plain Python.

Usage: averaging.py X.f64 Y.f64 CASE_JSON  (raw little-endian float64; CASE_JSON: fs, window,
nperseg, noverlap, tau_s). Prints JSON: exp_pxx, exp_pyy, exp_pxy_re, exp_pxy_im, exp_n_eff,
peak_pxx, peak_pyy, segments.

  exponential: S_k = S_{k-1} + w_k (P_k - S_{k-1}), w_k = max(1/k, 1 - exp(-step/(fs tau)))
  peak hold:   S = max_k P_k, line by line
"""
import json
import math
import sys

import numpy as np
from scipy import signal


def main():
    x = np.fromfile(sys.argv[1], dtype="<f8")
    y = np.fromfile(sys.argv[2], dtype="<f8")
    c = json.loads(sys.argv[3])
    fs, n, nov, tau = c["fs"], c["nperseg"], c["noverlap"], c["tau_s"]
    step = n - nov
    kw = dict(fs=fs, window=c["window"], nperseg=n, noverlap=0, detrend="constant")
    alpha = 1.0 - math.exp(-step / fs / tau)
    k = (len(x) - nov) // step
    exp = None
    peak = None
    c2 = 0.0
    for i in range(k):
        xs, ys = x[i * step : i * step + n], y[i * step : i * step + n]
        _, pxx = signal.welch(xs, **kw)
        _, pyy = signal.welch(ys, **kw)
        _, pxy = signal.csd(xs, ys, **kw)
        w = max(1.0 / (i + 1), alpha)
        c2 = (1 - w) ** 2 * c2 + w * w
        if exp is None:
            exp = [pxx.copy(), pyy.copy(), pxy.copy()]
            peak = [pxx.copy(), pyy.copy()]
        else:
            for s, p in zip(exp, (pxx, pyy, pxy)):
                s += w * (p - s)
            peak[0] = np.maximum(peak[0], pxx)
            peak[1] = np.maximum(peak[1], pyy)
    print(json.dumps({
        "exp_pxx": exp[0].tolist(),
        "exp_pyy": exp[1].tolist(),
        "exp_pxy_re": exp[2].real.tolist(),
        "exp_pxy_im": exp[2].imag.tolist(),
        "exp_n_eff": 1.0 / c2,
        "peak_pxx": peak[0].tolist(),
        "peak_pyy": peak[1].tolist(),
        "segments": k,
    }))


if __name__ == "__main__":
    main()
