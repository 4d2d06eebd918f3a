"""Scripting API for lookdev: specs in, Blender materials out.

    import sys; sys.path.insert(0, "addon")
    import lama_layers; lama_layers.register()
    from lama_layers import api
    gold = api.conductor(preset="gold", roughness=0.2)
    coat = api.dielectric(ior=1.5, roughness=0.05)
    mat = api.build_material("coated gold", api.layer(top=coat, base=gold, mode="ROUGH_COATING"))

Spec constructors and JSON loading are bpy-free; ``build_material`` needs bpy
and the registered add-on.
"""

from .core.specs import (  # noqa: F401 - re-exported API
    MODES,
    Bump,
    Conductor,
    Dielectric,
    Diffuse,
    Layer,
    SpecError,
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


def layer(top, base, mode="AUTO", top_mix=1.0, top_thickness=0.0):
    spec = Layer(top=top, base=base, mode=mode.upper(), top_mix=top_mix, top_thickness=top_thickness)
    spec.validate()
    return spec


def build_material(name, spec, outside_ior=1.0):
    """A new material named ``name`` whose Surface is ``spec`` built from Lama nodes.

    ``outside_ior`` evaluates the material as if under a medium of that IOR
    (used by the geometric ground truth, where a base sits inside a glass
    shell). A standalone dielectric also gets its interior absorption on the
    Volume output.
    """
    from .blender import materials

    spec.validate(f"{type(spec).__name__.lower()}")
    return materials.build_material(name, spec, outside_ior=outside_ior)


def add_bump(node_tree, bump_spec, location=(0, 0)):
    """Add ``bump_spec``'s Noise->Bump nodes to ``node_tree``; return the Normal output socket."""
    from .blender import materials

    return materials.add_bump(node_tree, bump_spec, location)
