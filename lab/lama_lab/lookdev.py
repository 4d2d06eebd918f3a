"""Lookdev turntables: the code behind ``scripts/turntable.py`` (bpy).

A turntable turns each material's subject on the lookdev stage (:mod:`lama_lab.lookdev_stage`):
spin ``object`` turns the subject, the optional spin ``light`` holds it still and turns the key
light and the environment. Frames are written one by one, each as a PNG (and a float EXR with
``--exr``, a multilayer EXR of Cycles' light passes with ``--passes``), each carrying the
fingerprint of what made it (:mod:`lama_lab.lookdev_state`): a rerun renders only the frames that
are missing, unreadable, of another size or made with other settings, and an interrupted or
chunked farm job resumes where it stopped.

Once every frame of a material is on disk the *finishing* step -- under a lock, so one of several
chunk tasks does it, or as a separate ``--finish-only`` task -- encodes each spin to MP4 with
Blender's own FFmpeg (read back to check the frame count), writes a contact sheet (the material's
name, layering mode, engine, implementation and device stamped on it; one row per light pass with
``--passes``) and a JSON sidecar (the material and render fingerprints, the settings, Blender's
version, engine, device and per-frame times). They are rebuilt whenever any frame changed.

Every file is written under a unique temporary name, checked, then renamed: a killed render, a
full disk or two tasks writing at once never leave a file that a later run takes as done.
"""

import dataclasses
import json
import os
import tempfile
import time
from dataclasses import dataclass

import bpy
import numpy as np

from . import images, render, sheets
from . import lookdev_state as state
from .cli import Progress
from .lookdev_plan import (  # noqa: F401  (re-exported: the lookdev API)
    DEFAULT_SHEET_PASSES,
    EXR_PASSES,
    QUALITY,
    SHEET_PASSES,
    SPIN_LABELS,
    SPINS,
    VIEW_LAYER,
    InputError,
    Job,
    RenderFailed,
    Settings,
    angle_label,
    check_blend,
    check_unique,
    describe_modes,
    frame_window,
    frames_text,
    jobs_from_specs,
    lock_path,
    overview_path,
    parse_resolution,
    pick_frames,
    sheet_path,
    sidecar_path,
    slug,
    spin_paths,
)
from .lookdev_stage import STAGE_NAME, Look, Stage, build_stage  # noqa: F401

THUMB = 320  # contact-sheet thumbnails are at most this wide
GPU_BACKENDS = ("OPTIX", "CUDA", "HIP", "METAL", "ONEAPI")
GPU_NAMES = {"OPTIX": "OptiX", "CUDA": "CUDA", "HIP": "HIP", "METAL": "Metal", "ONEAPI": "oneAPI"}


# -- materials to turn ---------------------------------------------------------------------------------


def jobs_from_blend(path, names=None):
    """One job per material of a .blend (all of them, or ``names``) without opening it."""
    check_blend(path)
    try:
        with bpy.data.libraries.load(path, link=False) as (src, _dst):
            available = list(src.materials)
    except OSError as e:
        raise InputError(f"{path}: cannot read as a .blend ({e})") from None
    if names:
        missing = [n for n in names if n not in available]
        if missing:
            raise InputError(f"{path}: no material named {', '.join(map(repr, missing))}; "
                             f"it has {', '.join(map(repr, available)) or 'none'}")
    else:
        # Dot-names are internal (the add-on's own trees and materials).
        names = [n for n in available if not n.startswith(".")]
        if not names:
            raise InputError(f"{path}: has no materials")
    jobs = [Job(name=slug(n), label=n, mode="", blend=path, material_name=n) for n in names]
    check_unique(jobs)
    return jobs


def describe_material_modes(material):
    """Modes of the Lama Layer groups in a material's tree (for a .blend material); else its Lama node's kind."""
    modes, kinds = [], []
    seen = set()

    def walk(tree):
        if tree is None or tree.name in seen:
            return
        seen.add(tree.name)
        for node in tree.nodes:
            if node.bl_idname != "ShaderNodeGroup" or node.node_tree is None:
                continue
            name = node.node_tree.name
            if name.startswith("Lama Layer"):
                sock = node.inputs.get("Mode")
                value = getattr(sock, "default_value", None) if sock is not None else None
                if isinstance(value, str):
                    modes.append(value.replace("_", " ").upper())
            elif name.startswith("Lama "):
                kinds.append(name[len("Lama "):].split(".")[0].upper())
            walk(node.node_tree)

    walk(material.node_tree)
    return " / ".join(dict.fromkeys(modes)) or " / ".join(dict.fromkeys(kinds)) or "NO LAMA NODE"


# -- engine and device -----------------------------------------------------------------------------------


def _cycles_prefs():
    addon = bpy.context.preferences.addons.get("cycles")
    return addon.preferences if addon is not None else None


def find_gpu():
    """(backend, [device names]) of the first GPU backend Cycles can use, or (None, [])."""
    prefs = _cycles_prefs()
    if prefs is None:
        return None, []
    try:
        prefs.refresh_devices()
    except (AttributeError, RuntimeError, TypeError):
        pass
    for backend in GPU_BACKENDS:
        try:
            devices = [d for d in prefs.get_devices_for_type(backend) if d.type == backend]
        except (AttributeError, RuntimeError, TypeError, ValueError):
            continue
        if devices:
            return backend, [d.name for d in devices]
    return None, []


def resolve_device(settings):
    """What renders: a dict (engine, implementation, device text, device_kind, note); InputError if it cannot.

    Cycles on the CPU runs the exact OSL implementation; on an OptiX GPU too; on CUDA, HIP, Metal
    and oneAPI GPUs Cycles runs SVM, which renders the add-on's native implementation; EEVEE
    renders the native implementation on Blender's GPU context. ``--device gpu`` with no GPU is
    refused (a CPU render of a farm job sized for GPUs would take many times longer, unnoticed);
    ``--device auto`` takes the GPU if there is one and says so when there is none.
    """
    if settings.engine == "eevee":
        if settings.device == "cpu":
            raise InputError("--engine eevee --device cpu: EEVEE renders only on the GPU context Blender opens; "
                             "use --engine cycles for CPU renders")
        return {"engine": "EEVEE", "backend": "eevee", "implementation": "native", "device": "GPU (OpenGL)",
                "device_kind": "eevee", "gpu": None, "note": "EEVEE renders the native implementation"}
    info = {"engine": "Cycles", "backend": "osl", "implementation": "OSL (exact)", "device": "CPU",
            "device_kind": "cpu", "gpu": None, "note": "Cycles with OSL on the CPU: the exact OSL implementation"}
    if settings.device == "cpu":
        return info
    backend, names = find_gpu()
    if backend is None:
        if settings.device == "gpu":
            raise InputError("--device gpu: Cycles finds no GPU here (tried OptiX, CUDA, HIP, Metal, oneAPI); "
                             "use --device cpu, or --device auto to take a GPU only when there is one")
        info["note"] = "--device auto: no GPU found, rendering on the CPU"
        return info
    label = f"GPU {GPU_NAMES[backend]} ({', '.join(names)})"
    if backend == "OPTIX":
        return {**info, "device": label, "device_kind": "optix", "gpu": backend,
                "note": "Cycles OSL on OptiX: the exact OSL implementation"}
    return {**info, "backend": "svm", "implementation": "native", "device": label, "device_kind": backend.lower(),
            "gpu": backend, "note": f"Cycles on {GPU_NAMES[backend]} cannot run OSL: the native implementation"}


def configure_device(scene, info):
    """Point Cycles at the GPU of ``info`` (``render.configure`` has set the CPU)."""
    if info["gpu"] is None:
        return
    prefs = _cycles_prefs()
    prefs.compute_device_type = info["gpu"]
    for device in prefs.get_devices_for_type(info["gpu"]):
        device.use = device.type == info["gpu"]
    scene.cycles.device = "GPU"


def new_scene(settings, backend="osl", info=None):
    """An empty scene with the lab's pinned render settings (``render.configure``)."""
    scene = bpy.data.scenes.new(STAGE_NAME)
    backend = info["backend"] if info else backend
    render.configure(scene, backend=backend, samples=settings.samples, resolution=tuple(settings.resolution),
                     seed=settings.seed, bounces=settings.bounces)
    scene.cycles.sample_clamp_indirect = settings.clamp_indirect
    scene.view_layers[0].name = VIEW_LAYER
    if info:
        configure_device(scene, info)
    if settings.passes:
        layer = scene.view_layers[0]
        for prop, _ in EXR_PASSES[1:]:
            setattr(layer, f"use_pass_{prop}", True)
    return scene


def look_of(settings):
    w, h = settings.resolution
    return Look(hdri=settings.hdri, hdri_rotation=settings.hdri_rotation, hdri_strength=settings.hdri_strength,
                blend=settings.scene_blend, object_name=settings.object_name, camera=settings.camera, aspect=w / h)


# -- the run -------------------------------------------------------------------------------------------------


@dataclass
class Context:
    """What one run renders with: settings, engine and device, and the render part of every frame's key.

    A ``--finish-only`` task renders nothing and may run on another machine than the chunks: it
    accepts the frames of any device the chunks may have used for ``--device`` (``variants``).
    """

    settings: Settings
    info: dict
    blender: str
    render_ident: dict
    variants: tuple = ()  # (render identity, ...) accepted besides render_ident

    def key(self, job, spin, frame):
        if not self.variants:
            return state.frame_key(job.identity, self.render_ident, spin, frame)
        return tuple(state.frame_key(job.identity, ident, spin, frame) for ident in self.variants)


# (device kind, implementation) a chunk may have rendered with, per --engine / --device.
DEVICE_VARIANTS = {
    ("cycles", "cpu"): (("cpu", "OSL (exact)"),),
    ("cycles", "gpu"): (("optix", "OSL (exact)"), ("cuda", "native"), ("hip", "native"), ("metal", "native"),
                        ("oneapi", "native")),
    ("eevee", "gpu"): (("eevee", "native"),),
}
DEVICE_VARIANTS["cycles", "auto"] = DEVICE_VARIANTS["cycles", "cpu"] + DEVICE_VARIANTS["cycles", "gpu"]
DEVICE_VARIANTS["eevee", "auto"] = DEVICE_VARIANTS["eevee", "gpu"]


def make_context(settings):
    version = bpy.app.version_string
    if not settings.finish_only:
        info = resolve_device(settings)
        return Context(settings, info, version, state.render_identity(settings, info, version))
    engine = {"cycles": "Cycles", "eevee": "EEVEE"}[settings.engine]
    info = {"engine": engine, "backend": None, "implementation": "", "device": "none (finishing only)",
            "device_kind": None, "gpu": None, "note": "finishing only: no render"}
    variants = tuple(state.render_identity(settings, {**info, "device_kind": kind, "implementation": impl}, version)
                     for kind, impl in DEVICE_VARIANTS[settings.engine, settings.device])
    return Context(settings, info, version, variants[0], variants)


def describe_plan(jobs, out_dir, settings, ctx=None):
    """Lines saying what a run would render and skip (``--dry-run``), from the frames on disk."""
    ctx = ctx or make_context(settings)
    lines = [f"{ctx.info['engine']}, {ctx.info['implementation']}, {ctx.info['device']} ({ctx.info['note']})"]
    for job in jobs:
        for spin in settings.spins:
            paths = spin_paths(out_dir, job.name, spin)
            todo = {} if settings.finish_only else state.plan_frames(
                paths, settings.frame_range, settings, lambda f, j=job, s=spin: ctx.key(j, s, f))
            skip = len(settings.frame_range) - len(todo)
            lines.append(f"{job.label} [{spin} spin]: render {frames_text(list(todo))}, skip {skip} done -> "
                         f"{paths.png(0).replace('.0000.', '.####.')}")
        if settings.finish:
            lines.append(f"{job.label}: MP4, contact sheet and sidecar once frames 1..{settings.frames} are done -> "
                         f"{sheet_path(out_dir, job.name)}")
    if len(jobs) > 1 and settings.finish:
        lines.append(f"side-by-side sheet -> {overview_path(out_dir)}")
    w, h = settings.resolution
    lines.append(f"{w}x{h}, {settings.samples} samples, {settings.bounces} bounces, seed {settings.seed}")
    return lines


def run(jobs, out_dir, settings, log=print):
    """Render every job's spins, then finish the sequences that are complete; return a summary dict.

    The stage is built once, and only if some frame is to be rendered; each job swaps its material
    onto the subject.
    """
    ctx = make_context(settings)
    log(f"turntable: {ctx.info['note']}; device: {ctx.info['device']}")
    summary = {"rendered": 0, "mp4": [], "sheets": [], "sidecars": []}
    plans = {}
    if not settings.finish_only:
        for job in jobs:
            for spin in settings.spins:
                paths = spin_paths(out_dir, job.name, spin)
                plans[job.name, spin] = state.plan_frames(paths, settings.frame_range, settings,
                                                          lambda f, j=job, s=spin: ctx.key(j, s, f))
    stage = None
    with tempfile.TemporaryDirectory(prefix="lama_tt_") as tmp:
        for job in jobs:
            todo = {spin: plans.get((job.name, spin), {}) for spin in settings.spins}
            if any(todo.values()) or (job.blend and not job.mode):
                if stage is None and any(todo.values()):
                    stage = build_stage(new_scene(settings, info=ctx.info), look=look_of(settings))
                mat = job.material()
                if not job.mode:
                    job.mode = describe_material_modes(mat)
                if stage is not None:
                    stage.set_material(mat)
            for spin in settings.spins:
                if not settings.finish_only:
                    summary["rendered"] += render_spin(stage, job, out_dir, ctx, spin, tmp, todo[spin], log)
    finished = []
    if settings.finish or settings.finish_only:
        for job in jobs:
            done = finish_job(job, out_dir, ctx, log)
            if done:
                finished.append((job, done))
                summary["mp4"].extend(done["mp4"])
                summary["sheets"].append(done["sheet"])
                summary["sidecars"].append(done["sidecar"])
        if len(jobs) > 1 and len(finished) == len(jobs):
            summary["sheets"].append(finish_overview(finished, out_dir, ctx, log))
    return summary


# -- rendering --------------------------------------------------------------------------------------------------


def render_spin(stage, job, out_dir, ctx, spin, tmp, todo, log=print):
    """Render the frames of ``todo`` ({frame: why}, from ``lookdev_state.plan_frames``); return how many."""
    settings = ctx.settings
    paths = spin_paths(out_dir, job.name, spin)
    frames = list(settings.frame_range)
    tag = f"{job.label} [{spin} spin]"
    for frame in frames:
        if frame not in todo:
            log(f"{tag} frame {frame}/{settings.frames} skipped (done: {paths.png(frame)})")
    if not todo:
        return 0
    progress = Progress(len(todo))
    for index, (frame, why) in enumerate(todo.items()):
        started = time.perf_counter()
        if why != "overwrite" and not why.startswith("missing"):
            log(f"{tag} frame {frame}: re-render ({why})")
        stage.spin(settings.angle(frame), spin)
        pixels, seconds, layers_file = render_frame(stage.scene, tmp, settings.passes, f"{tag} frame {frame}")
        bad = int(np.count_nonzero(~np.isfinite(pixels)))
        if bad:
            log(f"{tag} frame {frame}: WARNING {bad} non-finite pixel values (NaN/inf) in the render")
        _refresh_eevee_device(ctx.info)
        meta = {"key": ctx.key(job, spin, frame), "record": state.frame_record(seconds, ctx.info)}
        if layers_file:
            images.copy_exr_layers(layers_file, paths.passes_exr(frame), meta)
        if settings.exr:
            images.write_exr(pixels, paths.exr(frame), meta)
        images.write_linear_png(np.nan_to_num(pixels, nan=0.0, posinf=1.0, neginf=0.0), paths.png(frame), meta)
        log(f"{tag} frame {frame}/{settings.frames} rendered in {seconds:.1f} s | "
            f"{progress.record(index, time.perf_counter() - started)}")
    return len(todo)


def render_frame(scene, tmp, passes, what):
    """Render one frame into ``tmp``: (RGBA pixels, seconds, the multilayer EXR with passes or None)."""
    path = os.path.join(tmp, "frame.exr")
    try:
        if not passes:
            pixels, seconds = render.render_exr(scene, path)
            return pixels, seconds, None
        seconds = render.render_still(scene, path, multilayer=True)
        layers = images.read_layers(path)
        combined = layers.get(f"{VIEW_LAYER}.Combined")
        if combined is None:
            raise RenderFailed(f"{what}: the render's EXR has no Combined layer ({', '.join(layers)})")
        return combined, seconds, path
    except (RuntimeError, OSError) as e:
        if isinstance(e, RenderFailed):
            raise
        raise RenderFailed(f"{what}: render failed ({e})") from None


def _refresh_eevee_device(info):
    if info["engine"] != "EEVEE" or info.get("_gpu_named"):
        return
    try:
        import gpu

        info["device"] = f"GPU ({gpu.platform.renderer_get()}, {gpu.platform.backend_type_get()})"
    except (ImportError, RuntimeError, SystemError):
        pass
    info["_gpu_named"] = True


# -- finishing --------------------------------------------------------------------------------------------------


def finish_job(job, out_dir, ctx, log=print):
    """MP4 per spin, contact sheet and sidecar once every frame is done; None while frames are missing.

    Under the sequence's lock: of several tasks finishing at once, the first builds, the others
    find the outputs up to date. Raises RenderFailed if ``--finish-only`` finds frames not done.
    """
    folder = os.path.join(out_dir, job.name)
    os.makedirs(folder, exist_ok=True)
    with state.FinishLock(lock_path(folder)):
        return _finish_locked(job, out_dir, ctx, log)


def _finish_locked(job, out_dir, ctx, log):
    settings = ctx.settings
    all_frames = range(1, settings.frames + 1)
    waiting, records, hashes = {}, {}, {}
    for spin in settings.spins:
        paths = spin_paths(out_dir, job.name, spin)
        todo = state.plan_frames(paths, all_frames, dataclasses.replace(settings, overwrite=False),
                                 lambda f, s=spin: ctx.key(job, s, f))
        if todo:
            waiting[spin] = todo
            continue
        hashes[spin] = [state.sha256_file(paths.png(f)) for f in all_frames]
        if settings.passes and any(p != "combined" for p in settings.sheet_passes):
            hashes[spin + ":passes"] = [state.sha256_file(paths.passes_exr(f)) for f in all_frames]
        records[spin] = [_record(paths.png(f)) for f in all_frames]
    if waiting:
        for spin, todo in waiting.items():
            first = next(iter(todo.values()))
            log(f"{job.label} [{spin} spin]: MP4 waits for {frames_text(list(todo))} ({first}; "
                "render the remaining frames or chunks)")
        if settings.finish_only:
            spin, todo = next(iter(waiting.items()))
            raise RenderFailed(f"{job.label} [{spin} spin]: cannot finish, {frames_text(list(todo))} not done "
                               f"({next(iter(todo.values()))})")
        return None

    title = [job.label, job.mode, _stamp(settings, records)]
    what = {"fps": settings.fps, "sheet_frames": settings.sheet_frames, "sheet_columns": settings.sheet_columns,
            "sheet_passes": list(settings.sheet_passes), "title": title, "spins": list(settings.spins)}
    key = state.finish_key(hashes, what)
    mp4s = [spin_paths(out_dir, job.name, s).mp4 for s in settings.spins]
    sheet = sheet_path(out_dir, job.name)
    side = sidecar_path(out_dir, job.name)
    done = {"mp4": mp4s, "sheet": sheet, "sidecar": side, "key": key, "title": title}
    if not settings.overwrite and _outputs_current(key, mp4s, sheet, side, settings.frames):
        log(f"{job.label}: MP4 up to date: {', '.join(mp4s)}; sheet and sidecar up to date")
        return done
    for spin, mp4 in zip(settings.spins, mp4s, strict=True):
        frames = [spin_paths(out_dir, job.name, spin).png(f) for f in all_frames]
        count = encode_mp4(frames, mp4, settings.fps)
        log(f"{job.label} [{spin} spin]: wrote {mp4} ({count} frames, checked by reading it back)")
    write_job_sheet(sheet, job, out_dir, settings, title, key)
    log(f"{job.label}: wrote contact sheet {sheet}")
    state.write_json(side, _sidecar(job, ctx, records, key, mp4s, sheet, out_dir))
    log(f"{job.label}: wrote sidecar {side}")
    return done


def _record(png):
    try:
        rec = json.loads(images.read_meta(png).get("record", "{}"))
    except ValueError:
        rec = {}
    return rec if isinstance(rec, dict) else {}


def _stamp(settings, records):
    devices = sorted({r.get("device", "?") for recs in records.values() for r in recs})
    impl = sorted({r.get("implementation", "?") for recs in records.values() for r in recs})
    return settings.stamp(" + ".join(devices), " + ".join(impl))


def _outputs_current(key, mp4s, sheet, side, frames):
    data = state.read_json(side)
    if not data or data.get("finish_key") != key:
        return False
    try:
        if images.verify(sheet).get("key") != key:
            return False
    except OSError:
        return False
    return all(os.path.isfile(m) and movie_frame_count(m) == frames for m in mp4s)


def _sidecar(job, ctx, records, key, mp4s, sheet, out_dir):
    settings = ctx.settings
    folder = os.path.join(out_dir, job.name)
    spins = {}
    for spin, mp4 in zip(settings.spins, mp4s, strict=True):
        paths = spin_paths(out_dir, job.name, spin)
        frames = []
        for f, rec in zip(range(1, settings.frames + 1), records[spin], strict=True):
            entry = {"frame": f, "angle": 360 * (f - 1) / settings.frames,
                     "png": os.path.relpath(paths.png(f), folder)}
            if settings.exr:
                entry["exr"] = os.path.relpath(paths.exr(f), folder)
            if settings.passes:
                entry["passes_exr"] = os.path.relpath(paths.passes_exr(f), folder)
            entry.update(rec)
            frames.append(entry)
        spins[spin] = {"mp4": os.path.relpath(mp4, folder), "frames": frames,
                       "render_seconds": round(sum(r.get("seconds", 0.0) for r in records[spin]), 3)}
    material = dict(job.identity)
    return {
        "sidecar_version": state.SIDECAR_VERSION,
        "made_by": "scripts/turntable.py (Lama Layers lab)",
        "name": job.name, "label": job.label, "mode": job.mode,
        "material": material, "material_fingerprint": state.digest(material),
        "render_fingerprint": state.digest(ctx.render_ident),
        "settings": settings.describe(),
        "blender": ctx.blender,
        "engine": ctx.info["engine"], "implementation": ctx.info["implementation"],
        "devices": sorted({r.get("device", "?") for recs in records.values() for r in recs}),
        "hosts": sorted({r.get("host", "?") for recs in records.values() for r in recs}),
        "spins": spins,
        "sheet": os.path.relpath(sheet, folder),
        "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "finish_key": key,
    }


def finish_overview(finished, out_dir, ctx, log=print):
    """Side-by-side sheet of several materials (object spin), rebuilt when any of their sheets changed."""
    settings = ctx.settings
    path = overview_path(out_dir)
    with state.FinishLock(lock_path(out_dir)):
        key = state.digest([done["key"] for _, done in finished])
        try:
            current = images.read_meta(path).get("key") == key
        except OSError:
            current = False
        if current and not settings.overwrite:
            log(f"side-by-side sheet up to date: {path}")
            return path
        picked = pick_frames(range(1, settings.frames + 1), settings.sheet_columns)
        rows, tiles, captions = [], [], []
        for job, _ in finished:
            paths = spin_paths(out_dir, job.name, "object")
            rows.append(f"{job.label}\n{job.mode}")
            tiles.append([sheets.shrink(sheets.read_png(paths.png(f)), THUMB) for f in picked])
            captions.append([angle_label(f, settings.frames) for f in picked])
        stamp = finished[0][1]["title"][-1]
        img = sheets.contact_sheet(["Lama Layers turntables", f"{len(finished)} materials, object spin", stamp],
                                   rows, [""] * len(picked), tiles,
                                   captions, scale=_sheet_scale(tiles))
        sheets.write_png(img, path, {"key": key})
        log(f"wrote side-by-side sheet {path}")
        return path


def _sheet_scale(tiles):
    widths = [t.shape[1] for row in tiles for t in row if t is not None]
    return 2 if widths and max(widths) >= 200 else 1


def sheet_rows(job, out_dir, settings):
    """(row labels, tiles, captions) of a job's contact sheet: per spin, one row per sheet pass.

    With only the combined image, a spin's frames wrap at ``sheet_columns``; with light passes,
    each pass is one row of the same frames so a coat's glossy contribution reads apart from a
    diffuse base's.
    """
    picked = pick_frames(range(1, settings.frames + 1), settings.sheet_frames)
    labels, tiles, captions = [], [], []
    passes = settings.sheet_passes if settings.passes else ("combined",)
    wrap = len(passes) == 1
    for spin in settings.spins:
        paths = spin_paths(out_dir, job.name, spin)
        for p in passes:
            row = [_pass_tile(paths, f, p) for f in picked]
            caps = [angle_label(f, settings.frames) for f in picked]
            label = SPIN_LABELS[spin] if p == "combined" and wrap else (
                SHEET_PASSES[p][0] if len(settings.spins) == 1 else f"{SPIN_LABELS[spin]}\n{SHEET_PASSES[p][0]}")
            step = settings.sheet_columns if wrap else len(row)
            for i in range(0, len(row), step):
                labels.append(label if i == 0 else "")
                tiles.append(row[i:i + step])
                captions.append(caps[i:i + step])
    return labels, tiles, captions


def _pass_tile(paths, frame, name):
    if name == "combined":
        return sheets.shrink(sheets.read_png(paths.png(frame)), THUMB)
    layers = images.read_layers(paths.passes_exr(frame))
    light, colour = SHEET_PASSES[name][1]
    px = sum(layers[f"{VIEW_LAYER}.{n}"][..., :3] for n in light)
    if colour:
        px = px * layers[f"{VIEW_LAYER}.{colour}"][..., :3]
    return sheets.shrink(sheets.to_display(px), THUMB)


def write_job_sheet(path, job, out_dir, settings, title, key):
    labels, tiles, captions = sheet_rows(job, out_dir, settings)
    cols = max(len(r) for r in tiles)
    tiles = [r + [None] * (cols - len(r)) if len(r) < cols else r for r in tiles]
    captions = [c + [""] * (cols - len(c)) for c in captions]
    img = sheets.contact_sheet(title, labels, [""] * cols, tiles, captions, scale=_sheet_scale(tiles))
    sheets.write_png(img, path, {"key": key})
    return path


# -- MP4 --------------------------------------------------------------------------------------------------------


def encode_mp4(frame_paths, mp4_path, fps=24):
    """Encode PNG frames to an H.264 MP4 with Blender's FFmpeg output; return the frame count read back.

    A temporary scene holds an image strip of the sequence; rendering its sequencer writes the
    movie under a unique temporary name, which is reopened as a movie clip to check the frame
    count, then renamed. The frames were verified by the caller (a truncated PNG never reaches
    FFmpeg).
    """
    first = images.read(frame_paths[0])
    height, width = first.shape[:2]
    scene = bpy.data.scenes.new(".lama_mp4_encode")
    part = images.temp_name(mp4_path)
    try:
        editor = scene.sequence_editor_create()
        strip = editor.strips.new_image("frames", frame_paths[0], 1, 1)
        folder = os.path.dirname(frame_paths[0])
        for path in frame_paths[1:]:
            if os.path.dirname(path) != folder:
                raise ValueError("an image strip needs every frame in one folder")
            strip.elements.append(os.path.basename(path))
        r = scene.render
        r.resolution_x, r.resolution_y, r.resolution_percentage = width, height, 100
        r.fps, r.fps_base = fps, 1.0
        scene.frame_start, scene.frame_end = 1, len(frame_paths)
        # The PNGs are already display-encoded: pass them through untouched.
        scene.view_settings.view_transform = "Standard"
        scene.view_settings.look = "None"
        scene.sequencer_colorspace_settings.name = "sRGB"
        r.use_sequencer = True
        # 5.x: media_type must be VIDEO before FFMPEG is a valid file_format.
        r.image_settings.media_type = "VIDEO"
        r.image_settings.file_format = "FFMPEG"
        r.ffmpeg.format = "MPEG4"
        r.ffmpeg.codec = "H264"
        r.ffmpeg.constant_rate_factor = "HIGH"
        r.ffmpeg.gopsize = max(1, fps // 2)
        r.filepath = part
        try:
            bpy.ops.render.render(animation=True, scene=scene.name)
        except RuntimeError as e:
            raise RenderFailed(f"{mp4_path}: FFmpeg encode failed ({e}{_space(mp4_path)})") from None
        if not os.path.isfile(part) or os.path.getsize(part) == 0:
            raise RenderFailed(f"{mp4_path}: FFmpeg wrote no file{_space(mp4_path)}")
        count = movie_frame_count(part)
        if count != len(frame_paths):
            raise RenderFailed(f"{mp4_path}: has {count} frames, expected {len(frame_paths)}{_space(mp4_path)}")
        os.replace(part, mp4_path)
    finally:
        bpy.data.scenes.remove(scene)
        if os.path.exists(part):
            os.remove(part)
    return count


def _space(path):
    try:
        st = os.statvfs(os.path.dirname(os.path.abspath(path)))
    except OSError:
        return ""
    free = st.f_bavail * st.f_frsize
    return f"; {free} bytes free on the disk: is it full?" if free < 4 * 1024 * 1024 else ""


def movie_frame_count(path):
    """Frames in a movie file, as Blender's movie clip reader counts them."""
    clip = bpy.data.movieclips.load(path)
    try:
        return clip.frame_duration
    finally:
        bpy.data.movieclips.remove(clip)
