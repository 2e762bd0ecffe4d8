"""Properties of multi-channel volumes and label maps (``obj.volray.mixture``): saved in the .blend, undoable and
animatable like every VolRay setting; the voxels stay in the files.

* ``channels``: empty for a scalar object; else every channel of the object, in order (at most
  ``core.channels.MAX_CHANNELS``), each a component of a file (the object's own file when its path is empty) with
  its own TF (node tree or JSON, as the object's), window and visibility;
* the label map: ``label_map`` makes the object's volume (or, with channels, channel ``label_channel``) a label map,
  coloured by the ``labels`` table (value, name, linear colour, opacity, visibility).
"""

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from ..core.channels import MAX_CHANNELS
from ..core.choices import LABEL_BOUNDARIES, enum_items
from .tf_tree import TREE_IDNAME


def _is_tf_tree(_settings, tree):
    return tree.bl_idname == TREE_IDNAME


class VolRayChannel(bpy.types.PropertyGroup):
    """One channel: a component of a file, its TF and window (``name``: what the panel shows)."""

    source_path: StringProperty(
        name="Source",
        description="File this channel is read from; empty = the object's own source file",
        subtype="FILE_PATH",
        options={"PATH_SUPPORTS_BLEND_RELATIVE"},
        default="",
    )
    read_options: StringProperty(
        name="Read Options",
        description="Reader options of this channel as JSON (a VDB grid name, a raw layout); empty = the object's",
        default="",
    )
    component: IntProperty(
        name="Component",
        description="Which component of a multi-component file (0 = the first)",
        default=0, min=0, max=MAX_CHANNELS - 1,
    )
    visible: BoolProperty(
        name="Visible",
        description="Draw this channel (a hidden channel is neither uploaded nor sampled)",
        default=True,
    )
    tf_tree: PointerProperty(
        name="TF Tree",
        description="VolRay transfer-function node tree of this channel (overrides its Transfer Function)",
        type=bpy.types.NodeTree,
        poll=_is_tf_tree,
    )
    tf_json: StringProperty(
        name="Transfer Function",
        description="This channel's transfer function in VolRay's JSON format; empty (and no tree) = a grayscale "
                    "ramp over the channel's 0.5-99.5 % range",
        default="",
    )
    use_window: BoolProperty(
        name="Window",
        description="Replace the TF's window by Min .. Max (data units of this channel)",
        default=False,
    )
    window_min: FloatProperty(name="Min", description="Lowest value of the channel's window (data units)",
                              default=0.0)
    window_max: FloatProperty(name="Max", description="Highest value of the channel's window (data units)",
                              default=1.0)


class VolRayLabel(bpy.types.PropertyGroup):
    """One row of the label table (``name``: the label's name)."""

    value: IntProperty(name="Value", description="The label's voxel value", default=1)
    colour: FloatVectorProperty(
        name="Colour",
        description="The label's colour (linear; colour tables' sRGB colours are converted on import)",
        subtype="COLOR", size=3, min=0.0, soft_max=1.0, default=(1.0, 1.0, 1.0),
    )
    opacity: FloatProperty(
        name="Opacity",
        description="Opacity of a slab one voxel thick of this label",
        default=1.0, min=0.0, max=1.0,
    )
    visible: BoolProperty(name="Visible", description="Draw this label (hidden: fully transparent)", default=True)


class VolRayMixtureSettings(bpy.types.PropertyGroup):
    channels: CollectionProperty(
        name="Channels",
        description=f"The object's channels (at most {MAX_CHANNELS}), mixed per sample in one march; empty for a "
                    "scalar volume",
        type=VolRayChannel,
    )
    label_map: BoolProperty(
        name="Label Map",
        description="The volume (with channels: the Label Channel) holds integer labels, drawn with the label "
                    "table's colours and never interpolated (composite mode)",
        default=False,
    )
    label_channel: IntProperty(
        name="Label Channel",
        description="Which channel holds the labels (1 = the first)",
        default=1, min=1, max=MAX_CHANNELS,
    )
    label_over_scalar: BoolProperty(
        name="Over Scalar Channels",
        description="Draw the other visible channels with their TFs together with the labels (one medium); off: "
                    "the labels alone",
        default=True,
    )
    label_boundary: EnumProperty(
        name="Boundary",
        description="How the label map is sampled between voxels",
        items=enum_items(LABEL_BOUNDARIES),
        default="nearest",
    )
    labels: CollectionProperty(name="Labels", description="Colour, opacity and visibility per label value",
                               type=VolRayLabel)
    label_table_path: StringProperty(
        name="Colour Table",
        description="The 3D Slicer or ITK-SNAP colour table the labels were last imported from (for reference)",
        subtype="FILE_PATH",
        default="",
    )


CLASSES = (VolRayChannel, VolRayLabel, VolRayMixtureSettings)
