"""What a truth's cache key holds (issue 11): the Blender truth class, the OSL a shader reaches, and only
the nodes a truth renders -- so a formula the truth does not run, a native branch or a group stamp does
not invalidate cached truths, and Blender 5.2 reuses 5.0's."""

import pytest

from lama_lab import comparison as cmp
from lama_lab import comparison_keys as keys

SOURCE = '''
// a header
#ifndef H
#define H
#define TWICE(x) (2.0 * helper(x))
float helper(float x) { return x + 1.0; }   // used through the macro
float unused(float x) { return x * 3.0; }
float used(float x)
{
    return TWICE(x) /* twice */ ;
}
#endif
shader s(float a = 0.5 [[ string help = "a // not a comment" ]], output float b = 0)
{
    b = used(a);
}
'''


@pytest.mark.unit
def test_01_osl_used_source_keeps_what_the_shader_reaches():
    used = keys.osl_used_source(SOURCE)
    assert "unused" not in used and "helper" in used and "TWICE" in used and "shader s" in used
    assert "string help" not in used and "//" not in used and "/*" not in used  # metadata and comments dropped
    # An unused function, a comment, white space or a help text changes nothing ...
    for edit in (SOURCE.replace("x * 3.0", "x * 4.0"), SOURCE.replace("// a header", "// another"),
                 SOURCE.replace("return x + 1.0;", "return   x + 1.0 ;"), SOURCE.replace("not a comment", "text")):
        assert keys.osl_used_source(edit) == used
    # ... what the shader runs does, also through a macro, and a parameter default.
    for edit in (SOURCE.replace("x + 1.0", "x + 2.0"), SOURCE.replace("(2.0 *", "(3.0 *"),
                 SOURCE.replace("a = 0.5", "a = 0.6")):
        assert keys.osl_used_source(edit) != used


@pytest.mark.unit
def test_02_the_addon_shaders_keep_a_fraction_of_their_inlined_source():
    from lama_layers.core import oslsource

    for name in oslsource.SHADERS:
        src = oslsource.inlined_source(name)
        used = keys.osl_used_source(src)
        assert f"shader {name}" in used and 0 < len(used) < len(src) / 3, name
    conductor = keys.osl_used_source(oslsource.inlined_source("lama_conductor"))
    assert "lama_fresnel_conductor" in conductor and "lama_native_glass" not in conductor


@pytest.mark.unit
def test_03_blender_truth_class_is_measured_not_the_version_string():
    # Measured: 5.2.3 renders 5.0.1's truths as another noise realisation of the same image.
    assert keys.blender_truth_class((5, 0, 1)) == keys.blender_truth_class((5, 2, 3)) == "cycles-5.0"
    assert keys.blender_truth_class((5, 2, 0)) == "cycles-5.0"  # a patch release keeps the class
    assert keys.blender_truth_class((5, 1, 0)) == "blender-5.1"  # not measured: its own class
    assert keys.blender_truth_class((6, 0, 0)) == "blender-6.0"


@pytest.mark.unit
def test_04_truth_key_is_canonical():
    a = {"x": 1, "y": [1, 2], "z": (3, 4)}
    assert keys.truth_key(a) == keys.truth_key({"z": [3, 4], "y": [1, 2], "x": 1})
    assert keys.truth_key(a) != keys.truth_key(dict(a, x=2))
    assert len(keys.truth_key(a)) == 24


# -- bpy: the nodes a truth renders ------------------------------------------------------------


def _truth_base(bpy):
    from lama_layers import api

    return api.build_material("base", api.conductor(preset="gold", roughness=0.3), outside_ior=1.5)


def _pick(tree):
    from lama_layers.blender import groups

    return next(n for n in tree.nodes if n.bl_idname == "ShaderNodeMixShader" and n.label == groups.PICK_LABEL)


def _upstream(sock, seen=None):
    seen = set() if seen is None else seen
    for lk in sock.links:
        n = lk.from_node
        if n.name not in seen:
            seen.add(n.name)
            for s in n.inputs:
                _upstream(s, seen)
    return seen


def _edit_function(text, name):
    """``text`` with a statement added to the body of OSL function ``name`` (a change to what it computes)."""
    start = text.index(f" {name}(")
    brace = text.index("{", start)
    return text[:brace + 1] + "\n    float lama_test_edit = 0.0;" + text[brace + 1:]


def _functions(text, reached):
    """Names of the functions in ``text`` that the shader reaches (or does not)."""
    used = keys.osl_used_source(text)
    names = [n for n, kind, body in keys.osl_items(text) if kind == "code" and n and not body.startswith("shader")]
    return [n for n in names if (f" {n} (" in used) == reached]


def _native_only_node(tree):
    """A node of the group's native branch that the OSL branch does not use, with an unlinked float input."""
    pick = _pick(tree)
    native = _upstream(pick.inputs[1])
    osl = _upstream(pick.inputs[2]) | _upstream(pick.inputs[0])
    for name in native - osl:
        node = tree.nodes[name]
        for s in node.inputs:
            if not s.is_linked and s.bl_idname.startswith("NodeSocketFloat") and s.enabled:
                return node, s
    raise AssertionError("no native-only node with a float input")


@pytest.mark.bpy
def test_05_the_native_branch_stamps_and_unused_formulas_are_not_in_the_truth_fingerprint(blender):
    from lama_lab import comparison_cache as cache

    mat = _truth_base(blender)
    group = next(n.node_tree for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeGroup")
    before = cache.material_fingerprint(mat)
    before_native = cache.material_fingerprint(mat, backend="native")
    node, sock = _native_only_node(group)
    sock.default_value += 0.25  # the native branch (SVM, EEVEE) changes
    from lama_layers.blender import groups

    group[groups.STAMP_KEY] = "another stamp"  # the add-on's stamp of every formula changes
    script = next(n for n in group.nodes if n.bl_idname == "ShaderNodeScript").script
    text = script.as_string()
    # Formulas the conductor's shader does not call change (they are in the inlined header).
    unused = _functions(text, reached=False)
    assert len(unused) > 10 and "lama_native_glass" in unused
    edited = text
    for name in unused:
        edited = _edit_function(edited, name)
    script.from_string(edited)
    assert script.as_string() != text
    assert cache.material_fingerprint(mat) == before
    assert cache.material_fingerprint(mat, backend="native") != before_native  # the native one did change


@pytest.mark.bpy
def test_06_what_the_truth_renders_is_in_its_fingerprint(blender):
    from lama_lab import comparison_cache as cache

    mat = _truth_base(blender)
    group_node = next(n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeGroup")
    group = group_node.node_tree
    before = cache.material_fingerprint(mat)
    group_node.inputs["Roughness"].default_value = 0.31
    assert cache.material_fingerprint(mat) != before
    group_node.inputs["Roughness"].default_value = 0.3
    assert cache.material_fingerprint(mat) == before
    script = next(n for n in group.nodes if n.bl_idname == "ShaderNodeScript").script
    text = script.as_string()
    reached = _functions(text, reached=True)
    assert "lama_fresnel_conductor" in reached and "lama_seen_alpha" in reached
    for name in reached:  # each function the shader reaches, directly or not, is in the fingerprint
        script.from_string(_edit_function(text, name))
        assert cache.material_fingerprint(mat) != before, name
    script.from_string(text)
    assert cache.material_fingerprint(mat) == before
    evaluate = next(n for n in mat.node_tree.nodes if n.bl_idname == "NodeEvaluateClosure")
    ior = next(s for s in evaluate.inputs if s.name == "Outside IOR" or "outside" in s.name.lower())
    ior.default_value = 1.6
    assert cache.material_fingerprint(mat) != before  # the situation it is evaluated in


@pytest.mark.bpy
def test_07_scene_fingerprint_holds_settings_that_differ_from_blenders_defaults(blender):
    from lama_lab import comparison_cache as cache

    scene = blender.context.scene
    prop = scene.cycles.bl_rna.properties["samples"]
    scene.cycles.samples = prop.default
    assert "samples" not in cache.rna_fingerprint(scene.cycles)  # a setting at its default: not in the key
    scene.cycles.samples = prop.default + 1
    assert cache.rna_fingerprint(scene.cycles)["samples"] == prop.default + 1
    scene.cycles.samples = prop.default
    assert cache.rna_fingerprint(scene.cycles, non_default=False)["samples"] == prop.default


KEYS_SCRIPT = """
import json, sys
sys.path[:0] = [sys.argv[1] + "/addon", sys.argv[1] + "/lab"]
import lama_layers
lama_layers.register()
from lama_lab import comparison as cmp, comparison_plan as plan, comparison_run as run, comparison_stage as st
stage = st.build_stage()
s = cmp.settings_for("ci")
print("KEYS " + json.dumps({t.name: [k for _, _, k, _ in run.task_keys(stage, t, s)]
                            for t in plan.truth_tasks(s, plan.select_cases(s))}))
"""


def _keys_with(python):
    import json
    import os
    import subprocess

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    proc = subprocess.run([python, "-c", KEYS_SCRIPT, root], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    line = next(line for line in proc.stdout.splitlines() if line.startswith("KEYS "))
    return json.loads(line[5:])


@pytest.mark.bpy
def test_08_blender_5_0_and_5_2_key_every_truth_alike(blender):
    """Before: the key held bpy.app.version_string, so Blender 5.2 re-rendered every truth of 5.0."""
    import os
    import sys

    import bpy

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    other = {(5, 0): ".venv-5.2", (5, 2): ".venv"}.get(tuple(bpy.app.version[:2]))
    python = os.path.join(root, other, "bin", "python") if other else None
    if not python or not os.path.isfile(python):
        pytest.skip(f"no environment of the other Blender here ({other}: make venv BLENDER=5.0|5.2)")
    mine, theirs = _keys_with(sys.executable), _keys_with(python)
    assert len(mine) == 3 * len(cmp.SETS) and mine == theirs


@pytest.mark.bpy
def test_09_every_render_of_the_set_pins_the_sampling_pattern(blender):
    from lama_lab import comparison_run as run
    from lama_lab import comparison_stage as st

    stage = st.build_stage()
    stage.scene.cycles.sampling_pattern = "AUTOMATIC"  # 5.2's default
    run.configure(stage, 4, 0, 8, 16, "native")
    assert stage.scene.cycles.sampling_pattern == cmp.SAMPLING_PATTERN
    from lama_lab import render

    assert render.SAMPLING_PATTERN == cmp.SAMPLING_PATTERN  # the truth key names what renders use
