"""Import the repository as the ``volray`` package, the one name every module has in the tests.

Inside Blender the extension is ``bl_ext.<repo>.volray``; here the checkout (whatever its folder
is called) is loaded under ``volray`` without registering anything, so ``volray.addon.core`` works
in a plain Python without bpy. ``tests/support`` holds helpers shared by several tiers.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for path in (ROOT, ROOT / "tests" / "support"):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

from tools.volray_dev import load_extension  # noqa: E402

load_extension()
