"""The comparison run's summary, findings and Markdown report (bpy-free).

Records are the dicts of ``metrics.json``: one per render, with ``set``,
``case``, ``mode``, ``backend`` ("osl", "native", "eevee"; the ground truth is
"osl") and the metrics of ``lama_lab.metrics``.
"""

import math

from . import comparison as cmp
from . import tradeplot
from .comparison import ALL_MODES, BACKEND_LABELS, BACKENDS, GROUND_TRUTH, LAYER_MODES, MODE_LABELS, PEER, SETS

# The metric the summary ranks modes by. Downsampled RMSE divides the truth's
# per-pixel noise by the block size while keeping errors of shape and colour.
PRIMARY_METRIC = "rmse_down4"
SUMMARY_METRICS = ("rmse", "rmse_down4", "region_mean_rel_error", "mean_rel_error", "flip")
LUMINANCE = (0.2126, 0.7152, 0.0722)


def backend_of(record):
    return record.get("backend") or cmp.TRUTH_BACKEND


def summarize(records):
    """Per mode and backend, means over cases: {mode: {backend: {metric: mean, "seconds": mean, "cases": n}}}."""
    out = {}
    for mode in ALL_MODES + (GROUND_TRUTH,):
        for backend in BACKENDS:
            rs = [r for r in records if r.get("mode") == mode and backend_of(r) == backend and r.get("ok", True)]
            if not rs:
                continue
            row = {"cases": len(rs), "seconds": _mean([r.get("seconds") for r in rs]),
                   "samples": _mean([r.get("samples") for r in rs]),
                   "seconds_per_sample": _mean([r.get("truth_seconds_per_sample" if mode == GROUND_TRUTH
                                                      else "seconds_per_sample") for r in rs])}
            for m in SUMMARY_METRICS:
                row[m] = _mean([r.get(m) for r in rs])
                row["noise_floor_" + m] = _mean([r.get("noise_floor_" + m) for r in rs])
            out.setdefault(mode, {})[backend] = row
    return out


def _records_by_case(records, modes, metric):
    """{(set, case, backend): {mode: record}} of the records of ``modes`` that have ``metric``."""
    by_case = {}
    for r in records:
        if r.get("mode") in modes and r.get(metric) is not None:
            by_case.setdefault((r["set"], r["case"], backend_of(r)), {})[r["mode"]] = r
    return by_case


def findings(records, metric=PRIMARY_METRIC):
    """Cases where a coating mode (or Auto) is less accurate than Fresnel Blend on the same backend
    by more than the truth noise."""
    out = []
    for (set_name, case, backend), modes in _records_by_case(records, ALL_MODES, metric).items():
        fb = modes.get("FRESNEL_BLEND")
        if fb is None:
            continue
        floor = fb.get("noise_floor_" + metric) or 0.0
        for mode in ("ROUGH_COATING", "SMOOTH_COATING", "AUTO"):
            r = modes.get(mode)
            if r is not None and r[metric] - fb[metric] > floor:
                out.append({"set": set_name, "case": case, "backend": backend, "mode": mode, "metric": metric,
                            "error": r[metric], "fresnel_blend_error": fb[metric], "noise_floor": floor})
    return out


def auto_findings(records, metric=PRIMARY_METRIC):
    """Cases where Auto's choice is less accurate than the best explicit mode on the same backend
    by more than the truth noise."""
    out = []
    for (set_name, case, backend), modes in _records_by_case(records, LAYER_MODES, metric).items():
        auto = modes.get("AUTO")
        explicit = {m: r for m, r in modes.items() if m != "AUTO"}
        if auto is None or not explicit:
            continue
        best = min(explicit, key=lambda m: explicit[m][metric])
        floor = auto.get("noise_floor_" + metric) or 0.0
        if auto[metric] - explicit[best][metric] > floor:
            out.append({"set": set_name, "case": case, "backend": backend, "resolved": auto.get("resolved_mode"),
                        "metric": metric, "error": auto[metric], "best_mode": best,
                        "best_error": explicit[best][metric], "noise_floor": floor})
    return out


def _lum(rgb):
    return sum(c * w for c, w in zip(rgb, LUMINANCE, strict=True)) if rgb else None


def backend_comparison(records, metric=PRIMARY_METRIC):
    """Per mode and non-OSL backend: error relative to the OSL implementation's and to the peer's on
    the same backend, and the mean-luminance difference from the OSL image next to the peer's."""
    by = {(r["set"], r["case"], r["mode"], backend_of(r)): r for r in records if r.get("mode") in ALL_MODES}
    out = {}
    for backend in BACKENDS[1:]:
        peer_lum = []
        for (s, c, m, b), r in by.items():
            if m == PEER and b == backend:
                ref = by.get((s, c, PEER, "osl")) or (by.get((s, c, PEER, "native")) if backend == "eevee" else None)
                if ref and r.get("region_mean_rgb") and ref.get("region_mean_rgb"):
                    peer_lum.append(abs(_lum(r["region_mean_rgb"]) / max(_lum(ref["region_mean_rgb"]), 1e-9) - 1))
        for mode in ALL_MODES:
            pairs = [(r, by.get((s, c, m, "osl")), by.get((s, c, PEER, b)))
                     for (s, c, m, b), r in by.items() if m == mode and b == backend]
            pairs = [p for p in pairs if p[1] is not None and p[0].get(metric) is not None]
            if not pairs:
                continue
            mine = _mean([p[0][metric] for p in pairs])
            osl = _mean([p[1][metric] for p in pairs])
            peer = _mean([p[2][metric] for p in pairs if p[2] is not None and p[2].get(metric) is not None])
            lum = _mean([abs(_lum(p[0]["region_mean_rgb"]) / max(_lum(p[1]["region_mean_rgb"]), 1e-9) - 1)
                         for p in pairs if p[0].get("region_mean_rgb") and p[1].get("region_mean_rgb")])
            sps = _mean([p[0].get("seconds_per_sample") for p in pairs])
            sps_osl = _mean([p[1].get("seconds_per_sample") for p in pairs])
            sps_peer = _mean([p[2].get("seconds_per_sample") for p in pairs if p[2] is not None])
            out.setdefault(backend, {})[mode] = {
                "cases": len(pairs), "error": mine, "osl_error": osl, "peer_error": peer,
                "over_osl": mine / osl if osl else None, "over_peer": mine / peer if peer else None,
                "luminance_vs_osl": lum, "peer_luminance_vs_cycles": _mean(peer_lum),
                "seconds_per_sample": sps, "time_over_osl": sps / sps_osl if sps and sps_osl else None,
                "time_over_peer": sps / sps_peer if sps and sps_peer else None,
                "worse_than_fresnel_blend": [f["case"] for f in findings(records) if f["backend"] == backend
                                             and f["mode"] == mode],
            }
    return out


def _mean(values):
    vs = [v for v in values if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)]
    return sum(vs) / len(vs) if vs else None


def _ms(seconds):
    return "–" if seconds is None else f"{1000.0 * seconds:.2f}"


def _fmt(v, digits=4):
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _x(v):
    return "–" if v is None else f"{v:.2f}×"


def _pct(v):
    return "–" if v is None else f"{100 * v:.1f} %"


def farm_text(estimate, measured_on):
    """Markdown lines of a farm estimate (``comparison_plan.farm_estimate``)."""
    if not estimate:
        return ["No per-sample times were measured in this run, so there is no estimate."]
    e = estimate
    lines = [f"From the per-sample times measured in this run ({measured_on}; {e['cases_measured']} of the "
             f"{e['cases']} cases, the others at the mean of their set), scaled to {e['resolution']}² px and "
             f"{e['truth_samples']} spp per truth seed, the modes on {', '.join(e['backends']) or 'no backend'}: "
             f"{e['truth_tasks']} truth tasks "
             f"({e['truth_cpu_hours']:.1f} machine-hours) and {e['mode_tasks']} mode tasks "
             f"({e['mode_cpu_hours']:.1f} machine-hours); the longest task takes "
             f"{e['longest_task_hours']:.2f} h, which bounds the truth step however many machines run it. "
             "Machines like the one that measured (each task runs one process using every core):", "",
             "| machines | truth step | mode step | total |", "|---:|---:|---:|---:|"]
    for r in e["rows"]:
        lines.append(f"| {r['machines']} | {r['truth_hours']:.2f} h | {r['mode_hours']:.2f} h | {r['hours']:.2f} h |")
    lines += ["", "Per-sample time is taken as proportional to the pixel count; the merge takes a minute. "
              "Measured at a small size, the fixed cost of a render call is a larger share than at the target, "
              "so these hours lean high."]
    return lines


def report_markdown(records, failures, settings, sheets, total_seconds, blender_version="", notes=(),
                    plot=None, farm=None, measured_on="this machine", seconds_are_tasks=False):
    """The run's Markdown report: summary per mode and backend, backends against OSL, the trade,
    the truth's noise, findings, per-set tables, failures, the farm estimate.

    ``sheets`` maps set name to the contact sheet's path relative to the report; ``plot`` is the
    trade plot's path relative to the report (or None); ``notes`` are lines said first (a missing
    optional dependency).
    """
    backends = settings.get("backends") or [cmp.TRUTH_BACKEND]
    lines = ["# Lama Layers: comparison set against the geometric ground truth", ""]
    lines.append(f"Quality `{settings.get('quality')}`: {settings.get('resolution')}² px, "
                 f"{settings.get('samples')} spp per mode, truth {settings.get('truth_samples')} spp × "
                 f"{len(settings.get('truth_seeds', ()))} seeds (Cycles OSL); backends "
                 f"{', '.join(BACKEND_LABELS.get(b, b) for b in backends)}; Blender {blender_version}; "
                 + (f"its tasks took {total_seconds / 60:.1f} min in all." if seconds_are_tasks else
                    f"run took {total_seconds / 60:.1f} min."))
    lines.append("")
    for n in notes:
        lines += [f"**Note:** {n}", ""]
    lines.append("Errors are against the ground truth (two-seed average, always rendered by Cycles with OSL), "
                 "over the object's pixels. `noise floor` is the error the truth's own noise gives a perfect "
                 "render (`lama_lab.metrics.noise_floor`): differences below it are not real. Backends: "
                 "**Cycles OSL** renders the exact OSL implementation (CPU, OptiX); **Cycles SVM** the native "
                 "one (CPU and every other GPU); **EEVEE** the native one in EEVEE.")
    lines.append("")
    lines.append("## Summary: error and time per mode and backend, mean over all cases")
    lines.append("")
    summary = summarize(records)
    lines.append("| mode | backend | cases | RMSE | RMSE 4×4 (floor) | mean-luminance error (floor) | mean rel. error "
                 "| FLIP (floor) | seconds | ms per sample | spp |")
    lines.append("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for mode in ALL_MODES:
        for backend, row in summary.get(mode, {}).items():
            lines.append(
                f"| {MODE_LABELS[mode]} | {BACKEND_LABELS[backend]} | {row['cases']} | {_fmt(row['rmse'])} "
                f"| {_fmt(row['rmse_down4'])} ({_fmt(row['noise_floor_rmse_down4'])}) "
                f"| {_fmt(row['region_mean_rel_error'], 4)} ({_fmt(row['noise_floor_region_mean_rel_error'], 4)}) "
                f"| {_fmt(row['mean_rel_error'], 3)} | {_fmt(row['flip'], 3)} ({_fmt(row['noise_floor_flip'], 3)}) "
                f"| {_fmt(row['seconds'], 2)} | {_ms(row['seconds_per_sample'])} | {_fmt(row['samples'], 0)} |")
    for backend, row in summary.get(GROUND_TRUTH, {}).items():
        lines.append(f"| {MODE_LABELS[GROUND_TRUTH]} | {BACKEND_LABELS[backend]} | {row['cases']} | – | – | – | – "
                     f"| – | {_fmt(row['seconds'], 2)} | {_ms(row['seconds_per_sample'])} "
                     f"| {_fmt(row['samples'], 0)} |")
    lines.append("")
    lines.append("`seconds` is the whole render call; `ms per sample` leaves out its fixed cost (scene sync, shader "
                 "compile), measured by a 1-sample render of the same material on the same backend (the truth's "
                 "from its curve's renders). Ground-truth seconds are the original render time of both seeds, "
                 "also when read from the cache. The mode renders carry their own sampling noise too (not in "
                 "the floor).")
    lines.append("")
    comp = backend_comparison(records)
    if comp:
        lines.append("## The native implementation against the exact one")
        lines.append("")
        lines.append("Per mode, mean over the cases both rendered: the native backend's RMSE 4×4 over the OSL "
                     "implementation's and over the Principled coat's on the same backend; its mean luminance "
                     "against the OSL image of the same material, next to how far the Principled coat's moves "
                     "between the same engines (EEVEE against Cycles SVM, SVM against OSL); per-sample time "
                     "over OSL's and over the peer's on the same backend.")
        lines.append("")
        lines.append("| mode | backend | RMSE 4×4 | over OSL | over peer | luminance vs OSL (peer's) "
                     "| ms per sample | time over OSL | time over peer | worse than Fresnel Blend |")
        lines.append("|---|---|---:|---:|---:|---:|---:|---:|---:|---|")
        for backend, modes in comp.items():
            for mode, c in modes.items():
                worse = ", ".join(c["worse_than_fresnel_blend"]) or "none"
                lines.append(f"| {MODE_LABELS[mode]} | {BACKEND_LABELS[backend]} | {_fmt(c['error'])} "
                             f"| {_x(c['over_osl'])} | {_x(c['over_peer'])} | {_pct(c['luminance_vs_osl'])} "
                             f"({_pct(c['peer_luminance_vs_cycles'])}) | {_ms(c['seconds_per_sample'])} "
                             f"| {_x(c['time_over_osl'])} | {_x(c['time_over_peer'])} "
                             f"| {worse if mode in ('ROUGH_COATING', 'SMOOTH_COATING', 'AUTO') else '–'} |")
        lines.append("")
    trade = tradeplot.sentences(records)
    if plot or trade:
        lines.append("## The trade: error against sampling time")
        lines.append("")
        if plot:
            lines += [f"![error against sampling seconds per mode and backend]({plot})", ""]
        lines.append(f"Each mode rendered at {', '.join(str(n) for n in settings.get('trade_samples') or [])} and "
                     f"{settings.get('samples')} spp, the truth (a third seed) at "
                     f"{', '.join(str(n) for n in settings.get('truth_trade_samples') or [])} spp; x is samples × "
                     "the measured seconds per sample, y the RMSE of 4×4 blocks against the truth, mean over the "
                     "cases. A mode's curve flattens at its bias; the truth's keeps falling, and where it reaches "
                     "a mode's plateau is what that accuracy costs by brute force.")
        lines.append("")
        lines += [f"- {t}" for t in trade]
        lines.append("")
    truths = [r for r in records if r.get("mode") == GROUND_TRUTH]
    if truths:
        lines.append("## Ground-truth noise (measured from its two seeds)")
        lines.append("")
        lines.append("`seed-to-seed RMSE` compares the two truth renders pixel by pixel (the figure "
                     "docs/ground_truth.md quotes); the floors are what the two-seed average's own noise adds "
                     "to each error.")
        lines.append("")
        lines.append("| case | spp per seed | seed-to-seed RMSE | floor RMSE | floor RMSE 4×4 | floor mean-lum. | "
                     "floor FLIP | seconds | cached |")
        lines.append("|---|---:|---:|---:|---:|---:|---:|---:|---|")
        for r in truths:
            lines.append(f"| {r['set']}/{r['case']} | {r.get('samples_per_seed')} | {_fmt(r.get('truth_seed_rmse'))} "
                         f"| {_fmt(r.get('noise_floor_rmse'))} | {_fmt(r.get('noise_floor_rmse_down4'))} "
                         f"| {_fmt(r.get('noise_floor_region_mean_rel_error'), 4)} "
                         f"| {_fmt(r.get('noise_floor_flip'), 3)} | {_fmt(r.get('seconds'), 1)} "
                         f"| {'yes' if r.get('cached') else 'no'} |")
        lines.append("")
    found = findings(records)
    lines.append("## Findings: a coating mode less accurate than Fresnel Blend")
    lines.append("")
    if found:
        lines.append(f"Cases where the mode's {PRIMARY_METRIC} exceeds Fresnel Blend's on the same backend by more "
                     "than the noise floor:")
        lines.append("")
        for f in found:
            lines.append(f"- `{f['set']}/{f['case']}` {MODE_LABELS[f['mode']]} ({BACKEND_LABELS[f['backend']]}): "
                         f"{f['error']:.4f} vs Fresnel Blend {f['fresnel_blend_error']:.4f} "
                         f"(floor {f['noise_floor']:.4f})")
    else:
        lines.append("None in this run.")
    lines.append("")
    auto = auto_findings(records)
    lines.append("## Findings: Auto's choice is not the most accurate mode")
    lines.append("")
    if auto:
        for f in auto:
            resolved = " > ".join(MODE_LABELS.get(m, m) for m in (f["resolved"] or []))
            lines.append(f"- `{f['set']}/{f['case']}` Auto ({resolved}, {BACKEND_LABELS[f['backend']]}): "
                         f"{f['error']:.4f} vs {MODE_LABELS[f['best_mode']]} {f['best_error']:.4f} "
                         f"(floor {f['noise_floor']:.4f})")
    else:
        lines.append("None in this run.")
    lines.append("")
    for set_name in SETS:
        rs = [r for r in records if r.get("set") == set_name]
        if not rs:
            continue
        lines.append(f"## Set `{set_name}`")
        lines.append("")
        if set_name in sheets:
            lines.append(f"![{set_name} contact sheet]({sheets[set_name]})")
            lines.append("")
        lines.append("| case | mode | backend | RMSE | RMSE 4×4 | floor | mean-lum. err | mean rel. | FLIP | s |")
        lines.append("|---|---|---|---:|---:|---:|---:|---:|---:|---:|")
        for r in rs:
            if r["mode"] == GROUND_TRUTH:
                continue
            lines.append(f"| {r['case']} | {MODE_LABELS[r['mode']]} | {BACKEND_LABELS[backend_of(r)]} "
                         f"| {_fmt(r.get('rmse'))} | {_fmt(r.get('rmse_down4'))} "
                         f"| {_fmt(r.get('noise_floor_rmse_down4'))} | {_fmt(r.get('region_mean_rel_error'), 3)} "
                         f"| {_fmt(r.get('mean_rel_error'), 3)} | {_fmt(r.get('flip'), 3)} "
                         f"| {_fmt(r.get('seconds'), 2)} |")
        lines.append("")
    lines.append("## What the final quality would cost on a farm")
    lines.append("")
    lines += farm_text(farm, measured_on)
    lines.append("")
    if failures:
        lines.append("## Failures")
        lines.append("")
        for f in failures:
            lines.append(f"- `{f['set']}/{f['case']}` {f['mode']}"
                         + (f" ({BACKEND_LABELS.get(f['backend'], f['backend'])})" if f.get("backend") else "")
                         + f": {f['error']}")
        lines.append("")
    return "\n".join(lines) + "\n"

