"""Material specs: plain, bpy-free descriptions of Lama materials.

The spec classes are made from the node definitions (``core.nodedefs``):
one field per input, with its default, range and menu items, so specs, the
JSON format, the API's keyword arguments and the node groups' sockets are
one vocabulary. A spec becomes a Blender material with
``lama_layers.api.build_material``; the same specs round-trip through JSON::

    {"layer": {"mode": "ROUGH_COATING", "top_thickness": 1.0,
               "top":  {"dielectric": {"ior": 1.5, "roughness": 0.3}},
               "base": {"conductor": {"preset": "gold", "roughness": 0.2}}}}

A document is ``{"<kind>": {fields}}`` with kind one of ``diffuse``,
``conductor``, ``dielectric``, ``layer``; a material may carry a procedural
bump (Noise -> Bump on its Normal), ``"bump": {"strength": 0.3, "scale": 20}``.
Every spec is checked when it is made: a value outside its range, of the
wrong type or not one of a menu's items raises :class:`SpecError` naming the
key path and what is valid -- nothing that a shader would silently clamp or
ignore is accepted.
"""

import dataclasses
import json
import math
import numbers

from . import nodedefs as nd
from . import presets

MODES = nd.MODE_IDS
FRESNEL_MODES = tuple(i.id for i in nd.FRESNEL_MODES)


class SpecError(ValueError):
    """A spec is invalid; the message names the offending key path and what is valid."""


# -- value checks ------------------------------------------------------------------------------------


def _number(path, value, lo=None, hi=None):
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise SpecError(f"{path}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise SpecError(f"{path}: expected a finite number, got {value!r}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise SpecError(f"{path}: {value!r} is outside [{lo:g}, {hi:g}]")
    return v


def _triple(path, value, lo, hi):
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__len__") or len(value) != 3:
        raise SpecError(f"{path}: expected three numbers (R, G, B), got {value!r}")
    return tuple(_number(f"{path}[{i}]", v, lo, hi) for i, v in enumerate(value))


def _menu(path, inp, value):
    if not isinstance(value, str):
        raise SpecError(f"{path}: expected one of {', '.join(i.id for i in inp.items)}, got {value!r}")
    item = inp.item(value)
    if item is None:
        raise SpecError(f"{path}: {value!r} is not one of {', '.join(i.id for i in inp.items)}")
    return item.id


def check_input(path, inp, value):
    """``value`` normalised for input ``inp`` (a float, a triple of floats or a menu id), or SpecError."""
    if inp.type == nd.FLOAT:
        return _number(path, value, inp.min, inp.max)
    if inp.type in (nd.COLOR, nd.VECTOR):
        return _triple(path, value, inp.min, inp.max)
    if inp.type == nd.MENU:
        return _menu(path, inp, value)
    raise SpecError(f"{path}: not a spec field")


@dataclasses.dataclass(frozen=True)
class Bump:
    """Procedural bump (Noise texture -> Bump node) on a material's normal."""

    strength: float = 0.3
    scale: float = 20.0  # noise frequency in object space
    distance: float = 0.02

    RANGES = {"strength": (0.0, 1.0), "scale": (1e-6, 1e6), "distance": (0.0, 1e3)}

    def __post_init__(self):
        self.validate("bump")

    def validate(self, path="bump"):
        for name, (lo, hi) in self.RANGES.items():
            object.__setattr__(self, name, _number(f"{path}.{name}", getattr(self, name), lo, hi))


class _Spec:
    """What every spec class shares; the fields come from the node definition ``NODEDEF``."""

    NODEDEF = None
    OPTIONAL = ()  # fields that may be None ("not given")

    def __post_init__(self):
        self.validate(self.NODEDEF.kind)

    def validate(self, path=None):
        path = path or self.NODEDEF.kind
        for inp in self.NODEDEF.spec_inputs:
            value = getattr(self, inp.key)
            if value is None and inp.key in self.OPTIONAL:
                continue
            object.__setattr__(self, inp.key, check_input(f"{path}.{inp.key}", inp, value))
        if self.NODEDEF.kind != "layer":
            bump = getattr(self, "bump", None)
            if bump is not None:
                if not isinstance(bump, Bump):
                    raise SpecError(f"{path}.bump: expected a Bump (api.bump(...)) or None, got {bump!r}")
                bump.validate(f"{path}.bump")
        self._check(path)

    def _check(self, path):
        pass


class _Conductor(_Spec):
    OPTIONAL = ("ior", "extinction")

    def _check(self, path):
        if self.preset != "custom" and (self.ior is not None or self.extinction is not None):
            raise SpecError(f"{path}: give either preset ({self.preset!r}) or ior/extinction, not both "
                            "(the preset sets n and k)")

    @property
    def nk(self):
        """(n, k) the node renders with in the Scientific mode: the preset's, or ior/extinction (default gold)."""
        if self.preset != "custom":
            return presets.CONDUCTORS[self.preset]
        return (self.ior or nd.GOLD_N, self.extinction or nd.GOLD_K)


class _Dielectric(_Spec):
    @property
    def effective_ior(self):
        """IOR whichever Fresnel mode is used (artistic reflectivity = F0)."""
        if self.fresnel_mode == "artistic":
            s = math.sqrt(min(max(self.reflectivity, 0.0), 0.99))
            return (1.0 + s) / (1.0 - s)
        return self.ior


class _Layer(_Spec):
    def validate(self, path=None):
        path = path or "layer"
        for name in ("top", "base"):
            child = getattr(self, name)
            if not isinstance(child, SPEC_TYPES):
                raise SpecError(f"{path}.{name}: expected a material spec, got {type(child).__name__}")
            child.validate(f"{path}.{name}.{kind_of(child)}")
        super().validate(path)

    @property
    def bump(self):
        return None


def _spec_class(nodedef, base, name):
    fields = []
    if nodedef.kind == "layer":
        fields += [("top", object), ("base", object)]
    for inp in nodedef.spec_inputs:
        default = inp.default
        if nodedef.kind == "conductor" and inp.key in ("ior", "extinction"):
            default = None  # "not given": the preset or the node's default (gold) applies
        fields.append((inp.key, object, dataclasses.field(default=default)))
    if nodedef.kind != "layer":
        fields.append(("bump", object, dataclasses.field(default=None)))
    doc = nodedef.label + ": " + nodedef.doc + "\n\nFields (``core.nodedefs``):\n" + "\n".join(
        f"    {i.key} = {i.default!r}: {i.doc}" for i in nodedef.spec_inputs)
    cls = dataclasses.make_dataclass(name, fields, bases=(base,), frozen=True,
                                     namespace={"NODEDEF": nodedef, "__doc__": doc})
    cls.__module__ = __name__
    known = [f[0] for f in fields]
    init = cls.__init__

    def __init__(self, *args, **kwargs):  # a misspelt keyword is a SpecError naming the valid ones
        unknown = sorted(set(kwargs) - set(known))
        if unknown:
            raise SpecError(f"{nodedef.kind}: unknown keyword {unknown[0]!r}; valid keywords are {', '.join(known)}")
        if len(args) > len(known):
            raise SpecError(f"{nodedef.kind}: at most {len(known)} values ({', '.join(known)}), got {len(args)}")
        init(self, *args, **kwargs)

    __init__.__doc__ = init.__doc__
    cls.__init__ = __init__
    return cls


Diffuse = _spec_class(nd.DIFFUSE, _Spec, "Diffuse")
Conductor = _spec_class(nd.CONDUCTOR, _Conductor, "Conductor")
Dielectric = _spec_class(nd.DIELECTRIC, _Dielectric, "Dielectric")
Layer = _spec_class(nd.LAYER, _Layer, "Layer")

SPEC_TYPES = (Diffuse, Conductor, Dielectric, Layer)
KINDS = {cls.NODEDEF.kind: cls for cls in SPEC_TYPES}


def kind_of(spec):
    for kind, cls in KINDS.items():
        if type(spec) is cls:
            return kind
    raise SpecError(f"not a material spec: {spec!r}")


def resolve_mode(spec):
    """The mode a Layer really uses: Auto is Fresnel Blend over a diffuse base (the node's own rule)."""
    if spec.mode != "AUTO":
        return spec.mode
    return "FRESNEL_BLEND" if is_diffuse(spec.base) else "ROUGH_COATING"


def is_diffuse(spec):
    """Whether a material is diffuse for Auto's purpose (a layer: its top)."""
    if isinstance(spec, Layer):
        return is_diffuse(spec.top)
    return spec.NODEDEF.is_diffuse


# -- dict / JSON ----------------------------------------------------------------------------------------


def spec_to_dict(spec):
    out = {}
    for f in dataclasses.fields(spec):
        value = getattr(spec, f.name)
        if value is None:
            continue
        if isinstance(value, SPEC_TYPES):
            value = spec_to_dict(value)
        elif isinstance(value, Bump):
            value = dataclasses.asdict(value)
        elif isinstance(value, tuple):
            value = list(value)
        out[f.name] = value
    return {kind_of(spec): out}


MAX_DEPTH = 64  # nesting of layers in one document


def spec_from_dict(doc, path="", depth=0):
    """Build and validate a spec from ``{"kind": {fields}}``."""
    where = path or "spec"
    if depth > MAX_DEPTH:
        raise SpecError(f"{where}: layers nested deeper than {MAX_DEPTH}")
    if not isinstance(doc, dict) or len(doc) != 1:
        raise SpecError(f"{where}: expected one key naming the material kind ({', '.join(KINDS)}), got {doc!r}")
    (kind, fields), = doc.items()
    here = f"{path}.{kind}" if path else str(kind)
    if kind not in KINDS:
        raise SpecError(f"{here}: unknown material kind {kind!r}; use one of {', '.join(KINDS)}")
    if not isinstance(fields, dict):
        raise SpecError(f"{here}: expected an object of fields, got {type(fields).__name__}")
    cls = KINDS[kind]
    known = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in fields.items():
        if key not in known:
            raise SpecError(f"{here}.{key}: unknown key; valid keys are {', '.join(sorted(known))}")
        if key in ("top", "base"):
            kwargs[key] = spec_from_dict(value, f"{here}.{key}", depth + 1)
        elif key == "bump":
            kwargs[key] = _bump_from_dict(f"{here}.bump", value)
        else:
            inp = cls.NODEDEF.input(key)
            if inp.type in (nd.COLOR, nd.VECTOR) and isinstance(value, numbers.Real) and not isinstance(value, bool):
                value = [value] * 3  # one number for a grey colour
            kwargs[key] = check_input(f"{here}.{key}", inp, value)
    missing = [n for n in ("top", "base") if kind == "layer" and n not in kwargs]
    if missing:
        raise SpecError(f"{here}: missing required key(s) {', '.join(missing)}")
    try:
        return _construct(cls, kwargs, here)
    except SpecError as e:
        msg = str(e)
        raise SpecError(msg if msg.startswith(here) else f"{here}: {msg}") from None


def _construct(cls, kwargs, path):
    spec = object.__new__(cls)  # validate with the document's key path, not the bare kind
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else None
        object.__setattr__(spec, f.name, kwargs.get(f.name, default))
    spec.validate(path)
    return spec


def _bump_from_dict(path, value):
    if not isinstance(value, dict):
        raise SpecError(f"{path}: expected an object like {{\"strength\": 0.3}}, got {value!r}")
    known = {f.name for f in dataclasses.fields(Bump)}
    for k in value:
        if k not in known:
            raise SpecError(f"{path}.{k}: unknown key; valid keys are {', '.join(sorted(known))}")
    return _construct(Bump, value, path)


def load_spec(path):
    """Read a spec JSON file; errors name the file and the key."""
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except FileNotFoundError:
        raise SpecError(f"{path}: spec file not found") from None
    except IsADirectoryError:
        raise SpecError(f"{path}: is a folder, not a spec file") from None
    except UnicodeDecodeError as e:
        raise SpecError(f"{path}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    except RecursionError:
        raise SpecError(f"{path}: nested too deeply to read") from None
    except json.JSONDecodeError as e:
        raise SpecError(f"{path}: not valid JSON ({e})") from None
    except OSError as e:
        raise SpecError(f"{path}: cannot read ({e.strerror})") from None
    try:
        return spec_from_dict(doc)
    except SpecError as e:
        raise SpecError(f"{path}: {e}") from None
    except RecursionError:
        raise SpecError(f"{path}: nested too deeply") from None


def save_spec(spec, path):
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(spec_to_dict(spec), fh, indent=2)
        fh.write("\n")
