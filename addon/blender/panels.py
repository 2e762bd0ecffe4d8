"""Render-properties panel for VolRay's scene settings and an object panel for volume settings."""

import bpy

from ..core.choices import EVALUATED_MODES
from . import mixture_panel


def draw_render_settings(layout, settings):
    """Scene-wide quality and limits (Properties > Render and the 3D view's sidebar)."""
    layout.prop(settings, "max_error")
    if settings.max_error > 0.0:
        layout.prop(settings, "max_error_method")
    chosen = layout.column()
    chosen.active = settings.max_error <= 0.0  # a final render with a max error chooses these itself
    chosen.prop(settings, "step_voxels")
    chosen.prop(settings, "early_termination")
    chosen.prop(settings, "preintegrated")
    chosen.prop(settings, "exact_filter")
    layout.prop(settings, "skipping")
    if settings.skipping:
        layout.prop(settings, "proxy_start")
    layout.prop(settings, "jitter")
    layout.prop(settings, "jitter_viewport")
    layout.prop(settings, "frame_budget")
    layout.prop(settings, "render_meshes")
    layout.prop(settings, "render_level")
    layout.prop(settings, "max_steps")
    layout.prop(settings, "max_texture_size")
    layout.prop(settings, "gpu_memory_mb")


def draw_object_settings(layout, settings):
    """One volume's source, mode and time-series settings."""
    layout.prop(settings, "source_path")
    layout.prop(settings, "mode")
    if settings.mode == "iso":
        layout.prop(settings, "isovalue")
    if settings.mode in EVALUATED_MODES:
        layout.prop(settings, "evaluation")
    if settings.mode == "composite":
        layout.prop(settings, "shading")
    layout.prop(settings, "use_sequence")
    if settings.use_sequence:
        layout.prop(settings, "frame_offset")
        layout.prop(settings, "frame_mode")
    draw_clip_objects(layout, settings)
    mixture_panel.draw_channels(layout, settings)
    mixture_panel.draw_label_map(layout, settings)


def draw_clip_objects(layout, settings):
    """The clip entries: an object (Empty: plane; with bounds: crop box) and the side kept, each removable."""
    box = layout.box()
    header = box.row()
    header.label(text="Clipping", icon="MOD_BOOLEAN")
    header.operator("volray.clip_add", text="", icon="ADD")
    for index, entry in enumerate(settings.clip_objects):
        row = box.row(align=True)
        row.prop(entry, "object", text="")
        row.prop(entry, "keep", text="")
        row.operator("volray.clip_remove", text="", icon="X").index = index


class VOLRAY_PT_render(bpy.types.Panel):
    bl_label = "VolRay"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"
    COMPAT_ENGINES = {"VOLRAY"}

    @classmethod
    def poll(cls, context):
        return context.engine in cls.COMPAT_ENGINES

    def draw(self, context):
        self.layout.use_property_split = True
        draw_render_settings(self.layout, context.scene.volray)


class VOLRAY_PT_object(bpy.types.Panel):
    bl_label = "VolRay Volume"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "object"

    @classmethod
    def poll(cls, context):
        return context.object is not None and context.object.volray.is_volume

    def draw(self, context):
        self.layout.use_property_split = True
        draw_object_settings(self.layout, context.object.volray)


_CLASSES = (VOLRAY_PT_render, VOLRAY_PT_object)
register, unregister = bpy.utils.register_classes_factory(_CLASSES)
