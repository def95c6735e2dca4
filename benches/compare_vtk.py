#!/usr/bin/env python3
"""Times VTK's vtkFlyingEdges3D (and scikit-image's Lewiner marching cubes) on the volumes that
`voxflow bench isosurface` uses, so the numbers can be put side by side:

- Marschner-Lobb (fM = 6, alpha = 0.25, on [-1, 1]^3, f32, isovalue 0.5), n^3 samples;
- the MNI152 T1 template (uint8, 197x233x189, from $VOXFLOW_DATA or ../shared/data) at
  isovalues 120 and 170 (skipped with a message when the file is absent).

Flying Edges runs with normals, scalars and gradients off (and once more with normals on, for
reference), on 1 and 2 threads (vtkSMPTools, STDThread backend), median of several runs.
With --voxflow BIN, `BIN bench isosurface` runs on the same volume, isovalue and thread count
right after Flying Edges, block by block (scene, isovalue, threads), so that both see the
same minutes of a noisy machine; with --rounds R every block is repeated R times and the
table gives the median over the rounds of each round's ratio, with their range.

    pip install vtk numpy nibabel            # scikit-image optional (SKIP_SKIMAGE=1 skips it)
    python3 benches/compare_vtk.py 512
    python3 benches/compare_vtk.py 512 --voxflow target/release/voxflow --rounds 3
"""
import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import vtk  # noqa: E402
from vtk.util import numpy_support  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("n", nargs="?", type=int, default=512, help="Marschner-Lobb samples per axis")
ap.add_argument("--threads", default="1,2", help="thread counts, comma-separated")
ap.add_argument("--repeats", type=int, default=9)
ap.add_argument("--voxflow", help="voxflow binary: also run its isosurface bench, same volumes")
ap.add_argument("--no-ml", action="store_true", help="MNI only")
ap.add_argument("--rounds", type=int, default=1,
                help="repeat every block (FE, then voxflow) this many times")
args = ap.parse_args()
threads = [int(t) for t in args.threads.split(",")]
n = args.n


def median(ts):
    return sorted(ts)[len(ts) // 2]


def image(f_xyz, spacing, origin):
    """vtkImageData from a numpy array indexed [x, y, z] (x fastest in VTK's memory order)."""
    img = vtk.vtkImageData()
    img.SetDimensions(*f_xyz.shape)
    img.SetSpacing(*spacing)
    img.SetOrigin(*origin)
    flat = np.ascontiguousarray(f_xyz.transpose(2, 1, 0)).ravel()
    img.GetPointData().SetScalars(numpy_support.numpy_to_vtk(flat, deep=1))
    return img


vtk.vtkSMPTools.SetBackend("STDThread")


def time_fe(img, iso, nthreads, normals, repeats):
    vtk.vtkSMPTools.Initialize(nthreads)
    ts, cs = [], []
    for _ in range(repeats):
        fe = vtk.vtkFlyingEdges3D()
        fe.SetInputData(img)
        fe.SetValue(0, iso)
        fe.SetComputeNormals(normals)
        fe.SetComputeScalars(False)
        fe.SetComputeGradients(False)
        t, c = time.perf_counter(), time.process_time()
        fe.Update()
        ts.append((time.perf_counter() - t) * 1e3)
        cs.append((time.process_time() - c) * 1e3)
    out = fe.GetOutput()
    return median(ts), median(cs), out.GetNumberOfCells(), out.GetNumberOfPoints()


results = []  # (round, scene, iso, who, threads, ms, cpu ms, triangles, vertices)


def time_voxflow(field, iso, t):
    """`voxflow bench isosurface` on one field, isovalue and thread count: rows (who, ms, cpu ms,
    triangles, vertices) for `mc` and (MNI) `mc+index`."""
    with tempfile.TemporaryDirectory() as out:
        env = dict(os.environ, VOXFLOW_DATA=data_dir, VOXFLOW_BENCH_FIELDS=field,
                   VOXFLOW_BENCH_SIZES=str(n), VOXFLOW_BENCH_METHODS="mc",
                   VOXFLOW_BENCH_THREADS=str(t), VOXFLOW_BENCH_MNI_ISO=f"{iso:g}")
        subprocess.run([args.voxflow, "bench", "isosurface", "--out", out], env=env, check=True,
                       stdout=subprocess.DEVNULL)
        rows = []
        with open(os.path.join(out, "isosurface.csv")) as fh:
            for row in csv.DictReader(fh):
                if row["method"] in ("mc", "mc+index") and int(row["threads"]) == t \
                        and float(row["isovalue"]) == iso:
                    rows.append(("voxflow " + row["method"], float(row["ms"]),
                                 float(row.get("cpu_ms", "nan")), int(row["triangles"]),
                                 int(row["vertices"])))
        return rows


def run_block(scene, field, img, iso):
    """Per round and thread count: Flying Edges without and with normals, then voxflow."""
    for r in range(args.rounds):
        for t in threads:
            for normals in (False, True):
                ms, cpu, tris, verts = time_fe(img, iso, t, normals, args.repeats)
                who = "vtkFlyingEdges3D" + (" +normals" if normals else "")
                print(f"round {r + 1}: {who} {scene} iso={iso} threads={t} median {ms:.1f} ms "
                      f"(cpu {cpu:.1f} ms) triangles {tris} vertices {verts}", flush=True)
                results.append((r, scene, iso, who, t, ms, cpu, tris, verts))
            if args.voxflow:
                for (who, ms, cpu, tris, verts) in time_voxflow(field, iso, t):
                    print(f"round {r + 1}: {who} {scene} iso={iso} threads={t} median "
                          f"{ms:.1f} ms (cpu {cpu:.1f} ms)", flush=True)
                    results.append((r, scene, iso, who, t, ms, cpu, tris, verts))


# --- MNI152 T1, uint8 ---
data_dir = os.environ.get("VOXFLOW_DATA") or os.path.join(
    os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "data")
mni_path = os.path.join(data_dir, "mni152_t1_1mm.nii.gz")
if os.path.isfile(mni_path):
    import nibabel as nib

    nii = nib.load(mni_path)
    vol = np.asarray(nii.dataobj)
    assert vol.dtype == np.uint8, vol.dtype
    img = image(vol, [float(z) for z in nii.header.get_zooms()[:3]], nii.affine[:3, 3].tolist())
    for iso in (120.0, 170.0):
        run_block("mni152", "mni152", img, iso)
    del img
else:
    print(f"skipped: {mni_path} not found (set VOXFLOW_DATA): the MNI scene is left out")

# --- Marschner-Lobb, f32 ---
if not args.no_ml:
    x = np.linspace(-1.0, 1.0, n)
    X, Y = np.meshgrid(x, x, indexing="ij")
    fm, alpha = 6.0, 0.25
    rho = alpha * (1 + np.cos(2 * np.pi * fm * np.cos(np.pi * np.sqrt(X * X + Y * Y) / 2)))
    # Slice by slice in z (f64 then rounded to f32, as voxflow samples it), ~n^3 f32 of memory.
    f = np.empty((n, n, n), dtype=np.float32)
    for k in range(n):
        f[:, :, k] = (1 - np.sin(np.pi * x[k] / 2) + rho) / (2 * (1 + alpha))
    del X, Y, rho
    h = 2.0 / (n - 1)
    img = image(f, [h, h, h], [-1.0, -1.0, -1.0])
    run_block(f"marschner_lobb{n}", "marschner_lobb", img, 0.5)
    del img
    if os.environ.get("SKIP_SKIMAGE") != "1":
        try:
            from skimage import measure

            ts = []
            for _ in range(3):
                t = time.perf_counter()
                verts, faces, _, _ = measure.marching_cubes(f, 0.5, method="lewiner")
                ts.append((time.perf_counter() - t) * 1e3)
            print(f"skimage marching_cubes (lewiner) n={n} median {median(ts):.1f} ms "
                  f"triangles {len(faces)} vertices {len(verts)}")
        except ImportError:
            print("scikit-image not installed: its row is left out")
    del f

# --- the table: per (scene, iso, who, threads) the median over the rounds; ratios are taken
# within each round (against FE of the same round), then their median and range ---
if args.voxflow:
    from collections import defaultdict
    from statistics import median as mid  # the middle two averaged for an even count

    by = defaultdict(dict)  # (scene, iso, who, threads) -> round -> row
    for (r, s, i, w, t, ms, cpu, tr, ve) in results:
        by[(s, i, w, t)][r] = (ms, cpu, tr, ve)

    def ratio(key, base):
        rs = [by[key][r][0] / by[base][r][0] for r in by[key] if r in by.get(base, {})]
        if not rs:
            return "nan"
        m = f"{mid(rs):.2f}"
        return m if len(rs) == 1 else f"{m} ({min(rs):.2f}–{max(rs):.2f})"

    print(f"\n{args.rounds} round(s); ratios are each round's voxflow over that round's FE: "
          "median (range)")
    print("\n| scene | iso | who | threads | median ms | cpu ms | triangles | vertices "
          "| ms / FE same threads | ms / FE+normals same threads |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for key in sorted(by, key=lambda k: (k[0], k[1], k[2], k[3])):
        (s, i, w, t) = key
        rows = list(by[key].values())
        ms = mid([x[0] for x in rows])
        cpu = mid([x[1] for x in rows])
        tr, ve = rows[0][2], rows[0][3]
        print(f"| {s} | {i:g} | {w} | {t} | {ms:.1f} | {cpu:.1f} | {tr} | {ve} "
              f"| {ratio(key, (s, i, 'vtkFlyingEdges3D', t))} "
              f"| {ratio(key, (s, i, 'vtkFlyingEdges3D +normals', t))} |")
    # Two threads over one, per round, for voxflow mc and FE.
    if 1 in threads and 2 in threads:
        print("\n| scene | iso | who | 2 threads over 1, median (range) |")
        print("|---|---|---|---|")
        for (s, i, w, t) in sorted(k for k in by if k[3] == 1):
            a, b = by[(s, i, w, 1)], by.get((s, i, w, 2), {})
            rs = [a[r][0] / b[r][0] for r in a if r in b]
            if rs:
                print(f"| {s} | {i:g} | {w} | {mid(rs):.2f} ({min(rs):.2f}–{max(rs):.2f}) |")
sys.stdout.flush()
