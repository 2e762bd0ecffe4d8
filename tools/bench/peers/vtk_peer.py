"""Peer: VTK's GPU volume ray cast mapper (PyPI ``vtk``), off-screen on the same headless OpenGL.

Setup, matched to VolRay's model where VTK allows it:

* volume: ``vtkImageData`` with the scalars as *cell* data (dimensions n + 1, origin -spacing/2),
  so the box is the cell-centred box ``[-0.5, n - 0.5]`` of docs/CONVENTIONS.md and the 3D texture
  is sampled like ``GL_LINEAR`` with clamp to edge (point data would shrink the box by half a voxel);
  falls back to point data (and says so) where cell data is refused;
* TF: colour and scalar opacity transfer functions through every node of the same baked LUT:
  ``Chat`` and ``alpha_ref = 1 - exp(-kappa L_ref)``, with ``ScalarOpacityUnitDistance = L_ref``;
  VTK corrects opacity per sample as ``1 - (1 - alpha_ref)^(d / L_ref)`` (the classical form) and
  interpolates ``alpha_ref`` (not ``kappa``) linearly between nodes;
* sampling: fixed sample distance (auto-adjust off, no jitter, full image sample distance),
  linear interpolation, no shading; camera from the same eye, target, up, vertical angle, clip range;
* scalars at the scene's own type where VTK takes it (uint8, int8, uint16, int16: its texture then holds
  the stored integers, as VolRay's R8 / R16 do), float32 otherwise;
* camera: the same view and projection matrices as VolRay's (checked: VTK's model-view and projection
  matrices are read back and their largest difference from VolRay's is stated in the notes);
* timing: ``Render()`` plus ``WaitForCompletion()`` (glFinish), the same scope as VolRay's ray casting (its
  draw until the GPU has finished it, nothing read back); each side's read-back is timed apart and is in
  ``frame_time``;
* read-back: RGBA from the off-screen framebuffer, which is 8 bits per channel: VTK's output is
  quantised to 1/255, so its max error cannot go below ~0.5/255 = 1.96e-3 and the 1e-3 target is out
  of reach by construction; its floor (``floors.quantization_floor``: the reference itself rounded to
  8 bits) is reported beside its error. A float target was tried (issue 14): a ``vtkFramebufferPass``
  with ``SetColorFormat(vtkTextureObject.Float32)`` around ``vtkRenderStepsPass`` gives an RGBA32F
  texture that downloads (``GetColorTexture().Download().Download2D``) for polygonal actors, but with
  VTK 9.7.2 on EGL / llvmpipe the GPU volume mapper draws nothing inside it (8-bit and float both 0),
  and the window's own framebuffer is RGBA8. VTK also stops rays at opacity 1 - 1/255;
* ``frame_time``: ``Render()`` + glFinish + the read-back (a whole frame: VTK keeps volume and TF
  uploaded between frames, as VolRay does; the first frame, with compile and upload, is reported apart).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from .common import parse, record, write

STEPS = (2.0, 1.0, 0.5, 0.25, 0.125)


def main(argv=None) -> int:
    args = parse(sys.argv[1:] if argv is None else argv, "vtk peer")
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import vtk
    from vtk.util import numpy_support

    from tools.bench.scenes import camera_parameters, make_scene

    scene = make_scene(args.scene, args.quick)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    w = h = args.size
    notes = [f"VTK {vtk.vtkVersion.GetVTKVersion()}"]
    rw = vtk.vtkRenderWindow()
    rw.SetOffScreenRendering(1)
    rw.SetAlphaBitPlanes(1)
    rw.SetMultiSamples(0)
    rw.SetSize(w, h)
    notes.append(f"render window class {rw.GetClassName()} (off-screen)")
    ren = vtk.vtkRenderer()
    ren.SetBackground(0.0, 0.0, 0.0)
    ren.SetBackgroundAlpha(0.0)
    rw.AddRenderer(ren)

    m = np.asarray(scene.texture_to_world, np.float64)
    nz, ny, nx = scene.array.shape
    spacing = np.array([m[0, 0] / nx, m[1, 1] / ny, m[2, 2] / nz])
    if not np.allclose(m[:3, :3], np.diag(np.diag(m[:3, :3]))):
        raise SystemExit("vtk peer: only axis-aligned volumes are set up")
    box_min = m[:3, 3]
    img = vtk.vtkImageData()
    img.SetDimensions(nx + 1, ny + 1, nz + 1)
    img.SetSpacing(*spacing)
    img.SetOrigin(*box_min)
    native = scene.array.dtype in (np.uint8, np.int8, np.uint16, np.int16)
    values_in = scene.array if native else scene.array.astype(np.float32)
    scalars = numpy_support.numpy_to_vtk(np.ascontiguousarray(values_in).ravel(), deep=1)
    scalars.SetName("density")
    img.GetCellData().SetScalars(scalars)
    notes.append(f"scalars as {values_in.dtype} ({'as stored' if native else 'cast'}), cell data: the box is "
                 "-0.5 .. n - 0.5 like VolRay's")

    lut = scene.lut()
    lo, hi = lut.domain
    values = lo + np.arange(lut.size) / (lut.size - 1) * (hi - lo)
    color = vtk.vtkColorTransferFunction()
    opacity = vtk.vtkPiecewiseFunction()
    alpha = -np.expm1(-lut.table[:, 3].astype(np.float64) * scene.ref_length)
    for v, (r, g, b, _k), a in zip(values, lut.table, alpha, strict=True):
        color.AddRGBPoint(float(v), float(r), float(g), float(b))
        opacity.AddPoint(float(v), float(a))
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(color)
    prop.SetScalarOpacity(opacity)
    prop.SetScalarOpacityUnitDistance(scene.ref_length)
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOff()
    mapper = vtk.vtkGPUVolumeRayCastMapper()
    mapper.SetInputData(img)
    mapper.SetAutoAdjustSampleDistances(0)
    mapper.SetLockSampleDistanceToInputSpacing(0)
    mapper.SetImageSampleDistance(1.0)
    mapper.SetUseJittering(0)
    mapper.SetBlendModeToComposite()
    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)
    ren.AddVolume(volume)
    notes.append(f"TF: {lut.size} colour and opacity nodes (every LUT entry); scalar opacity unit distance "
                 f"{scene.ref_length:g} world units (L_ref)")

    cam = camera_parameters(scene, w, h)
    camera = ren.GetActiveCamera()
    camera.SetPosition(*cam["eye"])
    camera.SetFocalPoint(*cam["target"])
    camera.SetViewUp(*cam["up"])
    camera.SetViewAngle(np.degrees(cam["fov_y"]))
    ren.ResetCameraClippingRange()
    camera.SetClippingRange(float(cam["near"]), float(cam["far"]))

    def as_numpy(m):
        return np.array([[m.GetElement(i, j) for j in range(4)] for i in range(4)])

    vtk_view = as_numpy(camera.GetModelViewTransformMatrix())
    vtk_proj = as_numpy(camera.GetProjectionTransformMatrix(w / h, -1.0, 1.0))
    view_diff = float(np.abs(vtk_view - cam["view"]).max())
    proj_diff = float(np.abs(vtk_proj - cam["projection"]).max())
    notes.append(f"camera: VTK's view and projection matrices differ from VolRay's by at most {view_diff:.1e} and "
                 f"{proj_diff:.1e} (same eye, focal point, up, view angle and clipping range)")
    if max(view_diff, proj_diff) > 1e-6 * max(1.0, float(np.abs(cam["projection"]).max())):
        raise SystemExit(f"vtk peer: the camera does not match VolRay's (view {view_diff}, projection {proj_diff})")

    def frame():
        cpu_start, start = time.process_time(), time.perf_counter()
        rw.Render()
        rw.WaitForCompletion()  # glFinish: the frame is drawn
        seconds = time.perf_counter() - start
        cpu_times.append(time.process_time() - cpu_start)
        read_start = time.perf_counter()
        data = vtk.vtkUnsignedCharArray()
        rw.GetRGBACharPixelData(0, 0, w - 1, h - 1, 0, data, 0)
        readback = time.perf_counter() - read_start
        rgba = numpy_support.vtk_to_numpy(data).reshape(h, w, 4).astype(np.float32) / 255.0
        return seconds, rgba, readback

    from tools.bench.report import timing_stats

    records, cpu_times = [], []
    steps = (1.0, 0.5, 0.25) if args.quick else (scene.steps or STEPS)
    if scene.exact is not None:  # closed-form scenes judge the setup: VTK's error is first order in its step
        steps = tuple(steps) + tuple(v for v in (0.125, 0.0625) if v < min(steps))
    first = True
    for step_voxels in steps:
        mapper.SetSampleDistance(step_voxels * scene.voxel_size)
        seconds, rgba, _ = frame()  # warm-up (first: shader compile and texture upload)
        if first:
            notes.append(f"first frame (compile, upload): {seconds:.2f} s")
            first, first_seconds = False, seconds
        times, readbacks = [], []
        cpu_times.clear()
        for _ in range(args.runs):
            seconds, rgba, readback = frame()
            times.append(seconds)
            readbacks.append(readback)
        path = out / f"vtk_{scene.name}_{step_voxels:g}.npy"
        np.save(path, rgba)
        records.append(record("vtk", scene.name, "vtk gpu raycast", {"sample_distance_voxels": step_voxels,
                                                                     "step_voxels": step_voxels},
                              times, w, h, path, extra={
                                  "readback_seconds": float(np.median(readbacks)), "cpu_time": timing_stats(cpu_times),
                                  "frame_time": timing_stats([t + b for t, b in zip(times, readbacks, strict=True)]),
                                  "first_frame_seconds": first_seconds}))
        print(f"vtk step {step_voxels}: {np.median(times) * 1e3:.1f} ms, alpha max {rgba[..., 3].max():.3f}",
              flush=True)
    info = {"summary": "VTK vtkGPUVolumeRayCastMapper, off-screen (EGL on Mesa llvmpipe), same volume, camera and "
                       "TF table; 8-bit framebuffer read-back.", "notes": notes}
    write(out, "vtk", scene.name, records, info)
    return 0


if __name__ == "__main__":
    sys.exit(main())
