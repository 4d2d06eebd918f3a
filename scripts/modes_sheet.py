"""The same material in the four layering modes, side by side, on the lookdev stage.

    python scripts/modes_sheet.py [--spec scripts/examples/coated_gold.json] [--out docs/images/modes.png]

The spec must be a layer; its mode is replaced by each of the four in turn.
"""

import argparse
import dataclasses
import os
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [os.path.join(ROOT, "addon"), os.path.join(ROOT, "lab")]

from lama_lab.cli import script_args  # noqa: E402  (bpy-free)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--spec", default=os.path.join(ROOT, "scripts", "examples",
                                                     "rough_purple_coat_over_gold.json"))
    parser.add_argument("--out", default=os.path.join(ROOT, "out", "modes_side_by_side.png"))
    parser.add_argument("--resolution", type=int, default=200)
    parser.add_argument("--samples", type=int, default=64)
    parser.add_argument("--backend", choices=("osl", "svm", "eevee"), default="osl",
                        help="what renders the Lama materials (default: the exact OSL implementation)")
    args = parser.parse_args(script_args(sys.argv, __file__) if argv is None else argv)

    import lama_layers
    from lama_lab import lookdev, render, sheets
    from lama_layers import api
    from lama_layers.core import nodedefs, specs

    try:
        spec = api.load_spec(args.spec)
        if not isinstance(spec, specs.Layer):
            raise specs.SpecError(f"{args.spec}: the spec must be a layer to compare modes")
    except specs.SpecError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    lama_layers.register()
    settings = lookdev.Settings(samples=args.samples, resolution=(args.resolution, args.resolution))
    scene = lookdev.new_scene(settings, backend=args.backend)
    stage = lookdev.build_stage(scene)
    tiles, labels = [], []
    with tempfile.TemporaryDirectory(prefix="lama_modes_") as tmp:  # the renders' EXRs are not outputs
        for item in nodedefs.MODES:
            mode, label = item.id, item.label
            variant = dataclasses.replace(spec, mode=mode)
            stage.set_material(api.build_material(f"modes_{mode}", variant))
            start = time.perf_counter()
            px, _ = render.render_exr(scene, os.path.join(tmp, f"{mode}.exr"))
            print(f"{mode:15s} {time.perf_counter() - start:6.1f} s", flush=True)
            tiles.append(sheets.to_display(px))
            labels.append(label if mode != "AUTO" else "Auto: " + specs.resolve_mode(variant).replace("_", " ").title())
    name = os.path.splitext(os.path.basename(args.spec))[0]
    sheet = sheets.contact_sheet(f"{name}: the four layering modes", [""], labels, [tiles], scale=1)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    sheets.write_png(sheet, args.out)
    print(args.out)
    lama_layers.unregister()
    return 0


if __name__ == "__main__":
    sys.exit(main())
