"""Render lookdev turntables of Lama materials (PNG/EXR frames, light passes, MP4, contact sheet, sidecar).

Either invocation works; arguments after ``--`` when run by Blender:

    blender -b --python-exit-code 1 -P scripts/turntable.py -- --spec scripts/examples/coated_gold.json
    python scripts/turntable.py --spec scripts/examples/coated_gold.json      # bpy module

Exit codes: 0 done, 2 bad input (spec, file, option, HDRI, asset, camera, device), 3 a render, the
MP4, the sheet or writing the output failed (a full disk included), 143 stopped by SIGTERM (130
by Ctrl-C): temporary files are removed either way. Every option is checked before bpy is
imported or anything renders. The work is done by ``lama_lab.lookdev``; this file parses
arguments and reports.
"""

import argparse
import math
import os
import signal
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXIT_OK, EXIT_BAD_INPUT, EXIT_RENDER_FAILED = 0, 2, 3
sys.path[:0] = [p for p in (os.path.join(REPO, "addon"), os.path.join(REPO, "lab")) if p not in sys.path]

from lama_lab import cli  # noqa: E402  (bpy-free)
from lama_lab import lookdev_plan as plan  # noqa: E402  (bpy-free)

EPILOG = """\
output, under --out DIR, for a material NAME (the spec file's stem or the material's name):
  NAME/NAME.0001.png ...         one frame per step of the spin (0 degrees first)
  NAME/exr/NAME.0001.exr ...     linear float frames (--exr)
  NAME/passes/NAME.0001.exr ...  multilayer EXR of Cycles' light passes (--passes)
  NAME/NAME.mp4                  H.264, written once every frame is done
  NAME/NAME_light.*              the light/environment spin (--light-spin)
  NAME/NAME_sheet.png            contact sheet: name, layering mode, engine and device stamped
  NAME/NAME.json                 sidecar: material and render fingerprints, settings, Blender
                                 version, engine, device, per-frame times
  turntables_sheet.png           side by side, when several materials are given

every frame records what made it (material, settings, stage, engine, device, Blender): a rerun
renders only frames that are missing, unreadable, of another size or made otherwise, and the
MP4, sheet and sidecar are rebuilt when any frame changed.

farm use: split a sequence with --chunk I/N (or --frame-start/--frame-end). Chunks finish the
sequence under a lock (the last one to complete builds the MP4); or give chunks --no-finish and
run one --finish-only task after them (farm/turntable.yaml, an Open Job Description template).

exit codes: 0 done; 2 bad input (the message names it); 3 a render, the MP4 or writing the output
failed (a full disk included: nothing half-written is left that a rerun would take as done);
143 stopped by SIGTERM, 130 by Ctrl-C (temporary files removed; rerun to resume).
"""


class Terminated(BaseException):
    """SIGTERM (a farm cancelling the task): unwinds so temporary folders are removed."""


class Parser(argparse.ArgumentParser):
    def error(self, message):
        """One line naming the problem (no usage block), exit 2."""
        self.exit(EXIT_BAD_INPUT, f"turntable: error: {message} (see --help)\n")


def _int_or_default(text):
    """An int, or None for an empty value (``--samples=``: the quality's), as farm templates pass them."""
    if text.strip() == "":
        return None
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid int value: {text!r}") from None


def _float(text):
    if text.strip() == "":
        return None
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid number: {text!r}") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return x


def _yes_no(text):
    """A flag's value: ``--passes`` alone is yes; ``--passes=yes|no`` (farm templates pass one or the other)."""
    value = text.strip().lower()
    if value in ("yes", "true", "1", "on"):
        return True
    if value in ("no", "false", "0", "off", ""):
        return False
    raise argparse.ArgumentTypeError(f"expected yes or no, got {text!r}")


def _flag(group, name, help_text):
    group.add_argument(name, nargs="?", const=True, default=False, type=_yes_no, metavar="yes|no", help=help_text)


def make_parser():
    p = Parser(prog="turntable.py",
               description="Render a lookdev turntable of each Lama material: a shader ball (or your asset) on a "
                           "stage with 18 % grey and chrome spheres and a colour chart, lit by a gradient "
                           "environment and a key light or by an HDRI.",
               epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = p.add_argument_group("materials and stage")
    src.add_argument("--spec", nargs="+", metavar="JSON", help="material spec file(s), the API's JSON form")
    src.add_argument("--blend", metavar="FILE",
                     help="a .blend: its materials (without --spec; appended, the file is not opened), and "
                          "where --object and a named --camera come from")
    src.add_argument("--material", nargs="+", action="extend", metavar="NAME",
                     help="with --blend and no --spec: only these materials (default: every material in the file)")
    src.add_argument("--object", metavar="NAME",
                     help="render the material on this object of --blend instead of the shader ball "
                          "(the reference spheres and the chart stay, scaled to it)")
    src.add_argument("--camera", metavar="NAME|elevation=DEG,focal=MM,distance=M",
                     help="a camera of --blend, or the stage camera's elevation (degrees), focal length (mm, "
                          "36 mm sensor) and distance (m; default: the closest that keeps everything in view)")
    light = p.add_argument_group("lighting")
    light.add_argument("--hdri", metavar="NAME|FILE",
                       help="light with an HDRI instead of the gradient and key light: one of Blender's studio "
                            f"lights ({', '.join(plan.studio_lights()) or 'none found'}) or an EXR/HDR file")
    light.add_argument("--hdri-rotation", type=_float, metavar="DEG",
                       help="turn the HDRI about the vertical axis (counter-clockwise from above)")
    light.add_argument("--hdri-strength", type=_float, metavar="X", help="HDRI intensity (default 1)")
    _flag(light, "--light-spin", "also render a second spin: subject still, key light and environment (HDRI) turning")
    out = p.add_argument_group("output and quality")
    out.add_argument("--out", default=os.path.join("out", "turntables"), metavar="DIR",
                     help="output folder (default: %(default)s)")
    out.add_argument("--frames", type=int, default=24, help="frames in a full 360 degree spin (default: %(default)s)")
    out.add_argument("--quality", choices=tuple(plan.QUALITY), default="preview",
                     help="preview: 256x256, 16 samples, 6 bounces; final: 1024x1024, 256 samples, "
                          "12 bounces (default: %(default)s)")
    out.add_argument("--resolution", metavar="N|WxH", help="override the quality's resolution (even sizes)")
    out.add_argument("--samples", type=_int_or_default, metavar="N", help="override the quality's samples per pixel")
    out.add_argument("--seed", type=int, default=0, help="Cycles seed, the same for every frame (default: 0)")
    out.add_argument("--fps", type=int, default=24, help="MP4 frame rate (default: %(default)s)")
    _flag(out, "--exr", "keep linear float EXR frames beside the PNGs")
    _flag(out, "--passes", "also write a multilayer EXR per frame with Cycles' light passes (diffuse, glossy, "
                           "transmission; direct, indirect, colour) and show passes on the sheet")
    out.add_argument("--sheet-frames", type=int, default=8, metavar="N",
                     help="evenly spaced frames on the contact sheet (default: %(default)s)")
    out.add_argument("--sheet-passes", metavar="LIST",
                     help="with --passes, the sheet's rows per spin, comma-separated from: "
                          f"{', '.join(plan.SHEET_PASSES)} (default: {','.join(plan.DEFAULT_SHEET_PASSES)})")
    eng = p.add_argument_group("engine and device")
    eng.add_argument("--engine", choices=plan.ENGINES, default="cycles",
                     help="cycles (default) or eevee (fast previews; renders the native implementation)")
    eng.add_argument("--device", choices=plan.DEVICES,
                     help="Cycles: cpu (default; the exact OSL implementation), gpu (OptiX runs OSL, CUDA/HIP/"
                          "Metal/oneAPI render the native implementation; refused when there is no GPU) or auto "
                          "(the GPU if there is one, else the CPU). EEVEE always renders on the GPU")
    rng = p.add_argument_group("part of the sequence (farm chunks)")
    rng.add_argument("--frame-start", type=int, metavar="N", help="first frame to render (1-based)")
    rng.add_argument("--frame-end", type=int, metavar="N", help="last frame to render (inclusive)")
    rng.add_argument("--chunk", metavar="I/N", help="render chunk I of N equal contiguous parts, e.g. 2/4")
    rng.add_argument("--no-finish", action="store_true",
                     help="render frames only; leave the MP4, sheet and sidecar to a --finish-only task")
    rng.add_argument("--finish-only", action="store_true",
                     help="render nothing: build the MP4, sheet and sidecar from the frames on disk "
                          "(exit 3 if any frame is missing or stale)")
    rng.add_argument("--overwrite", action="store_true", help="re-render frames that are done")
    rng.add_argument("--dry-run", action="store_true", help="print what would be rendered and skipped, render nothing")
    return p


def settings_from_args(args):
    """Check every option (no bpy) and return (Settings, jobs made from specs or None)."""
    if not args.spec and not args.blend:
        raise plan.InputError("give --spec JSON ... or --blend FILE")
    if args.material and (not args.blend or args.spec):
        raise plan.InputError("--material picks materials of --blend; it cannot be used with --spec or without --blend")
    camera = plan.parse_camera(args.camera)
    if (args.object or camera.name) and not args.blend:
        raise plan.InputError(f"--{'object' if args.object else 'camera'} {args.object or camera.name}: "
                              "needs --blend FILE to take it from")
    if args.blend:
        plan.check_blend(args.blend)
    quality = plan.QUALITY[args.quality]
    resolution = plan.parse_resolution(args.resolution) if args.resolution else quality["resolution"]
    samples = quality["samples"] if args.samples is None else args.samples
    plan.check_int("--samples", samples, 1, plan.MAX_SAMPLES)
    plan.check_int("--seed", args.seed, 0, plan.MAX_SEED)
    plan.check_int("--fps", args.fps, 1, plan.MAX_FPS)
    start, end = plan.frame_window(args.frames, args.frame_start, args.frame_end, args.chunk)
    plan.check_int("--sheet-frames", args.sheet_frames, 1, plan.MAX_FRAMES)
    hdri = label = None
    if args.hdri:
        hdri, label = plan.resolve_hdri(args.hdri)
    elif args.hdri_rotation is not None or args.hdri_strength is not None:
        raise plan.InputError(f"--hdri-{'rotation' if args.hdri_rotation is not None else 'strength'}: "
                              "needs --hdri (the gradient stage has its own light)")
    strength = 1.0 if args.hdri_strength is None else plan.check_float("--hdri-strength", args.hdri_strength,
                                                                         0.0, 1e6)
    rotation = 0.0 if args.hdri_rotation is None else plan.check_float("--hdri-rotation", args.hdri_rotation,
                                                                         -36000.0, 36000.0)
    if args.sheet_passes and not args.passes:
        raise plan.InputError("--sheet-passes: needs --passes (the light passes come from its EXRs)")
    if args.passes and args.engine == "eevee":
        raise plan.InputError("--passes: the light passes are Cycles' (direct and indirect apart); "
                              "use --engine cycles")
    sheet_passes = (plan.parse_sheet_passes(args.sheet_passes) if args.sheet_passes
                    else plan.DEFAULT_SHEET_PASSES if args.passes else ("combined",))
    device = args.device or ("gpu" if args.engine == "eevee" else "cpu")
    if args.engine == "eevee" and device == "cpu":
        raise plan.InputError("--engine eevee --device cpu: EEVEE renders only on the GPU context Blender opens; "
                              "use --engine cycles for CPU renders")
    if args.no_finish and args.finish_only:
        raise plan.InputError("--no-finish and --finish-only exclude each other")
    if args.finish_only and (args.chunk or args.frame_start is not None or args.frame_end is not None
                             or args.overwrite):
        raise plan.InputError("--finish-only renders nothing: drop --chunk, --frame-start/--frame-end and "
                              "--overwrite")
    check_out(args.out)
    settings = plan.Settings(
        frames=args.frames, samples=samples, resolution=tuple(resolution), bounces=quality["bounces"],
        frame_start=start, frame_end=end, overwrite=args.overwrite, light_spin=args.light_spin, exr=args.exr,
        seed=args.seed, fps=args.fps, sheet_frames=args.sheet_frames, engine=args.engine, device=device,
        hdri=hdri, hdri_label=label, hdri_rotation=rotation, hdri_strength=strength,
        scene_blend=os.path.abspath(args.blend) if args.blend else None, object_name=args.object,
        camera=camera, passes=args.passes, sheet_passes=sheet_passes, finish=not args.no_finish,
        finish_only=args.finish_only)
    jobs = plan.jobs_from_specs(args.spec) if args.spec else None
    return settings, jobs


def check_out(path):
    """InputError if --out names a file, or a folder that cannot be created or written."""
    if os.path.exists(path):
        if not os.path.isdir(path):
            raise plan.InputError(f"--out {path}: is a file, not a folder")
        if not os.access(path, os.W_OK | os.X_OK):
            raise plan.InputError(f"--out {path}: folder is not writable")
        return
    parent = os.path.dirname(os.path.abspath(path))
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent) or not os.access(parent, os.W_OK | os.X_OK):
        raise plan.InputError(f"--out {path}: cannot be created ({parent} is not a writable folder)")


_TERMINATED = []


def _on_signal(signum, _frame):
    _TERMINATED.append(signum)
    raise Terminated(signum)


def _log(line):
    """Print a progress line; stop if a SIGTERM came while Blender was running a handler (bpy prints an exception
    raised there and goes on, so the signal's Terminated can be swallowed: the next line raises it again)."""
    print(line, flush=True)
    if _TERMINATED:
        raise Terminated(_TERMINATED[0])


def main(argv=None):
    for stream in (sys.stdout, sys.stderr):  # a non-UTF-8 locale must not crash on a material's name
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")
    parser = make_parser()
    args = parser.parse_args(cli.script_args(sys.argv if argv is None else argv, __file__))
    from lama_layers.core.specs import SpecError

    previous = signal.signal(signal.SIGTERM, _on_signal)
    try:
        try:
            settings, jobs = settings_from_args(args)
        except (SpecError, plan.InputError) as e:
            print(f"turntable: error: {e}", file=sys.stderr)
            return EXIT_BAD_INPUT
        return _run(args, settings, jobs)
    except Terminated:
        print("turntable: stopped by SIGTERM; temporary files removed, rerun to resume", file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print("turntable: interrupted; temporary files removed, rerun to resume", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run(args, settings, jobs):
    # bpy is imported only now, so --help and every bad option answer at once.
    from lama_lab import lookdev
    from lama_layers.blender.osl import OSLCompileError
    from lama_layers.core.specs import SpecError

    signal.signal(signal.SIGTERM, _on_signal)  # again: importing bpy must not have replaced it

    try:
        if jobs is None:
            jobs = lookdev.jobs_from_blend(args.blend, args.material)
        if args.dry_run:
            for line in lookdev.describe_plan(jobs, args.out, settings):
                print(line)
            return EXIT_OK
        import lama_layers

        lama_layers.register()
        summary = lookdev.run(jobs, args.out, settings, log=_log)
        if _TERMINATED:
            raise Terminated(_TERMINATED[0])
    except (SpecError, plan.InputError) as e:
        print(f"turntable: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (plan.RenderFailed, OSLCompileError) as e:
        print(f"turntable: render failed: {e}", file=sys.stderr)
        return EXIT_RENDER_FAILED
    except OSError as e:  # disk full, output not writable: the render cannot be delivered
        print(f"turntable: render failed: cannot write output: {e}", file=sys.stderr)
        return EXIT_RENDER_FAILED
    print(f"turntable: done: {summary['rendered']} frame(s) rendered, {len(summary['mp4'])} MP4(s), "
          f"{len(summary['sheets'])} sheet(s) under {args.out}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
