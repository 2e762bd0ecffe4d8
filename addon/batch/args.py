"""The ``volray render`` command line: argument values, the parser and its checks (pure: no bpy).

Every value function raises :class:`BatchUsageError` with a message that names the option, what was wrong and
what is accepted; :func:`parse_args` turns any of them, and every combination problem, into argparse's usage
error (exit status 2). Nothing here reads a file: unreadable inputs are found when the job is planned
(``job.plan_job``, exit status 1).
"""

from __future__ import annotations

import argparse
import math
import re
from pathlib import Path

from ..core import choices
from ..core.channels import MAX_CHANNELS
from ..core.clipping import MAX_CLIP_PLANES
from ..render.params import EARLY_TERMINATION_RANGE, STEP_VOXELS_MIN
from .cameras import CAMERA_VIEWS, CameraSpec

__all__ = ["BATCH_EARLY_TERMINATION", "BATCH_MAX_ERROR", "ENGINES", "MODES", "BatchUsageError", "build_parser",
           "channel_list", "parse_args",
           "parse_camera", "parse_clip", "parse_crop", "parse_frames", "parse_shard", "parse_size", "parse_triple",
           "parse_window"]

MODES = choices.ids(choices.RENDER_MODES)
#: Early termination of the batch command unless --early-termination says otherwise: the colour lost is at most
#: 1e-6, below the float32 compositing noise and 1/1000 of the default step's error (docs/DECISIONS.md).
BATCH_EARLY_TERMINATION = 1.0 - 1e-6
#: The max error a batch render meets when it is given none of --step, --max-error and --early-termination: one
#: 8-bit level of the linear premultiplied RGBA (docs/DECISIONS.md, "The batch command's default is an error bound").
BATCH_MAX_ERROR = 1.0 / 255.0
ENGINES = choices.ids(choices.ENGINES)


class BatchUsageError(Exception):
    """A command-line value is wrong; the message says which and what is accepted (exit status 2).

    Not a ``ValueError``: argparse would replace its message with a generic "invalid value".
    """


# -- argument values -------------------------------------------------------------------------------------------


#: The smallest image side Blender renders (``RenderSettings.resolution_x`` / ``_y``).
MIN_SIDE = 4


def parse_size(text: str) -> tuple[int, int]:
    """``'WxH'`` -> ``(width, height)``.

    >>> parse_size("48x40"), parse_size("512X512")
    ((48, 40), (512, 512))
    >>> parse_size("48")
    Traceback (most recent call last):
    ...
    volray.addon.batch.args.BatchUsageError: --size must be WIDTHxHEIGHT in pixels (like 512x512), got '48'
    """
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(text))
    if not match or min(int(match.group(1)), int(match.group(2))) < 1:
        raise BatchUsageError(f"--size must be WIDTHxHEIGHT in pixels (like 512x512), got {text!r}")
    width, height = int(match.group(1)), int(match.group(2))
    if min(width, height) < MIN_SIDE:  # Blender's resolution_x / _y: it would render a larger image than asked
        raise BatchUsageError(f"--size {width}x{height}: Blender renders at least {MIN_SIDE} pixels on a side")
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
    volray.addon.batch.args.BatchUsageError: --frames 9-3: the last frame is before the first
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
    volray.addon.batch.args.BatchUsageError: --shard 4/4: the index must be 0 .. 3 (shards are numbered from 0)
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


def _numbers(text: str, count: int, option: str, form: str) -> tuple:
    try:
        values = tuple(float(p) for p in str(text).split(","))
    except ValueError:
        values = ()
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise BatchUsageError(f"{option} must be {count} finite numbers {form}, got {text!r}")
    return values


def parse_clip(text: str) -> tuple:
    """``'X,Y,Z,NX,NY,NZ'`` (a point and a normal, world units: the side the normal points to is kept), or two of
    them joined by ``:``: the plane moves from the first (first frame) to the second (last frame).

    >>> parse_clip("0,0,0.5,0,0,2")
    ((0.0, 0.0, 0.5, 0.0, 0.0, 2.0),)
    >>> parse_clip("0,0,0,1,0,0")[0][3:], len(parse_clip("0,0,0,1,0,0:1,0,0,1,1,0"))
    ((1.0, 0.0, 0.0), 2)
    >>> parse_clip("0,0,0,0,0,0")
    Traceback (most recent call last):
    ...
    volray.addon.batch.args.BatchUsageError: --clip 0,0,0,0,0,0: the normal (0, 0, 0) is zero; it must point ...
    """
    poses = tuple(_numbers(part, 6, "--clip", "X,Y,Z,NX,NY,NZ (a point and a normal; optionally :X,Y,Z,NX,NY,NZ "
                           "for the last frame)") for part in str(text).split(":"))
    if len(poses) > 2:
        raise BatchUsageError(f"--clip {text}: at most two planes (first and last frame) joined by ':'")
    for pose in poses:
        normal = pose[3:]
        if not math.hypot(*normal) > 0.0:
            raise BatchUsageError(f"--clip {text}: the normal ({', '.join(f'{v:g}' for v in normal)}) is zero; it "
                                  "must point to the side kept")
    if len(poses) == 2:
        a, b = (tuple(v / math.hypot(*p[3:]) for v in p[3:]) for p in poses)
        if math.hypot(*(x + y for x, y in zip(a, b, strict=True))) < 1e-9:
            raise BatchUsageError(f"--clip {text}: the two normals are opposite, so the plane's turn is undefined")
    return poses


def parse_crop(text: str) -> tuple:
    """``'I0,J0,K0,I1,J1,K1'``: a box in voxel index coordinates (voxel centres at integers, the whole volume
    ``-0.5 .. n - 0.5``), ``I0 < I1``, ``J0 < J1``, ``K0 < K1``.

    >>> parse_crop("-0.5,0,0,10.5,20,30")
    ((-0.5, 0.0, 0.0), (10.5, 20.0, 30.0))
    >>> parse_crop("4,0,0,4,1,1")
    Traceback (most recent call last):
    ...
    volray.addon.batch.args.BatchUsageError: --crop 4,0,0,4,1,1 is an empty box: need I0 < I1, J0 < J1 and K0 < K1
    """
    values = _numbers(text, 6, "--crop", "I0,J0,K0,I1,J1,K1 (voxel index coordinates)")
    lo, hi = values[:3], values[3:]
    if not all(a < b for a, b in zip(lo, hi, strict=True)):
        raise BatchUsageError(f"--crop {text} is an empty box: need I0 < I1, J0 < J1 and K0 < K1")
    return lo, hi


# -- the parser --------------------------------------------------------------------------------------------------

_DESCRIPTION = """Render a volume file (or a numbered time series) to OpenEXR frames with VolRay, without a .blend.

Each frame is an EXR with linear, premultiplied RGBA (float, or half with --half), Z (camera depth, 1e10 where
nothing was hit) and 'samples' (volume samples per pixel), both always float, plus VolRay metadata. Files are
written under a temporary name and renamed, so an interrupted run never leaves a partial frame.
Exit status: 0 all frames written; 1 an input could not be read or a frame failed; 2 bad arguments."""

_EPILOG = """examples:
  volray render out/samples/phantom_ct.nhdr --tf ct_bone --camera orbit:36 --frames 1-36 --out out/orb_####.exr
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
    """The argument parser of ``volray render`` (options, groups, help and examples), without the checks.

    Parameters
    ----------
    prog : str
        The program name in usage lines and messages (``'volray render'``, ``'blender -c volray render'``).

    >>> build_parser().parse_args(["ct.nhdr", "--mode", "mip"]).mode
    'mip'
    """
    parser = _Parser(prog=prog, description=_DESCRIPTION, epilog=_EPILOG,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("volume", metavar="VOLUME",
                        help="volume file (.raw, .raw.gz, .gz, .nhdr, .nrrd, .mhd, .mha, .vdb, .nii, .nii.gz, .dcm, "
                             ".tif, .ome.tif), a DICOM or numbered-TIFF folder, or a numbered "
                             "sequence (name_####.vdb, name_%%04d.raw.gz, or one member's name): frame F of the "
                             "render shows the file numbered F (the first / last file outside the files' range)")
    data = parser.add_argument_group("volume data")
    data.add_argument("--grid", metavar="NAME", help="VDB grid to render (default: the reader's choice, 'density')")
    data.add_argument("--series", metavar="UID",
                      help="DICOM: the SeriesInstanceUID to render (default: the file's series, or the folder's "
                           "largest)")
    data.add_argument("--time-index", metavar="N", type=int, default=None,
                      help="NIfTI / TIFF: render only this time point (0-based) of a 4D file (default: its time "
                           "points are the frames, time point k at frame k + 1)")
    data.add_argument("--nonfinite", choices=choices.ids(choices.NONFINITE_FILLS), default="zero",
                      help="NaN and Inf voxels: " + "; ".join(f"{c.id}: {c.description.lower()}"
                                                             for c in choices.NONFINITE_FILLS) + " (default zero)")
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
    look.add_argument("--tf", metavar="FILE|PRESET", action="append", default=[],
                      help="transfer function: a volray-tf JSON file or a preset "
                           f"({', '.join(choices.ids(choices.TF_PRESETS))}); default: a grayscale ramp over the "
                           "data's 0.5-99.5%% range (of the sequence's first file, so every frame has the same TF); "
                           "with several channels, once per channel in channel order (or not at all)")
    look.add_argument("--window", metavar="MIN:MAX", type=parse_window,
                      help="window in data units: replaces the TF's domain (the TF's shape is stretched over it)")
    look.add_argument("--mode", choices=MODES, default=None,
                      help="; ".join(f"{m.id}: {m.label.lower()}" for m in choices.RENDER_MODES)
                           + " (default composite; iso at 0 for a VDB level set)")
    look.add_argument("--isovalue", type=float, metavar="V",
                      help="iso mode: surface value in data units (default: the middle of the TF's window)")
    look.add_argument("--evaluation", choices=choices.ids(choices.EVALUATIONS), default="exact",
                      help="mip, minip, average, iso: " + "; ".join(f"{m.id}: {m.description.lower()}"
                                                         for m in choices.EVALUATIONS) + " (default exact)")
    look.add_argument("--step", type=float, default=None, metavar="VOXELS",
                      help=f"distance between samples in voxels of the smallest spacing, {STEP_VOXELS_MIN:g} or "
                           "more (not with --max-error; 0.5 with --early-termination or --max-error 0); a ray takes "
                           "at most 60,000 segments, so a tiny step may cut long rays short (counted, and reported "
                           "per frame and in the EXR); the reference engine ignores it (it integrates to "
                           "convergence)")
    look.add_argument("--early-termination", type=float, default=None, metavar="A",
                      help=f"stop a ray once its opacity reaches A ({EARLY_TERMINATION_RANGE[0]:g} .. 1; 1 is off): "
                           "the colour lost behind is at most 1 - A, recorded in the EXR (with --step or "
                           "--max-error 0: default 1 - 1e-6, below float32 compositing noise; Blender's own renders "
                           "default to 1 - 0.5/255); the reference engine never stops early")
    look.add_argument("--max-error", type=float, default=None, metavar="E",
                      help="choose the cheapest step, method (plain or pre-integrated) and early termination whose "
                           "estimated max error of the linear premultiplied RGBA is at most E (like 0.0039 for "
                           "1/255), from probe renders on every 4th pixel, certified a posteriori; the choice and "
                           "the estimate go to the log and the EXR metadata (gpu engine; replaces --step and "
                           f"--early-termination). Default {BATCH_MAX_ERROR:.4g} (1/255) unless --step or "
                           "--early-termination is given; 0: off (step 0.5 voxel)")
    look.add_argument("--max-error-method", choices=choices.ids(choices.MAX_ERROR_METHODS), default="plain",
                      help="with a max error: " + "; ".join(f"{m.id}: {m.description.lower()}"
                                                           for m in choices.MAX_ERROR_METHODS)
                           + " (default plain: the same files from every run and worker)")
    look.add_argument("--exact-filter", action="store_true",
                      help="trilinear and TF-table filtering in float32 in the shader instead of the GPU's filter "
                           "(8-bit sub-texel weights): exact where steep data meets a steep TF, about 2x the cost "
                           "of a sample; --max-error turns it on by itself where it changes the image")
    look.add_argument("--no-jitter", dest="jitter", action="store_false",
                      help="sample every ray at the same offsets (default: per-pixel jitter seeded by the frame "
                           "number, deterministic, no wood-grain rings)")
    look.add_argument("--seed", type=int, default=0, metavar="N",
                      help="added to the frame number to seed the jitter (default 0); the same seed gives "
                           "bit-identical files")
    mix = parser.add_argument_group("channels and label maps")
    mix.add_argument("--channels", metavar="LIST",
                     help=f"more channels after VOLUME's own, comma-separated: files of VOLUME's shape, or for a .vdb "
                          f"VOLUME more grids of it (at most {MAX_CHANNELS} channels in all; a multi-component NRRD, "
                          "MetaImage, TIFF or NIfTI VOLUME gives its components by itself); mixed per sample in "
                          "composite, added in mip / minip")
    mix.add_argument("--labels", metavar="TABLE",
                     help="render the last channel (VOLUME itself without --channels) as a label map coloured by "
                          "this 3D Slicer (.ctbl, .txt) or ITK-SNAP colour table, over the other channels "
                          "(composite mode); label values without an entry are magenta and listed in the log")
    mix.add_argument("--label-smooth", action="store_true",
                     help="with --labels: smooth label boundaries (the label of largest interpolated indicator) "
                          "instead of the nearest voxel's label")
    cut = parser.add_argument_group("clipping")
    cut.add_argument("--clip", type=parse_clip, action="append", default=[], metavar="X,Y,Z,NX,NY,NZ",
                     help=f"a clip plane through the point X,Y,Z with normal NX,NY,NZ (world units of the rendered "
                          f"scene), keeping the side the normal points to; repeatable, at most {MAX_CLIP_PLANES}; "
                          "X,Y,Z,NX,NY,NZ:X,Y,Z,NX,NY,NZ moves it from the first frame's plane to the last's")
    cut.add_argument("--crop", type=parse_crop, metavar="I0,J0,K0,I1,J1,K1",
                     help="keep only this box, in voxel index coordinates (voxel centres at integers, so the whole "
                          "volume is -0.5 .. n-0.5 on each axis)")
    cut.add_argument("--crop-outside", action="store_true",
                     help="with --crop: keep what lies outside the box instead (cut the box out of the volume)")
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
    look.add_argument("--level", choices=choices.ids(choices.RENDER_LEVELS), default="1",
                      help="composite volumes at full resolution (1, default) or a level of their resolution "
                           "pyramid (2, 4, 8: each voxel the average of 2^3, 4^3, 8^3), built and cached on first "
                           "use: quick renders of large volumes")
    farm.add_argument("--cache-folder", metavar="DIR",
                      help="where the resolution pyramids of large volumes are kept (default: beside the data in "
                           ".volray_cache, or $VOLRAY_CACHE_DIR)")
    farm.add_argument("--resume", action="store_true", help="skip frames whose output file already exists")
    farm.add_argument("--shard", type=parse_shard, metavar="I/N",
                      help="render only every N-th frame of the range, starting with the I-th (0 <= I < N), so N "
                           "workers running the same command cover every frame exactly once")
    farm.add_argument("--keep-going", action="store_true",
                      help="report a frame that fails and go on with the others (the exit status is still 1)")
    farm.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                      help="send the frames to the workers of this Dask scheduler (dask.distributed); every "
                           "worker needs a Python with bpy and distributed, and the VolRay files, the volumes and "
                           "the output folder at the same paths as here")
    return parser


def channel_list(text) -> list:
    """``--channels`` as its items (empty items are a usage error).

    >>> channel_list("b.nhdr, c.nhdr"), channel_list(None)
    (['b.nhdr', 'c.nhdr'], [])
    """
    if text is None:
        return []
    items = [item.strip() for item in str(text).split(",")]
    if not all(items):
        raise BatchUsageError(f"--channels must be comma-separated files or grid names, got {text!r}")
    return items


def _check_channel_args(parser, args) -> None:
    """What the channel options need that no file is read for; the channel count against the --tf count is checked
    by ``job.plan_job`` once VOLUME's components are known (still before any frame)."""
    try:
        args.channels = channel_list(args.channels)
    except BatchUsageError as exc:
        parser.error(str(exc))
    args.tfs = list(args.tf)
    args.tf = args.tfs[0] if len(args.tfs) == 1 else None  # the one-channel TF, as before
    if len(args.channels) + 1 > MAX_CHANNELS:
        parser.error(f"--channels lists {len(args.channels)} more channels; with VOLUME that is "
                     f"{len(args.channels) + 1}, and one object holds at most {MAX_CHANNELS}")
    if len(args.tfs) > MAX_CHANNELS:
        parser.error(f"--tf given {len(args.tfs)} times; at most one per channel ({MAX_CHANNELS} channels)")
    if args.label_smooth and not args.labels:
        parser.error("--label-smooth is for --labels")
    if args.labels and args.mode != "composite":
        parser.error(f"--labels renders a label map in composite mode, not --mode {args.mode}")
    if (args.channels or len(args.tfs) > 1) and args.mode not in choices.MIXTURE_MODES:
        parser.error(f"several channels render in {', '.join(choices.MIXTURE_MODES)} mode, not --mode {args.mode}")
    if args.window and (len(args.tfs) > 1 or args.channels):
        parser.error("--window is for one channel; give each channel's window in its --tf file")


def _resolve_quality_defaults(args) -> None:
    """The default is an error bound (``BATCH_MAX_ERROR``); a fixed --step or --early-termination, or --max-error 0,
    asks for fixed settings instead (step 0.5 voxel, early termination ``BATCH_EARLY_TERMINATION``)."""
    fixed = args.step is not None or args.early_termination is not None
    if args.max_error is None:
        args.max_error = 0.0 if fixed else BATCH_MAX_ERROR
    args.step = 0.5 if args.step is None else args.step
    args.early_termination = BATCH_EARLY_TERMINATION if args.early_termination is None else args.early_termination


def parse_args(argv, prog: str = "volray render") -> argparse.Namespace:
    """Parse and check the command line; any problem is a usage error (``SystemExit(2)``).

    Checks that need no files: sizes, ranges and combinations. File problems are found later (exit status 1).

    >>> args = parse_args(["v.nhdr", "--camera", "orbit:4", "--size", "48x40"])
    >>> args.size, str(args.camera), args.mode
    ((48, 40), 'orbit:4', 'composite')
    """
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    args.mode_given = args.mode is not None  # a VDB level set draws its surface unless a mode is asked for
    args.mode = args.mode or "composite"
    if args.step is not None and not (math.isfinite(args.step) and args.step >= STEP_VOXELS_MIN):
        parser.error(f"--step must be a number of voxels >= {STEP_VOXELS_MIN:g} (the smallest step VolRay takes), "
                     f"got {args.step}")
    if args.max_error is not None:
        if not (math.isfinite(args.max_error) and 0.0 <= args.max_error <= 0.5):
            parser.error(f"--max-error must be an error of linear RGBA in (0, 0.5] (like 0.0039 for 1/255), or 0 "
                         f"(off), got {args.max_error}")
        if args.max_error > 0.0 and args.step is not None:
            parser.error("give either --step or --max-error, not both (--max-error chooses the step)")
        if args.max_error > 0.0 and args.early_termination is not None:
            parser.error("give either --early-termination or --max-error, not both (--max-error chooses it)")
    _resolve_quality_defaults(args)
    low, high = EARLY_TERMINATION_RANGE
    if not (math.isfinite(args.early_termination) and low <= args.early_termination <= high):
        parser.error(f"--early-termination must be an opacity in [{low:g}, {high:g}] (1 is off), "
                     f"got {args.early_termination}")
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
    _check_channel_args(parser, args)
    if getattr(args, "crop_outside", False) and getattr(args, "crop", None) is None:
        parser.error("--crop-outside needs --crop I0,J0,K0,I1,J1,K1 (the box to cut out)")
    if len(args.clip) > MAX_CLIP_PLANES:
        parser.error(f"--clip given {len(args.clip)} times; at most {MAX_CLIP_PLANES} clip planes per volume")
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
    if args.time_index is not None and args.time_index < 0:
        parser.error(f"--time-index must be >= 0, got {args.time_index}")
    args.parser = parser
    return args
