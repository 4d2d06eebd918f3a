r"""Builders of the Lama node groups: the builder is the source of truth.

Every Lama node is a plain node group ("Lama Diffuse", "Lama Conductor",
"Lama Dielectric", "Lama Shader", "Lama Layer"): Blender data that renders
the same in a file opened without the add-on. Menus (Mode, Fresnel Mode,
Preset) are Menu sockets driving Menu Switch nodes. Data flow of a material
node (docs/architecture.md)::

    Group Input --(parameters, captured)--> [ closure zone (situation):            ]
      (menus resolved by node math:          [   OSL Script --is_osl--.             ]
       n, k / IOR, albedo)                   [   native BSDF nodes ---Mix Shader--> bsdf ]
                                                   --> Combine Bundle (build_0..7 + metadata) --> Lama
                                                   \-> Evaluate Closure (in air) ---------------> BSDF

The Mix Shader's factor defaults to 0 and is linked from the OSL shader's
``is_osl`` output: Cycles with OSL renders the exact OSL branch, Cycles SVM
and EEVEE drop the unsupported Script node's link and render the native one.

A Lama Layer has DEPTH closure zones (``protocol.DEPTH``); zone k evaluates
its top's and base's ``build_{k+1}``. The Mode menu becomes two numbers
(coating, rough) through a Menu Switch whose Auto item is computed from the
base's ``is_diffuse`` -- Auto is resolved inside the tree. Every formula is
a formula node group (``nodemath``) emitted from ``core.physics.formulas``.
"""

import functools
import hashlib
import os
import re

import bpy

from ..core import nodedefs as nd
from ..core import oslsource, presets, protocol
from ..core.physics import formulas as F
from . import nodemath, osl

PICK_LABEL = "OSL where OSL runs"  # the Mix Shader between a material's native and OSL branches
STAMP_KEY = nodemath.STAMP_KEY  # the same key on a Lama group and a formula group
KIND_KEY = "lama_kind"
# The groups prebuilt by scripts/build_node_groups.py, shipped in the add-on (also an asset library to append):
# appending one whose stamp is current takes a fraction of a second where building it takes seconds.
LIBRARY = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "lama_node_groups.blend")

_INTERFACE = {nd.FLOAT: "NodeSocketFloat", nd.COLOR: "NodeSocketColor", nd.VECTOR: "NodeSocketVector",
              nd.NORMAL: "NodeSocketVector", nd.MENU: "NodeSocketMenu", nd.BUNDLE: "NodeSocketBundle",
              nd.SHADER: "NodeSocketShader"}
_ITEM = {"FLOAT": "FLOAT", "VECTOR": "VECTOR", "SHADER": "SHADER", "CLOSURE": "CLOSURE", "RGBA": "RGBA"}


def group_name(kind):
    return nd.NODES[kind].label


def group_stamp(kind):
    """Identifies the protocol, formulas, builders and OSL a group was made from."""
    h = hashlib.sha1(_builders_digest())
    shader = nd.NODES[kind].shader
    if shader:
        h.update(oslsource.inlined_source(shader).encode())
    return f"p{protocol.VERSION}:n{nodemath.VERSION}:{h.hexdigest()[:12]}"


@functools.cache
def _builders_digest():
    """The formulas' source and the builders' own (this module, nodemath): a builder edit makes every group stale,
    the shipped ones included, with nothing to bump by hand. Fixed for a session, so read once."""
    h = hashlib.sha1()
    for f in sorted(nodemath.REGISTRY.values(), key=lambda f: f.name):
        h.update(f.source.encode())
    for module in (__file__, nodemath.__file__):
        with open(module, "rb") as fh:
            h.update(fh.read().replace(b"\r\n", b"\n"))  # a Windows checkout's line ends are the same builder
    return h.digest()


def is_lama_group(tree):
    return tree is not None and tree.get(KIND_KEY) in nd.NODES


def get_group(kind):
    """The node group of a Lama node kind, built -- or rebuilt when stale -- on demand.

    A rebuild happens into a fresh group that replaces the old one only once it
    succeeded (a failed OSL compile leaves every existing group intact); the
    group nodes using the old one keep their input values.
    """
    name = group_name(kind)
    stamp = group_stamp(kind)
    tree = bpy.data.node_groups.get(name)
    if tree is not None and tree.get(STAMP_KEY) == stamp:
        return tree
    fresh = _shipped(name, stamp)
    if fresh is None:
        fresh = bpy.data.node_groups.new(name + ".building", "ShaderNodeTree")
        try:
            (_build_layer if kind == "layer" else _build_material)(fresh, kind)
        except Exception:
            bpy.data.node_groups.remove(fresh)
            raise
        fresh[STAMP_KEY] = stamp
        fresh[KIND_KEY] = kind
    if tree is not None:
        replace_group(tree, fresh)
    fresh.name = name
    return fresh


def _shipped(name, stamp):
    """The group ``name`` appended from the shipped LIBRARY if the library's copy carries ``stamp``, else None
    (nothing of it kept). What it brings along -- formula groups, OSL texts -- that the file already has the same
    of is merged into the file's; a stale one of the file's is replaced, as a rebuild would."""
    if not os.path.isfile(LIBRARY):
        return None
    had = {"node_groups": {g.name for g in bpy.data.node_groups}, "texts": {t.name for t in bpy.data.texts}}
    try:
        with bpy.data.libraries.load(LIBRARY) as (src, dst):
            if name not in src.node_groups:
                return None
            dst.node_groups = [name]
    except (OSError, RuntimeError):
        return None  # unreadable: build instead
    for lib in list(bpy.data.libraries):  # appending leaves the library's entry behind: the file would list it
        if os.path.normpath(bpy.path.abspath(lib.filepath)) == os.path.normpath(LIBRARY):
            bpy.data.libraries.remove(lib)
    tree = dst.node_groups[0]
    new = {attr: [d for d in getattr(bpy.data, attr) if d.name not in names] for attr, names in had.items()}
    if tree is None or tree.get(STAMP_KEY) != stamp:
        for attr, items in new.items():
            for d in items:
                getattr(bpy.data, attr).remove(d)
        return None
    _merge(bpy.data.node_groups, [g for g in new["node_groups"] if g != tree], lambda g: g.get(nodemath.STAMP_KEY))
    for text in new["texts"]:
        text.use_fake_user = True  # as a text the builder makes
    _merge(bpy.data.texts, new["texts"], lambda t: t.as_string())
    tree.asset_clear()
    tree.use_fake_user = False
    return tree


def _merge(pool, appended, identity):
    """Appended data ``X.001`` where the file has ``X``: the same (by ``identity``) is the file's, a stale ``X``
    gives way to it."""
    for item in appended:
        base = re.sub(r"\.\d{3,}$", "", item.name)
        kept = pool.get(base) if base != item.name else None
        if kept is None:
            continue
        if identity(kept) == identity(item):
            item.user_remap(kept)
            pool.remove(item)
        else:
            nodemath.supersede(pool, kept, item)


def replace_group(old, new):
    """Point every user of ``old`` at ``new`` keeping the group nodes' input values, then remove ``old``."""
    kept = []
    for owner in [*bpy.data.materials, *bpy.data.node_groups]:
        tree = owner.node_tree if isinstance(owner, bpy.types.Material) else owner
        if tree is None:
            continue
        for node in tree.nodes:
            if node.bl_idname == "ShaderNodeGroup" and node.node_tree == old:
                values = {s.name: _copyable(s.default_value) for s in node.inputs
                          if hasattr(s, "default_value") and not s.is_linked}
                kept.append((node, values))
    nodemath.supersede(bpy.data.node_groups, old, new)
    for node, values in kept:
        for sock in node.inputs:
            if sock.name in values and hasattr(sock, "default_value"):
                try:
                    sock.default_value = values[sock.name]
                except (TypeError, ValueError):
                    pass  # a menu item or type that no longer exists: the new default stands


def _copyable(v):
    return tuple(v) if hasattr(v, "__len__") and not isinstance(v, str) else v


# -- building blocks --------------------------------------------------------------------------------------


class Builder:
    """Small helpers over one tree under construction."""

    def __init__(self, tree):
        self.tree = tree
        self.nodes = tree.nodes
        self.links = tree.links

    def node(self, idname, x=0, y=0, label=None, **props):
        n = self.nodes.new(idname)
        n.location = (x, y)
        if label:
            n.label = label
        for k, v in props.items():
            setattr(n, k, v)
        return n

    def link(self, src, dst):
        if src is None:
            return
        if isinstance(src, bpy.types.NodeSocket):
            self.links.new(src, dst)
        else:
            set_default(dst, src)

    def formula(self, f, args, x, y, label=None):
        return nodemath.call_formula(self.tree, f, args, (x, y), label)

    def math(self, op, a, b, x, y):
        n = self.node("ShaderNodeMath", x, y, operation=op)
        self.link(a, n.inputs[0])
        self.link(b, n.inputs[1])
        return n.outputs[0]


def set_default(sock, value):
    dv = sock.default_value
    if hasattr(dv, "__len__") and not isinstance(dv, str):
        v = tuple(value) if hasattr(value, "__len__") else (float(value),) * 3
        sock.default_value = (*v[:3], 1.0) if len(dv) == 4 else v[:len(dv)]
    else:
        sock.default_value = value


def _interface(tree, nodedef):
    """Group sockets from the node definition (inputs in order, pages as panels, then the outputs)."""
    panels = {}
    for inp in nodedef.inputs:
        parent = None
        if inp.page != "Main":
            parent = panels.get(inp.page) or panels.setdefault(inp.page, tree.interface.new_panel(inp.page))
        s = tree.interface.new_socket(inp.label, in_out="INPUT", socket_type=_INTERFACE[inp.type], parent=parent)
        s.description = inp.doc
        if inp.type == nd.NORMAL:
            s.hide_value = True
        elif inp.type in (nd.FLOAT, nd.COLOR, nd.VECTOR):
            set_default(s, inp.default)
            if inp.min is not None and hasattr(s, "min_value"):
                s.min_value, s.max_value = inp.min, inp.max
    for out in nodedef.outputs:
        s = tree.interface.new_socket(out.name, in_out="OUTPUT", socket_type=_INTERFACE[out.type])
        s.description = out.doc
    tree.description = nodedef.doc


def _menu_switch(b, gin, inp, data_type, values, x, y):
    """A Menu Switch on the group's menu input ``inp``; ``values`` maps item id -> socket or constant."""
    ms = b.node("GeometryNodeMenuSwitch", x, y, label=inp.label, data_type=data_type)
    ms.enum_items.clear()
    for item in inp.items:
        e = ms.enum_items.new(item.label)
        e.description = item.doc
        b.link(values[item.id], ms.inputs[item.label])
    b.links.new(gin.outputs[inp.label], ms.inputs["Menu"])
    return ms.outputs[0]


def _set_menu_defaults(tree, nodedef):
    """Menu defaults can be set once the Menu Switch gave the socket its items."""
    tree.interface_update(bpy.context)
    for inp in nodedef.inputs:
        if inp.type == nd.MENU:
            tree.interface.items_tree[inp.label].default_value = inp.item(inp.default).label


def _zone(b, x, y, width):
    """A closure zone with the protocol's situation inputs and a bsdf output."""
    cin = b.node("NodeClosureInput", x, y, label="situation")
    cout = b.node("NodeClosureOutput", x + width, y, label="build")
    cin.pair_with_output(cout)
    for f in protocol.BUILD_INPUTS:
        cout.input_items.new(_ITEM[f.socket], f.name)
    for f in protocol.BUILD_OUTPUTS:
        cout.output_items.new(_ITEM[f.socket], f.name)
    return cin, cout


def evaluate(b, closure_socket, x, y, situation=None, label=None):
    """An Evaluate Closure node with the protocol signature; ``situation`` maps input name -> socket/value
    (the rest keep the protocol's defaults)."""
    ev = b.node("NodeEvaluateClosure", x, y, label=label)
    for f in protocol.BUILD_INPUTS:
        ev.input_items.new(_ITEM[f.socket], f.name)
    for f in protocol.BUILD_OUTPUTS:
        ev.output_items.new(_ITEM[f.socket], f.name)
    situation = situation or {}
    unknown = set(situation) - {f.name for f in protocol.BUILD_INPUTS}
    if unknown:
        raise KeyError(f"not situation fields of the protocol: {sorted(unknown)}")
    for f in protocol.BUILD_INPUTS:
        if f.name in situation:
            b.link(situation[f.name], ev.inputs[f.name])
        elif f.default is not None:
            set_default(ev.inputs[f.name], f.default)
    b.links.new(closure_socket, ev.inputs[0])
    return ev.outputs["bsdf"]


def _bundle(b, x, y, values):
    """Combine Bundle with every protocol field; ``values`` maps name -> socket or constant."""
    unknown = set(values) - {f.name for f in protocol.bundle_fields()}
    if unknown:
        raise KeyError(f"not bundle fields of the protocol: {sorted(unknown)}")
    cb = b.node("NodeCombineBundle", x, y, label="Lama bundle")
    for f in protocol.bundle_fields():
        cb.bundle_items.new(_ITEM[f.socket], f.name)
    for f in protocol.bundle_fields():
        v = values.get(f.name, f.default)
        if v is not None:
            b.link(v, cb.inputs[f.name])
    return cb.outputs[0]


def separate(b, bundle_socket, x, y, label):
    sb = b.node("NodeSeparateBundle", x, y, label=label)
    for f in protocol.bundle_fields():
        sb.bundle_items.new(_ITEM[f.socket], f.name)
    b.links.new(bundle_socket, sb.inputs[0])
    return sb


def _mix_shader(b, fac, a, bb, x, y, label=None):
    """(1 - fac) a + fac bb; an unlinked shader input is 'no closure'."""
    m = b.node("ShaderNodeMixShader", x, y, label=label)
    b.link(fac, m.inputs[0])
    if a is not None:
        b.links.new(a, m.inputs[1])
    if bb is not None:
        b.links.new(bb, m.inputs[2])
    return m.outputs[0]


def _outputs(b, gout, zone_out, meta, x, y):
    """Combine the bundle (every build_k is the one zone) and evaluate it in air for the BSDF output."""
    values = {protocol.build_name(k): zone_out for k in range(protocol.DEPTH)}
    values.update(meta)
    bundle = _bundle(b, x, y, values)
    b.links.new(bundle, gout.inputs[protocol.OUTPUT_LAMA])
    b.links.new(evaluate(b, zone_out, x, y - 500, label="in air"), gout.inputs[protocol.OUTPUT_BSDF])


def view(b, cin, x, y):
    """(geometric normal, incoming) of the shading point, from a Geometry node inside a zone."""
    geo = b.node("ShaderNodeNewGeometry", x, y)
    return geo.outputs["Normal"], geo.outputs["Incoming"]


def fresnel_view(b, eta, normal, x, y):
    """Blender's Fresnel node: F(view cosine, eta) in one node, where ``fresnel_dielectric`` is twenty
    (the same formula, Walter et al. 2007; tests/test_engines.py ties them)."""
    fr = b.node("ShaderNodeFresnel", x, y)
    b.link(eta, fr.inputs["IOR"])
    if normal is not None:
        b.link(normal, fr.inputs["Normal"])
    return fr.outputs[0]


def cos_view(b, normal, incoming, x, y):
    d = b.node("ShaderNodeVectorMath", x, y, operation="DOT_PRODUCT")
    b.link(normal, d.inputs[0])
    b.link(incoming, d.inputs[1])
    return b.math("ABSOLUTE", d.outputs["Value"], None, x + 160, y)


# -- material nodes ---------------------------------------------------------------------------------------


def _build_material(tree, kind):
    nodedef = nd.NODES[kind]
    b = Builder(tree)
    _interface(tree, nodedef)  # before anything links to the group input (docs/architecture.md, quirks)
    gin = b.node("NodeGroupInput", -1800, 0)
    gout = b.node("NodeGroupOutput", 2200, 0)
    inp = {i.key: gin.outputs[i.label] for i in nodedef.inputs}
    params, meta = _resolve_parameters(b, gin, nodedef, inp)
    cin, cout = _zone(b, -300, 0, 1900)
    s = {f.name: cin.outputs[f.name] for f in protocol.BUILD_INPUTS}

    # exact: the OSL shader
    script = osl.script_node(tree, nodedef.shader, (100, 400))
    for name, value in params.items():
        if name in script.inputs:
            b.link(value, script.inputs[name])
    for f in protocol.BUILD_INPUTS:
        sock = script.inputs.get(f.name)
        if sock is None:
            raise RuntimeError(f"{nodedef.shader}.osl lacks the situation parameter {f.name!r} (lama_situation.h)")
        b.links.new(s[f.name], sock)
    # native: Blender's own BSDF nodes
    native = _NATIVE[kind](b, s, params, 100, -300)
    pick = _mix_shader(b, 0.0, native, script.outputs["bsdf"], 1300, 0, label=PICK_LABEL)
    b.links.new(script.outputs["is_osl"], pick.node.inputs[0])
    b.links.new(pick, cout.inputs["bsdf"])
    _outputs(b, gout, cout.outputs[0], meta, 1800, 300)
    if kind == "dielectric":
        color, density = b.formula(F.absorption_volume, [inp["absorption_color"], inp["absorption_radius"]],
                                   1800, -700)
        vol = b.node("ShaderNodeVolumeAbsorption", 2000, -700)
        b.link(color, vol.inputs["Color"])
        b.link(density, vol.inputs["Density"])
        b.links.new(vol.outputs[0], gout.inputs["Volume"])
    _set_menu_defaults(tree, nodedef)


def _resolve_parameters(b, gin, nodedef, inp):
    """(parameters of the OSL shader by name, bundle metadata): menus resolved by node math."""
    kind = nodedef.kind
    x, y = -1500, -900
    normal = inp.get("normal")
    meta = {"version": float(protocol.VERSION), "is_diffuse": 1.0 if nodedef.is_diffuse else 0.0}
    if normal is not None:
        meta["normal"] = normal
    if "roughness" in inp:
        meta["roughness"] = inp["roughness"]
    if kind == "diffuse":
        meta["albedo"] = inp["color"]
        return {"color_": inp["color"], "roughness": inp["roughness"], "Normal": normal}, meta
    if kind == "conductor":
        mode = _menu_switch(b, gin, nodedef.input("fresnel_mode"), "FLOAT", {"scientific": 0.0, "artistic": 1.0}, x, y)
        preset_values = {"custom": _nk_bundle(b, inp["ior"], inp["extinction"], x - 300, y - 300)}
        for i, name in enumerate(presets.CONDUCTORS):
            preset_values[name] = _nk_bundle(b, *presets.CONDUCTORS[name], x - 300, y - 500 - 200 * i)
        preset = _menu_switch(b, gin, nodedef.input("preset"), "BUNDLE", preset_values, x, y - 300)
        sep = b.node("NodeSeparateBundle", x + 200, y - 300, label="n, k")
        sep.bundle_items.new("VECTOR", "n")
        sep.bundle_items.new("VECTOR", "k")
        b.links.new(preset, sep.inputs[0])
        n, k = b.formula(F.conductor_ior, [mode, sep.outputs["n"], sep.outputs["k"], inp["reflectivity"],
                                           inp["edge_color"]], x + 400, y)
        meta.update(albedo=b.formula(F.conductor_albedo, [n, k, inp["tint"]], x + 700, y - 300), conductor_n=n,
                    conductor_k=k)
        return {"tint": inp["tint"], "n": n, "k": k, "roughness": inp["roughness"], "Normal": normal}, meta
    if kind == "dielectric":
        mode = _menu_switch(b, gin, nodedef.input("fresnel_mode"), "FLOAT", {"scientific": 0.0, "artistic": 1.0}, x, y)
        ior = b.formula(F.dielectric_ior, [mode, inp["ior"], inp["reflectivity"]], x + 400, y)
        meta.update(ior=ior, absorption_color=inp["absorption_color"], absorption_radius=inp["absorption_radius"],
                    albedo=b.formula(F.dielectric_albedo, [ior, inp["reflection_tint"]], x + 700, y - 300))
        return {"reflection_tint": inp["reflection_tint"], "transmission_tint": inp["transmission_tint"],
                "ior": ior, "roughness": inp["roughness"], "Normal": normal}, meta
    if kind == "shader":
        meta.update(ior=inp["ior"], is_diffuse=inp["diffuse"])
        return {"shader_": inp["shader"], "Normal": normal}, meta
    raise ValueError(kind)


def _nk_bundle(b, n, k, x, y):
    cb = b.node("NodeCombineBundle", x, y)
    cb.bundle_items.new("VECTOR", "n")
    cb.bundle_items.new("VECTOR", "k")
    b.link(n, cb.inputs["n"])
    b.link(k, cb.inputs["k"])
    return cb.outputs[0]


# -- native implementations (Cycles SVM, every GPU, EEVEE) -----------------------------------------------
# Each returns the material's shader in situation ``s`` from Blender's own BSDF nodes. What they
# cannot do exactly is listed in docs/engines.md.


def _seen_normal(b, s, params, x, y):
    ng, incoming = view(b, None, x, y)
    n = b.formula(F.shading_normal, [params.get("Normal"), ng], x + 200, y)
    nb = b.formula(F.seen_normal, [n, ng, s["view_eta"], s["above_normal"]], x + 400, y)
    return nb, incoming


def _as_top(b, s, lobe_fac, lobe, x, y):
    """As a top: (1 - fac) below + fac lobe, with fac = top_weight x the lobe's albedo; else the lobe."""
    top = _mix_shader(b, lobe_fac, s["below"], lobe, x, y, label="over below")
    return _mix_shader(b, s["as_top"], lobe, top, x + 200, y, label="as top?")


def _native_diffuse(b, s, params, x, y):
    nb, _ = _seen_normal(b, s, params, x, y)
    r = b.math("MAXIMUM", params["roughness"], s["roughness_floor"], x + 400, y - 200)
    sigma = b.math("MULTIPLY", b.math("MULTIPLY", r, r, x + 550, y - 200), 0.5, x + 700, y - 200)
    d = b.node("ShaderNodeBsdfDiffuse", x + 900, y)
    col = b.node("ShaderNodeVectorMath", x + 700, y - 50, operation="MULTIPLY")
    b.link(params["color_"], col.inputs[0])
    b.link(s["coat_tint"], col.inputs[1])
    b.links.new(col.outputs[0], d.inputs["Color"])
    b.link(sigma, d.inputs["Roughness"])
    b.link(nb, d.inputs["Normal"])
    return _as_top(b, s, s["top_weight"], d.outputs[0], x + 1100, y)


def _native_conductor(b, s, params, x, y):
    nb, incoming = _seen_normal(b, s, params, x, y)
    n, k = b.formula(F.conductor_under, [params["n"], params["k"], s["outside_ior"]], x, y - 300)
    a = b.formula(F.seen_alpha, [params["roughness"], s["roughness_floor"], s["view_eta"]], x, y - 500)
    r = b.math("SQRT", a, None, x + 200, y - 500)
    cos_o = cos_view(b, nb, incoming, x + 600, y - 150)
    # Uncoated and untinted: Cycles' own conductor closure, as the OSL branch.
    exact = b.node("ShaderNodeBsdfMetallic", x + 900, y, distribution="MULTI_GGX", fresnel_type="PHYSICAL_CONDUCTOR")
    b.link(n, exact.inputs["IOR"])
    b.link(k, exact.inputs["Extinction"])
    b.link(r, exact.inputs["Roughness"])
    b.link(nb, exact.inputs["Normal"])
    # Under a coat (or tinted): a glossy lobe coloured by the Fresnel at the refracted angle.
    color, approximate = b.formula(F.native_conductor, [cos_o, s["view_eta"], n, k, params["tint"], s["coat_tint"],
                                                        s["coated"]], x + 600, y - 350)
    # ... whose light trapped by the coat widens it (one lobe for both: formulas.native_seen_alpha)
    albedo = b.formula(F.conductor_albedo, [n, k, (1.0, 1.0, 1.0)], x + 200, y - 950)
    wide_alpha = b.formula(F.native_seen_alpha, [a, s["trapped_share"]], x + 600, y - 600)
    wide = b.math("SQRT", wide_alpha, None, x + 750, y - 600)
    # ... and keeps the metal's own energy (multi-GGX takes the colour as the lobe's Fresnel: formulas.lobe_energy)
    own = b.formula(F.alpha, [params["roughness"]], x + 400, y - 1100)
    energy = b.formula(F.lobe_energy, [albedo, own, color, wide_alpha], x + 750, y - 1000)
    colored = b.node("ShaderNodeVectorMath", x + 850, y - 450, operation="MULTIPLY", label="lobe energy")
    b.links.new(color, colored.inputs[0])
    b.links.new(energy, colored.inputs[1])
    glossy = b.node("ShaderNodeBsdfAnisotropic", x + 900, y - 300, distribution="MULTI_GGX")
    b.links.new(colored.outputs[0], glossy.inputs["Color"])
    b.link(wide, glossy.inputs["Roughness"])
    b.link(nb, glossy.inputs["Normal"])
    lobe = _mix_shader(b, approximate, exact.outputs[0], glossy.outputs[0], x + 1100, y - 150)
    return _as_top(b, s, s["top_weight"], lobe, x + 1300, y)


def _native_dielectric(b, s, params, x, y):
    nb, incoming = _seen_normal(b, s, params, x, y)
    a = b.formula(F.seen_alpha, [params["roughness"], s["roughness_floor"], s["view_eta"]], x, y - 500)
    r = b.math("SQRT", a, None, x + 200, y - 500)
    # as a top: a glossy reflection mixed over below by its albedo
    eta = b.formula(F.relative_ior, [params["ior"], s["outside_ior"]], x + 200, y - 400)
    cos_o = cos_view(b, nb, incoming, x + 400, y - 400)
    top_color, top_fac = b.formula(F.native_dielectric_top,
                                   [cos_o, eta, params["roughness"], params["reflection_tint"], s["coat_tint"],
                                    s["top_weight"]], x + 600, y - 400)
    glossy = b.node("ShaderNodeBsdfAnisotropic", x + 900, y - 300, distribution="MULTI_GGX")
    b.link(top_color, glossy.inputs["Color"])
    b.link(r, glossy.inputs["Roughness"])
    b.link(nb, glossy.inputs["Normal"])
    top = _mix_shader(b, top_fac, s["below"], glossy.outputs[0], x + 1100, y - 300, label="over below")
    # standalone (or a base): a glass
    color, eta = b.formula(F.native_glass, [params["ior"], s["outside_ior"], s["view_eta"],
                                            params["transmission_tint"], s["coat_tint"]], x + 600, y + 200)
    glass = b.node("ShaderNodeBsdfGlass", x + 900, y + 300, distribution="MULTI_GGX")
    b.link(color, glass.inputs["Color"])
    b.link(eta, glass.inputs["IOR"])
    b.link(r, glass.inputs["Roughness"])
    b.link(nb, glass.inputs["Normal"])
    return _mix_shader(b, s["as_top"], glass.outputs[0], top, x + 1300, y, label="as top?")


def _native_shader(b, s, params, x, y):
    # An opaque closure takes only a grey weight: the coats' colour is lost (docs/engines.md).
    grey = b.formula(F.mean_channel, [s["coat_tint"]], x, y - 200)
    scaled = _mix_shader(b, grey, None, params["shader_"], x + 200, y)
    return _as_top(b, s, s["top_weight"], scaled, x + 400, y)


_NATIVE = {"diffuse": _native_diffuse, "conductor": _native_conductor, "dielectric": _native_dielectric,
           "shader": _native_shader}


# -- the layer ------------------------------------------------------------------------------------------


def _build_layer(tree, kind="layer"):
    nodedef = nd.LAYER
    b = Builder(tree)
    _interface(tree, nodedef)
    gin = b.node("NodeGroupInput", -2200, 0)
    gout = b.node("NodeGroupOutput", 2400, 0)
    top = separate(b, gin.outputs["Top"], -1900, 600, "top")
    base = separate(b, gin.outputs["Base"], -1900, -600, "base")
    mix, thickness = gin.outputs["Top Mix"], gin.outputs["Top Thickness"]
    # The mode as two numbers (nodedefs.MODE_FLAGS): coating (Rough/Smooth Coating) and rough (Rough
    # Coating). Auto is Lama's rule (nodedefs.auto_mode), computed from the base's metadata: constant once
    # the material is compiled, so Blender keeps only the chosen mode's nodes.
    auto = b.node("ShaderNodeCombineXYZ", -1700, 200, label="Auto")
    diffuse_flags, specular_flags = nd.MODE_FLAGS[nd.auto_mode(True)], nd.MODE_FLAGS[nd.auto_mode(False)]
    for i in range(2):
        flag = b.formula(F.lerp, [specular_flags[i], diffuse_flags[i], base.outputs["is_diffuse"]],
                         -1850, 200 - 100 * i)
        b.link(flag, auto.inputs[i])
    flag_values = {mode_id: (*flags, 0.0) for mode_id, flags in nd.MODE_FLAGS.items()}
    mode = _menu_switch(b, gin, nodedef.input("mode"), "VECTOR", {"AUTO": auto.outputs[0], **flag_values}, -1500, 200)
    flags = b.node("ShaderNodeSeparateXYZ", -1300, 200, label="coating, rough")
    b.links.new(mode, flags.inputs[0])
    coating, rough = flags.outputs[0], flags.outputs[1]

    # the albedo the top sees its base with (a conductor's made relative to the top)
    albedo, trapped_albedo = b.formula(F.albedo_under, [base.outputs["albedo"], base.outputs["conductor_n"],
                                                        base.outputs["conductor_k"], base.outputs["surface_ior"],
                                                        base.outputs["ior"], top.outputs["ior"]], -1300, -200)
    builds = {}
    for depth in range(protocol.DEPTH):
        y = -1400 * depth
        cin, cout = _zone(b, -1000, y, 2600)
        s = {f.name: cin.outputs[f.name] for f in protocol.BUILD_INPUTS}
        child = protocol.build_name(min(depth + 1, protocol.DEPTH - 1))
        ior, floor, view_eta, above, coated, scatter = b.formula(
            F.base_situation, [coating, rough, mix, s["outside_ior"], s["roughness_floor"], s["view_eta"],
                               s["above_normal"], s["coated"], top.outputs["ior"], top.outputs["roughness"],
                               top.outputs["normal"], top.outputs["absorption_color"],
                               top.outputs["absorption_radius"], thickness, s["scatter_floor"]], -700, y + 200,
            label="base situation")
        ng, incoming = view(b, cin, -900, y - 300)
        cos_o = cos_view(b, ng, incoming, -700, y - 300)
        eta = b.formula(F.coat_eta, [top.outputs["ior"], s["outside_ior"]], -900, y - 500)
        fresnel = fresnel_view(b, eta, None, -700, y - 500)
        cos_m, fresnel_m = b.formula(F.mirror_view, [cos_o, fresnel, incoming, ng, base.outputs["normal"], eta],
                                     -550, y - 650, label="mirror view")
        weight, share, beyond = b.formula(F.base_weight, [
            cos_o, fresnel, cos_m, fresnel_m, coating, mix, top.outputs["ior"], s["outside_ior"],
            top.outputs["absorption_color"], top.outputs["absorption_radius"], thickness, base.outputs["roughness"],
            scatter, base.outputs["is_diffuse"], albedo, trapped_albedo, top.outputs["roughness"]], -400, y - 300,
            label="base weight")
        transmittance = b.formula(F.below_transmittance, [
            s["coat_transmittance"], coating, mix, top.outputs["absorption_color"], top.outputs["absorption_radius"],
            thickness], -400, y - 100, label="transmittance below")
        tint = b.node("ShaderNodeVectorMath", -150, y - 300, operation="MULTIPLY", label="base tint")
        b.links.new(s["coat_tint"], tint.inputs[0])
        b.links.new(weight, tint.inputs[1])
        below = evaluate(b, base.outputs[child], 200, y, {
            "outside_ior": ior, "roughness_floor": floor, "scatter_floor": scatter, "view_eta": view_eta,
            "above_normal": above, "coated": coated, "coat_tint": tint.outputs[0], "trapped_share": share,
            "beyond_tint": beyond, "coat_transmittance": transmittance, "as_top": s["as_top"],
            "top_weight": s["top_weight"], "below": s["below"]}, label="base under the top")
        top_weight = b.math("MULTIPLY", mix, s["top_weight"], 400, y + 300)
        result = evaluate(b, top.outputs[child], 800, y + 200, {
            "outside_ior": s["outside_ior"], "roughness_floor": s["roughness_floor"],
            "scatter_floor": s["scatter_floor"], "view_eta": s["view_eta"],
            "above_normal": s["above_normal"], "coated": s["coated"], "coat_tint": s["coat_tint"],
            "trapped_share": s["trapped_share"], "beyond_tint": s["beyond_tint"],
            "coat_transmittance": s["coat_transmittance"], "as_top": 1.0,
            "top_weight": top_weight, "below": below}, label="top, over the base")
        b.links.new(result, cout.inputs["bsdf"])
        builds[protocol.build_name(depth)] = cout.outputs[0]

    # What this layer tells the layer above (protocol.FIELDS): seen from below its interior is its
    # base's; seen from above its surface is its top's.
    meta = {
        **builds,
        "version": float(protocol.VERSION),
        "ior": base.outputs["ior"],
        "roughness": b.formula(F.layer_roughness, [top.outputs["roughness"], base.outputs["roughness"],
                                                   base.outputs["is_diffuse"]], 1800, 800),
        "absorption_color": base.outputs["absorption_color"],
        "absorption_radius": base.outputs["absorption_radius"],
        "albedo": b.formula(F.layer_albedo, [mix, top.outputs["ior"], top.outputs["albedo"], base.outputs["albedo"],
                                             albedo, top.outputs["absorption_color"], top.outputs["absorption_radius"],
                                             thickness], 1800, 600),
        "surface_ior": b.formula(F.lerp, [base.outputs["surface_ior"], top.outputs["ior"], mix], 1800, 500),
        "is_diffuse": top.outputs["is_diffuse"],
        "normal": top.outputs["normal"],
    }
    bundle = _bundle(b, 2100, 400, meta)
    b.links.new(bundle, gout.inputs[protocol.OUTPUT_LAMA])
    b.links.new(evaluate(b, builds[protocol.build_name(0)], 2100, -200, label="in air"),
                gout.inputs[protocol.OUTPUT_BSDF])
    _set_menu_defaults(tree, nodedef)
