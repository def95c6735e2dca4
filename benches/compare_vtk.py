#!/usr/bin/env python3
"""Times VTK's vtkFlyingEdges3D and scikit-image's Lewiner marching cubes on the volume that
`voxflow bench isosurface` uses (Marschner-Lobb, fM = 6, alpha = 0.25, on [-1, 1]^3, f32,
isovalue 0.5), one thread, median of 7 runs, so the numbers can be put side by side.

    pip install vtk scikit-image numpy
    python3 benches/compare_vtk.py 512
    cargo run --release -- bench isosurface --out out/bench-isosurface   # voxflow's rows
"""
import os
import sys
import time

import numpy as np

n = int(sys.argv[1]) if len(sys.argv) > 1 else 512
x = np.linspace(-1.0, 1.0, n)
X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
r = np.sqrt(X * X + Y * Y)
fm, alpha = 6.0, 0.25
f = ((1 - np.sin(np.pi * Z / 2) + alpha * (1 + np.cos(2 * np.pi * fm * np.cos(np.pi * r / 2))))
     / (2 * (1 + alpha))).astype(np.float32)
del X, Y, Z, r


def median(ts):
    return sorted(ts)[len(ts) // 2]


import vtk  # noqa: E402
from vtk.util import numpy_support  # noqa: E402

img = vtk.vtkImageData()
img.SetDimensions(n, n, n)
h = 2.0 / (n - 1)
img.SetSpacing(h, h, h)
img.SetOrigin(-1.0, -1.0, -1.0)
arr = numpy_support.numpy_to_vtk(np.ascontiguousarray(f.transpose(2, 1, 0)).ravel(), deep=1)
img.GetPointData().SetScalars(arr)
vtk.vtkSMPTools.Initialize(1)
for normals in (False, True):
    ts = []
    for _ in range(7):
        fe = vtk.vtkFlyingEdges3D()
        fe.SetInputData(img)
        fe.SetValue(0, 0.5)
        fe.SetComputeNormals(normals)
        t = time.perf_counter()
        fe.Update()
        ts.append((time.perf_counter() - t) * 1e3)
    out = fe.GetOutput()
    print(f"vtkFlyingEdges3D n={n} normals={normals} threads=1 median {median(ts):.1f} ms "
          f"triangles {out.GetNumberOfCells()} vertices {out.GetNumberOfPoints()}")

if os.environ.get("SKIP_SKIMAGE") != "1":
    from skimage import measure

    ts = []
    for _ in range(3):
        t = time.perf_counter()
        verts, faces, _, _ = measure.marching_cubes(f, 0.5, method="lewiner")
        ts.append((time.perf_counter() - t) * 1e3)
    print(f"skimage marching_cubes (lewiner) n={n} median {median(ts):.1f} ms "
          f"triangles {len(faces)} vertices {len(verts)}")
