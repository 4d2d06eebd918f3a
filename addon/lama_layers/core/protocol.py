"""The Lama bundle contract: the one place that says what a ``Lama`` link carries.

Every Lama node group outputs a ``Lama`` bundle (``NodeSocketBundle``) and a
plain ``BSDF``. The bundle holds

* ``build_0`` ... ``build_{DEPTH-1}`` -- node closures: given the *situation*
  above the material (:data:`BUILD_INPUTS`) each returns the material's
  shader (:data:`BUILD_OUTPUTS`). They are the same function; there are
  DEPTH copies because Blender refuses to evaluate a closure zone inside an
  evaluation of the same zone (measured: two nested Lama Layers sharing one
  group lost the inner base). A layer's ``build_k`` evaluates its top's and
  base's ``build_{k+1}``, so one *Lama Layer* group nests DEPTH levels deep
  in a single material -- with or without the add-on;
* metadata a layer needs to couple a top to a base (:data:`FIELDS`).

A material evaluated *as a top* (``as_top = 1``) returns what it shows above
the layer over ``below``, the complete shader under it:
``coat_tint * lobe + (1 - E) * below``, where E is the lobe's albedo (Cycles'
``layer()`` in OSL, a Fresnel mix in the native implementation). Chaining through ``below``
keeps every Cycles ``layer()`` in the *base* slot of the next one, as Cycles
requires, and lets a layer itself be a top.

``coat_tint`` is the colour the coats above put on a material. It is applied by
the material to its own lobes -- the native implementation can only colour a
closure through its BSDF colour inputs -- so a coat's attenuation travels down
the situation instead of multiplying a finished shader.

Bump VERSION whenever a field is added, removed, renamed or retyped.
"""

from dataclasses import dataclass

# 8: coat_transmittance; 7: beyond_tint, scatter_floor; 6: trapped_share; 5: surface_ior; 4: conductor_n, conductor_k;
# 3: depth-indexed builds, coat_tint and coated, plain node groups
VERSION = 8
DEPTH = 8


@dataclass(frozen=True)
class Field:
    name: str
    socket: str  # bundle/closure item type as bpy spells it: FLOAT, RGBA, VECTOR, SHADER, CLOSURE
    default: object
    doc: str
    osl: str = ""  # the OSL parameter type where it is not the obvious one


# Inputs of the ``build`` closures: the situation the material is evaluated in.
BUILD_INPUTS = (
    Field("outside_ior", "FLOAT", 1.0,
          "Absolute IOR of the medium directly above (1 = air, the top's IOR under a coat)."),
    Field("roughness_floor", "FLOAT", 0.0, "Minimum roughness imposed by a rough layer above (Rough Coating)."),
    Field("scatter_floor", "FLOAT", 0.0,
          "Roughness the rough coats above spread the light they let through to, whether or not they raise this "
          "material's drawn roughness to it (roughness_floor: Rough Coating's): what their scattering does to the "
          "light's energy (formulas.base_situation; a dielectric's total reflection under a rough denser coat)."),
    Field("view_eta", "FLOAT", 1.0,
          "Relative IOR of the (smooth) interfaces the material is seen through, 1 = none: "
          "widens its lobe and refracts its view angle."),
    Field("above_normal", "VECTOR", (0.0, 0.0, 0.0),
          "Shading normal of the interface above (a bumpy coat), (0,0,0) = flat: distorts what is seen through it.",
          "normal"),
    Field("coated", "FLOAT", 0.0, "1 under a coating (Rough or Smooth Coating) layer: the tint varies with the view."),
    Field("coat_tint", "VECTOR", (1.0, 1.0, 1.0), "Colour the coats above put on this material's lobes.", "color"),
    Field("trapped_share", "VECTOR", (0.0, 0.0, 0.0),
          "Share of this material's light that the coat directly above returns to it, so that it leaves after "
          "further bounces, in a wider lobe (formulas.base_weight; a conductor draws it so).", "color"),
    Field("beyond_tint", "VECTOR", (1.0, 1.0, 1.0),
          "Colour, over coat_tint, the coats above put on light this material sends beyond the escape cone of the "
          "coat directly above: it leaves only as trapped light (formulas.base_weight; a dielectric's total "
          "reflection under a rough denser coat).", "color"),
    Field("coat_transmittance", "VECTOR", (1.0, 1.0, 1.0),
          "One-way transmittance at normal incidence of the coats above (1 = clear): what the light meets on its "
          "way down, which a diffuse base under them takes at each light direction (formulas.light_ramp).", "color"),
    Field("as_top", "FLOAT", 0.0, "1 when evaluated as the top of a layer: return the lobes seen above over `below`."),
    Field("top_weight", "FLOAT", 1.0, "Coverage of this material when evaluated as a top (the layer's topMix)."),
    Field("below", "SHADER", None, "When as_top = 1: the complete shader under this material."),
)

BUILD_OUTPUTS = (
    Field("bsdf", "SHADER", None, "The material's shader in the given situation."),
)

# Metadata fields of the bundle, besides the builds.
FIELDS = (
    Field("version", "FLOAT", float(VERSION), "Protocol version that produced the bundle."),
    Field("ior", "FLOAT", 1.0,
          "IOR of the material's interior as seen by what lies beneath it (1 = no interface); a coat above a "
          "dielectric takes its Fresnel relative to itself from it (formulas.albedo_under)."),
    Field("roughness", "FLOAT", 0.0,
          "Lama roughness of the light the material sends back: its surface's; for a layer the roughest of its "
          "levels, 1 over a diffuse."),
    Field("absorption_color", "VECTOR", (1.0, 1.0, 1.0),
          "Transmittance reached after absorption_radius of travel through the interior."),
    Field("absorption_radius", "FLOAT", 1.0, "Distance (world units) at which absorption_color is reached."),
    Field("albedo", "VECTOR", (0.0, 0.0, 0.0),
          "Rough estimate of the hemispherical albedo, for inter-reflection; for a layer seen from inside its top "
          "(formulas.layer_albedo), whose interface the layer above adds (surface_ior)."),
    Field("surface_ior", "FLOAT", 1.0,
          "A layer's top's IOR, the interface light from above meets over `albedo` (1: none, or already in it)."),
    Field("conductor_n", "VECTOR", (0.0, 0.0, 0.0),
          "A conductor's complex IOR in vacuum, real part (0 for every other material): a coat above makes it "
          "relative to its own IOR for the inter-reflections (formulas.albedo_under)."),
    Field("conductor_k", "VECTOR", (0.0, 0.0, 0.0), "A conductor's complex IOR in vacuum, extinction (0 otherwise)."),
    Field("is_diffuse", "FLOAT", 0.0, "1 for a diffuse material (Auto picks Fresnel Blend over it)."),
    Field("normal", "VECTOR", (0.0, 0.0, 0.0), "The material's Normal input, (0,0,0) when not connected."),
)

OUTPUT_LAMA = "Lama"
OUTPUT_BSDF = "BSDF"
OUTPUTS = (OUTPUT_LAMA, OUTPUT_BSDF)


def build_name(depth):
    return f"build_{depth}"


BUILD_FIELDS = tuple(Field(build_name(k), "CLOSURE", None, f"Closure: situation -> shader, at nesting depth {k}.")
                     for k in range(DEPTH))


def bundle_fields():
    """All bundle items in the order they are combined: the builds first."""
    return (*BUILD_FIELDS, *FIELDS)


def situation_defaults():
    return {f.name: f.default for f in BUILD_INPUTS}
