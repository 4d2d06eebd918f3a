"""The add-on's OSL sources and their inlined form (bpy-free).

Script nodes compile internal texts from a temporary file, so ``#include``
cannot find our headers; the add-on embeds each shader with its headers
inlined (once each, honouring the include guards by skipping repeats), which
also makes a saved .blend render without the add-on's files on disk.

``lama_physics.h`` and ``lama_situation.h`` are generated (``core.physics.oslgen``,
``scripts/generate_osl.py``); the ``.osl`` shaders are written by hand.
"""

import hashlib
import os
import re

SHADERS = ("lama_diffuse", "lama_conductor", "lama_dielectric", "lama_shader")
GENERATED = ("lama_physics.h", "lama_situation.h")

_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$', re.M)


def osl_dir():
    """The package's ``osl/`` folder."""
    return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "osl")


def inline_includes(text, folder=None):
    """``text`` with every ``#include "x"`` of our headers replaced by the header's text (once each)."""
    folder = folder or osl_dir()
    seen = set()

    def expand(src):
        def repl(match):
            header = match.group(1)
            if header in seen:
                return f"// {header} already included"
            seen.add(header)
            with open(os.path.join(folder, header), encoding="utf-8") as fh:
                body = fh.read()
            return f"// ---- begin {header} ----\n{expand(body)}\n// ---- end {header} ----"

        return _INCLUDE.sub(repl, src)

    return expand(text)


def inlined_source(name):
    """Source of shader ``name`` (without .osl) with its headers inlined."""
    with open(os.path.join(osl_dir(), name + ".osl"), encoding="utf-8") as fh:
        return inline_includes(fh.read())


def source_hash(name):
    return hashlib.sha1(inlined_source(name).encode()).hexdigest()[:12]
