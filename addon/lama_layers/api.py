"""Scripting API for lookdev: specs in, Blender materials out.

    import sys; sys.path.insert(0, "addon")
    import lama_layers; lama_layers.register()
    from lama_layers import api
    gold = api.conductor(preset="gold", roughness=0.2)
    coat = api.dielectric(ior=1.5, roughness=0.05)
    mat = api.build_material("coated gold", api.layer(top=coat, base=gold, mode="ROUGH_COATING"))

The constructors take the keyword arguments of ``core.nodedefs`` (the same keys
as the JSON specs) and check every value when called; ``build_material``
needs bpy and the registered add-on.
"""

from .core.specs import (  # noqa: F401 - re-exported API
    MODES,
    Bump,
    Conductor,
    Dielectric,
    Diffuse,
    Layer,
    SpecError,
    check_input,
    load_spec,
    resolve_mode,
    save_spec,
    spec_from_dict,
    spec_to_dict,
)

diffuse = Diffuse
conductor = Conductor
dielectric = Dielectric
bump = Bump


def layer(top, base, mode="AUTO", top_mix=1.0, top_thickness=0.0, **unknown):
    """A Lama Layer spec: ``top`` over ``base`` in ``mode`` (AUTO, FRESNEL_BLEND, ROUGH_COATING, SMOOTH_COATING)."""
    return Layer(top=top, base=base, mode=mode, top_mix=top_mix, top_thickness=top_thickness, **unknown)


OUTSIDE_IOR = (1.0, 3.0)


def build_material(name, spec, outside_ior=1.0):
    """A new material named ``name`` whose Surface is ``spec`` built from Lama nodes.

    ``outside_ior`` evaluates the material as if under a medium of that IOR
    (the geometric ground truth puts a base inside a glass shell). A
    standalone dielectric also gets its interior absorption on the Volume output.
    """
    from .blender import materials
    from .core import specs

    if not isinstance(spec, specs.SPEC_TYPES):
        raise SpecError(f"build_material: expected a material spec (api.diffuse(...), ...), got {spec!r}")
    spec.validate(specs.kind_of(spec))
    if not isinstance(name, str) or not name:
        raise SpecError(f"build_material: the material name must be a non-empty string, got {name!r}")
    outside = specs._number("build_material.outside_ior", outside_ior, *OUTSIDE_IOR)
    return materials.build_material(name, spec, outside_ior=outside)


def add_bump(node_tree, bump_spec, location=(0, 0)):
    """Add ``bump_spec``'s Noise->Bump nodes to ``node_tree``; return the Normal output socket."""
    from .blender import materials

    if not isinstance(bump_spec, Bump):
        raise SpecError(f"add_bump: expected a Bump (api.bump(...)), got {bump_spec!r}")
    return materials.add_bump(node_tree, bump_spec, location)
