"""The comparison set: case table, truth model, peer, sheets, report (unit) and a CI-sized run (render)."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

from lama_lab import cli, metrics, sheets
from lama_lab import comparison as cmp
from lama_lab import comparison_report as report
from lama_layers.core import specs

SCRIPT = os.path.join(REPO, "scripts", "comparison_set.py")


# -- unit: the case table -------------------------------------------------------


@pytest.mark.unit
def test_01_sets_have_the_issue_cases():
    assert cmp.SETS == ("ior", "thickness", "rough_coat", "bumpy_base", "surface_types")
    ior = cmp.cases("ior")
    assert len(ior) >= 5 and ior[0].parameter == 1.0 and ior[-1].parameter == 3.0
    assert all(isinstance(c.template.base, specs.Conductor) and c.template.base.roughness > 0.1 for c in ior)
    th = cmp.cases("thickness")
    assert len(th) >= 5 and th[0].parameter == 1.0 and th[-1].parameter == 3.2
    assert all(isinstance(c.template.base, specs.Diffuse) for c in th)
    red = th[0].template.top.absorption_color
    assert red[0] > red[1] and red[0] > red[2]
    rough = cmp.cases("rough_coat")[0].template
    assert rough.top.bump is not None and rough.top.roughness > rough.base.roughness
    bumpy = cmp.cases("bumpy_base")[0].template
    assert bumpy.base.bump is not None and bumpy.top.bump is None and bumpy.top.roughness == 0.0
    names = [c.name for c in cmp.cases("surface_types")]
    assert names == ["car_paint", "coated_plastic", "coated_rough_conductor"]
    car = cmp.cases("surface_types")[0].template
    assert isinstance(car.base, specs.Layer) and isinstance(car.base.base, specs.Diffuse)  # three levels


@pytest.mark.unit
def test_02_spec_per_mode_sets_every_level():
    car = cmp.cases("surface_types")[0]
    for mode in cmp.LAYER_MODES:
        spec = car.spec(mode)
        assert spec.mode == mode and spec.base.mode == mode
        spec.validate()
    # Auto decides per level: a diffuse base -> Fresnel Blend, a layered (specular) base -> Rough Coating.
    auto = car.spec("AUTO")
    assert specs.resolve_mode(auto) == "ROUGH_COATING" and specs.resolve_mode(auto.base) == "FRESNEL_BLEND"
    with pytest.raises(specs.SpecError, match="mode"):
        car.spec("PRINCIPLED_COAT")


@pytest.mark.unit
def test_03_truth_stack_relative_iors_and_optical_depth():
    stack = cmp.cases("surface_types")[0].truth()
    outer, inner = stack.shells
    assert outer.ior_relative == pytest.approx(1.5) and inner.ior_relative == pytest.approx(1.8 / 1.5)
    assert stack.base_outside_ior == pytest.approx(1.8)
    assert not outer.absorbs and inner.absorbs
    # tau = -ln(c) * d / radius; exp(-tau) = c^(d / radius)
    th = cmp.cases("thickness")[-1]
    (shell,) = th.truth().shells
    for tau, c in zip(shell.optical_depth, th.template.top.absorption_color, strict=True):
        assert math.exp(-tau) == pytest.approx(c ** 3.2)
    # IOR 1: no interface, and the base sees air.
    (s1,) = cmp.cases("ior")[0].truth().shells
    assert not s1.has_interface and cmp.cases("ior")[0].truth().base_outside_ior == 1.0


@pytest.mark.unit
def test_04_shell_densities_subtract_the_enclosing_volume():
    """Cycles adds nested volumes, so an inner shell gets its coefficient minus the outer one's."""
    top = specs.Dielectric(absorption_color=(0.5, 0.5, 0.5))
    mid = specs.Dielectric(ior=1.7, absorption_color=(0.25, 0.5, 0.125))
    spec = specs.Layer(top=top, base=specs.Layer(top=mid, base=specs.Diffuse(), top_thickness=1.0), top_thickness=1.0)
    stack = cmp.truth_stack(spec)
    d = cmp.shell_densities(stack, 0.01)
    ln2 = math.log(2.0)
    assert d[0] == pytest.approx((100 * ln2,) * 3)
    assert d[1] == pytest.approx((100 * ln2, 0.0, 200 * ln2))
    # An inner layer absorbing less than the outer cannot be expressed by adding volumes.
    spec_bad = specs.Layer(top=mid, base=specs.Layer(top=top, base=specs.Diffuse(), top_thickness=1.0),
                           top_thickness=1.0)
    with pytest.raises(specs.SpecError, match="absorbs less"):
        cmp.shell_densities(cmp.truth_stack(spec_bad), 0.01)


@pytest.mark.unit
def test_05_truth_rejects_what_a_shell_cannot_model():
    with pytest.raises(specs.SpecError, match="Dielectric"):
        cmp.truth_stack(specs.Layer(top=specs.Diffuse(), base=specs.Diffuse()))
    with pytest.raises(specs.SpecError, match="top_mix"):
        cmp.truth_stack(specs.Layer(top=specs.Dielectric(), base=specs.Diffuse(), top_mix=0.5))
    with pytest.raises(specs.SpecError, match="layers"):
        cmp.truth_stack(specs.Diffuse())


@pytest.mark.unit
def test_06_principled_peer_matches_gold_and_coat():
    inputs, bumps = cmp.cases("rough_coat")[0].peer()
    # Gold's F0 from its complex IOR equals the Lama conductor's artistic reflectivity default.
    assert inputs["Base Color"] == pytest.approx(specs.Conductor().reflectivity, abs=2e-3)
    assert inputs["Metallic"] == 1.0 and inputs["Coat Weight"] == 1.0 and inputs["Coat IOR"] == 1.5
    assert inputs["Coat Tint"] == pytest.approx(tuple(c ** 2 for c in cmp.PURPLE))  # round trip, d = 1
    assert bumps["Coat Normal"] is not None and bumps["Normal"] is None
    car_inputs, _ = cmp.cases("surface_types")[0].peer()
    assert car_inputs["IOR"] == 1.8 and car_inputs["Coat IOR"] == 1.5 and car_inputs["Metallic"] == 0.0


@pytest.mark.unit
def test_07_fresnel_conductor_limits():
    # k = 0 is a dielectric: F0 = ((n - 1) / (n + 1))^2, and every conductor reflects 1 at grazing.
    assert cmp.fresnel_conductor(1.0, 1.5, 0.0) == pytest.approx(0.04)
    assert cmp.fresnel_conductor(1e-9, 0.2, 3.4) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.unit
def test_08_truth_key_changes_with_every_input():
    base = {"truth": {"a": 1}, "samples": 16, "seed": 0}
    k = cmp.truth_key(base)
    assert k == cmp.truth_key(dict(base))
    assert k != cmp.truth_key(dict(base, seed=1))
    assert k != cmp.truth_key(dict(base, samples=32))


@pytest.mark.unit
def test_09_settings_validate_names():
    s = cmp.settings_for("preview", sets=("ior",), samples=8)
    assert s.samples == 8 and s.sets == ("ior",) and s.truth_samples == cmp.QUALITIES["preview"]["truth_samples"]
    with pytest.raises(specs.SpecError, match="unknown set"):
        cmp.settings_for("preview", sets=("nope",))
    with pytest.raises(specs.SpecError, match="unknown mode"):
        cmp.settings_for("preview", modes=("FRESNEL",))


@pytest.mark.unit
def test_10_report_summary_and_findings():
    recs = [
        {"set": "ior", "case": "a", "mode": "FRESNEL_BLEND", "backend": "osl", "rmse": 0.1, "rmse_down4": 0.02,
         "seconds": 1.0, "noise_floor_rmse_down4": 0.005, "flip": 0.1},
        {"set": "ior", "case": "a", "mode": "ROUGH_COATING", "backend": "osl", "rmse": 0.2, "rmse_down4": 0.05,
         "seconds": 2.0, "noise_floor_rmse_down4": 0.005, "flip": 0.2},
        {"set": "ior", "case": "a", "mode": "GROUND_TRUTH", "seconds": 10.0, "samples": 64},
    ]
    summary = report.summarize(recs)
    assert summary["FRESNEL_BLEND"]["osl"]["rmse"] == 0.1 and summary["ROUGH_COATING"]["osl"]["seconds"] == 2.0
    assert set(summary["GROUND_TRUTH"]) == {"osl"}  # a record without a backend is the truth's, Cycles OSL
    found = report.findings(recs)
    assert [(f["mode"], f["case"], f["backend"]) for f in found] == [("ROUGH_COATING", "a", "osl")]
    recs.append({"set": "ior", "case": "a", "mode": "AUTO", "backend": "osl", "rmse_down4": 0.02,
                 "noise_floor_rmse_down4": 0.005, "resolved_mode": ["FRESNEL_BLEND"]})
    assert report.auto_findings(recs) == []  # Auto picked the best mode
    recs[-1]["rmse_down4"] = 0.04
    (auto,) = report.auto_findings(recs)
    assert auto["best_mode"] == "FRESNEL_BLEND" and auto["error"] == 0.04
    md = report.report_markdown(recs, [], cmp.settings_for("ci").to_dict(), {"ior": "ior/ior_sheet.png"}, 60.0,
                                "5.0.1")
    assert "| ROUGH COATING | Cycles OSL |" in md and "ior/ior_sheet.png" in md and "Findings" in md
    assert "What the final quality would cost" in md


@pytest.mark.unit
def test_10b_findings_and_backend_comparison_stay_within_a_backend():
    """A native Rough Coating is compared with native Fresnel Blend and with the OSL Rough Coating."""
    def rec(mode, backend, err, lum=0.5, sps=0.01):
        return {"set": "ior", "case": "a", "mode": mode, "backend": backend, "rmse_down4": err,
                "noise_floor_rmse_down4": 0.001, "region_mean_rgb": [lum] * 3, "seconds_per_sample": sps}

    recs = [rec("FRESNEL_BLEND", "osl", 0.10), rec("ROUGH_COATING", "osl", 0.02),
            rec("FRESNEL_BLEND", "native", 0.03), rec("ROUGH_COATING", "native", 0.04, lum=0.55, sps=0.02),
            rec("PRINCIPLED_COAT", "osl", 0.08), rec("PRINCIPLED_COAT", "native", 0.08, sps=0.01),
            rec("PRINCIPLED_COAT", "eevee", 0.09, lum=0.6), rec("ROUGH_COATING", "eevee", 0.05, lum=0.52)]
    # Native Rough Coating (0.04) is worse than native Fresnel Blend (0.03), not than the OSL one (0.10).
    assert [(f["mode"], f["backend"]) for f in report.findings(recs)] == [("ROUGH_COATING", "native")]
    comp = report.backend_comparison(recs)
    rc = comp["native"]["ROUGH_COATING"]
    assert rc["over_osl"] == pytest.approx(2.0) and rc["over_peer"] == pytest.approx(0.5)
    assert rc["luminance_vs_osl"] == pytest.approx(0.1) and rc["time_over_peer"] == pytest.approx(2.0)
    assert rc["worse_than_fresnel_blend"] == ["a"]
    ev = comp["eevee"]["ROUGH_COATING"]
    assert ev["luminance_vs_osl"] == pytest.approx(0.04) and ev["peer_luminance_vs_cycles"] == pytest.approx(0.2)
    md = report.report_markdown(recs, [], dict(cmp.settings_for("ci").to_dict(), backends=["osl", "native"]), {},
                                1.0)
    assert "The native implementation against the exact one" in md and "| ROUGH COATING | Cycles SVM | 0.0400 |" in md


@pytest.mark.unit
def test_11_progress_estimates_remaining_time():
    lines = []
    p = cli.Progress([("truth", 1000), ("truth", 0), ("osl", 10), ("eevee", 10), ("osl", 25)], lines.append)
    p.finish(0, p.OVERHEAD + 10.0, "truth")
    assert p.rate("truth") == pytest.approx(0.01)
    p.finish(1, 0.0, "cached truth", counted=False)  # no work: costs nothing, changes no rate
    assert p.rate("truth") == pytest.approx(0.01)
    p.finish(2, p.OVERHEAD + 1.0, "osl")
    assert p.rate("osl") == pytest.approx(0.1)
    assert p.rate("eevee") == p.PRIOR["eevee"] and p.rate("native") == p.PRIOR["mode"]  # priors until measured
    assert "[3/5]" in lines[-1]
    assert p.remaining(3) == pytest.approx(2 * p.OVERHEAD + p.PRIOR["eevee"] * 10 + 0.1 * 25)
    # A job of several render calls pays the fixed cost of each; its measured total, not its main render,
    # teaches the rate.
    q = cli.Progress([("native", 10, 3), ("native", 10, 3)], lines.append)
    assert q.remaining(1) == pytest.approx(3 * q.OVERHEAD + q.PRIOR["mode"] * 10)
    q.finish(0, 1.0, "native", total=3 * q.OVERHEAD + 2.0)
    assert q.rate("native") == pytest.approx(0.2) and "native: 1.0 s" in lines[-1]


@pytest.mark.unit
def test_14_script_argv_for_blender_and_python():
    import importlib.util

    spec = importlib.util.spec_from_file_location("comparison_set", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    args = mod.cli.script_args
    assert args(["/opt/blender/blender", "-b", "--python-exit-code", "1", "-P", SCRIPT, "--", "--ci"], SCRIPT) \
        == ["--ci"]
    assert args([SCRIPT, "--ci", "--out", "x"], SCRIPT) == ["--ci", "--out", "x"]
    assert args(["blender", "-b", "-P", SCRIPT], SCRIPT) == []


@pytest.mark.unit
def test_14b_parse_args_fills_the_settings(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("comparison_set", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = ["--out", str(tmp_path / "o"), "--cache-dir", str(tmp_path / "c")]
    args, settings = mod.parse_args(["--ci", "--sets", "ior,thickness", "--modes", "auto,principled_coat", *out])
    assert settings.sets == ("ior", "thickness") and settings.modes == ("AUTO", "PRINCIPLED_COAT")
    assert settings.per_set == 1 and settings.backends == cmp.DEFAULT_BACKENDS and args.step == "all"
    assert settings.trade_samples == cmp.QUALITIES["ci"]["trade_samples"]
    args, truth_only = mod.parse_args(["--truth-only", *out])
    assert args.step == "truth" and truth_only.quality == "preview" and truth_only.per_set is None
    _, s = mod.parse_args(["--quality", "ci", "--cases-per-set", "all", "--backend", "all", "--no-trade", *out])
    assert s.per_set is None and s.backends == cmp.BACKENDS and s.trade_samples == () == s.truth_trade_samples
    args, s = mod.parse_args(["--step", "truth", "--chunk", "2/3", "--samples=", "--resolution=", *out])
    assert args.chunk == (2, 3) and s.samples == cmp.QUALITIES["preview"]["samples"]
    args, _ = mod.parse_args(["--ci", "--only", "ior_1.00", "surface_types/car_paint", *out])
    assert [c.key for c in args.cases] == ["ior/ior_1.00", "surface_types/car_paint"]
    with pytest.raises(SystemExit):  # pruning after a partial run would delete truths other runs use
        mod.parse_args(["--prune-cache", "--sets", "ior", *out])


@pytest.mark.bpy
def test_15_truth_cache_lookup_store_prune(blender, tmp_path):
    from lama_lab.comparison_cache import TruthCache

    committed, local = tmp_path / "committed", tmp_path / "local"
    committed.mkdir()
    (committed / "k1.exr").write_bytes(b"x")
    (committed / "k1.json").write_text('{"seconds": 2.0}')
    (committed / "k3.exr").write_bytes(b"partial")  # no .json: an interrupted store, not an entry
    cache = TruthCache(str(local), [str(committed)])
    assert cache.lookup("k1")[1] == {"seconds": 2.0}
    assert cache.lookup("k3") is None
    src = tmp_path / "render.exr"
    src.write_bytes(b"y")
    cache.store("k2", str(src), {"seconds": 1.0})
    assert cache.lookup("k2")[0] == str(local / "k2.exr")
    cache.store("k4", str(src), {"seconds": 1.0})
    assert cache.prune({"k2"}) == ["k4"]
    assert sorted(os.listdir(local)) == ["k2.exr", "k2.json"] and (committed / "k1.exr").exists()
    (local / "k5.json").write_text("{not json")  # a torn write by another tool: not an entry
    (local / "k5.exr").write_bytes(b"z")
    assert cache.lookup("k5") is None


@pytest.mark.bpy
def test_16_truth_cache_filled_by_parallel_writers_is_never_torn(blender, tmp_path):
    """Several processes store into one cache folder at once: unique temporary names, renames, the .json last."""
    import threading

    from lama_lab.comparison_cache import TruthCache

    src = tmp_path / "render.exr"
    src.write_bytes(b"x" * 200_000)
    cache = TruthCache(str(tmp_path / "cache"))
    errors = []

    def writer(i):
        try:
            for k in range(20):
                cache.store(f"key{k % 4}", str(src), {"writer": i, "k": k})
                hit = cache.lookup(f"key{k % 4}")
                assert hit is not None and os.path.getsize(hit[0]) == 200_000
        except Exception as e:  # noqa: BLE001 - collected for the assertion below
            errors.append(e)

    threads = [threading.Thread(target=writer, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert sorted(os.listdir(tmp_path / "cache")) == sorted(f"key{k}.{e}" for k in range(4) for e in ("exr", "json"))


# -- render: a CI-sized run of the script ------------------------------------------


def _run_script(out, cache, *extra, timeout=1200):
    # the timeout guards against a hang, not the speed: the CI run (truths rendered afresh) takes about 220 s on an
    # idle 2-core machine and ran past 300 s on one shared with another render (three errors in the clean-clone CI)
    cmd = [sys.executable, SCRIPT, "--ci", "--out", str(out), "--cache-dir", str(cache), "--no-committed-cache", *extra]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=REPO)
    return proc


@pytest.fixture(scope="module")
def ci_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("comparison")
    out, cache = root / "out", root / "cache"
    proc = _run_script(out, cache, "--backend", "osl")
    return proc, out, cache


@pytest.mark.render
def test_20_ci_run_succeeds_and_writes_every_output(ci_run):
    proc, out, _ = ci_run
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "remaining ~" in proc.stdout  # progress per render
    doc = json.loads((out / "metrics.json").read_text())
    recs = doc["records"]
    assert not doc["failures"]
    for set_name in cmp.SETS:
        case = cmp.cases(set_name)[0]
        modes = {r["mode"] for r in recs if r["set"] == set_name and r["case"] == case.name}
        assert modes == set(cmp.ALL_MODES) | {cmp.GROUND_TRUTH}, set_name
        assert (out / set_name / f"{set_name}_sheet.png").is_file()
        assert (out / set_name / f"{set_name}_diff_sheet.png").is_file()
        for mode in modes - {cmp.GROUND_TRUTH}:
            assert (out / set_name / case.name / f"{mode}.osl.exr").is_file()
            assert (out / set_name / case.name / f"{mode}.osl.png").is_file()
            assert (out / set_name / case.name / f"{mode}.osl.diff.png").is_file()
        assert (out / set_name / case.name / "GROUND_TRUTH.exr").is_file()
    report = (out / "report.md").read_text().splitlines()
    assert sum(line.startswith("| FRESNEL BLEND | Cycles OSL |") for line in report) == 1  # one row per mode
    assert (out / "trade.png").is_file() and "trade.png" in "\n".join(report)
    for r in recs:
        assert {"set", "case", "mode", "backend", "seconds", "samples"} <= set(r)
        assert [p["samples"] for p in r["trade"]] == ([4, 16] if r["mode"] == cmp.GROUND_TRUTH else [2, 8])
        if r["mode"] != cmp.GROUND_TRUTH:
            for k in ("rmse", "mean_rel_error", "flip", "noise_floor_rmse"):
                assert isinstance(r[k], float) and math.isfinite(r[k]), (r["mode"], k)
            assert r["trade"][-1]["error"] == pytest.approx(r["rmse_down4"])  # the main render is the last point
    assert doc["summary"]["ROUGH_COATING"]["osl"]["cases"] == len(cmp.SETS)
    assert doc["farm_estimate"]["cases"] == 15 and doc["farm_estimate"]["rows"][0]["machines"] == 1


@pytest.mark.render
def test_21_images_parse_nan_free_and_metrics_use_a_different_truth(blender, ci_run):
    """The error is computed against the truth file, and that truth is not the mode's own image."""
    from lama_lab import render

    proc, out, _ = ci_run
    assert proc.returncode == 0
    recs = json.loads((out / "metrics.json").read_text())["records"]
    for set_name in cmp.SETS:
        case_dir = out / set_name / cmp.cases(set_name)[0].name
        truth = render.read_exr(str(case_dir / "GROUND_TRUTH.exr"))
        seed0 = render.read_exr(str(case_dir / "GROUND_TRUTH_seed0.exr"))
        seed1 = render.read_exr(str(case_dir / "GROUND_TRUTH_seed1.exr"))
        assert not np.array_equal(seed0, seed1), "the two truth seeds must differ (noise floor)"
        np.testing.assert_allclose(truth, (seed0 + seed1) / 2, atol=1e-6)
        mask = sheets.read_png(str(case_dir / "mask.png"))[..., 0] > 127
        assert 0 < mask.sum() < mask.size
        for r in recs:
            if r["set"] != set_name or r["mode"] == cmp.GROUND_TRUTH:
                continue
            img = render.read_exr(str(case_dir / f"{r['mode']}.{r['backend']}.exr"))
            assert np.isfinite(img).all()
            assert not np.array_equal(img[..., :3], truth[..., :3])
            assert r["rmse"] > 0.0
            assert metrics.rmse(img, truth, mask) == pytest.approx(r["rmse"], rel=1e-5)
        sheet = sheets.read_png(str(out / set_name / f"{set_name}_sheet.png"))
        assert 5 < sheet.mean() < 250  # neither black nor blown out


@pytest.mark.render
def test_22_second_run_reuses_cached_truths(ci_run, tmp_path):
    proc, out, cache = ci_run
    assert proc.returncode == 0
    again = _run_script(tmp_path / "again", cache, "--sets", "rough_coat", "--modes", "PRINCIPLED_COAT")
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    recs = json.loads((tmp_path / "again" / "metrics.json").read_text())["records"]
    (truth,) = [r for r in recs if r["mode"] == cmp.GROUND_TRUTH]
    first = [r for r in json.loads((out / "metrics.json").read_text())["records"]
             if r["mode"] == cmp.GROUND_TRUTH and r["set"] == "rough_coat"][0]
    assert truth["cached"] and truth["cache_keys"] == first["cache_keys"]
    assert "(cached)" in again.stdout


@pytest.mark.render
def test_23_failed_case_is_reported_and_run_continues(blender, tmp_path, monkeypatch):
    """A mode that raises is listed in failures; the others are still rendered; the result is not ok."""
    from lama_lab import comparison_run as bc

    def broken(stage, case, mode):
        raise RuntimeError("broken on purpose")

    monkeypatch.setattr(bc, "setup_mode", broken)
    settings = cmp.Settings(resolution=16, samples=2, truth_samples=2, sets=("bumpy_base",),
                            modes=("FRESNEL_BLEND", cmp.PEER))
    result = bc.run(str(tmp_path / "out"), settings, cache_dir=None, log=lambda m: None)
    assert not result.ok
    assert [(f["mode"], f["error"]) for f in result.failures] == [("FRESNEL_BLEND", "RuntimeError: broken on purpose")]
    assert {r["mode"] for r in result.records} == {cmp.PEER, cmp.GROUND_TRUTH}
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert doc["failures"][0]["mode"] == "FRESNEL_BLEND"
    assert "broken on purpose" in (tmp_path / "out" / "report.md").read_text()
