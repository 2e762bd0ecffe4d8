"""The benchmark scene as a Blender scene, for the Cycles and EEVEE peers (runs in a bpy process).

* Volume: the scene's array written as a float OpenVDB grid ``density`` with Blender's bundled
  ``openvdb`` (``bpy.utils.expose_bundled_modules()``), array ``[z, y, x]`` transposed to VDB's
  ``[x, y, z]``, transform ``texture_to_world @ inverse(texture_to_index)``, i.e. voxel centre
  ``(i, j, k)`` at ``index_to_object @ (i, j, k, 1)`` as in VolRay.
* Material (emission-absorption equal to the TF): Attribute ``density`` -> Map Range over the LUT
  domain onto the texel centres ``[0.5/N, 1 - 0.5/N]`` -> Image Texture of the baked LUT (float,
  Non-Color, channel-packed alpha, linear interpolation, extend): ``rgb = Chat``, ``alpha = kappa``;
  Emission (colour Chat, strength kappa) + Volume Absorption (colour black, density kappa). So the
  emission per unit length is ``Chat kappa`` and the extinction ``kappa``: VolRay's model, with
  the same table and the same linear lookup.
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


def build(scene, width, height, folder: Path, lut_interpolation="Linear"):
    import bpy
    from mathutils import Matrix

    from tools.bench.scenes import camera_parameters
    from volray.addon.core.volume import texture_to_index_matrix

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.utils.expose_bundled_modules()
    import openvdb

    folder.mkdir(parents=True, exist_ok=True)
    vdb_path = folder / f"{scene.name}.vdb"
    # Blender pads the grid by a ring of background voxels and interpolates into it; a background
    # the TF makes transparent (the data minimum, if the TF is transparent there) keeps the
    # volume's extent the cell-centred box. Measured otherwise: a visible shell.
    grid = openvdb.FloatGrid(background=float(background_value(scene)))
    grid.copyFromArray(np.ascontiguousarray(np.transpose(scene.array.astype(np.float32), (2, 1, 0))))
    grid.name = "density"
    index_to_world = np.asarray(scene.texture_to_world) @ np.linalg.inv(texture_to_index_matrix(scene.array.shape))
    # openvdb's Transform takes the matrix acting on row vectors (transposed).
    grid.transform = openvdb.createLinearTransform(index_to_world.T.tolist())
    openvdb.write(str(vdb_path), grids=[grid])
    del grid

    bscene = bpy.context.scene
    bscene.world = None
    volume = bpy.data.volumes.new(scene.name)
    volume.filepath = str(vdb_path)
    obj = bpy.data.objects.new(scene.name, volume)
    bscene.collection.objects.link(obj)
    volume.grids.load()

    lut = scene.lut()
    n = lut.size
    image = bpy.data.images.new("volray_lut", n, 1, alpha=True, float_buffer=True)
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
    remap.inputs["To Min"].default_value = 0.5 / n
    remap.inputs["To Max"].default_value = 1.0 - 0.5 / n
    combine = nodes.new("ShaderNodeCombineXYZ")
    combine.inputs["Y"].default_value = 0.5
    tex = nodes.new("ShaderNodeTexImage")
    tex.image = image
    tex.interpolation = lut_interpolation
    tex.extension = "EXTEND"
    emission = nodes.new("ShaderNodeEmission")
    absorption = nodes.new("ShaderNodeVolumeAbsorption")
    absorption.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    add = nodes.new("ShaderNodeAddShader")
    links.new(attr.outputs["Fac"], remap.inputs["Value"])
    links.new(remap.outputs["Result"], combine.inputs["X"])
    links.new(combine.outputs["Vector"], tex.inputs["Vector"])
    links.new(tex.outputs["Color"], emission.inputs["Color"])
    links.new(tex.outputs["Alpha"], emission.inputs["Strength"])
    links.new(tex.outputs["Alpha"], absorption.inputs["Density"])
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
