"""A batch job: everything a worker needs to render any frame of a run, as plain values, and its planning.

:func:`plan_job` turns parsed arguments (``args.parse_args``) into a :class:`BatchJob`: plain values only (JSON),
so a Dask worker gets exactly what the local process would use. It reads the first volume file (to check it, and
for the default TF and the camera framing) and raises :class:`InputError` (exit status 1) for anything unreadable,
``args.BatchUsageError`` (exit status 2) for arguments that do not fit the files. No bpy unless ``--camera-from``
or a ``.vdb`` file needs it.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from ..io import tf_json
from .args import BatchUsageError
from .cameras import box_corners
from .errors import InputError
from .frames import has_frame_number, output_folder_problem, output_path
from .mixture_job import mixture_hash, plan_channels

__all__ = ["BatchJob", "InputError", "early_termination_text", "expose_openvdb", "frame_error_message", "plan_job",
           "step_text"]


@dataclass
class BatchJob:
    """Everything a worker needs to render any frame of a run (JSON-serialisable).

    >>> job = BatchJob("v.nhdr", {}, None, "{}", "ab", "mip", 0.5, 0.5, 48, 40, "iso", None, 1, [1, 2],
    ...                "out/f_####.exr", False, False, "gpu", True, 0)
    >>> BatchJob.from_json(job.to_json()) == job, str(job.output(2)), job.volume_path(7)
    (True, 'out/f_0002.exr', 'v.nhdr')
    """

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
    evaluation: str = "exact"  # mip, minip, average, iso: core/choices.py EVALUATIONS
    early_termination: float = 1.0 - 1e-6  # args.BATCH_EARLY_TERMINATION; 1 is off
    max_error: float = 0.0  # > 0: the engine chooses step, method and early termination (core/quality.py)
    max_error_method: str = "plain"  # --max-error-method (core/choices.py MAX_ERROR_METHODS)
    exact_filter: bool = False  # the shader's float32 trilinear filter instead of the hardware's
    time_points: int = 1  # > 1: one 4D file whose time points are the frames (io.sequence_frames.frame_time_index)
    cache_folder: str = ""  # --cache-folder: the pyramid cache (io.pyramid_cache.set_cache_folder)
    render_level: str = "1"  # --level: the data ("1") or a pyramid level's factor (core/choices.py RENDER_LEVELS)
    clip: list = field(default_factory=list)  # per plane: [first frame's X,Y,Z,NX,NY,NZ] (+ the last frame's)
    crop: list | None = None  # [[I0, J0, K0], [I1, J1, K1]] in voxel index coordinates
    crop_outside: bool = False  # --crop-outside: the crop box keeps its outside
    channels: list = field(default_factory=list)  # a mixture's channels (mixture_job.plan_channels); [] for one
    labels: dict | None = None  # --labels: the table's entries and the boundary (the last channel is the label map)
    notes: list = field(default_factory=list)  # what reading the first frame did to the data (log only, not hashed)

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> BatchJob:
        return cls(**json.loads(text))

    def job_hash(self) -> str:
        """What the frames depend on: every field but the log's ``notes``."""
        fields = {k: v for k, v in asdict(self).items() if k != "notes"}
        return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()[:16]

    def volume_path(self, frame: int) -> str:
        """The file frame ``frame`` shows (sequences hold the first / last file outside their range)."""
        if self.sequence is None:
            return self.volume
        from ..io.sequence import Sequence, frame_path

        s = self.sequence
        seq = Sequence(Path(s["folder"]), s["prefix"], s["suffix"], s["padding"], tuple(s["frames"]))
        return str(frame_path(seq, frame, "extend"))

    def read_options_at(self, frame: int) -> dict:
        """The read options of the data frame ``frame`` shows: a 4D file's time point, or the job's options."""
        if self.time_points <= 1:
            return self.read_options
        from ..io.sequence_frames import frame_time_index

        return {**self.read_options, "time_index": frame_time_index(self.time_points, frame)}

    def object_read_options(self) -> dict:
        """What the scene object stores: a 4D file's object follows the scene frame through its time points."""
        if self.time_points <= 1:
            return self.read_options
        from ..io.sequence_frames import TIME_POINTS_OPTION, TIME_SERIES_OPTION

        return {**self.read_options, TIME_SERIES_OPTION: True, TIME_POINTS_OPTION: self.time_points}

    def output(self, frame: int) -> Path:
        return output_path(self.out, frame)

    def preview(self, frame: int) -> Path:
        return self.output(frame).with_suffix(".png")


def step_text(job: BatchJob) -> str:
    """The job's step for the log line: the one asked for, or the max error it is chosen for."""
    if job.engine == "gpu" and job.max_error > 0.0:
        return f"max error {job.max_error:g} (step and method chosen per frame)"
    return f"step {job.step:g} voxel"


def early_termination_text(job: BatchJob) -> str:
    """How the job's rays stop early, for the log line.

    >>> job = BatchJob("v.nhdr", {}, None, "{}", "ab", "composite", 0.5, 0.5, 48, 40, "iso", None, 1, [1],
    ...                "f.exr", False, False, "gpu", True, 0, early_termination=0.99)
    >>> early_termination_text(job)
    'early termination 0.99 (colour lost <= 0.01)'
    """
    if job.engine == "gpu" and job.max_error > 0.0:
        return "early termination chosen for the max error"
    if job.engine != "gpu" or job.early_termination >= 1.0:
        return "no early termination"
    return f"early termination {job.early_termination:g} (colour lost <= {1.0 - job.early_termination:.2g})"


def frame_error_message(exc: BaseException) -> str:
    """The message of a failed frame: VolRay's own errors say what was wrong; anything else is named by type.

    >>> frame_error_message(InputError("cannot read a.raw")), frame_error_message(KeyError("x"))
    ('cannot read a.raw', "KeyError: 'x'")
    """
    if isinstance(exc, (InputError, RuntimeError, OSError, ValueError)):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"


def expose_openvdb():
    """Make ``openvdb`` importable: inside Blender it is, in the bpy module it is bundled but not on the path."""
    try:
        import openvdb  # noqa: F401
    except ImportError:
        import bpy

        bpy.utils.expose_bundled_modules()


# -- planning ------------------------------------------------------------------------------------------------------


def _read_options(args, path: Path) -> dict:
    from ..io import raw
    from ..io.errors import VolumeReadError
    from ..io.formats import option_fits, volume_format

    try:
        kind = volume_format(path)
    except VolumeReadError as exc:
        raise BatchUsageError(str(exc)) from None
    options = {}
    if getattr(args, "nonfinite", "zero") != "zero":  # the readers' default stays out of the options (and hash)
        options["nonfinite"] = args.nonfinite
    if kind == "raw":
        given = {k: v for k, v in (("shape", args.shape), ("dtype", args.dtype), ("spacing", args.spacing),
                                   ("header_bytes", args.header_bytes), ("byte_order", args.byte_order))
                 if v is not None}
        hints = raw.parse_raw_filename(path.name)
        if args.dtype is None and hints.ambiguity:
            raise BatchUsageError(hints.ambiguity)
        if (args.shape is None and hints.shape is None) or (args.dtype is None and hints.dtype is None):
            raise BatchUsageError(
                f"{path.name} is a raw file: give --shape X,Y,Z and --dtype T (or name it like "
                "head_256x256x113_uint16.raw)")
        try:
            options["raw_options"] = {k: (list(v) if isinstance(v, tuple) else v)
                                      for k, v in vars(hints.options(**given)).items()}
        except VolumeReadError as exc:
            raise BatchUsageError(str(exc)) from None
    if kind == "vdb":
        from ..io import vdb

        expose_openvdb()
        if args.grid:
            options["grid"] = args.grid
        try:
            _info, extra, _implied = vdb.grid_reading(path, args.grid)  # a level set: read negated
        except (VolumeReadError, OSError) as exc:
            raise InputError(f"cannot read {path}: {exc}") from None
        options.update(extra)
    for flag, name, what in (("--series", "series", "DICOM series"),
                             ("--time-index", "time_index", "NIfTI and TIFF files with time points")):
        value = getattr(args, name, None)
        if value:
            if not option_fits(path, name):
                raise BatchUsageError(f"{flag} is for {what}, and {path.name} is not one; leave {flag} out")
            options[name] = value
    return options


def _find_volume(spec: str):
    """``(first file, sequence dict or None)``: a pattern (#, %0Nd) or a numbered member of >1 files is a series,
    except a slice of a volume its reader assembles (DICOM, 2D TIFF); a folder is a DICOM series or TIFF stack."""
    from ..io.errors import VolumeReadError
    from ..io.formats import member_is_slice
    from ..io.sequence import find_sequence

    path = Path(spec).expanduser().absolute()
    is_pattern = "#" in path.name or "%" in path.name
    if not is_pattern:
        if not path.exists():
            raise InputError(f"cannot read {spec}: the file does not exist")
        if path.is_dir() or member_is_slice(path):
            return path, None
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
    from ..core import transfer_function as tfm

    spec = args.tf
    if spec is None:
        return tfm.preset_for_data("grayscale_ramp", volume.array, domain=args.window)
    if Path(spec).is_file():
        try:
            tf = tf_json.load_json(spec)
        except (OSError, ValueError) as exc:
            raise InputError(f"cannot use the transfer function file {spec}: {exc}") from None
        if args.window:
            tf = replace(tf, domain=args.window)
        return tf
    if spec in tfm.PRESETS:  # fitted to the data as the preset table says (MRI 1-99 %, ...) unless --window
        return tfm.preset_for_data(spec, volume.array, domain=args.window)
    if spec.lower().endswith(".json") or "/" in spec:
        raise InputError(f"cannot read the transfer function file {spec}: it does not exist")
    raise BatchUsageError(f"--tf {spec!r} is neither a file nor a preset; presets: {', '.join(tfm.PRESETS)}")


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


def _check_crop(crop, shape_zyx, outside=False) -> None:
    """A --crop box that misses the volume's voxels (or, with --crop-outside, covers all of them) would render
    nothing: refused before any frame."""
    if crop is None:
        return
    extent = [n - 0.5 for n in shape_zyx[::-1]]
    size = " x ".join(str(n) for n in shape_zyx[::-1])
    text = ','.join(f'{v:g}' for v in (*crop[0], *crop[1]))
    if not all(lo < hi_n and hi > -0.5 for lo, hi, hi_n in zip(crop[0], crop[1], extent, strict=True)):
        raise BatchUsageError(f"--crop {text} lies outside the volume "
                              f"({size} voxels: index coordinates -0.5 .. n - 0.5 on each axis)")
    if outside and all(lo <= -0.5 and hi >= hi_n for lo, hi, hi_n in zip(crop[0], crop[1], extent, strict=True)):
        raise BatchUsageError(f"--crop {text} with --crop-outside cuts the whole volume away ({size} voxels: index "
                              f"coordinates -0.5 .. n - 0.5 on each axis)")


def _log_notes(name: str, metadata: dict, time_points: int, mode: str) -> list:
    """What reading the first frame did that the log should say (``io.loaded.reading_notes``), for a 4D file whose
    time points are the frames without the reader's note on the one it read, and a level set's drawing."""
    from ..io.loaded import TIME_POINT_NOTE, reading_notes

    notes = [text for _level, text in reading_notes(metadata, "--nonfinite")
             if not (time_points > 1 and text.endswith(TIME_POINT_NOTE))]
    if time_points > 1:
        notes.append(f"{time_points} time points, time point k at frame k + 1")
    if metadata.get("level_set"):
        drawn = ("drawn as its zero isosurface; --mode composite integrates it instead" if mode == "iso" else
                 f"rendered in {mode} mode as asked")
        notes.append(f"grid {metadata.get('grid')!r} is a level set (values negated, inside positive): {drawn}")
    return [f"{name}: {note}" for note in notes]


def plan_job(args) -> BatchJob:
    """Check the inputs and resolve every default; raises ``InputError`` (exit 1) or ``BatchUsageError`` (exit 2).

    Parameters
    ----------
    args : argparse.Namespace
        What ``args.parse_args`` returned.

    Returns
    -------
    BatchJob
        Absolute paths, the TF as JSON, the frame range, size, camera and the volume box's corners.
    """
    from ..io.errors import VolumeReadError
    from ..io.formats import read_volume

    problem = output_folder_problem(args.out)
    if problem:  # before the data is read: a wrong --out should not cost a read of a large volume
        raise BatchUsageError(f"--out {args.out}: {problem}")
    first, sequence = _find_volume(args.volume)
    options = _read_options(args, first)
    try:
        volume = read_volume(first, **options)
    except (VolumeReadError, OSError) as exc:
        raise InputError(f"cannot read {first}: {exc}") from None
    # A 4D file's time points are the frames unless --time-index picks one (a numbered series of 4D files shows
    # each file's first time point).
    time_points = int(volume.metadata.get("time_points", 1) or 1)
    time_points = time_points if sequence is None and getattr(args, "time_index", None) is None else 1
    tf = _load_tf(args, volume)
    channels, labels = plan_channels(args, first, options, volume, sequence, _read_options, _load_tf)
    tf_text, tf_hash = tf_json.to_json(tf), tf.content_hash()
    if channels or labels:
        tf_text, tf_hash = channels[0]["tf_json"] or tf_text, mixture_hash(channels, labels)
    scene_defaults = _scene_defaults(args.camera_from) if args.camera_from else None
    if args.frames is not None:
        first_frame, last_frame = args.frames
    elif scene_defaults:
        first_frame, last_frame = scene_defaults["frames"]
    elif sequence is not None:
        first_frame, last_frame = sequence["frames"][0], sequence["frames"][-1]
    elif time_points > 1:  # one 4D file: time point k is frame k + 1
        first_frame, last_frame = 1, time_points
    elif args.camera is not None and args.camera.kind == "orbit":
        first_frame, last_frame = 1, args.camera.orbit_frames
    else:
        first_frame = last_frame = 1
    frames = list(range(first_frame, last_frame + 1))
    if len(frames) > 1 and not has_frame_number(args.out):
        raise BatchUsageError(f"--out {args.out} has no #### for the frame number, but {len(frames)} frames "
                              "are to be rendered")
    size = args.size or (scene_defaults["size"] if scene_defaults else (512, 512))
    level_set = bool(volume.metadata.get("level_set"))
    mode = args.mode if getattr(args, "mode_given", True) or not level_set else "iso"
    if args.isovalue is not None:
        isovalue = args.isovalue
    else:  # a level set's surface is its zero crossing; else the middle of the window
        isovalue = 0.0 if level_set else 0.5 * (tf.domain[0] + tf.domain[1])
    corners = box_corners(volume.texture_to_object).tolist()
    _check_crop(getattr(args, "crop", None), volume.array.shape, bool(getattr(args, "crop_outside", False)))
    return BatchJob(
        volume=str(first),
        read_options=options, sequence=sequence, tf_json=tf_text, tf_hash=tf_hash, channels=channels, labels=labels,
        notes=_log_notes(first.name, volume.metadata, time_points, mode),
        mode=mode, isovalue=float(isovalue), step=float(args.step), width=size[0], height=size[1],
        camera=None if args.camera_from else str(args.camera),
        camera_from=str(Path(args.camera_from).absolute()) if args.camera_from else None,
        base_frame=sequence["frames"][0] if sequence is not None else 1, frames=frames,
        out=str(Path(args.out).absolute()), png=args.png, half=args.half, engine=args.engine, jitter=args.jitter,
        seed=args.seed, box_corners=corners, evaluation=getattr(args, "evaluation", "exact"),
        early_termination=float(args.early_termination), max_error=float(getattr(args, "max_error", None) or 0.0),
        max_error_method=str(getattr(args, "max_error_method", "plain")),
        exact_filter=bool(getattr(args, "exact_filter", False)), time_points=time_points,
        cache_folder=str(Path(args.cache_folder).absolute()) if getattr(args, "cache_folder", None) else "",
        render_level=str(getattr(args, "level", "1")),
        clip=[[list(pose) for pose in plane] for plane in getattr(args, "clip", [])],
        crop=[list(c) for c in args.crop] if getattr(args, "crop", None) else None,
        crop_outside=bool(getattr(args, "crop_outside", False)))
