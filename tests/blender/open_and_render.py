"""Subprocess helper for the persistence tests: open a .blend in a fresh bpy process and render it to EXR.

Usage: ``python open_and_render.py scene.blend out.exr [frame]``; prints one JSON line with the render error (if
any), the VolRay objects found and their source paths. Not a test module (pytest does not collect it).
"""

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from tools.volray_dev import registered_extension  # noqa: E402

registered_extension()

import bpy  # noqa: E402

from volray.addon.blender import session  # noqa: E402

blend, exr = sys.argv[1], sys.argv[2]
bpy.ops.wm.open_mainfile(filepath=blend)
scene = bpy.context.scene
if len(sys.argv) > 3:
    scene.frame_set(int(sys.argv[3]))
scene.render.filepath = exr
error = ""
try:
    bpy.ops.render.render(write_still=True)
except RuntimeError as exc:  # background mode turns an engine's ERROR report into an exception
    error = str(exc)
objects = {obj.name: {"type": obj.type, "source_path": obj.volray.source_path}
           for obj in bpy.data.objects if obj.volray.is_volume}
engine_errors = list(session.current().last_render.errors)
print("RESULT " + json.dumps({"error": error, "engine_errors": engine_errors, "objects": objects}))
