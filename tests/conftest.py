"""Make the repository root importable so tests can ``import addon.<module>``.

The root's own ``__init__.py`` (the Blender extension entry point) is not imported by this:
``addon`` is found as a top-level package on ``sys.path``.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
