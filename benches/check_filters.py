#!/usr/bin/env python3
"""An independent check and timing of `filter.median` and `filter.threshold` against SciPy's
`ndimage.median_filter` and NumPy, written apart from voxflow's Rust code.

A CT-like uint16 volume (a smooth field plus 2 % salt-and-pepper impulses, seeded) is written
as raw NRRD; for each case voxflow runs a three-node project (`io.load` → the filter →
`io.save_field`, raw NRRD) and its output is compared voxel by voxel with SciPy's (median:
`Clamp` = mode `nearest`, `Mirror` = `reflect`, SciPy's rank `size // 2` is voxflow's) or
NumPy's (threshold: `lo <= v <= hi`). Times: the filter node's `ms` in voxflow's
`report.json` (its kernel alone; median of `--repeats` runs, each a fresh process) beside
SciPy's call on the same array (median of as many runs), in one script run, back to back.
Exit status 1 when any voxel differs.

    pip install numpy scipy
    cargo build --release
    python3 benches/check_filters.py [--n 128] [--repeats 5] [--voxflow target/release/voxflow]
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import scipy
import scipy.ndimage as nd


def volume(n, seed=3):
    rng = np.random.default_rng(seed)
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, n),) * 3, indexing="ij")
    v = 1000 + 1500 * np.exp(-4 * (x * x + y * y + z * z)) + 400 * np.sin(5 * x) * np.cos(3 * y)
    v += rng.normal(0, 30, v.shape)
    hits = rng.random(v.shape)
    v[hits < 0.01] = 0
    v[hits > 0.99] = 4095
    return np.clip(np.rint(v), 0, 65535).astype(np.uint16)  # z, y, x


def write_nrrd(path, a):
    nz, ny, nx = a.shape
    header = (f"NRRD0004\ntype: uint16\ndimension: 3\nsizes: {nx} {ny} {nz}\n"
              "spacings: 1 1 1\nencoding: raw\nendian: little\n\n")
    with open(path, "wb") as f:
        f.write(header.encode() + a.astype("<u2").tobytes())


def read_nrrd(path, shape):
    data = open(path, "rb").read()
    header, body = data.split(b"\n\n", 1)
    types = {b"uint8": "u1", b"unsigned char": "u1", b"uint16": "<u2", b"unsigned short": "<u2"}
    line = next(l for l in header.split(b"\n") if l.startswith(b"type:"))
    return np.frombuffer(body, dtype=types[line.split(b":", 1)[1].strip()]).reshape(shape)


def run_voxflow(exe, folder, type_id, params):
    project = f"""Project(format_version: 1, nodes: [
  Node(id: 1, name: "in", type_id: "io.load", type_version: 1, pos: (0, 0), params: (path: "in.nrrd")),
  Node(id: 2, name: "filter", type_id: "{type_id}", type_version: 1, pos: (200, 0), params: ({params})),
  Node(id: 3, name: "save", type_id: "io.save_field", type_version: 1, pos: (400, 0),
       params: (path: "out.nrrd", gzip: false)),
], links: [Link(from: (1, "field"), to: (2, "field")), Link(from: (2, "field"), to: (3, "field"))])
"""
    path = os.path.join(folder, "p.ron")
    with open(path, "w") as f:
        f.write(project)
    out = os.path.join(folder, "out")
    r = subprocess.run([exe, "run", path, "--out", out], capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"voxflow failed:\n{r.stderr}")
    report = json.load(open(os.path.join(out, "report.json")))
    ms = next(n["ms"] for n in report["nodes"] if n["name"] == "filter")
    return ms, os.path.join(out, "out.nrrd")


def timed(f, repeats):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        r = f()
        ts.append((time.perf_counter() - t) * 1e3)
    return statistics.median(ts), r


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=128)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--voxflow", default="target/release/voxflow")
    a = ap.parse_args()
    exe = os.path.abspath(a.voxflow)
    vol = volume(a.n)
    bad = 0
    print(f"{a.n}³ uint16, SciPy {scipy.__version__}, NumPy {np.__version__}, "
          f"{os.cpu_count()} CPUs; median of {a.repeats} runs")
    print(f"{'case':40} {'voxflow ms':>11} {'reference ms':>13} {'ratio':>6} {'differ':>7}")
    with tempfile.TemporaryDirectory() as d:
        write_nrrd(os.path.join(d, "in.nrrd"), vol)
        cases = []
        for border, mode in (("Clamp", "nearest"), ("Mirror", "reflect")):
            for r in ((1, 1, 1), (2, 2, 2), (2, 2, 0)):
                size = (2 * r[2] + 1, 2 * r[1] + 1, 2 * r[0] + 1)
                cases.append((f"median radius {r} {border}", "filter.median",
                              f"radius: {r}, border: {border}",
                              lambda size=size, mode=mode: nd.median_filter(vol, size=size, mode=mode)))
        cases.append(("threshold [1000, 2000] to u8", "filter.threshold",
                      "lower: Some(1000.0), upper: Some(2000.0)",
                      lambda: ((vol >= 1000) & (vol <= 2000)).astype(np.uint8)))
        for name, type_id, params, reference in cases:
            runs = [run_voxflow(exe, d, type_id, params) for _ in range(a.repeats)]
            ms = statistics.median(r[0] for r in runs)
            got = read_nrrd(runs[-1][1], vol.shape)
            ref_ms, want = timed(reference, a.repeats)
            differ = int((got != want).sum())
            bad += differ
            print(f"{name:40} {ms:11.1f} {ref_ms:13.1f} {ref_ms / ms:6.1f} {differ:7d}")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
