"""Render-properties panel for VolRay's scene settings and an object panel for volume settings."""

import bpy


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
        layout = self.layout
        layout.use_property_split = True
        settings = context.scene.volray
        layout.prop(settings, "step_voxels")
        layout.prop(settings, "early_termination")
        layout.prop(settings, "jitter")
        layout.prop(settings, "jitter_viewport")
        layout.prop(settings, "max_steps")


class VOLRAY_PT_object(bpy.types.Panel):
    bl_label = "VolRay Volume"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "object"

    @classmethod
    def poll(cls, context):
        return context.object is not None and context.object.volray.is_volume

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        settings = context.object.volray
        layout.prop(settings, "source_path")
        layout.prop(settings, "mode")


_CLASSES = (VOLRAY_PT_render, VOLRAY_PT_object)
register, unregister = bpy.utils.register_classes_factory(_CLASSES)
