"""The tiny interface every Lama formula is written against, and its numpy backend.

A formula is a Python function ``f(o, *inputs)`` that computes only through
``o`` (the *ops*) and Python arithmetic on the values ``o`` hands back. Run
with a different ``o`` it becomes something else:

* :class:`NumpyOps` (here): the values are numpy arrays -- the formula *is*
  the numpy reference (``lama_layers.core.physics.reference``);
* ``oslgen.OslOps``: the values are OSL expressions -- the formula is emitted
  as an OSL function into the generated header ``osl/lama_physics.h``;
* ``lama_layers.blender.nodemath.NodeOps``: the values are node sockets --
  the formula becomes Math / Vector Math nodes in a shader node tree (the
  native implementation that Cycles SVM, every GPU and EEVEE render).

So each formula is written once. The rules that keep the three backends equal
(the parity test checks them to 1e-5):

* conditionals go through ``o.select(cond, a, b)`` with a condition made by
  ``o.lt`` / ``o.gt`` on floats or ``o.positive`` per channel (never a Python ``if`` on a value);
* nothing relies on what a backend does outside its domain: divide only by
  what is kept away from 0, take ``o.sqrt`` / ``o.pow`` / ``o.log`` of what is
  kept >= 0 (Blender's Math node answers 0 where numpy answers inf or NaN);
* ``o.let(name, x)`` names an intermediate (a local variable in the OSL, a
  labelled node in the tree) and changes nothing else.

Types: a value is a FLOAT, a COLOR (three channels, component-wise maths) or
a VECTOR (a direction: dot, normalize). The numpy backend carries a trailing
channel axis on every array -- (..., 1) for FLOAT, (..., 3) for COLOR and
VECTOR -- so FLOAT x COLOR broadcasts as it does in OSL.
"""

import inspect

import numpy as np

FLOAT, COLOR, VECTOR = "float", "color", "vector"
TYPES = (FLOAT, COLOR, VECTOR)


class Formula:
    """A formula: its Python body, typed inputs and typed output(s)."""

    def __init__(self, fn, outputs):
        self.fn = fn
        self.name = fn.__name__
        self.doc = inspect.cleandoc(fn.__doc__ or "")
        sig = inspect.signature(fn)
        params = list(sig.parameters.values())
        if not params or params[0].name != "o":
            raise TypeError(f"formula {self.name}: the first parameter must be the ops 'o'")
        self.inputs = tuple((p.name, p.annotation) for p in params[1:])
        for name, kind in self.inputs:
            if kind not in TYPES:
                raise TypeError(f"formula {self.name}: input {name} needs a type annotation of {TYPES}")
        ret = sig.return_annotation
        kinds = ret if isinstance(ret, tuple) else (ret,)
        if any(k not in TYPES for k in kinds):
            raise TypeError(f"formula {self.name}: the return annotation must be a type or a tuple of types")
        names = outputs or (("result",) if len(kinds) == 1 else None)
        if names is None or len(names) != len(kinds):
            raise TypeError(f"formula {self.name}: name its {len(kinds)} outputs (outputs=...)")
        self.outputs = tuple(zip(names, kinds, strict=True))
        self.source = inspect.getsource(fn)

    @property
    def multiple(self):
        return len(self.outputs) > 1

    def __call__(self, o, *args):
        if len(args) != len(self.inputs):
            raise TypeError(f"{self.name} takes {len(self.inputs)} inputs, got {len(args)}")
        return o.call(self, args)

    def __repr__(self):
        return f"<formula {self.name}>"


class Operand:
    """A value whose Python arithmetic goes through its ops' ``binop(op, a, b)`` (op: ADD, SUBTRACT, MULTIPLY,
    DIVIDE): the node backend's sockets and the lab's node counter share it."""

    __slots__ = ()

    def __add__(self, o):
        return self.ops.binop("ADD", self, o)

    def __radd__(self, o):
        return self.ops.binop("ADD", o, self)

    def __sub__(self, o):
        return self.ops.binop("SUBTRACT", self, o)

    def __rsub__(self, o):
        return self.ops.binop("SUBTRACT", o, self)

    def __mul__(self, o):
        return self.ops.binop("MULTIPLY", self, o)

    def __rmul__(self, o):
        return self.ops.binop("MULTIPLY", o, self)

    def __truediv__(self, o):
        return self.ops.binop("DIVIDE", self, o)

    def __rtruediv__(self, o):
        return self.ops.binop("DIVIDE", o, self)

    def __neg__(self):
        return self.ops.binop("MULTIPLY", self, -1.0)


REGISTRY = {}


def formula(fn=None, *, outputs=None):
    """Decorator: ``@formula`` or ``@formula(outputs=("n", "k"))`` for several outputs."""

    def wrap(f):
        F = Formula(f, outputs)
        if F.name in REGISTRY:
            raise ValueError(f"formula {F.name} defined twice")
        REGISTRY[F.name] = F
        return F

    return wrap(fn) if fn is not None else wrap


def is_const(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool)


class NumpyOps:
    """Formulas on numpy arrays (float64): the reference implementation."""

    name = "numpy"

    def call(self, f, args):
        with np.errstate(all="ignore"):
            return f.fn(self, *args)

    # -- naming ----------------------------------------------------------------
    def let(self, name, x):
        return x

    # -- maths -------------------------------------------------------------------
    def sqrt(self, x):
        return np.sqrt(np.maximum(x, 0.0))

    def pow(self, a, b):
        return np.power(a, b)

    def exp(self, x):
        return np.exp(x)

    def log(self, x):
        return np.log(x)

    def abs(self, x):
        return np.abs(x)

    def min(self, a, b):
        return np.minimum(a, b)

    def max(self, a, b):
        return np.maximum(a, b)

    def clamp(self, x, lo, hi):
        return np.minimum(np.maximum(x, lo), hi)

    def mix(self, a, b, t):
        return a * (1.0 - t) + b * t

    def fma(self, a, b, c):
        return a * b + c

    # -- conditions --------------------------------------------------------------
    def lt(self, a, b):
        return np.less(a, b)

    def gt(self, a, b):
        return np.greater(a, b)

    def select(self, cond, a, b):
        return np.where(cond, a, b)

    def positive(self, x):
        """1 where x > 0 else 0, per channel for a colour (a condition for select)."""
        return np.greater(x, 0.0)

    # -- colours and vectors --------------------------------------------------------
    def color(self, x):
        return np.asarray(x, float) * np.ones(3)

    def rgb(self, r, g, b):
        return np.array([r, g, b], float)

    def max_channel(self, c):
        return np.max(c, axis=-1, keepdims=True)

    def min_channel(self, c):
        return np.min(c, axis=-1, keepdims=True)

    def channel_sum(self, c):
        return np.sum(c, axis=-1, keepdims=True)

    def dot(self, a, b):
        return np.sum(np.asarray(a) * np.asarray(b), axis=-1, keepdims=True)

    def length(self, v):
        return np.sqrt(self.dot(v, v))

    def normalize(self, v):
        n = self.length(v)
        return np.where(n > 0.0, v / np.where(n > 0.0, n, 1.0), 0.0)


NUMPY = NumpyOps()


def evaluate(f, **inputs):
    """Run formula ``f`` on numpy inputs given by name; returns an array (or a tuple).

    FLOAT inputs are scalars or arrays of any shape; COLOR and VECTOR inputs
    have a last axis of 3 (a plain triple broadcasts). FLOAT outputs come back
    without the channel axis.
    """
    missing = [n for n, _ in f.inputs if n not in inputs]
    extra = [n for n in inputs if n not in dict(f.inputs)]
    if missing or extra:
        raise TypeError(f"{f.name}: missing inputs {missing}, unknown inputs {extra}")
    args = []
    for name, kind in f.inputs:
        x = np.asarray(inputs[name], float)
        args.append(x[..., None] if kind == FLOAT else np.broadcast_to(x, x.shape[:-1] + (3,)) if x.shape else x)
    out = f(NUMPY, *args)
    outs = out if f.multiple else (out,)
    res = []
    for (_name, kind), v in zip(f.outputs, outs, strict=True):
        v = np.asarray(v, float)
        if kind == FLOAT:
            v = v[..., 0] if v.ndim and v.shape[-1] == 1 else v
        else:
            v = np.broadcast_to(v, v.shape[:-1] + (3,)) if v.ndim else np.full(3, float(v))
        res.append(v)
    return tuple(res) if f.multiple else res[0]

