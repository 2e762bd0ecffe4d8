"""The extension's preferences (Edit > Preferences > Extensions > VolRay): the pyramid cache folder.

Large volumes keep their resolution pyramid (issue 20) beside the data, or, set here, in one folder of the
user's choice (a fast disk, or where the data's folder is read-only). The value is handed to
``io.pyramid_cache.set_cache_folder`` when the extension registers and whenever it changes.
"""

from __future__ import annotations

import bpy
from bpy.props import StringProperty

from ..io import pyramid_cache

__all__ = ["VolRayPreferences", "register", "unregister"]


def _package() -> str:
    """The extension's add-on name (``bl_ext.<repository>.volray`` installed, ``volray`` from a checkout)."""
    return __package__.rsplit(".addon", 1)[0]


def _apply(self, _context=None) -> None:
    pyramid_cache.set_cache_folder(bpy.path.abspath(self.pyramid_cache_folder) if self.pyramid_cache_folder else None)


class VolRayPreferences(bpy.types.AddonPreferences):
    bl_idname = _package()

    pyramid_cache_folder: StringProperty(
        name="Pyramid Cache Folder",
        description=("Where the resolution pyramids of large volumes are stored (previews while the viewport "
                     "refines); empty: beside each data file (.volray_cache), or ~/.cache/volray where that "
                     "folder is read-only. $VOLRAY_CACHE_DIR applies when this is empty"),
        subtype="DIR_PATH", default="", update=_apply,
    )

    def draw(self, _context):
        self.layout.prop(self, "pyramid_cache_folder")


def register():
    bpy.utils.register_class(VolRayPreferences)
    addon = bpy.context.preferences.addons.get(VolRayPreferences.bl_idname)
    if addon is not None and addon.preferences is not None:
        _apply(addon.preferences)


def unregister():
    pyramid_cache.set_cache_folder(None)
    bpy.utils.unregister_class(VolRayPreferences)
