"""Validate and build the extension zip with Blender's own extension tool (``blender_ext.py``).

    ./volray build [--out dist]

The tool ships inside the bpy module (``bpy/<ver>/scripts/addons_core/bl_pkg/cli``), so the
same validator Blender's extension platform uses checks the manifest and the build.

The wheels the manifest lists (``wheels/*.whl``, not kept in git) are downloaded first when missing: pip, by the
exact name and version in the file name, without dependencies, binary only (every one is a pure wheel).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tomllib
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


def manifest_wheels(source: Path = ROOT) -> list[Path]:
    """The wheel files ``blender_manifest.toml`` lists, as paths under ``source``."""
    manifest = tomllib.loads((source / "blender_manifest.toml").read_text(encoding="utf-8"))
    return [(source / entry).resolve() for entry in manifest.get("wheels", [])]


def ensure_wheels(source: Path = ROOT) -> list[Path]:
    """Download the manifest's wheels that are missing and drop other wheels there (the build zips the whole
    folder, so a stale version would ship too); return the paths of the manifest's wheels."""
    wheels = manifest_wheels(source)
    for stale in {w.parent for w in wheels}:
        for other in stale.glob("*.whl"):
            if other not in wheels:
                other.unlink()
    for wheel in wheels:
        if wheel.is_file():
            continue
        match = re.fullmatch(r"([A-Za-z0-9_.]+)-([^-]+)-py3-none-any\.whl", wheel.name)
        if not match:
            raise RuntimeError(f"{wheel.name}: the manifest must list pure wheels (name-version-py3-none-any.whl)")
        wheel.parent.mkdir(parents=True, exist_ok=True)
        result = subprocess.run([sys.executable, "-m", "pip", "download", "-q", "--disable-pip-version-check",
                                 "--no-deps", "--only-binary=:all:", f"{match[1]}=={match[2]}", "-d",
                                 str(wheel.parent)], capture_output=True, text=True)
        if result.returncode != 0 or not wheel.is_file():
            raise RuntimeError(f"pip could not download {wheel.name}:\n{result.stdout}\n{result.stderr}")
    return wheels


def validate(source: Path = ROOT) -> subprocess.CompletedProcess:
    ensure_wheels(source)
    return run_tool("validate", str(source))


def build(output_dir: Path, source: Path = ROOT) -> Path:
    """Build the zip into ``output_dir`` and return its path (raises with the tool's output)."""
    output_dir.mkdir(parents=True, exist_ok=True)
    ensure_wheels(source)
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
