"""Offline batch rendering, the pure part: arguments, frames, shards, output names, cameras, EXR files, progress.

No ``bpy``: the Blender glue (``tools/batch_render.py``) builds the scene and renders; the command line
(``tools/render_cli.py``) and the Dask worker (``tools/render_worker.py``) use what is here. ``OpenEXR`` is
imported only by the functions that read or write EXR files.

Frames, cameras and files are functions of the frame number alone (never of which frames a run happens to
render), so ``--shard``, ``--resume`` and a Dask cluster give the same files as one process.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core import choices
from ..core.camera import look_at, perspective_matrix

__all__ = [
    "CAMERA_VIEWS",
    "DEFAULT_FOV",
    "MODES",
    "BatchUsageError",
    "CameraSpec",
    "CostSummary",
    "FrameRecord",
    "Progress",
    "atomic_write",
    "build_parser",
    "camera_for_frame",
    "exr_metadata",
    "format_duration",
    "output_path",
    "parse_args",
    "parse_camera",
    "parse_frames",
    "parse_shard",
    "parse_size",
    "parse_triple",
    "parse_window",
    "read_exr",
    "shard_frames",
    "temporary_path",
    "volray_version",
    "write_exr",
]

MODES = choices.ids(choices.RENDER_MODES)
ENGINES = choices.ids(choices.ENGINES)
#: Fixed views: direction from the volume's centre to the camera, and the camera's up vector (Blender: Z up,
#: the front view looks along +Y, like the numpad views).
CAMERA_VIEWS = {
    "front": ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    "back": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "right": ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "left": ((-1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "top": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    "bottom": ((0.0, 0.0, -1.0), (0.0, -1.0, 0.0)),
    "iso": ((1.0, -1.0, 1.0), (0.0, 0.0, 1.0)),
}
#: Vertical field of view of the generated cameras (radians): about a 50 mm lens on a 24 mm high sensor.
DEFAULT_FOV = 2.0 * math.atan(12.0 / 50.0)
#: Orbit elevation above the volume's horizontal mid-plane (radians).
ORBIT_ELEVATION = math.radians(20.0)
#: The volume's bounding sphere fills this share of the smaller image side.
FRAME_FILL = 0.9


def volray_version() -> str:
    """The extension's version from ``blender_manifest.toml`` (beside the package's ``__init__.py``).

    >>> import re; bool(re.fullmatch(r"\\d+\\.\\d+\\.\\d+.*", volray_version()))
    True
    """
    import tomllib

    manifest = Path(__file__).resolve().parents[2] / "blender_manifest.toml"
    with open(manifest, "rb") as f:
        return str(tomllib.load(f)["version"])


class BatchUsageError(Exception):
    """A command-line value is wrong; the message says which and what is accepted (exit status 2).

    Not a ``ValueError``: argparse would replace its message with a generic "invalid value".
    """


# -- argument values -------------------------------------------------------------------------------------------


def parse_size(text: str) -> tuple[int, int]:
    """``'WxH'`` -> ``(width, height)``.

    >>> parse_size("48x40"), parse_size("512X512")
    ((48, 40), (512, 512))
    >>> parse_size("48")
    Traceback (most recent call last):
    ...
    volray.addon.batch.BatchUsageError: --size must be WIDTHxHEIGHT in pixels (like 512x512), got '48'
    """
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(text))
    if not match or min(int(match.group(1)), int(match.group(2))) < 1:
        raise BatchUsageError(f"--size must be WIDTHxHEIGHT in pixels (like 512x512), got {text!r}")
    width, height = int(match.group(1)), int(match.group(2))
    if max(width, height) > 16384:
        raise BatchUsageError(f"--size {width}x{height} is larger than 16384 pixels on a side (the GPU limit)")
    return width, height


def parse_frames(text: str) -> tuple[int, int]:
    """``'A-B'`` or ``'N'`` -> inclusive ``(first, last)``; negative frame numbers are allowed (``-5--1``).

    >>> parse_frames("1-36"), parse_frames("7"), parse_frames("-2-3")
    ((1, 36), (7, 7), (-2, 3))
    >>> parse_frames("9-3")
    Traceback (most recent call last):
    ...
    volray.addon.batch.BatchUsageError: --frames 9-3: the last frame is before the first
    """
    match = re.fullmatch(r"\s*(-?\d+)\s*(?:-\s*(-?\d+)\s*)?", str(text))
    if not match:
        raise BatchUsageError(f"--frames must be FIRST-LAST or one frame number (like 1-36 or 12), got {text!r}")
    first = int(match.group(1))
    last = int(match.group(2)) if match.group(2) is not None else first
    if last < first:
        raise BatchUsageError(f"--frames {text}: the last frame is before the first")
    return first, last


def parse_shard(text: str) -> tuple[int, int]:
    """``'I/N'`` -> ``(index, count)`` with ``0 <= index < count`` (``$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT``).

    >>> parse_shard("0/4"), parse_shard("3/4")
    ((0, 4), (3, 4))
    >>> parse_shard("4/4")
    Traceback (most recent call last):
    ...
    volray.addon.batch.BatchUsageError: --shard 4/4: the index must be 0 .. 3 (shards are numbered from 0)
    """
    match = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", str(text))
    if not match or int(match.group(2)) < 1:
        raise BatchUsageError(f"--shard must be INDEX/COUNT (like 0/4), got {text!r}")
    index, count = int(match.group(1)), int(match.group(2))
    if index >= count:
        raise BatchUsageError(f"--shard {text}: the index must be 0 .. {count - 1} (shards are numbered from 0)")
    return index, count


def parse_window(text: str) -> tuple[float, float]:
    """``'MIN:MAX'`` in data units -> ``(lo, hi)``; ``hi == lo`` is allowed (a step).

    >>> parse_window("-160:240"), parse_window("0.5:0.5")
    ((-160.0, 240.0), (0.5, 0.5))
    """
    parts = str(text).split(":")
    try:
        lo, hi = (float(p) for p in parts)
    except ValueError:
        raise BatchUsageError(f"--window must be MIN:MAX in data units (like -160:240), got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
        raise BatchUsageError(f"--window {text}: need finite MIN <= MAX")
    return lo, hi


def parse_triple(text: str, name: str, kind=float) -> tuple:
    """``'X,Y,Z'`` -> three numbers of ``kind``, all > 0.

    >>> parse_triple("96,80,64", "--shape", int), parse_triple("1,1,1.25", "--spacing")
    ((96, 80, 64), (1.0, 1.0, 1.25))
    """
    parts = [p.strip() for p in str(text).replace("x", ",").split(",")]
    try:
        values = tuple(kind(p) for p in parts)
        valid = len(values) == 3 and all(v > 0 and math.isfinite(v) for v in values)
    except (ValueError, OverflowError):  # int too large for a float: not a size anyone has
        valid = False
    if not valid:
        raise BatchUsageError(f"{name} must be three positive numbers X,Y,Z, got {text!r}")
    return values


@dataclass(frozen=True)
class CameraSpec:
    """A generated camera: ``kind`` is ``'orbit'`` (``orbit_frames`` per turn) or a name in ``CAMERA_VIEWS``."""

    kind: str
    orbit_frames: int = 0

    def __str__(self):
        return f"orbit:{self.orbit_frames}" if self.kind == "orbit" else self.kind


def parse_camera(text: str) -> CameraSpec:
    """``orbit:N`` or a view name.

    >>> parse_camera("orbit:36"), str(parse_camera("top"))
    (CameraSpec(kind='orbit', orbit_frames=36), 'top')
    """
    text = str(text).strip().lower()
    if text in CAMERA_VIEWS:
        return CameraSpec(text)
    match = re.fullmatch(r"orbit:(\d+)", text)
    if match and int(match.group(1)) >= 1:
        return CameraSpec("orbit", int(match.group(1)))
    raise BatchUsageError(f"--camera must be orbit:N (N >= 1 frames per turn) or one of {', '.join(CAMERA_VIEWS)}, "
                          f"got {text!r}")


# -- the parser --------------------------------------------------------------------------------------------------

_DESCRIPTION = """Render a volume file (or a numbered time series) to OpenEXR frames with VolRay, without a .blend.

Each frame is an EXR with linear, premultiplied RGBA (float, or half with --half), Z (camera depth, 1e10 where
nothing was hit) and 'samples' (volume samples per pixel), both always float, plus VolRay metadata. Files are
written under a temporary name and renamed, so an interrupted run never leaves a partial frame.
Exit status: 0 all frames written; 1 an input could not be read or a frame failed; 2 bad arguments."""

_EPILOG = """examples:
  volray render samples/phantom_ct.nhdr --tf ct_bone --camera orbit:36 --frames 1-36 --out out/orbit_####.exr
  volray render sim/smoke_####.vdb --grid density --tf smoke_density --camera iso --png
  volray render head.raw.gz --shape 256,256,113 --dtype u16 --spacing 0.9,0.9,2 --mode mip --window 0:3000
  volray render ct.nhdr --engine reference --size 96x96 --out check.exr      # float64 CPU reference
  volray render ct.nhdr --camera orbit:360 --frames 1-360 --shard $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT
  volray render ct.nhdr --camera orbit:360 --frames 1-360 --scheduler tcp://scheduler:8786"""


class _Parser(argparse.ArgumentParser):
    """argparse that also turns ``BatchUsageError`` from a ``type=`` function into a usage error (exit 2)."""

    def _get_value(self, action, arg_string):
        try:
            return super()._get_value(action, arg_string)
        except BatchUsageError as exc:
            raise argparse.ArgumentError(action, str(exc)) from None


def build_parser(prog: str = "volray render") -> argparse.ArgumentParser:
    parser = _Parser(prog=prog, description=_DESCRIPTION, epilog=_EPILOG,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("volume", metavar="VOLUME",
                        help="volume file (.raw, .raw.gz, .gz, .nhdr, .nrrd, .mhd, .mha, .vdb) or a numbered "
                             "sequence (name_####.vdb, name_%%04d.raw.gz, or one member's name): frame F of the "
                             "render shows the file numbered F (the first / last file outside the files' range)")
    data = parser.add_argument_group("volume data")
    data.add_argument("--grid", metavar="NAME", help="VDB grid to render (default: the reader's choice, 'density')")
    data.add_argument("--shape", metavar="X,Y,Z", type=lambda s: parse_triple(s, "--shape", int),
                      help="raw files: voxel counts along x, y, z (x fastest in the file)")
    data.add_argument("--dtype", metavar="T",
                      help=f"raw files: voxel type ({' '.join(choices.ids(choices.DTYPES))}, or uint16, float, ...)")
    data.add_argument("--spacing", metavar="A,B,C", type=lambda s: parse_triple(s, "--spacing", float),
                      help="raw files: voxel size along x, y, z in world units (default 1,1,1)")
    data.add_argument("--header-bytes", metavar="N", type=int,
                      help="raw files: bytes to skip before the voxels (of the decompressed stream for .gz)")
    data.add_argument("--byte-order", choices=choices.ids(choices.BYTE_ORDERS),
                      help="raw files: byte order (default little)")
    look = parser.add_argument_group("look")
    look.add_argument("--tf", metavar="FILE|PRESET",
                      help="transfer function: a volray-tf JSON file or a preset "
                           f"({', '.join(choices.ids(choices.TF_PRESETS))}); default: a grayscale ramp over the data's 0.5-99.5%% "
                           "range (of the sequence's first file, so every frame has the same TF)")
    look.add_argument("--window", metavar="MIN:MAX", type=parse_window,
                      help="window in data units: replaces the TF's domain (the TF's shape is stretched over it)")
    look.add_argument("--mode", choices=MODES, default="composite",
                      help="; ".join(f"{m.id}: {m.label.lower()}" for m in choices.RENDER_MODES) + " (default composite)")
    look.add_argument("--isovalue", type=float, metavar="V",
                      help="iso mode: surface value in data units (default: the middle of the TF's window)")
    look.add_argument("--step", type=float, default=0.5, metavar="VOXELS",
                      help="distance between samples in voxels of the smallest spacing (default 0.5); the "
                           "reference engine ignores it (it integrates to convergence)")
    look.add_argument("--no-jitter", dest="jitter", action="store_false",
                      help="sample every ray at the same offsets (default: per-pixel jitter seeded by the frame "
                           "number, deterministic, no wood-grain rings)")
    look.add_argument("--seed", type=int, default=0, metavar="N",
                      help="added to the frame number to seed the jitter (default 0); the same seed gives "
                           "bit-identical files")
    view = parser.add_argument_group("camera and frames")
    view.add_argument("--size", type=parse_size, metavar="WxH",
                      help="image size in pixels (default 512x512, or the --camera-from scene's resolution)")
    view.add_argument("--camera", type=parse_camera, metavar="orbit:N|VIEW",
                      help="orbit:N (a full turn around the volume in N frames, frame 1 seen from the front, 20 "
                           "degrees up), or a fixed view: front, back, left, right, top, bottom, iso "
                           "(default iso)")
    view.add_argument("--camera-from", metavar="SCENE.blend",
                      help="use the active camera of this .blend's scene (animation included) instead of "
                           "--camera; --size and --frames default to that scene's resolution and frame range; "
                           "the volume keeps its own coordinates (identity object transform)")
    view.add_argument("--frames", type=parse_frames, metavar="A-B",
                      help="frames to render, inclusive (default: the sequence's file numbers, 1-N for "
                           "orbit:N, the scene's range with --camera-from, else 1)")
    out = parser.add_argument_group("output")
    out.add_argument("--out", default="out/frame_####.exr", metavar="PATTERN",
                     help="output file; the last run of # is the zero-padded frame number (default "
                          "out/frame_####.exr); without #, only one frame may be rendered")
    out.add_argument("--png", action="store_true",
                     help="also write a PNG preview beside each EXR (Blender's view transform of the scene: "
                          "Standard, sRGB, 8 bit)")
    out.add_argument("--half", action="store_true",
                     help="store RGBA as half floats (Z and samples stay 32-bit float: half cannot hold 1e10 "
                          "or counts above 2048 exactly)")
    out.add_argument("--engine", choices=ENGINES, default="gpu",
                     help="gpu (the GLSL ray caster, default) or reference (the float64 CPU reference renderer, "
                          "same scene, camera and TF table: slow, for checking a GPU image)")
    farm = parser.add_argument_group("scale")
    farm.add_argument("--resume", action="store_true", help="skip frames whose output file already exists")
    farm.add_argument("--shard", type=parse_shard, metavar="I/N",
                      help="render only every N-th frame of the range, starting with the I-th (0 <= I < N), so N "
                           "workers running the same command cover every frame exactly once")
    farm.add_argument("--keep-going", action="store_true",
                      help="report a frame that fails and go on with the others (the exit status is still 1)")
    farm.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                      help="send the frames to the workers of this Dask scheduler (dask.distributed); every "
                           "worker must run from a VolRay checkout (PYTHONPATH) with the same files reachable")
    return parser


def parse_args(argv, prog: str = "volray render") -> argparse.Namespace:
    """Parse and check the command line; any problem is a usage error (``SystemExit(2)``).

    Checks that need no files: sizes, ranges and combinations. File problems are found later (exit status 1).

    >>> args = parse_args(["v.nhdr", "--camera", "orbit:4", "--size", "48x40"])
    >>> args.size, str(args.camera), args.mode
    ((48, 40), 'orbit:4', 'composite')
    """
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    if args.step is not None and not (math.isfinite(args.step) and args.step > 0):
        parser.error(f"--step must be a positive number of voxels, got {args.step}")
    if args.header_bytes is not None and args.header_bytes < 0:
        parser.error(f"--header-bytes must be >= 0, got {args.header_bytes}")
    if args.camera is not None and args.camera_from:
        parser.error("give either --camera or --camera-from, not both")
    if args.camera is None and not args.camera_from:
        args.camera = CameraSpec("iso")
    if args.isovalue is not None and args.mode != "iso":
        parser.error("--isovalue is for --mode iso")
    if args.isovalue is not None and not math.isfinite(args.isovalue):
        parser.error(f"--isovalue must be finite, got {args.isovalue}")
    if args.scheduler is not None and not re.fullmatch(r"(tcp|tls|inproc|ucx)://\S+", args.scheduler):
        parser.error(f"--scheduler must be a Dask scheduler address like tcp://host:8786, got {args.scheduler!r}")
    if not args.out.lower().endswith(".exr"):
        parser.error(f"--out must name .exr files (like out/frame_####.exr), got {args.out!r}")
    raw_given = [name for name in ("shape", "dtype", "spacing", "header_bytes", "byte_order")
                 if getattr(args, name) is not None]
    name = Path(args.volume).name.lower()
    is_raw = name.endswith((".raw", ".gz")) and not name.endswith((".nii.gz",))
    if raw_given and not is_raw:
        parser.error(f"--{raw_given[0].replace('_', '-')} is for raw files (.raw, .raw.gz, .gz); "
                     f"{Path(args.volume).name} has its own header")
    if args.grid is not None and not name.endswith(".vdb"):
        parser.error(f"--grid is for .vdb files; {Path(args.volume).name} is not one")
    args.parser = parser
    return args


# -- frames and files ---------------------------------------------------------------------------------------------


def shard_frames(frames, index: int, count: int) -> list[int]:
    """Every ``count``-th frame starting with the ``index``-th: shards ``0 .. count-1`` partition ``frames``.

    >>> [shard_frames(range(1, 8), i, 3) for i in range(3)]
    [[1, 4, 7], [2, 5], [3, 6]]
    """
    return list(frames)[index::count]


_HASH_RUN = re.compile(r"#+")


def output_path(pattern: str, frame: int) -> Path:
    """The file of ``frame``: the last run of ``#`` in the name becomes the zero-padded frame number.

    A pattern without ``#`` is returned as it is (one frame only; ``parse_args``' caller checks that).
    Negative frames keep their sign (``-001``, like Blender).

    >>> str(output_path("out/frame_####.exr", 7)), str(output_path("out/f_#.exr", 12)), str(output_path("a.exr", 3))
    ('out/frame_0007.exr', 'out/f_12.exr', 'a.exr')
    """
    folder, name = os.path.split(str(pattern))
    runs = list(_HASH_RUN.finditer(name))
    if not runs:
        return Path(pattern)
    run = runs[-1]
    width = len(run.group())
    number = f"-{abs(int(frame)):0{max(width - 1, 1)}d}" if frame < 0 else f"{int(frame):0{width}d}"
    return Path(folder) / (name[: run.start()] + number + name[run.end() :])


def has_frame_number(pattern: str) -> bool:
    return bool(_HASH_RUN.search(os.path.basename(str(pattern))))


def temporary_path(path) -> Path:
    """A hidden name in the same folder (so ``os.replace`` is atomic) that keeps the extension and the process id.

    >>> temporary_path("out/frame_0001.exr").name.startswith(".frame_0001.") and str(temporary_path("a.png"))[-8:]
    '.tmp.png'
    """
    path = Path(path)
    return path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")


def stale_temporaries(path) -> list[Path]:
    """Temporary files of ``path`` left by killed runs (any process id)."""
    path = Path(path)
    pattern = re.compile(re.escape(f".{path.stem}.") + r"\d+" + re.escape(f".tmp{path.suffix}") + r"\Z")
    try:
        return sorted(p for p in path.parent.iterdir() if pattern.match(p.name))
    except FileNotFoundError:
        return []


def atomic_write(path, write) -> Path:
    """Call ``write(temporary)`` and rename the complete file to ``path``; on any error leave no file behind.

    The temporary file sits in the same folder (``os.replace`` is atomic there) and is flushed to disk before
    the rename, so ``path`` is either the old file, absent, or the whole new file, even if the process is
    killed. Temporaries of ``path`` from killed runs are removed first.

    >>> import tempfile
    >>> folder = Path(tempfile.mkdtemp())
    >>> atomic_write(folder / "a.txt", lambda tmp: tmp.write_text("ok")).read_text()
    'ok'
    >>> def broken(tmp):
    ...     tmp.write_text("half"); raise OSError("disk full")
    >>> atomic_write(folder / "b.txt", broken)
    Traceback (most recent call last):
    ...
    OSError: disk full
    >>> sorted(p.name for p in folder.iterdir())
    ['a.txt']
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    for stale in stale_temporaries(path):
        stale.unlink(missing_ok=True)
    tmp = temporary_path(path)
    try:
        write(tmp)
        if not tmp.is_file():
            raise OSError(f"the writer did not create {tmp}")
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


# -- cameras ------------------------------------------------------------------------------------------------------


def bounding_sphere(corners) -> tuple[np.ndarray, float]:
    """Centre and radius of the sphere around a box's world corners (``[8, 3]``)."""
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 3)
    centre = 0.5 * (corners.min(axis=0) + corners.max(axis=0))
    return centre, float(np.linalg.norm(corners - centre, axis=1).max())


def box_corners(texture_to_world) -> np.ndarray:
    """World positions of the texture box ``[0, 1]^3``'s 8 corners."""
    unit = np.array([[x, y, z, 1.0] for z in (0.0, 1.0) for y in (0.0, 1.0) for x in (0.0, 1.0)])
    return (unit @ np.asarray(texture_to_world, dtype=np.float64).T)[:, :3]


@dataclass(frozen=True)
class CameraPose:
    """A generated camera: matrices for the renderers and what a Blender camera object needs.

    ``fov_y`` is the full vertical angle (the Blender camera uses ``sensor_fit='VERTICAL'``), ``eye`` the
    position, ``view`` world -> eye, ``projection`` eye -> clip (docs/CONVENTIONS.md).
    """

    view: np.ndarray
    projection: np.ndarray
    eye: np.ndarray
    fov_y: float
    near: float
    far: float

    @property
    def camera_to_world(self) -> np.ndarray:
        return np.linalg.inv(self.view)


def camera_for_frame(spec: CameraSpec, frame: int, base_frame: int, corners, width: int, height: int,
                     fov_y: float = DEFAULT_FOV) -> CameraPose:
    """The camera of ``frame``: every view looks at the centre of the volume's box and frames its bounding sphere.

    ``orbit:N`` turns counter-clockwise seen from above, ``2 pi (frame - base_frame) / N`` from the front view
    at ``base_frame``, 20 degrees above the horizontal mid-plane; so frame ``base_frame + N`` equals frame
    ``base_frame`` and any frame's camera is independent of the range being rendered.

    >>> corners = box_corners(np.diag([2.0, 2.0, 2.0, 1.0]))
    >>> pose = camera_for_frame(CameraSpec("front"), 1, 1, corners, 64, 64)
    >>> centre = pose.view @ [1.0, 1.0, 1.0, 1.0]
    >>> bool(abs(centre[0]) < 1e-9 and abs(centre[1]) < 1e-9 and centre[2] < 0)
    True
    >>> a = camera_for_frame(CameraSpec("orbit", 4), 2, 1, corners, 64, 64).eye
    >>> [round(float(x), 6) + 0.0 for x in (a - 1.0) / np.linalg.norm(a - 1.0)]  # a quarter turn: seen from +x
    [0.939693, 0.0, 0.34202]
    """
    centre, radius = bounding_sphere(corners)
    radius = max(radius, 1e-9)
    aspect = width / height
    fov_x = 2.0 * math.atan(math.tan(fov_y / 2.0) * aspect)
    half_angle = min(fov_y, fov_x) / 2.0
    distance = radius / math.sin(half_angle) / FRAME_FILL
    if spec.kind == "orbit":
        angle = 2.0 * math.pi * (int(frame) - int(base_frame)) / spec.orbit_frames
        # Front view (from -y) at angle 0, counter-clockwise seen from +z.
        direction = np.array([math.sin(angle) * math.cos(ORBIT_ELEVATION), -math.cos(angle) * math.cos(ORBIT_ELEVATION),
                              math.sin(ORBIT_ELEVATION)])
        up = np.array([0.0, 0.0, 1.0])
    else:
        direction, up = (np.asarray(v, dtype=np.float64) for v in CAMERA_VIEWS[spec.kind])
        direction = direction / np.linalg.norm(direction)
    eye = centre + distance * direction
    near = max(distance - radius * 1.5, distance * 1e-3)
    far = distance + radius * 1.5
    view = look_at(eye, centre, up)
    projection = perspective_matrix(fov_y, aspect, near, far)
    return CameraPose(view, projection, eye, fov_y, near, far)


# -- EXR files ------------------------------------------------------------------------------------------------------

#: Channel names of VolRay's batch EXR (single part, scanline, ZIP).
EXR_CHANNELS = ("R", "G", "B", "A", "Z", "samples")


def exr_metadata(values: dict) -> dict:
    """Header attributes ``volray.<key>``: plain strings, in sorted order, and no time stamps.

    Nothing time-dependent goes in (no date, no render time, no host), so the same inputs give
    bit-identical files; timings are printed, not stored.

    >>> exr_metadata({"mode": "mip", "step_voxels": 0.5})
    {'volray.mode': 'mip', 'volray.step_voxels': '0.5'}
    """
    return {f"volray.{key}": str(values[key]) for key in sorted(values)}


def write_exr(path, color, depth, samples, *, half: bool = False, metadata: dict | None = None) -> None:
    """Write one frame as an OpenEXR file (exactly at ``path``; use ``atomic_write`` around it).

    Parameters
    ----------
    color : ndarray, shape (H, W, 4)
        Linear, premultiplied RGBA, row 0 at the bottom (VolRay's image convention).
    depth : ndarray, shape (H, W)
        Blender's Z: distance along the camera axis, 1e10 where no hit.
    samples : ndarray, shape (H, W)
        Volume samples per pixel.
    half : bool
        Store R, G, B, A as HALF; Z and samples are always FLOAT.
    metadata : dict
        Extra string attributes (see ``exr_metadata``).
    """
    import OpenEXR

    color = np.asarray(color, dtype=np.float32)
    height, width = color.shape[:2]
    rgba_type = np.float16 if half else np.float32
    # EXR scanlines run top to bottom; VolRay images have row 0 at the bottom.
    channels = {name: np.ascontiguousarray(color[::-1, :, i].astype(rgba_type)) for i, name in enumerate("RGBA")}
    channels["Z"] = np.ascontiguousarray(np.asarray(depth, dtype=np.float32).reshape(height, width)[::-1])
    channels["samples"] = np.ascontiguousarray(np.asarray(samples, dtype=np.float32).reshape(height, width)[::-1])
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    header.update(metadata or {})
    # One thread: the compressed bytes do not depend on it, and the renderer owns the cores.
    with OpenEXR.File(header, channels, num_threads=1) as exr:
        exr.write(str(path))


def read_exr(path) -> tuple[dict, dict]:
    """``(channels, header)`` of a single-part EXR; channel arrays have row 0 at the *top* (file order)."""
    import OpenEXR

    with OpenEXR.File(str(path), separate_channels=True) as exr:
        part = exr.parts[0]
        channels = {name: np.array(ch.pixels) for name, ch in part.channels.items()}
        header = dict(part.header)
    return channels, header


# -- progress and cost -----------------------------------------------------------------------------------------------


def format_duration(seconds: float) -> str:
    """``'0.42 s'``, ``'1:05'``, ``'2:03:04'``.

    >>> format_duration(0.4216), format_duration(65), format_duration(7384)
    ('0.42 s', '1:05', '2:03:04')
    """
    if seconds < 60:
        return f"{seconds:.2f} s"
    seconds = round(seconds)
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


@dataclass
class FrameRecord:
    """What rendering one frame cost: wall time of the render call, the ray casting alone, data and upload
    (``setup_seconds``: reading, LUT/table baking and GPU upload; near 0 when cached), and writing."""

    frame: int
    path: str = ""
    wall_seconds: float = 0.0
    render_seconds: float = 0.0
    raycast_seconds: float = 0.0
    setup_seconds: float = 0.0
    compile_seconds: float = 0.0
    write_seconds: float = 0.0
    samples: int = 0
    pixels: int = 0
    error: str = ""
    worker: str = ""
    startup_seconds: float = 0.0  # set on the first frame a worker renders: its one-time start-up

    def as_dict(self) -> dict:
        return dict(vars(self))


class Progress:
    """One line per frame for logs and pipes, or a bar with ETA on a terminal; ETA from the mean frame time.

    ``clock`` is injected (``time.perf_counter`` in use), so the lines are testable.

    >>> import io
    >>> out = io.StringIO(); clock = iter([0.0, 2.0, 4.0]).__next__
    >>> p = Progress(2, out, is_tty=False, clock=clock)
    >>> p.frame_done(FrameRecord(1, "f1.exr", wall_seconds=2.0, samples=4_000_000, raycast_seconds=1.0))
    >>> out.getvalue().strip()
    'frame 1 (1/2) 2.00 s, 4.0 M samples/s ray casting -> f1.exr; ETA 2.00 s'
    """

    def __init__(self, total: int, stream=None, is_tty: bool | None = None, clock=None):
        import time

        self.total = total
        self.stream = sys.stderr if stream is None else stream
        self.is_tty = self.stream.isatty() if is_tty is None else is_tty
        self.clock = clock or time.perf_counter
        self.start = self.clock()
        self.done = 0
        self.failed = 0

    def _eta(self) -> str:
        elapsed = self.clock() - self.start
        left = self.total - self.done - self.failed
        if self.done + self.failed == 0 or left <= 0:
            return "0.00 s" if left <= 0 else "?"
        return format_duration(elapsed / (self.done + self.failed) * left)

    def frame_done(self, record: FrameRecord):
        self.done += 1
        eta = self._eta()
        rate = record.samples / record.raycast_seconds / 1e6 if record.raycast_seconds > 0 else 0.0
        count = self.done + self.failed
        if self.is_tty:
            width = 30
            filled = int(width * count / max(self.total, 1))
            self.stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {count}/{self.total} frame "
                              f"{record.frame} {format_duration(record.wall_seconds)}  ETA {eta}   ")
            if count == self.total:
                self.stream.write("\n")
        else:
            self.stream.write(f"frame {record.frame} ({count}/{self.total}) {format_duration(record.wall_seconds)}, "
                              f"{rate:.1f} M samples/s ray casting -> {record.path}; ETA {eta}\n")
        self.stream.flush()

    def frame_failed(self, frame: int, message: str):
        self.failed += 1
        prefix = "\n" if self.is_tty else ""
        self.stream.write(f"{prefix}frame {frame} FAILED ({self.done + self.failed}/{self.total}): {message}\n")
        self.stream.flush()

    def note(self, message: str):
        self.stream.write(("\n" if self.is_tty and self.done + self.failed else "") + message + "\n")
        self.stream.flush()


@dataclass
class CostSummary:
    """End-of-run cost: start-up (process, bpy, scene, first read) apart from per-frame render cost.

    ``first_frame_extra`` is the first frame's render call minus the median of the others: the one-time
    upload, shader compile and table baking that the per-frame figure should not include.

    >>> s = CostSummary(startup_seconds=1.5, wall_seconds=10.0, workers=1)
    >>> for i, w in enumerate([3.0, 1.0, 1.2]):
    ...     s.add(FrameRecord(i + 1, wall_seconds=w, render_seconds=w, raycast_seconds=0.5, samples=10**6))
    >>> s.median_render_seconds(), round(s.first_frame_extra(), 3)
    (1.1, 1.9)
    """

    startup_seconds: float = 0.0
    wall_seconds: float = 0.0
    workers: int = 1
    records: list = field(default_factory=list)
    skipped: int = 0

    def add(self, record: FrameRecord):
        self.records.append(record)

    @property
    def ok(self) -> list:
        return [r for r in self.records if not r.error]

    def median_render_seconds(self) -> float:
        ok = self.ok
        rest = [r.render_seconds for r in ok[1:]] or [r.render_seconds for r in ok]
        return float(np.median(rest)) if rest else 0.0

    def first_frame_extra(self) -> float:
        ok = self.ok
        if len(ok) < 2:
            return float("nan")
        return ok[0].render_seconds - self.median_render_seconds()

    def as_dict(self) -> dict:
        ok = self.ok
        frames = len(ok)
        samples = sum(r.samples for r in ok)
        raycast = sum(r.raycast_seconds for r in ok)
        return {
            "frames": frames,
            "failed": len(self.records) - frames,
            "skipped": self.skipped,
            "workers": self.workers,
            "wall_seconds": self.wall_seconds,
            "startup_seconds": self.startup_seconds,
            "frames_per_second": frames / self.wall_seconds if self.wall_seconds > 0 else 0.0,
            "seconds_per_frame_wall": self.wall_seconds / frames if frames else 0.0,
            "median_frame_seconds": float(np.median([r.wall_seconds for r in ok])) if ok else 0.0,
            "median_render_seconds": self.median_render_seconds(),
            "median_raycast_seconds": float(np.median([r.raycast_seconds for r in ok])) if ok else 0.0,
            "median_write_seconds": float(np.median([r.write_seconds for r in ok])) if ok else 0.0,
            "first_frame_extra_seconds": self.first_frame_extra(),
            "setup_seconds_total": sum(r.setup_seconds for r in ok),
            "compile_seconds_total": sum(r.compile_seconds for r in ok),
            "samples": samples,
            "samples_per_second_raycast": samples / raycast if raycast > 0 else 0.0,
            "samples_per_second_wall": samples / self.wall_seconds if self.wall_seconds > 0 else 0.0,
        }

    def lines(self) -> list[str]:
        d = self.as_dict()
        extra = d["first_frame_extra_seconds"]
        one_time = "n/a (one frame)" if math.isnan(extra) else format_duration(max(extra, 0.0))
        per_worker = " per worker" if d["workers"] > 1 else ""
        lines = [
            (f"{d['frames']} frames written, {d['failed']} failed, {d['skipped']} skipped (existing) "
             f"in {format_duration(d['wall_seconds'])} on {d['workers']} worker(s): "
             f"{d['frames_per_second']:.2f} frames/s, {format_duration(d['seconds_per_frame_wall'])} per frame (wall)"),
            f"  start-up (Python, bpy, extension, scene, first read): {format_duration(d['startup_seconds'])}{per_worker}",
            (f"  per frame (median): render {format_duration(d['median_render_seconds'])} "
             f"(ray casting {format_duration(d['median_raycast_seconds'])}), "
             f"write {format_duration(d['median_write_seconds'])}"),
            (f"  one-time upload/compile (first frame minus median): {one_time}; data+upload+tables in all frames "
             f"{format_duration(d['setup_seconds_total'])}, shader compile {format_duration(d['compile_seconds_total'])}"),
            (f"  {d['samples'] / 1e6:.1f} M samples: {d['samples_per_second_raycast'] / 1e6:.1f} M samples/s ray "
             f"casting, {d['samples_per_second_wall'] / 1e6:.1f} M samples/s overall"),
        ]
        return lines
