"""Speed of each layering mode, measured side by side in one run (ratios, not seconds).

    python scripts/benchmark_modes.py [--samples 32] [--resolution 160] [--repeats 5] [--json out.json]

Renders one coated-gold scene at equal samples with each Lama Layer mode,
a three-level stack, Cycles' Principled BSDF coat (SVM and OSL) and a
hand-written single-mode OSL shader. Variants are interleaved round-robin and
each is timed ``--repeats`` times; the report gives medians and ratios to the
Principled-coat SVM time. The machine is shared and noisy: trust ratios.
"""

import argparse
import json
import os
import statistics
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "addon"))
if "--" in sys.argv:  # blender -b -P scripts/benchmark_modes.py -- ARGS
    sys.argv = [sys.argv[0]] + sys.argv[sys.argv.index("--") + 1:]

import bpy

import lama_layers
from lama_layers import api
from lama_layers.blender import osl, probe
from lama_layers.core import oslsource, specs

GOLD = specs.Conductor(preset="gold", roughness=0.2)
COAT = specs.Dielectric(ior=1.5, roughness=0.1, absorption_color=(0.9, 0.7, 0.9))


def lama(mode):
    return api.build_material(mode, specs.Layer(top=COAT, base=GOLD, mode=mode, top_thickness=0.5))


def stack():
    """Three levels over the same gold: clear coat over a tinted varnish over gold."""
    varnish = specs.Layer(top=specs.Dielectric(ior=1.6, roughness=0.3, absorption_color=(0.9, 0.8, 0.6)),
                          base=GOLD, mode="ROUGH_COATING", top_thickness=0.3)
    return api.build_material("stack", specs.Layer(top=COAT, base=varnish, mode="ROUGH_COATING", top_thickness=0.5))


def principled():
    mat = bpy.data.materials.new("principled coat")
    p = mat.node_tree.nodes["Principled BSDF"]
    p.inputs["Metallic"].default_value = 1.0
    p.inputs["Base Color"].default_value = (0.98, 0.82, 0.39, 1.0)
    p.inputs["Roughness"].default_value = 0.2
    p.inputs["Coat Weight"].default_value = 1.0
    p.inputs["Coat Roughness"].default_value = 0.1
    p.inputs["Coat IOR"].default_value = 1.5
    p.inputs["Coat Tint"].default_value = (0.9, 0.7, 0.9, 1.0)
    return mat


def handwritten():
    mat = bpy.data.materials.new("handwritten")
    tree = mat.node_tree
    tree.nodes.clear()
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    text = bpy.data.texts.new("handwritten_rough_coating.osl")
    text.from_string(oslsource.inlined_source("handwritten_rough_coating", os.path.join(ROOT, "scripts", "bench")))
    node = tree.nodes.new("ShaderNodeScript")
    node.mode = "INTERNAL"
    node.script = text
    if not node.outputs:
        import cycles.osl

        cycles.osl.update_script_node(node, lambda *a: print(*a))
    node.inputs["top_thickness"].default_value = 0.5
    node.inputs["absorption_color"].default_value = (0.9, 0.7, 0.9, 1.0)
    tree.links.new(node.outputs["bsdf"], out.inputs["Surface"])
    return mat


def variants():
    # name -> (material factory, use OSL)
    return {
        "PRINCIPLED_COAT_SVM": (principled, False),
        "PRINCIPLED_COAT_OSL": (principled, True),
        "HANDWRITTEN_ROUGH_COATING": (handwritten, True),
        "FRESNEL_BLEND": (lambda: lama("FRESNEL_BLEND"), True),
        "ROUGH_COATING": (lambda: lama("ROUGH_COATING"), True),
        "SMOOTH_COATING": (lambda: lama("SMOOTH_COATING"), True),
        "AUTO": (lambda: lama("AUTO"), True),
        "THREE_LEVEL_STACK": (stack, True),
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument("--resolution", type=int, default=160)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", help="write the figures here")
    parser.add_argument("--out", default=os.path.join(ROOT, "out", "benchmark"))
    args = parser.parse_args(argv)

    lama_layers.register()
    osl.ensure_text("lama_coating")  # compile once before timing
    scene = bpy.context.scene
    mats = {name: (make(), use_osl) for name, (make, use_osl) in variants().items()}
    times = {name: [] for name in mats}
    for rep in range(args.repeats + 1):  # round 0 warms up (JIT, BVH) and is discarded
        for name, (mat, use_osl) in mats.items():
            probe.build(scene, mat, kind="highlight", resolution=args.resolution, samples=args.samples)
            scene.world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.5
            scene.cycles.shading_system = use_osl
            path = os.path.join(args.out, f"{name}.exr")
            os.makedirs(args.out, exist_ok=True)
            scene.render.filepath = path
            scene.render.image_settings.file_format = "OPEN_EXR"
            start = time.perf_counter()
            bpy.ops.render.render(write_still=True)
            if rep:
                times[name].append(time.perf_counter() - start)
        print(f"round {rep}/{args.repeats} done", flush=True)
    base = statistics.median(times["PRINCIPLED_COAT_SVM"])
    one_level = statistics.median(times["ROUGH_COATING"])
    hand = statistics.median(times["HANDWRITTEN_ROUGH_COATING"])
    rows = []
    print(f"\n{'variant':28s} {'median s':>9s} {'x Principled SVM':>17s}")
    for name, ts in times.items():
        med = statistics.median(ts)
        rows.append({"variant": name, "median_seconds": med, "ratio_principled_svm": med / base,
                     "samples": args.samples, "resolution": args.resolution, "repeats": args.repeats})
        print(f"{name:28s} {med:9.3f} {med / base:17.2f}")
    summary = {"stack_over_one_level": statistics.median(times["THREE_LEVEL_STACK"]) / one_level,
               "rough_coating_over_handwritten": one_level / hand}
    print(f"\nthree-level stack / one-level Rough Coating: {summary['stack_over_one_level']:.2f}")
    print(f"Lama Rough Coating / hand-written single-mode OSL: {summary['rough_coating_over_handwritten']:.2f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": rows, "summary": summary, "machine": os.uname().nodename,
                       "cpus": os.cpu_count(), "blender": bpy.app.version_string}, fh, indent=2)
    lama_layers.unregister()
    return 0


if __name__ == "__main__":
    sys.exit(main())
