"""The turntable as an Open Job Description job (issue 12): ``farm/turntable.yaml`` passes ``openjd check``
and a local ``openjd run`` of a tiny job (two chunk tasks, then the finishing task) makes the sequence."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from lama_lab import images

REPO = Path(__file__).resolve().parents[1]
TEMPLATE = REPO / "farm" / "turntable.yaml"
SPEC = REPO / "scripts" / "examples" / "coated_gold.json"


def openjd():
    exe = Path(sys.executable).with_name("openjd")
    return str(exe) if exe.is_file() else shutil.which("openjd")


@pytest.mark.unit
def test_01_template_passes_openjd_check_and_its_path_defaults_are_relative():
    assert openjd(), "openjd-cli is not installed (requirements.txt)"
    proc = subprocess.run([openjd(), "check", str(TEMPLATE)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "passes validation" in proc.stdout, proc.stdout + proc.stderr
    doc = yaml.safe_load(TEMPLATE.read_text())
    assert doc["specificationVersion"] == "jobtemplate-2023-09"
    params = {p["name"]: p for p in doc["parameterDefinitions"]}
    assert {"Spec", "Quality", "Frames", "OutputDir", "Python", "Chunks"} <= set(params)
    for p in params.values():
        if p["type"] == "PATH" and "default" in p:
            assert not os.path.isabs(p["default"]) and ".." not in Path(p["default"]).parts, p
    steps = {s["name"]: s for s in doc["steps"]}
    assert steps["Finish"]["dependencies"] == [{"dependsOn": "Render"}]
    assert "--finish-only" in steps["Finish"]["script"]["actions"]["onRun"]["args"]
    assert "--no-finish" in steps["Render"]["script"]["actions"]["onRun"]["args"]


@pytest.mark.render
def test_02_openjd_run_renders_two_chunks_then_finishes(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run(
        [openjd(), "run", str(TEMPLATE), "-p", f"LamaRoot={REPO}", "-p", f"Python={sys.executable}",
         "-p", f"Spec={SPEC}", "-p", f"OutputDir={out}", "-p", "Frames=4", "-p", "Chunks=2",
         "-p", "Resolution=16", "-p", "Samples=2"],
        capture_output=True, text=True, timeout=600, cwd=tmp_path)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "Session ended successfully" in log, log
    assert "Chunks run: 3" in log, log  # two render tasks and the finishing task
    assert log.count("rendered in") == 4, log  # every frame once
    assert log.count("coated_gold.mp4 (4 frames") == 1, log  # built by the finishing task only
    folder = out / "coated_gold"
    for f in range(1, 5):
        assert images.readable(str(folder / f"coated_gold.{f:04d}.png"), (16, 16))
    side = json.loads((folder / "coated_gold.json").read_text())
    assert [fr["frame"] for fr in side["spins"]["object"]["frames"]] == [1, 2, 3, 4]
    assert images.read_meta(str(folder / "coated_gold_sheet.png"))["key"] == side["finish_key"]
    # The same job again: every task finds its frames done, the finishing task its outputs current.
    before = {p: p.stat().st_mtime_ns for p in folder.iterdir()}
    proc = subprocess.run(
        [openjd(), "run", str(TEMPLATE), "-p", f"LamaRoot={REPO}", "-p", f"Python={sys.executable}",
         "-p", f"Spec={SPEC}", "-p", f"OutputDir={out}", "-p", "Frames=4", "-p", "Chunks=2",
         "-p", "Resolution=16", "-p", "Samples=2"],
        capture_output=True, text=True, timeout=600, cwd=tmp_path)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "rendered in" not in log and "MP4 up to date" in log, log
    assert {p: p.stat().st_mtime_ns for p in folder.iterdir()} == before
