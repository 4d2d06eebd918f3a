"""Planning of the comparison set (bpy-free): cases, tasks, chunks, the merge of parts, the farm estimate."""

import pytest

from lama_lab import comparison as cmp
from lama_lab import comparison_plan as plan
from lama_layers.core.specs import SpecError

pytestmark = pytest.mark.unit


def settings(**kw):
    base = {"resolution": 16, "samples": 4, "truth_samples": 8, "truth_trade_samples": (2, 8)}
    base.update(kw)
    return cmp.Settings(**base).validate()


def test_01_only_picks_cases_by_key_or_name_in_run_order():
    s = settings(sets=("ior", "surface_types"))
    every = plan.select_cases(s)
    assert [c.key for c in every][:2] == ["ior/ior_1.00", "ior/ior_1.50"] and len(every) == 8
    got = plan.select_cases(s, ["car_paint", "ior/ior_2.00", "ior_2.00"])
    assert [c.key for c in got] == ["ior/ior_2.00", "surface_types/car_paint"]  # run order, no duplicate
    with pytest.raises(SpecError, match="not a case of this run.*ior/ior_1.00"):
        plan.select_cases(s, ["thickness_1.00"])  # a case of a set this run does not render
    assert [c.key for c in plan.select_cases(settings(sets=("ior",), per_set=2))] == ["ior/ior_1.00", "ior/ior_1.50"]


def test_02_truth_tasks_are_case_by_seed_plus_the_curve():
    s = settings(sets=("rough_coat", "bumpy_base"))
    tasks = plan.truth_tasks(s, plan.select_cases(s))
    assert [t.name for t in tasks] == [
        "rough_coat.rough_bumpy_coat.seed0", "rough_coat.rough_bumpy_coat.seed1", "rough_coat.rough_bumpy_coat.trade",
        "bumpy_base.bumpy_gold_smooth_coat.seed0", "bumpy_base.bumpy_gold_smooth_coat.seed1",
        "bumpy_base.bumpy_gold_smooth_coat.trade"]
    assert tasks[0].samples(s) == (8,) and tasks[2].samples(s) == (2, 8)
    first = settings(sets=("ior",), trade_per_set=1, trade_samples=(2,))  # preview: the first case of each set
    tasks = plan.truth_tasks(first, plan.select_cases(first))
    assert [t.name for t in tasks if t.seed == "trade"] == ["ior.ior_1.00.trade"] and len(tasks) == 2 * 5 + 1
    cases = plan.select_cases(first)
    assert first.draws_trade(cases[0]) and not first.draws_trade(cases[1])
    assert cmp.settings_for("preview").trade_per_set == 1 and cmp.settings_for("final").trade_per_set is None
    no_curve = settings(sets=("rough_coat",), truth_trade_samples=())
    assert len(plan.truth_tasks(no_curve, plan.select_cases(no_curve))) == 2
    assert plan.mode_tasks(settings(modes=()), plan.select_cases(s)) == []


@pytest.mark.parametrize("text,expected", [("1/1", (1, 1)), ("2/5", (2, 5)), (" 3/3", (3, 3))])
def test_03_parse_chunk(text, expected):
    assert plan.parse_chunk(text) == expected


@pytest.mark.parametrize("text", ["0/2", "3/2", "1/0", "-1/2", "x", "1/2/3", "", "1.5/2"])
def test_04_parse_chunk_refuses(text):
    with pytest.raises(SpecError, match="--chunk"):
        plan.parse_chunk(text)


def test_05_chunks_partition_the_tasks_round_robin():
    tasks = list(range(10))
    for n in (1, 3, 4, 10, 12):
        parts = [plan.chunk(tasks, (i, n)) for i in range(1, n + 1)]
        assert sorted(x for p in parts for x in p) == tasks  # every task exactly once
        assert max(map(len, parts)) - min(map(len, parts)) <= 1  # balanced
    assert plan.chunk(tasks, (2, 4)) == [1, 5, 9]
    assert plan.chunk(tasks, None) == tasks


def _part(s, case, records, failures=()):
    return {"format": plan.PART_FORMAT, "settings": s.to_dict(), "records": records, "failures": list(failures)}


def test_06_merge_orders_by_case_marks_cached_and_reports_missing_or_stale_parts():
    s = settings(sets=("ior",), per_set=3)
    cases = plan.select_cases(s)
    a, b, c = cases
    gt = {"set": "ior", "case": a.name, "mode": cmp.GROUND_TRUTH, "cache_keys": ["k1", "k2"], "cached": True}
    rec_a = {"set": "ior", "case": a.name, "mode": "AUTO", "backend": "osl", "rmse": 0.1}
    rec_b = {"set": "ior", "case": b.name, "mode": "AUTO", "backend": "osl", "rmse": 0.2}
    other = settings(sets=("ior",), per_set=3, samples=3)
    parts = {b.key: _part(s, b, [rec_b]), a.key: _part(s, a, [gt, rec_a]), c.key: _part(other, c, [rec_b])}
    records, failures = plan.merge_parts(s, cases, parts, [{"rendered": ["k2"]}, {"rendered": []}])
    assert [(r["case"], r["mode"]) for r in records] == [(a.name, cmp.GROUND_TRUTH), (a.name, "AUTO"), (b.name, "AUTO")]
    assert records[0]["cached"] is False  # one of its seeds was rendered by this job
    assert len(failures) == 1 and failures[0]["case"] == c.name and "samples" in failures[0]["error"]
    records, failures = plan.merge_parts(s, cases, {a.key: _part(s, a, [gt])})
    assert records[0]["cached"] is True
    assert [f["case"] for f in failures] == [b.name, c.name] and "did not run" in failures[0]["error"]


def test_07_without_timing_keeps_everything_deterministic():
    r = {"mode": "AUTO", "rmse": 0.1, "seconds": 3.0, "seconds_per_sample": 0.01, "cached": True,
         "trade": [{"samples": 2, "error": 0.2, "seconds": 0.02}]}
    assert plan.without_timing([r]) == [{"mode": "AUTO", "rmse": 0.1, "trade": [{"samples": 2, "error": 0.2}]}]


def test_08_lpt_makespan():
    # Longest first: 5 | 4, then 3 to the 4 (7), 3 to the 5 (8), 3 to the 7 -> 10 (the optimum, 5+4 | 3+3+3, is 9).
    assert plan.lpt_makespan([5, 4, 3, 3, 3], 2) == 10
    assert plan.lpt_makespan([5, 4, 3, 3, 3], 1) == 18
    assert plan.lpt_makespan([5, 4, 3], 10) == 5
    assert plan.lpt_makespan([], 4) == 0.0
    with pytest.raises(ValueError):
        plan.lpt_makespan([1], 0)


def test_09_target_counts_per_backend():
    final = cmp.QUALITIES["final"]
    assert plan.target_counts(final, "osl") == [4, 16, 64, 256, 1]
    assert plan.target_counts(final, "eevee") == [4, 16, 64, 1]
    no_trade = dict(final, trade_samples=())
    assert plan.target_counts(no_trade, "native") == [256, 1]
    assert plan.target_counts(dict(no_trade, eevee_trade_samples=()), "eevee") == [1, 64, 1]  # EEVEE warms up


def test_10_farm_estimate_scales_measured_rates_to_the_final_quality():
    px = 24 * 24
    # One measured truth: 1e-6 s per sample-pixel, 0.5 s of fixed cost per render.
    gt = {"set": "ior", "case": "ior_1.00", "mode": cmp.GROUND_TRUTH, "truth_seconds_per_sample": 1e-6 * px,
          "seconds": 2 * (0.5 + 1e-6 * px * 16), "samples_per_seed": 16, "seeds": [0, 1]}
    mode = {"set": "ior", "case": "ior_1.00", "mode": "AUTO", "backend": "osl", "seconds_per_sample": 2e-7 * px,
            "seconds_overhead": 1.0}
    e = plan.farm_estimate([gt, mode], {"resolution": 24})
    final = cmp.QUALITIES["final"]
    seed = 0.5 + 1e-6 * 128 * 128 * 8192
    assert e["cases"] == 15 and e["cases_measured"] == 1 and e["truth_tasks"] == 45 and e["mode_tasks"] == 15
    # The unmeasured cases take the measured one's times (the only one, of its set or not).
    trade = 0.5 * 7 + 1e-6 * 128 * 128 * (1 + 8 + 32 + 128 + 512 + 2048 + 8192)  # a warm-up and the curve's six
    assert e["truth_cpu_hours"] * 3600 == pytest.approx(15 * (2 * seed + trade), rel=1e-9)
    per_mode = 1.0 * 5 + 2e-7 * 128 * 128 * (4 + 16 + 64 + 256 + 1)
    assert e["mode_cpu_hours"] * 3600 == pytest.approx(15 * per_mode, rel=1e-9)
    rows = {r["machines"]: r for r in e["rows"]}
    assert rows[1]["hours"] == pytest.approx(e["truth_cpu_hours"] + e["mode_cpu_hours"])
    assert rows[45]["truth_hours"] == pytest.approx(e["longest_task_hours"])  # one task per machine
    assert rows[4]["hours"] < rows[1]["hours"] / 3
    assert final["truth_samples"] == e["truth_samples"] == 8192
    assert plan.farm_estimate([mode], {"resolution": 24}) is None  # no truth measured
    # Preview draws the truth's curve on the first case of each set only: 15 x 2 seeds + 5 curves.
    assert plan.farm_estimate([gt, mode], {"resolution": 24}, target="preview")["truth_tasks"] == 35


def test_11_settings_refuse_bad_values_with_the_range():
    with pytest.raises(SpecError, match="cases per set must be at least 1"):
        settings(per_set=0)
    with pytest.raises(SpecError, match="cases per set"):
        settings(per_set=-1)
    with pytest.raises(SpecError, match="no set chosen"):
        settings(sets=())
    with pytest.raises(SpecError, match="unknown backend 'gpu'"):
        settings(backends=("gpu",))
    with pytest.raises(SpecError, match="listed twice"):
        settings(backends=("osl", "osl"))
    with pytest.raises(SpecError, match="samples 0 is out of range"):
        settings(samples=0)
    with pytest.raises(SpecError, match="out of range"):
        settings(samples=cmp.MAX_SAMPLES + 1)
    with pytest.raises(SpecError, match="resolution 4"):
        settings(resolution=4)
    with pytest.raises(SpecError, match="trade samples: 8 is out of range"):
        settings(trade_samples=(8,), samples=4)
    assert cmp.settings_for("preview", samples=32).trade_samples == (4, 16)  # the preset's counts below 32
    ci = cmp.settings_for("ci")
    assert ci.trade_counts("osl") == (2, 8) and ci.trade_counts("eevee") == (1, 2)
    assert settings().trade_counts("osl") == ()
