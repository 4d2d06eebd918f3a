"""Render lookdev turntables of Lama materials (PNG/EXR frames, MP4, contact sheet).

Either invocation works; arguments after ``--`` when run by Blender:

    blender -b --python-exit-code 1 -P scripts/turntable.py -- --spec scripts/examples/coated_gold.json
    python scripts/turntable.py --spec scripts/examples/coated_gold.json      # bpy module

Exit codes: 0 done, 2 bad input (spec, file, option, or no OSL), 3 a render
or the MP4 failed. The work is done by ``lama_layers.blender.lookdev``; this
file only parses arguments and reports.
"""

import argparse
import os
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXIT_OK, EXIT_BAD_INPUT, EXIT_RENDER_FAILED = 0, 2, 3

EPILOG = """\
output, under --out DIR, for a material NAME (the spec file's stem or the
material's name):
  NAME/NAME.0001.png ...      one frame per step of the spin (0 degrees first)
  NAME/exr/NAME.0001.exr ...  linear float frames (--exr)
  NAME/NAME.mp4               H.264, written once every frame exists
  NAME/NAME_light.*           the light/environment spin (--light-spin)
  NAME/NAME_sheet.png         contact sheet, name and layering mode stamped
  turntables_sheet.png        side by side, when several materials are given

farm use: split a sequence with --chunk I/N (or --frame-start/--frame-end);
frames on disk are skipped unless --overwrite, so a rerun resumes. The task
that completes the sequence writes the MP4 and the sheet.

exit codes: 0 done, 2 bad input (missing or invalid spec -- the message
names the key --, bad option, OSL unavailable), 3 render, encode or
writing the output failed.
"""


def script_args(argv):
    """The arguments meant for this script, however it was started."""
    if "--" in argv:
        return argv[argv.index("--") + 1:]
    if argv and os.path.abspath(argv[0]) == os.path.abspath(__file__):
        return argv[1:]  # python scripts/turntable.py ARGS
    return []  # blender -b -P turntable.py without "--": Blender's own arguments are not ours


def make_parser():
    p = argparse.ArgumentParser(
        prog="turntable.py",
        description="Render a lookdev turntable of each Lama material: a shader ball on a stage with "
                    "18%% grey and chrome spheres, a colour chart, a gradient environment and a key light.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--spec", nargs="+", metavar="JSON", help="material spec file(s), the API's JSON form")
    src.add_argument("--blend", metavar="FILE", help="take materials from this .blend (appended, not opened)")
    p.add_argument("--material", nargs="+", action="extend", metavar="NAME",
                   help="with --blend: only these materials (default: every material in the file)")
    p.add_argument("--out", default=os.path.join("out", "turntables"), metavar="DIR",
                   help="output folder (default: %(default)s)")
    p.add_argument("--frames", type=int, default=24, help="frames in a full 360 degree spin (default: %(default)s)")
    p.add_argument("--quality", choices=("preview", "final"), default="preview",
                   help="preview: 256x256, 16 samples, 6 bounces; final: 1024x1024, 256 samples, "
                        "12 bounces (default: %(default)s)")
    p.add_argument("--resolution", metavar="N|WxH", help="override the quality's resolution (even sizes)")
    p.add_argument("--samples", type=int, help="override the quality's samples per pixel")
    p.add_argument("--seed", type=int, default=0, help="Cycles seed, the same for every frame (default: 0)")
    p.add_argument("--fps", type=int, default=24, help="MP4 frame rate (default: %(default)s)")
    rng = p.add_argument_group("part of the sequence (farm chunks)")
    rng.add_argument("--frame-start", type=int, metavar="N", help="first frame to render (1-based)")
    rng.add_argument("--frame-end", type=int, metavar="N", help="last frame to render (inclusive)")
    rng.add_argument("--chunk", metavar="I/N", help="render chunk I of N equal contiguous parts, e.g. 2/4")
    p.add_argument("--light-spin", action="store_true",
                   help="also render a second pass: ball still, key light and environment spinning")
    p.add_argument("--exr", action="store_true", help="keep linear float EXR frames beside the PNGs")
    p.add_argument("--sheet-frames", type=int, default=8, metavar="N",
                   help="evenly spaced frames on the contact sheet (default: %(default)s)")
    p.add_argument("--overwrite", action="store_true", help="re-render frames that already exist")
    p.add_argument("--dry-run", action="store_true", help="print what would be rendered and skipped, render nothing")
    return p


def main(argv=None):
    parser = make_parser()
    args = parser.parse_args(script_args(sys.argv if argv is None else argv))
    if args.material and not args.blend:
        parser.error("--material needs --blend")

    # bpy is imported only now, so --help and option errors answer at once.
    sys.path[:0] = [os.path.join(REPO, "addon"), os.path.join(REPO, "lab")]
    from lama_lab import lookdev
    from lama_layers.core.specs import SpecError

    try:
        quality = lookdev.QUALITY[args.quality]
        resolution = lookdev.parse_resolution(args.resolution) if args.resolution else quality["resolution"]
        samples = args.samples if args.samples is not None else quality["samples"]
        if samples < 1:
            raise lookdev.InputError(f"--samples {samples}: need at least 1")
        start, end = lookdev.frame_window(args.frames, args.frame_start, args.frame_end, args.chunk)
        settings = lookdev.Settings(
            frames=args.frames, samples=samples, resolution=resolution, bounces=quality["bounces"],
            frame_start=start, frame_end=end, overwrite=args.overwrite, light_spin=args.light_spin,
            exr=args.exr, seed=args.seed, fps=args.fps, sheet_frames=max(1, args.sheet_frames))
        jobs = lookdev.jobs_from_specs(args.spec) if args.spec else lookdev.jobs_from_blend(args.blend, args.material)
        if args.dry_run:
            for line in lookdev.describe_plan(jobs, args.out, settings):
                print(line)
            return EXIT_OK
        import lama_layers

        lama_layers.register()
        summary = lookdev.run(jobs, args.out, settings, log=lambda line: print(line, flush=True))
    except (SpecError, lookdev.InputError) as e:
        print(f"turntable: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except lookdev.RenderFailed as e:
        print(f"turntable: render failed: {e}", file=sys.stderr)
        return EXIT_RENDER_FAILED
    except OSError as e:  # output folder not writable, disk full: the render cannot be delivered
        print(f"turntable: render failed: cannot write output: {e}", file=sys.stderr)
        return EXIT_RENDER_FAILED
    print(f"turntable: done: {summary['rendered']} frame(s) rendered, {len(summary['mp4'])} MP4(s), "
          f"{len(summary['sheets'])} sheet(s) under {args.out}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
