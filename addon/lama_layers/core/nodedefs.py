"""The vocabulary: every Lama node described once, as data.

MaterialX's ``<nodedef>`` is the model: each input has its type, default,
range, page, documentation, its key in JSON specs and the API, its Lama
(MaterialX) name and, for a menu, its items. From these tables come

* the node groups' interfaces (``lama_layers.blender.groups``: socket
  names, types, defaults, ranges, tooltips),
* the spec classes and their validation (``lama_layers.core.specs``), hence
  the JSON format and the API's keyword arguments,
* the field list in the README (``scripts/gen_docs.py`` checks it).

Names and defaults follow Lama as published in MaterialX
(``libraries/bxdf/lama``), except where noted on the input.
"""

from dataclasses import dataclass, field

from . import presets

FLOAT, COLOR, VECTOR, NORMAL, MENU, BUNDLE, SHADER = "FLOAT", "COLOR", "VECTOR", "NORMAL", "MENU", "BUNDLE", "SHADER"


@dataclass(frozen=True)
class Item:
    """One entry of a menu: ``id`` in specs and the API, ``label`` in Blender's dropdown."""

    id: str
    label: str
    doc: str


@dataclass(frozen=True)
class Input:
    key: str  # spec / JSON / API name
    label: str  # socket name in Blender
    type: str
    default: object = None
    min: float | None = None
    max: float | None = None
    doc: str = ""
    lama: str = ""  # the Lama / MaterialX parameter name
    items: tuple = ()  # MENU entries
    page: str = "Main"  # other pages are panels, after the Main inputs (Blender's interface order)
    in_spec: bool = True  # False: a socket only (link it in Blender), no spec key
    aliases: tuple = ()  # (spelling, item id) a menu also accepts

    def item(self, value):
        """The menu item whose id or label is ``value`` (case-insensitive, or an alias), or None."""
        v = str(value).strip().lower().replace(" ", "_")
        v = dict(self.aliases).get(v, v)
        for it in self.items:
            if v in (it.id.lower(), it.label.lower().replace(" ", "_")):
                return it
        return None


@dataclass(frozen=True)
class Output:
    name: str
    type: str
    doc: str


@dataclass(frozen=True)
class NodeDef:
    kind: str  # spec kind and group key: diffuse, conductor, dielectric, shader, layer
    label: str  # the node group's name and the Add menu entry
    doc: str
    inputs: tuple
    outputs: tuple
    shader: str | None = None  # the OSL shader of a material node
    is_diffuse: bool = False  # what Auto sees (Lama Shader: its own input)
    in_specs: bool = True
    extra: dict = field(default_factory=dict)

    def input(self, key):
        for i in self.inputs:
            if i.key == key:
                return i
        raise KeyError(f"{self.label} has no input {key!r}")

    @property
    def spec_inputs(self):
        return tuple(i for i in self.inputs if i.in_spec and i.type not in (BUNDLE, SHADER))


# -- shared pieces ---------------------------------------------------------------------------------------

FRESNEL_MODES = (
    Item("scientific", "Scientific", "Physical constants: the index of refraction (and extinction of a metal)"),
    Item("artistic", "Artistic", "Reflectance colours: at normal incidence (and toward grazing, for a metal)"),
)

MODES = (
    Item("AUTO", "Auto", "Lama's rule: Fresnel Blend over a diffuse base (fastest; ignores the coat's absorption "
         "and IOR), Rough Coating otherwise"),
    Item("FRESNEL_BLEND", "Fresnel Blend",
         "Weighted addition: the base is weighted by the top's transmission (1 - its albedo at the view angle)"),
    Item("ROUGH_COATING", "Rough Coating",
         "Coating physics: Fresnel and absorption on both rays, refraction, relative IOR, roughened base"),
    Item("SMOOTH_COATING", "Smooth Coating", "Rough Coating without roughening the base"),
)
MODE_IDS = tuple(m.id for m in MODES)
# What a resolved mode does, as the layer's formulas take it: (coating, rough). Auto is Lama's rule,
# AUTO_RULE, which the Lama Layer group computes from its base's is_diffuse.
MODE_FLAGS = {"FRESNEL_BLEND": (0.0, 0.0), "ROUGH_COATING": (1.0, 1.0), "SMOOTH_COATING": (1.0, 0.0)}


def auto_mode(base_is_diffuse):
    """Lama's Auto rule: Fresnel Blend over a diffuse base, Rough Coating otherwise."""
    return "FRESNEL_BLEND" if base_is_diffuse else "ROUGH_COATING"

PRESETS = (Item("custom", "Custom", "Use the IOR and Extinction inputs"),) + tuple(
    Item(name, name.capitalize(), f"Measured n, k of {name} ({presets.SOURCES[name]})") for name in presets.CONDUCTORS)

GOLD_N, GOLD_K = presets.CONDUCTORS["gold"]


def _normal():
    return Input("normal", "Normal", NORMAL, None, doc="Shading normal (bump or normal map); the surface's when "
                 "not connected. Specs give a procedural bump instead (\"bump\": {...})", lama="normal",
                 in_spec=False)


def _roughness(default, doc="Micro-facet roughness (GGX alpha = roughness^2)"):
    return Input("roughness", "Roughness", FLOAT, default, 0.0, 1.0, doc, lama="roughness")


LAMA_OUTPUT = Output("Lama", BUNDLE, "The Lama material: connect to a Lama Layer's Top or Base")
BSDF_OUTPUT = Output("BSDF", SHADER, "The material as a plain shader in air, for any Blender node")


DIFFUSE = NodeDef(
    "diffuse", "Lama Diffuse", "Oren-Nayar diffuse with energy compensation (Lama's LamaDiffuse)",
    inputs=(
        Input("color", "Color", COLOR, (0.18, 0.18, 0.18), 0.0, 1.0,
              "Diffuse colour (albedo): the fraction of light reflected per channel", lama="color"),
        _roughness(0.0, "Oren-Nayar roughness (sigma = roughness^2 / 2); 0 is Lambertian"),
        _normal(),
    ),
    outputs=(LAMA_OUTPUT, BSDF_OUTPUT), shader="lama_diffuse", is_diffuse=True)

CONDUCTOR = NodeDef(
    "conductor", "Lama Conductor", "Metal: complex Fresnel from n, k or from artistic colours (LamaConductor)",
    inputs=(
        Input("tint", "Tint", COLOR, (1.0, 1.0, 1.0), 0.0, 1.0,
              "Colour multiplier; non-white breaks physicality, prefer the Fresnel inputs", lama="tint"),
        Input("fresnel_mode", "Fresnel Mode", MENU, "scientific", doc="How the Fresnel curve is given",
              lama="fresnelMode", items=FRESNEL_MODES),
        Input("preset", "Preset", MENU, "custom",
              doc="Measured metal (Scientific mode); Custom uses the IOR and Extinction inputs", items=PRESETS,
              aliases=tuple(presets.ALIASES.items())),
        Input("ior", "IOR", VECTOR, GOLD_N, 0.0, 100.0,
              "Refractive index n per channel (R, G, B); with Preset Custom. Default gold", lama="IOR"),
        Input("extinction", "Extinction", VECTOR, GOLD_K, 0.0, 100.0,
              "Extinction coefficient k per channel (R, G, B); with Preset Custom. Default gold", lama="extinction"),
        Input("reflectivity", "Reflectivity", COLOR, (0.9450, 0.7772, 0.3737), 0.0, 1.0,
              "Artistic mode: colour reflected at normal incidence", lama="reflectivity"),
        Input("edge_color", "Edge Color", COLOR, (0.9979, 0.9813, 0.7523), 0.0, 1.0,
              "Artistic mode: bends the Fresnel curve toward this colour at grazing angles", lama="edgeColor"),
        _roughness(0.1),
        _normal(),
    ),
    outputs=(LAMA_OUTPUT, BSDF_OUTPUT), shader="lama_conductor")

DIELECTRIC = NodeDef(
    "dielectric", "Lama Dielectric",
    "Glass standalone; as a top, its reflection over the base and its interior's absorption (LamaDielectric)",
    inputs=(
        Input("reflection_tint", "Reflection Tint", COLOR, (1.0, 1.0, 1.0), 0.0, 1.0,
              "Colour multiplier of the external reflection; non-white breaks physicality", lama="reflectionTint"),
        Input("transmission_tint", "Transmission Tint", COLOR, (1.0, 1.0, 1.0), 0.0, 1.0,
              "Colour multiplier of rays entering the medium (standalone); prefer Absorption Color",
              lama="transmissionTint"),
        Input("fresnel_mode", "Fresnel Mode", MENU, "scientific",
              doc="How the Fresnel curve is given. Lama defaults to Artistic with reflectivity 0.04 (the same look)",
              lama="fresnelMode", items=FRESNEL_MODES),
        Input("ior", "IOR", FLOAT, 1.5, 1.0, 3.0,
              "Index of refraction: reflectance at normal incidence and bending of rays", lama="IOR"),
        Input("reflectivity", "Reflectivity", FLOAT, 0.04, 0.0, 0.99,
              "Artistic mode: reflectance at normal incidence (0.04 is IOR 1.5)", lama="reflectivity"),
        _roughness(0.1),
        _normal(),
        Input("absorption_color", "Absorption Color", COLOR, (1.0, 1.0, 1.0), 0.0, 1.0,
              "Interior transmittance reached after Absorption Radius; the coat's colour when used as a top",
              lama="absorptionColor", page="Interior"),
        Input("absorption_radius", "Absorption Radius", FLOAT, 1.0, 1e-6, 1e6,
              "Distance (world units) at which the Absorption Color is reached", lama="absorptionRadius",
              page="Interior"),
    ),
    outputs=(LAMA_OUTPUT, BSDF_OUTPUT,
             Output("Volume", SHADER, "Interior absorption: connect to the Material Output's Volume when standalone")),
    shader="lama_dielectric")

SHADER_NODE = NodeDef(
    "shader", "Lama Shader",
    "Wraps any Blender shader as a Lama material. A shader is opaque: under a coat it is attenuated, but its IOR "
    "cannot be made relative and its roughness cannot be raised",
    inputs=(
        Input("shader", "Shader", SHADER, None, doc="Any Blender shader (e.g. a Principled BSDF)", in_spec=False),
        Input("roughness", "Roughness", FLOAT, 0.0, 0.0, 1.0,
              "Roughness the wrapped shader has, for the layer above (its own cannot be changed)"),
        Input("ior", "IOR", FLOAT, 1.0, 1.0, 3.0, "IOR of the wrapped shader's interior, for a coat under it"),
        Input("diffuse", "Diffuse", FLOAT, 0.0, 0.0, 1.0,
              "1: the wrapped shader is diffuse (Auto then uses Fresnel Blend over it)"),
        _normal(),
    ),
    outputs=(LAMA_OUTPUT, BSDF_OUTPUT), shader="lama_shader", in_specs=False)

LAYER = NodeDef(
    "layer", "Lama Layer", "A top material over a base, with a layering mode (LamaLayer)",
    inputs=(
        Input("top", "Top", BUNDLE, None, doc="The Lama material on top (connect a Lama output)", lama="materialTop"),
        Input("base", "Base", BUNDLE, None, doc="The Lama material underneath (connect a Lama output)",
              lama="materialBase"),
        Input("mode", "Mode", MENU, "AUTO", doc="How the top sits on the base", lama="layerMode", items=MODES),
        Input("top_mix", "Top Mix", FLOAT, 1.0, 0.0, 1.0, "Coverage of the top: 0 shows the base alone, as in air",
              lama="topMix"),
        Input("top_thickness", "Top Thickness", FLOAT, 0.0, 0.0, 1e6,
              "Thickness of the top, for its interior (absorption); passed to a top layer's base",
              lama="topThickness"),
    ),
    outputs=(LAMA_OUTPUT, BSDF_OUTPUT))

NODES = {d.kind: d for d in (DIFFUSE, CONDUCTOR, DIELECTRIC, SHADER_NODE, LAYER)}
MATERIALS = ("diffuse", "conductor", "dielectric", "shader")  # the kinds with an OSL shader
