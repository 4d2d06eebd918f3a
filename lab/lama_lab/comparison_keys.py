"""What a ground truth's cache key holds (bpy-free).

A truth render is cached under :func:`truth_key` of a description of
everything that changes its pixels (``comparison_cache.truth_description``
assembles it in Blender). Two parts of that description are decided here:

The Blender version: :func:`blender_truth_class`
    Measured with the CI truths and a 48^2 x 256 spp set: Blender 5.0.1 and 5.2.3
    draw other samples by default -- 5.0's sampling pattern is Tabulated Sobol,
    5.2's Automatic -- so unpinned, a 5.2 truth differs from the 5.0 one of the
    same seed like another seed does (same-seed RMSE = seed-to-seed RMSE,
    0.012-0.125; mean luminance within the seed-to-seed spread, <= 0.14 % at
    256 spp). With the pattern pinned (``comparison.SAMPLING_PATTERN``, every
    render of the set), 5.2.3 renders 5.0.1's truth to an RMSE of 1e-5 (max
    2e-4: float rounding; seed to seed 0.056) and every key of the preview set
    is the same in both. So 5.0 and 5.2 share one truth class, and
    ``make render`` on 5.2 reuses 5.0's truths. A version that was not measured
    gets a class of its own (its major.minor) and re-renders rather than trust
    an unmeasured Cycles; patch releases keep their minor's class.

The OSL a truth renders: :func:`osl_used_source`
    A Lama group's Script node holds its shader with the generated headers
    inlined -- every formula of the add-on. Keying the truth on that text
    would re-render every truth whenever any formula changed. The key holds
    only what the shader can execute: the shader and the functions and macros
    it reaches, transitively, with comments and metadata (labels, help texts)
    removed and white space normalised.
"""

import hashlib
import json
import re

# (major, minor) -> truth class. Versions in one class render truths with the same expectation
# (measured as in the module docstring; measure again before adding a version).
TRUTH_RENDERERS = {(5, 0): "cycles-5.0", (5, 2): "cycles-5.0"}


def blender_truth_class(version):
    """The truth class of Blender ``version`` (a tuple like ``bpy.app.version``)."""
    major, minor = int(version[0]), int(version[1])
    return TRUTH_RENDERERS.get((major, minor), f"blender-{major}.{minor}")


def truth_key(description):
    """Cache key of a truth render: SHA-256 of its canonical JSON description (24 hex digits)."""
    text = json.dumps(description, sort_keys=True, separators=(",", ":"), default=_json_default)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:24]


def _json_default(obj):
    import dataclasses

    if dataclasses.is_dataclass(obj):
        return dataclasses.asdict(obj)
    if isinstance(obj, (tuple, set, frozenset)):
        return sorted(obj) if isinstance(obj, (set, frozenset)) else list(obj)
    raise TypeError(f"cannot describe {type(obj).__name__} in a cache key")


# -- OSL: the code a shader can run --------------------------------------------------

_STRING_OR_COMMENT = re.compile(r'"(?:\\.|[^"\\])*"|//[^\n]*|/\*.*?\*/', re.S)
_METADATA = re.compile(r"\[\[.*?\]\]", re.S)
_IDENT = re.compile(r"[A-Za-z_]\w*")
_DEFINE = re.compile(r"#\s*define\s+([A-Za-z_]\w*)")


def _strip(text):
    """``text`` without comments (strings kept), line continuations joined, metadata removed."""
    text = _STRING_OR_COMMENT.sub(lambda m: m.group(0) if m.group(0).startswith('"') else " ", text)
    text = text.replace("\\\n", " ")
    return _METADATA.sub(" ", text)


_TOKEN = re.compile(r'"(?:\\.|[^"\\])*"|[A-Za-z_]\w*|(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|\S')


def _normal(text):
    """Tokens joined by single spaces (white space does not change what OSL compiles)."""
    return " ".join(_TOKEN.findall(text))


def osl_items(text):
    """Top-level items of an OSL source: [(name, kind, text)], kind "define", "code" or "directive".

    A code item is a function or shader definition (ends at its closing brace) or a
    declaration ending with ``;``; its name is the identifier before its first ``(``
    (or its last identifier).
    """
    text = _strip(text)
    items, i, n = [], 0, len(text)
    while i < n:
        if text[i].isspace():
            i += 1
            continue
        if text[i] == "#":
            j = text.find("\n", i)
            j = n if j < 0 else j
            line = text[i:j]
            m = _DEFINE.match(line)
            items.append((m.group(1) if m else None, "define" if m else "directive", _normal(line)))
            i = j
            continue
        depth, j, start = 0, i, i
        while j < n:
            c = text[j]
            if c == '"':
                m = _STRING_OR_COMMENT.match(text, j)
                j = m.end() if m else j + 1
                continue
            if c in "({[":
                depth += 1
            elif c in ")}]":
                depth -= 1
                if depth == 0 and c == "}":
                    j += 1
                    break
            elif c == ";" and depth == 0:
                j += 1
                break
            elif c == "#" and depth == 0 and text[j - 1] == "\n":
                break
            j += 1
        body = text[start:j]
        head = body.split("(", 1)[0]
        idents = _IDENT.findall(head)
        items.append((idents[-1] if idents else None, "code", _normal(body)))
        i = j
    return items


def osl_used_source(text):
    """The part of OSL source ``text`` its shader(s) can execute, normalised (see the module docstring).

    Roots are the ``shader`` / ``surface`` / ... definitions; an item is kept when a kept
    item names it. Overloads (items sharing a name) are all kept. Preprocessor conditionals
    (include guards) are dropped: the add-on's headers use them only as guards.
    """
    items = osl_items(text)
    by_name = {}
    for k, (name, _kind, _) in enumerate(items):
        if name is not None:
            by_name.setdefault(name, []).append(k)
    roots = [k for k, (_, kind, body) in enumerate(items)
             if kind == "code" and re.match(r"(shader|surface|displacement|volume)\b", body)]
    keep, todo = set(roots), list(roots)
    while todo:
        k = todo.pop()
        body = items[k][2]
        if items[k][1] == "define":
            body = body[_DEFINE.match(body).end():]
        for ident in set(_IDENT.findall(body)):
            for other in by_name.get(ident, ()):
                if other not in keep:
                    keep.add(other)
                    todo.append(other)
    return "\n".join(items[k][2] for k in sorted(keep))
