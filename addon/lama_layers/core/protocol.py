"""The Lama bundle contract: the one place that says what a ``Lama`` link carries.

Every Lama node outputs a ``Lama`` bundle (``NodeSocketBundle``) and a plain
``BSDF``. The bundle holds

* ``build`` -- a node closure: given the *situation* above the material
  (:data:`BUILD_INPUTS`) it returns the material's shader (:data:`BUILD_OUTPUTS`);
* metadata a layer needs to couple a top to a base (:data:`FIELDS`).

A material evaluated *as a top* (``as_top = 1``) returns only what it shows
above the layer -- for a dielectric its reflection lobe -- composed with
``layer()`` over ``below``, the already attenuated shader under it. Chaining
through ``below`` keeps every Cycles ``layer()`` in the *base* slot of the
next one, which Cycles requires (LAYERING_PHYSICS.md section 3), and lets a
layer itself be a top.

Bump the version whenever a field is added, removed, renamed or retyped.
"""

from dataclasses import dataclass

VERSION = 2  # 2: view_eta, above_normal (refraction through the top) and the normal field


@dataclass(frozen=True)
class Field:
    name: str
    socket: str  # bundle/closure item type as bpy spells it: FLOAT, RGBA, VECTOR, SHADER, CLOSURE
    default: object
    doc: str


# Inputs of the ``build`` closure: the situation the material is evaluated in.
BUILD_INPUTS = (
    Field("outside_ior", "FLOAT", 1.0,
          "Absolute IOR of the medium directly above (1 = air, the top's IOR under a coat)."),
    Field("roughness_floor", "FLOAT", 0.0,
          "Minimum roughness imposed by a rough layer above (Rough Coating)."),
    Field("as_top", "FLOAT", 0.0,
          "1 when evaluated as the top of a layer: return only the lobes seen above, over `below`."),
    Field("top_weight", "FLOAT", 1.0,
          "Coverage of this material when evaluated as a top (the layer's topMix)."),
    Field("below", "SHADER", None,
          "When as_top = 1: the shader under this material, already attenuated by the layer."),
    Field("view_eta", "FLOAT", 1.0,
          "Relative IOR of the (smooth) interfaces the material is seen through, 1 = none: "
          "widens its lobe and refracts its view angle."),
    Field("above_normal", "VECTOR", (0.0, 0.0, 0.0),
          "Shading normal of the interface above (a bumpy coat), (0,0,0) = flat: "
          "distorts the material seen through it."),
)

BUILD_OUTPUTS = (
    Field("bsdf", "SHADER", None, "The material's shader in the given situation."),
)

# Metadata fields of the bundle, besides ``build``.
FIELDS = (
    Field("version", "FLOAT", float(VERSION), "Protocol version that produced the bundle."),
    Field("ior", "FLOAT", 1.0,
          "IOR of the material's interior as seen by what lies beneath it (1 = no interface)."),
    Field("roughness", "FLOAT", 0.0,
          "Lama roughness (alpha = roughness^2) of the light the material sends back: its surface's; "
          "for a layer the roughest of its levels, 1 over a diffuse."),
    Field("absorption_color", "RGBA", (1.0, 1.0, 1.0, 1.0),
          "Transmittance reached after absorption_radius of travel through the interior."),
    Field("absorption_radius", "FLOAT", 1.0, "Distance (world units) at which absorption_color is reached."),
    Field("albedo", "RGBA", (0.0, 0.0, 0.0, 1.0),
          "Rough estimate of the hemispherical albedo, for inter-reflection under a coat."),
    Field("is_diffuse", "FLOAT", 0.0, "1 for a diffuse material (Auto picks Fresnel Blend over it)."),
    Field("normal", "VECTOR", (0.0, 0.0, 0.0), "The material's Normal input, (0,0,0) when not connected."),
)

BUILD_FIELD = Field("build", "CLOSURE", None, "Closure: situation -> shader.")

# Sockets every Lama node exposes, in order.
OUTPUT_LAMA = "Lama"
OUTPUT_BSDF = "BSDF"
OUTPUTS = (OUTPUT_LAMA, OUTPUT_BSDF)


def bundle_fields():
    """All bundle items in the order they are combined: build first."""
    return (BUILD_FIELD, *FIELDS)

