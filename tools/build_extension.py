"""Validate and build the extension zip with Blender's own extension tool (``blender_ext.py``).

    ./volray build [--out dist]

The tool ships inside the bpy module (``bpy/<ver>/scripts/addons_core/bl_pkg/cli``), so the
same validator Blender's extension platform uses checks the manifest and the build.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def blender_ext_tool() -> Path:
    """Path of Blender's ``blender_ext.py`` inside the installed bpy module."""
    import importlib.util

    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("the bpy module is not installed; run ./volray setup")
    bpy_dir = Path(list(spec.submodule_search_locations)[0])
    found = sorted(bpy_dir.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        raise RuntimeError(f"blender_ext.py not found under {bpy_dir}")
    return found[-1]


def run_tool(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(blender_ext_tool()), *args], capture_output=True, text=True)


def validate(source: Path = ROOT) -> subprocess.CompletedProcess:
    return run_tool("validate", str(source))


def build(output_dir: Path, source: Path = ROOT) -> Path:
    """Build the zip into ``output_dir`` and return its path (raises with the tool's output)."""
    output_dir.mkdir(parents=True, exist_ok=True)
    result = run_tool("build", "--source-dir", str(source), "--output-dir", str(output_dir))
    if result.returncode != 0:
        raise RuntimeError(f"blender_ext build failed:\n{result.stdout}\n{result.stderr}")
    zips = sorted(output_dir.glob("volray-*.zip"), key=lambda p: p.stat().st_mtime)
    if not zips:
        raise RuntimeError(f"blender_ext build wrote no zip into {output_dir}:\n{result.stdout}")
    return zips[-1]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="volray build", description="Validate and build the VolRay extension zip.")
    parser.add_argument("--out", default=str(ROOT / "dist"), help="output folder (default dist/)")
    args = parser.parse_args(argv)
    checked = validate()
    print(checked.stdout.strip() or checked.stderr.strip())
    if checked.returncode != 0:
        return 1
    path = build(Path(args.out))
    print(f"built {path}")
    print("Install in Blender: Edit > Preferences > Get Extensions > Install from Disk, pick this zip.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
