"""TDMS files no one here wrote, and what python nptdms reads from them: the oracle of
tests/tdms.rs. Usage: python3 tdms_oracle.py OUT_DIR; writes OUT_DIR/*.tdms and
OUT_DIR/oracle.json. nptdms (LGPL) is used from the installed package, nothing is copied.

Files: every scenario of nptdms's own test suite (nptdms.test.scenarios: interleaved,
chunked, carried-over objects, incomplete segments, ...), files written by nptdms's TdmsWriter
(several segments, properties of several types, waveform properties, NI linear/polynomial
scaling of i16/i32, f32/f64, two groups with one channel name, strings, an index file), and
the NI-written sample files nptdms ships (read in place).
"""

import json
import os
import sys
import types

import numpy as np



class _Raises:
    """pytest.raises stand-in: the expected exception ends the test quietly."""

    def __init__(self, *args, **kwargs):
        pass

    def __enter__(self):
        return types.SimpleNamespace(value=None)

    def __exit__(self, *exc):
        return True


# nptdms's test modules use pytest's decorators: stand-ins, no pytest needed.
sys.modules.setdefault("pytest", types.SimpleNamespace(
    param=lambda *a, id=None: (a, id),
    mark=types.SimpleNamespace(parametrize=lambda *a, **k: (lambda f: f)),
    fixture=lambda *a, **k: a[0] if a and callable(a[0]) else (lambda f: f),
    raises=_Raises, warns=_Raises))

import nptdms  # noqa: E402
from nptdms import TdmsFile, TdmsWriter, RootObject, GroupObject, ChannelObject  # noqa: E402
from nptdms.test import scenarios  # noqa: E402

out = sys.argv[1]
oracle = {}


def channel_entry(ch):
    data = ch[:]
    kind = "numeric"
    values = None
    if data.dtype.kind in "iuf":
        values = [float(v) for v in data]
    elif data.dtype.kind == "b":
        kind = "boolean"
    elif data.dtype.kind == "M":
        kind = "timestamp"
    elif data.dtype.kind == "c":
        kind = "complex"
    else:
        kind = "string"
    return {"group": ch.group_name, "channel": ch.name, "kind": kind, "values": values,
            "scaled": "NI_Scale[0]_Scale_Type" in ch.properties or data.dtype != ch.dtype}


def record(name, path):
    entry = {"path": path, "error": None, "channels": []}
    try:
        f = TdmsFile.read(path)
        for g in f.groups():
            for ch in g.channels():
                try:
                    entry["channels"].append(channel_entry(ch))
                except Exception as e:
                    # DAQmx data without NI scaling: nptdms gives the scalers' raw data.
                    raw = getattr(ch, "raw_scaler_data", None)
                    if raw is not None and len(raw) == 1:
                        values = [float(v) for v in next(iter(raw.values()))]
                        entry["channels"].append({"group": g.name, "channel": ch.name, "kind": "numeric",
                                                  "values": values, "scaled": False})
                        continue
                    if raw is not None:
                        entry["channels"].append({"group": g.name, "channel": ch.name,
                                                  "kind": "several DAQmx scalers", "values": None,
                                                  "scaled": False})
                        continue
                    # a channel nptdms cannot read either
                    entry["channels"].append({"group": g.name, "channel": ch.name, "kind": "error",
                                              "values": None, "scaled": False, "error": str(e)})
    except Exception as e:
        entry["error"] = str(e)
    oracle[name] = entry


for (test_file, _expected), sid in scenarios.get_scenarios():
    path = os.path.join(out, f"scn_{sid}.tdms")
    with open(path, "wb") as fh:
        fh.write(test_file._get_contents())
    record(f"scn_{sid}", path)

# nptdms's DAQmx tests build their files with GeneratedFile and `load()` them: each file is
# saved as it is loaded (the tests' own assertions run as they do in nptdms's suite).
import inspect  # noqa: E402
from nptdms.test import test_daqmx, util  # noqa: E402

current = {}


def saving_load(self, *args, **kwargs):
    path = os.path.join(out, f"dmx_{current['name']}_{current['n']}.tdms")
    current["n"] += 1
    with open(path, "wb") as fh:
        fh.write(self._get_contents())
    current["paths"].append(path)
    return TdmsFile.read(path, *args, **kwargs)


util.GeneratedFile.load = saving_load
for name, fn in sorted(vars(test_daqmx).items()):
    if not name.startswith("test_") or inspect.signature(fn).parameters or "large" in name:
        continue
    current.update(name=name[5:], n=0, paths=[])
    try:
        fn()
    except Exception:
        pass  # a test that expects nptdms to refuse the file: recorded all the same
    for i, path in enumerate(current["paths"]):
        record(f"dmx_{name[5:]}_{i}", path)

rng = np.random.default_rng(18)
n = 500
t0 = np.datetime64("2026-11-02T10:00:00.123456789", "ns")
linear = {"NI_Number_Of_Scales": np.int32(1), "NI_Scaling_Status": "unscaled",
          "NI_Scale[0]_Scale_Type": "Linear", "NI_Scale[0]_Linear_Slope": 0.000305,
          "NI_Scale[0]_Linear_Y_Intercept": -0.25}
two_step = {"NI_Number_Of_Scales": np.int32(2), "NI_Scaling_Status": "unscaled",
            "NI_Scale[0]_Scale_Type": "Linear", "NI_Scale[0]_Linear_Slope": 1e-6,
            "NI_Scale[0]_Linear_Y_Intercept": 0.5,
            "NI_Scale[1]_Scale_Type": "Polynomial", "NI_Scale[1]_Polynomial_Input_Source": np.uint32(0),
            "NI_Scale[1]_Polynomial_Coefficients_Size": np.int32(3),
            "NI_Scale[1]_Polynomial_Coefficients[0]": 0.1,
            "NI_Scale[1]_Polynomial_Coefficients[1]": 2.0,
            "NI_Scale[1]_Polynomial_Coefficients[2]": -0.3}
path = os.path.join(out, "props.tdms")
with TdmsWriter(path, index_file=True) as w:
    for seg in range(3):
        root = RootObject({"name": "run 18", "author": "lab", "count": np.int32(-7),
                           "ratio": 0.125, "flag": True, "when": t0, "big": np.uint64(2**63 + 1)})
        group = GroupObject("rig", {"rig_id": "T-2", "gain": np.float32(1.5)})
        wf = {"wf_increment": 0.001, "wf_start_time": t0, "wf_samples": np.int32(n),
              "unit_string": "rad"}
        chans = [
            ChannelObject("rig", "angle", rng.normal(size=n), wf),
            ChannelObject("rig", "rate", rng.normal(size=n).astype(np.float32),
                          {"wf_increment": 0.001, "unit_string": "rad/s"}),
            ChannelObject("rig", "raw16", rng.integers(-32768, 32767, n).astype(np.int16),
                          dict(linear, wf_increment=0.001)),
            ChannelObject("rig", "raw32", rng.integers(-2**31, 2**31 - 1, n).astype(np.int32),
                          dict(two_step, wf_increment=0.001)),
        ]
        for dt in ("int8", "uint8", "uint16", "uint32", "int64", "uint64", ">f8"):
            info = np.iinfo(dt) if dt[0] in "iu" else None
            data = (rng.integers(info.min, info.max, n, endpoint=True, dtype=dt) if info
                    else rng.normal(size=n))
            chans.append(ChannelObject("rig", f"v_{dt.strip('>')}", data, {"wf_increment": 0.001}))
        w.write_segment([root, group] + chans)
record("props", path)

path = os.path.join(out, "groups.tdms")
with TdmsWriter(path) as w:
    for seg in range(2):
        w.write_segment([
            ChannelObject("a", "x", rng.normal(size=40), {"wf_increment": 0.01}),
            ChannelObject("b", "x", rng.normal(size=40), {"wf_increment": 0.01}),
            ChannelObject("a", "y", rng.normal(size=40), {"wf_increment": 0.02}),
        ])
record("groups", path)

path = os.path.join(out, "strings.tdms")
with TdmsWriter(path) as w:
    w.write_segment([ChannelObject("g", "label", np.array(["a", "bc", "def"])),
                     ChannelObject("g", "value", np.array([1.0, 2.0, 3.0]))])
record("strings", path)

# wf_start_offset: nptdms's absolute time track starts at wf_start_time + wf_start_offset.
path = os.path.join(out, "offset.tdms")
with TdmsWriter(path) as w:
    w.write_segment([ChannelObject("g", "x", rng.normal(size=10),
                                   {"wf_increment": 0.5, "wf_start_time": t0, "wf_start_offset": 2.25})])
record("offset", path)
track = TdmsFile.read(path)["g"]["x"].time_track(absolute_time=True, accuracy="ns")
oracle["offset"]["start_ns"] = int(track[0].astype("datetime64[ns]").astype("int64"))

# Hand-built files (lead-in, metadata and raw data written here, byte by byte).
import struct  # noqa: E402


def segment(toc, meta, raw, big=False):
    e = ">" if big else "<"
    return b"TDSm" + struct.pack("<I", toc) + struct.pack(e + "IQQ", 4713, len(meta) + len(raw), len(meta)) + meta + raw


def metadata(objects):
    """objects: (path, type code, values); no properties."""
    b = [struct.pack("<I", len(objects))]
    for p, code, n in objects:
        name = p.encode()
        b.append(struct.pack("<I", len(name)) + name + struct.pack("<IIIQ", 20, code, 1, n) + struct.pack("<I", 0))
    return b"".join(b)


META, NEW, RAW, INTER, BIG = 2, 4, 8, 32, 64
# Segments without metadata that flip the interleaved and big-endian bits of the layout.
a = np.arange(1, 13, dtype=np.int16) * 3
b = np.arange(1, 13, dtype=np.int32) * -1000
rows = lambda i: b"".join(struct.pack("<hi", int(x), int(y)) for x, y in zip(a[i:i + 3], b[i:i + 3]))
with open(os.path.join(out, "flip.tdms"), "wb") as fh:
    fh.write(segment(META | NEW | RAW, metadata([("/'g'/'a'", 2, 3), ("/'g'/'b'", 3, 3)]),
                     a[0:3].tobytes() + b[0:3].tobytes()))
    fh.write(segment(RAW | INTER, b"", rows(3)))
    fh.write(segment(RAW | BIG, b"", a[6:9].astype(">i2").tobytes() + b[6:9].astype(">i4").tobytes(), big=True))
    fh.write(segment(RAW, b"", a[9:12].tobytes() + b[9:12].tobytes()))
record("flip", os.path.join(out, "flip.tdms"))

# A void channel that states 2^64 - 1 values beside an i32 channel.
x = np.arange(4, dtype=np.int32) + 7
with open(os.path.join(out, "void.tdms"), "wb") as fh:
    for _ in range(2):
        fh.write(segment(META | NEW | RAW, metadata([("/'g'/'v'", 0, 2**64 - 1), ("/'g'/'x'", 3, 4)]),
                         x.tobytes()))
record("void", os.path.join(out, "void.tdms"))

# 80,000 channels of one i8 value each in 400 groups (a structure quadratic work would show in).
many = [(f"/'g{i % 400}'/'c{i}'", 1, 1) for i in range(80000)]
with open(os.path.join(out, "many.tdms"), "wb") as fh:
    fh.write(segment(META | NEW | RAW, metadata(many), bytes(i % 100 for i in range(80000))))

# props.tdms cut inside its last segment's raw data: nptdms reads it to the end of the file.
with open(os.path.join(out, "props.tdms"), "rb") as fh:
    whole = fh.read()
with open(os.path.join(out, "props_cut.tdms"), "wb") as fh:
    fh.write(whole[:len(whole) - 5001])
record("props_cut", os.path.join(out, "props_cut.tdms"))

data_dir = os.path.join(os.path.dirname(nptdms.__file__), "test", "data")
for name in ("big_endian", "raw1", "Digital_Input"):
    record(f"ni_{name}", os.path.join(data_dir, f"{name}.tdms"))

with open(os.path.join(out, "oracle.json"), "w") as fh:
    json.dump(oracle, fh)
