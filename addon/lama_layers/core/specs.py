"""Material specs: plain, bpy-free descriptions of Lama materials.

Field names are Lama's parameter names (MaterialX ``libraries/bxdf/lama``) in
snake_case. A spec becomes a Blender material with
``lama_layers.api.build_material``; the same specs round-trip through JSON::

    {"layer": {"mode": "ROUGH_COATING", "top_thickness": 1.0,
               "top":  {"dielectric": {"ior": 1.5, "roughness": 0.3}},
               "base": {"conductor": {"preset": "gold", "roughness": 0.2}}}}

A document is ``{"<kind>": {fields}}`` with kind one of ``diffuse``,
``conductor``, ``dielectric``, ``layer``; a bump (procedural noise on the
material's normal) is ``"bump": {"strength": 0.3, "scale": 20}``. Unknown
keys and wrong types raise :class:`SpecError` naming the key path.
"""

import dataclasses
import json
import math
from dataclasses import dataclass

from . import presets

MODES = ("AUTO", "FRESNEL_BLEND", "ROUGH_COATING", "SMOOTH_COATING")
FRESNEL_MODES = ("scientific", "artistic")


class SpecError(ValueError):
    """A spec is invalid; the message names the offending key path."""


Color = tuple  # three floats, linear scene-referred


@dataclass(frozen=True)
class Bump:
    """Procedural bump (Noise texture -> Bump node) on a material's normal."""

    strength: float = 0.3
    scale: float = 20.0  # noise frequency in object space
    distance: float = 0.02

    def validate(self, path="bump"):
        _check_range(path + ".strength", self.strength, 0.0, 1.0)
        _check_range(path + ".scale", self.scale, 1e-6, math.inf)
        _check_range(path + ".distance", self.distance, 0.0, math.inf)


@dataclass(frozen=True)
class Diffuse:
    color: Color = (0.18, 0.18, 0.18)
    roughness: float = 0.0
    bump: Bump | None = None

    def validate(self, path="diffuse"):
        _check_color(path + ".color", self.color, 0.0, 1.0)
        _check_range(path + ".roughness", self.roughness, 0.0, 1.0)


@dataclass(frozen=True)
class Conductor:
    """Lama Conductor. ``preset`` (gold, silver, copper, aluminium) fills ior/extinction."""

    preset: str | None = None
    tint: Color = (1.0, 1.0, 1.0)
    fresnel_mode: str = "scientific"
    ior: Color = presets.CONDUCTORS["gold"][0]
    extinction: Color = presets.CONDUCTORS["gold"][1]
    reflectivity: Color = (0.9450, 0.7772, 0.3737)
    edge_color: Color = (0.9979, 0.9813, 0.7523)
    roughness: float = 0.1
    bump: Bump | None = None

    def __post_init__(self):
        if self.preset is not None:
            try:
                n, k = presets.conductor(self.preset)
            except ValueError as e:
                raise SpecError(f"conductor.preset: {e}") from None
            object.__setattr__(self, "ior", n)
            object.__setattr__(self, "extinction", k)

    def validate(self, path="conductor"):
        _check_choice(path + ".fresnel_mode", self.fresnel_mode, FRESNEL_MODES)
        _check_color(path + ".tint", self.tint, 0.0, math.inf)
        _check_color(path + ".ior", self.ior, 1e-4, 100.0)
        _check_color(path + ".extinction", self.extinction, 0.0, 100.0)
        _check_color(path + ".reflectivity", self.reflectivity, 0.0, 1.0)
        _check_color(path + ".edge_color", self.edge_color, 0.0, 1.0)
        _check_range(path + ".roughness", self.roughness, 0.0, 1.0)


@dataclass(frozen=True)
class Dielectric:
    """Lama Dielectric: a glass standalone; as a top its reflection plus its interior."""

    reflection_tint: Color = (1.0, 1.0, 1.0)
    transmission_tint: Color = (1.0, 1.0, 1.0)
    fresnel_mode: str = "scientific"
    ior: float = 1.5
    reflectivity: float = 0.04
    roughness: float = 0.1
    absorption_color: Color = (1.0, 1.0, 1.0)
    absorption_radius: float = 1.0
    bump: Bump | None = None

    def validate(self, path="dielectric"):
        _check_choice(path + ".fresnel_mode", self.fresnel_mode, FRESNEL_MODES)
        _check_color(path + ".reflection_tint", self.reflection_tint, 0.0, math.inf)
        _check_color(path + ".transmission_tint", self.transmission_tint, 0.0, math.inf)
        _check_range(path + ".ior", self.ior, 1.0, 3.0)
        _check_range(path + ".reflectivity", self.reflectivity, 0.0, 0.99)
        _check_range(path + ".roughness", self.roughness, 0.0, 1.0)
        _check_color(path + ".absorption_color", self.absorption_color, 0.0, 1.0)
        _check_range(path + ".absorption_radius", self.absorption_radius, 1e-6, math.inf)

    @property
    def effective_ior(self):
        """IOR whichever Fresnel mode is used (artistic reflectivity = F0)."""
        if self.fresnel_mode == "artistic":
            s = math.sqrt(min(max(self.reflectivity, 0.0), 0.99))
            return (1.0 + s) / (1.0 - s)
        return self.ior


@dataclass(frozen=True)
class Layer:
    """Lama Layer: ``top`` over ``base`` with a layering ``mode``."""

    top: "Spec"
    base: "Spec"
    mode: str = "AUTO"
    top_mix: float = 1.0
    top_thickness: float = 0.0

    def validate(self, path="layer"):
        _check_choice(path + ".mode", self.mode, MODES)
        _check_range(path + ".top_mix", self.top_mix, 0.0, 1.0)
        _check_range(path + ".top_thickness", self.top_thickness, 0.0, math.inf)
        for name in ("top", "base"):
            child = getattr(self, name)
            if not isinstance(child, SPEC_TYPES):
                raise SpecError(f"{path}.{name}: expected a material spec, got {type(child).__name__}")
            child.validate(f"{path}.{name}.{kind_of(child)}")

    @property
    def bump(self):
        return None


Spec = Diffuse | Conductor | Dielectric | Layer
SPEC_TYPES = (Diffuse, Conductor, Dielectric, Layer)
KINDS = {"diffuse": Diffuse, "conductor": Conductor, "dielectric": Dielectric, "layer": Layer}


def kind_of(spec):
    for kind, cls in KINDS.items():
        if type(spec) is cls:
            return kind
    raise SpecError(f"not a material spec: {spec!r}")


def resolve_mode(spec):
    """The mode a Layer really uses: Auto is Fresnel Blend over a diffuse base."""
    if spec.mode != "AUTO":
        return spec.mode
    return "FRESNEL_BLEND" if is_diffuse(spec.base) else "ROUGH_COATING"


def is_diffuse(spec):
    """Whether a material is diffuse for Auto's purpose (a layer: its top)."""
    if isinstance(spec, Layer):
        return is_diffuse(spec.top)
    return isinstance(spec, Diffuse)


# -- dict / JSON ---------------------------------------------------------------


def spec_to_dict(spec):
    kind = kind_of(spec)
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
    if isinstance(spec, Conductor) and spec.preset is not None:
        out.pop("ior", None)
        out.pop("extinction", None)
    return {kind: out}


def spec_from_dict(doc, path=""):
    """Build and validate a spec from ``{"kind": {fields}}``."""
    if not isinstance(doc, dict) or len(doc) != 1:
        where = path or "spec"
        raise SpecError(f"{where}: expected one key naming the material kind ({', '.join(KINDS)}), got {doc!r}")
    (kind, fields), = doc.items()
    here = f"{path}.{kind}" if path else kind
    if kind not in KINDS:
        raise SpecError(f"{here}: unknown material kind {kind!r}; use one of {', '.join(KINDS)}")
    if not isinstance(fields, dict):
        raise SpecError(f"{here}: expected an object of fields, got {type(fields).__name__}")
    cls = KINDS[kind]
    known = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in fields.items():
        if key not in known:
            raise SpecError(f"{here}.{key}: unknown key; valid keys are {', '.join(known)}")
        kwargs[key] = _convert(f"{here}.{key}", key, value, cls)
    missing = [n for n, f in known.items()
               if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING and n not in kwargs]
    if missing:
        raise SpecError(f"{here}: missing required key(s) {', '.join(missing)}")
    try:
        spec = cls(**kwargs)
    except SpecError as e:
        raise SpecError(f"{path + '.' if path else ''}{e}") from None
    spec.validate(here)
    return spec


def load_spec(path):
    """Read a spec JSON file; errors name the file and the key."""
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except FileNotFoundError:
        raise SpecError(f"{path}: spec file not found") from None
    except json.JSONDecodeError as e:
        raise SpecError(f"{path}: not valid JSON ({e})") from None
    try:
        return spec_from_dict(doc)
    except SpecError as e:
        raise SpecError(f"{path}: {e}") from None


def save_spec(spec, path):
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(spec_to_dict(spec), fh, indent=2)
        fh.write("\n")


def _convert(path, key, value, cls):
    if key in ("top", "base"):
        return spec_from_dict(value, path)
    if key == "bump":
        if not isinstance(value, dict):
            raise SpecError(f"{path}: expected an object like {{\"strength\": 0.3}}, got {value!r}")
        known = {f.name for f in dataclasses.fields(Bump)}
        for k in value:
            if k not in known:
                raise SpecError(f"{path}.{k}: unknown key; valid keys are {', '.join(sorted(known))}")
        bump = Bump(**{k: _number(f"{path}.{k}", v) for k, v in value.items()})
        bump.validate(path)
        return bump
    default = {f.name: f.default for f in dataclasses.fields(cls)}[key]
    if key in ("mode", "fresnel_mode", "preset"):
        if not isinstance(value, str):
            raise SpecError(f"{path}: expected a string, got {value!r}")
        return value.upper() if key == "mode" else value.lower()
    if isinstance(default, tuple):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value] * 3
        if not isinstance(value, (list, tuple)) or len(value) != 3:
            raise SpecError(f"{path}: expected three numbers (a colour or vector), got {value!r}")
        return tuple(_number(f"{path}[{i}]", v) for i, v in enumerate(value))
    return _number(path, value)


def _number(path, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(f"{path}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise SpecError(f"{path}: expected a finite number, got {value!r}")
    return float(value)


def _check_range(path, value, lo, hi):
    if not isinstance(value, (int, float)) or not (lo <= value <= hi):
        raise SpecError(f"{path}: {value!r} is outside [{lo}, {hi}]")


def _check_color(path, value, lo, hi):
    if not isinstance(value, tuple) or len(value) != 3:
        raise SpecError(f"{path}: expected three numbers, got {value!r}")
    for i, v in enumerate(value):
        _check_range(f"{path}[{i}]", v, lo, hi)


def _check_choice(path, value, choices):
    if value not in choices:
        raise SpecError(f"{path}: {value!r} is not one of {', '.join(choices)}")
