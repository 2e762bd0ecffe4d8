"""``./volray render VOLUME [options]`` from a checkout: the extension's batch command, ``addon/batch/cli.py``.

Importing ``tools`` loads the checkout as the ``volray`` package; this registers it in this bpy process (an
installed extension is registered by Blender, which runs the same command as ``blender -c volray render``).
"""

import sys
import time

from tools.volray_dev import registered_extension

if __name__ == "__main__":
    started = time.perf_counter()  # the reported start-up includes importing bpy and registering
    registered_extension()
    from volray.addon.batch.cli import main

    sys.exit(main(sys.argv[1:], started=started))
