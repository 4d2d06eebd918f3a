"""Render the Weidlich-Wilkie comparison set against the geometric ground truth.

    python scripts/comparison_set.py --out out/comparison            # with the bpy module
    blender -b --python-exit-code 1 -P scripts/comparison_set.py -- --out out/comparison

Every case of every set is rendered in Fresnel Blend, Rough Coating, Smooth
Coating and Auto, plus the Principled-coat peer, on every backend asked for
(``--backend``: Cycles OSL = the exact implementation, Cycles SVM = the native
one as GPUs render it, EEVEE), next to the ground truth (thin glass shells with
absorbing interiors, Cycles OSL, two seeds, cached). Each mode is also rendered
at fewer samples, and the truth at increasing samples, for the speed/accuracy
plot. Writes per set a contact sheet, the single renders (EXR + PNG) and
difference images, and ``metrics.json``, ``report.md`` and ``trade.png`` in
``--out``.

On a farm the run is three steps (``--step truth|modes|merge``; ``--chunk I/N``
picks one task's share, ``--only`` cases): ``farm/comparison.yaml`` is the Open
Job Description template. Exit status: 0 done, 1 a render or comparison failed
(the run still goes on to the end), 2 bad arguments (one line on stderr).

This script is argument parsing and progress only; the work is in
``lama_lab.comparison_run`` and the modules it names.
"""

import argparse
import dataclasses
import os
import signal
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

from lama_lab import cli  # noqa: E402  (bpy-free)

COMMITTED_CACHE = os.path.join(REPO, "blend_files", "truth_cache")
DEFAULT_CACHE = os.path.join(REPO, "build", "truth_cache")
STAGE_BLEND = os.path.join(REPO, "blend_files", "comparison_stage.blend")


def _list(text):
    return tuple(s.strip() for s in text.split(",") if s.strip())


def _counts(text):
    """Comma-separated sample counts; "none" (or empty) for none."""
    if text.strip().lower() in ("", "none"):
        return ()
    try:
        return tuple(int(s) for s in _list(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated whole numbers or 'none', got {text!r}") from None


QUALITY = "quality"  # --cases-per-set quality: the quality's own (ci: 1, else all)


def _per_set(text):
    if text.strip().lower() == "all":
        return None
    if text.strip().lower() in ("", QUALITY):
        return QUALITY
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number or 'all', got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1 (or 'all'), got {n}")
    return n


def _opt_int(text):
    """A whole number, or empty for the quality's (farm templates pass --samples= when unset)."""
    if text.strip() == "":
        return None
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


def parse_args(argv):
    from lama_lab import comparison as cmp
    from lama_lab import comparison_plan as plan

    p = cli.Parser(prog="comparison_set.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=os.path.join(REPO, "out", "comparison"),
                   help="output folder (default out/comparison)")
    p.add_argument("--quality", choices=list(cmp.QUALITIES), default="preview",
                   help="preset of resolution and samples (default preview; ci: 24 px, one case per set)")
    p.add_argument("--ci", action="store_true", help="the same as --quality ci (the test suite runs it)")
    p.add_argument("--backend", default=",".join(cmp.DEFAULT_BACKENDS),
                   help=f"what renders the modes and the peer: comma-separated, of {','.join(cmp.BACKENDS)}, or all "
                        f"(default {','.join(cmp.DEFAULT_BACKENDS)}; eevee is slow without a GPU; the truth is always "
                        "Cycles OSL)")
    p.add_argument("--samples", type=_opt_int, help="samples per Cycles mode/peer render (overrides the quality)")
    p.add_argument("--eevee-samples", type=_opt_int, help="samples per EEVEE mode/peer render (overrides the quality)")
    p.add_argument("--truth-samples", type=_opt_int, help="samples per ground-truth seed (overrides the quality)")
    p.add_argument("--resolution", type=_opt_int, help="square image size in pixels (overrides the quality)")
    p.add_argument("--sets", type=_list, default=cmp.SETS, help=f"comma-separated, of {','.join(cmp.SETS)}")
    p.add_argument("--modes", type=_list, default=cmp.ALL_MODES,
                   help=f"comma-separated, of {','.join(cmp.ALL_MODES)} (the truth is always rendered)")
    p.add_argument("--cases-per-set", type=_per_set, default=QUALITY, metavar="N|all|quality",
                   help="keep only the first N cases of each set (default: the quality's; ci: 1)")
    p.add_argument("--trade-cases-per-set", type=_per_set, default=QUALITY, metavar="N|all|quality",
                   help="how many cases of each set draw the trade plot (default: the quality's; preview: 1)")
    p.add_argument("--only", nargs="+", metavar="CASE", help="only these cases (set/case or case names)")
    p.add_argument("--step", choices=plan.STEPS, default="all",
                   help="all (default): every step in this process; truth, modes, merge: one step (farm tasks)")
    p.add_argument("--chunk", metavar="I/N", help="with --step truth or modes: only the I-th of N shares of its tasks")
    p.add_argument("--truth-only", action="store_true", help="the same as --step truth (e.g. to fill the cache)")
    p.add_argument("--trade-samples", type=_counts, metavar="LIST",
                   help="further sample counts of each mode render for the trade plot (or none)")
    p.add_argument("--truth-trade-samples", type=_counts, metavar="LIST",
                   help="sample counts of the truth's own curve in the trade plot (or none)")
    p.add_argument("--no-trade", action="store_true", help="no trade plot (the same as both trade options none)")
    p.add_argument("--cache-dir", default=DEFAULT_CACHE,
                   help="where truth renders are cached (default build/truth_cache)")
    p.add_argument("--no-cache", action="store_true", help="neither read nor keep cached truths")
    p.add_argument("--no-committed-cache", action="store_true",
                   help="ignore the committed truths in blend_files/truth_cache")
    p.add_argument("--prune-cache", action="store_true",
                   help="after a complete run of every set, delete cached truths in --cache-dir it did not use")
    p.add_argument("--write-stage", action="store_true",
                   help=f"also save the stage to {os.path.relpath(STAGE_BLEND, REPO)}")
    args = p.parse_args(argv)
    if args.truth_only:
        if args.step not in ("all", "truth"):
            p.error("--truth-only contradicts --step " + args.step)
        args.step = "truth"
    args.modes = tuple(m.upper() for m in args.modes)
    if args.step in ("all", "modes", "merge") and not args.modes:
        p.error(f"--modes is empty; choose from {','.join(cmp.ALL_MODES)}")
    if not args.sets:
        p.error(f"--sets is empty; choose from {','.join(cmp.SETS)}")
    backends = _list(args.backend.lower())
    args.backends = cmp.BACKENDS if backends == ("all",) else backends
    if not args.backends:
        p.error(f"--backend is empty; choose from {','.join(cmp.BACKENDS)},all")
    if args.chunk is not None:
        if args.step not in ("truth", "modes"):
            p.error("--chunk needs --step truth or --step modes (each step has its own tasks)")
        try:
            args.chunk = plan.parse_chunk(args.chunk)
        except cmp.SpecError as e:
            p.error(str(e))
    if args.no_cache and args.step in ("truth", "modes"):
        p.error(f"--step {args.step} hands truths to the other steps through the cache: drop --no-cache")
    if args.no_trade:
        args.trade_samples, args.truth_trade_samples = (), ()
    quality = "ci" if args.ci else args.quality
    per_set = cmp.QUALITIES[quality]["per_set"] if args.cases_per_set == QUALITY else args.cases_per_set
    full = not args.only and args.chunk is None and per_set is None and set(args.sets) == set(cmp.SETS)
    if args.prune_cache and (args.no_cache or not full or args.step not in ("all", "truth")):
        p.error("--prune-cache needs a cache and a run of every truth of every set (else it would delete "
                "truths other runs use)")
    try:
        settings = cmp.settings_for(quality, resolution=args.resolution, samples=args.samples,
                                    eevee_samples=args.eevee_samples,
                                    truth_samples=args.truth_samples, sets=args.sets, modes=args.modes,
                                    backends=args.backends, trade_samples=args.trade_samples,
                                    truth_trade_samples=args.truth_trade_samples)
        trade_per_set = (cmp.QUALITIES[quality]["trade_per_set"] if args.trade_cases_per_set == QUALITY
                         else args.trade_cases_per_set)
        settings = dataclasses.replace(settings, per_set=per_set, trade_per_set=trade_per_set).validate()
        args.cases = plan.select_cases(settings, args.only)
    except cmp.SpecError as e:
        p.error(str(e))
    p.writable_folder(os.path.abspath(args.out), "--out")
    if not args.no_cache:
        p.writable_folder(os.path.abspath(args.cache_dir), "--cache-dir")
    return args, settings


def main(argv):
    args, settings = parse_args(cli.script_args(argv, __file__))
    from lama_lab import comparison_scratch

    # SIGTERM/SIGHUP (a farm cancelling the task, a closed terminal): remove the scratch folder and
    # exit 128 + signal at once, also in the middle of a render. Before bpy starts any thread.
    comparison_scratch.exit_on_signals((signal.SIGTERM, signal.SIGHUP), log=lambda m: print(m, flush=True))
    import lama_layers

    lama_layers.register()
    from lama_lab import comparison_run as comparison

    out = os.path.abspath(args.out)
    cache_dir = None if args.no_cache else os.path.abspath(args.cache_dir)
    read_dirs = () if (args.no_cache or args.no_committed_cache) else (COMMITTED_CACHE,)
    chunk = f", chunk {args.chunk[0]}/{args.chunk[1]}" if args.chunk else ""
    print(f"comparison set -> {out}  (step {args.step}{chunk}; {settings.quality}: {settings.resolution}^2 px, "
          f"{settings.samples} spp, truth {settings.truth_samples} spp x {len(settings.truth_seeds)} seeds; "
          f"{len(args.cases)} case(s) of {','.join(settings.sets)}; backends {','.join(settings.backends)})",
          flush=True)

    def log(msg):
        print(msg, flush=True)

    stage_blend = STAGE_BLEND if args.write_stage else os.path.join(out, "comparison_stage.blend")
    result = comparison.run(out, settings, cache_dir=cache_dir, read_cache_dirs=read_dirs, log=log,
                            stage_blend=stage_blend, step=args.step, only=args.only, chunk=args.chunk)
    took = "merged parts of tasks that took" if args.step == "merge" else "done in"
    print(f"{took} {result.seconds / 60:.1f} min: {result.tasks} task(s), {len(result.records)} record(s), "
          f"{len(result.failures)} failed")
    if args.step in ("all", "merge"):
        for name, path in result.sheets.items():
            print(f"  {name}: {path}")
        if result.plot:
            print(f"  trade plot: {result.plot}")
        print(f"  report: {os.path.join(out, 'report.md')}\n  metrics: {os.path.join(out, 'metrics.json')}")
    for f in result.failures:
        print(f"FAILED {f['set']}/{f['case']} {f['mode']}{' ' + f['backend'] if f.get('backend') else ''}: "
              f"{f['error']}")
    if args.prune_cache:
        if result.ok:
            removed = comparison.TruthCache(cache_dir).prune(set(result.truth_keys))
            print(f"pruned {len(removed)} unused cached truth(s) from {cache_dir}")
        else:
            print("not pruning the cache: the run had failures")
    return 0 if result.ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
