"""Where VolRay's code starts on a Dask machine: the package loaded from its folder, by path (standard library only).

A Dask worker cannot import this package by name (a checkout is loaded by path as ``volray``, an installed
extension is ``bl_ext.<repository>.volray``), so this file is reached by its path, the same on every machine like
the volumes:

* the task the client submits unpickles as ``runpy.run_path(<this file>)["task_entry"]`` (``dask_worker``), the
  same as importing a module, by path; :func:`task_entry` loads the package from its folder once per process
  and renders the frame with ``dask_worker.render_frame_task``, whose frame server lives on between tasks;
* the frame server is this file run as a script, ``python -P .../dask_entry.py --serve``: it loads the package
  the same way and runs ``dask_worker.serve``.

Nothing is imported from the package at module level and nothing runs on import: the file is executed anew for
each task it is unpickled for.
"""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["load_package", "task_entry"]

#: The package's folder (the one with ``blender_manifest.toml``): this file is in ``addon/batch/`` below it.
PACKAGE_ROOT = Path(__file__).resolve().parents[2]


def load_package(package_root: str):
    """The package's ``addon.batch.dask_worker`` module, the package loaded (once) from ``package_root``.

    The package gets a name derived from its folder (not ``volray``), so one worker serving clients of two
    different folders keeps them apart.
    """
    import hashlib
    import importlib
    import importlib.util
    import socket

    root = Path(package_root)
    if not (root / "__init__.py").is_file() or not (root / "blender_manifest.toml").is_file():
        raise FileNotFoundError(f"the VolRay extension is not at {root} on {socket.gethostname()}: every Dask "
                                "worker needs the VolRay files (a checkout, or the installed extension's folder) at "
                                "the same path as the client")
    name = "volray_" + hashlib.sha256(str(root).encode("utf-8")).hexdigest()[:12]
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, root / "__init__.py",
                                                      submodule_search_locations=[str(root)])
        package = importlib.util.module_from_spec(spec)
        sys.modules[name] = package
        try:
            spec.loader.exec_module(package)
        except BaseException:
            del sys.modules[name]
            raise
    return importlib.import_module(name + ".addon.batch.dask_worker")


def task_entry(package_root: str, job_json: str, frame: int) -> dict:
    """The Dask task: render one frame with the package in ``package_root`` (``dask_worker.render_frame_task``)."""
    return load_package(package_root).render_frame_task(job_json, frame)


if __name__ == "__main__":
    if sys.argv[1:] != ["--serve"]:
        print(f"usage: python -P {Path(__file__).name} --serve   (started by VolRay's Dask task, not by hand)",
              file=sys.stderr)
        sys.exit(2)
    sys.exit(load_package(str(PACKAGE_ROOT)).serve())
