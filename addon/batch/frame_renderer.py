"""Rendering the frames of a batch job in this bpy process, through the VOLRAY engine (or the CPU reference).

``FrameRenderer(job)`` builds the scene once (``setup``), then renders any frame (``render(frame)``): the volume
object of ``objects.create_volume_object``, a camera object set from ``cameras.camera_for_frame`` (or the
``--camera-from`` scene's camera), ``bpy.ops.render.render`` through the VOLRAY engine, and an EXR written with
``frame_exr.write_frame_exr`` under a temporary name. With ``engine='reference'`` it renders the same scene (same
camera matrices, same TF table) with ``core.reference.render_reference`` in float64 instead.

The extension must be registered in this process already (``blender -c volray`` runs inside the registered
extension; a checkout registers it with ``tools.volray_dev.registered_extension``): the renderer only uses it.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from ..core.choices import EVALUATED_MODES
from ..core.version import volray_version
from ..io import tf_json
from .args import parse_camera
from .cameras import camera_for_frame
from .frame_exr import exr_metadata, half_overflow, matrix_text, write_frame_exr
from .frames import atomic_write
from .job import BatchJob, InputError, expose_openvdb
from .mixture_job import apply_mixture, mixture_metadata
from .progress import FrameRecord

__all__ = ["FrameAbandoned", "FrameRenderer"]


#: The mixture reference's tolerance (the change of the image when its parts double): its pieces are integrated by
#: 3-point Gauss across the LUT's kinks, so it converges more slowly than the scalar reference (1.3e-6 after 64
#: doublings of a smooth two-channel scene); 1e-5 is a thousandth of what GPU comparisons allow.
MIXTURE_REFERENCE_TOLERANCE = 1e-5


class FrameAbandoned(RuntimeError):
    """The run was asked to stop after a frame was rendered and before it was written."""


# -- the engine's process state: the one place that knows where the blender layer keeps it ----------------------


def _session():
    """VolRay's process state (``blender.session``): last render, captured passes, cached volumes."""
    from ..blender import session

    return session.current()


def _last_render():
    """What the last final render left: ``.stats`` (dict), ``.errors`` (list), ``.passes`` (dict of arrays)."""
    return _session().last_render


def _capture_passes(on: bool):
    """Ask the engine to keep each final render's passes as arrays (read back through ``_last_render``)."""
    _session().capture_passes = on


def _cached_volume(path: str, options: dict):
    """The engine's cached ``VolumeData`` of a file (read once for the GPU and the reference)."""
    _key, volume = _session().resources.data_cache.get(path, options)
    return volume


def _release_volume(path: str):
    """Free the GPU texture of a time-series frame that was replaced (otherwise every frame stays uploaded)."""
    if path:
        _session().resources.release_volume(os.path.abspath(path))


# -- the renderer ----------------------------------------------------------------------------------------------------


class FrameRenderer:
    """Renders frames of one job in this bpy process; ``setup`` once, then ``render(frame)`` any number of times."""

    def __init__(self, job: BatchJob):
        self.job = job
        self._frame = job.frames[0] if job.frames else 1  # the frame being rendered (a 4D file's time point)
        self.startup_seconds = 0.0
        self._ready = False

    def setup(self):
        start = time.perf_counter()
        import bpy

        from ..blender import engine, objects

        if self.job.read_options.get("grid") is not None or self.job.volume.lower().endswith(".vdb"):
            expose_openvdb()
        if self.job.cache_folder:
            from ..io import pyramid_cache

            pyramid_cache.set_cache_folder(self.job.cache_folder)
        # The factory startup file, not read_factory_settings: that also resets the preferences, which disables
        # an installed extension (this one) in the middle of its own command.
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
        scene = bpy.context.scene
        first = self.job.volume_path(self.job.frames[0])
        try:
            self.obj = objects.create_volume_object(scene.collection, "Volume", first,
                                                    self.job.object_read_options(), tf_json=self.job.tf_json,
                                                    volume=_cached_volume(first, self.job.read_options_at(
                                                        self.job.frames[0])), use_sequence=self.job.time_points > 1)
        except (OSError, ValueError) as exc:
            raise InputError(f"cannot read {first}: {exc}") from None
        self.obj.volray.mode = self.job.mode
        apply_mixture(self.obj, self.job)
        objects.set_isovalue(self.obj, self.job.isovalue)  # full precision: offset data (int32 near 2^30)
        self.obj.volray.evaluation = self.job.evaluation
        scene.volray.step_voxels = self.job.step
        scene.volray.early_termination = self.job.early_termination
        scene.volray.max_error = self.job.max_error
        scene.volray.max_error_method = self.job.max_error_method
        scene.volray.exact_filter = self.job.exact_filter
        scene.volray.render_level = self.job.render_level
        scene.volray.jitter = self.job.jitter
        if self.job.seed:
            scene[engine.SEED_PROPERTY] = int(self.job.seed)
        scene.render.engine = "VOLRAY"
        scene.render.resolution_x, scene.render.resolution_y = self.job.width, self.job.height
        scene.render.resolution_percentage = 100
        scene.render.pixel_aspect_x = scene.render.pixel_aspect_y = 1.0
        scene.render.film_transparent = True
        scene.view_layers[0].use_pass_z = True
        scene.view_settings.view_transform = "Standard"
        settings = scene.render.image_settings
        settings.file_format, settings.color_mode, settings.color_depth = "PNG", "RGBA", "8"
        # PNG previews: no date / time / render time in the file, so previews are bit-identical too.
        for stamp in ("use_stamp_date", "use_stamp_time", "use_stamp_render_time", "use_stamp_memory",
                      "use_stamp_hostname", "use_stamp_frame_range"):
            setattr(scene.render, stamp, False)
        self.camera = self._camera(bpy, scene)
        self._add_clip_objects(bpy, scene, first)
        scene.camera = self.camera
        _capture_passes(True)
        self.scene = scene
        self._ready = True
        self.startup_seconds = time.perf_counter() - start

    def _camera(self, bpy, scene):
        if self.job.camera_from:
            with bpy.data.libraries.load(self.job.camera_from) as (source, target):
                target.scenes = source.scenes[:1]
            source_scene = target.scenes[0]
            camera = source_scene.camera
            # The camera object (with its animation) joins our scene; the appended scene goes.
            scene.collection.objects.link(camera)
            bpy.data.scenes.remove(source_scene)
            return camera
        data = bpy.data.cameras.new("VolRay Camera")
        data.sensor_fit = "VERTICAL"
        camera = bpy.data.objects.new("VolRay Camera", data)
        scene.collection.objects.link(camera)
        return camera

    def _add_clip_objects(self, bpy, scene, first: str):
        """--clip planes as Empties (placed per frame by ``_place_clips``) and --crop as a box mesh whose bounds are
        the index box, so both reach the engine and the reference as the panel's clip objects do."""
        self.clip_empties = []
        for n, _plane in enumerate(self.job.clip, start=1):
            empty = bpy.data.objects.new(f"VolRay Clip {n}", None)
            scene.collection.objects.link(empty)
            entry = self.obj.volray.clip_objects.add()
            entry.object, entry.keep = empty, "inside"
            self.clip_empties.append(empty)
        if self.job.crop:
            from mathutils import Matrix

            lo, hi = self.job.crop
            corners = [(x, y, z) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
            mesh = bpy.data.meshes.new("VolRay Crop")
            mesh.from_pydata(corners, [], [])
            crop = bpy.data.objects.new("VolRay Crop", mesh)
            crop.display_type = "BOUNDS"
            scene.collection.objects.link(crop)
            index_to_object = _cached_volume(first, self.job.read_options).index_to_object
            index_to_world = np.array(self.obj.matrix_world) @ index_to_object
            crop.matrix_world = Matrix(index_to_world.tolist())
            entry = self.obj.volray.clip_objects.add()
            entry.object, entry.keep = crop, "outside" if self.job.crop_outside else "inside"

    def _clip_planes(self, frame: int) -> list:
        """Each --clip plane at ``frame`` as (point, unit normal): moved linearly from the first frame's plane to the
        last's (the normal turned through the normalised interpolation) when two are given."""
        frames = self.job.frames
        s = (frame - frames[0]) / (frames[-1] - frames[0]) if len(frames) > 1 else 0.0
        s = min(max(s, 0.0), 1.0)
        planes = []
        for poses in self.job.clip:
            first, last = np.asarray(poses[0], np.float64), np.asarray(poses[-1], np.float64)
            n0, n1 = first[3:] / np.linalg.norm(first[3:]), last[3:] / np.linalg.norm(last[3:])
            normal = (1.0 - s) * n0 + s * n1
            planes.append(((1.0 - s) * first[:3] + s * last[:3], normal / np.linalg.norm(normal)))
        return planes

    def _place_clips(self, frame: int):
        from mathutils import Vector

        for empty, (point, normal) in zip(self.clip_empties, self._clip_planes(frame), strict=True):
            empty.rotation_mode = "QUATERNION"
            empty.rotation_quaternion = Vector(normal.tolist()).to_track_quat("Z", "Y")
            empty.location = point.tolist()

    def _clip_metadata(self, frame: int) -> dict:
        """The cuts of this frame: planes as point and normal (world units), the crop in voxel index coordinates."""
        planes = "; ".join(",".join(repr(float(v)) for v in (*point, *normal)) for point, normal in
                           self._clip_planes(frame))
        crop = ",".join(repr(float(v)) for v in (*self.job.crop[0], *self.job.crop[1])) if self.job.crop else ""
        return {"clip_planes": planes or "none", "crop_box_index": crop or "none",
                "crop_keeps": ("outside" if self.job.crop_outside else "inside") if self.job.crop else "none"}

    def _place_camera(self, frame: int):
        if self.job.camera_from:
            return
        from mathutils import Matrix

        pose = camera_for_frame(parse_camera(self.job.camera), frame, self.job.base_frame,
                                np.array(self.job.box_corners), self.job.width, self.job.height)
        data = self.camera.data
        data.angle_y = pose.fov_y
        data.clip_start, data.clip_end = pose.near, pose.far
        self.camera.matrix_world = Matrix(pose.camera_to_world.tolist())

    def render(self, frame: int, abandon=None) -> FrameRecord:
        """Render and write one frame; raises on failure (the caller decides whether to go on).

        ``abandon()`` is asked after rendering, before writing: True raises ``FrameAbandoned`` and writes nothing.
        """
        if not self._ready:
            self.setup()
        import bpy

        record = FrameRecord(frame, str(self.job.output(frame)), pixels=self.job.width * self.job.height)
        start = time.perf_counter()
        scene = self.scene
        self._frame = frame
        scene.frame_set(frame)
        path = self.job.volume_path(frame)
        if self.obj.volray.source_path != path:
            previous = self.obj.volray.source_path
            self.obj.volray.source_path = path
            _release_volume(previous)
        self._place_camera(frame)
        self._place_clips(frame)
        if self.job.engine == "gpu":
            passes, meta = self._render_gpu(bpy, record)
        else:
            passes, meta = self._render_reference(bpy, record, path)
        record.render_seconds = time.perf_counter() - start
        meta.update(self._metadata(frame, path))
        overflow = half_overflow(passes["color"]) if self.job.half else None
        if overflow:
            meta.update(self._note_warnings(record, [w for w in (meta.get("warnings"), overflow) if w]))
        if abandon is not None and abandon():
            raise FrameAbandoned(f"frame {frame} was rendered but not written: the run was stopped")
        write_start = time.perf_counter()
        atomic_write(self.job.output(frame), lambda tmp: write_frame_exr(
            tmp, passes["color"], passes["depth"], passes["samples"], half=self.job.half,
            metadata=exr_metadata(meta)))
        if self.job.png:
            atomic_write(self.job.preview(frame), lambda tmp: self._save_png(bpy, tmp, passes))
        record.write_seconds = time.perf_counter() - write_start
        record.wall_seconds = time.perf_counter() - start
        return record

    def _render_gpu(self, bpy, record):
        bpy.ops.render.render(write_still=False)
        last = _last_render()
        if last.errors:
            raise RuntimeError("; ".join(last.errors))
        if not last.passes:
            raise RuntimeError("the VolRay engine produced no image (was the render cancelled?)")
        stats = last.stats
        record.raycast_seconds = float(stats.get("seconds", 0.0))
        record.compile_seconds = float(stats.get("compile_seconds", 0.0))
        record.setup_seconds = float(stats.get("setup_seconds", 0.0))
        record.samples = int(stats.get("samples", 0))
        passes = dict(last.passes)
        meta = {"step_world": repr(float(stats.get("step_world", 0.0))),
                "samples_total": record.samples, "truncated_rays": int(stats.get("truncated_rays", 0)),
                **self._march_metadata(stats, record),
                # The matrices the engine ray-cast with (its camera at this frame, exactly).
                "view_matrix": matrix_text(stats["view_matrix"]),
                "projection_matrix": matrix_text(stats["projection_matrix"])}
        meta.update(self._note_warnings(record, stats.get("warnings", ())))
        return passes, meta

    def _march_metadata(self, stats: dict, record) -> dict:
        """What the engine marched with (the float32 properties' values, not the ones asked for), and notes for the
        log where that changes the image: a step other than --step, rays cut short by the cap on segments."""
        used = float(stats.get("step_voxels", self.job.step))
        threshold = float(stats.get("early_termination", self.job.early_termination))
        cap, truncated = int(stats.get("max_steps", 0)), int(stats.get("truncated_rays", 0))
        notes = []
        quality = {key: (repr(value) if isinstance(value, float) else value)
                   for key, value in stats.items()
                   if key.startswith("max_error_") and not key.endswith("_seconds")}  # no timings in files
        if quality:
            notes.append(stats["max_error_summary"])
        elif abs(used - self.job.step) > 1e-6 * self.job.step:  # more than float32 rounding: a clamp
            notes.append(f"step {used:g} voxel used, not {self.job.step:g}")
        if truncated:
            notes.append(f"{truncated} rays cut short at {cap} segments per ray")
        record.notes = "; ".join(notes)
        return {"step_voxels_used": repr(used), "max_steps_per_ray": cap, "early_termination": repr(threshold),
                "early_termination_bias_bound": repr(max(1.0 - threshold, 0.0)),
                "notes": record.notes, **quality}

    @staticmethod
    def _note_warnings(record, warnings) -> dict:
        """The render's warnings (a label value without a table entry ...) join the frame's log notes and, when
        there are any, the EXR metadata."""
        if not warnings:
            return {}
        text = "; ".join(warnings)
        record.notes = "; ".join(n for n in (record.notes, text) if n)
        return {"warnings": text}

    def _render_reference(self, bpy, record, path):
        if self.job.channels or self.job.labels is not None:
            return self._render_mixture_reference(bpy, record, path)
        from ..blender import clip_objects, engine, scene_volumes
        from ..core import reference
        from ..core.camera import pixel_rays, ray_box_intersect, world_rays_to_texture

        setup_start = time.perf_counter()
        depsgraph = bpy.context.evaluated_depsgraph_get()
        width, height = self.job.width, self.job.height
        view, projection = engine.camera_matrices(depsgraph, self.scene.camera, width, height)
        volume = _cached_volume(path, self.job.read_options_at(self._frame))
        matrix_world = np.array([list(r) for r in self.obj.matrix_world], dtype=np.float64)
        texture_to_world = self._texture_to_world(path)
        voxel = scene_volumes.world_voxel_length(matrix_world, volume.index_to_object)
        # The GPU's own table: same bake, looked up in float64 (Lut.lookup is the texture lookup).
        lut = tf_json.from_json(self.job.tf_json).bake(voxel_size=voxel)
        record.setup_seconds = time.perf_counter() - setup_start
        cast_start = time.perf_counter()
        clipping = clip_objects.object_clipping(self.obj, depsgraph)  # the cuts the engine applies, this frame
        array = self._reference_array(volume)
        rgba, info = reference.render_reference(array, texture_to_world, lut.lookup, view, projection,
                                                width, height, mode=self.job.mode, isovalue=self.job.isovalue,
                                                clipping=clipping)
        record.raycast_seconds = time.perf_counter() - cast_start
        record.samples = int(info.samples)
        if self.job.mode == "iso":
            t = np.where(np.isfinite(info.scalar), info.scalar, -1.0)
            depth, depth_note = engine.camera_depth(t, view, projection), "surface"
        elif self.job.mode == "average":
            origins, dirs = pixel_rays(view, projection, width, height)
            o_tex, d_tex = world_rays_to_texture(origins.reshape(-1, 3), dirs.reshape(-1, 3), texture_to_world)
            t_enter, _t_exit, hit = ray_box_intersect(o_tex, d_tex)
            t = np.where(hit, np.maximum(t_enter, 0.0), -1.0).reshape(height, width)
            depth, depth_note = engine.camera_depth(t, view, projection), "box entry"
        else:
            depth = np.full((height, width), 1e10, dtype=np.float32)
            depth_note = "not computed by the reference engine in this mode (1e10 everywhere)"
        passes = {"color": rgba.astype(np.float32), "depth": depth,
                  "samples": np.zeros((height, width), dtype=np.float32)}
        meta = {"samples_total": record.samples, "depth": depth_note,
                "samples_channel": "zero: the reference engine counts samples per frame (samples_total), "
                                   "not per pixel",
                "reference_converged": bool(info.converged), "reference_substeps": int(info.substeps),
                "reference_error_estimate": repr(float(info.error_estimate)),
                "reference_tolerance": repr(float(info.tolerance)),
                "early_termination": "off (the reference integrates every ray to its end)",
                "early_termination_bias_bound": "0.0",
                "view_matrix": matrix_text(view), "projection_matrix": matrix_text(projection)}
        return passes, meta

    def _render_mixture_reference(self, bpy, record, path):
        """The job's channels and label map through ``core.mixture_reference`` in float64: the same arrays, LUTs
        and label rows the engine draws (``blender.scene_mixture.resolve_mixture``), the same camera and cuts."""
        from ..blender import clip_objects, engine, scene_mixture, scene_volumes
        from ..core.mixture_reference import render_mixture_reference

        setup_start = time.perf_counter()
        depsgraph = bpy.context.evaluated_depsgraph_get()
        width, height = self.job.width, self.job.height
        view, projection = engine.camera_matrices(depsgraph, self.scene.camera, width, height)
        matrix_world = np.array([list(r) for r in self.obj.matrix_world], dtype=np.float64)
        sv = scene_volumes.load_object(self.obj, matrix_world, self.scene.frame_current)
        warnings = []
        mix = scene_mixture.resolve_mixture(sv, warnings)
        if mix.labels is not None and mix.labels[1].missing:
            warnings.append(mix.labels[1].warning(f"{self.obj.name}: labels"))
        record.setup_seconds = time.perf_counter() - setup_start
        cast_start = time.perf_counter()
        rgba, info = render_mixture_reference(mix.classifies(sv.world_voxel), self._texture_to_world(path), view,
                                              projection, width, height, mode=self.job.mode, labels=mix.labels,
                                              clipping=clip_objects.object_clipping(self.obj, depsgraph),
                                              tolerance=MIXTURE_REFERENCE_TOLERANCE)
        record.raycast_seconds = time.perf_counter() - cast_start
        passes = {"color": rgba.astype(np.float32), "depth": np.full((height, width), 1e10, dtype=np.float32),
                  "samples": np.zeros((height, width), dtype=np.float32)}
        meta = {"depth": "not computed by the reference engine for channels and label maps (1e10 everywhere)",
                "samples_channel": "zero: the reference engine counts no samples",
                "reference_converged": bool(info["converged"]),
                "reference_error_estimate": repr(float(info["error_estimate"])),
                "reference_tolerance": repr(MIXTURE_REFERENCE_TOLERANCE),
                "early_termination": "off (the reference integrates every ray to its end)",
                "early_termination_bias_bound": "0.0", **self._note_warnings(record, warnings),
                "view_matrix": matrix_text(view), "projection_matrix": matrix_text(projection)}
        return passes, meta

    def _reference_array(self, volume):
        """The voxels the engine draws: the data, or with --level its pyramid level (the same box)."""
        factor = int(self.job.render_level)
        if factor <= 1 or self.job.mode != "composite":
            return volume.array
        from ..render import preparation

        resources = _session().resources
        key, _volume = resources.data_cache.get(self.job.volume_path(self._frame), self.job.read_options_at(
            self._frame))
        if factor not in preparation.ensure_pyramid(key, volume.array, resources):
            return volume.array
        level = preparation.preview_level(key, volume.array.shape, max(1, volume.array.size // factor ** 3),
                                          resources)
        return volume.array if level is None else level.array  # chosen as the engine does (scene_volumes._at_level)

    def _texture_to_world(self, path: str) -> np.ndarray:
        """The volume's texture box in the world (float64), as the engine and the reference place it."""
        volume = _cached_volume(path, self.job.read_options_at(self._frame))
        matrix_world = np.array([list(r) for r in self.obj.matrix_world], dtype=np.float64)
        return matrix_world @ volume.texture_to_object

    def _metadata(self, frame: int, path: str) -> dict:
        import bpy

        return {"version": volray_version(), "blender": bpy.app.version_string, "engine": self.job.engine,
                "mode": self.job.mode, "tf_hash": self.job.tf_hash, "tf": self.job.tf_json,
                "render_level": self.job.render_level,
                "step_voxels": (repr(self.job.step) if not self.job.max_error
                                else "chosen for max_error (step_voxels_used)"),
                "max_error_methods": self.job.max_error_method if self.job.max_error else "",
                "frame": frame, "source": Path(path).name,
                "time_index": self.job.read_options_at(frame).get("time_index", ""),  # a 4D file's time point
                "isovalue": repr(self.job.isovalue) if self.job.mode == "iso" else "",
                "evaluation": self.job.evaluation if self.job.mode in EVALUATED_MODES else "",
                "camera": self.job.camera or f"from {Path(self.job.camera_from).name}",
                "jitter": f"seed {frame + self.job.seed}" if self.job.jitter and self.job.engine == "gpu" else "off",
                "premultiplied": "yes", "color_space": "linear Rec.709 (scene linear)",
                "depth_unit": "world units along the camera axis; 1e10 where no hit",
                "texture_to_world": matrix_text(self._texture_to_world(path)), **self._clip_metadata(frame),
                **mixture_metadata(self.job)}

    def _save_png(self, bpy, tmp: Path, passes):
        if self.job.engine == "gpu":
            bpy.data.images["Render Result"].save_render(str(tmp), scene=self.scene)
            return
        # The reference image goes through the same view transform as a float image of the scene.
        width, height = self.job.width, self.job.height
        image = bpy.data.images.get("VolRay Reference")
        if image is None or tuple(image.size) != (width, height):
            if image is not None:
                bpy.data.images.remove(image)
            image = bpy.data.images.new("VolRay Reference", width, height, alpha=True, float_buffer=True)
        image.alpha_mode = "PREMUL"
        image.pixels.foreach_set(np.ascontiguousarray(passes["color"], dtype=np.float32).ravel())
        image.save_render(str(tmp), scene=self.scene)
