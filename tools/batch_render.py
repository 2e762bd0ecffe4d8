"""Batch rendering, the Blender glue: a job description, planning it from the command line, and a frame renderer.

* ``plan_job(args)`` turns parsed arguments (``addon.batch.parse_args``) into a ``BatchJob``: plain values only
  (JSON), so a Dask worker gets exactly what the local process would use. It reads the first volume file (to
  check it, and for the default TF and the camera framing) and raises ``InputError`` (exit status 1) for
  anything unreadable.
* ``FrameRenderer(job)`` imports bpy and builds the scene once (``setup``), then renders any frame
  (``render(frame)``): the volume object of ``objects.create_volume_object``, a camera object set from
  ``addon.batch.camera_for_frame`` (or the --camera-from scene's camera), ``bpy.ops.render.render`` through the
  VOLRAY engine, and an EXR written with ``addon.batch.write_exr`` under a temporary name. With
  ``engine='reference'`` it renders the same scene (same camera matrices, same TF table) with
  ``addon.reference.render_reference`` in float64 instead.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from volray.addon import batch
from volray.addon.io import tf_json


class FrameAbandoned(RuntimeError):
    """The run was asked to stop after a frame was rendered and before it was written."""


class InputError(RuntimeError):
    """An input file cannot be used (exit status 1); the message names the file and the fix."""


@dataclass
class BatchJob:
    """Everything a worker needs to render any frame of a run (JSON-serialisable)."""

    volume: str
    read_options: dict
    sequence: dict | None
    tf_json: str
    tf_hash: str
    mode: str
    isovalue: float
    step: float
    width: int
    height: int
    camera: str | None
    camera_from: str | None
    base_frame: int
    frames: list
    out: str
    png: bool
    half: bool
    engine: str
    jitter: bool
    seed: int
    box_corners: list = field(default_factory=list)

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> BatchJob:
        return cls(**json.loads(text))

    def job_hash(self) -> str:
        import hashlib

        return hashlib.sha256(self.to_json().encode()).hexdigest()[:16]

    def volume_path(self, frame: int) -> str:
        """The file frame ``frame`` shows (sequences hold the first / last file outside their range)."""
        if self.sequence is None:
            return self.volume
        from volray.addon.io.sequence import Sequence, frame_path

        s = self.sequence
        seq = Sequence(Path(s["folder"]), s["prefix"], s["suffix"], s["padding"], tuple(s["frames"]))
        return str(frame_path(seq, frame, "extend"))

    def output(self, frame: int) -> Path:
        return batch.output_path(self.out, frame)

    def preview(self, frame: int) -> Path:
        return self.output(frame).with_suffix(".png")


# -- planning (no bpy unless --camera-from or a .vdb needs it) ----------------------------------------------------


def _read_options(args, path: Path) -> dict:
    from volray.addon.io import raw
    from volray.addon.io.formats import volume_format
    from volray.addon.io.errors import VolumeReadError

    try:
        kind = volume_format(path)
    except VolumeReadError as exc:
        raise batch.BatchUsageError(str(exc)) from None
    options = {}
    if kind == "raw":
        given = {k: v for k, v in (("shape", args.shape), ("dtype", args.dtype), ("spacing", args.spacing),
                                   ("header_bytes", args.header_bytes), ("byte_order", args.byte_order))
                 if v is not None}
        hints = raw.parse_raw_filename(path.name)
        if (args.shape is None and hints.shape is None) or (args.dtype is None and hints.dtype is None):
            raise batch.BatchUsageError(
                f"{path.name} is a raw file: give --shape X,Y,Z and --dtype T (or name it like "
                "head_256x256x113_uint16.raw)")
        try:
            options["raw_options"] = {k: (list(v) if isinstance(v, tuple) else v)
                                      for k, v in vars(hints.options(**given)).items()}
        except VolumeReadError as exc:
            raise batch.BatchUsageError(str(exc)) from None
    if kind == "vdb":
        _expose_openvdb()
        if args.grid:
            options["grid"] = args.grid
    return options


def _expose_openvdb():
    try:
        import openvdb  # noqa: F401  (inside Blender)
    except ImportError:
        import bpy

        bpy.utils.expose_bundled_modules()


def _find_volume(spec: str):
    """``(first file, sequence dict or None)``: a pattern (#, %0Nd) or a numbered member of >1 files is a series."""
    from volray.addon.io.errors import VolumeReadError
    from volray.addon.io.sequence import find_sequence

    path = Path(spec).expanduser().absolute()
    is_pattern = "#" in path.name or "%" in path.name
    if not is_pattern:
        if not path.exists():
            raise InputError(f"cannot read {spec}: the file does not exist")
        if not path.is_file():
            raise InputError(f"cannot read {spec}: it is not a file")
        try:
            seq = find_sequence(path)
        except VolumeReadError:
            return path, None
        if len(seq) < 2:
            return path, None
    else:
        try:
            seq = find_sequence(path)
        except VolumeReadError as exc:
            raise InputError(f"cannot read the sequence {spec}: {exc}") from None
    info = {"folder": str(seq.folder), "prefix": seq.prefix, "suffix": seq.suffix, "padding": seq.padding,
            "frames": list(seq.frames)}
    return seq.path(seq.first), info


def _load_tf(args, volume):
    from volray.addon.core import transfer_function as tfm
    from volray.addon.core import windowing

    spec = args.tf
    if spec is None:
        domain = args.window or windowing.data_range(volume.array, percentiles=(0.5, 99.5))
        return tfm.preset("grayscale_ramp", domain=domain)
    if Path(spec).is_file():
        try:
            tf = tf_json.load_json(spec)
        except (OSError, ValueError) as exc:
            raise InputError(f"cannot use the transfer function file {spec}: {exc}") from None
        if args.window:
            from dataclasses import replace

            tf = replace(tf, domain=args.window)
        return tf
    if spec in tfm.PRESETS:
        return tfm.preset(spec, domain=args.window)
    if spec.lower().endswith(".json") or "/" in spec:
        raise InputError(f"cannot read the transfer function file {spec}: it does not exist")
    raise batch.BatchUsageError(f"--tf {spec!r} is neither a file nor a preset; presets: {', '.join(tfm.PRESETS)}")


def _scene_defaults(blend: str) -> dict:
    """Frame range and resolution of a .blend's first scene (read without opening the file as the main file)."""
    import bpy

    path = Path(blend).expanduser().absolute()
    if not path.is_file():
        raise InputError(f"cannot read --camera-from {blend}: the file does not exist")
    try:
        with bpy.data.libraries.load(str(path)) as (source, target):
            target.scenes = source.scenes[:1]
    except (OSError, RuntimeError) as exc:
        raise InputError(f"cannot read --camera-from {blend}: {exc}") from None
    if not target.scenes or target.scenes[0] is None:
        raise InputError(f"--camera-from {blend} has no scene")
    scene = target.scenes[0]
    try:
        if scene.camera is None:
            raise InputError(f"--camera-from {blend}: its scene {scene.name!r} has no active camera")
        r = scene.render
        return {"frames": (scene.frame_start, scene.frame_end),
                "size": (max(1, r.resolution_x * r.resolution_percentage // 100),
                         max(1, r.resolution_y * r.resolution_percentage // 100))}
    finally:
        camera = scene.camera
        bpy.data.scenes.remove(scene)
        if camera is not None and camera.users == 0:
            bpy.data.objects.remove(camera)


def plan_job(args) -> BatchJob:
    """Check the inputs and resolve every default; raises ``InputError`` (exit 1) or ``BatchUsageError`` (exit 2)."""
    from volray.addon.io.formats import read_volume
    from volray.addon.io.errors import VolumeReadError

    first, sequence = _find_volume(args.volume)
    options = _read_options(args, first)
    try:
        volume = read_volume(first, **options)
    except (VolumeReadError, OSError) as exc:
        raise InputError(f"cannot read {first}: {exc}") from None
    tf = _load_tf(args, volume)
    from volray.addon.core import transfer_function as tfm

    scene_defaults = _scene_defaults(args.camera_from) if args.camera_from else None
    if args.frames is not None:
        first_frame, last_frame = args.frames
    elif scene_defaults:
        first_frame, last_frame = scene_defaults["frames"]
    elif sequence is not None:
        first_frame, last_frame = sequence["frames"][0], sequence["frames"][-1]
    elif args.camera is not None and args.camera.kind == "orbit":
        first_frame, last_frame = 1, args.camera.orbit_frames
    else:
        first_frame = last_frame = 1
    frames = list(range(first_frame, last_frame + 1))
    if len(frames) > 1 and not batch.has_frame_number(args.out):
        raise batch.BatchUsageError(f"--out {args.out} has no #### for the frame number, but {len(frames)} frames "
                                    "are to be rendered")
    size = args.size or (scene_defaults["size"] if scene_defaults else (512, 512))
    isovalue = args.isovalue if args.isovalue is not None else 0.5 * (tf.domain[0] + tf.domain[1])
    corners = batch.box_corners(volume.texture_to_object).tolist()
    return BatchJob(
        volume=str(first),
        read_options=options, sequence=sequence, tf_json=tf_json.to_json(tf), tf_hash=tf.content_hash(),
        mode=args.mode, isovalue=float(isovalue), step=float(args.step), width=size[0], height=size[1],
        camera=None if args.camera_from else str(args.camera),
        camera_from=str(Path(args.camera_from).absolute()) if args.camera_from else None,
        base_frame=sequence["frames"][0] if sequence is not None else 1, frames=frames,
        out=str(Path(args.out).absolute()), png=args.png, half=args.half, engine=args.engine, jitter=args.jitter,
        seed=args.seed, box_corners=corners)


# -- rendering (bpy) ---------------------------------------------------------------------------------------------------


class FrameRenderer:
    """Renders frames of one job in this bpy process; ``setup`` once, then ``render(frame)`` any number of times."""

    def __init__(self, job: BatchJob):
        self.job = job
        self.startup_seconds = 0.0
        self._ready = False

    def setup(self):
        start = time.perf_counter()
        import bpy

        from tools.volray_dev import registered_extension

        registered_extension()
        from volray.addon.blender import engine, objects

        if self.job.read_options.get("grid") is not None or self.job.volume.lower().endswith(".vdb"):
            _expose_openvdb()
        bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = bpy.context.scene
        first = self.job.volume_path(self.job.frames[0])
        try:
            self.obj = objects.create_volume_object(scene.collection, "Volume", first, self.job.read_options,
                                                    tf_json=self.job.tf_json)
        except (OSError, ValueError) as exc:
            raise InputError(f"cannot read {first}: {exc}") from None
        self.obj.volray.mode = self.job.mode
        self.obj.volray.isovalue = self.job.isovalue
        scene.volray.step_voxels = self.job.step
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
        scene.camera = self.camera
        engine.capture_passes = True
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

    def _place_camera(self, frame: int):
        if self.job.camera_from:
            return
        from mathutils import Matrix

        pose = batch.camera_for_frame(batch.parse_camera(self.job.camera), frame, self.job.base_frame,
                                      np.array(self.job.box_corners), self.job.width, self.job.height)
        data = self.camera.data
        data.angle_y = pose.fov_y
        data.clip_start, data.clip_end = pose.near, pose.far
        self.camera.matrix_world = Matrix(pose.camera_to_world.tolist())

    def render(self, frame: int, abandon=None) -> batch.FrameRecord:
        """Render and write one frame; raises on failure (the caller decides whether to go on).

        ``abandon()`` is asked after rendering, before writing: True raises ``FrameAbandoned`` and writes nothing.
        """
        if not self._ready:
            self.setup()
        import bpy

        record = batch.FrameRecord(frame, str(self.job.output(frame)), pixels=self.job.width * self.job.height)
        start = time.perf_counter()
        scene = self.scene
        scene.frame_set(frame)
        path = self.job.volume_path(frame)
        if self.obj.volray.source_path != path:
            previous = self.obj.volray.source_path
            self.obj.volray.source_path = path
            _release_volume(previous, self.job.read_options)
        self._place_camera(frame)
        if self.job.engine == "gpu":
            passes, meta = self._render_gpu(bpy, record)
        else:
            passes, meta = self._render_reference(bpy, record, path)
        record.render_seconds = time.perf_counter() - start
        meta.update(self._metadata(frame, path))
        if abandon is not None and abandon():
            raise FrameAbandoned(f"frame {frame} was rendered but not written: the run was stopped")
        write_start = time.perf_counter()
        batch.atomic_write(self.job.output(frame), lambda tmp: batch.write_exr(
            tmp, passes["color"], passes["depth"], passes["samples"], half=self.job.half,
            metadata=batch.exr_metadata(meta)))
        if self.job.png:
            batch.atomic_write(self.job.preview(frame), lambda tmp: self._save_png(bpy, tmp, passes))
        record.write_seconds = time.perf_counter() - write_start
        record.wall_seconds = time.perf_counter() - start
        return record

    def _render_gpu(self, bpy, record):
        from volray.addon.blender import engine

        bpy.ops.render.render(write_still=False)
        if engine.last_render_error:
            raise RuntimeError("; ".join(engine.last_render_error))
        if not engine.last_render_passes:
            raise RuntimeError("the VolRay engine produced no image (was the render cancelled?)")
        stats = engine.last_render_stats
        record.raycast_seconds = float(stats.get("seconds", 0.0))
        record.compile_seconds = float(stats.get("compile_seconds", 0.0))
        record.setup_seconds = float(stats.get("setup_seconds", 0.0))
        record.samples = int(stats.get("samples", 0))
        passes = dict(engine.last_render_passes)
        meta = {"step_world": repr(float(stats.get("step_world", 0.0))),
                "samples_total": record.samples, "truncated_rays": int(stats.get("truncated_rays", 0))}
        return passes, meta

    def _render_reference(self, bpy, record, path):
        from volray.addon.blender import engine, scene_volumes
        from volray.addon.render import resource_cache
        from volray.addon.core import reference, transfer_function
        from volray.addon.core.camera import pixel_rays, ray_box_intersect, world_rays_to_texture

        setup_start = time.perf_counter()
        depsgraph = bpy.context.evaluated_depsgraph_get()
        width, height = self.job.width, self.job.height
        view, projection = engine.camera_matrices(depsgraph, self.scene.camera, width, height)
        _key, volume = resource_cache.data_cache().get(path, self.job.read_options)
        matrix_world = np.array([list(r) for r in self.obj.matrix_world], dtype=np.float64)
        texture_to_world = matrix_world @ volume.texture_to_object
        voxel = scene_volumes.world_voxel_length(matrix_world, volume.index_to_object)
        # The GPU's own table: same bake, looked up in float64 (Lut.lookup is the texture lookup).
        lut = tf_json.from_json(self.job.tf_json).bake(voxel_size=voxel)
        record.setup_seconds = time.perf_counter() - setup_start
        cast_start = time.perf_counter()
        rgba, info = reference.render_reference(volume.array, texture_to_world, lut.lookup, view, projection,
                                                width, height, mode=self.job.mode, isovalue=self.job.isovalue)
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
                "reference_converged": bool(info.converged), "reference_substeps": int(info.substeps)}
        return passes, meta

    def _metadata(self, frame: int, path: str) -> dict:
        import bpy

        return {"version": batch.volray_version(), "blender": bpy.app.version_string, "engine": self.job.engine,
                "mode": self.job.mode, "tf_hash": self.job.tf_hash, "tf": self.job.tf_json,
                "step_voxels": repr(self.job.step), "frame": frame, "source": Path(path).name,
                "isovalue": repr(self.job.isovalue) if self.job.mode == "iso" else "",
                "camera": self.job.camera or f"from {Path(self.job.camera_from).name}",
                "jitter": f"seed {frame + self.job.seed}" if self.job.jitter and self.job.engine == "gpu" else "off",
                "premultiplied": "yes", "color_space": "linear Rec.709 (scene linear)",
                "depth_unit": "world units along the camera axis; 1e10 where no hit"}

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


def _release_volume(path: str, options: dict):
    """Free the GPU texture of a time-series frame that was replaced (otherwise every frame stays uploaded).

    gpu_cache has no public release for one key yet; this drops the entries of ``path`` only.
    """
    if not path:
        return
    import os

    from volray.addon.render import resource_cache

    resource_cache.release_volume(os.path.abspath(path))


def frame_error_message(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}" if not isinstance(exc, (InputError, RuntimeError, OSError, ValueError)) \
        else str(exc)


def finite_or_none(x):
    return x if isinstance(x, (int, float)) and math.isfinite(x) else None
