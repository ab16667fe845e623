#!/usr/bin/env python3
"""numpy/SciPy baseline for the H1-matrix benchmark (analysis/benches/mimo.rs): the same
estimate as tools/pycheck/mimo.py (scipy.signal.csd spectral matrices, then per bin
np.linalg.solve, the multiple, partial and ordinary coherences and the 2-norm condition
numbers of Sxx, as is and scaled to unit diagonal), timed two ways:

* "csd per pair": signal.csd (or welch) once per needed pair, Sxx's upper triangle, Sxy and
  Syy (q(q+1)/2 + q p + p calls, each transforming its two signals again), what a script
  written from SciPy's documentation does;
* "stft once": each channel's segments transformed once (signal.ShortTimeFFT with csd's
  window, detrend and scaling), all products by einsum: the fastest plain numpy form found.

Both then share the per-bin algebra (vectorized over bins). nperseg 4096, Hann, 50 % overlap,
constant detrend, density scaling, fs 1000 Hz.

Usage: scipy_mimo.py CHANNELS.f64 H_RUST.f64 Q P REPS
(CHANNELS.f64: the q inputs then the p outputs, each n little-endian float64 samples, one
after the other; H_RUST.f64: Rust's H as [o q + i][bin] (re, im) pairs.) Prints one line per
form: "<name> <best wall s of REPS> <max |H - H_rust| / max |H_rust|>".
"""
import sys
import time

import numpy as np
from scipy import signal

KW = dict(fs=1000.0, window="hann", nperseg=4096, noverlap=2048, detrend="constant")


def spectra_per_pair(z, q, p):
    nb = KW["nperseg"] // 2 + 1
    sxx = np.empty((nb, q, q), dtype=complex)
    sxy = np.empty((nb, q, p), dtype=complex)
    syy = np.empty((p, nb))
    for a in range(q):
        for b in range(a, q):
            if a == b:
                _, v = signal.welch(z[a], **KW)
            else:
                _, v = signal.csd(z[a], z[b], **KW)
            sxx[:, a, b] = v
            sxx[:, b, a] = np.conj(v)
        for o in range(p):
            _, sxy[:, a, o] = signal.csd(z[a], z[q + o], **KW)
    for o in range(p):
        _, syy[o] = signal.welch(z[q + o], **KW)
    return sxx, sxy, syy


def spectra_stft_once(z, q, p):
    nperseg, step = KW["nperseg"], KW["nperseg"] - KW["noverlap"]
    win = signal.get_window("hann", nperseg)
    n = z.shape[1]
    k = (n - nperseg) // step + 1
    # (channels, segments, nperseg) strided view, detrended, windowed, transformed once.
    seg = np.lib.stride_tricks.sliding_window_view(z, nperseg, axis=1)[:, ::step][:, :k]
    seg = seg - seg.mean(axis=2, keepdims=True)
    spec = np.fft.rfft(seg * win, axis=2)  # (channels, k, bins)
    scale = 1.0 / (KW["fs"] * (win * win).sum())
    w = np.full(nperseg // 2 + 1, 2.0 * scale)
    w[0] = scale
    if nperseg % 2 == 0:
        w[-1] = scale
    x, y = spec[:q], spec[q:]
    sxx = np.einsum("akj,bkj->jab", x.conj(), x) / k * w[:, None, None]
    sxy = np.einsum("akj,okj->jao", x.conj(), y) / k * w[:, None, None]
    syy = np.einsum("okj,okj->oj", y.conj(), y).real / k * w[None, :]
    return sxx, sxy, syy


def estimate(sxx, sxy, syy, q, p):
    """H, multiple, partial and ordinary coherences, condition numbers (pycheck/mimo.py's
    math, vectorized over bins)."""
    ht = np.linalg.solve(sxx, sxy)  # (bins, q, p)
    explained = np.real(np.einsum("jao,jao->jo", sxy.conj(), ht))
    multiple = explained / syy.T
    cond = np.linalg.cond(sxx, 2)
    d = 1.0 / np.sqrt(np.real(np.einsum("jaa->ja", sxx)))
    cond_scaled = np.linalg.cond(sxx * d[:, :, None] * d[:, None, :], 2)
    inv_diag = np.real(np.einsum("jii->ji", np.linalg.inv(sxx)))  # (bins, q)
    snn = np.maximum(syy.T - explained, 0.0)  # (bins, p)
    coherent = np.abs(ht) ** 2 / inv_diag[:, :, None]  # (bins, q, p)
    partial = coherent / (coherent + snn[:, None, :])
    sii = np.real(np.einsum("jii->ji", sxx))
    ordinary = np.abs(sxy) ** 2 / (sii[:, :, None] * syy.T[:, None, :])
    return ht, multiple, partial, ordinary, cond, cond_scaled


def main(path, h_path, q, p, reps):
    z = np.fromfile(path, dtype="<f8").reshape(q + p, -1)
    h_rust = np.fromfile(h_path, dtype="<f8").view(complex).reshape(p * q, -1)
    for name, spectra in [("csd per pair + solve", spectra_per_pair), ("stft once + einsum + solve", spectra_stft_once)]:
        best = float("inf")
        for _ in range(reps):
            start = time.perf_counter()
            sxx, sxy, syy = spectra(z, q, p)
            ht = estimate(sxx, sxy, syy, q, p)[0]
            best = min(best, time.perf_counter() - start)
        h = np.moveaxis(ht, 0, 2).transpose(1, 0, 2).reshape(p * q, -1)  # [o q + i][bin]
        err = np.nanmax(np.abs(h - h_rust)) / np.nanmax(np.abs(h_rust))
        print(f"{name.replace(' ', '_')} {best:.4f} {err:.1e}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]))
