#!/usr/bin/env python3
"""Times VTK's vtkFlyingEdges3D (and scikit-image's Lewiner marching cubes) on the volumes that
`voxflow bench isosurface` uses, so the numbers can be put side by side:

- Marschner-Lobb (fM = 6, alpha = 0.25, on [-1, 1]^3, f32, isovalue 0.5), n^3 samples;
- the MNI152 T1 template (uint8, 197x233x189, from $VOXFLOW_DATA or ../shared/data) at
  isovalues 120 and 170 (skipped with a message when the file is absent).

Flying Edges runs with normals, scalars and gradients off (and once more with normals on, for
reference), on 1 and 2 threads (vtkSMPTools, STDThread backend), median of several runs.
With --voxflow BIN, the same process then runs `BIN bench isosurface` on the same volumes
(MNI and Marschner-Lobb n^3 only) and prints one table of both, back to back.

    pip install vtk numpy nibabel            # scikit-image optional (SKIP_SKIMAGE=1 skips it)
    python3 benches/compare_vtk.py 512
    python3 benches/compare_vtk.py 512 --voxflow target/release/voxflow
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


results = []  # (scene, iso, who, threads, ms, cpu ms, triangles, vertices)


def run_fe(scene, img, iso):
    for normals in (False, True):
        for t in threads:
            ms, cpu, tris, verts = time_fe(img, iso, t, normals, args.repeats)
            who = "vtkFlyingEdges3D" + (" +normals" if normals else "")
            print(f"{who} {scene} iso={iso} threads={t} median {ms:.1f} ms (cpu {cpu:.1f} ms) "
                  f"triangles {tris} vertices {verts}", flush=True)
            results.append((scene, iso, who, t, ms, cpu, tris, verts))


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
        run_fe("mni152", img, iso)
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
    run_fe(f"marschner_lobb{n}", img, 0.5)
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

# --- voxflow, same volumes, right after ---
if args.voxflow:
    with tempfile.TemporaryDirectory() as out:
        env = dict(os.environ, VOXFLOW_DATA=data_dir,
                   VOXFLOW_BENCH_FIELDS="mni152" + ("" if args.no_ml else ",marschner_lobb"),
                   VOXFLOW_BENCH_SIZES=str(n), VOXFLOW_BENCH_METHODS="mc")
        subprocess.run([args.voxflow, "bench", "isosurface", "--out", out], env=env, check=True,
                       stdout=subprocess.DEVNULL)
        with open(os.path.join(out, "isosurface.csv")) as fh:
            for row in csv.DictReader(fh):
                if row["method"] not in ("mc", "mc+index"):
                    continue
                scene = row["field"] + ("" if row["field"] == "mni152" else row["n"])
                results.append((scene, float(row["isovalue"]), "voxflow " + row["method"],
                                int(row["threads"]), float(row["ms"]),
                                float(row.get("cpu_ms", "nan")), int(row["triangles"]),
                                int(row["vertices"])))

    # Two ratios: to FE without normals (its fastest) and to FE computing normals (the same
    # work as voxflow's gradient normals).
    print("\n| scene | iso | who | threads | median ms | cpu ms | triangles | vertices "
          "| ms / FE same threads | ms / FE+normals same threads |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    fe = {(s, i, t): ms for (s, i, w, t, ms, _, _, _) in results if w == "vtkFlyingEdges3D"}
    fen = {(s, i, t): ms for (s, i, w, t, ms, _, _, _) in results
           if w == "vtkFlyingEdges3D +normals"}
    for (s, i, w, t, ms, cpu, tr, ve) in sorted(results, key=lambda r: (r[0], r[1], r[2], r[3])):
        ratio = ms / fe[(s, i, t)] if (s, i, t) in fe else float("nan")
        ratio_n = ms / fen[(s, i, t)] if (s, i, t) in fen else float("nan")
        print(f"| {s} | {i:g} | {w} | {t} | {ms:.1f} | {cpu:.1f} | {tr} | {ve} | {ratio:.2f} "
              f"| {ratio_n:.2f} |")
sys.stdout.flush()
