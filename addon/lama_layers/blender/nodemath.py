"""The formulas as shader nodes: the node backend of ``core.physics.ops``.

``NodeOps(tree)`` hands a formula node sockets instead of numbers; every
operation adds a Math, Vector Math, Mix or Separate node to ``tree``. A
COLOR or VECTOR value is a vector socket (Vector Math works per component;
Blender converts colour <-> vector and broadcasts float -> vector on links).
Python numbers stay Python numbers as long as they can (constant folding at
build time); Blender folds the rest when it compiles the material -- a Lama
material pays at render time only for the math that depends on the view.

:func:`formula_group` makes a formula a node group (``.lama_fn_<name>``)
with one input socket per formula input and one output per formula output;
the Lama node groups call those.
"""

import functools
import hashlib

import bpy

from ..core.physics import ops as phys
from ..core.physics.ops import COLOR, FLOAT, VECTOR, is_const

VERSION = 3  # bump when the emitted node structure changes (part of every formula group's stamp)
GROUP_PREFIX = ".lama_fn_"
STAMP_KEY = "lama_stamp"  # on a formula group: formula_stamp of what built it
COLUMN = 180
ROW = 150


def _is_vec_const(x):
    return isinstance(x, tuple) and len(x) == 3


def _const(x):
    return is_const(x) or _is_vec_const(x)


class NVal(phys.Operand):
    """A socket holding a FLOAT or a vector (COLOR / VECTOR) value, with its column in the layout."""

    __slots__ = ("ops", "socket", "vec", "depth")

    def __init__(self, ops, socket, vec, depth=0):
        self.ops, self.socket, self.vec, self.depth = ops, socket, vec, depth


def _vec(x):
    return _is_vec_const(x) or (isinstance(x, NVal) and x.vec)


def _fold(f, a, b):
    """f on two constants, per component where either is a vector (a number broadcasts)."""
    if is_const(a) and is_const(b):
        return f(a, b)
    fa = (a,) * 3 if is_const(a) else a
    fb = (b,) * 3 if is_const(b) else b
    return tuple(f(x, y) for x, y in zip(fa, fb, strict=True))


_ARITHMETIC = {"ADD": lambda x, y: x + y, "SUBTRACT": lambda x, y: x - y, "MULTIPLY": lambda x, y: x * y,
               "DIVIDE": lambda x, y: x / y if y != 0 else 0.0}


def _equals(x, c):
    """x is the constant c (a number, or a vector constant of c in every component)."""
    return (is_const(x) and x == c) or (_is_vec_const(x) and all(v == c for v in x))


class NodeOps:
    """Ops that build nodes in ``tree`` (see the module docstring)."""

    name = "nodes"

    def __init__(self, tree, origin=(0.0, 0.0)):
        self.tree = tree
        self.origin = origin
        self._rows = {}

    # -- plumbing ---------------------------------------------------------------------------
    def call(self, f, args):
        return f.fn(self, *args)

    def value(self, socket, kind):
        return NVal(self, socket, kind != FLOAT)

    def _node(self, idname, inputs, label=None, **props):
        depth = 1 + max((x.depth for x in inputs if isinstance(x, NVal)), default=0)
        node = self.tree.nodes.new(idname)
        for k, v in props.items():
            setattr(node, k, v)
        row = self._rows.get(depth, 0)
        self._rows[depth] = row + 1
        node.location = (self.origin[0] + depth * COLUMN, self.origin[1] - row * ROW)
        node.hide = True
        if label:
            node.label = label
        return node, depth

    def _set(self, sock, x):
        if isinstance(x, NVal):
            self.tree.links.new(x.socket, sock)
        elif _is_vec_const(x):
            sock.default_value = x if len(sock.default_value) == 3 else (*x, 1.0)
        else:
            dv = sock.default_value
            sock.default_value = float(x) if isinstance(dv, float) else ((float(x),) * len(dv))

    def _math(self, op, *args):
        node, depth = self._node("ShaderNodeMath", args, operation=op)
        for i, a in enumerate(args):
            self._set(node.inputs[i], a)
        return NVal(self, node.outputs[0], False, depth)

    def _vmath(self, op, *args, out="Vector"):
        node, depth = self._node("ShaderNodeVectorMath", args, operation=op)
        for i, a in enumerate(args):
            self._set(node.inputs[i], a)
        return NVal(self, node.outputs[out], out == "Vector", depth)

    def binop(self, op, a, b):
        if _const(a) and _const(b):
            return _fold(_ARITHMETIC[op], a, b)
        identity = 1.0 if op in ("MULTIPLY", "DIVIDE") else 0.0
        if _equals(b, identity):
            return self._typed(a, _vec(b))
        if op in ("ADD", "MULTIPLY") and _equals(a, identity):
            return self._typed(b, _vec(a))
        if _vec(a) or _vec(b):
            return self._vmath(op, a, b)
        return self._math(op, a, b)

    def _typed(self, x, vec):
        """x, as a vector where the identity it was combined with was one (a colour stays a colour)."""
        return self.color(x) if vec and not _vec(x) else x

    # -- naming -------------------------------------------------------------------------------
    def let(self, name, x):
        if isinstance(x, NVal) and not x.socket.node.label:
            x.socket.node.label = name
        return x

    # -- maths --------------------------------------------------------------------------------
    def sqrt(self, x):
        if is_const(x):
            return max(x, 0.0) ** 0.5
        if _vec(x):
            # per channel: Vector Math has no square root, and its POWER is an approximation under
            # OSL (OSL's fast pow: ~1e-5 relative), where the Math node's SQRT is exact
            return self._per_channel("SQRT", x)
        return self._math("SQRT", x)

    def _per_channel(self, op, x, *extra):
        sep, depth = self._node("ShaderNodeSeparateXYZ", [x])
        self._set(sep.inputs[0], x)
        chans = [self._math(op, NVal(self, sep.outputs[i], False, depth), *extra) for i in range(3)]
        comb, cdepth = self._node("ShaderNodeCombineXYZ", chans)
        for i, c in enumerate(chans):
            self._set(comb.inputs[i], c)
        return NVal(self, comb.outputs[0], True, cdepth)

    def pow(self, a, b):
        if is_const(a) and is_const(b):
            return a ** b
        if _vec(a) or _vec(b):
            return self._vmath("POWER", a, b)
        return self._math("POWER", a, b)

    def exp(self, x):
        if _vec(x):
            return self._vmath("POWER", (2.718281828459045,) * 3, x)
        return self._math("EXPONENT", x)

    def log(self, x):
        if _vec(x):
            return self._per_channel("LOGARITHM", x, 2.718281828459045)
        return self._math("LOGARITHM", x, 2.718281828459045)

    def abs(self, x):
        return self._vmath("ABSOLUTE", x) if _vec(x) else self._math("ABSOLUTE", x)

    def min(self, a, b):
        if _const(a) and _const(b):
            return _fold(min, a, b)
        return self._vmath("MINIMUM", a, b) if (_vec(a) or _vec(b)) else self._math("MINIMUM", a, b)

    def max(self, a, b):
        if _const(a) and _const(b):
            return _fold(max, a, b)
        return self._vmath("MAXIMUM", a, b) if (_vec(a) or _vec(b)) else self._math("MAXIMUM", a, b)

    def clamp(self, x, lo, hi):
        if is_const(x) and is_const(lo) and is_const(hi):  # a constant (a formula taken at a fixed view)
            return min(max(x, lo), hi)
        if _vec(x):
            return self.min(self.max(x, lo), hi)
        node, depth = self._node("ShaderNodeClamp", [x, lo, hi], clamp_type="MINMAX")
        for sock, v in zip(node.inputs, (x, lo, hi), strict=True):
            self._set(sock, v)
        return NVal(self, node.outputs[0], False, depth)

    def _mix(self, a, b, t):
        """(1 - t) a + t b with an unclamped factor (Blender's Mix node)."""
        vec = _vec(a) or _vec(b)
        node, depth = self._node("ShaderNodeMix", [a, b, t], data_type="VECTOR" if vec else "FLOAT",
                                 clamp_factor=False)
        if vec and _vec(t):
            node.factor_mode = "NON_UNIFORM"
        fac = [s for s in node.inputs if s.name == "Factor" and s.enabled][0]
        a_in = [s for s in node.inputs if s.name == "A" and s.enabled][0]
        b_in = [s for s in node.inputs if s.name == "B" and s.enabled][0]
        self._set(fac, t)
        self._set(a_in, a)
        self._set(b_in, b)
        out = [s for s in node.outputs if s.enabled][0]
        return NVal(self, out, vec, depth)

    def mix(self, a, b, t):
        if is_const(t) and t == 0.0:
            return a
        if is_const(t) and t == 1.0:
            return b
        return self._mix(a, b, t)

    def fma(self, a, b, c):
        if _const(a) and _const(b):
            return self.binop("ADD", _fold(_ARITHMETIC["MULTIPLY"], a, b), c)
        if _vec(a) or _vec(b) or _vec(c):
            return self._vmath("MULTIPLY_ADD", a, b, c)
        return self._math("MULTIPLY_ADD", a, b, c)

    # -- conditions ---------------------------------------------------------------------------
    def lt(self, a, b):
        self._float_only("lt", a, b)
        return self._math("LESS_THAN", a, b)

    def gt(self, a, b):
        self._float_only("gt", a, b)
        return self._math("GREATER_THAN", a, b)

    def _float_only(self, op, *xs):
        if any(_vec(x) for x in xs):
            raise TypeError(f"o.{op} compares floats; use o.positive for a per-channel condition")

    def positive(self, x):
        if _vec(x):  # max(sign(x), 0): 1 where x > 0, else 0, per channel
            return self._vmath("MAXIMUM", self._vmath("SIGN", x), (0.0, 0.0, 0.0))
        return self._math("GREATER_THAN", x, 0.0)

    def select(self, cond, a, b):
        return self._mix(b, a, cond)

    # -- colours and vectors --------------------------------------------------------------------
    def color(self, x):
        if is_const(x):
            return (float(x),) * 3
        return NVal(self, x.socket, True, x.depth)  # a float link broadcasts into vector inputs

    def rgb(self, r, g, b):
        return (float(r), float(g), float(b))

    def _channels(self, c):
        sep, depth = self._node("ShaderNodeSeparateXYZ", [c])
        self._set(sep.inputs[0], c)
        return [NVal(self, sep.outputs[i], False, depth) for i in range(3)]

    def max_channel(self, c):
        if _is_vec_const(c):
            return max(c)
        ch = self._channels(c)
        return self.max(ch[0], self.max(ch[1], ch[2]))

    def min_channel(self, c):
        if _is_vec_const(c):
            return min(c)
        ch = self._channels(c)
        return self.min(ch[0], self.min(ch[1], ch[2]))

    def channel_sum(self, c):
        if _is_vec_const(c):
            return sum(c)
        return self._vmath("DOT_PRODUCT", c, (1.0, 1.0, 1.0), out="Value")

    def dot(self, a, b):
        return self._vmath("DOT_PRODUCT", a, b, out="Value")

    def length(self, v):
        return self._vmath("LENGTH", v, out="Value")

    def normalize(self, v):
        return self._vmath("NORMALIZE", v)


# -- formulas as node groups -----------------------------------------------------------------------

_SOCKET = {FLOAT: "NodeSocketFloat", COLOR: "NodeSocketVector", VECTOR: "NodeSocketVector"}


def formula_stamp(f):
    return f"v{VERSION}:" + _digest(f.source)


@functools.cache
def _digest(source):
    return hashlib.sha1(source.encode()).hexdigest()[:12]


def supersede(pool, old, new):
    """Every user of ``old`` (in ``pool``, e.g. bpy.data.node_groups) now uses ``new``, which takes its name."""
    name = old.name
    old.user_remap(new)
    pool.remove(old)
    new.name = name


def group_name(f):
    return GROUP_PREFIX + f.name


def formula_group(f):
    """The node group of formula ``f`` (built, or rebuilt when its source changed)."""
    name = group_name(f)
    stamp = formula_stamp(f)
    tree = bpy.data.node_groups.get(name)
    if tree is not None and tree.get(STAMP_KEY) == stamp:
        return tree
    fresh = bpy.data.node_groups.new(name + ".building", "ShaderNodeTree")
    try:
        build_formula_tree(fresh, f)
    except Exception:
        bpy.data.node_groups.remove(fresh)
        raise
    fresh[STAMP_KEY] = stamp
    if tree is not None:
        supersede(bpy.data.node_groups, tree, fresh)
    fresh.name = name
    return fresh


def build_formula_tree(tree, f):
    for pname, kind in f.inputs:
        tree.interface.new_socket(pname, in_out="INPUT", socket_type=_SOCKET[kind])
    for oname, kind in f.outputs:
        tree.interface.new_socket(oname, in_out="OUTPUT", socket_type=_SOCKET[kind])
    gin = tree.nodes.new("NodeGroupInput")
    gin.location = (-COLUMN, 0)
    o = NodeOps(tree)
    args = [NVal(o, gin.outputs[i], kind != FLOAT) for i, (_n, kind) in enumerate(f.inputs)]
    result = f.fn(o, *args)
    results = result if f.multiple else (result,)
    gout = tree.nodes.new("NodeGroupOutput")
    gout.location = (o.origin[0] + (max(o._rows, default=0) + 1) * COLUMN, 0)
    for i, ((_n, kind), r) in enumerate(zip(f.outputs, results, strict=True)):
        sock = gout.inputs[i]
        if isinstance(r, NVal):
            tree.links.new(r.socket, sock)
        elif _is_vec_const(r):
            sock.default_value = r
        else:
            sock.default_value = (float(r),) * 3 if kind != FLOAT else float(r)
    tree.description = f.doc.splitlines()[0] if f.doc else f.name


def call_formula(tree, f, args, location=(0.0, 0.0), label=None):
    """A group node running formula ``f`` in ``tree``; ``args`` are sockets or constants in input order.

    Returns the output socket (one output) or a tuple of them.
    """
    node = tree.nodes.new("ShaderNodeGroup")
    node.node_tree = formula_group(f)
    node.location = location
    node.label = label or f.name.replace("_", " ")
    for sock, value in zip(node.inputs, args, strict=True):
        if isinstance(value, bpy.types.NodeSocket):
            tree.links.new(value, sock)
        elif value is not None:
            if isinstance(value, (tuple, list)):
                sock.default_value = tuple(value)[:3]
            elif hasattr(sock.default_value, "__len__"):
                sock.default_value = (float(value),) * 3
            else:
                sock.default_value = float(value)
    outs = tuple(node.outputs[i] for i in range(len(f.outputs)))
    return outs if f.multiple else outs[0]


REGISTRY = phys.REGISTRY
