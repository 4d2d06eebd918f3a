"""Pack addon/lama_layers, osl/ and node_groups/ into one installable extension zip.

    python scripts/build_extension.py --out dist

The zip has the manifest at its root (Blender's extension layout); the OSL
sources go to ``osl/`` inside the package, where ``core.oslsource.osl_dir``
finds them, and the generated node-group library (if built) to ``node_groups/``.
"""

import argparse
import os
import sys
import tomllib
import zipfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PKG = os.path.join(ROOT, "addon", "lama_layers")


def build(out_dir):
    with open(os.path.join(PKG, "blender_manifest.toml"), "rb") as fh:
        manifest = tomllib.load(fh)
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, f"{manifest['id']}-{manifest['version']}.zip")
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for folder, dirs, files in os.walk(PKG):
            dirs[:] = [d for d in dirs if d != "__pycache__"]
            for name in sorted(files):
                full = os.path.join(folder, name)
                zf.write(full, os.path.relpath(full, PKG))
        for sub, exts in (("osl", (".osl", ".h")), ("node_groups", (".blend", ".md"))):
            src = os.path.join(ROOT, sub)
            for name in sorted(os.listdir(src)) if os.path.isdir(src) else ():
                if name.endswith(exts):
                    zf.write(os.path.join(src, name), f"{sub}/{name}")
    return path


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=os.path.join(ROOT, "dist"), help="folder for the zip (default dist/)")
    args = parser.parse_args(argv)
    print(build(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
