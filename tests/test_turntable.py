"""Lookdev turntables: ``scripts/turntable.py`` end to end (issue 5).

The script runs in a subprocess (``sys.executable scripts/turntable.py``,
the bpy-module invocation) so this process's bpy state stays clean; images
and the MP4 are read back in a second subprocess for the same reason. Three
frames at 32x32 with 4 samples keep the whole file well under two minutes on
two cores.
"""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "turntable.py"
EXAMPLES = REPO / "scripts" / "examples"
SPEC = EXAMPLES / "coated_gold.json"
FRAMES = 3
TINY = ["--frames", str(FRAMES), "--resolution", "32", "--samples", "4", "--sheet-frames", "3"]
EXIT_BAD_INPUT, EXIT_RENDER_FAILED = 2, 3

# "Not black": a frame of the lit stage is far brighter than this; a render
# that lost its lights or material reads as ~0.
MIN_MEAN = 0.02

# Reads images with Blender's loaders, prints one JSON object per path.
_PROBE = r"""
import json, sys
import bpy
import numpy as np
out = {}
for path in sys.argv[1:]:
    if path.endswith(".mp4"):
        clip = bpy.data.movieclips.load(path)
        out[path] = {"frames": clip.frame_duration, "size": list(clip.size)}
        continue
    img = bpy.data.images.load(path, check_existing=False)
    px = np.empty(img.size[0] * img.size[1] * 4, dtype=np.float32)
    img.pixels.foreach_get(px)
    rgb = px.reshape(-1, 4)[:, :3]
    out[path] = {"size": list(img.size), "nonfinite": int(np.count_nonzero(~np.isfinite(rgb))),
                 "mean": float(np.nanmean(rgb)), "max": float(np.nanmax(rgb))}
print("PROBE" + json.dumps(out))
"""


def run_turntable(*args, timeout=240):
    proc = subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout)
    proc.log = f"exit {proc.returncode}\n--- stdout\n{proc.stdout}\n--- stderr\n{proc.stderr}"
    return proc


def probe(*paths):
    proc = subprocess.run([sys.executable, "-c", _PROBE, *map(str, paths)],
                          capture_output=True, text=True, timeout=120)
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("PROBE")), None)
    assert proc.returncode == 0 and line, proc.stdout + proc.stderr
    return {Path(k): v for k, v in json.loads(line[len("PROBE"):]).items()}


def frame_png(out, name, frame):
    return out / name / f"{name}.{frame:04d}.png"


@pytest.fixture(scope="module")
def turntable(tmp_path_factory):
    """One full 3-frame turntable of the coated gold example, with EXRs."""
    out = tmp_path_factory.mktemp("turntable")
    proc = run_turntable("--spec", SPEC, "--out", out, "--exr", *TINY)
    assert proc.returncode == 0, proc.log
    return out, proc


@pytest.mark.render
def test_01_frames_exist_nan_free_and_lit(turntable):
    out, proc = turntable
    pngs = [frame_png(out, "coated_gold", f) for f in range(1, FRAMES + 1)]
    exrs = [out / "coated_gold" / "exr" / f"coated_gold.{f:04d}.exr" for f in range(1, FRAMES + 1)]
    for path in pngs + exrs:
        assert path.is_file(), f"{path} missing\n{proc.log}"
    stats = probe(*pngs, *exrs)
    for path, s in stats.items():
        assert s["size"] == [32, 32], path
        assert s["nonfinite"] == 0, f"{path}: {s['nonfinite']} NaN/inf values"
        assert s["mean"] > MIN_MEAN, f"{path} is black: mean {s['mean']:.4f}"
    assert proc.stdout.count("rendered in") == FRAMES
    assert "remaining ~" in proc.stdout  # progress carries an estimate


@pytest.mark.render
def test_02_mp4_has_every_frame(turntable):
    out, _ = turntable
    mp4 = out / "coated_gold" / "coated_gold.mp4"
    assert mp4.is_file()
    assert probe(mp4)[mp4]["frames"] == FRAMES


@pytest.mark.render
def test_03_contact_sheet_written(turntable):
    out, _ = turntable
    sheet = out / "coated_gold" / "coated_gold_sheet.png"
    s = probe(sheet)[sheet]
    assert s["size"][0] > 3 * 32  # three thumbnails side by side
    assert s["mean"] > MIN_MEAN


@pytest.mark.render
def test_04_rerun_skips_existing_frames(turntable):
    """Resume: every frame is on disk, so nothing renders and no file is rewritten."""
    out, _ = turntable
    files = sorted(p for p in (out / "coated_gold").rglob("*") if p.is_file())
    before = {p: p.stat().st_mtime_ns for p in files}
    proc = run_turntable("--spec", SPEC, "--out", out, "--exr", *TINY)
    assert proc.returncode == 0, proc.log
    assert proc.stdout.count("skipped") == FRAMES, proc.log
    assert "rendered in" not in proc.stdout, proc.log
    assert "MP4 up to date" in proc.stdout, proc.log
    assert {p: p.stat().st_mtime_ns for p in files} == before  # frames, EXRs, MP4 and sheet untouched


@pytest.mark.render
def test_05_chunk_renders_only_its_frames(tmp_path):
    proc = run_turntable("--spec", SPEC, "--out", tmp_path, "--chunk", "2/3", *TINY)
    assert proc.returncode == 0, proc.log
    written = sorted(p.name for p in (tmp_path / "coated_gold").glob("*.png"))
    assert written == ["coated_gold.0002.png"], proc.log
    assert not (tmp_path / "coated_gold" / "coated_gold.mp4").exists()  # waits for the other chunks
    assert "MP4 waits for frames 1,3" in proc.stdout, proc.log


@pytest.mark.render
def test_06_bad_spec_unknown_key_exits_bad_input(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"layer": {
        "top": {"dielectric": {"ior": 1.5}},
        "base": {"conductor": {"preset": "gold", "roughnes": 0.2}}}}))
    proc = run_turntable("--spec", bad, "--out", tmp_path / "out", *TINY)
    assert proc.returncode == EXIT_BAD_INPUT, proc.log
    assert "layer.base.conductor.roughnes" in proc.stderr, proc.log
    assert not (tmp_path / "out").exists()


@pytest.mark.render
def test_07_missing_spec_exits_bad_input(tmp_path):
    proc = run_turntable("--spec", tmp_path / "nope.json", "--out", tmp_path, *TINY)
    assert proc.returncode == EXIT_BAD_INPUT, proc.log
    assert "nope.json: spec file not found" in proc.stderr, proc.log


@pytest.mark.render
def test_08_dry_run_renders_nothing(tmp_path):
    specs = [EXAMPLES / n for n in ("coated_gold.json", "car_paint.json", "water_over_skin.json")]
    proc = run_turntable("--spec", *specs, "--out", tmp_path, "--dry-run", "--light-spin", *TINY)
    assert proc.returncode == 0, proc.log
    assert "car_paint [light spin]: render frames 1-3 (3)" in proc.stdout, proc.log
    assert "side-by-side sheet" in proc.stdout
    assert not any(tmp_path.iterdir())


@pytest.mark.render
def test_09_help_explains_exit_codes():
    proc = run_turntable("--help")
    assert proc.returncode == 0, proc.log
    assert "exit codes" in proc.stdout and "--chunk" in proc.stdout


@pytest.mark.unit
def test_10_arguments_after_double_dash_are_the_scripts():
    """``blender -b -P turntable.py -- ARGS`` and ``python turntable.py ARGS`` both reach argparse."""
    spec = importlib.util.spec_from_file_location("turntable_script", SCRIPT)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)  # the script imports bpy only inside main()
    assert script.script_args(["blender", "-b", "-P", str(SCRIPT), "--", "--frames", "3"]) == ["--frames", "3"]
    assert script.script_args([str(SCRIPT), "--frames", "3"]) == ["--frames", "3"]
    assert script.script_args(["blender", "-b", "-P", str(SCRIPT)]) == []
    assert os.path.basename(script.REPO) == REPO.name
