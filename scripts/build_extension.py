"""Build the extension zip with Blender's own extension builder, from the add-on's tracked files.

    python scripts/build_extension.py --out dist        # dist/lama_layers-<version>.zip

The package is ``addon/lama_layers`` alone (its OSL sources live inside it). Only
the files git tracks there are packed -- copied to a scratch folder first, so an
editor's swap file or a stray build product never ships -- and the zip is made
and then checked by ``blender_ext.py build`` / ``validate``, what
``blender --command extension`` and the extensions platform run.
"""

import argparse
import glob
import os
import shutil
import subprocess
import sys
import tempfile
import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PKG = os.path.join(ROOT, "addon", "lama_layers")


class BuildError(RuntimeError):
    pass


def blender_ext():
    """Path of Blender's ``blender_ext.py`` in the bpy module."""
    import importlib.util

    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise BuildError("the bpy module is not installed (make venv)")
    found = glob.glob(os.path.join(spec.submodule_search_locations[0], "*", "scripts", "addons_core", "bl_pkg",
                                   "cli", "blender_ext.py"))
    if not found:
        raise BuildError("bpy has no addons_core/bl_pkg/cli/blender_ext.py")
    return found[0]


def tracked_files():
    """The add-on's files git tracks (relative to the package)."""
    try:
        out = subprocess.run(["git", "ls-files", "-z", "--", "."], cwd=PKG, capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError) as e:
        raise BuildError(f"cannot list the tracked files with git ({e}); build from a git checkout") from None
    files = [f for f in out.stdout.decode().split("\0") if f]
    if "blender_manifest.toml" not in files:
        raise BuildError("blender_manifest.toml is not tracked")
    return files


def manifest():
    with open(os.path.join(PKG, "blender_manifest.toml"), "rb") as fh:
        return tomllib.load(fh)


def run_ext(*args):
    proc = subprocess.run([sys.executable, blender_ext(), *args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"blender_ext.py {args[0]} failed:\n{proc.stdout}{proc.stderr}")
    return proc.stdout


def build(out_dir):
    m = manifest()
    out_dir = os.path.abspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, f"{m['id']}-{m['version']}.zip")
    with tempfile.TemporaryDirectory(prefix="lama_ext_") as tmp:
        src = os.path.join(tmp, m["id"])
        for rel in tracked_files():
            dst = os.path.join(src, rel)
            os.makedirs(os.path.dirname(dst), exist_ok=True)
            shutil.copy2(os.path.join(PKG, rel), dst)
        if os.path.exists(path):
            os.remove(path)
        run_ext("build", "--source-dir", src, "--output-filepath", path)
    run_ext("validate", path)
    return path


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=os.path.join(ROOT, "dist"), help="folder for the zip (default dist/)")
    args = parser.parse_args(argv)
    try:
        print(build(args.out))
    except BuildError as e:
        print(f"build_extension: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
