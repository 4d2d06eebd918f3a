"""The comparison set's renders: the truth, mode and merge steps, and one whole run.

``scripts/comparison_set.py`` is argument parsing around :func:`run`. The steps
and their tasks are planned in the bpy-free ``comparison_plan`` (its docstring
says what each writes); the stage and the truth's geometry are
``comparison_stage``; the truth cache and its key ``comparison_cache``; the
report ``comparison_report``; the trade plot ``tradeplot``.

A single run is the three steps in one process, so a run merged from chunks
run anywhere (one farm task each) gives the same ``metrics.json`` as a single
run with the same settings, up to the measured times.
"""

import json
import math
import os
import shutil
import time
import traceback

import bpy
import numpy as np

from lama_layers.core import specs

from . import cli, images, metrics, render, sheets, tradeplot
from . import comparison as cmp
from . import comparison_plan as plan
from . import comparison_report as report
from .comparison_cache import TruthCache, truth_description
from .comparison_scratch import remove_scratch, scratch_dir
from .comparison_stage import (
    STAGE,
    ComparisonError,
    build_stage,
    clear_materials,
    save_stage,
    setup_mode,
    setup_peer,
    setup_truth,
)

SHEET_TILE = 128  # contact-sheet tiles of smaller renders are enlarged (nearest) to about this size
FLIP_MISSING = ("flip-evaluator is not installed in this Python (`pip install flip-evaluator`, or run with "
                ".venv/bin/python): the report has no FLIP column; every other metric is complete.")

__all__ = ["ComparisonError", "TruthCache", "RunResult", "run", "run_truth_task", "run_case", "merge",
           "render_to", "truth_key_for", "STAGE"]


# -- rendering ---------------------------------------------------------------------------


def configure(stage, samples, seed, bounces, resolution, backend=cmp.TRUTH_BACKEND):
    render.configure(stage.scene, backend=cmp.RENDERER[backend], samples=samples,
                     resolution=(resolution, resolution), seed=seed, bounces=bounces)


def render_to(stage, path, samples, seed, bounces, resolution, backend=cmp.TRUTH_BACKEND):
    configure(stage, samples, seed, bounces, resolution, backend)
    px, seconds = render.render_exr(stage.scene, path)
    bad = ~np.isfinite(px[..., :3])
    if bad.any():
        raise ComparisonError(f"{path}: render has {int(bad.any(axis=2).sum())} NaN/Inf pixel(s)")
    if backend != cmp.TRUTH_BACKEND and not np.any(px[..., :3] > 1e-4):
        raise ComparisonError(f"{path}: {cmp.BACKEND_LABELS[backend]} rendered a black image")
    return px, seconds


def truth_key_for(stage, case, settings, seed, samples):
    """(key, description) of the case's truth at ``seed`` and ``samples``; the truth must be set up."""
    configure(stage, samples, seed, settings.truth_bounces, settings.resolution)
    desc = truth_description(stage, case, settings, seed, samples)
    return cmp.truth_key(desc), desc


def _task_images(task, settings):
    """[(seed, samples)] a truth task renders."""
    seed = cmp.TRADE_SEED if task.seed == "trade" else task.seed
    return [(seed, n) for n in task.samples(settings)]


def task_keys(stage, task, settings):
    """[(seed, samples, key, description)] of a truth task (sets the case's truth up)."""
    setup_truth(stage, task.case)
    try:
        return [(seed, n, *truth_key_for(stage, task.case, settings, seed, n))
                for seed, n in _task_images(task, settings)]
    finally:
        clear_materials(stage)


def run_truth_task(stage, task, settings, cache, log, done=None):
    """Render (or find in ``cache``) the images of one truth task; return its part document.

    ``done(seconds, cached, label)`` is called after each image (progress).
    """
    part = {"format": plan.PART_FORMAT, "step": "truth", "task": task.name, "settings": settings.to_dict(),
            "blender": bpy.app.version_string, "keys": [], "rendered": [], "failures": [], "seconds": 0.0}
    label = f"{task.case.key} {cmp.GROUND_TRUTH} {task.name.rsplit('.', 1)[1]}"
    try:
        setup_truth(stage, task.case)
        warm = task.seed != "trade"  # the curve's renders are timed: a first, untimed render warms up
        for seed, n in _task_images(task, settings):
            key, desc = truth_key_for(stage, task.case, settings, seed, n)
            part["keys"].append(key)
            if cache.lookup(key) is not None:
                if done:
                    done(0.0, True, f"{label} {n} spp (cached)")
                continue
            tmp = os.path.join(scratch_dir(), f"truth_{key}.exr")
            if not warm:
                render_to(stage, tmp, 1, seed, settings.truth_bounces, settings.resolution)
                warm = True
            _, seconds = render_to(stage, tmp, n, seed, settings.truth_bounces, settings.resolution)
            meta = {"key": key, "seconds": seconds, "samples": n, "seed": seed,
                    "created": time.strftime("%Y-%m-%d %H:%M:%S"), "blender": bpy.app.version_string,
                    "description": desc}
            cache.store(key, tmp, meta)
            os.remove(tmp)
            part["rendered"].append(key)
            part["seconds"] += seconds
            if done:
                done(seconds, False, f"{label} {n} spp")
    except Exception as e:  # noqa: BLE001 - a failed task is reported; the others go on
        part["failures"].append(_failure(task.case, cmp.GROUND_TRUTH, e, log, task=task.name))
    finally:
        clear_materials(stage)
    return part


# -- the mode step: one case ----------------------------------------------------------------


def _cached_truth(stage, case, settings, cache, seed, samples, out_dir=None):
    key, _ = truth_key_for(stage, case, settings, seed, samples)
    hit = cache.lookup(key)
    if hit is None:
        task = plan.TruthTask(case, "trade" if seed == cmp.TRADE_SEED else seed)
        part = read_json(plan.truth_part_path(out_dir, task)) if out_dir else None
        if part is not None and part.get("settings") == settings.to_dict() and key not in part.get("keys", ()):
            raise ComparisonError(
                f"no cached ground truth for seed {seed} at {samples} spp (key {key}): its truth task "
                f"({task.name}) rendered it under another key, so the truth's materials changed since -- was "
                "the add-on edited while this ran? Rerun the truth step")
        raise ComparisonError(f"no cached ground truth for seed {seed} at {samples} spp (key {key}): run the "
                              "truth step first, with the same settings and --cache-dir")
    return key, hit[0], hit[1]


def warm_up(backend):
    """Sample counts of the untimed renders a mode render needs first on ``backend`` (EEVEE: one)."""
    return [1] if backend == "eevee" else []


def per_sample(seconds, seconds_1, samples):
    """(seconds per sample, is_bound): (t(N) - t(1)) / (N - 1); where that is not positive -- a render
    too small to time apart from its fixed cost -- the whole render's t(N) / N, an upper bound."""
    sps = max(0.0, seconds - seconds_1) / max(1, samples - 1)
    if sps > 0.0:
        return sps, False
    return seconds / max(1, samples), True


def _truth_rate(trade):
    """Seconds per sample of the truth from its curve's renders: (t_max - t_min) / (n_max - n_min)."""
    if len(trade) < 2:
        return None
    (n0, t0), (n1, t1) = trade[0], trade[-1]
    return max(0.0, t1 - t0) / (n1 - n0) if n1 > n0 else None


def _truth(stage, case, settings, cache, cdir, with_flip, out_dir=None):
    """The case's truth from the cache: (truth image, floor, mask, GT record, error of its curve or None)."""
    n_shells = len(case.truth().shells)
    mask = stage.mask(n_shells, settings.resolution)
    sheets.write_png(np.repeat(mask[..., None] * np.uint8(255), 3, axis=2), os.path.join(cdir, "mask.png"))
    setup_truth(stage, case)
    trade_error = None
    try:
        found = [_cached_truth(stage, case, settings, cache, seed, settings.truth_samples, out_dir)
                 for seed in settings.truth_seeds]
        try:
            trade_found = [(n, *_cached_truth(stage, case, settings, cache, cmp.TRADE_SEED, n, out_dir))
                           for n in sorted(settings.truth_trade_samples if settings.draws_trade(case) else ())]
        except ComparisonError as e:  # the truth is complete without its curve: the modes still compare
            trade_found, trade_error = [], e
    finally:
        clear_materials(stage)
    seeds = [images.read(exr) for _, exr, _ in found]
    truth = metrics.average(*seeds)
    floor = metrics.noise_floor(seeds[0], seeds[1], mask, with_flip=with_flip)
    images.write_exr(truth.astype(np.float32), os.path.join(cdir, cmp.GROUND_TRUTH + ".exr"))
    for i, (_, exr, _) in enumerate(found):
        shutil.copyfile(exr, os.path.join(cdir, f"{cmp.GROUND_TRUTH}_seed{i}.exr"))
    sheets.write_png(sheets.to_display(truth), os.path.join(cdir, cmp.GROUND_TRUTH + ".png"))
    metas = [m for _, _, m in found]
    sps = _truth_rate([(n, m.get("seconds", 0.0)) for n, _, _, m in trade_found])
    bound = not sps
    if bound:  # no curve, or too small to time: the seeds' whole time per sample, an upper bound
        sps = _mean([m.get("seconds", 0.0) / max(1, m.get("samples", 1)) for m in metas])
    trade = []
    for n, _, exr, _ in trade_found:
        img = images.read(exr)
        trade.append({"samples": n, "error": metrics.downsampled_rmse(img, truth, mask=mask),
                      "seconds": n * sps if sps is not None else None})
    rec = _record(case, cmp.GROUND_TRUTH, settings, cmp.TRUTH_BACKEND)
    rec.update(seconds=sum(m.get("seconds", 0.0) for m in metas), samples=settings.truth_samples * len(seeds),
               samples_per_seed=settings.truth_samples, seeds=list(settings.truth_seeds),
               bounces=settings.truth_bounces, cached=True, cache_keys=[k for k, _, _ in found],
               trade_cache_keys=[k for _, k, _, _ in trade_found], truth_seconds_per_sample=sps,
               seconds_per_sample_bound=bound,
               region_mean_rgb=[float(v) for v in metrics.region_mean(truth, mask)],
               mask_pixels=int(mask.sum()), **floor)
    if trade:
        rec["trade"] = trade
    return truth, floor, mask, rec, trade_error


def run_case(stage, case, settings, cache, out_dir, log, done=None, with_flip=True):
    """The mode step of one case: every mode and the peer on every backend against the cached truth.

    Writes the case's images and returns its part document. ``done(seconds, kind, label)`` is
    called after each mode x backend (progress).
    """
    t0 = time.perf_counter()
    cdir = os.path.join(out_dir, case.set, case.name)
    os.makedirs(cdir, exist_ok=True)
    records, failures = [], []
    truth = mask = None
    floor = {}
    log(case.key)
    try:
        truth, floor, mask, rec, trade_error = _truth(stage, case, settings, cache, cdir, with_flip, out_dir)
        records.append(rec)
        if trade_error is not None:
            try:
                raise trade_error
            except ComparisonError as e:
                failures.append(_failure(case, cmp.GROUND_TRUTH, e, log))
    except Exception as e:  # noqa: BLE001 - reported; the modes still render (and fail to compare)
        failures.append(_failure(case, cmp.GROUND_TRUTH, e, log))
    for mode in settings.modes:
        try:
            (setup_peer(stage, case) if mode == cmp.PEER else setup_mode(stage, case, mode))
        except Exception as e:  # noqa: BLE001
            for backend in settings.backends:
                failures.append(_failure(case, mode, e, log, backend=backend))
                if done:
                    done(0.0, backend, f"{case.key} {mode} {backend} FAILED")
            clear_materials(stage)
            continue
        for backend in settings.backends:
            seconds, t_job = 0.0, time.perf_counter()
            samples = settings.samples_for(backend)
            counts = settings.trade_counts(backend) if settings.draws_trade(case) else ()
            try:
                stem = os.path.join(cdir, f"{mode}.{backend}")
                scratch = os.path.join(scratch_dir(), "trade.exr")
                # Fewer samples first: they are the trade curve's points, and they warm EEVEE up (it
                # compiles the material's shaders in its first render; without trade points it gets a
                # 1-sample warm-up), so the main render and the 1-sample render after it are timed warm.
                # Cycles is not slower the first time (measured, OSL and SVM: 1.78 s then 1.93 s).
                small = {}
                for n in [c for c in counts if c != samples] or warm_up(backend):
                    small[n], _ = render_to(stage, scratch, n, 0, settings.bounces, settings.resolution, backend)
                img, seconds = render_to(stage, stem + ".exr", samples, 0, settings.bounces,
                                         settings.resolution, backend)
                # A 1-sample render of the same material measures the fixed cost of a render call
                # (sync, shader compile and JIT: 1-2 s here), so the per-sample cost of the modes can be
                # compared apart from it.
                _, seconds_1 = render_to(stage, os.path.join(scratch_dir(), "one_sample.exr"), 1, 0,
                                         settings.bounces, settings.resolution, backend)
                sheets.write_png(sheets.to_display(img), stem + ".png")
                rec = _record(case, mode, settings, backend)
                sps, bound = per_sample(seconds, seconds_1, samples)
                rec.update(seconds=seconds, samples=samples, bounces=settings.bounces,
                           seconds_overhead=seconds_1, seconds_per_sample=sps)
                if bound:
                    rec["seconds_per_sample_bound"] = True
                if backend == "eevee":
                    rec["gpu"] = gpu_platform()
                if truth is None:
                    raise ComparisonError("no ground truth to compare with (see its failure)")
                if np.array_equal(img[..., :3], truth[..., :3].astype(np.float32)):
                    raise ComparisonError("render is identical to the ground truth: the comparison would be void")
                rec.update(metrics.compare(img, truth, mask, with_flip=with_flip))
                rec.update(floor)
                if counts:
                    small[samples] = img
                    rec["trade"] = [{"samples": n, "error": metrics.downsampled_rmse(small[n], truth, mask=mask),
                                     "seconds": n * sps} for n in counts]
                sheets.write_png(sheets.difference_image(img, truth), stem + ".diff.png")
                records.append(rec)
            except Exception as e:  # noqa: BLE001 - a failed render is reported and the run continues
                failures.append(_failure(case, mode, e, log, backend=backend))
            if done:
                done(seconds, backend, f"{case.key} {mode} {cmp.BACKEND_LABELS[backend]}",
                     total=time.perf_counter() - t_job)
        clear_materials(stage)
    return {"format": plan.PART_FORMAT, "step": "modes", "case": case.key, "settings": settings.to_dict(),
            "blender": bpy.app.version_string, "records": records, "failures": failures,
            "seconds": time.perf_counter() - t0}


def gpu_platform():
    """The OpenGL/Vulkan device EEVEE rendered on, e.g. "llvmpipe (LLVM 15.0.6, 256 bits), Mesa/X.org,
    SOFTWARE" (known only after an EEVEE render in background mode), or None."""
    try:
        import gpu

        p = gpu.platform
        return f"{p.renderer_get()}, {p.vendor_get()}, {p.device_type_get()}"
    except Exception:  # noqa: BLE001 - informative only
        return None


def _record(case, mode, settings, backend):
    return {"set": case.set, "case": case.name, "mode": mode, "backend": backend, "label": case.label,
            "parameter": case.parameter, "resolution": settings.resolution, "ok": True,
            "resolved_mode": _resolved(case.spec(mode)) if mode in specs.MODES else None}


def _resolved(spec):
    """Modes actually used, outermost layer first (Auto resolved per level)."""
    out = []
    while isinstance(spec, specs.Layer):
        out.append(specs.resolve_mode(spec))
        spec = spec.base
    return out


def _failure(case, mode, exc, log, backend=None, task=None):
    msg = f"{type(exc).__name__}: {exc}"
    f = {"set": case.set, "case": case.name, "mode": mode, "error": msg, "traceback": traceback.format_exc(limit=6)}
    if backend:
        f["backend"] = backend
    if task:
        f["task"] = task
    log(f"FAILED {case.key} {mode}{' ' + backend if backend else ''}: {msg}")
    return f


def _mean(vs):
    vs = [v for v in vs if isinstance(v, (int, float)) and math.isfinite(v)]
    return sum(vs) / len(vs) if vs else None


# -- parts -------------------------------------------------------------------------------------


def write_json(doc, path):
    """Write ``doc`` as JSON atomically (a unique temporary name, then a rename); NaN/Inf as null."""
    import uuid

    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f"{path}.{uuid.uuid4().hex[:8]}.part"
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(_finite(doc), fh, indent=1, default=list, allow_nan=False)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path


def read_json(path):
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and doc.get("format") == plan.PART_FORMAT else None


def _finite(obj):
    """``obj`` with NaN/Inf floats as None: JSON has no NaN, and other tools read these files."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


# -- merge -------------------------------------------------------------------------------------


class RunResult:
    def __init__(self):
        self.records = []
        self.failures = []
        self.sheets = {}
        self.plot = None
        self.seconds = 0.0
        self.truth_keys = []
        self.tasks = 0

    @property
    def ok(self):
        return not self.failures


def merge(out_dir, settings, cases, log=print, seconds=None, stage_blend=None):
    """The merge step: metrics.json, sheets, report.md and the trade plot from the parts in ``out_dir``."""
    t0 = time.perf_counter()
    result = RunResult()
    case_parts = {c.key: read_json(plan.case_part_path(out_dir, c)) for c in cases}
    truth_parts = [p for p in (read_json(plan.truth_part_path(out_dir, t)) for t in plan.truth_tasks(settings, cases))
                   if p is not None]
    result.records, result.failures = plan.merge_parts(settings, cases, case_parts, truth_parts)
    parts = [p for p in case_parts.values() if p] + truth_parts
    if stage_blend:
        save_stage(build_stage(), stage_blend)
    notes = []
    blenders = sorted({p.get("blender") for p in parts if p.get("blender")})
    if len(blenders) > 1:
        notes.append(f"the parts were rendered by different Blender versions ({', '.join(blenders)})")
    gpus = sorted({r["gpu"] for r in result.records if r.get("gpu")})
    if any(g.endswith("SOFTWARE") for g in gpus):
        notes.append(f"EEVEE rendered on a software OpenGL ({'; '.join(gpus)}): its images are EEVEE's, its "
                     "times per sample are not a GPU's.")
    compared = [r for r in result.records if r.get("mode") in cmp.ALL_MODES and r.get("rmse") is not None]
    if compared and any(r.get("flip") is None for r in compared):
        notes.append(FLIP_MISSING if all(r.get("flip") is None for r in compared) else
                     "some parts were made where flip-evaluator is missing: their FLIP is blank")
    for set_name in settings.sets:
        try:
            path = write_set_sheets(out_dir, set_name, cases, settings, result.records)
            if path:
                result.sheets[set_name] = path
        except Exception as e:  # noqa: BLE001 - a sheet failure must not lose metrics.json
            result.failures.append({"set": set_name, "case": "*", "mode": "SHEET", "error": f"{type(e).__name__}: {e}"})
            log(f"FAILED contact sheet of {set_name}: {e}")
    if settings.trade_samples or settings.truth_trade_samples:
        try:
            result.plot = tradeplot.write_plot(result.records, os.path.join(out_dir, "trade.png"))
        except ImportError as e:
            notes.append(f"matplotlib is not installed here ({e}): no trade plot (`pip install matplotlib`)")
        except Exception as e:  # noqa: BLE001
            result.failures.append({"set": "*", "case": "*", "mode": "PLOT", "error": f"{type(e).__name__}: {e}"})
            log(f"FAILED trade plot: {e}")
    task_seconds = sum(p.get("seconds") or 0.0 for p in parts)
    result.seconds = seconds if seconds is not None else task_seconds + (time.perf_counter() - t0)
    farm = plan.farm_estimate(result.records, settings.to_dict())
    doc = {
        "format": "lama-comparison-metrics",
        "version": 2,
        "blender": bpy.app.version_string,
        "blenders": blenders,
        "truth_version": cmp.TRUTH_VERSION,
        "stage": STAGE,
        "settings": settings.to_dict(),
        "seconds": result.seconds,
        "task_seconds": task_seconds,
        "notes": notes,
        "records": result.records,
        "failures": result.failures,
        "summary": report.summarize(result.records),
        "backends": report.backend_comparison(result.records),
        "trade": {("/".join(k) if isinstance(k, tuple) else k): v
                  for k, v in tradeplot.analyse(tradeplot.curves(result.records)).items()},
        "farm_estimate": farm,
    }
    write_json(doc, os.path.join(out_dir, "metrics.json"))
    rel = {k: os.path.relpath(v, out_dir) for k, v in result.sheets.items()}
    text = report.report_markdown(result.records, result.failures, settings.to_dict(), rel, result.seconds,
                                  bpy.app.version_string, notes=notes, seconds_are_tasks=seconds is None,
                                  plot=os.path.relpath(result.plot, out_dir) if result.plot else None, farm=farm,
                                  measured_on=f"Blender {bpy.app.version_string}, {os.cpu_count()} cores")
    tmp = os.path.join(out_dir, f".report.{os.getpid()}.md")
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
    os.replace(tmp, os.path.join(out_dir, "report.md"))
    return result


def sheet_rows(settings):
    """(mode, backend) rows of a contact sheet, top to bottom: the modes per backend, the truth, the peer."""
    rows = []
    for mode in cmp.SHEET_ROWS:
        if mode == cmp.GROUND_TRUTH:
            rows.append((mode, cmp.TRUTH_BACKEND))
        elif mode in settings.modes:
            rows += [(mode, b) for b in settings.backends]
    return rows


def _row_label(mode, backend, settings):
    if mode == cmp.GROUND_TRUTH or len(settings.backends) == 1:
        return cmp.MODE_LABELS[mode]
    return f"{cmp.MODE_LABELS[mode]}\n{cmp.BACKEND_LABELS[backend].upper()}"


def write_set_sheets(out_dir, set_name, case_list, settings, records):
    """Contact sheet (rows = modes x backends + truth + peer, columns = cases) and difference sheet of one set."""
    cs = [c for c in case_list if c.set == set_name]
    if not cs:
        return None
    recs = {(r["case"], r["mode"], r.get("backend", cmp.TRUTH_BACKEND)): r for r in records if r["set"] == set_name}
    rows = sheet_rows(settings)

    def png(c, mode, backend, suffix=""):
        name = cmp.GROUND_TRUTH + ".png" if mode == cmp.GROUND_TRUTH else f"{mode}.{backend}{suffix}.png"
        path = os.path.join(out_dir, set_name, c.name, name)
        return sheets.read_png(path) if os.path.isfile(path) else None

    res = settings.resolution
    zoom = max(1, SHEET_TILE // res)
    tiles, captions = [], []
    for mode, backend in rows:
        trow, crow = [], []
        for c in cs:
            t = png(c, mode, backend)
            trow.append(None if t is None else sheets.upscale(t, zoom))
            r = recs.get((c.name, mode, backend), {})
            if mode == cmp.GROUND_TRUTH and r:
                crow.append(f"floor {r.get('noise_floor_rmse_down4') or 0:.3f}")
            elif r.get("rmse_down4") is not None:
                crow.append(f"E {r['rmse_down4']:.3f}  {r['seconds']:.1f} s")
            else:
                crow.append("")
        tiles.append(trow)
        captions.append(crow)
    labels = [_row_label(m, b, settings) for m, b in rows]
    title = [f"{set_name.upper()}", "E = RMSE of 4x4 blocks vs ground truth, seconds per render"]
    sheet = sheets.contact_sheet(title, labels, [c.label for c in cs], tiles, captions,
                                 tile_size=(res * zoom, res * zoom))
    path = os.path.join(out_dir, set_name, f"{set_name}_sheet.png")
    sheets.write_png(sheet, path)
    drows = [(m, b) for m, b in rows if m != cmp.GROUND_TRUTH]
    if drows:
        dtiles = [[None if (t := png(c, m, b, ".diff")) is None else sheets.upscale(t, zoom) for c in cs]
                  for m, b in drows]
        dtitle = [f"{set_name.upper()}", f"luminance minus truth ({sheets.DIFF_BLUR}x{sheets.DIFF_BLUR} box): "
                  f"red brighter, blue darker, full at {sheets.DIFF_RANGE:g}"]
        dsheet = sheets.contact_sheet(dtitle, [_row_label(m, b, settings) for m, b in drows], [c.label for c in cs],
                                      dtiles, tile_size=(res * zoom, res * zoom))
        sheets.write_png(dsheet, os.path.join(out_dir, set_name, f"{set_name}_diff_sheet.png"))
    return path


# -- one run -----------------------------------------------------------------------------------


def run(out_dir, settings, cache_dir=None, read_cache_dirs=(), log=print, stage_blend=None, step="all", only=None,
        chunk=None):
    """Run ``step`` of the comparison set into ``out_dir`` (``comparison_plan``); return a :class:`RunResult`.

    ``step`` "all" renders every truth and mode task and merges, in this process; "truth" and
    "modes" run the tasks of chunk ``chunk`` = (I, N) (None: all) of the cases ``only``
    (None: every case of the settings); "merge" builds the outputs from the parts. Writes,
    per case, ``<set>/<case>/<MODE>.<backend>.exr|.png|.diff.png``, the truth's images and
    the mask; per set the sheets; ``metrics.json``, ``report.md``, ``trade.png`` and
    ``parts/``. A failed render is logged and recorded in ``failures``; the run goes on.
    """
    if step not in plan.STEPS:
        raise ValueError(f"step {step!r} is not one of {', '.join(plan.STEPS)}")
    settings.validate()
    t0 = time.perf_counter()
    os.makedirs(out_dir, exist_ok=True)
    cases = plan.select_cases(settings, only)
    with_flip = metrics.flip_available()
    if not with_flip and settings.modes and step in ("all", "modes"):
        log("warning: " + FLIP_MISSING)
    result = RunResult()
    try:
        if step != "merge":
            stage = build_stage()
            # No cache (--no-cache): the truths still go through one, in the scratch folder, for this run only.
            cache = TruthCache(cache_dir or os.path.join(scratch_dir(), "truth_cache"), read_cache_dirs)
            px = settings.resolution ** 2
            truths = plan.chunk(plan.truth_tasks(settings, cases), chunk) if step in ("all", "truth") else []
            modes = plan.chunk(plan.mode_tasks(settings, cases), chunk) if step in ("all", "modes") else []
            result.tasks = len(truths) + len(modes)
            if not result.tasks:
                log(f"nothing to do: chunk {chunk[0]}/{chunk[1]} of this step has no task" if chunk else
                    "nothing to do")
            jobs = []
            for task in truths:
                # Cached truths cost nothing: look their keys up first (cheap: materials only, no render),
                # so the remaining-time estimate is right from the start.
                try:
                    found = [cache.lookup(k) is not None for _, _, k, _ in task_keys(stage, task, settings)]
                except Exception:  # noqa: BLE001 - only the estimate depends on it; the task reports the error
                    found = [False] * len(task.samples(settings))
                jobs += [("truth", 0 if hit else n * px) for hit, n in zip(found, task.samples(settings), strict=True)]
            def work(b, case):
                n = settings.samples_for(b)
                small = [c for c in (settings.trade_counts(b) if settings.draws_trade(case) else ()) if c != n]
                small = small or warm_up(b)
                return b, (n + 1 + sum(small)) * px, len(small) + 2  # the trade points or a warm-up, main, 1 spp

            for case in modes:
                jobs += [work(b, case) for _m in settings.modes for b in settings.backends]
            progress = cli.Progress(jobs, log)
            state = {"job": 0}

            def done(seconds, kind_or_cached, label, total=None):
                counted = kind_or_cached is not True
                progress.finish(state["job"], seconds, label, counted=counted and seconds > 0, total=total)
                state["job"] += 1

            for task in truths:
                start = state["job"]
                part = run_truth_task(stage, task, settings, cache, log, done)
                while state["job"] < start + len(task.samples(settings)):  # a failed task's remaining images
                    done(0.0, True, f"{task.name} FAILED")
                write_json(part, plan.truth_part_path(out_dir, task))
                result.failures += part["failures"]
                result.truth_keys += part["keys"]
            for case in modes:
                part = run_case(stage, case, settings, cache, out_dir, log, done, with_flip)
                write_json(part, plan.case_part_path(out_dir, case))
                result.records += part["records"]
                result.failures += part["failures"]
        if step in ("all", "merge"):
            merged = merge(out_dir, settings, cases, log, seconds=(time.perf_counter() - t0) if step == "all" else None,
                           stage_blend=stage_blend)
            merged.truth_keys, merged.tasks = result.truth_keys, result.tasks
            result = merged
        else:
            result.seconds = time.perf_counter() - t0
    finally:
        remove_scratch()
    return result
