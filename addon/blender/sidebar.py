"""View3D > Sidebar > VolRay: the active volume's transfer function (tree, window, colour, opacity,
histogram picture, presets, files) and the render settings.

The histogram picture is built by ``histogram_image.histogram_image`` and shown through a
``bpy.utils.previews`` icon (not an ID, so nothing is written to the .blend and writing its
pixels is allowed while drawing). It is rebuilt only when the histogram, the TF or the scale
changed (the session's ``pictures.stats['histogram_images']`` counts rebuilds); the histogram
itself is computed by operators, never by drawing.
"""

from __future__ import annotations

import bpy

from ..core import tf_graph as tfe
from . import session
from . import tf_tree as tf_nodes
from .panels import draw_object_settings, draw_render_settings

PICTURE_SIZE = 256  # previews are shown square; 256 columns = one per histogram bin


def histogram_icon(obj, tf, log):
    """Icon id of the histogram picture for ``obj`` with ``tf`` drawn over it; None if no histogram yet.

    (Blender assigns preview icons only with a UI: in background mode the id is 0.)
    """
    from ..core.histogram_image import histogram_image

    hist = tf_nodes.cached_histogram(obj)
    if hist is None or tf is None:
        return None
    pictures = session.current().pictures
    previews = pictures.collection()
    name = f"volray_hist_{obj.name}"
    key = (id(hist), tf.content_hash(), bool(log))
    preview = previews.get(name) or previews.new(name)
    if pictures.keys.get(name) != key:
        pictures.stats["histogram_images"] += 1
        picture = histogram_image(hist, tf, PICTURE_SIZE, PICTURE_SIZE, log=log)
        preview.image_size = (PICTURE_SIZE, PICTURE_SIZE)
        preview.image_pixels_float[:] = picture.ravel()
        pictures.keys[name] = key
    return preview.icon_id


def draw_tf_panel(layout, context):
    """Everything the TF panel shows; the panel's ``draw`` calls only this."""
    obj = context.object
    settings = obj.volray
    layout.template_ID(settings, "tf_tree", new="volray.tf_tree_new")
    tree = settings.tf_tree
    if tree is None:
        layout.label(text="Default: grayscale over the 0.5-99.5 % range", icon="INFO")
        return
    tf, error = tf_nodes.tree_tf_or_last_valid(tree)
    if error is not None:
        box = layout.box()
        box.label(text=str(error), icon="ERROR")
        if tf is not None:
            box.label(text="Rendering with the last valid transfer function")
    nodes = tf_nodes.path_nodes(tree)
    if tfe.WINDOW in nodes:
        box = layout.box()
        box.label(text="Window (data units)", icon="SEQ_HISTOGRAM")
        tf_nodes.draw_window(box, nodes[tfe.WINDOW])
    if tfe.COLORMAP in nodes:
        box = layout.box()
        box.label(text="Colour", icon="COLOR")
        tf_nodes.draw_colormap(box, nodes[tfe.COLORMAP])
    if tfe.OPACITY_NODE in nodes:
        box = layout.box()
        box.label(text="Opacity", icon="MOD_OPACITY")
        tf_nodes.draw_opacity(box, nodes[tfe.OPACITY_NODE])
    draw_histogram(layout, obj, tf, tree)
    row = layout.row(align=True)
    row.operator_menu_enum("volray.tf_apply_preset", "preset", text="Preset", icon="PRESET")
    row = layout.row(align=True)
    row.operator("volray.tf_save_json", text="Save", icon="EXPORT")
    row.operator("volray.tf_load_json", text="Load", icon="IMPORT")
    row = layout.row(align=True)
    row.operator("volray.tf_import_paraview", text="ParaView")
    row.operator("volray.tf_import_slicer_vp", text="Slicer .vp")


def draw_histogram(layout, obj, tf, tree):
    box = layout.box()
    row = box.row()
    row.label(text="Histogram", icon="GRAPH")
    row.prop(obj.volray, "tf_histogram_log", text="Log")
    icon = histogram_icon(obj, tf, obj.volray.tf_histogram_log)
    if icon is not None:
        box.template_icon(icon_value=icon, scale=10.0)
        hist = tf_nodes.cached_histogram(obj)
        box.label(text=f"{hist.edges[0]:.5g} .. {hist.edges[-1]:.5g} (data units)")
    else:
        op = box.operator("volray.tf_refresh_volume", text="Compute Histogram", icon="FILE_REFRESH")
        op.tree_name = tree.name


def draw_render_panel(layout, context):
    layout.use_property_split = True
    if context.object is not None and context.object.volray.is_volume:
        draw_object_settings(layout, context.object.volray)
    draw_render_settings(layout, context.scene.volray)


class VOLRAY_PT_view3d_tf(bpy.types.Panel):
    bl_label = "Transfer Function"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "VolRay"

    @classmethod
    def poll(cls, context):
        return context.object is not None and context.object.volray.is_volume

    def draw(self, context):
        draw_tf_panel(self.layout, context)


class VOLRAY_PT_view3d_render(bpy.types.Panel):
    bl_label = "Rendering"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "VolRay"

    def draw(self, context):
        draw_render_panel(self.layout, context)


_CLASSES = (VOLRAY_PT_view3d_tf, VOLRAY_PT_view3d_render)


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
    session.current().pictures.clear()  # its preview icons go with the panels that show them
