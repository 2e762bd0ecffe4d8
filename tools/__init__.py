"""Developer tools (demo, benchmarks, fuzzing, soak); not part of the extension zip.

Importing ``tools`` makes the checkout importable as the ``volray`` package (without
registering anything), the same name the tests use, so ``from volray.addon.core import ...``
works in every tool.
"""

from .volray_dev import load_extension

load_extension()
