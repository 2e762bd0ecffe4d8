"""Run in a fresh bpy process: install the built zip into an empty user folder, then run its registered
``blender -c volray`` command the way Blender would, with the OpenEXR package unimportable and the repository
off sys.path, so only the installed copy and what Blender ships can be used. Prints a JSON summary.

    python -P install_and_command.py ZIP REPO_ROOT VOLUME OUT_EXR     (BLENDER_USER_RESOURCES set by the caller)

The bpy module has no ``blender`` binary to run ``-c``, so ``bpy.utils.register_cli_command`` is wrapped before
the extension is enabled and the command's function is called with what would follow ``blender -c volray``.
"""

import sys

sys.modules["OpenEXR"] = None  # before anything: Blender ships no OpenEXR package, so the product may not need it

import json  # noqa: E402
from pathlib import Path  # noqa: E402

MODULE = "bl_ext.user_default.volray"


def _repository_paths(repo_root: Path) -> list:
    """sys.path entries inside the repository (its virtual environment's site-packages excepted)."""
    inside = []
    for entry in sys.path:
        path = Path(entry or ".").resolve()
        if path.is_relative_to(repo_root) and not path.relative_to(repo_root).parts[0].startswith(".venv"):
            inside.append(entry)
    return inside


def install_extension(bpy, zip_path):
    """Install and enable the zip as Blender's extension tool does; returns ``(operator result, the command-line
    commands it registered)`` (the bpy module cannot run ``blender -c``, so the test calls them itself)."""
    commands = {}
    register = bpy.utils.register_cli_command

    def capture(name, fn):
        commands[name] = fn
        return register(name, fn)

    bpy.utils.register_cli_command = capture
    try:
        result = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default",
                                                          enable_on_install=True)
    finally:
        bpy.utils.register_cli_command = register
    return result, commands


def main(zip_path, repo_root, volume, out_exr):
    repo_root = Path(repo_root).resolve()
    summary = {"repository_on_path": _repository_paths(repo_root)}
    import bpy

    result, commands = install_extension(bpy, zip_path)
    summary.update(install=sorted(result), commands=sorted(commands),
                   module_file=getattr(sys.modules.get(MODULE), "__file__", None))
    run = commands["volray"]
    summary["help"] = run(["--help"])
    summary["unknown"] = run(["frobnicate"])
    summary["render"] = run(["render", volume, "--tf", "ct_bone", "--camera", "iso", "--size", "32x32",
                             "--out", out_exr])
    summary["openexr_blocked"] = sys.modules.get("OpenEXR", "missing") is None
    summary["volray_modules"] = sorted({n.split(".")[0] for n in sys.modules if n.split(".")[0] in ("volray", "tools")})
    summary["still_enabled"] = MODULE in bpy.context.preferences.addons and hasattr(bpy.types.Scene, "volray")
    print("SUMMARY " + json.dumps(summary))


if __name__ == "__main__":
    main(*sys.argv[-4:])
