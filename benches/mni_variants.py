#!/usr/bin/env python3
"""Writes variants of the MNI152 T1 template (uint8) as NIfTI, for timing and checking the
isosurface on voxel types and sizes the tests do not use (a CT-sized int16 volume among them):

- mni_i16.nii.gz    int16, 4·v − 200 (so iso 280 / 480 are the uint8 template's 120 / 170)
- mni_u16.nii.gz    uint16, 257·v (iso 30840 / 43690)
- mni_f32.nii.gz    float32, v (iso 120 / 170)
- mni2x_i16.nii.gz  int16, 2× upsampled (trilinear, 394×466×378, 0.5 mm), 4·v − 200

    pip install numpy nibabel scipy
    python3 benches/mni_variants.py OUTDIR            # template from $VOXFLOW_DATA or ../shared/data
    python3 benches/compare_vtk.py --no-ml --no-mni --volume OUTDIR/mni2x_i16.nii.gz \\
        --iso 280,480 --voxflow target/release/voxflow --rounds 3
"""
import os
import sys

import nibabel as nib
import numpy as np
from scipy import ndimage

if len(sys.argv) != 2:
    sys.exit(__doc__)
out = sys.argv[1]
os.makedirs(out, exist_ok=True)
data = os.environ.get("VOXFLOW_DATA") or os.path.join(
    os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "data")
src = nib.load(os.path.join(data, "mni152_t1_1mm.nii.gz"))
v = np.asanyarray(src.dataobj).astype(np.float64)


def save(a, affine, name):
    img = nib.Nifti1Image(a, affine)
    img.header.set_data_dtype(a.dtype)
    img.header["scl_slope"], img.header["scl_inter"] = 1.0, 0.0  # stored values, no rescale
    nib.save(img, os.path.join(out, name))
    print(f"{name}: {a.shape} {a.dtype}, values {a.min()}..{a.max()}")


save((4 * v - 200).astype(np.int16), src.affine, "mni_i16.nii.gz")
save((257 * v).astype(np.uint16), src.affine, "mni_u16.nii.gz")
save(v.astype(np.float32), src.affine, "mni_f32.nii.gz")
up = ndimage.zoom(v.astype(np.float32), 2, order=1)
a2 = src.affine.copy()
a2[:3, :3] /= 2
save(np.round(4 * up - 200).astype(np.int16), a2, "mni2x_i16.nii.gz")
