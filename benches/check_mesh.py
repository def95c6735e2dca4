#!/usr/bin/env python3
"""An independent check of an exported mesh (binary little-endian PLY, as `io.export_mesh`
writes it), written apart from voxflow's own Rust census so that the two can disagree:

- non-finite positions, degenerate triangles (a repeated index or zero area), duplicate
  triangles (the same three vertices in any order), duplicate vertices (the same position);
- edges used by more than two triangles (non-manifold), boundary edges (used once) and of
  those the ones *not* on the volume's border, edges whose two triangles run them the same way
  (inconsistent orientation), vertices whose triangles form more than one fan (non-manifold
  vertices), unused vertices.

With a volume's `voxflow info FILE --json` as the second argument, positions are taken back
to index space (origin, direction, spacing), and a boundary edge counts as on the border when
both its ends lie within 1e-3 voxel of a face of the volume's box. Exit status 1 when any
defect is found (unused and duplicate vertices are reported, not counted as defects).

    pip install numpy scipy
    voxflow info volume.nii.gz --json > info.json
    voxflow run project.ron --out out            # with an io.export_mesh to out/mesh.ply
    python3 benches/check_mesh.py out/mesh.ply info.json
"""
import json
import sys

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

PLY_TYPES = {"float": "<f4", "float32": "<f4", "double": "<f8", "float64": "<f8",
             "uchar": "u1", "uint8": "u1", "char": "i1", "int8": "i1",
             "short": "<i2", "int16": "<i2", "ushort": "<u2", "uint16": "<u2",
             "int": "<i4", "int32": "<i4", "uint": "<u4", "uint32": "<u4"}


def read_ply(path):
    data = open(path, "rb").read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    if "format binary_little_endian 1.0" not in header:
        sys.exit(f"{path}: only binary little-endian PLY is read here")
    elements = []
    for line in header:
        p = line.split()
        if p and p[0] == "element":
            elements.append((p[1], int(p[2]), []))
        elif p and p[0] == "property":
            elements[-1][2].append(p[1:])
    off, pos, tri = end, None, None
    for name, n, props in elements:
        if props[0][0] == "list":
            _, count_t, index_t, _ = props[0]
            dt = np.dtype([("n", PLY_TYPES[count_t]), ("i", PLY_TYPES[index_t], 3)])
            if len(props) != 1:
                sys.exit(f"{path}: element {name}: one list property expected")
        else:
            dt = np.dtype([(p[1], PLY_TYPES[p[0]]) for p in props])
        arr = np.frombuffer(data, dt, n, off)
        off += n * dt.itemsize
        if name == "vertex":
            pos = np.stack([arr["x"], arr["y"], arr["z"]], 1).astype(np.float64)
        elif name == "face":
            if not (arr["n"] == 3).all():
                sys.exit(f"{path}: a face that is not a triangle")
            tri = arr["i"].astype(np.int64)
    return pos, tri


def census(V, F, lo=None, hi=None):
    r = {"vertices": len(V), "triangles": len(F)}
    r["nonfinite"] = int((~np.isfinite(V)).any(1).sum())
    repeated = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 0] == F[:, 2])
    area2 = np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    r["degenerate"] = int((repeated | ~(area2 > 0)).sum())
    _, c = np.unique(np.sort(F, 1), axis=0, return_counts=True)
    r["duplicate_triangles"] = int((c > 1).sum())
    _, c = np.unique(V, axis=0, return_counts=True)
    r["duplicate_vertices"] = int((c > 1).sum())
    # Directed edges in triangle order: (0,1), (1,2), (2,0).
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    Es = np.sort(E, 1)
    ue, inverse, count = np.unique(Es, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    r["nonmanifold_edges"] = int((count > 2).sum())
    boundary = ue[count == 1]
    r["boundary_edges"] = len(boundary)
    if lo is not None and len(boundary):
        def on_border(P):
            return ((np.abs(P - lo) < 1e-3) | (np.abs(P - hi) < 1e-3)).any(1)
        inner = ~(on_border(V[boundary[:, 0]]) & on_border(V[boundary[:, 1]]))
        r["boundary_edges_inside"] = int(inner.sum())
    else:
        r["boundary_edges_inside"] = 0 if lo is not None else None
    # An edge of two triangles is consistently oriented when it runs once each way.
    forward = (E[:, 0] < E[:, 1]).astype(np.int64)
    fwd_count = np.bincount(inverse, weights=forward, minlength=len(ue))
    r["misoriented_edges"] = int(((count == 2) & (fwd_count != 1)).sum())
    # Fans: the corners (triangle, vertex) around a vertex joined across each two-triangle edge.
    nt = len(F)
    tri_of = np.tile(np.arange(nt), 3)
    pair = count[inverse] == 2
    order = np.argsort(inverse[pair], kind="stable")
    idx = np.nonzero(pair)[0][order]
    e1, e2 = idx[0::2], idx[1::2]
    t1, t2 = tri_of[e1], tri_of[e2]

    def corner(t, v):
        return np.where(F[t, 0] == v, 3 * t, np.where(F[t, 1] == v, 3 * t + 1, 3 * t + 2))

    rows, cols = [], []
    for v in (Es[e1, 0], Es[e1, 1]):
        rows.append(corner(t1, v))
        cols.append(corner(t2, v))
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(3 * nt, 3 * nt))
    _, label = connected_components(graph, directed=False)
    fans = np.unique(np.stack([F.ravel(), label]), axis=1)[0]
    per_vertex = np.bincount(fans, minlength=len(V))
    r["nonmanifold_vertices"] = int((per_vertex > 1).sum())
    r["unused_vertices"] = int((per_vertex == 0).sum())
    return r


def main():
    if len(sys.argv) not in (2, 3):
        sys.exit(__doc__)
    V, F = read_ply(sys.argv[1])
    lo = hi = None
    if len(sys.argv) == 3:
        info = json.load(open(sys.argv[2]))
        D = np.array(info["direction"], float)
        origin = np.array(info["origin"], float)
        spacing = np.array(info["spacing"][:3], float)
        V = ((V - origin) @ D) / spacing  # world = origin + D · (spacing ∘ index)
        lo, hi = np.zeros(3), np.array(info["dims"][:3], float) - 1
    r = census(V, F, lo, hi)
    print(" ".join(f"{k}={v}" for k, v in r.items()))
    defects = ("nonfinite", "degenerate", "duplicate_triangles", "nonmanifold_edges",
               "boundary_edges_inside", "misoriented_edges", "nonmanifold_vertices")
    sys.exit(1 if any(r[k] for k in defects) else 0)


if __name__ == "__main__":
    main()
