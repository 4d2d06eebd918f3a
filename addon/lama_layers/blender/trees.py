r"""Builders of the Lama nodes' inner trees: the builder is the source of truth.

Data flow of every Lama node (DESIGN.md, "The Lama protocol")::

    Group Input --(parameters, captured)--> [ Closure zone:            ]
                                            [  situation -> OSL -> bsdf ] --> Combine Bundle (build + metadata) --> Lama
                                                                          \-> Evaluate Closure (air)            --> BSDF

A Lama Layer separates its Top and Base bundles and builds, inside its own
closure zone: base.build(situation under the top) -> [coating weight OSL] ->
top.build(as_top=1, below=that). One tree exists per node kind and per layer
mode (``.lama_<kind>``, ``.lama_layer_<mode>``); nodes share them, so a mode
change swaps the tree and the material holds only the chosen mode's nodes.
"""

import bpy

from ..core import nodespec, oslsource, protocol
from . import osl

TREE_VERSION = 2  # bump when a builder changes the trees it makes (2: layer roughness, refraction floor)

_SOCKET_TYPES = {
    "color": "NodeSocketColor", "COLOR": "NodeSocketColor",
    "float": "NodeSocketFloat", "FLOAT": "NodeSocketFloat",
    "int": "NodeSocketInt",
    "vector": "NodeSocketVector",
    "normal": "NodeSocketVector",
    "BUNDLE": "NodeSocketBundle",
}
_ITEM_TYPES = {"FLOAT": "FLOAT", "RGBA": "RGBA", "VECTOR": "VECTOR", "SHADER": "SHADER", "CLOSURE": "CLOSURE"}


def tree_name(kind, mode=None):
    return f".lama_{kind}" + (f"_{mode.lower()}" if mode else "")


def tree_stamp(kind, mode=None):
    """Identifies the builder and OSL sources a tree was made from."""
    shaders = [nodespec.BASE_NODES[kind][0]] if kind in nodespec.BASE_NODES else []
    if mode in ("ROUGH_COATING", "SMOOTH_COATING"):
        shaders.append("lama_coating")
    return f"v{TREE_VERSION}:{protocol.VERSION}:" + ",".join(oslsource.source_hash(s) for s in shaders)


def get_tree(kind, mode=None):
    """The shared inner tree for a node kind (and layer mode), built or rebuilt when stale.

    A rebuild happens into a fresh tree and replaces the old one only once it
    succeeded, so a failed OSL compile leaves every existing tree intact.
    """
    name = tree_name(kind, mode)
    stamp = tree_stamp(kind, mode)
    tree = bpy.data.node_groups.get(name)
    if tree is not None and tree.get("lama_stamp") == stamp:
        return tree
    fresh = bpy.data.node_groups.new(name + ".building", "ShaderNodeTree")
    try:
        if kind == "layer":
            _build_layer(fresh, mode)
        else:
            _build_base(fresh, kind)
    except Exception:
        bpy.data.node_groups.remove(fresh)
        raise
    fresh["lama_stamp"] = stamp
    fresh["lama_kind"] = kind
    if tree is not None:
        tree.user_remap(fresh)
        bpy.data.node_groups.remove(tree)
    fresh.name = name
    return fresh


# -- small graph helpers --------------------------------------------------------


class _Graph:
    def __init__(self, tree):
        self.tree = tree
        self.nodes = tree.nodes
        self.links = tree.links

    def node(self, idname, x=0, y=0, label=None, **props):
        n = self.nodes.new(idname)
        n.location = (x, y)
        if label:
            n.label = label
        for key, value in props.items():
            setattr(n, key, value)
        return n

    def link(self, src, dst):
        self.links.new(src, dst)

    def math(self, op, a, b=None, x=0, y=0, label=None):
        n = self.node("ShaderNodeMath", x, y, label=label, operation=op)
        for i, v in enumerate((a, b)):
            if v is None:
                continue
            if isinstance(v, (int, float)):
                n.inputs[i].default_value = v
            else:
                self.link(v, n.inputs[i])
        return n.outputs[0]

    def vmath(self, op, a, b, x=0, y=0):
        n = self.node("ShaderNodeVectorMath", x, y, operation=op)
        for i, v in enumerate((a, b)):
            if isinstance(v, (tuple, list)):
                n.inputs[i].default_value = v
            else:
                self.link(v, n.inputs[i])
        return n.outputs[0]


def _interface_socket(tree, name, in_out, socket_type, default=None, lo=None, hi=None, doc="", hide_value=False):
    s = tree.interface.new_socket(name, in_out=in_out, socket_type=socket_type)
    if doc:
        s.description = doc
    if default is not None and hasattr(s, "default_value"):
        if socket_type == "NodeSocketColor":
            s.default_value = (*default[:3], 1.0)
        else:
            s.default_value = default
    if lo is not None and hasattr(s, "min_value"):
        s.min_value = lo
    if hi is not None and hasattr(s, "max_value"):
        s.max_value = hi
    if hide_value:
        s.hide_value = True
    return s


def main_params(shader):
    """The OSL parameters a node shows (page Main), in declaration order."""
    return [p for p in osl.shader_params(shader)
            if not p["is_output"] and p["meta"].get("page") == "Main"]


def _default(p):
    v = p["default"]
    if p["type"] in ("color", "vector", "normal"):
        return tuple(v)[:3] if v is not None else (0.0, 0.0, 0.0)
    return v


def _zone(g, x, y, width=900):
    """A closure zone with the protocol's situation inputs and a bsdf output."""
    cin = g.node("NodeClosureInput", x, y, label="situation")
    cout = g.node("NodeClosureOutput", x + width, y, label="build")
    cin.pair_with_output(cout)
    for f in protocol.BUILD_INPUTS:
        cout.input_items.new(_ITEM_TYPES[f.socket], f.name)
    for f in protocol.BUILD_OUTPUTS:
        cout.output_items.new(_ITEM_TYPES[f.socket], f.name)
    return cin, cout


def _evaluate(g, closure_socket, x, y, label=None):
    """An Evaluate Closure node with the protocol signature; inputs at their defaults."""
    ev = g.node("NodeEvaluateClosure", x, y, label=label)
    for f in protocol.BUILD_INPUTS:
        ev.input_items.new(_ITEM_TYPES[f.socket], f.name)
    for f in protocol.BUILD_OUTPUTS:
        ev.output_items.new(_ITEM_TYPES[f.socket], f.name)
    for f in protocol.BUILD_INPUTS:
        if f.default is not None:
            ev.inputs[f.name].default_value = f.default
    g.link(closure_socket, ev.inputs[0])
    return ev


def _bundle(g, x, y, values):
    """Combine Bundle with every protocol field; ``values`` maps name -> socket or constant."""
    cb = g.node("NodeCombineBundle", x, y, label="Lama bundle")
    for f in protocol.bundle_fields():
        cb.bundle_items.new(_ITEM_TYPES[f.socket], f.name)
    for f in protocol.bundle_fields():
        v = values.get(f.name, f.default)
        if v is None:
            continue
        if isinstance(v, bpy.types.NodeSocket):
            g.link(v, cb.inputs[f.name])
        else:
            cb.inputs[f.name].default_value = v
    return cb


def _separate(g, bundle_socket, x, y, label):
    sb = g.node("NodeSeparateBundle", x, y, label=label)
    for f in protocol.bundle_fields():
        sb.bundle_items.new(_ITEM_TYPES[f.socket], f.name)
    g.link(bundle_socket, sb.inputs[0])
    return sb


def _outputs(tree, extra_volume=False):
    _interface_socket(tree, protocol.OUTPUT_LAMA, "OUTPUT", "NodeSocketBundle",
                      doc="The Lama material: connect to a Lama Layer's Top or Base")
    _interface_socket(tree, protocol.OUTPUT_BSDF, "OUTPUT", "NodeSocketShader",
                      doc="The material as a plain shader in air, for any Blender node")
    if extra_volume:
        _interface_socket(tree, nodespec.DIELECTRIC_VOLUME_OUTPUT, "OUTPUT", "NodeSocketShader",
                          doc="Interior absorption: connect to the Material Output's Volume when used standalone")


# -- base materials ------------------------------------------------------------


def _build_base(tree, kind):
    shader, _idname, _label, is_diffuse = nodespec.BASE_NODES[kind]
    g = _Graph(tree)
    # Interface first: inputs must exist before the tree is assigned (DESIGN.md quirks).
    params = main_params(shader)
    for p in params:
        if p["is_closure"]:
            _interface_socket(tree, p["meta"]["label"], "INPUT", "NodeSocketShader", doc=p["meta"].get("help", ""))
            continue
        _interface_socket(tree, p["meta"]["label"], "INPUT", _SOCKET_TYPES[p["type"]], _default(p),
                          p["meta"].get("min"), p["meta"].get("max"), p["meta"].get("help", ""),
                          hide_value=p["type"] == "normal")
    for _name, label, stype, default, lo, hi, doc in nodespec.EXTRA_INPUTS.get(kind, ()):
        _interface_socket(tree, label, "INPUT", _SOCKET_TYPES[stype], default, lo, hi, doc)
    _outputs(tree, extra_volume=kind == "dielectric")

    gin = g.node("NodeGroupInput", -900, 0)
    gout = g.node("NodeGroupOutput", 1400, 0)
    cin, cout = _zone(g, -300, 0)
    script = osl.script_node(tree, shader, (100, 0))
    for p in params:
        g.link(gin.outputs[p["meta"]["label"]], script.inputs[p["name"]])
    for f in protocol.BUILD_INPUTS:
        if f.name in script.inputs:
            g.link(cin.outputs[f.name], script.inputs[f.name])
    g.link(script.outputs["bsdf"], cout.inputs["bsdf"])

    meta = {"version": float(protocol.VERSION), "is_diffuse": 1.0 if is_diffuse else 0.0}
    if "Normal" in gin.outputs:
        meta["normal"] = gin.outputs["Normal"]
    if "Roughness" in gin.outputs:
        meta["roughness"] = gin.outputs["Roughness"]
    if kind == "diffuse":
        meta["albedo"] = gin.outputs["Color"]
    elif kind == "conductor":
        meta["albedo"] = _conductor_albedo(g, gin, -600, -500)
    elif kind == "dielectric":
        ior = _dielectric_ior(g, gin, -600, -400)
        meta["ior"] = ior
        meta["absorption_color"] = gin.outputs["Absorption Color"]
        meta["absorption_radius"] = gin.outputs["Absorption Radius"]
        f0 = g.math("POWER", g.math("DIVIDE", g.math("SUBTRACT", ior, 1.0, -300, -600),
                                    g.math("ADD", ior, 1.0, -300, -700), -150, -650), 2.0, 0, -650, label="F0")
        mul = g.node("ShaderNodeMix", 150, -650, data_type="RGBA", blend_type="MULTIPLY")
        mul.inputs["Factor"].default_value = 1.0
        g.link(gin.outputs["Reflection Tint"], mul.inputs["A"])
        g.link(f0, mul.inputs["B"])
        meta["albedo"] = mul.outputs["Result"]
        _absorption_volume(g, gin, ior, gout, 900, -900)
    elif kind == "shader":
        meta["ior"] = gin.outputs["IOR"]
    bundle = _bundle(g, 1000, 200, {"build": cout.outputs[0], **meta})
    g.link(bundle.outputs[0], gout.inputs[protocol.OUTPUT_LAMA])
    ev = _evaluate(g, cout.outputs[0], 1000, -200, label="in air")
    g.link(ev.outputs["bsdf"], gout.inputs[protocol.OUTPUT_BSDF])


def _dielectric_ior(g, gin, x, y):
    """IOR whichever Fresnel mode: artistic reflectivity f0 -> (1 + sqrt f0) / (1 - sqrt f0)."""
    s = g.math("SQRT", g.math("MINIMUM", gin.outputs["Reflectivity"], 0.99, x, y), None, x + 150, y)
    artistic = g.math("DIVIDE", g.math("ADD", s, 1.0, x + 300, y), g.math("SUBTRACT", 1.0, s, x + 300, y - 100),
                      x + 450, y)
    pick = g.node("ShaderNodeMix", x + 600, y, data_type="FLOAT", label="Fresnel Mode")
    g.link(gin.outputs["Fresnel Mode"], pick.inputs["Factor"])  # 0 artistic, 1 scientific
    g.link(artistic, pick.inputs["A"])
    g.link(gin.outputs["IOR"], pick.inputs["B"])
    return pick.outputs["Result"]


def _conductor_albedo(g, gin, x, y):
    """Normal-incidence reflectance, tint * ((n-1)^2 + k^2) / ((n+1)^2 + k^2) (Artistic: the reflectivity)."""
    n, k = gin.outputs["IOR"], gin.outputs["Extinction"]
    nm = g.vmath("SUBTRACT", n, (1.0, 1.0, 1.0), x, y)
    np_ = g.vmath("ADD", n, (1.0, 1.0, 1.0), x, y - 150)
    k2 = g.vmath("MULTIPLY", k, k, x, y - 300)
    num = g.vmath("ADD", g.vmath("MULTIPLY", nm, nm, x + 150, y), k2, x + 300, y)
    den = g.vmath("ADD", g.vmath("MULTIPLY", np_, np_, x + 150, y - 150), k2, x + 300, y - 150)
    f0 = g.vmath("DIVIDE", num, den, x + 450, y)
    pick = g.node("ShaderNodeMix", x + 600, y, data_type="RGBA", label="Fresnel Mode")
    g.link(gin.outputs["Fresnel Mode"], pick.inputs["Factor"])  # 0 scientific, 1 artistic
    g.link(f0, pick.inputs["A"])
    g.link(gin.outputs["Reflectivity"], pick.inputs["B"])
    tint = g.node("ShaderNodeMix", x + 750, y, data_type="RGBA", blend_type="MULTIPLY")
    tint.inputs["Factor"].default_value = 1.0
    g.link(pick.outputs["Result"], tint.inputs["A"])
    g.link(gin.outputs["Tint"], tint.inputs["B"])
    return tint.outputs["Result"]


def _absorption_volume(g, gin, ior, gout, x, y):
    """Volume output: sigma_a = -ln(absorptionColor) / absorptionRadius per channel.

    Cycles' Volume Absorption has sigma_a = density * (1 - color); with
    density = 1 the colour is 1 - sigma_a, valid while sigma_a <= 1, so the
    density carries the largest channel and the colour the ratios.
    """
    neg_ln = g.node("ShaderNodeSeparateColor", x - 900, y)
    g.link(gin.outputs["Absorption Color"], neg_ln.inputs[0])
    sig = []
    for i, ch in enumerate("RGB"):
        ln = g.math("LOGARITHM", g.math("MAXIMUM", neg_ln.outputs[i], 1e-6, x - 750, y - 120 * i), 2.718281828459045,
                    x - 600, y - 120 * i)
        sig.append(g.math("DIVIDE", g.math("MULTIPLY", ln, -1.0, x - 450, y - 120 * i),
                          gin.outputs["Absorption Radius"], x - 300, y - 120 * i, label=f"sigma {ch}"))
    dens = g.math("MAXIMUM", g.math("MAXIMUM", sig[0], sig[1], x - 150, y), sig[2], x, y, label="density")
    safe = g.math("MAXIMUM", dens, 1e-9, x, y - 150)
    comb = g.node("ShaderNodeCombineColor", x + 150, y - 300)
    for i in range(3):
        yi = y - 300 - 120 * i
        g.link(g.math("SUBTRACT", 1.0, g.math("DIVIDE", sig[i], safe, x, yi), x + 100, yi), comb.inputs[i])
    vol = g.node("ShaderNodeVolumeAbsorption", x + 300, y)
    g.link(comb.outputs[0], vol.inputs["Color"])
    g.link(dens, vol.inputs["Density"])
    g.link(vol.outputs[0], gout.inputs[nodespec.DIELECTRIC_VOLUME_OUTPUT])


# -- the layer -------------------------------------------------------------------


def _refraction_roughness(g, top_roughness, top_ior, outside_ior, x, y):
    """Roughness a rough top of relative IOR eta gives the base it covers, seen from outside.

    A facet tilted by t deviates a ray crossing it by about (eta - 1) t seen
    from outside (small angles); the ray crosses twice with independent
    facets, so the base's reflection spreads by (eta - 1) sqrt(2) t, where a
    facet reflecting it would spread it by 2 t: the base behaves as if its
    facet slopes were (eta - 1) / sqrt(2) of the top's. alpha scales with
    slope and roughness = sqrt(alpha), hence r_top * sqrt((eta - 1) / sqrt 2),
    capped at Lama's clamp (the top's own roughness) and 0 at eta = 1, where
    a rough top is no interface at all (OpenPBR issue #239).
    """
    eta = g.math("DIVIDE", top_ior, g.math("MAXIMUM", outside_ior, 1e-4, x, y), x + 150, y)
    k = g.math("SQRT", g.math("MAXIMUM", g.math("MULTIPLY", g.math("SUBTRACT", eta, 1.0, x + 300, y),
                                                  0.7071067811865476, x + 450, y), 0.0, x + 600, y), None, x + 750, y)
    return g.math("MULTIPLY", top_roughness, g.math("MINIMUM", k, 1.0, x + 900, y), x + 1050, y)


def _build_layer(tree, mode):
    if mode not in ("FRESNEL_BLEND", "ROUGH_COATING", "SMOOTH_COATING"):
        raise ValueError(f"layer trees are built for a resolved mode, not {mode!r}")
    g = _Graph(tree)
    for _name, label, stype, default, lo, hi, doc in nodespec.LAYER_INPUTS:
        _interface_socket(tree, label, "INPUT", _SOCKET_TYPES[stype], default, lo, hi, doc)
    _outputs(tree)
    gin = g.node("NodeGroupInput", -1600, 0)
    gout = g.node("NodeGroupOutput", 1800, 0)
    top = _separate(g, gin.outputs["Top"], -1300, 300, "top")
    base = _separate(g, gin.outputs["Base"], -1300, -300, "base")
    mix = gin.outputs["Top Mix"]
    cin, cout = _zone(g, -900, 0, width=2000)
    s = {f.name: cin.outputs[f.name] for f in protocol.BUILD_INPUTS}

    # The base's situation. Fresnel Blend evaluates it as if the top were absent.
    base_outside, base_floor = s["outside_ior"], s["roughness_floor"]
    base_view_eta, base_above_normal = s["view_eta"], s["above_normal"]
    if mode != "FRESNEL_BLEND":
        # Relative IOR: the medium above the base is the top (OpenPBR's lerp by coverage).
        base_outside = g.math("ADD", s["outside_ior"],
                              g.math("MULTIPLY", g.math("SUBTRACT", top.outputs["ior"], s["outside_ior"], -700, 500),
                                     mix, -550, 500), -400, 500, label="base outside IOR")
        # Refraction through the top (treated as smooth): the base is seen through
        # eta = top IOR / outside IOR, blended toward 1 by coverage, compounded
        # with the interfaces above; a bumpy top's normal distorts it.
        eta = g.math("DIVIDE", top.outputs["ior"], g.math("MAXIMUM", s["outside_ior"], 1e-4, -850, 200), -700, 200)
        eta_mix = g.math("ADD", 1.0, g.math("MULTIPLY", g.math("SUBTRACT", eta, 1.0, -550, 200), mix, -400, 200),
                         -250, 200)
        base_view_eta = g.math("MULTIPLY", s["view_eta"], eta_mix, -100, 200, label="base view eta")
        base_above_normal = top.outputs["normal"]
    if mode == "ROUGH_COATING":
        # Scattering by a rough top: the base is clamped up to the roughness the
        # top's two refractions give it (see _refraction_roughness), at most the top's own.
        floor = g.math("MULTIPLY", _refraction_roughness(g, top.outputs["roughness"], top.outputs["ior"],
                                                         s["outside_ior"], -900, 450), mix, -550, 350)
        base_floor = g.math("MAXIMUM", s["roughness_floor"], floor, -400, 350, label="base roughness floor")
    ev_base = _evaluate(g, base.outputs["build"], -100, -300, label="base under the top")
    g.link(base_outside, ev_base.inputs["outside_ior"])
    g.link(base_floor, ev_base.inputs["roughness_floor"])
    g.link(base_view_eta, ev_base.inputs["view_eta"])
    g.link(base_above_normal, ev_base.inputs["above_normal"])
    for name in ("as_top", "top_weight", "below"):
        g.link(s[name], ev_base.inputs[name])
    below = ev_base.outputs["bsdf"]

    if mode != "FRESNEL_BLEND":
        coat = osl.script_node(tree, "lama_coating", (250, -300))
        g.link(below, coat.inputs["base"])
        g.link(mix, coat.inputs["top_mix"])
        g.link(top.outputs["ior"], coat.inputs["top_ior"])
        g.link(s["outside_ior"], coat.inputs["outside_ior"])
        g.link(top.outputs["absorption_color"], coat.inputs["absorption_color"])
        g.link(top.outputs["absorption_radius"], coat.inputs["absorption_radius"])
        g.link(gin.outputs["Top Thickness"], coat.inputs["top_thickness"])
        # A diffuse base is fully rough for the light-side estimates.
        rough = g.math("MAXIMUM", g.math("MAXIMUM", base.outputs["roughness"], base_floor, 0, -650),
                       base.outputs["is_diffuse"], 150, -650, label="base roughness")
        g.link(rough, coat.inputs["base_roughness"])
        g.link(base.outputs["albedo"], coat.inputs["base_albedo"])
        below = coat.outputs["below"]

    ev_top = _evaluate(g, top.outputs["build"], 600, 200, label="top, over the base")
    g.link(s["outside_ior"], ev_top.inputs["outside_ior"])
    g.link(s["roughness_floor"], ev_top.inputs["roughness_floor"])
    g.link(s["view_eta"], ev_top.inputs["view_eta"])
    g.link(s["above_normal"], ev_top.inputs["above_normal"])
    ev_top.inputs["as_top"].default_value = 1.0
    g.link(g.math("MULTIPLY", mix, s["top_weight"], 400, 50, label="top weight"), ev_top.inputs["top_weight"])
    g.link(below, ev_top.inputs["below"])
    g.link(ev_top.outputs["bsdf"], cout.inputs["bsdf"])

    # What this layer tells the layer above (see protocol.FIELDS): seen from
    # below, its interior is its base's; seen from above, its surface is its
    # top's, and the light it sends back is as rough as its roughest level (a
    # diffuse at the bottom makes it diffuse light: the layer above must trap
    # it by total internal reflection as it would a bare diffuse).
    rough = g.math("MAXIMUM", g.math("MAXIMUM", top.outputs["roughness"], base.outputs["roughness"], 1100, -800),
                   base.outputs["is_diffuse"], 1250, -800, label="roughness")
    albedo = g.node("ShaderNodeMix", 1300, -600, data_type="RGBA", blend_type="SCREEN", label="albedo")
    g.link(mix, albedo.inputs["Factor"])
    g.link(base.outputs["albedo"], albedo.inputs["A"])
    g.link(top.outputs["albedo"], albedo.inputs["B"])
    bundle = _bundle(g, 1500, 300, {
        "build": cout.outputs[0],
        "version": float(protocol.VERSION),
        "ior": base.outputs["ior"],
        "roughness": rough,
        "absorption_color": base.outputs["absorption_color"],
        "absorption_radius": base.outputs["absorption_radius"],
        "albedo": albedo.outputs["Result"],
        "is_diffuse": top.outputs["is_diffuse"],
        "normal": top.outputs["normal"],
    })
    g.link(bundle.outputs[0], gout.inputs[protocol.OUTPUT_LAMA])
    ev = _evaluate(g, cout.outputs[0], 1500, -200, label="in air")
    g.link(ev.outputs["bsdf"], gout.inputs[protocol.OUTPUT_BSDF])
