"""Embed, compile and query the Lama OSL shaders inside Blender.

Compiling happens before a shader is put in a tree: a shader that does not
compile raises :class:`OSLCompileError` carrying the compiler's message, and
the user's node tree is left untouched. Compiler scratch files go into one
temporary folder per compile, removed at once.
"""

import os
import shutil
import tempfile

import bpy

from ..core import oslsource
from . import engine

TEXT_PREFIX = ".lama_"


class OSLCompileError(RuntimeError):
    pass


def text_name(shader):
    return f"{TEXT_PREFIX}{shader.removeprefix('lama_')}.osl"


def compile_source(source, shader="shader"):
    """Compile ``source``; return its parameters (see :func:`query`), or raise OSLCompileError."""
    import _cycles

    engine.fix_oslquery_path()
    folder = tempfile.mkdtemp(prefix="lama_osl_")
    try:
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
        return query(oso)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def query(oso):
    """Parameters of a compiled shader: a list of dicts (name, type, default, metadata, is_output, is_closure)."""
    engine.fix_oslquery_path()
    import oslquery

    q = oslquery.OSLQuery(oso)
    params = []
    for p in q.parameters:
        meta = {m.name: m.value for m in p.metadata}
        params.append({"name": p.name, "type": str(p.type), "default": p.value, "is_output": bool(p.isoutput),
                       "is_closure": bool(p.isclosure), "meta": meta})
    return params


_param_cache = {}


def shader_params(shader):
    """Compile one of our shaders once per source version and return its parameters."""
    source = oslsource.inlined_source(shader)
    key = (shader, hash(source))
    if key not in _param_cache:
        _param_cache[key] = compile_source(source, shader)
    return _param_cache[key]


def ensure_text(name, source):
    """The internal text datablock ``name`` holding ``source``; compiles it first so a broken
    shader never reaches a tree."""
    key = (name, hash(source))
    if key not in _param_cache:
        _param_cache[key] = compile_source(source, name.removesuffix(".osl").lstrip("."))
    text = bpy.data.texts.get(name)
    if text is None:
        text = bpy.data.texts.new(name)
    if text.as_string() != source:
        text.from_string(source)
    return text


def script_node_from_source(tree, name, source, location=(0, 0)):
    """An internal-mode Script node running ``source`` (kept in the text ``name``) in ``tree``."""
    engine.fix_oslquery_path()
    text = ensure_text(name if name.endswith(".osl") else name + ".osl", source)
    node = tree.nodes.new("ShaderNodeScript")
    node.mode = "INTERNAL"
    node.script = text
    node.location = location
    node.label = name
    if not node.outputs:
        # Assigning a script compiles it only when the scene's engine is Cycles;
        # compile through Cycles' own script-node updater whatever the engine.
        import cycles.osl

        messages = []
        cycles.osl.update_script_node(node, lambda level, msg: messages.append(f"{level}: {msg}"))
        if not node.outputs:
            tree.nodes.remove(node)
            raise OSLCompileError(f"Cycles could not compile {text.name} for the Script node: "
                                  + ("; ".join(messages) or "is Cycles with OSL available in this build?"))
    return node


def script_node(tree, shader, location=(0, 0)):
    """A Script node running one of the add-on's shaders (``oslsource.SHADERS``)."""
    return script_node_from_source(tree, text_name(shader), oslsource.inlined_source(shader), location)
