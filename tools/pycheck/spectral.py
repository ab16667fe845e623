#!/usr/bin/env python3
"""Oracle for the spectral tests: SciPy's welch, csd and coherence on two signals.

Usage: spectral.py X.f64 Y.f64 CASES_JSON  (raw little-endian float64 samples; CASES_JSON is a
list of option sets, each the keyword arguments of scipy.signal.csd: fs, window, nperseg,
noverlap, nfft, detrend, scaling, return_onesided, average, plus "symmetric" for a symmetric
window). Prints a JSON list, one result per case: f, pxx, pyy, pxy_re, pxy_im, cxy.
"""
import json
import sys

import numpy as np
from scipy import signal


def one(x, y, kw):
    w = kw.pop("window")
    sym = kw.pop("symmetric", False)
    if isinstance(w, str) and w.startswith("tukey:"):
        w = ("tukey", float(w.split(":")[1]))
    if sym:
        w = signal.get_window(w, kw["nperseg"], fftbins=False)
    f, pxx = signal.welch(x, window=w, **kw)
    _, pyy = signal.welch(y, window=w, **kw)
    _, pxy = signal.csd(x, y, window=w, **kw)
    ckw = {k: v for k, v in kw.items() if k not in ("scaling", "return_onesided", "average")}
    _, cxy = signal.coherence(x, y, window=w, **ckw)
    return {
        "f": f.tolist(),
        "pxx": pxx.tolist(),
        "pyy": pyy.tolist(),
        "pxy_re": pxy.real.tolist(),
        "pxy_im": pxy.imag.tolist(),
        "cxy": cxy.tolist(),
    }


def main(xpath, ypath, cases):
    x = np.fromfile(xpath, dtype="<f8")
    y = np.fromfile(ypath, dtype="<f8")
    json.dump([one(x, y, kw) for kw in json.loads(cases)], sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3])
