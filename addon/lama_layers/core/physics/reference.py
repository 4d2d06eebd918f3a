"""The numpy reference: the formulas evaluated on numpy arrays, with the layer's mode resolved.

``evaluate(formula, **inputs)`` runs any formula; the helpers below compose
them as a Lama Layer does (``blender.groups``, the layer builder), so tests and the
lab ask "what weight does Rough Coating put on this base" in one call.
"""

import numpy as np

from .. import nodedefs
from . import formulas as F
from .ops import evaluate

__all__ = ["F", "evaluate", "mode_flags", "base_situation", "base_weight", "trapped_share", "beyond_tint",
           "conductor_albedos_under"]


def mode_flags(mode, base_is_diffuse=False):
    """(coating, rough) of a mode; AUTO by Lama's rule."""
    if mode == "AUTO":
        mode = nodedefs.auto_mode(base_is_diffuse)
    return nodedefs.MODE_FLAGS[mode]


def base_situation(mode, *, outside_ior=1.0, roughness_floor=0.0, view_eta=1.0, coated=0.0, top_ior=1.5,
                   top_roughness=0.0, top_mix=1.0, base_is_diffuse=False, absorption_color=(1, 1, 1),
                   absorption_radius=1.0, top_thickness=0.0, scatter_floor=0.0):
    """(outside_ior, roughness_floor, view_eta, coated, scatter_floor) a layer in ``mode`` evaluates its base
    with."""
    c, r = mode_flags(mode, base_is_diffuse)
    ior, floor, eta, _normal, coat, scatter = evaluate(
        F.base_situation, coating=c, rough=r, top_mix=top_mix, outside_ior=outside_ior, roughness_floor=roughness_floor,
        view_eta=view_eta, above_normal=(0.0, 0.0, 0.0), coated=coated, top_ior=top_ior, top_roughness=top_roughness,
        top_normal=(0.0, 0.0, 0.0), absorption_color=absorption_color, absorption_radius=absorption_radius,
        thickness=top_thickness, scatter_floor=scatter_floor)
    return float(ior), float(floor), float(eta), float(coat), float(scatter)


def _base_weight(mode, cos_o, *, top_ior, top_mix=1.0, outside_ior=1.0, absorption_color=(1, 1, 1),
                 absorption_radius=1.0, top_thickness=0.0, base_roughness=0.0, base_is_diffuse=False,
                 base_albedo=(0, 0, 0), trapped_albedo=None, top_roughness=0.0, roughness_floor=0.0):
    c, _r = mode_flags(mode, base_is_diffuse)
    *_situation, scatter = base_situation(mode, outside_ior=outside_ior, roughness_floor=roughness_floor,
                                          scatter_floor=roughness_floor, top_ior=top_ior, top_roughness=top_roughness,
                                          top_mix=top_mix, base_is_diffuse=base_is_diffuse)
    cos_o = np.asarray(cos_o, float)
    eta = evaluate(F.coat_eta, top_ior=top_ior, outside_ior=outside_ior)
    fresnel_o = evaluate(F.fresnel_dielectric, cos_i=cos_o, eta=np.full(cos_o.shape, eta))
    return evaluate(F.base_weight, cos_o=cos_o, fresnel_o=fresnel_o, cos_mirror=cos_o, fresnel_mirror=fresnel_o,
                    coating=c, top_mix=top_mix, top_ior=top_ior, outside_ior=outside_ior,
                    absorption_color=absorption_color, absorption_radius=absorption_radius,
                    thickness=top_thickness, base_roughness=base_roughness, base_floor=scatter,
                    base_is_diffuse=float(base_is_diffuse), base_albedo=base_albedo,
                    trapped_albedo=base_albedo if trapped_albedo is None else trapped_albedo,
                    top_roughness=top_roughness)


def base_weight(mode, cos_o, **layer):
    """The colour a layer in ``mode`` puts on its base, per view cosine; shape (..., 3). ``layer``: the top's and
    the base's parameters (_base_weight's keywords); ``trapped_albedo`` (albedo_under's second output) is
    ``base_albedo`` unless given."""
    return _base_weight(mode, cos_o, **layer)[0]


def trapped_share(mode, cos_o, **layer):
    """The share of the base's light that leaves only after further bounces, which the layer hands its base
    (base_weight's second output); as base_weight."""
    return _base_weight(mode, cos_o, **layer)[1]


def beyond_tint(mode, cos_o, **layer):
    """What of the base's light sent beyond the coat's escape cone leaves, over base_weight (base_weight's third
    output, which the layer hands its base); as base_weight."""
    return _base_weight(mode, cos_o, **layer)[2]


def conductor_albedos_under(n, k, ior):
    """(returned, trapped): the albedos a layer whose top has absolute IOR ``ior`` sees an untinted bare conductor
    of complex IOR n + ik (in vacuum) with -- what the layer builder feeds ``base_weight`` (albedo_under over the
    conductor's own albedo in air)."""
    n, k = np.asarray(n, float), np.asarray(k, float)
    return evaluate(F.albedo_under, albedo=evaluate(F.conductor_albedo, n=n, k=k, tint=np.ones(3)),
                    conductor_n=n, conductor_k=k, surface_ior=1.0, interior_ior=1.0, ior=ior)
