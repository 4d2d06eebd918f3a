"""The truth cache: what a ground truth's key holds, and the cache that several tasks fill at once.

A truth render is cached as ``<key>.exr`` + ``<key>.json`` under
``comparison_keys.truth_key(truth_description(...))``. The description holds
what changes the truth's pixels and nothing else:

* the truth's layer model (shells, base spec), resolution, samples, seed,
  bounces, the stage constants and ``TRUTH_VERSION``;
* the Blender *truth class* (``comparison_keys.blender_truth_class``: 5.0 and
  5.2 share one, measured), not the version string;
* the scene as configured (:func:`scene_fingerprint`: every Cycles, colour
  management, film, camera and light setting that differs from Blender's
  default -- a setting a newer Blender adds, left at its default, changes
  nothing -- the world's rendered nodes, the visible objects);
* the truth's materials as rendered (:func:`rendered_fingerprint`): only the
  nodes that reach an active output under Cycles with OSL -- a Lama group's
  native branch, which OSL does not render, is left out -- with each node's
  settings and unlinked inputs where they differ from a new node of its type,
  links, nested groups traced through their interface, and each Script node's
  OSL reduced to the code its shader reaches
  (``comparison_keys.osl_used_source``). Names, layout, custom properties
  (the add-on's group stamps) and the native branch's formulas are not in it,
  so changing a formula the truth does not run keeps every cached truth.

The cache writes ``<key>.exr`` then ``<key>.json`` through unique temporary
names and renames (the ``.json`` marks an entry complete), so tasks on several
machines can fill one cache folder at once.
"""

import json
import os
import shutil
import uuid

import bpy

from . import comparison as cmp
from . import comparison_keys as keys

_SKIP_PROPS = {
    "rna_type", "name", "label", "location", "location_absolute", "width", "height", "dimensions", "select",
    "show_options", "show_preview", "show_texture", "hide", "mute", "use_custom_color", "color", "parent",
    "bl_idname", "bl_label", "bl_description", "bl_icon", "bl_static_type", "bl_width_default", "bl_width_min",
    "bl_width_max", "bl_height_default", "bl_height_min", "bl_height_max", "type", "inputs", "outputs",
    "internal_links", "bytecode", "bytecode_hash", "filepath", "warning_propagation", "color_tag", "script",
    "node_tree", "is_active_output", "use_auto_update",
}
# Nodes whose sockets are items an artist or the add-on names (matched by name: bundle items,
# closure signatures, menu items, group interfaces): their socket names are part of what they compute.
_NAMED_SOCKETS = ("Node", "GeometryNodeMenuSwitch", "ShaderNodeGroup")
MAX_GROUP_DEPTH = 32


class FingerprintError(RuntimeError):
    pass


def _plain(v):
    if isinstance(v, float):
        return round(v, 7)
    if isinstance(v, (bool, int, str)) or v is None:
        return v
    if isinstance(v, (set, frozenset)):
        return sorted(v)
    try:
        return [_plain(x) for x in v]
    except TypeError:
        return str(v)


_UNKNOWN = object()


def _rna_default(p):
    if p.type == "ENUM":
        if not p.enum_items:
            return _UNKNOWN  # a dynamic enum: no static default to compare with (reading it warns)
        return sorted(p.default_flag) if p.is_enum_flag else p.default
    if getattr(p, "is_array", False) and p.array_length > 0:
        return _plain(list(p.default_array))
    return _plain(getattr(p, "default", None))


# Deprecated settings that no longer change a render and warn when read (Blender 5.2: Light.use_nodes).
_DEPRECATED = {"use_nodes"}


def rna_fingerprint(struct, non_default=True):
    """Writable plain (bool/int/float/string/enum) RNA properties of ``struct`` as a dict;
    with ``non_default`` only those that differ from the property's default."""
    out = {}
    for p in struct.bl_rna.properties:
        if p.is_readonly or p.type not in ("BOOLEAN", "INT", "FLOAT", "STRING", "ENUM") or p.identifier == "name":
            continue
        if p.identifier in _DEPRECATED and isinstance(struct, bpy.types.Light):
            continue
        v = _plain(getattr(struct, p.identifier))
        if non_default and v == _rna_default(p):
            continue
        out[p.identifier] = v
    return out


class _Defaults:
    """Settings and input values of a new node of each type (in a scratch tree made once)."""

    def __init__(self):
        self.tree = None
        self.by_type = {}

    def of(self, node):
        t = node.bl_idname
        if t not in self.by_type:
            if self.tree is None:
                self.tree = bpy.data.node_groups.new(".lama_fingerprint_defaults", "ShaderNodeTree")
            try:
                fresh = self.tree.nodes.new(t)
            except RuntimeError:
                self.by_type[t] = None
            else:
                self.by_type[t] = (_props(fresh), {s.identifier: _value(s) for s in fresh.inputs})
        return self.by_type[t]

    def close(self):
        if self.tree is not None:
            bpy.data.node_groups.remove(self.tree)
            self.tree = None


def _value(sock):
    return _plain(sock.default_value) if hasattr(sock, "default_value") else None


def _props(node):
    out = {}
    for p in node.bl_rna.properties:
        if p.identifier in _SKIP_PROPS or p.identifier.startswith("active_"):
            continue
        if p.type in ("BOOLEAN", "INT", "FLOAT", "STRING", "ENUM") and not p.is_readonly:
            out[p.identifier] = _plain(getattr(node, p.identifier, None))
    return out


def _script_source(node):
    if node.mode == "INTERNAL":
        text = node.script.as_string() if node.script else ""
    else:
        path = bpy.path.abspath(node.filepath)
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    return keys.osl_used_source(text)


class _Tracer:
    """Walks upstream from the active outputs: what a backend renders (see the module docstring)."""

    def __init__(self, backend="osl"):
        from lama_layers.blender import groups

        self.backend = backend
        self.pick_label = groups.PICK_LABEL
        self.defaults = _Defaults()
        self.trees = []  # [{"tree": tree, "nodes": {name: index}, "entries": [], "links": set(), "sockets": set()}]
        self.by_tree = {}
        self.group_results = {}

    def close(self):
        self.defaults.close()

    def _tree_state(self, tree):
        key = tree.name_full if hasattr(tree, "name_full") else id(tree)
        if key not in self.by_tree:
            self.by_tree[key] = len(self.trees)
            self.trees.append({"tree": tree, "nodes": {}, "entries": [], "links": set(), "sockets": set()})
        return self.trees[self.by_tree[key]]

    def trace_outputs(self, tree):
        """Trace ``tree`` (a material's or world's) from its active output node(s)."""
        state = self._tree_state(tree)
        outputs = [n for n in tree.nodes if n.bl_idname in ("ShaderNodeOutputMaterial", "ShaderNodeOutputWorld")
                   and getattr(n, "is_active_output", True) and not n.mute]
        for n in outputs:
            self._visit(state, n, None, 0)
        return state

    def _entry(self, state, node):
        if node.name in state["nodes"]:
            return state["nodes"][node.name]
        idx = len(state["entries"])
        state["nodes"][node.name] = idx
        entry = {"type": node.bl_idname}
        d = self.defaults.of(node)
        props = _props(node)
        if d is not None:
            props = {k: v for k, v in props.items() if d[0].get(k, object()) != v}
        if props:
            entry["props"] = props
        if node.bl_idname == "ShaderNodeScript":
            entry["osl"] = _script_source(node)
        entry["inputs"] = {}
        state["entries"].append(entry)
        return idx

    def _demand_input(self, state, node, sock, depth):
        """Trace the value arriving at input ``sock``; return interface inputs it needs (group trees)."""
        key = (node.name, "in", sock.identifier)
        if key in state["sockets"]:
            return set()
        state["sockets"].add(key)
        needs = set()
        links = [lk for lk in sock.links if lk.is_valid and not lk.is_muted]
        if not links:
            idx = state["nodes"].get(node.name)
            if idx is not None and hasattr(sock, "default_value"):
                d = self.defaults.of(node)
                v = _value(sock)
                if d is None or node.bl_idname.startswith(_NAMED_SOCKETS) or d[1].get(sock.identifier, object()) != v:
                    state["entries"][idx]["inputs"][self._sock_id(node, sock)] = v
            return needs
        for lk in links:
            src, from_sock = self._resolve_source(lk.from_node, lk.from_socket)
            if src is None:
                continue
            if src.bl_idname == "NodeGroupInput":
                needs.add(from_sock.identifier)
                self._link(state, src, from_sock, node, sock)
                continue
            needs |= self._visit(state, src, from_sock, depth)
            self._link(state, src, from_sock, node, sock)
        return needs

    def _resolve_source(self, node, sock):
        """Skip reroutes and muted nodes (their internal links) upstream of an output socket."""
        seen = 0
        while node.bl_idname == "NodeReroute" or node.mute:
            seen += 1
            if seen > 10000:
                raise FingerprintError("reroute loop")
            if node.bl_idname == "NodeReroute":
                inp = node.inputs[0]
            else:
                inp = next((il.from_socket for il in node.internal_links if il.to_socket == sock), None)
                if inp is None:
                    return None, None
            links = [lk for lk in inp.links if lk.is_valid and not lk.is_muted]
            if not links:
                return None, None  # an unlinked reroute or muted pass-through: the socket's default, no node
            node, sock = links[0].from_node, links[0].from_socket
        return node, sock

    def _sock_id(self, node, sock):
        if node.bl_idname.startswith(_NAMED_SOCKETS):
            return f"{sock.identifier}:{sock.name}:{sock.bl_idname}"
        return sock.identifier

    def _link(self, state, a, sa, b, sb):
        ia = self._entry(state, a) if a.bl_idname != "NodeGroupInput" else -1
        ib = state["nodes"][b.name]
        state["links"].add((ia, self._sock_id(a, sa), ib, self._sock_id(b, sb)))

    def _visit(self, state, node, out_sock, depth):
        """Node ``node`` is needed for output ``out_sock`` (None: all of it); trace its inputs."""
        self._entry(state, node)
        needs = set()
        if node.bl_idname == "ShaderNodeGroup":
            tree = node.node_tree
            if tree is None:
                return needs
            if depth >= MAX_GROUP_DEPTH:
                raise FingerprintError(f"node group {tree.name!r} nests deeper than {MAX_GROUP_DEPTH}")
            outs = [out_sock] if out_sock is not None else list(node.outputs)
            for o in outs:
                inner = self._trace_group(tree, o.identifier, depth + 1)
                state["entries"][state["nodes"][node.name]]["tree"] = self.by_tree[tree.name_full]
                for ident in sorted(inner):
                    sock = next((s for s in node.inputs if s.identifier == ident), None)
                    if sock is not None:
                        needs |= self._demand_input(state, node, sock, depth)
            return needs
        inputs = list(node.inputs)
        if node.bl_idname == "ShaderNodeMixShader" and node.label == self.pick_label:
            # The add-on's pick between the native (1) and the OSL (2) branch: OSL sets the factor to 1,
            # SVM and EEVEE drop the Script node's link and the factor's default 0 applies.
            inputs = [inputs[0], inputs[2]] if self.backend == "osl" else [inputs[1]]
        for sock in inputs:
            if sock.enabled or sock.is_linked:
                needs |= self._demand_input(state, node, sock, depth)
        return needs

    def _trace_group(self, tree, output_ident, depth):
        key = (tree.name_full, output_ident)
        if key in self.group_results:
            return self.group_results[key]
        state = self._tree_state(tree)
        needs = set()
        for n in tree.nodes:
            if n.bl_idname == "NodeGroupOutput" and n.is_active_output:
                self._entry(state, n)
                for sock in n.inputs:
                    if sock.identifier == output_ident:
                        needs |= self._demand_input(state, n, sock, depth)
        self.group_results[key] = needs
        return needs

    def result(self):
        return [{"nodes": s["entries"], "links": sorted(s["links"], key=str)} for s in self.trees]


def rendered_fingerprint(tree, backend="osl"):
    """What ``tree`` (a material's or world's node tree) renders under ``backend``, as JSON-able data."""
    tracer = _Tracer(backend)
    try:
        tracer.trace_outputs(tree)
        return tracer.result()
    finally:
        tracer.close()


def scene_fingerprint(scene):
    """The render-relevant state of the stage as configured *now*: Cycles, colour management, film,
    the world's rendered nodes, lights, camera and visible objects (settings at their default left out)."""
    # matrix_world is only current after a depsgraph update (a render does one): without
    # this, the first key of a run (before any render) would differ from the same key later.
    for layer in scene.view_layers:
        layer.update()
    objs = {}
    for o in scene.objects:
        if o.hide_render:
            continue
        entry = {"type": o.type, "matrix": _plain([list(r) for r in o.matrix_world])}
        if o.type == "LIGHT":
            entry["light"] = rna_fingerprint(o.data)
        elif o.type == "CAMERA":
            entry["camera"] = rna_fingerprint(o.data)
        elif o.type == "MESH":
            entry["mesh"] = [len(o.data.vertices), len(o.data.polygons)]
        objs[o.name] = entry
    r = scene.render
    return {
        "cycles": rna_fingerprint(scene.cycles),
        "view": rna_fingerprint(scene.view_settings),
        "display": scene.display_settings.display_device,
        "film": {"transparent": r.film_transparent, "x": r.resolution_x, "y": r.resolution_y,
                 "percentage": r.resolution_percentage, "filter": round(r.filter_size, 6)},
        "world": rendered_fingerprint(scene.world.node_tree) if scene.world else None,
        "objects": objs,
    }


def material_fingerprint(mat, backend="osl"):
    return {"nodes": rendered_fingerprint(mat.node_tree, backend),
            "cycles": rna_fingerprint(mat.cycles) if hasattr(mat, "cycles") else {}}


def truth_description(stage, case, settings, seed, samples=None):
    """Everything that changes a truth render's pixels (the cache key's input; the module docstring).

    Call with the truth set up and Cycles configured for this render.
    """
    mats = [o.material_slots[0].material for o in [stage.base, *stage.shells] if not o.hide_render]
    return {
        "truth_version": cmp.TRUTH_VERSION,
        "blender": keys.blender_truth_class(bpy.app.version),
        "stage": stage.constants,
        "scene": keys.truth_key(scene_fingerprint(stage.scene)),
        "truth": case.truth().describe(),
        "materials": keys.truth_key([material_fingerprint(m) for m in mats if m is not None]),
        "resolution": settings.resolution,
        "samples": settings.truth_samples if samples is None else samples,
        "seed": seed,
        "bounces": settings.truth_bounces,
    }


class TruthCache:
    """Truth EXRs on disk, ``<key>.exr`` + ``<key>.json`` (description, seconds).

    Looked up in ``write_dir`` first, then in each of ``read_dirs`` (e.g. the
    committed ``blend_files/truth_cache``); new renders go to ``write_dir``.
    Stores are atomic (unique temporary names, then renames; the ``.json``
    last), so several processes can fill one folder at once.
    """

    def __init__(self, write_dir, read_dirs=()):
        self.write_dir = write_dir
        self.read_dirs = [d for d in read_dirs if d and os.path.isdir(d) and d != write_dir]

    def lookup(self, key):
        for d in ([self.write_dir] if self.write_dir else []) + self.read_dirs:
            exr, meta = os.path.join(d, key + ".exr"), os.path.join(d, key + ".json")
            if os.path.isfile(exr) and os.path.isfile(meta):
                try:
                    with open(meta, encoding="utf-8") as fh:
                        return exr, json.load(fh)
                except (OSError, ValueError):
                    continue  # unreadable metadata: not an entry
        return None

    def store(self, key, exr_path, meta):
        if not self.write_dir:
            return exr_path
        os.makedirs(self.write_dir, exist_ok=True)
        tag = uuid.uuid4().hex[:12]
        dst = os.path.join(self.write_dir, key + ".exr")
        tmp_exr = os.path.join(self.write_dir, f".{key}.{tag}.exr.part")
        tmp_json = os.path.join(self.write_dir, f".{key}.{tag}.json.part")
        try:
            shutil.copyfile(exr_path, tmp_exr)
            with open(tmp_json, "w", encoding="utf-8") as fh:
                json.dump(meta, fh, indent=1, default=list)
            os.replace(tmp_exr, dst)
            os.replace(tmp_json, os.path.join(self.write_dir, key + ".json"))  # the .json marks it complete
        finally:
            for p in (tmp_exr, tmp_json):
                if os.path.exists(p):
                    os.remove(p)
        return dst

    def prune(self, keep):
        """Delete entries of ``write_dir`` whose key is not in ``keep``; return the removed keys."""
        removed = []
        if not self.write_dir or not os.path.isdir(self.write_dir):
            return removed
        for name in sorted(os.listdir(self.write_dir)):
            key, ext = os.path.splitext(name)
            if ext in (".exr", ".json") and not name.startswith(".") and key not in keep:
                os.remove(os.path.join(self.write_dir, name))
                if ext == ".json":
                    removed.append(key)
        return removed
