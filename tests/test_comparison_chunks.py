"""The comparison set as chunks (issue 12): truth tasks and mode tasks run two at a time into one cache and
one output folder, then a merge, give the same metrics.json as a single run -- up to the measured times
(and float rounding: two processes render the same seed ~1e-7 apart)."""

import json
import math
import os
import subprocess
import sys

import pytest

from lama_lab import comparison_plan as plan

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(REPO, "scripts", "comparison_set.py")
ARGS = ["--ci", "--sets", "rough_coat,bumpy_base", "--modes", "ROUGH_COATING,PRINCIPLED_COAT",
        "--backend", "osl,native", "--no-committed-cache"]


def _same(a, b, path="records"):
    """Equal records; floats to 1e-4 relative: Cycles on the CPU renders the same seed to ~1e-7 apart in two
    processes (its threads sum in another order), which the small differences of means amplify."""
    if isinstance(a, float) or isinstance(b, float):
        assert isinstance(a, (int, float)) and isinstance(b, (int, float)), path
        assert math.isclose(a, b, rel_tol=1e-4, abs_tol=1e-6), (path, a, b)
    elif isinstance(a, dict):
        assert isinstance(b, dict) and sorted(a) == sorted(b), (path, sorted(a), sorted(b))
        for k in a:
            _same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{path}[{i}]")
    else:
        assert a == b, (path, a, b)


def _cmd(out, cache, *extra):
    return [sys.executable, SCRIPT, *ARGS, "--out", str(out), "--cache-dir", str(cache), *extra]


def _parallel(cmds, env):
    procs = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO, env=env)
             for c in cmds]
    outs = [p.communicate(timeout=600)[0] for p in procs]
    for p, o in zip(procs, outs, strict=True):
        assert p.returncode == 0, o[-3000:]
    return outs


@pytest.mark.render
def test_01_chunks_run_in_parallel_then_merged_equal_a_single_run(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(tmp))
    single, chunked = tmp_path / "single", tmp_path / "chunked"
    proc = subprocess.run(_cmd(single, tmp_path / "cache_single"), capture_output=True, text=True, timeout=600,
                          cwd=REPO, env=env)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    cache = tmp_path / "cache_chunks"
    truth_logs = _parallel([_cmd(chunked, cache, "--step", "truth", "--chunk", f"{i}/2") for i in (1, 2)], env)
    mode_logs = _parallel([_cmd(chunked, cache, "--step", "modes", "--chunk", f"{i}/2") for i in (1, 2)], env)
    merge = subprocess.run(_cmd(chunked, cache, "--step", "merge"), capture_output=True, text=True, timeout=600,
                           cwd=REPO, env=env)
    assert merge.returncode == 0, merge.stdout[-3000:] + merge.stderr[-3000:]

    a = json.loads((single / "metrics.json").read_text())
    b = json.loads((chunked / "metrics.json").read_text())
    assert not a["failures"] and not b["failures"]
    assert len(a["records"]) == 2 * (1 + 2 * 2)  # two cases: the truth, two modes on two backends
    _same(plan.without_timing(b["records"]), plan.without_timing(a["records"]))
    assert b["settings"] == a["settings"]
    # Each truth image was rendered once, by one of the two truth tasks; the mode tasks rendered none.
    rendered = [k for log in truth_logs for k in log.splitlines() if "GROUND_TRUTH" in k and "spp:" in k]
    assert len(rendered) == 2 * (2 + 2) and not any("cached" in line for line in rendered)
    assert not any("GROUND_TRUTH" in line and "spp:" in line for log in mode_logs for line in log.splitlines())
    parts = sorted(os.listdir(chunked / "parts" / "truth"))
    assert len(parts) == 2 * 3 and len(os.listdir(chunked / "parts" / "cases")) == 2
    truths = [r for r in b["records"] if r["mode"] == "GROUND_TRUTH"]
    assert all(not r["cached"] for r in truths)  # the job rendered them (as the single run did)
    # The same outputs, and nothing left half-written or in the temporary folder.
    files = {os.path.relpath(os.path.join(d, f), single) for d, _, fs in os.walk(single) for f in fs}
    files_b = {os.path.relpath(os.path.join(d, f), chunked) for d, _, fs in os.walk(chunked) for f in fs}
    assert files == files_b
    assert {"report.md", "metrics.json", "trade.png", "rough_coat/rough_coat_sheet.png"} <= files
    assert not [f for f in files_b if ".part" in f]
    assert not [f for f in os.listdir(cache) if f.startswith(".") or ".part" in f]
    assert not [f for f in os.listdir(tmp) if f.startswith("lama_comparison_")]  # every scratch folder removed
    # A merge that meets a part made with other settings refuses it, by name.
    stale = subprocess.run(_cmd(chunked, cache, "--step", "merge", "--samples", "4"), capture_output=True,
                           text=True, timeout=600, cwd=REPO, env=env)
    assert stale.returncode == 1 and "made with other settings (samples" in stale.stdout, stale.stdout[-2000:]


@pytest.mark.render
def test_02_a_truth_whose_materials_changed_after_its_task_is_named_not_reused(blender, tmp_path, monkeypatch):
    """The add-on edited between the truth and the mode step (the working tree of a running job): the mode
    step does not find the truth under its new key and says why, instead of comparing with a stale one."""
    from lama_lab import comparison as cmp
    from lama_lab import comparison_run as run

    settings = cmp.Settings(resolution=16, samples=2, truth_samples=2, sets=("bumpy_base",), modes=("ROUGH_COATING",))
    out, cache = str(tmp_path / "out"), str(tmp_path / "cache")
    assert run.run(out, settings, cache_dir=cache, step="truth", log=lambda m: None).ok
    real = run.truth_description
    monkeypatch.setattr(run, "truth_description", lambda *a, **k: dict(real(*a, **k), materials="changed"))
    result = run.run(out, settings, cache_dir=cache, step="modes", log=lambda m: None)
    (truth,) = [f for f in result.failures if f["mode"] == cmp.GROUND_TRUTH]
    assert "its truth task (bumpy_base.bumpy_gold_smooth_coat.seed0) rendered it under another key" in truth["error"]
    assert [f["mode"] for f in result.failures] == [cmp.GROUND_TRUTH, "ROUGH_COATING"]
