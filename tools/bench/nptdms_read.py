#!/usr/bin/env python3
"""Baseline for the TDMS import benchmark (datasets/benches/tdms.rs): python nptdms reads every
channel of a TDMS file into numpy arrays (`TdmsFile.read(path)`, then `channel[:]` for each
channel); prints the wall time [s], the number of values and their sum (a checksum)."""
import sys
import time

from nptdms import TdmsFile


def main(path):
    start = time.perf_counter()
    f = TdmsFile.read(path)
    arrays = [ch[:] for g in f.groups() for ch in g.channels()]
    secs = time.perf_counter() - start
    print(secs, sum(len(a) for a in arrays), sum(float(a.sum()) for a in arrays))


if __name__ == "__main__":
    main(sys.argv[1])
