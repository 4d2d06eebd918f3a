"""Regenerate the OSL headers made from the single definitions (bpy-free).

    python scripts/generate_osl.py          # writes addon/lama_layers/osl/lama_physics.h, lama_situation.h
    python scripts/generate_osl.py --check  # exit 1 if they are stale (what tests/test_physics_parity.py checks)

``lama_physics.h`` comes from ``core/physics/formulas.py``, ``lama_situation.h``
from ``core/protocol.py``. Commit them: Blender compiles the shaders from them.
"""

import argparse
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "addon"))

from lama_layers.core import oslsource
from lama_layers.core.physics import oslgen


def expected():
    return {"lama_physics.h": oslgen.header_text(), "lama_situation.h": oslgen.situation_header_text()}


def stale():
    """Names of the generated headers whose committed text differs from what the definitions give."""
    out = []
    for name, text in expected().items():
        path = os.path.join(oslsource.osl_dir(), name)
        try:
            with open(path, encoding="utf-8") as fh:
                if fh.read() == text:
                    continue
        except FileNotFoundError:
            pass
        out.append(name)
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--check", action="store_true", help="only report stale headers (exit 1 if any)")
    args = p.parse_args(argv)
    if args.check:
        names = stale()
        for n in names:
            print(f"stale: {os.path.join(oslsource.osl_dir(), n)} (run python scripts/generate_osl.py)")
        return 1 if names else 0
    for name, text in expected().items():
        path = os.path.join(oslsource.osl_dir(), name)
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
