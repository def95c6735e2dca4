#!/usr/bin/env python3
"""Times VTK's CPU vtkFixedPointVolumeRayCastMapper on the scene of `voxflow bench volume`'s
`ml256` rows: Marschner-Lobb 256^3 (fM = 6, alpha = 0.25, on [-1, 1]^3, f32) at 512 x 512,
the bench's banded transfer function (opacity per 0.05 world units, VTK's scalar opacity unit
distance), one sample per voxel (sample distance 2/255), no automatic sample-distance or
image-sample-distance adjustment, the bench's camera (azimuth 30, elevation 25, perspective,
30 degree vertical field of view, framing the bounding sphere), offscreen, two threads.
Prints the median frame time of several Render() calls after a warm-up.

With a reference image (`voxflow bench volume --out DIR` writes DIR/reference-ml256.png, the
CPU f64 integrator), it also prints VTK's RMSE and largest error in RGBA 0-1 against it.

    python3 -m venv venv && venv/bin/pip install vtk numpy
    venv/bin/python benches/compare_vtk_volume.py [--threads 2] [--frames 7] [--ref DIR/reference-ml256.png]
"""
import argparse
import math
import time

import numpy as np

ap = argparse.ArgumentParser()
ap.add_argument("--n", type=int, default=256)
ap.add_argument("--size", type=int, default=512)
ap.add_argument("--threads", type=int, default=2)
ap.add_argument("--frames", type=int, default=7)
ap.add_argument("--ref", default=None, help="reference PNG to compare with")
ap.add_argument("--png", default=None, help="write VTK's image here")
ap.add_argument("--ours", default=None,
                help="voxflow's image (DIR/ml256-post-1.png) to score the same way")
args = ap.parse_args()

n = args.n
x = np.linspace(-1.0, 1.0, n)
X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
r = np.sqrt(X * X + Y * Y)
fm, alpha = 6.0, 0.25
f = ((1 - np.sin(np.pi * Z / 2) + alpha * (1 + np.cos(2 * np.pi * fm * np.cos(np.pi * r / 2))))
     / (2 * (1 + alpha))).astype(np.float32)
del X, Y, Z, r

import vtk  # noqa: E402
from vtk.util import numpy_support  # noqa: E402

vtk.vtkSMPTools.SetBackend("STDThread")
vtk.vtkSMPTools.Initialize(args.threads)

img = vtk.vtkImageData()
img.SetDimensions(n, n, n)
h = 2.0 / (n - 1)
img.SetSpacing(h, h, h)
img.SetOrigin(-1.0, -1.0, -1.0)
arr = numpy_support.numpy_to_vtk(np.ascontiguousarray(f.transpose(2, 1, 0)).ravel(), deep=1)
img.GetPointData().SetScalars(arr)

# The bench's band_tf (modules/volume/bench.rs): (x, rgb, opacity per 0.05 world units).
points = [
    (0.0, (0.1, 0.2, 0.6), 0.0),
    (0.35, (0.1, 0.4, 0.9), 0.0),
    (0.5, (0.3, 0.7, 0.9), 0.12),
    (0.65, (0.95, 0.6, 0.2), 0.02),
    (1.0, (1.0, 0.9, 0.6), 0.02),
]
color = vtk.vtkColorTransferFunction()
opacity = vtk.vtkPiecewiseFunction()
for xv, rgb, a in points:
    color.AddRGBPoint(xv, *rgb)
    opacity.AddPoint(xv, a)
prop = vtk.vtkVolumeProperty()
prop.SetColor(color)
prop.SetScalarOpacity(opacity)
prop.SetScalarOpacityUnitDistance(0.05)
prop.SetInterpolationTypeToLinear()
prop.ShadeOff()

mapper = vtk.vtkFixedPointVolumeRayCastMapper()
mapper.SetInputData(img)
mapper.SetNumberOfThreads(args.threads)
mapper.SetAutoAdjustSampleDistances(0)
mapper.SetLockSampleDistanceToInputSpacing(0)
mapper.SetSampleDistance(h)
mapper.SetInteractiveSampleDistance(h)
mapper.SetImageSampleDistance(1.0)
mapper.SetMinimumImageSampleDistance(1.0)
mapper.SetMaximumImageSampleDistance(1.0)

volume = vtk.vtkVolume()
volume.SetMapper(mapper)
volume.SetProperty(prop)

ren = vtk.vtkRenderer()
ren.SetBackground(0, 0, 0)
ren.AddVolume(volume)
win = vtk.vtkRenderWindow()
win.SetOffScreenRendering(1)
win.SetSize(args.size, args.size)
win.AddRenderer(ren)

# The bench's camera (src/render/camera.rs CameraParams::resolve): azimuth 30, elevation 25.
az, el = math.radians(30.0), math.radians(25.0)
d = (math.cos(el) * math.sin(az), -math.cos(el) * math.cos(az), math.sin(el))
radius = math.sqrt(3.0)
half_fov = math.radians(15.0)
dist = radius / math.sin(half_fov)
cam = ren.GetActiveCamera()
cam.SetFocalPoint(0.0, 0.0, 0.0)
cam.SetPosition(d[0] * dist, d[1] * dist, d[2] * dist)
cam.SetViewUp(0.0, 0.0, 1.0)
cam.SetViewAngle(30.0)
cam.SetClippingRange(dist - radius * 1.01, dist + radius * 1.01)

win.Render()  # warm-up (builds the mapper's tables)
ts = []
c0 = time.process_time()
for i in range(args.frames):
    # Nudge the camera so every frame is a new ray cast, then put it back.
    cam.Azimuth(1e-3 if i % 2 == 0 else -1e-3)
    t = time.perf_counter()
    win.Render()
    ts.append((time.perf_counter() - t) * 1e3)
cpu = (time.process_time() - c0) * 1e3 / args.frames
ts.sort()
print(f"vtkFixedPointVolumeRayCastMapper ml{n} {args.size}x{args.size} sample distance 1 voxel "
      f"threads={args.threads} median {ts[len(ts) // 2]:.1f} ms (min {ts[0]:.1f}, max {ts[-1]:.1f}, "
      f"{args.frames} frames; process CPU {cpu:.0f} ms a frame) on {win.GetClassName()}")

if args.ref or args.png:
    cam.SetPosition(d[0] * dist, d[1] * dist, d[2] * dist)
    cam.SetFocalPoint(0.0, 0.0, 0.0)
    cam.SetViewUp(0.0, 0.0, 1.0)
    win.Render()
    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(win)
    grab.SetInputBufferTypeToRGBA()
    grab.ReadFrontBufferOff()
    grab.Update()
    out = grab.GetOutput()
    w, hh, _ = out.GetDimensions()
    rgba = numpy_support.vtk_to_numpy(out.GetPointData().GetScalars()).reshape(hh, w, -1)
    rgba = rgba[::-1].astype(np.float64) / 255.0  # VTK's rows run bottom to top
    if args.png:
        writer = vtk.vtkPNGWriter()
        writer.SetFileName(args.png)
        writer.SetInputConnection(grab.GetOutputPort())
        writer.Write()
    def load(path):
        rd = vtk.vtkPNGReader()
        rd.SetFileName(path)
        rd.Update()
        ri = rd.GetOutput()
        rw, rh, _ = ri.GetDimensions()
        a = numpy_support.vtk_to_numpy(ri.GetPointData().GetScalars()).reshape(rh, rw, -1)
        return a[::-1].astype(np.float64) / 255.0

    if args.ref:
        ref = load(args.ref)
        # RGB only: VTK's framebuffer alpha is not the volume's opacity on every backend.
        for name, im in [("VTK", rgba)] + ([("voxflow", load(args.ours))] if args.ours else []):
            dlt = im[..., :3] - ref[..., :3]
            print(f"{name} vs reference {args.ref}: RGB rmse {math.sqrt(np.mean(dlt * dlt)):.6f} "
                  f"max_err {np.abs(dlt).max():.6f}")
