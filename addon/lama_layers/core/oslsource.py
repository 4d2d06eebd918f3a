"""Find the project's OSL sources and inline their headers (bpy-free).

Script nodes compile internal texts from a temporary file, so ``#include``
cannot find our headers; the add-on embeds each shader with its headers
inlined (once each, honouring the include guards by skipping repeats), which
also makes a saved .blend render without the add-on's files on disk.
"""

import hashlib
import os
import re

SHADERS = ("lama_diffuse", "lama_conductor", "lama_dielectric", "lama_coating", "lama_shader")

_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$', re.M)


def osl_dir():
    """The OSL folder: inside the package when installed from the extension zip,
    the repository's top-level ``osl/`` when run from a checkout."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    for candidate in (os.path.join(here, "osl"), os.path.join(here, "..", "..", "osl")):
        if os.path.isfile(os.path.join(candidate, "lama_common.h")):
            return os.path.normpath(candidate)
    raise FileNotFoundError(f"Lama OSL sources not found next to {here} (expected osl/lama_common.h)")


def inlined_source(name, folder=None):
    """Source of shader ``name`` (without .osl) with its headers inlined."""
    folder = folder or osl_dir()
    seen = set()

    def expand(filename):
        path = os.path.join(folder, filename)
        if not os.path.isfile(path):  # a shader outside osl/ may include our headers
            path = os.path.join(osl_dir(), filename)
        with open(path, encoding="utf-8") as fh:
            text = fh.read()

        def repl(match):
            header = match.group(1)
            if header in seen:
                return f"// {header} already included"
            seen.add(header)
            return f"// ---- begin {header} ----\n{expand(header)}\n// ---- end {header} ----"

        return _INCLUDE.sub(repl, text)

    return expand(name + ".osl")


def source_hash(name, folder=None):
    return hashlib.sha1(inlined_source(name, folder).encode()).hexdigest()[:12]
