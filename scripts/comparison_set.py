"""Render the Weidlich-Wilkie comparison set against the geometric ground truth.

    blender -b --python-exit-code 1 -P scripts/comparison_set.py -- --out out/comparison
    python scripts/comparison_set.py --out out/comparison            # with the bpy module

Every case of every set is rendered in Fresnel Blend, Rough Coating, Smooth
Coating and Auto, plus the Principled-coat peer and the ground truth (thin
glass shells with absorbing interiors, two seeds, cached). Writes per set a
contact sheet, the single renders (EXR + PNG) and difference images, and
``metrics.json`` + ``report.md`` in ``--out``. Exit status 1 if any render or
comparison failed (the run still goes on to the end).

This script is argument parsing and progress only; the work is in
``lama_layers.blender.comparison`` and ``lama_layers.core.comparison``.
"""

import argparse
import os
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [os.path.join(REPO, "addon"), os.path.join(REPO, "lab")]
try:
    import flip_evaluator  # noqa: F401 - FLIP metric; in the venv, not in Blender's own Python
except ImportError:
    # Under `blender -b`, borrow it from the venv `make render` sets up (appended:
    # Blender's own numpy keeps priority).
    _venv = os.path.join(REPO, ".venv", "lib", f"python{sys.version_info.major}.{sys.version_info.minor}",
                         "site-packages")
    if os.path.isdir(_venv):
        sys.path.append(_venv)

COMMITTED_CACHE = os.path.join(REPO, "blend_files", "truth_cache")
DEFAULT_CACHE = os.path.join(REPO, "build", "truth_cache")
STAGE_BLEND = os.path.join(REPO, "blend_files", "comparison_stage.blend")


def script_argv(argv):
    """Arguments for this script: after ``--`` when run by Blender, else argv[1:]."""
    if "--" in argv:
        return argv[argv.index("--") + 1:]
    if os.path.basename(argv[0]).lower().startswith("blender"):
        return []  # blender -P script.py with no "--": no script arguments
    return argv[1:]


def _list(text):
    return tuple(s.strip() for s in text.split(",") if s.strip())


def parse_args(argv):
    from lama_lab import comparison as cmp

    p = argparse.ArgumentParser(prog="comparison_set.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=os.path.join(REPO, "out", "comparison"),
                   help="output folder (default out/comparison)")
    p.add_argument("--quality", choices=[q for q in cmp.QUALITIES if q != "ci"], default="preview",
                   help="preset of resolution and samples (default preview)")
    p.add_argument("--ci", action="store_true", help="tiny CI run: quality 'ci', one case per set")
    p.add_argument("--samples", type=int, help="samples per mode/peer render (overrides the quality)")
    p.add_argument("--truth-samples", type=int, help="samples per ground-truth seed (overrides the quality)")
    p.add_argument("--resolution", type=int, help="square image size in pixels (overrides the quality)")
    p.add_argument("--sets", type=_list, default=cmp.SETS, help=f"comma-separated, of {','.join(cmp.SETS)}")
    p.add_argument("--modes", type=_list, default=cmp.ALL_MODES,
                   help=f"comma-separated, of {','.join(cmp.ALL_MODES)} (the truth is always rendered)")
    p.add_argument("--truth-only", action="store_true",
                   help="render (or fetch from the cache) only the ground truths, e.g. to fill the committed cache")
    p.add_argument("--cases-per-set", type=int, help="keep only the first N cases of each set")
    p.add_argument("--cache-dir", default=DEFAULT_CACHE,
                   help="where truth renders are cached (default build/truth_cache)")
    p.add_argument("--no-cache", action="store_true", help="neither read nor write cached truths")
    p.add_argument("--no-committed-cache", action="store_true",
                   help="ignore the committed truths in blend_files/truth_cache")
    p.add_argument("--prune-cache", action="store_true",
                   help="after a complete run of every set, delete cached truths in --cache-dir it did not use")
    p.add_argument("--write-stage", action="store_true",
                   help=f"also save the stage to {os.path.relpath(STAGE_BLEND, REPO)}")
    args = p.parse_args(argv)
    args.modes = () if args.truth_only else tuple(m.upper() for m in args.modes)
    if args.prune_cache and (args.no_cache or args.ci or args.cases_per_set or set(args.sets) != set(cmp.SETS)):
        p.error("--prune-cache needs a cache and a run of every case of every set (else it would delete "
                "truths other runs use)")
    quality = "ci" if args.ci else args.quality
    try:
        settings = cmp.settings_for(quality, resolution=args.resolution, samples=args.samples,
                                    truth_samples=args.truth_samples, sets=args.sets, modes=args.modes,
                                    per_set=args.cases_per_set)
    except cmp.SpecError as e:
        p.error(str(e))
    return args, settings


def main(argv):
    import lama_layers

    args, settings = parse_args(script_argv(argv))
    lama_layers.register()
    from lama_lab import comparison_run as comparison

    out = os.path.abspath(args.out)
    cache_dir = None if args.no_cache else os.path.abspath(args.cache_dir)
    read_dirs = () if (args.no_cache or args.no_committed_cache) else (COMMITTED_CACHE,)
    print(f"comparison set -> {out}  ({settings.quality}: {settings.resolution}^2 px, {settings.samples} spp, "
          f"truth {settings.truth_samples} spp x {len(settings.truth_seeds)} seeds; sets {','.join(settings.sets)})",
          flush=True)

    def log(msg):
        print(msg, flush=True)

    stage_blend = STAGE_BLEND if args.write_stage else os.path.join(out, "comparison_stage.blend")
    result = comparison.run(out, settings, cache_dir=cache_dir, read_cache_dirs=read_dirs, log=log,
                            stage_blend=stage_blend)
    print(f"done in {result.seconds / 60:.1f} min: {len(result.records)} renders, {len(result.failures)} failed")
    for name, path in result.sheets.items():
        print(f"  {name}: {path}")
    print(f"  report: {os.path.join(out, 'report.md')}\n  metrics: {os.path.join(out, 'metrics.json')}")
    for f in result.failures:
        print(f"FAILED {f['set']}/{f['case']} {f['mode']}: {f['error']}")
    if args.prune_cache:
        if result.ok:
            keep = {k for r in result.records for k in r.get("cache_keys", ())}
            removed = comparison.TruthCache(cache_dir).prune(keep)
            print(f"pruned {len(removed)} unused cached truth(s) from {cache_dir}")
        else:
            print("not pruning the cache: the run had failures")
    return 0 if result.ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
