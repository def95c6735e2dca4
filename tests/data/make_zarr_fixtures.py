#!/usr/bin/env python3
"""Writes the OME-Zarr fixtures of voxflow's zarr tests with independent writers, and the
values they must read as (computed here with numpy) into zarr_expected.json.

  python3 -m venv /tmp/venv-zarr && /tmp/venv-zarr/bin/pip install zarr ome-zarr numpy
  /tmp/venv-zarr/bin/python tests/data/make_zarr_fixtures.py

Checked with zarr 3.1.6, ome-zarr 0.18.0, numcodecs 0.16.6, numpy 2.4.

- ngff04_zyx_u16.ome.zarr: ome-zarr-py, NGFF 0.4 on Zarr v2 (its default compressor), u16
  z, y, x = 12, 20, 24 in micrometer, 2 levels; z < 4 is all 0, so zarr-python does not write
  those chunks (9 of 27 absent at level 0).
- ngff05_tczyx_f32.ome.zarr: ome-zarr-py, NGFF 0.5 on Zarr v3 (zstd), f32 t, c, z, y, x =
  2, 2, 6, 10, 8, 2 levels.
- v2_blosc_i16_transforms.zarr: zarr-python arrays (Zarr v2, Blosc lz4 + shuffle, i16, "/"
  chunk keys) with hand-written NGFF 0.4 multiscales that use a translation per dataset and a
  multiscale-level scale + translation (world = s_m * (s_d * i + t_d) + t_m).

Expected values are for what voxflow reads by default (level 0, t = 0, c = 0), in x, y, z
order (x fastest), plus each level's dims / spacing / origin.
"""
import json
import os
import shutil

import numpy as np
import zarr
from numcodecs import Blosc
from ome_zarr.format import FormatV04, FormatV05
from ome_zarr.scale import Methods
from ome_zarr.writer import write_image

HERE = os.path.dirname(os.path.abspath(__file__))


def fresh(name):
    p = os.path.join(HERE, name)
    shutil.rmtree(p, ignore_errors=True)
    return p


def absent_chunks(vol, chunks, fill):
    """Chunks of `vol` that are all fill value (zarr-python skips writing them)."""
    n = 0
    grid = [-(-s // c) for s, c in zip(vol.shape, chunks)]
    for idx in np.ndindex(*grid):
        sl = tuple(slice(i * c, (i + 1) * c) for i, c in zip(idx, chunks))
        if np.all(vol[sl] == fill):
            n += 1
    return n, int(np.prod(grid))


def stats(vol3):
    v = vol3.astype(np.float64)
    return {"min": float(v.min()), "max": float(v.max()), "mean": float(v.mean())}


expected = {}

# 1. NGFF 0.4 / Zarr v2 by ome-zarr-py.
p = fresh("ngff04_zyx_u16.ome.zarr")
d = (np.arange(12 * 20 * 24, dtype=np.uint32).reshape(12, 20, 24) * 7 % 65521).astype(np.uint16)
d[:4] = 0
write_image(
    d, p, fmt=FormatV04(), axes="zyx",
    scale={"z": 2.0, "y": 0.5, "x": 0.5},
    axes_units={"z": "micrometer", "y": "micrometer", "x": "micrometer"},
    scale_factors=[{"y": 2, "x": 2}], method=Methods.NEAREST,
    storage_options={"chunks": (4, 8, 8)},
)
g = zarr.open_group(p, mode="r")
ms = g.attrs["multiscales"][0]
levels = []
for ds in ms["datasets"]:
    a = g[ds["path"]]
    s = ds["coordinateTransformations"][0]["scale"]
    t = ds["coordinateTransformations"][1]["translation"]
    levels.append({"path": ds["path"], "dims": list(a.shape[::-1]), "spacing": s[::-1], "origin": t[::-1]})
a0 = g[ms["datasets"][0]["path"]][...]
assert np.array_equal(a0, d)
n_abs, n_tot = absent_chunks(a0, (4, 8, 8), 0)
assert not os.path.exists(os.path.join(p, "s0", "0")), "zarr-python wrote empty chunks"
expected["ngff04_zyx_u16.ome.zarr"] = {
    "dims": list(a0.shape[::-1]), "type": "uint16", "unit": "micrometer",
    "spacing": levels[0]["spacing"], "origin": levels[0]["origin"],
    **stats(a0), "absent": n_abs, "chunks": n_tot, "levels": levels,
}

# 2. NGFF 0.5 / Zarr v3 by ome-zarr-py, with t and c axes.
p = fresh("ngff05_tczyx_f32.ome.zarr")
rng = np.random.default_rng(1)
d = rng.normal(loc=10.0, scale=3.0, size=(2, 2, 6, 10, 8)).astype(np.float32)
write_image(
    d, p, fmt=FormatV05(), axes="tczyx",
    scale={"t": 1.0, "c": 1.0, "z": 3.0, "y": 0.25, "x": 0.25},
    axes_units={"t": "second", "z": "micrometer", "y": "micrometer", "x": "micrometer"},
    scale_factors=[{"y": 2, "x": 2}], method=Methods.NEAREST,
    storage_options={"chunks": (1, 1, 3, 5, 4)},
)
g = zarr.open_group(p, mode="r")
ms = g.attrs["ome"]["multiscales"][0]
levels = []
for ds in ms["datasets"]:
    a = g[ds["path"]]
    s = ds["coordinateTransformations"][0]["scale"][2:]
    t = ds["coordinateTransformations"][1]["translation"][2:]
    levels.append({"path": ds["path"], "dims": list(a.shape[2:][::-1]), "spacing": s[::-1], "origin": t[::-1]})
a0 = g[ms["datasets"][0]["path"]][...]
assert np.array_equal(a0, d)
sel = {}
for t_, c_ in [(0, 0), (1, 1), (0, 1)]:
    sel[f"t{t_}c{c_}"] = stats(a0[t_, c_])
expected["ngff05_tczyx_f32.ome.zarr"] = {
    "dims": list(a0.shape[2:][::-1]), "type": "float32", "unit": "micrometer",
    "spacing": levels[0]["spacing"], "origin": levels[0]["origin"],
    **stats(a0[0, 0]), "select": sel, "absent": 0,
    # Chunks of the one (t, c) volume read: z, y, x grids of 2 each.
    "chunks": int(np.prod([-(-n // c) for n, c in zip((6, 10, 8), (3, 5, 4))])),
    "levels": levels,
}

# 3. Zarr v2 arrays by zarr-python (Blosc lz4), NGFF 0.4 metadata by hand.
p = fresh("v2_blosc_i16_transforms.zarr")
g = zarr.open_group(p, mode="w", zarr_format=2)
z, y, x = np.meshgrid(np.arange(8), np.arange(16), np.arange(16), indexing="ij")
d0 = (x * 100 - y * 37 + z * 1000 - 3000).astype(np.int16)
d1 = d0[:, ::2, ::2].copy()
comp = Blosc(cname="lz4", clevel=5, shuffle=Blosc.SHUFFLE)
for name, arr in [("0", d0), ("1", d1)]:
    a = g.create_array(name, shape=arr.shape, dtype="<i2", chunks=(4, 8, 8),
                       compressors=comp, fill_value=0, chunk_key_encoding={"name": "v2", "separator": "/"})
    a[...] = arr
ds_tf = [
    [{"type": "scale", "scale": [1.5, 0.4, 0.4]}, {"type": "translation", "translation": [10.0, -2.0, 5.0]}],
    [{"type": "scale", "scale": [1.5, 0.8, 0.8]}, {"type": "translation", "translation": [10.0, -1.8, 5.2]}],
]
ms_tf = [{"type": "scale", "scale": [2.0, 1.0, 1.0]}, {"type": "translation", "translation": [-1.0, 0.5, 0.0]}]
g.attrs["multiscales"] = [{
    "version": "0.4", "name": "ramp",
    "axes": [{"name": "z", "type": "space", "unit": "millimeter"},
             {"name": "y", "type": "space", "unit": "millimeter"},
             {"name": "x", "type": "space", "unit": "millimeter"}],
    "datasets": [{"path": "0", "coordinateTransformations": ds_tf[0]},
                 {"path": "1", "coordinateTransformations": ds_tf[1]}],
    "coordinateTransformations": ms_tf,
}]
levels = []
for k, arr in enumerate([d0, d1]):
    sd = np.array(ds_tf[k][0]["scale"]); td = np.array(ds_tf[k][1]["translation"])
    sm = np.array(ms_tf[0]["scale"]); tm = np.array(ms_tf[1]["translation"])
    levels.append({"path": str(k), "dims": list(arr.shape[::-1]),
                   "spacing": list((sm * sd)[::-1]), "origin": list((sm * td + tm)[::-1])})
assert json.load(open(os.path.join(p, "0", ".zarray")))["compressor"]["id"] == "blosc"
n_abs, n_tot = absent_chunks(d0, (4, 8, 8), 0)
expected["v2_blosc_i16_transforms.zarr"] = {
    "dims": list(d0.shape[::-1]), "type": "int16", "unit": "millimeter",
    "spacing": levels[0]["spacing"], "origin": levels[0]["origin"],
    **stats(d0), "absent": n_abs, "chunks": n_tot, "levels": levels,
}

with open(os.path.join(HERE, "zarr_expected.json"), "w") as f:
    json.dump(expected, f, indent=1, sort_keys=True)
    f.write("\n")
for k, v in expected.items():
    print(k, v["dims"], v["spacing"], v["origin"], v["min"], v["max"], v["mean"],
          f'{v["absent"]} of {v["chunks"]} absent')
