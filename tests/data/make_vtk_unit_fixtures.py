#!/usr/bin/env python3
"""Fixtures for the length-unit round trip and the legacy VTK reader, written by nibabel and
by VTK's own vtkStructuredPointsWriter, and what those libraries read back.

Run from the repository root (a venv with numpy, nibabel and vtk):

    python3 tests/data/make_vtk_unit_fixtures.py

Writes (all tiny, deterministic), and merges their entries into expected.json:
  - nib_micron_mni_i16.nii   nibabel: int16, xyzt_units micron, sform code 4 (MNI), qform 1
  - vtk_color_u8_bin.vtk     VTK binary, a uint8 volume: `COLOR_SCALARS s 1` (unsigned char)
  - vtk_color_u8_ascii.vtk   VTK ASCII, the same: COLOR_SCALARS as floats value/255
  - vtk_field_i16_bin.vtk    VTK binary, int16 with a dataset FIELD (TimeValue) before DIMENSIONS
  - vtk_cell_i16_bin.vtk     VTK binary, int16 point scalars after a CELL_DATA FIELD array
  - vtk_cell_i16_ascii.vtk   VTK ASCII, the same
The volume is v[i, j, k] = i + 4 j + 20 k on 4 × 5 × 6 (x fastest). Statistics are those the
writing library reads back (vtkStructuredPointsReader, nibabel), in numpy float64.
"""

import json
import os

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
DIMS = (4, 5, 6)


def p(name):
    return os.path.join(HERE, name)


def stats(a):
    a = np.asarray(a, dtype=np.float64)
    return {"min": float(a.min()), "max": float(a.max()), "mean": float(a.mean())}


def index_volume(dtype):
    i, j, k = np.meshgrid(*[np.arange(n) for n in DIMS], indexing="ij")
    return (i + 4 * j + 20 * k).astype(dtype)


def nibabel_micron(expected):
    import nibabel as nib

    a = index_volume("<i2")
    aff = np.diag([1.5, 2.0, 2.5, 1.0])
    aff[:3, 3] = [-10.0, 20.0, -30.0]
    img = nib.Nifti1Image(a, aff)
    img.header.set_xyzt_units("micron", "sec")
    img.set_sform(aff, code=4)
    img.set_qform(aff, code=1)
    name = "nib_micron_mni_i16.nii"
    nib.save(img, p(name))
    back = nib.load(p(name))
    assert back.header.get_xyzt_units()[0] == "micron"
    expected[name] = {
        "dims": list(back.shape),
        "spacing": [float(z) for z in back.header.get_zooms()[:3]],
        "origin": [float(x) for x in back.affine[:3, 3]],
        "unit": "µm",
        **stats(back.get_fdata()),
        "writer": f"nibabel {nib.__version__}",
    }


def vtk_files(expected):
    import vtk
    from vtk.util import numpy_support as ns

    def image(a):
        im = vtk.vtkImageData()
        im.SetDimensions(*DIMS)
        im.SetSpacing(1.5, 2.0, 2.5)
        im.SetOrigin(-10.0, 20.0, -30.0)
        x = ns.numpy_to_vtk(a.ravel(order="F"), deep=True)
        x.SetName("s")
        im.GetPointData().SetScalars(x)
        return im

    def with_time(im):
        f = vtk.vtkDoubleArray()
        f.SetName("TimeValue")
        f.InsertNextValue(3.5)
        im.GetFieldData().AddArray(f)
        return im

    def with_cells(im):
        c = ns.numpy_to_vtk(np.arange(60, dtype="f4") * 0.5, deep=True)
        c.SetName("cellid")
        im.GetCellData().AddArray(c)
        return im

    cases = {
        "vtk_color_u8_bin.vtk": (image(index_volume("u1")), True),
        "vtk_color_u8_ascii.vtk": (image(index_volume("u1")), False),
        "vtk_field_i16_bin.vtk": (with_time(image(index_volume("i2"))), True),
        "vtk_cell_i16_bin.vtk": (with_cells(image(index_volume("i2"))), True),
        "vtk_cell_i16_ascii.vtk": (with_cells(image(index_volume("i2"))), False),
    }
    for name, (im, binary) in cases.items():
        w = vtk.vtkStructuredPointsWriter()
        w.SetFileName(p(name))
        w.SetInputData(im)
        if binary:
            w.SetFileTypeToBinary()
        else:
            w.SetFileTypeToASCII()
        w.Write()
        r = vtk.vtkStructuredPointsReader()
        r.SetFileName(p(name))
        r.Update()
        out = r.GetOutput()
        s = ns.vtk_to_numpy(out.GetPointData().GetScalars())
        assert s.shape == (np.prod(DIMS),), (name, s.shape)
        expected[name] = {
            "dims": list(out.GetDimensions()),
            "spacing": list(out.GetSpacing()),
            "origin": list(out.GetOrigin()),
            **stats(s),
            "writer": f"VTK {vtk.vtkVersion.GetVTKVersion()} ({'binary' if binary else 'ASCII'})",
        }


if __name__ == "__main__":
    with open(p("expected.json")) as f:
        expected = json.load(f)
    nibabel_micron(expected)
    vtk_files(expected)
    with open(p("expected.json"), "w") as f:
        json.dump(expected, f, indent=1, sort_keys=True)
        f.write("\n")
