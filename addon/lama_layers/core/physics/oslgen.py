"""Emit the formulas as OSL: the generated header ``osl/lama_physics.h``.

    python scripts/generate_osl.py          # rewrites the header; a test fails while it is stale

Each formula becomes one OSL function ``lama_<name>``; a formula called by
another is a function call, named intermediates (``o.let``) are locals, and
the formula's docstring is the comment above it -- the header is meant to be
read by whoever debugs a render. Several outputs become ``output``
parameters of a ``void`` function.
"""

import re

from . import formulas  # noqa: F401 - registers the formulas
from .ops import COLOR, FLOAT, REGISTRY, VECTOR, is_const

OSL_TYPES = {FLOAT: "float", COLOR: "color", VECTOR: "vector"}
PREFIX = "lama_"
RESERVED = {"color", "normal", "vector", "point", "float", "int", "string", "closure", "output", "matrix", "void",
            "N", "Ng", "I", "P", "u", "v", "dPdu", "dPdv", "time", "Ci", "return", "if", "else", "for", "while"}
HEADER_NAME = "lama_physics.h"


def literal(x):
    x = float(x)
    text = repr(x)
    if "e" in text or "." in text or "inf" in text or "nan" in text:
        return text
    return text + ".0"


def _widest(*kinds):
    return COLOR if COLOR in kinds else VECTOR if VECTOR in kinds else FLOAT


class Sym:
    """An OSL expression of a known type."""

    def __init__(self, text, kind, atom=False):
        self.text, self.kind, self.atom = text, kind, atom

    def __repr__(self):
        return f"Sym({self.text!r}, {self.kind})"

    # arithmetic: parenthesised unless atomic
    def _bin(self, op, other, swap=False):
        a, b = (other, self) if swap else (self, other)
        return binop(op, a, b)

    def __add__(self, other):
        return self._bin("+", other)

    def __radd__(self, other):
        return self._bin("+", other, True)

    def __sub__(self, other):
        return self._bin("-", other)

    def __rsub__(self, other):
        return self._bin("-", other, True)

    def __mul__(self, other):
        return self._bin("*", other)

    def __rmul__(self, other):
        return self._bin("*", other, True)

    def __truediv__(self, other):
        return self._bin("/", other)

    def __rtruediv__(self, other):
        return self._bin("/", other, True)

    def __neg__(self):
        return Sym(f"-{wrap(self)}", self.kind)


def text_of(x):
    return literal(x) if is_const(x) else x.text


def kind_of(x):
    return FLOAT if is_const(x) else x.kind


def wrap(x):
    if is_const(x):
        t = literal(x)
        return f"({t})" if t.startswith("-") else t
    return x.text if x.atom else f"({x.text})"


def binop(op, a, b):
    if is_const(a) and is_const(b):
        return {"+": a + b, "-": a - b, "*": a * b, "/": a / b}[op]
    # the identities keep unrolled sums (0.0 + ...) and unit factors readable
    if op == "+" and is_const(a) and a == 0.0:
        return b
    if op in "+-" and is_const(b) and b == 0.0:
        return a
    if op == "*" and is_const(a) and a == 1.0:
        return b
    if op in "*/" and is_const(b) and b == 1.0:
        return a
    return Sym(f"{wrap(a)} {op} {wrap(b)}", _widest(kind_of(a), kind_of(b)))


def fn(name, kind, *args):
    return Sym(f"{name}({', '.join(text_of(a) for a in args)})", kind, atom=True)


class OslOps:
    """Ops that write OSL source: each value is a :class:`Sym`."""

    name = "osl"

    def __init__(self):
        self.functions = {}  # formula name -> OSL text, in dependency order
        self._body = None
        self._names = None
        self._temps = 0

    # -- functions --------------------------------------------------------------------
    def call(self, f, args):
        self.emit_function(f)
        name = PREFIX + f.name
        if not f.multiple:
            return fn(name, f.outputs[0][1], *args)
        outs = []
        for out_name, kind in f.outputs:
            self._temps += 1
            tmp = self._fresh(f"{out_name}_{self._temps}")
            self._body.append(f"    {OSL_TYPES[kind]} {tmp};")
            outs.append(Sym(tmp, kind, atom=True))
        self._body.append(f"    {name}({', '.join(text_of(a) for a in (*args, *outs))});")
        return tuple(outs)

    def emit_function(self, f):
        if f.name in self.functions:
            return
        clash = [n for n, _ in f.inputs if n in RESERVED]
        if clash:
            raise ValueError(f"formula {f.name}: input name(s) {clash} are OSL keywords or globals")
        saved = self._body, self._names
        self._body, self._names = [], {p for p, _ in f.inputs}
        params = [Sym(p, kind, atom=True) for p, kind in f.inputs]
        result = f.fn(self, *params)
        body = self._body
        self._body, self._names = saved
        results = result if f.multiple else (result,)
        lines = [f"// {line}".rstrip() for line in f.doc.splitlines()]
        sig = [f"{OSL_TYPES[k]} {p}" for p, k in f.inputs]
        if f.multiple:
            sig += [f"output {OSL_TYPES[k]} {n}_out" for n, k in f.outputs]
            lines.append(f"void {PREFIX}{f.name}({', '.join(sig)})")
        else:
            lines.append(f"{OSL_TYPES[f.outputs[0][1]]} {PREFIX}{f.name}({', '.join(sig)})")
        lines.append("{")
        lines += body
        for (n, k), r in zip(f.outputs, results, strict=True):
            value = self._typed(r, k)
            lines.append(f"    {n}_out = {value};" if f.multiple else f"    return {value};")
        lines.append("}")
        self.functions[f.name] = "\n".join(lines)

    def _typed(self, x, kind):
        if is_const(x):
            return literal(x) if kind == FLOAT else f"{OSL_TYPES[kind]}({literal(x)})"
        if x.kind != kind and x.kind == FLOAT:
            return f"{OSL_TYPES[kind]}({x.text})"
        return x.text

    def _fresh(self, name):
        base, i = name, 1
        while name in self._names:
            i += 1
            name = f"{base}_{i}"
        self._names.add(name)
        return name

    # -- naming -------------------------------------------------------------------------
    def let(self, name, x):
        if is_const(x) or x.text.isidentifier():
            return x
        var = self._fresh(name)
        self._body.append(f"    {OSL_TYPES[x.kind]} {var} = {x.text};")
        return Sym(var, x.kind, atom=True)

    # -- maths ----------------------------------------------------------------------------
    def sqrt(self, x):
        return fn("sqrt", kind_of(x), x)

    def pow(self, a, b):
        return fn("pow", _widest(kind_of(a), kind_of(b)), a, b)

    def exp(self, x):
        return fn("exp", kind_of(x), x)

    def log(self, x):
        return fn("log", kind_of(x), x)

    def abs(self, x):
        return fn("abs", kind_of(x), x)

    def min(self, a, b):
        return fn("min", _widest(kind_of(a), kind_of(b)), a, b)

    def max(self, a, b):
        return fn("max", _widest(kind_of(a), kind_of(b)), a, b)

    def clamp(self, x, lo, hi):
        return fn("clamp", kind_of(x), x, lo, hi)

    def mix(self, a, b, t):
        return fn("mix", _widest(kind_of(a), kind_of(b)), a, b, t)

    def fma(self, a, b, c):
        return a * b + c

    # -- conditions ----------------------------------------------------------------------
    def _float_only(self, op, *xs):
        if any(kind_of(x) != FLOAT for x in xs):
            raise TypeError(f"o.{op} compares floats; use o.positive for a per-channel condition")

    def lt(self, a, b):
        self._float_only("lt", a, b)
        return Sym(f"{wrap(a)} < {wrap(b)}", FLOAT)

    def gt(self, a, b):
        self._float_only("gt", a, b)
        return Sym(f"{wrap(a)} > {wrap(b)}", FLOAT)

    def positive(self, x):
        return fn("step", kind_of(x), 1e-38, x)  # step(edge, x): 0 below edge, 1 from it

    def select(self, cond, a, b):
        kind = _widest(kind_of(a), kind_of(b))
        if kind_of(cond) != FLOAT:  # a per-channel condition (o.positive): 0 or 1 per channel
            return fn("mix", kind, Sym(self._typed(b, kind), kind), Sym(self._typed(a, kind), kind), cond)
        return Sym(f"{wrap(cond)} ? {self._typed(a, kind)} : {self._typed(b, kind)}", kind)

    # -- colours and vectors -----------------------------------------------------------------
    def color(self, x):
        return fn("color", COLOR, x)

    def rgb(self, r, g, b):
        return fn("color", COLOR, r, g, b)

    def max_channel(self, c):
        c = self.let("ch", c)
        return fn("max", FLOAT, Sym(f"{c.text}[0]", FLOAT, True), fn("max", FLOAT, Sym(f"{c.text}[1]", FLOAT, True),
                                                                       Sym(f"{c.text}[2]", FLOAT, True)))

    def min_channel(self, c):
        c = self.let("ch", c)
        return fn("min", FLOAT, Sym(f"{c.text}[0]", FLOAT, True), fn("min", FLOAT, Sym(f"{c.text}[1]", FLOAT, True),
                                                                       Sym(f"{c.text}[2]", FLOAT, True)))

    def channel_sum(self, c):
        c = self.let("ch", c)
        return Sym(f"{c.text}[0] + {c.text}[1] + {c.text}[2]", FLOAT)

    def dot(self, a, b):
        return fn("dot", FLOAT, a, b)

    def length(self, v):
        return fn("length", FLOAT, v)

    def normalize(self, v):
        return fn("normalize", VECTOR, v)


def header_text(names=None):
    """The text of ``osl/lama_physics.h``: every registered formula (or ``names``) as OSL."""
    ops = OslOps()
    for name in names or REGISTRY:
        ops.emit_function(REGISTRY[name])
    guard = "LAMA_PHYSICS_H"
    parts = [
        "// GENERATED by scripts/generate_osl.py from addon/lama_layers/core/physics/formulas.py.",
        "// Do not edit: change the formula there and regenerate (tests/test_physics_parity.py",
        "// fails while this file is stale). Every function here is also the numpy reference and",
        "// the native node math (lama_layers.blender.nodemath) of the same formula.",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
    ]
    for text in ops.functions.values():
        parts.append(text)
        parts.append("")
    parts.append(f"#endif  // {guard}")
    return "\n".join(parts) + "\n"


def function_names(text):
    return re.findall(rf"^\w+ ({PREFIX}\w+)\(", text, re.M)


def situation_header_text():
    """The text of ``osl/lama_situation.h``: the build closure's inputs (``core.protocol``) as shader
    parameters, and how a material returns its lobe in that situation."""
    from .. import protocol

    osl_type = {"FLOAT": "float", "VECTOR": "vector", "SHADER": "closure color"}
    params = []
    for f in protocol.BUILD_INPUTS:
        kind = f.osl or osl_type[f.socket]
        if f.default is None:
            default = "0"
        elif isinstance(f.default, tuple):
            default = f"{kind}({', '.join(literal(v) for v in f.default)})"
        else:
            default = literal(f.default)
        label = " ".join({"ior": "IOR"}.get(w, w.capitalize()) for w in f.name.split("_"))
        help_ = f.doc.replace('"', "'")
        params.append(f'    {kind} {f.name} = {default} [[ string label = "{label}", string page = "Situation", '
                      f'\\\n        string help = "{help_}" ]]')
    guard = "LAMA_SITUATION_H"
    return "\n".join([
        "// GENERATED by scripts/generate_osl.py from addon/lama_layers/core/protocol.py (BUILD_INPUTS).",
        "// The situation a Lama material is evaluated in: the inputs of its bundle's build closures.",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        "#define LAMA_SITUATION_PARAMS \\",
        ", \\\n".join(params),
        "",
        "// A material's result in its situation: its lobe seen through the coats above (coat_tint), over",
        "// `below` when evaluated as a top. Cycles' layer() scales the base by 1 - albedo(top) relative",
        "// to the layer's own weight, so the tint goes outside layer() and is divided out of `below`",
        "// (which already carries it): the base is dimmed by the top's albedo alone.",
        "// Measured (Cycles 5.0, 5.2): a colour weight multiplying a layer() closure directly is dropped",
        "// (a float one is kept); multiplying a sum that holds it works, so a zero-weight diffuse -- which",
        "// allocates nothing -- makes the sum.",
        "#define LAMA_RETURN(lobe) \\",
        "    if (as_top > 0.5) \\",
        "        bsdf = coat_tint * (layer(clamp(top_weight, 0.0, 1.0) * (lobe), lama_untinted(below, coat_tint)) \\",
        "                            + color(0) * diffuse(N)); \\",
        "    else \\",
        "        bsdf = coat_tint * (lobe);",
        "",
        "closure color lama_untinted(closure color c, color t)",
        "{",
        "    color inv = color(t[0] > 1e-6 ? 1.0 / t[0] : 0.0, t[1] > 1e-6 ? 1.0 / t[1] : 0.0,",
        "                      t[2] > 1e-6 ? 1.0 / t[2] : 0.0);",
        "    return inv * c;",
        "}",
        "",
        f"#endif  // {guard}",
        "",
    ])
