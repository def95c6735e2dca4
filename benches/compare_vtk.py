#!/usr/bin/env python3
"""Times VTK's vtkFlyingEdges3D (and scikit-image's Lewiner marching cubes) on the volumes that
`voxflow bench isosurface` uses, so the numbers can be put side by side:

- Marschner-Lobb (fM = 6, alpha = 0.25, on [-1, 1]^3, f32, isovalue 0.5), n^3 samples;
- the MNI152 T1 template (uint8, 197x233x189, from $VOXFLOW_DATA or ../shared/data) at
  isovalues 120 and 170 (skipped with a message when the file is absent).

Flying Edges runs with normals, scalars and gradients off (and once more with normals on, for
reference), on 1 and 2 threads (vtkSMPTools, STDThread backend), median of several runs.
With --voxflow BIN, voxflow runs beside it: `BIN bench isosurface` in serve mode
(VOXFLOW_BENCH_SERVE=1) holds the same volume and answers one extraction (marching cubes,
gradient normals, no index: the node's first run) per request, so that every voxflow run
comes right after a Flying Edges run of the same isovalue and thread count. These machines
change speed by 1.5-3x from one minute to the next; pairs a few milliseconds apart see the same
speed. At two threads voxflow also runs two one-thread extractions at once, one per thread:
twice one run's work over their time is the most two threads can give for this work on this
machine (no split and no join, only what two busy cores cost each other), printed beside
the two-over-one ratios, which are taken repeat by repeat (the thread counts take turns in
every repeat). Each timed run comes right after an untimed run of the same
program (after Flying Edges, voxflow's next run was up to 1.7x slower than its steady
state, the caches and TLB swept by the other program's run). The tables give, per round,
medians and their ratios (median and range over the rounds,
--rounds R), and the median of the run-by-run ratios over all rounds.

    pip install vtk numpy nibabel            # scikit-image optional (SKIP_SKIMAGE=1 skips it)
    python3 benches/compare_vtk.py 512
    python3 benches/compare_vtk.py 512 --voxflow target/release/voxflow --rounds 3

On Marschner-Lobb, the error beside the time: the distance of Flying Edges' vertices and of
voxflow's (its mesh exported once, untimed) to the true surface, both by one numpy port of
voxflow's bench metric (bounded Newton steps onto the surface, then a slide to the closest
point), in voxels.

Any NIfTI volume (frame 0 of a 4D one; its own voxel type, or f32 where the header rescales)
can be added with --volume FILE (repeatable) and its isovalues with --iso; --no-mni and
--no-ml leave the built-in scenes out:

    python3 benches/compare_vtk.py --no-ml --no-mni --volume ct.nii.gz --iso 300,1200 \
        --voxflow target/release/voxflow --rounds 3
"""
import argparse
import os
import sys
import time

import numpy as np
import vtk  # noqa: E402
from vtk.util import numpy_support  # noqa: E402

from voxflow_serve import Server  # noqa: E402 (beside this script)

ap = argparse.ArgumentParser()
ap.add_argument("n", nargs="?", type=int, default=512, help="Marschner-Lobb samples per axis")
ap.add_argument("--threads", default="1,2", help="thread counts, comma-separated")
ap.add_argument("--repeats", type=int, default=9)
ap.add_argument("--voxflow", help="voxflow binary: also run its isosurface bench, same volumes")
ap.add_argument("--no-ml", action="store_true", help="leave Marschner-Lobb out")
ap.add_argument("--no-mni", action="store_true", help="leave the MNI152 template out")
ap.add_argument("--volume", action="append", default=[],
                help="a NIfTI file to time as well (repeatable); needs --iso")
ap.add_argument("--iso", help="isovalues for --volume, comma-separated")
ap.add_argument("--rounds", type=int, default=1,
                help="repeat every block (FE, then voxflow) this many times")
args = ap.parse_args()
threads = [int(t) for t in args.threads.split(",")]
if args.volume and not args.iso:
    ap.error("--volume needs --iso")
vol_isos = [float(v) for v in args.iso.split(",")] if args.iso else []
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


def fe_once(img, iso, normals):
    """One Flying Edges run (a fresh filter, as a user's pipeline would make): wall ms, cpu ms,
    triangles, vertices."""
    fe = vtk.vtkFlyingEdges3D()
    fe.SetInputData(img)
    fe.SetValue(0, iso)
    fe.SetComputeNormals(normals)
    fe.SetComputeScalars(False)
    fe.SetComputeGradients(False)
    t, c = time.perf_counter(), time.process_time()
    fe.Update()
    ms, cpu = (time.perf_counter() - t) * 1e3, (time.process_time() - c) * 1e3
    out = fe.GetOutput()
    return ms, cpu, out.GetNumberOfCells(), out.GetNumberOfPoints()


results = []  # (round, scene, iso, who, threads, ms, cpu ms, triangles, vertices)
pairs = {}  # (scene, iso, threads) -> voxflow / FE of the same repeat, over all rounds
together = {}  # (scene, iso) -> ms of two one-thread voxflow runs at once, run by run
scaling = {}  # (scene, iso, who) -> one thread over two threads of the same repeat


def run_block(scene, field, img, iso, volume=None):
    """Per round, repeat by repeat and in each repeat thread count by thread count: Flying
    Edges without and with normals, then voxflow right after them (same isovalue, same thread
    count). Thread counts take turns within each repeat, so that two over one is also taken
    repeat by repeat, a few tens of milliseconds apart."""
    vf = Server(args.voxflow, field=field, size=n, volume=volume) if args.voxflow else None
    for r in range(args.rounds):
        whos = ["vtkFlyingEdges3D", "vtkFlyingEdges3D +normals"] + (["voxflow mc"] if vf else [])
        runs = {(who, t): [] for who in whos for t in threads}
        for _ in range(args.repeats):
            for t in threads:
                vtk.vtkSMPTools.Initialize(t)
                # Each timed run right after an untimed one of the same program, so that
                # neither is timed in the caches the other one just swept.
                for normals in (False, True):
                    who = "vtkFlyingEdges3D" + (" +normals" if normals else "")
                    fe_once(img, iso, normals)
                    runs[(who, t)].append(fe_once(img, iso, normals))
                if vf:
                    vf.once(iso, t)
                    runs[("voxflow mc", t)].append(vf.once(iso, t))
                    pairs.setdefault((scene, iso, t), []).append(
                        runs[("voxflow mc", t)][-1][0] / runs[("vtkFlyingEdges3D", t)][-1][0])
                    if t == 2:
                        # Two one-thread extractions at once (right after voxflow's own
                        # run): the most two threads can give for this work here.
                        together.setdefault((scene, iso), []).append(vf.once(iso, "pair")[0])
            if 1 in threads and 2 in threads:
                for who in whos:
                    one, two = runs[(who, 1)][-1][0], runs[(who, 2)][-1][0]
                    scaling.setdefault((scene, iso, who), []).append(one / two)
                    if who == "voxflow mc":
                        scaling.setdefault((scene, iso, "voxflow mc, two one-thread runs at "
                                            "once (the ceiling)"), []).append(
                            2 * one / together[(scene, iso)][-1])
        for (who, t), rs in runs.items():
            ms, cpu = median([x[0] for x in rs]), median([x[1] for x in rs])
            tris, verts = rs[-1][2], rs[-1][3]
            print(f"round {r + 1}: {who} {scene} iso={iso} threads={t} median {ms:.1f} ms "
                  f"(cpu {cpu:.1f} ms) triangles {tris} vertices {verts}", flush=True)
            results.append((r, scene, iso, who, t, ms, cpu, tris, verts))
    if vf:
        vf.close()


def ml_value(p, fm, alpha):
    r = np.sqrt(p[:, 0] ** 2 + p[:, 1] ** 2)
    rho = alpha * (1 + np.cos(2 * np.pi * fm * np.cos(np.pi * r / 2)))
    return (1 - np.sin(np.pi * p[:, 2] / 2) + rho) / (2 * (1 + alpha))


def ml_distance(pts, fm, alpha, iso, voxel):
    """Distance of each point to {ML = iso}, as voxflow's bench measures it
    (modules/surface/accuracy.rs, newton_distance): damped Newton steps of at most a quarter
    voxel, each kept only where |ML - iso| falls, then slides along the surface toward the
    point while that brings the surface point nearer. Every point found lies on the surface, so
    each distance is an upper bound, exact at the closest point."""
    g = lambda q: ml_value(q, fm, alpha) - iso  # noqa: E731
    e = voxel * 0.25 * 1e-4

    def grad(q):
        out = np.empty_like(q)
        for a in range(3):
            d = np.zeros(3)
            d[a] = e
            out[:, a] = (g(q + d) - g(q - d)) / (2 * e)
        return out

    step_max, tol = 0.25 * voxel, 0.25 * voxel * 1e-10

    def project(q):
        q = q.copy()
        v = g(q)
        for _ in range(200):
            gr = grad(q)
            l2 = np.maximum((gr * gr).sum(1), 1e-300)
            todo = np.abs(v) / np.sqrt(l2) >= tol
            if not todo.any():
                break
            s_ = v / l2
            length = np.abs(s_) * np.sqrt(l2)
            s_ = np.where(length > step_max, s_ * step_max / np.maximum(length, 1e-300), s_)
            s_ = np.where(todo, s_, 0.0)
            for _ in range(40):  # halve until |g| falls
                nxt = q - s_[:, None] * gr
                w = g(nxt)
                ok = (np.abs(w) < np.abs(v)) | ~todo
                q = np.where(ok[:, None] & todo[:, None], nxt, q)
                v = np.where(ok & todo, w, v)
                todo = todo & ~ok
                if not todo.any():
                    break
                s_ = np.where(todo, s_ * 0.5, 0.0)
        return q

    q = project(pts)
    best = np.linalg.norm(pts - q, axis=1)
    step = np.ones(len(pts))
    for _ in range(50):
        gr = grad(q)
        nrm = gr / np.maximum(np.linalg.norm(gr, axis=1), 1e-300)[:, None]
        d = pts - q
        t = (d - (d * nrm).sum(1)[:, None] * nrm) * step[:, None]
        q2 = project(q + t)
        d2 = np.linalg.norm(pts - q2, axis=1)
        better = d2 < best
        q = np.where(better[:, None], q2, q)
        best = np.where(better, d2, best)
        step = np.where(better, step, step * 0.5)
        if (step < 1e-6).all():
            break
    return best


def voxflow_mesh_points(binary, n):
    """The vertices of voxflow's marching cubes on the same Marschner-Lobb samples (a project
    run once, untimed, exporting a PLY), or None when that fails."""
    import subprocess
    import tempfile

    d = tempfile.mkdtemp(prefix="compare-vtk-")
    proj = os.path.join(d, "ml.ron")
    with open(proj, "w") as fh:
        fh.write(
            "Project(format_version: 1, nodes: ["
            f'Node(id: 1, name: "field", type_id: "source.analytic", type_version: 1, params: (dims: ({n}, {n}, {n}))),'
            'Node(id: 2, name: "iso", type_id: "surface.isosurface", type_version: 1, params: (isovalue: 0.5)),'
            'Node(id: 3, name: "ply", type_id: "io.export_mesh", type_version: 1, params: (path: "ml.ply", format: Ply))],'
            'links: [Link(from: (1, "field"), to: (2, "field")), Link(from: (2, "mesh"), to: (3, "mesh"))])\n')
    r = subprocess.run([binary, "run", proj, "--out", d], capture_output=True, text=True)
    ply = os.path.join(d, "ml.ply")
    if r.returncode != 0 or not os.path.isfile(ply):
        print(f"voxflow's mesh for the accuracy row: run failed: {r.stderr.strip()}")
        return None
    with open(ply, "rb") as fh:
        head = b""
        while not head.endswith(b"end_header\n"):
            line = fh.readline()
            if not line:
                print("voxflow's mesh for the accuracy row: a PLY without end_header")
                return None
            head += line
        lines = head.split(b"\n")
        nv = int(next(ln for ln in lines if ln.startswith(b"element vertex")).split()[2])
        vprops = []  # the vertex element's property types, in order
        in_vertex = False
        for ln in lines:
            if ln.startswith(b"element"):
                in_vertex = ln.startswith(b"element vertex")
            elif ln.startswith(b"property") and in_vertex:
                vprops.append(ln.split()[1])
        if b"format ascii" in head:
            return np.loadtxt(fh, max_rows=nv)[:, :3].astype(np.float64)
        order = "<" if b"binary_little_endian" in head else ">"
        kinds = {b"float": "f4", b"float32": "f4", b"double": "f8", b"float64": "f8",
                 b"uchar": "u1", b"uint8": "u1", b"int": "i4", b"uint": "u4"}
        dt = np.dtype([(f"p{i}", order + kinds[t]) for i, t in enumerate(vprops)])
        v = np.frombuffer(fh.read(nv * dt.itemsize), dtype=dt, count=nv)
        return np.stack([v["p0"], v["p1"], v["p2"]], axis=1).astype(np.float64)


# --- MNI152 T1, uint8 ---
data_dir = os.environ.get("VOXFLOW_DATA") or os.path.join(
    os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "data")
mni_path = os.path.join(data_dir, "mni152_t1_1mm.nii.gz")


def load_nifti(path):
    """Frame 0 of a NIfTI file as vtkImageData: the stored type, f32 where the header rescales
    (as voxflow reads it)."""
    import nibabel as nib

    nii = nib.load(path)
    vol = np.asanyarray(nii.dataobj)
    if vol.ndim == 4:
        vol = vol[..., 0]
    if vol.dtype.kind == "f":
        vol = vol.astype(np.float32)
    vol = vol.astype(vol.dtype.newbyteorder("="))
    return vol, image(vol, [float(z) for z in nii.header.get_zooms()[:3]],
                      nii.affine[:3, 3].tolist())


if args.no_mni:
    pass
elif os.path.isfile(mni_path):
    vol, img = load_nifti(mni_path)
    assert vol.dtype == np.uint8, vol.dtype
    for iso in (120.0, 170.0):
        run_block("mni152", "none", img, iso, volume=mni_path)
    del img
else:
    print(f"skipped: {mni_path} not found (set VOXFLOW_DATA): the MNI scene is left out")

# --- volumes from the command line ---
for path in args.volume:
    vol, img = load_nifti(path)
    # The scene name voxflow gives it: the file name up to its first dot.
    scene = os.path.basename(path).split(".")[0].replace(",", "_")
    print(f"{path}: {vol.shape} {vol.dtype}, values {vol.min()}..{vol.max()}", flush=True)
    for iso in vol_isos:
        run_block(scene, "none", img, iso, volume=os.path.abspath(path))
    del img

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
    # Error beside the time: both meshes measured by one metric against the true surface.
    fe = vtk.vtkFlyingEdges3D()
    fe.SetInputData(img)
    fe.SetValue(0, 0.5)
    fe.SetComputeNormals(False)
    fe.Update()
    fe_pts = numpy_support.vtk_to_numpy(fe.GetOutput().GetPoints().GetData()).astype(np.float64)
    rows = [("vtkFlyingEdges3D", fe_pts)]
    if args.voxflow:
        vf_pts = voxflow_mesh_points(args.voxflow, n)
        if vf_pts is not None:
            rows.append(("voxflow mc", vf_pts))
    for who, pts in rows:
        d = ml_distance(pts, fm, alpha, 0.5, h) / h
        print(f"accuracy: {who} marschner_lobb{n} iso=0.5 vertices {len(pts)}: distance to the "
              f"true surface mean {d.mean():.4f} max {d.max():.4f} voxels", flush=True)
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
    # Every voxflow run over the Flying Edges run just before it.
    print("\n| scene | iso | threads | voxflow / FE, run by run: median (quartiles) | pairs |")
    print("|---|---|---|---|---|")
    for (s, i, t), rs in sorted(pairs.items()):
        rs = sorted(rs)
        q = lambda f: rs[min(len(rs) - 1, int(f * len(rs)))]  # noqa: E731
        print(f"| {s} | {i:g} | {t} | {mid(rs):.2f} ({q(0.25):.2f}–{q(0.75):.2f}) | {len(rs)} |")
    # Two threads over one, repeat by repeat, for voxflow mc and FE.
    if scaling:
        print("\n| scene | iso | who | 2 threads over 1, run by run: median (quartiles) | pairs |")
        print("|---|---|---|---|---|")
        for (s, i, w), rs in sorted(scaling.items()):
            rs = sorted(rs)
            q = lambda f: rs[min(len(rs) - 1, int(f * len(rs)))]  # noqa: E731
            print(f"| {s} | {i:g} | {w} | {mid(rs):.2f} ({q(0.25):.2f}–{q(0.75):.2f}) "
                  f"| {len(rs)} |")
sys.stdout.flush()
