"""Embed, compile and query the Lama OSL shaders inside Blender.

Compiling happens before a shader is put in a tree: a shader that does not
compile raises :class:`OSLCompileError` carrying the compiler's message, and
the user's node tree is left untouched.
"""

import os
import tempfile

import bpy

from ..core import oslsource
from . import render

TEXT_PREFIX = ".lama_"


class OSLCompileError(RuntimeError):
    pass


def text_name(shader):
    return f"{TEXT_PREFIX}{shader.removeprefix('lama_')}.osl"


def compile_source(source, shader="shader"):
    """Compile ``source``; return the .oso path, or raise OSLCompileError with oslc's output."""
    import _cycles

    render.fix_oslquery_path()
    folder = tempfile.mkdtemp(prefix="lama_osl_")
    src = os.path.join(folder, shader + ".osl")
    oso = os.path.join(folder, shader + ".oso")
    with open(src, "w", encoding="utf-8") as fh:
        fh.write(source)
    log = os.path.join(folder, "oslc.log")
    # oslc writes its diagnostics to the process's stderr: capture that fd.
    saved = os.dup(2)
    with open(log, "w") as fh:
        os.dup2(fh.fileno(), 2)
        try:
            ok = _cycles.osl_compile(src, oso)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
    if not ok or not os.path.isfile(oso):
        with open(log, encoding="utf-8", errors="replace") as fh:
            message = fh.read().strip() or "oslc reported failure without a message"
        raise OSLCompileError(f"OSL shader {shader!r} failed to compile:\n{message}")
    return oso


def query(oso):
    """Parameters of a compiled shader: a list of dicts (name, type, default, metadata, is_output, is_closure)."""
    render.fix_oslquery_path()
    import oslquery

    q = oslquery.OSLQuery(oso)
    params = []
    for p in q.parameters:
        meta = {m.name: m.value for m in p.metadata}
        params.append({
            "name": p.name,
            "type": str(p.type),
            "default": p.value,
            "is_output": bool(p.isoutput),
            "is_closure": bool(p.isclosure),
            "meta": meta,
        })
    return params


_param_cache = {}


def shader_params(shader):
    """Compile our shader once per source version and return its parameters."""
    source = oslsource.inlined_source(shader)
    key = (shader, hash(source))
    if key not in _param_cache:
        _param_cache[key] = query(compile_source(source, shader))
    return _param_cache[key]


def ensure_text(shader):
    """The internal text datablock holding ``shader``'s inlined source, up to date.

    Compiles the source first so a broken shader never reaches a tree.
    """
    source = oslsource.inlined_source(shader)
    shader_params(shader)  # raises OSLCompileError before anything is changed
    name = text_name(shader)
    text = bpy.data.texts.get(name)
    if text is None:
        text = bpy.data.texts.new(name)
    if text.as_string() != source:
        text.from_string(source)
    text.use_fake_user = False
    return text


def script_node(tree, shader, location=(0, 0)):
    """An internal-mode Script node running ``shader`` in ``tree``."""
    render.fix_oslquery_path()
    text = ensure_text(shader)
    node = tree.nodes.new("ShaderNodeScript")
    node.mode = "INTERNAL"
    node.script = text
    node.location = location
    node.label = shader
    if not node.outputs:
        # Assigning a script compiles it only when the scene's engine is Cycles;
        # compile through Cycles' own script-node updater whatever the engine.
        import cycles.osl

        messages = []
        cycles.osl.update_script_node(node, lambda level, msg: messages.append(f"{level}: {msg}"))
        if messages and not node.outputs:
            raise OSLCompileError(f"Cycles could not compile {text.name}: " + "; ".join(messages))
    if not node.outputs:
        raise OSLCompileError(f"Cycles could not compile {text.name} for the Script node "
                              "(is Cycles with OSL available in this build?)")
    return node
