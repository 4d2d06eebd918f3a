"""The comparison set as an Open Job Description job (issue 12): ``farm/comparison.yaml`` passes
``openjd check``, its commands are ones the script accepts, and ``openjd run`` of a tiny job (one case,
ci quality: three truth tasks, one mode task, the merge) makes the report."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from .helpers import import_script

REPO = Path(__file__).resolve().parents[1]
TEMPLATE = REPO / "farm" / "comparison.yaml"


def openjd():
    exe = Path(sys.executable).with_name("openjd")
    return str(exe) if exe.is_file() else shutil.which("openjd")


def _doc():
    return yaml.safe_load(TEMPLATE.read_text())


@pytest.mark.unit
def test_01_template_passes_openjd_check_and_its_path_defaults_are_relative():
    assert openjd(), "openjd-cli is not installed (requirements.txt)"
    proc = subprocess.run([openjd(), "check", str(TEMPLATE)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "passes validation" in proc.stdout, proc.stdout + proc.stderr
    doc = _doc()
    assert doc["specificationVersion"] == "jobtemplate-2023-09"
    params = {p["name"]: p for p in doc["parameterDefinitions"]}
    assert {"LamaRoot", "Python", "Output", "CacheDir", "Quality", "Sets", "CasesPerSet", "Backend"} <= set(params)
    for p in params.values():
        if p["type"] == "PATH" and "default" in p:
            assert not os.path.isabs(p["default"]) and ".." not in Path(p["default"]).parts, p
    steps = {s["name"]: s for s in doc["steps"]}
    assert list(steps) == ["Truth", "Modes", "Merge"]
    assert steps["Modes"]["dependencies"] == [{"dependsOn": "Truth"}]
    assert steps["Merge"]["dependencies"] == [{"dependsOn": "Modes"}]
    for name, step in steps.items():
        args = step["script"]["actions"]["onRun"]["args"]
        assert args[args.index("--step") + 1] == name.lower()
        if name != "Merge":
            tasks = name.rstrip("s") + "Tasks"  # TruthTasks, ModeTasks
            assert args[args.index("--chunk") + 1] == "{{Task.Param.Chunk}}/{{Param." + tasks + "}}"


def _substitute(arg, values):
    return re.sub(r"\{\{\s*(Param|Task\.Param)\.(\w+)\s*\}\}", lambda m: str(values[m.group(2)]), arg)


@pytest.mark.unit
def test_02_every_step_command_is_one_the_script_accepts(tmp_path):
    """The template's arguments with its defaults (and with a tiny job's values) parse: no exit 2 on a farm."""
    cli = import_script("comparison_set")
    doc = _doc()
    defaults = {p["name"]: p.get("default", "") for p in doc["parameterDefinitions"]}
    tiny = dict(defaults, Quality="ci", Sets="ior", Backend="all", Samples="4", Resolution="16", CasesPerSet="1")
    for values in (defaults, tiny):
        values = dict(values, LamaRoot=str(REPO), Output=str(tmp_path / "out"), CacheDir=str(tmp_path / "cache"),
                      Chunk=1)
        for step in doc["steps"]:
            args = [_substitute(a, values) for a in step["script"]["actions"]["onRun"]["args"]]
            assert Path(args[0]) == REPO / "scripts" / "comparison_set.py"
            parsed, settings = cli.parse_args(args[1:])
            assert parsed.step == step["name"].lower() and settings.quality == values["Quality"]
    assert cli.parse_args([_substitute(a, dict(tiny, LamaRoot=str(REPO), Output=str(tmp_path / "o"),
                                                   CacheDir=str(tmp_path / "c"), Chunk=1))
                           for a in doc["steps"][0]["script"]["actions"]["onRun"]["args"][1:]])[1].per_set == 1


@pytest.mark.render
def test_03_openjd_run_renders_truth_and_mode_tasks_then_merges(tmp_path):
    out, cache = tmp_path / "out", tmp_path / "cache"
    cmd = [openjd(), "run", str(TEMPLATE), "-p", f"LamaRoot={REPO}", "-p", f"Python={sys.executable}",
           "-p", f"Output={out}", "-p", f"CacheDir={cache}", "-p", "Quality=ci", "-p", "Sets=ior",
           "-p", "Modes=ROUGH_COATING,PRINCIPLED_COAT", "-p", "Backend=osl", "-p", "TruthTasks=3", "-p", "ModeTasks=1"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "Session ended successfully" in log, log[-4000:]
    assert "Chunks run: 5" in log, log[-2000:]  # three truth tasks, one mode task, the merge
    # Each truth task rendered its own image(s): two seeds and the truth's curve (4 and 16 spp).
    assert len(re.findall(r"GROUND_TRUTH seed0 16 spp: ", log)) == 1
    assert len(re.findall(r"GROUND_TRUTH seed1 16 spp: ", log)) == 1
    assert len(re.findall(r"GROUND_TRUTH trade (4|16) spp: ", log)) == 2
    doc = json.loads((out / "metrics.json").read_text())
    assert not doc["failures"]
    assert sorted((r["mode"], r["backend"]) for r in doc["records"]) == [
        ("GROUND_TRUTH", "osl"), ("PRINCIPLED_COAT", "osl"), ("ROUGH_COATING", "osl")]
    assert (out / "report.md").is_file() and (out / "ior" / "ior_sheet.png").is_file() and (out / "trade.png").is_file()
    assert "What the final quality would cost on a farm" in (out / "report.md").read_text()
    assert doc["farm_estimate"]["truth_tasks"] == 45
    assert len(list(cache.glob("*.json"))) == 4
