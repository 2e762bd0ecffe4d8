"""The benchmark scene as a Blender scene, for the Cycles and EEVEE peers (runs in a bpy process).

* Volume: the scene's array written as a float OpenVDB grid ``density`` (refined 2x with a ``mask`` grid
  where the medium reaches the box's faces, see ``build``) with Blender's bundled
  ``openvdb`` (``bpy.utils.expose_bundled_modules()``), array ``[z, y, x]`` transposed to VDB's
  ``[x, y, z]``, transform ``texture_to_world @ inverse(texture_to_index)``, i.e. voxel centre
  ``(i, j, k)`` at ``index_to_object @ (i, j, k, 1)`` as in VolRay.
* Material (emission-absorption equal to the TF): Attribute ``density`` -> Map Range over the LUT
  domain onto the texel centres ``[0.5/N, 1 - 0.5/N]`` -> Image Texture of the baked LUT (float,
  Non-Color, channel-packed alpha, full float precision (``use_half_precision`` off), linear interpolation,
  extend): ``rgb = Chat``, ``alpha = kappa``; for EEVEE the linear interpolation is done in nodes between two
  nearest lookups (``manual_linear``: EEVEE's own 'Linear' picks random mip levels inside volumes);
  Emission (colour Chat, strength kappa) + Volume Absorption (colour black, density kappa). So the
  emission per unit length is ``Chat kappa`` and the extinction ``kappa``: VolRay's model, with
  the same table and the same linear lookup. The volume grid is read at FULL float precision (Blender's
  default, HALF, rounds the data to 11 bits).
* Camera: ``matrix_world = inverse(view)``, vertical sensor fit with ``angle = fov_y``, the same
  clip range; square image, film transparent, no world, view transform Standard; the render is
  read back from a 32-bit EXR (linear, premultiplied), flipped so row 0 is the bottom.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .common import ROOT  # noqa: F401  (puts the repository on sys.path)


def background_value(scene):
    """A value outside the data whose extinction is 0 (the minimum, or just below the LUT domain)."""
    lut = scene.lut()
    lo, hi = lut.domain
    candidates = [float(scene.array.min()), lo - (hi - lo), lo]
    for v in candidates:
        if float(np.asarray(lut.lookup(np.array([v]))[1])[0]) == 0.0:
            return v
    return candidates[0]


def refine_grid(array, factor: int = 2):
    """The trilinear field of ``array`` (clamp to edge) sampled at ``factor`` points per voxel, from the box's
    faces (index -0.5) to the opposite ones (n - 0.5): ``factor n + 1`` points per axis.

    Trilinear interpolation of these samples gives back the same field exactly (it is trilinear in every fine
    cell), and the outermost samples lie on the cell-centred box's faces, where Blender ends the volume (it
    renders up to its outermost voxel centres, measured: a box half a voxel smaller on every side otherwise).

    >>> refine_grid(np.array([[[0.0, 1.0]]]), 2)[0, 0].tolist()
    [0.0, 0.0, 0.5, 1.0, 1.0]
    """
    out = np.asarray(array, np.float64)
    for axis in range(out.ndim):
        n = out.shape[axis]
        p = np.clip(-0.5 + np.arange(factor * n + 1) / factor, 0.0, n - 1.0)
        i0 = np.minimum(np.floor(p).astype(int), max(n - 2, 0))
        w = (p - i0).reshape([-1 if a == axis else 1 for a in range(out.ndim)])
        out = np.take(out, i0, axis=axis) * (1.0 - w) + np.take(out, np.minimum(i0 + 1, n - 1), axis=axis) * w
    return out.astype(np.float32)


def refined_index_to_world(scene, factor: int = 2):
    """World matrix of the refined grid's indices: fine index k is coarse index -0.5 + k / factor."""
    from volray.addon.core.volume import texture_to_index_matrix

    coarse = np.asarray(scene.texture_to_world) @ np.linalg.inv(texture_to_index_matrix(scene.array.shape))
    fine_to_coarse = np.diag([1.0 / factor] * 3 + [1.0])
    fine_to_coarse[:3, 3] = -0.5
    return coarse @ fine_to_coarse


def medium_on_faces(scene) -> bool:
    """Whether the TF gives the outermost voxels any extinction (box, ramp): only then does the box's edge show."""
    a = np.asarray(scene.array)
    faces = np.concatenate([np.take(a, i, axis=k).ravel() for k in range(3) for i in (0, -1)])
    return bool(np.any(np.asarray(scene.lut().lookup(faces.astype(np.float64))[1]) > 0))


def _grid(openvdb, name, data, background, index_to_world):
    grid = openvdb.FloatGrid(background=float(background))
    grid.copyFromArray(np.ascontiguousarray(np.transpose(data, (2, 1, 0))))
    grid.name = name
    # openvdb's Transform takes the matrix acting on row vectors (transposed).
    grid.transform = openvdb.createLinearTransform(np.asarray(index_to_world).T.tolist())
    return grid


def build(scene, width, height, folder: Path, manual_linear=False):
    import bpy
    from mathutils import Matrix

    from tools.bench.scenes import camera_parameters
    from volray.addon.core.volume import texture_to_index_matrix

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.utils.expose_bundled_modules()
    import openvdb

    folder.mkdir(parents=True, exist_ok=True)
    vdb_path = folder / f"{scene.name}.vdb"
    # Blender pads a grid by a ring of background voxels and interpolates into it, so a medium that reaches
    # the box's faces would get a shell. There (box, ramp) the grid is refined 2x onto the cell-centred box's
    # faces (the same trilinear field, ``refine_grid``) and a "mask" grid of ones cuts the medium where the
    # ring starts (mask < 1). Elsewhere (CT, smoke: empty borders) the grid is written as it is, with a
    # background the TF makes transparent.
    faces = medium_on_faces(scene)
    data = refine_grid(scene.array, 2) if faces else scene.array.astype(np.float32)
    index_to_world = refined_index_to_world(scene, 2) if faces else (
        np.asarray(scene.texture_to_world) @ np.linalg.inv(texture_to_index_matrix(scene.array.shape)))
    grids = [_grid(openvdb, "density", data, background_value(scene), index_to_world)]
    if faces:
        grids.append(_grid(openvdb, "mask", np.ones_like(data), 0.0, index_to_world))
    openvdb.write(str(vdb_path), grids=grids)
    del grids

    bscene = bpy.context.scene
    bscene.world = None
    volume = bpy.data.volumes.new(scene.name)
    volume.filepath = str(vdb_path)
    obj = bpy.data.objects.new(scene.name, volume)
    bscene.collection.objects.link(obj)
    volume.grids.load()
    volume.render.precision = "FULL"

    lut = scene.lut()
    n = lut.size
    image = bpy.data.images.new("volray_lut", n, 1, alpha=True, float_buffer=True)
    image.use_half_precision = False
    image.colorspace_settings.name = "Non-Color"
    image.alpha_mode = "CHANNEL_PACKED"
    image.pixels.foreach_set(np.ascontiguousarray(lut.table, dtype=np.float32).ravel())
    image.pack()

    mat = bpy.data.materials.new("volray_tf")
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    attr = nodes.new("ShaderNodeAttribute")
    attr.attribute_type = "GEOMETRY"
    attr.attribute_name = "density"
    remap = nodes.new("ShaderNodeMapRange")
    remap.clamp = True
    remap.inputs["From Min"].default_value, remap.inputs["From Max"].default_value = lut.domain
    remap.inputs["To Min"].default_value, remap.inputs["To Max"].default_value = _remap_range(manual_linear, n)
    emission = nodes.new("ShaderNodeEmission")
    absorption = nodes.new("ShaderNodeVolumeAbsorption")
    absorption.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    add = nodes.new("ShaderNodeAddShader")
    links.new(attr.outputs["Fac"], remap.inputs["Value"])
    lookup = _manual_linear_lookup if manual_linear else _linear_lookup
    color, kappa = lookup(nodes, links, image, remap, n)
    if faces:
        mask = nodes.new("ShaderNodeAttribute")
        mask.attribute_type = "GEOMETRY"
        mask.attribute_name = "mask"
        kappa = _math(nodes, links, "MULTIPLY", kappa, _math(nodes, links, "GREATER_THAN", mask.outputs["Fac"], 0.999))
    links.new(color, emission.inputs["Color"])
    links.new(kappa, emission.inputs["Strength"])
    links.new(kappa, absorption.inputs["Density"])
    links.new(emission.outputs[0], add.inputs[0])
    links.new(absorption.outputs[0], add.inputs[1])
    links.new(add.outputs[0], out.inputs["Volume"])
    volume.materials.append(mat)

    cam = camera_parameters(scene, width, height)
    cam_data = bpy.data.cameras.new("bench_camera")
    cam_data.sensor_fit = "VERTICAL"
    cam_data.angle_y = cam["fov_y"]
    cam_data.clip_start, cam_data.clip_end = float(cam["near"]), float(cam["far"])
    camera = bpy.data.objects.new("bench_camera", cam_data)
    camera.matrix_world = Matrix(np.linalg.inv(cam["view"]).tolist())
    bscene.collection.objects.link(camera)
    bscene.camera = camera

    r = bscene.render
    r.resolution_x, r.resolution_y, r.resolution_percentage = width, height, 100
    r.film_transparent = True
    r.use_compositing = False
    r.use_sequencer = False
    bscene.view_settings.view_transform = "Standard"
    bscene.view_settings.look = "None"
    bscene.view_settings.exposure = 0.0
    bscene.view_settings.gamma = 1.0
    s = r.image_settings
    s.file_format = "OPEN_EXR"
    s.color_mode = "RGBA"
    s.color_depth = "32"
    s.exr_codec = "NONE"
    return bscene, cam


def _remap_range(manual_linear, n):
    """Where the LUT domain maps to: texel centres in texture coordinates, or texel indices for ``manual_linear``."""
    return (0.0, n - 1.0) if manual_linear else (0.5 / n, 1.0 - 0.5 / n)


def _texture(nodes, links, image, u, interpolation):
    combine = nodes.new("ShaderNodeCombineXYZ")
    combine.inputs["Y"].default_value = 0.5
    links.new(u, combine.inputs["X"])
    tex = nodes.new("ShaderNodeTexImage")
    tex.image = image
    tex.interpolation = interpolation
    tex.extension = "EXTEND"
    links.new(combine.outputs["Vector"], tex.inputs["Vector"])
    return tex


def _linear_lookup(nodes, links, image, remap, n):
    tex = _texture(nodes, links, image, remap.outputs["Result"], "Linear")
    return tex.outputs["Color"], tex.outputs["Alpha"]


def _math(nodes, links, op, a, b=None):
    node = nodes.new("ShaderNodeMath")
    node.operation = op
    for k, v in enumerate((a, b)):
        if v is None:
            continue
        if isinstance(v, float):
            node.inputs[k].default_value = v
        else:
            links.new(v, node.inputs[k])
    return node.outputs[0]


def _manual_linear_lookup(nodes, links, image, remap, n):
    """Linear interpolation between the two nearest texels (index ``x`` in ``[0, n - 1]``), done in nodes."""
    x = remap.outputs["Result"]
    i = _math(nodes, links, "FLOOR", x)
    f = _math(nodes, links, "SUBTRACT", x, i)
    u0 = _math(nodes, links, "DIVIDE", _math(nodes, links, "ADD", i, 0.5), float(n))
    u1 = _math(nodes, links, "DIVIDE", _math(nodes, links, "ADD", i, 1.5), float(n))
    t0, t1 = (_texture(nodes, links, image, u, "Closest") for u in (u0, u1))
    mix = nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    links.new(f, mix.inputs["Factor"])
    links.new(t0.outputs["Color"], mix.inputs[6])
    links.new(t1.outputs["Color"], mix.inputs[7])
    alpha = _math(nodes, links, "MULTIPLY_ADD", f, _math(nodes, links, "SUBTRACT", t1.outputs["Alpha"],
                                                            t0.outputs["Alpha"]))
    alpha.node.inputs[2].default_value = 0.0
    links.new(t0.outputs["Alpha"], alpha.node.inputs[2])
    return mix.outputs[2], alpha


def sync_seconds(bscene, path: Path, runs: int = 2) -> float:
    """Median time of the same render at a few pixels (1 % at 512 px): sync, grid build, kernels, a tiny write.

    Subtracted from a full render, it leaves the ray casting (an estimate: Blender does not time its phases
    apart for a script)."""
    r = bscene.render
    keep = r.resolution_percentage
    r.resolution_percentage = max(1, -(-400 // r.resolution_x))  # at least 4 px: Blender refuses fewer
    try:
        return float(np.median([render_timed(bscene, path)[0] for _ in range(runs)]))
    finally:
        r.resolution_percentage = keep


def render_timed(bscene, path: Path):
    """One ``bpy.ops.render.render`` to an EXR: ``(seconds, rgba [H, W, 4] float32, row 0 bottom)``."""
    import bpy

    path.unlink(missing_ok=True)
    bscene.render.filepath = str(path)
    start = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    seconds = time.perf_counter() - start
    return seconds, read_exr(path)


def read_exr(path: Path) -> np.ndarray:
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        channels = f.channels()
        if "RGBA" in channels:
            rgba = np.asarray(channels["RGBA"].pixels, dtype=np.float32)
        else:
            rgba = np.stack([np.asarray(channels[c].pixels, dtype=np.float32) for c in "RGBA"], axis=-1)
    return np.ascontiguousarray(rgba[::-1])
