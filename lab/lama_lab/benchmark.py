"""Speed of each layering mode, per sample, side by side in one run (``scripts/benchmark_modes.py``).

Every variant renders the same coated-gold scene (the highlight probe: one
sphere, a small area light, a dim world). A variant is timed at N samples and
at 1 sample in the same round and its *per-sample* cost is the difference
divided by N - 1, so scene sync, OSL compile and JIT -- paid once per render
call -- are left out. Variants are interleaved round-robin, round 0 is a
warm-up; the report gives medians over the rounds and ratios to Cycles'
Principled BSDF coat under SVM. The machine is shared and noisy: trust ratios.

Variants: the Principled coat (SVM, OSL); each Lama mode in its exact OSL
implementation (Cycles OSL) and its native one (Cycles SVM); a three-level
stack in both; a coat over a diffuse base in Fresnel Blend and in Smooth Coating (what Auto
chooses between there); Rough Coating and Fresnel Blend over a bumped gold (natively: what a
coating costs over a base with a Normal input, where its escape is taken at the base's mirror
view); and the Lama materials under OSL with their native branch cut out (what the exact branch
alone costs, to measure what carrying the native branch costs OSL).
"""

import statistics
import time

import bpy

from lama_layers import api
from lama_layers.core import specs

from . import probe, render

GOLD = specs.Conductor(preset="gold", roughness=0.2)
BUMPY_GOLD = specs.Conductor(preset="gold", roughness=0.2, bump=specs.Bump(strength=0.4, scale=20.0, distance=0.02))
COAT = specs.Dielectric(ior=1.5, roughness=0.1, absorption_color=(0.9, 0.7, 0.9))
MODES = ("FRESNEL_BLEND", "ROUGH_COATING", "SMOOTH_COATING", "AUTO")


PLASTIC = specs.Diffuse(color=(0.8, 0.2, 0.1))


def lama(mode, base=GOLD):
    return specs.Layer(top=COAT, base=base, mode=mode, top_thickness=0.5)


def stack():
    """Three levels over the same gold: clear coat over a tinted varnish over gold."""
    varnish = specs.Layer(top=specs.Dielectric(ior=1.6, roughness=0.3, absorption_color=(0.9, 0.8, 0.6)),
                          base=GOLD, mode="ROUGH_COATING", top_thickness=0.3)
    return specs.Layer(top=COAT, base=varnish, mode="ROUGH_COATING", top_thickness=0.5)


def principled(name="principled coat"):
    mat = bpy.data.materials.new(name)
    p = mat.node_tree.nodes["Principled BSDF"]
    p.inputs["Metallic"].default_value = 1.0
    p.inputs["Base Color"].default_value = (0.98, 0.82, 0.39, 1.0)
    p.inputs["Roughness"].default_value = 0.2
    p.inputs["Coat Weight"].default_value = 1.0
    p.inputs["Coat Roughness"].default_value = 0.1
    p.inputs["Coat IOR"].default_value = 1.5
    p.inputs["Coat Tint"].default_value = (0.9, 0.7, 0.9, 1.0)
    return mat


def osl_only(mat):
    """``mat`` with every Lama group swapped for a copy whose native branch is cut off (OSL runs alone)."""
    from lama_layers.blender import groups

    copies = {}

    def cut(tree):
        if tree.name in copies:
            return copies[tree.name]
        copy = tree.copy()
        copy.name = tree.name + " (OSL only)"
        copies[tree.name] = copy
        for node in copy.nodes:
            if node.bl_idname == "ShaderNodeMixShader" and node.label == groups.PICK_LABEL:
                for link in list(node.inputs[1].links):
                    copy.links.remove(link)
        return copy

    for node in mat.node_tree.nodes:
        if node.bl_idname == "ShaderNodeGroup" and groups.is_lama_group(node.node_tree):
            node.node_tree = cut(node.node_tree)
    return mat


def variants():
    """name -> (material factory, backend)."""
    out = {"PRINCIPLED_COAT_SVM": (principled, "svm"), "PRINCIPLED_COAT_OSL": (principled, "osl")}
    for mode in MODES:
        out[f"{mode}_OSL"] = (lambda mode=mode: api.build_material(mode, lama(mode)), "osl")
        out[f"{mode}_NATIVE"] = (lambda mode=mode: api.build_material(mode, lama(mode)), "svm")
    out["STACK_OSL"] = (lambda: api.build_material("stack", stack()), "osl")
    out["STACK_NATIVE"] = (lambda: api.build_material("stack", stack()), "svm")
    for mode in ("FRESNEL_BLEND", "SMOOTH_COATING"):  # over a diffuse base: what Auto chooses between
        for suffix, backend in (("OSL", "osl"), ("NATIVE", "svm")):
            out[f"DIFFUSE_BASE_{mode}_{suffix}"] = (lambda mode=mode: api.build_material(mode, lama(mode, PLASTIC)),
                                                    backend)
    for mode in ("FRESNEL_BLEND", "ROUGH_COATING"):  # over a bumped base: a coating's escape at its mirror view
        out[f"BUMPED_BASE_{mode}_NATIVE"] = (lambda mode=mode: api.build_material(mode, lama(mode, BUMPY_GOLD)), "svm")
    for mode in ("FRESNEL_BLEND", "ROUGH_COATING"):
        out[f"{mode}_OSL_ONLY"] = (lambda mode=mode: osl_only(api.build_material(mode, lama(mode))), "osl")
    return out


def run(samples=32, resolution=160, repeats=5, log=print, only=None):
    """Per-sample seconds of every variant: {name: [seconds per sample, one per round]}."""
    scene = bpy.context.scene
    chosen = {k: v for k, v in variants().items() if only is None or k in only}
    mats = {name: (make(), backend) for name, (make, backend) in chosen.items()}
    per_sample = {name: [] for name in mats}

    def timed(mat, backend, spp):
        probe.build(scene, mat, kind="highlight", resolution=resolution, samples=spp, backend=backend, world=0.5)
        scene.render.filepath = "/tmp/lama_benchmark.exr"
        render.set_exr_output(scene)
        start = time.perf_counter()
        bpy.ops.render.render(write_still=False, scene=scene.name)
        return time.perf_counter() - start

    for rep in range(repeats + 1):  # round 0 warms up (JIT, BVH) and is discarded
        for name, (mat, backend) in mats.items():
            full = timed(mat, backend, samples)
            one = timed(mat, backend, 1)
            if rep:
                per_sample[name].append(max(0.0, full - one) / (samples - 1))
        log(f"round {rep}/{repeats} done")
    return per_sample


def summarize(per_sample):
    base = statistics.median(per_sample["PRINCIPLED_COAT_SVM"])
    rows = {name: {"ms_per_sample": 1000.0 * statistics.median(ts),
                   "ratio_principled_svm": statistics.median(ts) / base,
                   "spread": (max(ts) - min(ts)) / statistics.median(ts) if statistics.median(ts) else 0.0}
            for name, ts in per_sample.items()}
    ratios = {}
    for mode in ("FRESNEL_BLEND", "ROUGH_COATING"):
        with_native, alone = per_sample.get(f"{mode}_OSL"), per_sample.get(f"{mode}_OSL_ONLY")
        if with_native and alone:
            ratios[f"{mode}_osl_with_native_over_osl_alone"] = statistics.median(with_native) / statistics.median(alone)
    for suffix in ("OSL", "NATIVE"):
        fb = per_sample.get(f"DIFFUSE_BASE_FRESNEL_BLEND_{suffix}")
        sc = per_sample.get(f"DIFFUSE_BASE_SMOOTH_COATING_{suffix}")
        if fb and sc:
            ratios[f"diffuse_base_coating_over_fresnel_blend_{suffix.lower()}"] = (statistics.median(sc) /
                                                                                  statistics.median(fb))
    names = ("BUMPED_BASE_ROUGH_COATING_NATIVE", "BUMPED_BASE_FRESNEL_BLEND_NATIVE", "ROUGH_COATING_NATIVE",
             "FRESNEL_BLEND_NATIVE")
    if all(n in per_sample for n in names):  # what the mirror view adds where the base has a bump, the bump apart
        rc_b, fb_b, rc, fb = (statistics.median(per_sample[n]) for n in names)
        ratios["bumped_base_coating_extra_over_flat_native"] = (rc_b - fb_b) / (rc - fb)
    if "STACK_OSL" in per_sample and "ROUGH_COATING_OSL" in per_sample:
        ratios["stack_over_one_level_osl"] = (statistics.median(per_sample["STACK_OSL"]) /
                                              statistics.median(per_sample["ROUGH_COATING_OSL"]))
    return rows, ratios
