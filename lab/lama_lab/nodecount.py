"""What a formula costs where it runs as nodes (Cycles SVM, every GPU, EEVEE): its operations on the values that vary.

``nodemath.NodeOps`` turns every operation of a formula into a node. When Cycles compiles a material it folds each
node whose inputs are all constant, drops the other branch of a Mix whose factor is a constant 0 or 1 (``o.select``
on a constant condition) and bypasses a multiplication by a constant 1 or an addition of 0 (a multiplication by
0 is the constant 0). What is left runs at every shading point, and per sample the native implementation costs
about in proportion to it (``docs/benchmark.md``; the timings are noisy on a shared machine, this count is not).

:class:`CountOps` runs a formula on values that carry a number (to decide what folds as Cycles would) and whether
they vary -- depend on the view -- and :func:`count` counts the nodes NodeOps would emit for the operations on
varying values that reach the outputs (a colour's square root is five: Separate XYZ, three Math, Combine XYZ).
Only the formula's own operations are counted: Blender's nodes around it (the Fresnel node, the closures) are not.
bpy is not needed.

    PYTHONPATH=addon:lab python -m lama_lab.nodecount    (the native Rough Coating of the benchmark, by formula)
"""

import collections
import sys

import numpy as np

from lama_layers.core.physics import formulas as _formulas  # noqa: F401 - fills the registry
from lama_layers.core.physics import ops as phys
from lama_layers.core.physics.ops import FLOAT

_BINARY = {"ADD": np.add, "SUBTRACT": np.subtract, "MULTIPLY": np.multiply, "DIVIDE": np.divide}


class Value(phys.Operand):
    """A node's output: its value (a float64 array: 1 channel or 3), whether it varies, its inputs and its cost."""

    __slots__ = ("ops", "value", "varies", "args", "where", "nodes")

    def __init__(self, ops, value, varies, args=(), where="", nodes=0):
        self.ops, self.value, self.varies, self.args, self.where, self.nodes = ops, value, varies, args, where, nodes


def _array(x):
    if isinstance(x, Value):
        return x.value
    return np.array(x if isinstance(x, tuple) else (x,), dtype=float)


def _python(x):
    return not isinstance(x, Value)


def _constant(x, c):
    """x is a constant (a number, or a value that does not vary) equal to c in every channel."""
    return not (isinstance(x, Value) and x.varies) and bool(np.all(_array(x) == c))


def _vec(x):
    return np.size(_array(x)) == 3


class CountOps:
    """The ops of ``core.physics.ops`` on :class:`Value` s: computes every value and records its node."""

    name = "count"

    def __init__(self):
        self._formulas = ["<inputs>"]

    def call(self, f, args):
        self._formulas.append(f.name)
        try:
            return f.fn(self, *args)
        finally:
            self._formulas.pop()

    def input(self, value, kind, varies):
        v = np.array(value, dtype=float).reshape(-1)
        if kind != FLOAT and v.size == 1:
            v = np.repeat(v, 3)
        return Value(self, v, varies, where="<inputs>")

    def _node(self, fn, args, nodes=1):
        """The node of ``fn`` on ``args`` (``nodes``: how many NodeOps emits for it); folded when nothing varies."""
        with np.errstate(all="ignore"):
            value = np.asarray(fn(*[_array(a) for a in args]), dtype=float).reshape(-1)
        if all(_python(a) for a in args):  # NodeOps folds it in Python
            return float(value[0]) if value.size == 1 else tuple(float(x) for x in value)
        varies = any(isinstance(a, Value) and a.varies for a in args)
        return Value(self, value, varies, tuple(args), self._formulas[-1], nodes if varies else 0)

    # -- as NodeOps emits them, then as Cycles folds them ------------------------------------------
    def binop(self, op, a, b):
        identity = {"ADD": 0.0, "SUBTRACT": 0.0, "MULTIPLY": 1.0, "DIVIDE": 1.0}[op]
        if _constant(b, identity):
            return a
        if op in ("ADD", "MULTIPLY") and _constant(a, identity):
            return b
        if op == "MULTIPLY" and (_constant(a, 0.0) or _constant(b, 0.0)):
            return self._node(np.multiply, [_array(a), _array(b)])  # the constant 0
        return self._node(_BINARY[op], [a, b])

    def let(self, name, x):
        return x

    def sqrt(self, x):
        return self._node(lambda a: np.sqrt(np.maximum(a, 0.0)), [x], 5 if _vec(x) else 1)

    def pow(self, a, b):
        return self._node(np.power, [a, b])

    def exp(self, x):
        return self._node(np.exp, [x])

    def log(self, x):
        return self._node(np.log, [x], 5 if _vec(x) else 1)

    def abs(self, x):
        return self._node(np.abs, [x])

    def min(self, a, b):
        return self._node(np.minimum, [a, b])

    def max(self, a, b):
        return self._node(np.maximum, [a, b])

    def clamp(self, x, lo, hi):
        return self._node(lambda a, l, h: np.minimum(np.maximum(a, l), h), [x, lo, hi], 2 if _vec(x) else 1)

    def mix(self, a, b, t):
        if _constant(t, 0.0):
            return a
        if _constant(t, 1.0):
            return b
        return self._node(lambda a, b, t: a + (b - a) * t, [a, b, t])

    def fma(self, a, b, c):
        if _python(a) and _python(b):
            return self.binop("ADD", self._node(np.multiply, [a, b]), c)
        return self._node(lambda a, b, c: a * b + c, [a, b, c])

    def lt(self, a, b):
        return self._node(lambda a, b: (a < b).astype(float), [a, b])

    def gt(self, a, b):
        return self._node(lambda a, b: (a > b).astype(float), [a, b])

    def positive(self, x):
        return self._node(lambda a: (a > 0.0).astype(float), [x], 2 if _vec(x) else 1)

    def select(self, cond, a, b):
        return self.mix(b, a, cond)

    def color(self, x):
        if _python(x):
            return (float(x),) * 3
        return Value(self, np.broadcast_to(x.value, (3,)).copy(), x.varies, (x,), x.where, 0)

    def rgb(self, r, g, b):
        return (float(r), float(g), float(b))

    def max_channel(self, c):
        return self._node(lambda a: np.max(a, keepdims=True), [c], 3)

    def min_channel(self, c):
        return self._node(lambda a: np.min(a, keepdims=True), [c], 3)

    def channel_sum(self, c):
        return self._node(lambda a: np.sum(a, keepdims=True), [c])

    def dot(self, a, b):
        return self._node(lambda a, b: np.sum(a * b, keepdims=True), [a, b])

    def length(self, v):
        return self._node(lambda a: np.linalg.norm(a, keepdims=True), [v])

    def normalize(self, v):
        return self._node(lambda a: a / max(float(np.linalg.norm(a)), 1e-30), [v])


def count(f, values, varying, ops=None, used=None, **given):
    """({formula name: nodes}, outputs) of formula ``f``: the nodes left at render time and its outputs (to pass
    on). ``values`` by input name (the rest 0.5), ``varying`` the names of the inputs that depend on the view,
    ``used`` the names of the outputs something reads (all by default: Blender drops the nodes only the others
    need), ``given`` inputs passed as they are (another count's outputs, on the same ``ops``: not counted again)."""
    o = ops or CountOps()
    args = [given[name] if name in given else o.input(values.get(name, 0.5), kind, name in varying)
            for name, kind in f.inputs]
    out = f(o, *args)
    outs = out if f.multiple else (out,)
    read = [x for (name, _kind), x in zip(f.outputs, outs, strict=True) if used is None or name in used]
    return live(read, stop=given.values()), out


def live(outputs, stop=()):
    """{formula name: nodes} over the varying nodes that reach ``outputs``, up to the values in ``stop``."""
    seen, nodes = {id(x) for x in stop}, collections.Counter()
    todo = [x for x in outputs if isinstance(x, Value)]
    while todo:
        x = todo.pop()
        if not isinstance(x, Value) or not x.varies or id(x) in seen:
            continue
        seen.add(id(x))
        nodes[x.where] += x.nodes
        todo.extend(x.args)
    return +nodes


# The benchmark's Rough Coating (lama_lab.benchmark.lama: a clear-ish IOR 1.5 coat of roughness 0.1 and
# absorption (0.9, 0.7, 0.9), thickness 0.5, over gold of roughness 0.2), as its formulas receive it: only the
# constants that decide a fold matter (a roughness below 0.9, a thickness above 0, topMix 1, coated).
BENCHMARK_LAYER = dict(coating=1.0, top_mix=1.0, top_ior=1.5, outside_ior=1.0, absorption_color=(0.9, 0.7, 0.9),
                       absorption_radius=1.0, thickness=0.5, base_roughness=0.2, base_floor=0.05, base_is_diffuse=0.0,
                       base_albedo=(0.93, 0.85, 0.52), trapped_albedo=(0.84, 0.7, 0.3), top_roughness=0.1,
                       cos_o=0.7, fresnel_o=0.04)
BENCHMARK_CONDUCTOR = dict(view_eta=1.5, n=(0.12, 0.28, 0.95), k=(2.3, 1.6, 1.2), tint=(1.0, 1.0, 1.0), coated=1.0,
                           seen_alpha=0.06, alpha_true=0.04, fresnel_true=(0.93, 0.85, 0.52))
BENCHMARK_TOP = dict(eta=1.5, roughness=0.1, reflection_tint=(1.0, 1.0, 1.0), coat_tint=(1.0, 1.0, 1.0), top_weight=1.0)


def native_rough_coating():
    """{formula: {formula it calls: nodes}} of the benchmark's native Rough Coating, for a flat base (mirror_view
    then folds to the view itself): the layer's base weight, the conductor's lobe under it, the top's reflection."""
    F = phys.REGISTRY
    layer = dict(BENCHMARK_LAYER, cos_mirror=BENCHMARK_LAYER["cos_o"], fresnel_mirror=BENCHMARK_LAYER["fresnel_o"])
    o = CountOps()
    cos_o = o.input(layer["cos_o"], FLOAT, True)
    fresnel_o = o.input(layer["fresnel_o"], FLOAT, True)
    flat = dict(cos_o=cos_o, fresnel_o=fresnel_o, cos_mirror=cos_o, fresnel_mirror=fresnel_o)
    out = {}
    # nothing varies but the view, which comes in as cos_o and fresnel_o (given); a native base reads no beyond_tint
    out["base_weight"], (weight, share, _beyond) = count(F["base_weight"], layer, (), o,
                                                         used=("weight", "trapped_share"), **flat)
    c = BENCHMARK_CONDUCTOR
    out["native_conductor"], (color, _approximate) = count(F["native_conductor"], c, (), o, cos_o=cos_o,
                                                           coat_tint=weight)
    out["native_seen_alpha"], wide = count(F["native_seen_alpha"], c, (), o, share=share)
    out["lobe_energy"], _energy = count(F["lobe_energy"], c, (), o, fresnel_drawn=color, alpha_drawn=wide)
    out["native_dielectric_top"], _top = count(F["native_dielectric_top"], BENCHMARK_TOP, (), o, cos_o=cos_o)
    return out


def main(argv=None):
    total = 0
    for group, nodes in native_rough_coating().items():
        n = sum(nodes.values())
        total += n
        inner = ", ".join(f"{k} {v}" for k, v in nodes.most_common())
        print(f"{group:24s} {n:4d}   ({inner})")
    print(f"{'total':24s} {total:4d}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
