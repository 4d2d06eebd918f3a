"""Per-sample speed of each layering mode in both implementations, side by side in one run.

    python scripts/benchmark_modes.py [--samples 32] [--resolution 160] [--repeats 5] [--json out.json]

See ``lama_lab.benchmark`` for what is measured and how.
"""

import argparse
import json
import os
import platform
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [os.path.join(ROOT, "addon"), os.path.join(ROOT, "lab")]

# isort: split
import bpy

import lama_layers
from lama_lab import benchmark, cli


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument("--resolution", type=int, default=160)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--only", nargs="+", help="variants to time (default: all)")
    parser.add_argument("--json", help="write the figures here")
    args = parser.parse_args(cli.script_args(sys.argv, __file__) if argv is None else argv)
    if args.samples < 2 or args.repeats < 1:
        parser.error("--samples must be at least 2 and --repeats at least 1")
    lama_layers.register()
    per_sample = benchmark.run(args.samples, args.resolution, args.repeats, only=args.only)
    rows, ratios = benchmark.summarize(per_sample)
    print(f"\n{'variant':32s} {'ms/sample':>10s} {'x Principled SVM':>17s} {'spread':>7s}")
    for name, r in rows.items():
        print(f"{name:32s} {r['ms_per_sample']:10.3f} {r['ratio_principled_svm']:17.3f} {r['spread']:7.1%}")
    for name, v in ratios.items():
        print(f"{name}: {v:.3f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": rows, "ratios": ratios, "samples": args.samples, "resolution": args.resolution,
                       "repeats": args.repeats, "machine": platform.node(), "cpus": os.cpu_count(),
                       "blender": bpy.app.version_string}, fh, indent=2)
    lama_layers.unregister()
    return 0


if __name__ == "__main__":
    sys.exit(main())
