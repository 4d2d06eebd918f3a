"""Planning of a comparison run (bpy-free): its cases, tasks, chunks, parts, and the farm estimate.

A run is three steps (``scripts/comparison_set.py --step``; ``all`` runs them in order):

``truth``
    one task per case x truth seed (``<set>.<case>.seed0``, ``.seed1``) and, where the
    run draws the speed/accuracy trade, one per case for the truth's own curve
    (``<set>.<case>.trade``: a third seed at increasing samples). Each renders into the
    truth cache -- or finds its key there -- and writes a small part naming its keys.
``modes``
    one task per case (``<set>.<case>``): every mode and the Principled peer on every
    backend, compared with the case's cached truth; writes the case's images and its
    part (its records and failures).
``merge``
    reads the parts and writes ``metrics.json``, the contact sheets, ``report.md`` and
    the trade plot, exactly as a single run does (a single run is these steps in one
    process).

``--chunk I/N`` takes every N-th task of a step starting with the I-th (round robin, so
each chunk gets a mix of cases and seeds), ``--only`` restricts the cases. Parts live in
``<out>/parts/``; they name the settings they were made with, and the merge refuses parts
made with other settings.
"""

import heapq
import os

from . import comparison as cmp
from .comparison import SpecError

STEPS = ("all", "truth", "modes", "merge")
PARTS = "parts"
PART_FORMAT = "lama-comparison-part"
# Fields of a record that measure time or say where it came from: they differ between
# runs of the same settings (everything else is deterministic: fixed seeds, CPU renders).
TIMING_FIELDS = ("seconds", "seconds_overhead", "seconds_per_sample", "cached", "truth_seconds_per_sample",
                 "seconds_per_sample_bound", "gpu")


class TruthTask:
    """One truth task: a case's reference seed (``seed`` an int) or its curve (``seed`` = "trade")."""

    def __init__(self, case, seed):
        self.case, self.seed = case, seed

    @property
    def name(self):
        tail = "trade" if self.seed == "trade" else f"seed{self.seed}"
        return f"{self.case.set}.{self.case.name}.{tail}"

    def samples(self, settings):
        """Sample counts this task renders (one per image)."""
        if self.seed == "trade":
            return tuple(sorted(settings.truth_trade_samples))
        return (settings.truth_samples,)

    def __repr__(self):
        return f"TruthTask({self.name})"


def select_cases(settings, only=None):
    """The run's cases: its sets (first ``per_set`` of each), restricted to ``only``.

    ``only`` names cases as ``set/case`` or a bare case name (unique over all sets).
    """
    cases = cmp.all_cases(settings.sets, settings.per_set)
    if not only:
        return cases
    by_key = {c.key: c for c in cases}
    by_name = {}
    for c in cases:
        by_name.setdefault(c.name, []).append(c)
    chosen = []
    for name in only:
        if name in by_key:
            hit = [by_key[name]]
        elif name in by_name:
            hit = by_name[name]
        else:
            raise SpecError(f"--only {name!r} is not a case of this run; its cases: "
                            f"{', '.join(c.key for c in cases)}")
        for c in hit:
            if c not in chosen:
                chosen.append(c)
    return [c for c in cases if c in chosen]  # the run's order, whatever the order asked


def truth_tasks(settings, cases):
    out = []
    for case in cases:
        out += [TruthTask(case, seed) for seed in settings.truth_seeds]
        if settings.truth_trade_samples and settings.draws_trade(case):
            out.append(TruthTask(case, "trade"))
    return out


def mode_tasks(settings, cases):
    return list(cases) if settings.modes else []


def parse_chunk(text):
    """``"I/N"`` -> (I, N) with 1 <= I <= N; SpecError otherwise."""
    try:
        i, n = (int(x) for x in str(text).split("/"))
    except ValueError:
        raise SpecError(f"--chunk {text!r}: expected I/N, e.g. 2/4") from None
    if n < 1 or not 1 <= i <= n:
        raise SpecError(f"--chunk {text!r}: need 1 <= I <= N")
    return i, n


def chunk(tasks, part):
    """The tasks of chunk ``part`` = (I, N): every N-th task starting with the I-th (None: all)."""
    if part is None:
        return list(tasks)
    i, n = part
    return list(tasks)[i - 1::n]


def truth_part_path(out_dir, task):
    return os.path.join(out_dir, PARTS, "truth", task.name + ".json")


def case_part_path(out_dir, case):
    return os.path.join(out_dir, PARTS, "cases", f"{case.set}.{case.name}.json")


def merge_parts(settings, cases, case_parts, truth_parts=()):
    """Records and failures of a run from its parts, in the order a single run makes them.

    ``case_parts`` maps a case key to the case part's document (or None when missing);
    ``truth_parts`` are the truth parts' documents (they say which truths their task
    rendered, so the merged truth records say ``cached`` as a single run does).
    """
    want = settings.to_dict()
    rendered = set()
    for tp in truth_parts:
        rendered.update(tp.get("rendered", ()))
    records, failures = [], []
    for case in cases:
        part = case_parts.get(case.key)
        if part is None:
            failures.append({"set": case.set, "case": case.name, "mode": "*",
                             "error": "no results: its mode task did not run or did not finish"})
            continue
        if part.get("settings") != want:
            diff = sorted(k for k in set(want) | set(part.get("settings") or {})
                          if (part.get("settings") or {}).get(k) != want.get(k))
            failures.append({"set": case.set, "case": case.name, "mode": "*",
                             "error": f"its part was made with other settings ({', '.join(diff)}): "
                                      "rerun its mode task"})
            continue
        for r in part.get("records", ()):
            r = dict(r)
            if r.get("mode") == cmp.GROUND_TRUTH:
                r["cached"] = not any(k in rendered for k in r.get("cache_keys", ()))
            records.append(r)
        failures.extend(part.get("failures", ()))
    for tp in truth_parts:
        failures.extend(tp.get("failures", ()))
    return records, failures


def without_timing(records):
    """``records`` with the fields that differ between two runs of the same settings removed."""
    out = []
    for r in records:
        r = {k: v for k, v in r.items() if k not in TIMING_FIELDS}
        if "trade" in r:
            r["trade"] = [{k: v for k, v in p.items() if k != "seconds"} for p in r["trade"]]
        out.append(r)
    return out


# -- what a farm would take --------------------------------------------------------------


def lpt_makespan(durations, machines):
    """Wall time of independent tasks on ``machines`` identical machines, longest task first."""
    if machines < 1:
        raise ValueError("machines must be at least 1")
    loads = [0.0] * min(machines, max(1, len(durations)))
    heapq.heapify(loads)
    for d in sorted(durations, reverse=True):
        heapq.heappush(loads, heapq.heappop(loads) + d)
    return max(loads) if durations else 0.0


def _rates(records, resolution, mode):
    """Per-case (seconds per sample-pixel, seconds of fixed cost) measured in this run."""
    px = resolution * resolution
    out = {}
    for r in records:
        if r.get("mode") != mode:
            continue
        sps = r.get("truth_seconds_per_sample" if mode == cmp.GROUND_TRUTH else "seconds_per_sample")
        if not sps:
            continue
        if mode == cmp.GROUND_TRUTH:
            per_seed = (r.get("seconds") or 0.0) / max(1, len(r.get("seeds") or (0, 1)))
            overhead = max(0.0, per_seed - sps * r.get("samples_per_seed", 0))
        else:
            overhead = r.get("seconds_overhead") or 0.0
        out.setdefault((r["set"], r["case"]), []).append((sps / px, overhead))
    return out


def target_counts(quality, backend, trade=True):
    """Sample counts of the renders a mode task makes per mode on ``backend`` at ``quality`` (a
    QUALITIES entry): the trade points (without ``trade``, or none: EEVEE's warm-up render), the
    main render, the 1-sample timing."""
    eevee = backend == "eevee"
    main = quality["eevee_samples" if eevee else "samples"]
    small = [n for n in quality["eevee_trade_samples" if eevee else "trade_samples"] if n != main] if trade else []
    return (small or ([1] if eevee else [])) + [main, 1]


def farm_estimate(records, settings, target="final", machines=(1, 4, 15, 45)):
    """What the ``target`` quality of the whole set would take, from this run's measured times.

    Each truth task at the target takes its case's measured fixed cost plus its measured seconds
    per sample-pixel x samples x pixels; a mode task the same summed over its renders (each mode x
    backend: the trade points or a warm-up, the main render, the 1-sample timing). Cases this run
    did not render take the mean of the measured cases of their set (of all, if none). The truth
    step finishes before the mode step (the job's dependency); each step is scheduled longest task
    first. Returns None when this run measured no truth.
    """
    t = dict(cmp.QUALITIES[target])
    px = t["resolution"] ** 2
    run_px = settings["resolution"] ** 2
    truth = _rates(records, settings["resolution"], cmp.GROUND_TRUTH)
    if not truth:
        return None
    every = [(c.set, c.name) for c in cmp.all_cases()]
    n_trade = t.get("trade_per_set")
    drawn = {(c.set, c.name) for s in cmp.SETS for c in (cmp.cases(s) if n_trade is None else cmp.cases(s)[:n_trade])}
    # Per case: the truth's seed tasks and its curve task (if the target draws it), as measured.
    truth_cost, mode_cost = {}, {}
    for key, entries in truth.items():
        rate, overhead = entries[0]
        truth_cost[key] = [overhead + rate * t["truth_samples"] * px] * len(cmp.TRUTH_SEEDS)
        truth_cost[key].append(overhead * (1 + len(t["truth_trade_samples"]))
                               + rate * px * (1 + sum(t["truth_trade_samples"])))
    for r in records:
        if r.get("mode") in cmp.ALL_MODES and r.get("seconds_per_sample") is not None:
            mode_cost.setdefault((r["set"], r["case"]), []).append(r)

    def fill(cost, zero):
        out = {}
        for key in every:
            if key in cost:
                out[key] = cost[key]
                continue
            same = [v for k, v in cost.items() if k[0] == key[0]] or list(cost.values())
            if not same:
                out[key] = zero
            elif isinstance(zero, list):
                out[key] = [sum(col) / len(same) for col in zip(*same, strict=True)]
            else:
                out[key] = sum(same) / len(same)
        return out

    def mode_task(recs, trade):
        total = 0.0
        for r in recs:
            counts = target_counts(t, r.get("backend", cmp.TRUTH_BACKEND), trade)
            total += ((r.get("seconds_overhead") or 0.0) * len(counts)
                      + r["seconds_per_sample"] / run_px * px * sum(counts))
        return total

    truth_all = fill(truth_cost, [])
    truth_tasks = [d for key, v in truth_all.items() for d in (v if key in drawn else v[:-1])]
    with_trade = {k: mode_task(v, True) for k, v in mode_cost.items()}
    without = {k: mode_task(v, False) for k, v in mode_cost.items()}
    mode_all = {k: (fill(with_trade, 0.0) if k in drawn else fill(without, 0.0))[k] for k in every} if mode_cost else {}
    mode_tasks = [v for v in mode_all.values() if v > 0]
    rows = []
    for n in machines:
        truth_wall = lpt_makespan(truth_tasks, n)
        mode_wall = lpt_makespan(mode_tasks, n) if mode_tasks else 0.0
        rows.append({"machines": n, "truth_hours": truth_wall / 3600, "mode_hours": mode_wall / 3600,
                     "hours": (truth_wall + mode_wall) / 3600})
    return {"target": target, "resolution": t["resolution"], "truth_samples": t["truth_samples"],
            "cases": len(every), "cases_measured": len(truth_cost), "truth_tasks": len(truth_tasks),
            "mode_tasks": len(mode_tasks), "backends": sorted({r.get("backend") for r in records
                                                               if r.get("mode") in cmp.ALL_MODES}),
            "truth_cpu_hours": sum(truth_tasks) / 3600, "mode_cpu_hours": sum(mode_tasks) / 3600,
            "longest_task_hours": max(truth_tasks + mode_tasks) / 3600, "rows": rows}
