"""VolRay's Blender properties: per-object volume settings and per-scene render settings.

Voxel data is never stored here: an object keeps its source path and read options, and the
data is (re)loaded through the data cache on file load, undo and render.
"""

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from ..core.choices import (
    CLIP_KEEP,
    EVALUATIONS,
    MAX_ERROR_METHODS,
    OBJECT_FRAME_MODES,
    RENDER_LEVELS,
    RENDER_MODES,
    enum_items,
)
from ..render.params import EARLY_TERMINATION_RANGE, STEP_VOXELS_MIN
from .mixture_properties import CLASSES as MIXTURE_CLASSES
from .mixture_properties import VolRayMixtureSettings
from .tf_tree import TREE_IDNAME

MODE_ITEMS = enum_items(RENDER_MODES)
FRAME_MODE_ITEMS = enum_items(OBJECT_FRAME_MODES)


def _is_tf_tree(_settings, tree):
    return tree.bl_idname == TREE_IDNAME


def frame_offset_property():
    """The sequence frame offset, defined once for the object settings and the import operators."""
    return IntProperty(
        name="Frame Offset",
        description="Added to the scene frame to get the file's frame number (file frame = scene frame + offset)",
        default=0,
    )


def frame_mode_property():
    """What a sequence shows outside its files, defined once for the object settings and the import operators."""
    return EnumProperty(
        name="Outside the Files",
        description="Which file is drawn at frames before the first or after the last file",
        items=FRAME_MODE_ITEMS,
        default="extend",
    )


class VolRayClipObject(bpy.types.PropertyGroup):
    """One clip entry of a volume: an Empty (a plane) or an object with bounds (a crop box), read every frame."""

    object: PointerProperty(
        name="Clip Object",
        description="An Empty cuts at its local XY plane; any other object crops to its bounding box (rotated and "
                    "scaled with it); its animation is followed",
        type=bpy.types.Object,
    )
    keep: EnumProperty(
        name="Keep",
        description="Which side of the clip object stays visible",
        items=enum_items(CLIP_KEEP),
        default="inside",
    )


class VolRayObjectSettings(bpy.types.PropertyGroup):
    is_volume: BoolProperty(
        name="VolRay Volume",
        description="Render this object's box as a VolRay volume",
        default=False,
    )
    source_path: StringProperty(
        name="Source",
        description="Volume file the voxels are read from (raw, .nhdr, .mhd or .vdb); not stored in the .blend",
        subtype="FILE_PATH",
        options={"PATH_SUPPORTS_BLEND_RELATIVE"},  # "//" paths (relative to the .blend) are the point
        default="",
    )
    read_options: StringProperty(
        name="Read Options",
        description="Reader options as JSON (shape, dtype, byte order, header bytes, spacing, grid)",
        default="{}",
    )
    tf_json: StringProperty(
        name="Transfer Function",
        description="Transfer function in VolRay's JSON format (docs/TF_JSON.md)",
        default="",
    )
    mode: EnumProperty(
        name="Mode",
        description="How samples along a ray are combined",
        items=MODE_ITEMS,
        default="composite",
    )
    tf_tree: PointerProperty(
        name="TF Tree",
        description="VolRay transfer-function node tree this volume is rendered with (overrides Transfer Function)",
        type=bpy.types.NodeTree,
        poll=_is_tf_tree,
    )
    tf_histogram_log: BoolProperty(
        name="Log Histogram",
        description="Show the histogram's counts on a logarithmic scale (log10(1 + count))",
        default=True,
    )
    isovalue: FloatProperty(
        name="Isovalue",
        description="Data value of the surface drawn in Isosurface mode, in data units",
        default=0.5,
    )
    evaluation: EnumProperty(
        name="Evaluation",
        description="How MIP, MinIP, Average and Isosurface evaluate the field along a ray",
        items=enum_items(EVALUATIONS),
        default="exact",
    )
    shading: BoolProperty(
        name="Gradient Shading",
        description="Shade composite samples with a headlight on the data gradient (costs about 6 extra fetches "
                    "per visible sample; off costs nothing)",
        default=False,
    )
    # Time series (addon/io/sequence_frames.py): the source path is one member or a #### pattern of a numbered sequence.
    use_sequence: BoolProperty(
        name="Sequence",
        description="The source is one file of a numbered sequence (smoke_0001.vdb ...), or a 4D NIfTI / TIFF "
                    "whose time points are the frames; what is drawn follows the scene frame, and only that file "
                    "or time point is read",
        default=False,
    )
    frame_offset: frame_offset_property()
    frame_mode: frame_mode_property()
    clip_objects: CollectionProperty(
        name="Clip Objects",
        description="Clip planes (Empties, at most 8) and a crop box (an object with bounds) cutting this volume",
        type=VolRayClipObject,
    )
    mixture: PointerProperty(
        name="Channels and Labels",
        description="Multi-channel volume and label map settings (addon/blender/mixture_properties.py)",
        type=VolRayMixtureSettings,
    )


class VolRayRenderSettings(bpy.types.PropertyGroup):
    step_voxels: FloatProperty(
        name="Step",
        description=("Distance between samples along a ray, in voxels of the smallest spacing (down to 0.001; a ray "
                     "takes at most Max Steps segments, so a tiny step may cut long rays short: they are counted "
                     "and reported)"),
        default=0.5, min=STEP_VOXELS_MIN, soft_min=0.05, soft_max=4.0, precision=3,
    )
    max_error: FloatProperty(
        name="Max Error",
        description=("0: render with the Step, Early Termination and Pre-Integration below. Above 0: final renders "
                     "(F12, batch) choose the cheapest step, method and early termination whose estimated max "
                     "error of the linear premultiplied RGBA is at most this (1/255 = 0.0039), from probe renders "
                     "on every 4th pixel, and report the estimate in the render stats and the EXR; the viewport "
                     "keeps the Step"),
        default=0.0, min=0.0, max=0.5, soft_max=0.02, precision=5, step=0.01,
    )
    max_error_method: EnumProperty(
        name="Method",
        description="How a max-error render picks plain or pre-integrated compositing",
        items=enum_items(MAX_ERROR_METHODS),
        default="fastest",
    )
    early_termination: FloatProperty(
        name="Early Termination",
        description=("Stop a ray once its opacity reaches this value; the colour lost behind is at most "
                     "1 - value (default: half an 8-bit level; 1 = off, exact; the batch command defaults to "
                     "1 - 1e-6)"),
        default=1.0 - 0.5 / 255.0, min=EARLY_TERMINATION_RANGE[0], max=EARLY_TERMINATION_RANGE[1], precision=6,
    )
    jitter: BoolProperty(
        name="Jitter",
        description="Offset each pixel's first sample (seeded by frame) to turn wood-grain banding into fine noise",
        default=False,
    )
    jitter_viewport: BoolProperty(
        name="Jitter in Viewport",
        description="Offset each pixel's first sample in the viewport",
        default=True,
    )
    preintegrated: BoolProperty(
        name="Pre-Integration",
        description="Integrate each segment exactly between its two end values (a table rebuilt when the TF or step "
                    "changes): sharp transfer functions need 8-16x fewer samples for the same error",
        default=False,
    )
    exact_filter: BoolProperty(
        name="Exact Filtering",
        description=("Trilinear and TF-table filtering in float32 in the shader instead of the GPU's filter, whose "
                     "sub-texel weights have 8 bits: exact where steep data meets a steep TF (small, magnified "
                     "volumes); about 2x the cost of a sample on llvmpipe. Max Error turns it on where it changes "
                     "the image"),
        default=False,
    )
    skipping: BoolProperty(
        name="Empty-Space Skipping",
        description="Jump over macro cells the transfer function makes fully transparent (changes no pixel)",
        default=True,
    )
    proxy_start: BoolProperty(
        name="Proxy Geometry Start",
        description="With skipping, rasterise the faces around visible macro cells to start each ray at its first "
                    "visible cell (object-order skipping; changes no pixel; measured slower than the shader's own "
                    "jumps on the CPU renderer, so off by default)",
        default=False,
    )
    frame_budget: FloatProperty(
        name="Viewport Frame Budget",
        description=("Seconds the first viewport redraw after a change may take: it draws a coarser image (fewer "
                     "pixels, a longer step) predicted to fit, then refines redraw by redraw to full quality, "
                     "which equals the final render (default 1/30 s)"),
        default=1.0 / 30.0, min=0.001, max=10.0, soft_max=0.5, precision=3, unit="TIME_ABSOLUTE",
    )
    render_level: EnumProperty(
        name="Render Level",
        description=("Resolution final renders (and the settled viewport) draw composite volumes at: the data, or a "
                     "level of its resolution pyramid (each voxel the average of 2^3, 4^3 ... voxels; built and "
                     "cached beside the data on first use), for quick renders of large volumes"),
        items=enum_items(RENDER_LEVELS), default="1",
    )
    render_meshes: BoolProperty(
        name="Meshes in Final Render",
        description=("Final renders also draw the scene's visible mesh objects (material viewport colour, studio "
                     "headlight, depth tested) and end each volume's rays at them; off: volumes only"),
        default=True,
    )
    max_texture_size: IntProperty(
        name="Max Texture Size",
        description="Largest edge of one 3D texture, in voxels (OpenGL 4.5 guarantees 2048); larger volumes are "
                    "split into bricks (composite) or downsampled with a warning (other modes)",
        default=2048, min=16, max=16384,
    )
    gpu_memory_mb: IntProperty(
        name="GPU Memory Budget",
        description="Most GPU memory one volume may hold, in MiB; a larger volume is drawn brick by brick, "
                    "uploading each in turn (slower, never more than this resident)",
        default=4096, min=1, subtype="NONE",
    )
    max_steps: IntProperty(
        name="Max Steps",
        description="Most segments per ray (llvmpipe stops any shader loop after 65,535 iterations); "
                    "truncated rays are counted and reported",
        default=60000, min=1, max=65000,
    )


_CLASSES = (VolRayClipObject, *MIXTURE_CLASSES, VolRayObjectSettings, VolRayRenderSettings)


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Object.volray = PointerProperty(type=VolRayObjectSettings)
    bpy.types.Scene.volray = PointerProperty(type=VolRayRenderSettings)


def unregister():
    del bpy.types.Scene.volray
    del bpy.types.Object.volray
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
