#!/usr/bin/env python3
"""SciPy baseline for the spectra benchmark: welch(x), welch(y), csd(x, y) with nperseg 4096,
Hann, 50 % overlap; prints the best wall time of 3 [s]. Usage: scipy_spectra.py X.f64 Y.f64"""
import sys
import time

import numpy as np
from scipy import signal


def main(xp, yp):
    x = np.fromfile(xp, dtype="<f8")
    y = np.fromfile(yp, dtype="<f8")
    best = float("inf")
    for _ in range(3):
        start = time.perf_counter()
        signal.welch(x, fs=1000.0, nperseg=4096)
        signal.welch(y, fs=1000.0, nperseg=4096)
        signal.csd(x, y, fs=1000.0, nperseg=4096)
        best = min(best, time.perf_counter() - start)
    print(best)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
