"""``blender -c volray render VOLUME [options]``: the batch command of an installed extension.

Registering the extension registers the command line command ``volray`` (``bpy.utils.register_cli_command``);
Blender runs it after loading the enabled extensions, in background mode, and exits with the status it returns.
``render`` is :func:`.cli.main`, the same command as ``./volray render`` in a checkout, with the same exit status.
"""

from __future__ import annotations

import sys

import bpy

__all__ = ["COMMAND", "SUBCOMMANDS", "register", "run", "unregister"]

#: The identifier after ``blender -c``.
COMMAND = "volray"
#: Subcommand -> what it does (for the usage text).
SUBCOMMANDS = {"render": "render a volume file or time series to EXR frames (render --help lists the options)"}

_handle = None


def _usage() -> str:
    lines = [f"usage: blender -c {COMMAND} COMMAND [ARGS]", "", "commands:"]
    lines += [f"  {name:<8} {text}" for name, text in SUBCOMMANDS.items()]
    return "\n".join(lines)


def run(argv) -> int:
    """The command: ``argv`` is what follows ``blender -c volray`` (``['render', VOLUME, ...]``).

    Parameters
    ----------
    argv : list of str
        The subcommand and its arguments.

    Returns
    -------
    int
        The exit status: 0 done (or help shown), 1 inputs or frames failed, 2 a usage error, 128 + signal.
    """
    argv = list(argv)
    if argv[:1] in (["-h"], ["--help"], ["help"]):
        print(_usage())
        return 0
    if not argv:
        print(_usage(), file=sys.stderr)
        print(f"blender -c {COMMAND}: give a command, like: blender -c {COMMAND} render VOLUME --out frame_####.exr",
              file=sys.stderr)
        return 2
    name, rest = argv[0], argv[1:]
    if name == "render":
        from .cli import main

        return main(rest, prog=f"blender -c {COMMAND} render")
    print(_usage(), file=sys.stderr)
    print(f"blender -c {COMMAND}: unknown command {name!r}; the commands are: {', '.join(SUBCOMMANDS)}",
          file=sys.stderr)
    return 2


def register():
    global _handle
    _handle = bpy.utils.register_cli_command(COMMAND, run)


def unregister():
    global _handle
    if _handle is not None:
        bpy.utils.unregister_cli_command(_handle)
        _handle = None
