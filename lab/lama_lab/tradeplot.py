"""The speed/accuracy trade of the comparison set: curves, where they flatten, the plot (bpy-free).

Every mode render of a run with trade samples is also rendered at fewer samples
(``Settings.trade_samples``), and the truth once more with an independent seed
at increasing samples (``truth_trade_samples``). Each point is the error
(``rmse_down4`` against the two-seed truth) and the *sampling* seconds: the
sample count times the render's measured seconds per sample (the fixed cost of
a render call -- scene sync, OSL compile -- left out, as it does not grow with
samples or resolution). A curve is the mean over the cases that have all its
points.

A mode's error falls with samples until its bias dominates: its *plateau* is
the error at its most samples, and it *stops improving* at the fewest samples
whose error is within :data:`PLATEAU_TOLERANCE` of that. The truth is unbiased:
its curve keeps falling, and where it crosses a mode's plateau is what the
truth's accuracy costs (beyond its last point it is extrapolated as
error ~ 1/sqrt(seconds), and said so).

:func:`write_plot` draws it with matplotlib (pinned in requirements.txt; the
Agg backend, no display) into a PNG: one panel per backend.
"""

import math

from . import comparison as cmp

METRIC = "rmse_down4"
PLATEAU_TOLERANCE = 0.10
COLORS = {"FRESNEL_BLEND": "#d62728", "ROUGH_COATING": "#1f77b4", "SMOOTH_COATING": "#2ca02c",
          "AUTO": "#9467bd", "PRINCIPLED_COAT": "#ff7f0e"}


def _mean(vs):
    vs = [v for v in vs if isinstance(v, (int, float)) and math.isfinite(v)]
    return sum(vs) / len(vs) if vs else None


def _curve(records):
    """Mean (samples, seconds, error) over ``records`` at the sample counts all of them have."""
    trades = [{p["samples"]: p for p in r.get("trade") or ()} for r in records]
    trades = [t for t in trades if t]
    if not trades:
        return []
    counts = sorted(set.intersection(*(set(t) for t in trades)))
    out = []
    for n in counts:
        sec = _mean([t[n].get("seconds") for t in trades])
        err = _mean([t[n].get("error") for t in trades])
        if sec is not None and err is not None:
            out.append((n, sec, err))
    return out


def curves(records):
    """{"truth": [(samples, seconds, error)], (backend, mode): [...]}: means over the cases whose
    truth has a curve (so every curve averages the same cases)."""
    truths = [r for r in records if r.get("mode") == cmp.GROUND_TRUTH and r.get("trade")]
    cases = {(r["set"], r["case"]) for r in truths}
    out = {"truth": _curve(truths)}
    groups = {}
    for r in records:
        if r.get("mode") in cmp.ALL_MODES and r.get("trade") and (r["set"], r["case"]) in cases:
            groups.setdefault((r.get("backend", "osl"), r["mode"]), []).append(r)
    for k, rs in groups.items():
        c = _curve(rs)
        if c:
            out[k] = c
    return out


def truth_crossing(truth, error):
    """(seconds, extrapolated) at which the truth's curve reaches ``error`` (log-log interpolation);
    its first point's seconds when that is already as accurate (see :func:`analyse`)."""
    if not truth or error is None or error <= 0:
        return None, False
    for i, (_, sec, err) in enumerate(truth):
        if err <= error:
            if i == 0:
                return sec, False
            _, s0, e0 = truth[i - 1]
            f = (math.log(e0) - math.log(error)) / (math.log(e0) - math.log(err)) if e0 != err else 1.0
            return math.exp(math.log(s0) + f * (math.log(sec) - math.log(s0))), False
    _, sec, err = truth[-1]
    return sec * (err / error) ** 2, True


def analyse(found):
    """Per curve: plateau error, where it stops improving, and where the truth crosses it."""
    truth = found.get("truth") or []
    out = {}
    for key, c in found.items():
        if key == "truth" or not c:
            continue
        plateau = c[-1][2]
        stops = next(n for n, _, e in c if e <= plateau * (1.0 + PLATEAU_TOLERANCE))
        seconds, extrapolated = truth_crossing(truth, plateau)
        out[key] = {"plateau_error": plateau, "stops_improving_at": stops, "max_samples": c[-1][0],
                    "seconds_at_plateau": c[-1][1], "seconds_stops": next(s for n, s, _ in c if n == stops),
                    "truth_seconds": seconds, "extrapolated": extrapolated,
                    "truth_first": bool(truth) and truth[0][2] <= plateau}
    return out


def write_plot(records, path, title=None):
    """Draw the trade into ``path`` (PNG); return the path, or None when the run has no curve."""
    found = curves(records)
    backends = [b for b in cmp.BACKENDS if any(isinstance(k, tuple) and k[0] == b for k in found)]
    if not backends:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    facts = analyse(found)
    floor = _mean([r.get("noise_floor_" + METRIC) for r in records if r.get("mode") == cmp.GROUND_TRUTH])
    fig, axes = plt.subplots(1, len(backends), figsize=(5.2 * len(backends), 4.4), squeeze=False, sharey=True)
    truth = found.get("truth") or []
    for ax, backend in zip(axes[0], backends, strict=True):
        if truth:
            ax.plot([p[1] for p in truth], [p[2] for p in truth], "k--", marker="s", ms=4, lw=1.4,
                    label="ground truth (path-traced shells)")
            for n, sec, err in truth:
                ax.annotate(f"{n}", (sec, err), textcoords="offset points", xytext=(4, 4), fontsize=7, color="0.3")
        for mode in cmp.ALL_MODES:
            c = found.get((backend, mode))
            if not c:
                continue
            color = COLORS.get(mode, None)
            ax.plot([p[1] for p in c], [p[2] for p in c], marker="o", ms=4, lw=1.4, color=color,
                    label=cmp.MODE_LABELS[mode].title())
            f = facts[(backend, mode)]
            if f["truth_seconds"] is not None and not f["extrapolated"]:
                ax.plot([f["truth_seconds"]], [f["plateau_error"]], marker="x", ms=7, color=color)
            ax.axhline(f["plateau_error"], color=color, lw=0.6, ls=":")
        if floor:
            ax.axhline(floor, color="0.5", lw=0.8, ls="-.", label="truth noise floor")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("sampling seconds per render (samples x measured s/sample)")
        ax.set_title(cmp.BACKEND_LABELS[backend] + (" (exact OSL)" if backend == "osl" else " (native)"))
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
    axes[0][0].set_ylabel("error: RMSE of 4x4 blocks vs ground truth")
    axes[0][-1].legend(fontsize=7, loc="upper right")
    fig.suptitle(title or "Speed/accuracy: each mode flattens at its bias; x marks where the truth reaches it",
                 fontsize=10)
    fig.tight_layout()
    import os
    import uuid

    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f"{path}.{uuid.uuid4().hex[:8]}.part.png"
    try:
        fig.savefig(tmp, dpi=110)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.remove(tmp)
    return path


def sentences(records):
    """One line per curve for the report: bias, where it stops improving, what the truth pays."""
    found = curves(records)
    facts = analyse(found)
    lines = []
    for backend in cmp.BACKENDS:
        for mode in cmp.ALL_MODES:
            f = facts.get((backend, mode))
            if f is None:
                continue
            if f["truth_seconds"] is None:
                truth = "the truth has no curve in this run"
            elif f["truth_first"]:
                n0, s0, _ = found["truth"][0]
                truth = (f"the truth is as accurate already at its fewest samples ({n0} spp, {s0:.3g} s of "
                         f"sampling; this mode flattens after {f['seconds_stops']:.3g} s)")
            else:
                ratio = f["truth_seconds"] / f["seconds_stops"] if f["seconds_stops"] else None
                truth = (f"the truth reaches that error after {'~' if f['extrapolated'] else ''}"
                         f"{f['truth_seconds']:.3g} s of sampling" + (" (extrapolated)" if f["extrapolated"] else ""))
                if ratio:
                    truth += f", {ratio:.2g}x the {f['seconds_stops']:.3g} s this mode needs to flatten"
            lines.append(f"{cmp.MODE_LABELS[mode].title()} ({cmp.BACKEND_LABELS[backend]}): error "
                         f"{f['plateau_error']:.4f} at {f['max_samples']} spp, within "
                         f"{100 * PLATEAU_TOLERANCE:.0f} % of it from {f['stops_improving_at']} spp; {truth}.")
    return lines
