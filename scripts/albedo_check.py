"""Directional albedo of every layering mode against the stochastic reference (issue #10 item 4).

    python scripts/albedo_check.py --out out/albedo_check                 # the full grid, both backends
    python scripts/albedo_check.py --out out/a --modes ROUGH_COATING --backend osl --slabs 12
    blender -b --python-exit-code 1 -P scripts/albedo_check.py -- --out out/albedo_check

Every slab of ``lama_lab.stochastic.reference_table()`` (``--slabs all``, or N spread over the table)
becomes a Lama spec in each ``--modes`` (a bare base once), is rendered in the white furnace on each
``--backend`` (osl: Cycles OSL, the exact implementation; native: Cycles SVM, Blender's own BSDF
nodes) and read at the table's views (0-85 degrees); see ``lama_lab.albedo_check`` for how. Writes
``albedo_check.json`` (every reading, its noise, the reference and the summaries) and
``albedo_check.md`` (the tables) in ``--out``. Exit status: 0 done, 2 bad arguments (one line on
stderr).

The add-on is copied to a scratch folder when the run starts and imported from there: the OSL
sources are read from disk whenever a material is built, so edits made to the working tree during a
run (20 minutes for the full grid) would otherwise mix versions in one table. The JSON records the
copy's fingerprint, the commit and whether addon/ had uncommitted changes.
"""

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [os.path.join(REPO, "addon"), os.path.join(REPO, "lab")]
from lama_lab import cli  # noqa: E402  (bpy-free, imports no add-on: the add-on is snapshotted first)

SAMPLES = (1, 4096)
RESOLUTION = (512, 8192)  # below 512 px no pixel wholly on the sphere reaches the 85 degree view


def _whole(text):
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


def _choices(p, option, text, valid, upper=False):
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        p.error(f"{option} is empty; choose from {','.join(valid)} or all")
    if [s.lower() for s in items] == ["all"]:
        return tuple(valid)
    out = []
    for s in items:
        v = s.upper() if upper else s.lower()
        if v not in valid:
            p.error(f"{option}: unknown {option[2:].rstrip('s')} {v!r}; choose from {','.join(valid)} or all")
        if v in out:
            p.error(f"{option}: {v!r} listed twice")
        out.append(v)
    return tuple(out)


def parse_args(argv):
    from lama_lab import albedo_check as A

    p = cli.Parser(prog="albedo_check.py", description=__doc__.split("\n")[0])
    p.add_argument("--out", default=os.path.join(REPO, "out", "albedo_check"), help="output folder")
    p.add_argument("--modes", default="all", help=f"comma-separated modes ({','.join(A.MODES)}) or all")
    p.add_argument("--backend", default="osl,native", help="comma-separated backends (osl, native) or all")
    p.add_argument("--slabs", default="all", help="all, or N slabs spread over the table")
    p.add_argument("--samples", type=_whole, default=A.DEFAULT_SAMPLES, help="samples per pixel")
    p.add_argument("--resolution", type=_whole, default=A.DEFAULT_RESOLUTION,
                   help="probe resolution (only a strip of it is rendered)")
    args = p.parse_args(argv)
    args.modes = _choices(p, "--modes", args.modes, A.MODES, upper=True)
    args.backend = _choices(p, "--backend", args.backend, A.BACKENDS)
    if not SAMPLES[0] <= args.samples <= SAMPLES[1]:
        p.error(f"--samples {args.samples} is out of range ({SAMPLES[0]} to {SAMPLES[1]})")
    if not RESOLUTION[0] <= args.resolution <= RESOLUTION[1]:
        p.error(f"--resolution {args.resolution} is out of range ({RESOLUTION[0]} to {RESOLUTION[1]}: below "
                f"{RESOLUTION[0]} no pixel wholly on the sphere reaches 85 degrees)")
    from lama_lab import stochastic as S

    n_table = len(S.reference_grid()[0])
    if args.slabs.strip().lower() == "all":
        args.slabs = None
    else:
        try:
            n = int(args.slabs)
        except ValueError:
            p.error(f"--slabs {args.slabs!r}: expected all or a whole number")
        if not 1 <= n <= n_table:
            p.error(f"--slabs {n} is out of range (1 to {n_table}, or all)")
        args.slabs = n
    p.writable_folder(os.path.abspath(args.out), "--out")
    return args


def fingerprint(folder):
    """sha256 over the add-on's sources (relative paths and contents)."""
    h = hashlib.sha256()
    for root, dirs, files in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if name.endswith((".py", ".osl", ".h", ".toml", ".json")):
                path = os.path.join(root, name)
                h.update(os.path.relpath(path, folder).encode())
                with open(path, "rb") as fh:
                    h.update(fh.read())
    return h.hexdigest()[:16]


def _git(*cmd):
    try:
        return subprocess.run(["git", "-C", REPO, *cmd], capture_output=True, text=True, timeout=20).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def snapshot_addon(scratch):
    """Copy addon/lama_layers into ``scratch`` and put the copy first on sys.path (before anything imports it)."""
    if "lama_layers" in sys.modules:
        raise RuntimeError("lama_layers is already imported: the snapshot would not be used")
    src = os.path.join(REPO, "addon", "lama_layers")
    dst = os.path.join(scratch, "addon")
    shutil.copytree(src, os.path.join(dst, "lama_layers"), ignore=shutil.ignore_patterns("__pycache__"))
    sys.path.insert(0, dst)
    return {"addon_fingerprint": fingerprint(os.path.join(dst, "lama_layers")), "git_head": _git("rev-parse", "HEAD"),
            "addon_uncommitted": _git("status", "--porcelain", "--", "addon").splitlines()}


def main(argv):
    argv = cli.script_args(argv, __file__)
    scratch = tempfile.mkdtemp(prefix="lama_albedo_")
    try:
        source = snapshot_addon(scratch)
        return _run(parse_args(argv), source, scratch)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _run(args, source, scratch):
    import bpy

    import lama_layers

    lama_layers.register()
    from lama_lab import albedo_check as A
    from lama_lab import stochastic as S

    table = S.reference_table()
    labels = table.labels if args.slabs is None else A.subset(table, args.slabs)
    out = os.path.abspath(args.out)
    print(f"albedo check -> {out}  ({len(labels)} slab(s), modes {','.join(args.modes)}, backends "
          f"{','.join(args.backend)}; {args.resolution} px strip, {args.samples} spp)", flush=True)
    t0 = time.perf_counter()
    renders = os.path.join(scratch, "renders")
    os.makedirs(renders)
    probe = A.Probe(bpy.context.scene, renders, args.resolution, args.samples)
    result = A.check(probe, table, labels, args.modes, args.backend, log=lambda m: print(m, flush=True))
    summary = A.summarize(result)
    result["settings"].update(source, blender=bpy.app.version_string, seconds=round(time.perf_counter() - t0, 1))
    if fingerprint(os.path.join(REPO, "addon", "lama_layers")) != source["addon_fingerprint"]:
        result["settings"]["addon_changed_during_run"] = True
        print("note: addon/ changed during the run; the results are those of the copy taken at the start "
              f"(fingerprint {source['addon_fingerprint']})", flush=True)
    with open(os.path.join(out, "albedo_check.json"), "w", encoding="utf-8") as fh:
        json.dump({**result, "summary": summary}, fh, indent=1)
        fh.write("\n")
    with open(os.path.join(out, "albedo_check.md"), "w", encoding="utf-8") as fh:
        fh.write(A.markdown(result, summary))
    for backend, b in summary.items():
        for mode in A.MODES:
            if mode in b:
                s = b[mode]
                print(f"{backend:6s} {mode:14s} mean |err| {s['mean_abs']:.4f}  max {s['max_abs']:.4f}  "
                      f"({s['worst']['label']}, {s['worst']['view_deg']:g} deg {s['worst']['channel']})")
    print(f"done in {(time.perf_counter() - t0) / 60:.1f} min: {os.path.join(out, 'albedo_check.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
