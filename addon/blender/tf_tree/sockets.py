"""The socket types of the TF node tree: one per kind of value flowing between nodes (``tf_graph`` kinds)."""

from __future__ import annotations

import bpy

from ...core import tf_graph as tfe


class _Socket:
    def draw(self, context, layout, node, text):
        layout.label(text=text)

    @classmethod
    def draw_color_simple(cls):
        return cls.socket_color


class VolRayValuesSocket(_Socket, bpy.types.NodeSocket):
    """Data values of the bound volume, in data units"""

    bl_idname = "VolRayNodeSocketValues"
    bl_label = "Data Values"
    socket_color = (0.63, 0.63, 0.63, 1.0)


class VolRayWindowedSocket(_Socket, bpy.types.NodeSocket):
    """Windowed value t in [0, 1]"""

    bl_idname = "VolRayNodeSocketWindowed"
    bl_label = "Windowed Value"
    socket_color = (0.2, 0.6, 1.0, 1.0)


class VolRayColorSocket(_Socket, bpy.types.NodeSocket):
    """Colour over the windowed value"""

    bl_idname = "VolRayNodeSocketColor"
    bl_label = "Colour"
    socket_color = (0.78, 0.78, 0.16, 1.0)


class VolRayOpacitySocket(_Socket, bpy.types.NodeSocket):
    """Opacity per reference length over the windowed value"""

    bl_idname = "VolRayNodeSocketOpacity"
    bl_label = "Opacity"
    socket_color = (0.9, 0.9, 0.9, 1.0)


class VolRayGradientSocket(_Socket, bpy.types.NodeSocket):
    """Opacity factor over the gradient magnitude"""

    bl_idname = "VolRayNodeSocketGradient"
    bl_label = "Gradient Opacity"
    socket_color = (0.85, 0.4, 0.85, 1.0)


SOCKET_CLASSES = (VolRayValuesSocket, VolRayWindowedSocket, VolRayColorSocket, VolRayOpacitySocket,
                  VolRayGradientSocket)
SOCKET_IDNAMES = {tfe.VALUES: VolRayValuesSocket.bl_idname, tfe.WINDOWED: VolRayWindowedSocket.bl_idname,
                  tfe.COLOR: VolRayColorSocket.bl_idname, tfe.OPACITY: VolRayOpacitySocket.bl_idname,
                  tfe.GRADIENT: VolRayGradientSocket.bl_idname}
