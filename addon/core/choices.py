"""Every list of choices VolRay offers, defined once (pure, no bpy).

Blender enums (``EnumProperty(items=...)``), argparse ``choices``, shader variants, readers and
error messages are all generated from these tables, so a mode, preset or voxel type added here
appears everywhere at once and cannot drift between the UI, the batch command and the shaders.

>>> ids(RENDER_MODES)
('composite', 'mip', 'minip', 'average', 'iso')
>>> enum_items(BYTE_ORDERS)[0]
('little', 'Little Endian', 'Least significant byte first (x86, ARM; most files)')
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "AUTO_WINDOWS", "BYTE_ORDERS", "CLIP_KEEP", "Choice", "DTYPES", "ENGINES", "FRAME_MODES", "NONFINITE_FILLS",
    "EVALUATED_MODES", "EVALUATIONS", "LABEL_BOUNDARIES", "MAX_ERROR_METHODS", "MIXTURE_MODES", "OBJECT_FRAME_MODES",
    "REF_UNITS", "RENDER_MODES", "TF_PRESETS", "WINDOW_MODES", "by_id", "enum_items", "ids",
]


@dataclass(frozen=True)
class Choice:
    """One option: the identifier stored in files and properties, the label shown, the tooltip."""

    id: str
    label: str
    description: str


@dataclass(frozen=True)
class RenderMode(Choice):
    #: The GLSL file that holds the mode's phases (march_begin / march_segment / march_end) in ``gpu_shaders/``.
    march: str = ""


@dataclass(frozen=True)
class VoxelType(Choice):
    #: numpy type code (byte order is applied by the reader).
    numpy: str = ""


@dataclass(frozen=True)
class Preset(Choice):
    #: Percentiles of the data the preset's window is fitted to when applied to a volume; ``None`` for the
    #: data's full range; absent (``()``) for presets with a window of their own in data units (Hounsfield).
    data_window: tuple | None = ()


@dataclass(frozen=True)
class FrameMode(Choice):
    #: Whether an object can use it (``clip`` would need the renderer to leave an object out).
    for_objects: bool = True


RENDER_MODES = (
    RenderMode("composite", "Composite", "Emission-absorption integral with the transfer function",
               "march_composite.glsl"),
    RenderMode("mip", "Maximum Intensity", "Colour of the largest value along each ray", "march_extreme.glsl"),
    RenderMode("minip", "Minimum Intensity", "Colour of the smallest value along each ray", "march_extreme.glsl"),
    RenderMode("average", "Average", "Colour of the mean value along each ray", "march_average.glsl"),
    RenderMode("iso", "Isosurface", "First surface where the value reaches the isovalue, shaded with a headlight",
               "march_iso.glsl"),
)

#: How MIP, MinIP, average and the isosurface evaluate the field along a ray (the shader feature 'sampled' is
#: the second).
#: Resolutions a final render draws composite volumes at (issue 20): the data, or a level of its pyramid; the id is
#: the level's factor.
RENDER_LEVELS = (
    Choice("1", "Full", "The data itself"),
    Choice("2", "1/2", "Every 2 x 2 x 2 voxels averaged"),
    Choice("4", "1/4", "Every 4 x 4 x 4 voxels averaged"),
    Choice("8", "1/8", "Every 8 x 8 x 8 voxels averaged"),
)

EVALUATIONS = (
    Choice("exact", "Exact per Cell",
           "The trilinear field itself in every voxel cell the ray crosses: its exact extremum (MIP, MinIP), "
           "mean (average) or first crossing (isosurface); agrees with the reference at any step"),
    Choice("sampled", "Sampled",
           "Only the values at the step's sample points (the isosurface refined by bisection, the mean by "
           "trapezoids): misses peaks and thin surfaces between samples; cheaper at small steps"),
)
#: The render modes the evaluation applies to.
EVALUATED_MODES = ("mip", "minip", "average", "iso")

#: The render modes a multi-channel volume offers (the mixture's composite, and additive MIP / MinIP); a label map
#: renders in composite only.
MIXTURE_MODES = ("composite", "mip", "minip")

#: How a label map is sampled (object panel, ``volray render --label-smooth``; docs/CONVENTIONS.md "Channels and
#: label maps").
LABEL_BOUNDARIES = (
    Choice("nearest", "Nearest", "The label of the nearest voxel: blocky boundaries, exactly the file's voxels"),
    Choice("smooth", "Smooth Boundary",
           "The label whose interpolated indicator is largest: smooth boundaries that still show only the labels "
           "on either side (never a label in between)"),
)

#: How a max-error render picks its compositing method (plain or pre-integrated).
MAX_ERROR_METHODS = (
    Choice("fastest", "Fastest Measured",
           "Plain or pre-integrated, whichever is measured faster on this machine: by the probes, and by full "
           "frames where the probes are within 2x (where both cost about the same, two runs may choose "
           "differently)"),
    Choice("plain", "Plain Sampling",
           "Midpoint sampling only: the choice depends on the images alone, so every run and every render worker "
           "draws the same pixels"),
)

ENGINES = (
    Choice("gpu", "GPU", "The GLSL ray caster"),
    Choice("reference", "Reference", "The float64 CPU reference renderer (slow; for checking a GPU image)"),
)

TF_PRESETS = (
    Preset("ct_bone", "CT Bone", "Bone in CT (window -500 .. 1500 HU)"),
    Preset("ct_soft_tissue", "CT Soft Tissue", "Soft tissue in CT (level 40, width 400 HU)"),
    Preset("mri", "MRI", "Grayscale MRI over the data's 1-99 % range, background clear", (1.0, 99.0)),
    Preset("smoke_density", "Smoke / Fire Density", "A physical medium: extinction proportional to density", None),
    Preset("grayscale_ramp", "Grayscale", "Grayscale with an opacity ramp over the data's 0.5-99.5 % range",
           (0.5, 99.5)),
)

DTYPES = (
    VoxelType("u8", "uint8", "Unsigned 8-bit integers", "u1"),
    VoxelType("i8", "int8", "Signed 8-bit integers", "i1"),
    VoxelType("u16", "uint16", "Unsigned 16-bit integers", "u2"),
    VoxelType("i16", "int16", "Signed 16-bit integers", "i2"),
    VoxelType("u32", "uint32", "Unsigned 32-bit integers", "u4"),
    VoxelType("i32", "int32", "Signed 32-bit integers", "i4"),
    VoxelType("f32", "float32", "32-bit floating point", "f4"),
    VoxelType("f64", "float64", "64-bit floating point", "f8"),
)

BYTE_ORDERS = (
    Choice("little", "Little Endian", "Least significant byte first (x86, ARM; most files)"),
    Choice("big", "Big Endian", "Most significant byte first (old workstations, some scanners)"),
)

NONFINITE_FILLS = (
    Choice("zero", "Zero", "Replace NaN and Inf voxels with 0"),
    Choice("min", "Smallest Value", "Replace NaN and Inf voxels with the smallest finite value"),
    Choice("none", "Keep", "Keep NaN and Inf voxels (they can blank whole rays); only count them"),
)

#: Which side of a clip object a volume keeps (object panel, ``volray render --clip`` keeps "inside"). An Empty is a
#: plane (its location and local XY plane), any other object a crop box (its bounding box in its local space).
CLIP_KEEP = (
    Choice("inside", "Keep Inside",
           "Plane (an Empty): keep the side its local Z axis points to; box (an object with bounds): keep what "
           "is inside its bounding box"),
    Choice("outside", "Keep Outside",
           "Plane: keep the side opposite its local Z axis; box: cut its bounding box out of the volume and keep "
           "the rest"),
)

FRAME_MODES = (
    FrameMode("extend", "Hold", "Hold the first file before the sequence and the last one after it"),
    FrameMode("clip", "Clip", "Show nothing outside the files' range", for_objects=False),
    FrameMode("repeat", "Repeat", "Loop the sequence"),
    FrameMode("ping_pong", "Ping-Pong", "Play the sequence forwards, then backwards"),
    FrameMode("error", "Error",
              "Fail the render at a frame that has no file of its own (batch jobs that need every frame)"),
)
#: The frame modes a VolRay object offers.
OBJECT_FRAME_MODES = tuple(mode for mode in FRAME_MODES if mode.for_objects)

#: The data ranges a window can be fitted to (the Window node's buttons, the auto-window operator).
AUTO_WINDOWS = (
    Preset("FULL", "Full Range", "Finite minimum to maximum", None),
    Preset("P1", "1-99 %", "1st to 99th percentile", (1.0, 99.0)),
    Preset("P05", "0.5-99.5 %", "0.5th to 99.5th percentile", (0.5, 99.5)),
)

REF_UNITS = (
    Choice("world", "World", "L_ref in world units (scene units)"),
    Choice("voxel", "Voxel", "L_ref in voxels of the volume's smallest spacing"),
)

WINDOW_MODES = (
    Choice("min_max", "Min / Max", "Lowest and highest data value of the window"),
    Choice("level_width", "Level / Width", "Centre and width of the window (radiology convention)"),
)


def ids(choices) -> tuple[str, ...]:
    """The identifiers of a table, in order (argparse ``choices``, validation)."""
    return tuple(choice.id for choice in choices)


def by_id(choices, identifier: str):
    """The entry with ``identifier``; an unknown one raises ``ValueError`` naming the known ones.

    >>> by_id(DTYPES, "u16").numpy
    'u2'
    >>> by_id(RENDER_MODES, "volume")
    Traceback (most recent call last):
    ...
    ValueError: unknown choice 'volume'; known: composite, mip, minip, average, iso
    """
    for choice in choices:
        if choice.id == identifier:
            return choice
    raise ValueError(f"unknown choice {identifier!r}; known: {', '.join(ids(choices))}")


def enum_items(choices, *, upper: bool = False) -> tuple[tuple[str, str, str], ...]:
    """``(identifier, label, description)`` triples for a Blender ``EnumProperty``.

    ``upper`` spells identifiers in capitals (Blender's convention for some older enums).
    """
    return tuple((c.id.upper() if upper else c.id, c.label, c.description) for c in choices)
