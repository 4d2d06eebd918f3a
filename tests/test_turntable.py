"""Lookdev turntables: ``scripts/turntable.py`` end to end (issues 5, 11, 12, 13).

The script runs in subprocesses (``sys.executable scripts/turntable.py``, the bpy-module
invocation) so this process's bpy state stays clean; frames are read back with Blender's
OpenImageIO (no bpy) and the MP4s by Blender's movie reader in a probe subprocess. Renders are
16-32 px with 2-4 samples and a fixed seed. The bad-input table runs ``main()`` in this process:
every option is checked before bpy is imported.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lama_lab import cli, images
from lama_lab import lookdev_plan as plan

from .helpers import import_script

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "turntable.py"
EXAMPLES = REPO / "scripts" / "examples"
SPEC = EXAMPLES / "coated_gold.json"
FRAMES = 3
TINY = ["--frames", str(FRAMES), "--resolution", "32", "--samples", "4", "--sheet-frames", "3"]
MICRO = ["--resolution", "16", "--samples", "2"]
EXIT_BAD_INPUT, EXIT_RENDER_FAILED = 2, 3

# "Not black": a frame of the lit stage is far brighter than this; a render that lost its lights
# or material reads as ~0.
MIN_MEAN = 0.02

# Counts the frames of movies with Blender's movie reader; prints one JSON object.
_PROBE = r"""
import json, sys
import bpy
out = {}
for path in sys.argv[1:]:
    clip = bpy.data.movieclips.load(path)
    out[path] = {"frames": clip.frame_duration, "size": list(clip.size)}
print("PROBE" + json.dumps(out))
"""

# A .blend with an asset (a 2 m monkey off the origin, subdivided), a camera on it and a material.
_MAKE_BLEND = r"""
import sys
import bpy
from mathutils import Vector
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.mesh.primitive_monkey_add(size=2.0, location=(3.0, 1.0, 0.5))
monkey = bpy.context.active_object
monkey.name = "Suzanne"
monkey.modifiers.new("subsurf", "SUBSURF").levels = 1
monkey.data.materials.append(bpy.data.materials.new("Émail vert 緑"))
cam = bpy.data.objects.new("ShotCam", bpy.data.cameras.new("ShotCam"))
bpy.context.scene.collection.objects.link(cam)
cam.location = (3.0, -6.0, 2.0)
cam.rotation_euler = (Vector((3.0, 1.0, 0.5)) - cam.location).to_track_quat("-Z", "Y").to_euler()
cam.data.lens = 35.0
bpy.ops.wm.save_as_mainfile(filepath=sys.argv[-1])
"""


def run_turntable(*args, timeout=240, env=None):
    proc = subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout, env=env)
    proc.log = f"exit {proc.returncode}\n--- stdout\n{proc.stdout}\n--- stderr\n{proc.stderr}"
    return proc


def probe(*paths):
    proc = subprocess.run([sys.executable, "-c", _PROBE, *map(str, paths)], capture_output=True, text=True,
                          timeout=120)
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("PROBE")), None)
    assert proc.returncode == 0 and line, proc.stdout + proc.stderr
    return {Path(k): v for k, v in json.loads(line[len("PROBE"):]).items()}


def frame_png(out, name, frame, suffix=""):
    return out / name / f"{name}{suffix}.{frame:04d}.png"


def tmp_env(folder):
    folder.mkdir(parents=True, exist_ok=True)
    return {**os.environ, "TMPDIR": str(folder)}


def mtimes(folder):
    return {p: p.stat().st_mtime_ns for p in sorted(Path(folder).rglob("*")) if p.is_file()}


def no_leftovers(folder):
    return [p for p in Path(folder).rglob("*") if ".part" in p.name]


@pytest.fixture(scope="module")
def turntable(tmp_path_factory):
    """One full 3-frame turntable of the coated gold example, with EXRs."""
    root = tmp_path_factory.mktemp("turntable")
    out = root / "out"
    proc = run_turntable("--spec", SPEC, "--out", out, "--exr", *TINY, env=tmp_env(root / "tmp"))
    assert proc.returncode == 0, proc.log
    return out, proc, root / "tmp"


@pytest.fixture(scope="module")
def asset_blend(tmp_path_factory):
    path = tmp_path_factory.mktemp("asset") / "asset.blend"
    proc = subprocess.run([sys.executable, "-c", _MAKE_BLEND, str(path)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and path.is_file(), proc.stdout + proc.stderr
    return path


# -- a full turntable --------------------------------------------------------------------------------


@pytest.mark.render
def test_01_frames_exist_nan_free_lit_and_keyed(turntable):
    out, proc, _ = turntable
    pngs = [frame_png(out, "coated_gold", f) for f in range(1, FRAMES + 1)]
    exrs = [out / "coated_gold" / "exr" / f"coated_gold.{f:04d}.exr" for f in range(1, FRAMES + 1)]
    keys = set()
    for path in pngs + exrs:
        assert path.is_file(), f"{path} missing\n{proc.log}"
        px = images.read(str(path))
        assert px.shape[:2] == (32, 32), path
        assert np.isfinite(px).all(), f"{path}: NaN/inf values"
        assert px[..., :3].mean() > MIN_MEAN, f"{path} is black"
        meta = images.read_meta(str(path))
        assert json.loads(meta["record"])["seconds"] > 0
        keys.add((path.stem.split(".")[-1], meta["key"]))
    assert len({k for _, k in keys}) == FRAMES  # one key per frame, shared by its PNG and EXR
    assert proc.stdout.count("rendered in") == FRAMES
    assert "remaining ~" in proc.stdout  # progress carries an estimate


@pytest.mark.render
def test_02_mp4_has_every_frame(turntable):
    out, _, _ = turntable
    mp4 = out / "coated_gold" / "coated_gold.mp4"
    assert probe(mp4)[mp4]["frames"] == FRAMES


@pytest.mark.render
def test_03_contact_sheet_and_sidecar(turntable):
    out, _, _ = turntable
    sheet = out / "coated_gold" / "coated_gold_sheet.png"
    px = images.read(str(sheet))
    assert px.shape[1] > 3 * 32 and px[..., :3].mean() > MIN_MEAN  # three thumbnails side by side
    side = json.loads((out / "coated_gold" / "coated_gold.json").read_text(encoding="utf-8"))
    assert side["finish_key"] == images.read_meta(str(sheet))["key"]
    assert side["label"] == "coated_gold" and side["mode"] == "ROUGH COATING"
    assert side["engine"] == "Cycles" and side["implementation"] == "OSL (exact)" and side["devices"] == ["CPU"]
    assert side["blender"].startswith("5.")
    assert side["material"]["spec"]["layer"]["base"]["conductor"]["preset"] == "gold"
    assert len(side["material_fingerprint"]) == 64 and len(side["render_fingerprint"]) == 64
    assert side["settings"]["resolution"] == [32, 32] and side["settings"]["samples"] == 4
    frames = side["spins"]["object"]["frames"]
    assert [f["frame"] for f in frames] == [1, 2, 3] and all(f["seconds"] > 0 for f in frames)
    assert frames[1]["png"] == "coated_gold.0002.png" and frames[1]["angle"] == pytest.approx(120.0)


@pytest.mark.render
def test_04_rerun_skips_done_frames_and_rewrites_nothing(turntable):
    out, _, _ = turntable
    before = mtimes(out / "coated_gold")
    proc = run_turntable("--spec", SPEC, "--out", out, "--exr", *TINY)
    assert proc.returncode == 0, proc.log
    assert proc.stdout.count("skipped") == FRAMES, proc.log
    assert "rendered in" not in proc.stdout, proc.log
    assert "MP4 up to date" in proc.stdout, proc.log
    assert mtimes(out / "coated_gold") == before  # frames, EXRs, MP4, sheet and sidecar untouched


@pytest.mark.render
def test_05_temporary_folders_are_removed(turntable):
    _, _, tmp = turntable
    assert not list(tmp.glob("lama_tt_*"))
    assert not no_leftovers(turntable[0])


# -- resume and stale frames (issue 12) -----------------------------------------------------------------


@pytest.mark.render
def test_06_truncated_empty_and_stale_frames_are_rerendered(turntable, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(turntable[0], out)
    f2, f3 = frame_png(out, "coated_gold", 2), frame_png(out, "coated_gold", 3)
    f2.write_bytes(f2.read_bytes()[:200])  # truncated
    f3.write_bytes(b"")  # 0 bytes, as a full disk leaves it
    mp4 = out / "coated_gold" / "coated_gold.mp4"
    old_mp4 = mp4.stat().st_mtime_ns
    proc = run_turntable("--spec", SPEC, "--out", out, "--exr", *TINY)
    assert proc.returncode == 0, proc.log
    assert proc.stdout.count("rendered in") == 2 and "frame 1/3 skipped" in proc.stdout, proc.log
    assert "re-render (unreadable coated_gold.0002.png)" in proc.stdout, proc.log
    assert mp4.stat().st_mtime_ns != old_mp4 and probe(mp4)[mp4]["frames"] == FRAMES
    # Other settings: every frame is stale and re-rendered, and the MP4 follows.
    proc = run_turntable("--spec", SPEC, "--out", out, "--exr", *TINY[:-4], "--samples", "3", "--sheet-frames", "3")
    assert proc.returncode == 0, proc.log
    assert proc.stdout.count("rendered in") == FRAMES
    assert proc.stdout.count("made with other settings or another material") == FRAMES
    side = json.loads((out / "coated_gold" / "coated_gold.json").read_text())
    assert side["settings"]["samples"] == 3


@pytest.mark.render
def test_07_fewer_smaller_frames_are_not_taken_from_a_longer_run(tmp_path):
    """The issue's reproduction: --frames 4 --resolution 32, then --frames 2 --resolution 16 skipped all."""
    proc = run_turntable("--spec", SPEC, "--out", tmp_path, "--frames", "4", "--resolution", "32", "--samples", "2")
    assert proc.returncode == 0, proc.log
    proc = run_turntable("--spec", SPEC, "--out", tmp_path, "--frames", "2", "--resolution", "16", "--samples", "2")
    assert proc.returncode == 0, proc.log
    assert proc.stdout.count("rendered in") == 2, proc.log
    mp4 = tmp_path / "coated_gold" / "coated_gold.mp4"
    assert probe(mp4)[mp4] == {"frames": 2, "size": [16, 16]}


@pytest.mark.render
def test_08_chunk_renders_only_its_frames_and_finish_only_checks(tmp_path):
    proc = run_turntable("--spec", SPEC, "--out", tmp_path, "--chunk", "2/3", *TINY)
    assert proc.returncode == 0, proc.log
    written = sorted(p.name for p in (tmp_path / "coated_gold").glob("*.png"))
    assert written == ["coated_gold.0002.png"], proc.log
    assert not (tmp_path / "coated_gold" / "coated_gold.mp4").exists()  # waits for the other chunks
    assert "MP4 waits for frames 1,3" in proc.stdout, proc.log
    proc = run_turntable("--spec", SPEC, "--out", tmp_path, "--finish-only", *TINY)
    assert proc.returncode == EXIT_RENDER_FAILED, proc.log
    assert "cannot finish, frames 1,3 (2) not done (missing coated_gold.0001.png)" in proc.stderr, proc.log


@pytest.mark.render
def test_09_two_chunks_at_once_never_fail_or_double_render(tmp_path):
    for trial in range(2):
        out = tmp_path / f"trial{trial}"
        args = [sys.executable, str(SCRIPT), "--spec", str(SPEC), "--out", str(out), "--frames", "4", *MICRO]
        procs = [subprocess.Popen(args + ["--chunk", f"{i}/2"], cwd=REPO, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True) for i in (1, 2)]
        logs = [p.communicate(timeout=240) for p in procs]
        text = "\n".join(o + e for o, e in logs)
        assert [p.returncode for p in procs] == [0, 0], text
        assert text.count("rendered in") == 4, text  # every frame once
        assert text.count("coated_gold.mp4 (4 frames") == 1, text  # exactly one task finished the sequence
        mp4 = out / "coated_gold" / "coated_gold.mp4"
        assert probe(mp4)[mp4]["frames"] == 4
        assert not no_leftovers(out)


_FULL_DISK = r"""
import json, os, subprocess, sys
sys.path[:0] = [os.path.join(sys.argv[1], "addon"), os.path.join(sys.argv[1], "lab")]
disk, tmp = sys.argv[2], sys.argv[3]
subprocess.run(["mount", "-t", "tmpfs", "-o", "size=40k", "tmpfs", disk], check=True)
out = os.path.join(disk, "out")
cmd = [sys.executable, os.path.join(sys.argv[1], "scripts", "turntable.py"), "--spec", sys.argv[4], "--out", out,
       "--frames", "24", "--resolution", "32", "--samples", "2"]
env = {**os.environ, "TMPDIR": tmp}
first = subprocess.run(cmd, capture_output=True, text=True, env=env)
from lama_lab import images
folder = os.path.join(out, "coated_gold")
names = sorted(os.listdir(folder)) if os.path.isdir(folder) else []
frames = [n for n in names if n.endswith(".png")]
ok = [n for n in frames if images.readable(os.path.join(folder, n), (32, 32))
      and images.read_meta(os.path.join(folder, n)).get("key")]
subprocess.run(["mount", "-o", "remount,size=16m", disk], check=True)
second = subprocess.run(cmd, capture_output=True, text=True, env=env)
print("RESULT" + json.dumps({"rc1": first.returncode, "err1": first.stderr.strip().splitlines()[-1:],
                             "names1": names, "frames1": frames, "ok1": ok, "rc2": second.returncode,
                             "out2": second.stdout, "err2": second.stderr[-2000:],
                             "names2": sorted(os.listdir(folder))}))
"""


def _can_mount_tmpfs():
    if not shutil.which("unshare"):
        return False
    probe_cmd = ["unshare", "--user", "--map-root-user", "--mount", "sh", "-c",
                 "d=$(mktemp -d) && mount -t tmpfs -o size=16k tmpfs $d && umount $d && rmdir $d"]
    return subprocess.run(probe_cmd, capture_output=True).returncode == 0


@pytest.mark.render
@pytest.mark.skipif(not _can_mount_tmpfs(), reason="needs unprivileged user namespaces to mount a tiny tmpfs")
def test_10_full_disk_is_exit_3_and_leaves_nothing_taken_as_done(tmp_path):
    disk, tmp = tmp_path / "disk", tmp_path / "tmp"
    disk.mkdir()
    tmp.mkdir()
    proc = subprocess.run(["unshare", "--user", "--map-root-user", "--mount", sys.executable, "-c", _FULL_DISK,
                           str(REPO), str(disk), str(tmp), str(SPEC)], capture_output=True, text=True, timeout=300)
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT")), None)
    assert line, proc.stdout + proc.stderr
    r = json.loads(line[len("RESULT"):])
    assert r["rc1"] == EXIT_RENDER_FAILED, r
    assert r["err1"][0].startswith("turntable: render failed: cannot write output: "), r
    assert "is it full?" in r["err1"][0] or "no space left on the disk" in r["err1"][0], r
    assert 0 < len(r["frames1"]) < 24 and r["ok1"] == r["frames1"], r  # every frame left is complete
    assert not [n for n in r["names1"] if ".part" in n or n.endswith(".mp4")], r
    assert r["rc2"] == 0, r
    assert r["out2"].count("rendered in") == 24 - len(r["frames1"]), r  # the rerun renders only the rest
    assert "coated_gold.mp4" in r["names2"], r
    assert not list(tmp.glob("lama_tt_*"))


@pytest.mark.render
def test_11_sigterm_removes_temporary_files(tmp_path):
    tmp, out = tmp_path / "tmp", tmp_path / "out"
    proc = subprocess.Popen([sys.executable, str(SCRIPT), "--spec", str(SPEC), "--out", str(out), "--frames", "40",
                             *MICRO], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=tmp_env(tmp))
    seen = []
    for line in proc.stdout:
        seen.append(line)
        if "rendered in" in line:
            break
    assert list(tmp.glob("lama_tt_*")), "the run should hold a temporary folder while rendering"
    proc.send_signal(signal.SIGTERM)
    rest, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, "".join(seen) + rest + err
    assert "stopped by SIGTERM" in err
    assert not list(tmp.glob("lama_tt_*")), "temporary folder left behind"
    assert not no_leftovers(out)
    for png in (out / "coated_gold").glob("*.png"):
        assert images.readable(str(png), (16, 16)), png


# -- lighting, assets, cameras, passes, engines (issue 13) --------------------------------------------------


@pytest.mark.render
def test_12_hdri_by_name_and_by_file(tmp_path):
    sky = tmp_path / "sky.exr"
    y = np.linspace(1.0, 0.0, 16)[:, None, None]
    images.write_exr(np.broadcast_to(np.concatenate([0.5 + y, 0.8 + y, 1.5 + y], axis=2), (16, 32, 3)), str(sky))
    means = {}
    for hdri in ("studio", str(sky)):
        out = tmp_path / Path(hdri).stem
        proc = run_turntable("--spec", SPEC, "--out", out, "--hdri", hdri, "--hdri-rotation", "90",
                             "--frames", "1", *MICRO)
        assert proc.returncode == 0, proc.log
        px = images.read(str(frame_png(out, "coated_gold", 1)))
        means[hdri] = px[..., :3].mean()
        assert means[hdri] > MIN_MEAN, hdri
        side = json.loads((out / "coated_gold" / "coated_gold.json").read_text())
        assert side["settings"]["hdri"]["label"] == Path(hdri).name and side["settings"]["hdri"]["rotation"] == 90
    assert means["studio"] != means[str(sky)]


@pytest.mark.render
def test_13_bad_hdri_is_refused_before_any_render(tmp_path):
    (tmp_path / "broken.exr").write_bytes(b"\x76\x2f\x31\x01" + b"\0" * 40)
    for hdri, fragment in ((tmp_path / "nope.hdr", "no such file"), (tmp_path / "broken.exr", "cannot read it")):
        proc = run_turntable("--spec", SPEC, "--out", tmp_path / "out", "--hdri", hdri, "--frames", "1", *MICRO)
        assert proc.returncode == EXIT_BAD_INPUT, proc.log
        assert fragment in proc.stderr and "Traceback" not in proc.stderr, proc.log
        assert not (tmp_path / "out").exists()


@pytest.mark.render
def test_14_object_and_camera_from_a_blend(tmp_path, asset_blend):
    out = tmp_path / "asset"
    proc = run_turntable("--spec", SPEC, "--blend", asset_blend, "--object", "Suzanne", "--out", out,
                         "--frames", "2", *MICRO)
    assert proc.returncode == 0, proc.log
    on_asset = images.read(str(frame_png(out, "coated_gold", 1)))
    side = json.loads((out / "coated_gold" / "coated_gold.json").read_text())
    assert side["settings"]["object"] == "Suzanne"
    ball = tmp_path / "ball"
    proc = run_turntable("--spec", SPEC, "--out", ball, "--frames", "2", *MICRO)
    assert proc.returncode == 0, proc.log
    assert np.abs(images.read(str(frame_png(ball, "coated_gold", 1))) - on_asset).max() > 0.1
    proc = run_turntable("--spec", SPEC, "--blend", asset_blend, "--object", "Suzanne", "--camera", "ShotCam",
                         "--out", tmp_path / "shot", "--frames", "1", *MICRO)
    assert proc.returncode == 0, proc.log
    for args, fragment in ((["--object", "Nope"], "no object named 'Nope'"),
                           (["--object", "ShotCam"], "is a camera; this needs a mesh"),
                           (["--object", "Suzanne", "--camera", "Suzanne"], "is a mesh; this needs a camera")):
        proc = run_turntable("--spec", SPEC, "--blend", asset_blend, *args, "--out", tmp_path / "bad",
                             "--frames", "1", *MICRO)
        assert proc.returncode == EXIT_BAD_INPUT and fragment in proc.stderr, proc.log
        assert "Traceback" not in proc.stderr and not list((tmp_path / "bad").rglob("*.png"))


@pytest.mark.render
def test_15_passes_exr_has_the_light_passes_and_the_sheet_a_row_each(tmp_path):
    proc = run_turntable("--spec", EXAMPLES / "car_paint.json", "--out", tmp_path, "--passes", "--frames", "2",
                         "--sheet-frames", "2", *MICRO)
    assert proc.returncode == 0, proc.log
    exr = tmp_path / "car_paint" / "passes" / "car_paint.0001.exr"
    layers = images.layer_channels(str(exr))
    assert set(plan.EXR_LAYERS) <= set(layers), sorted(layers)
    assert layers["ViewLayer.Glossy Direct"] == tuple(f"ViewLayer.Glossy Direct.{c}" for c in "RGB")
    px = images.read_layers(str(exr))
    assert px["ViewLayer.Diffuse Color"].mean() > 0.05  # a red diffuse base under the coats
    assert px["ViewLayer.Glossy Direct"].max() > 0  # the clearcoat's highlights
    # Combined is (nearly) the sum of the light passes times their colours.
    total = sum(px[f"ViewLayer.{a}"] * px[f"ViewLayer.{c}"]
                for a, c in (("Diffuse Direct", "Diffuse Color"), ("Diffuse Indirect", "Diffuse Color"),
                             ("Glossy Direct", "Glossy Color"), ("Glossy Indirect", "Glossy Color"),
                             ("Transmission Direct", "Transmission Color"),
                             ("Transmission Indirect", "Transmission Color")))
    total = total + px["ViewLayer.Emission"] + px["ViewLayer.Environment"]
    assert np.abs(total - px["ViewLayer.Combined"][..., :3]).mean() < 0.02
    sheet = images.read(str(tmp_path / "car_paint" / "car_paint_sheet.png"))
    plain = images.read(str(tmp_path / "car_paint" / "car_paint.0001.png"))
    assert sheet.shape[0] > 4 * plain.shape[0]  # four rows: combined, diffuse, glossy, transmission
    side = json.loads((tmp_path / "car_paint" / "car_paint.json").read_text())
    assert side["spins"]["object"]["frames"][0]["passes_exr"] == "passes/car_paint.0001.exr"


@pytest.mark.render
def test_16_non_ascii_material_name_on_the_sheet(tmp_path):
    spec = tmp_path / "émail_緑.json"
    shutil.copy(SPEC, spec)
    proc = run_turntable("--spec", spec, "--out", tmp_path / "out", "--frames", "1", "--sheet-frames", "1", *MICRO)
    assert proc.returncode == 0, proc.log
    folder = tmp_path / "out" / "émail_緑"
    assert "émail_緑" in proc.stdout
    side = json.loads((folder / "émail_緑.json").read_text(encoding="utf-8"))
    assert side["label"] == "émail_緑"
    sheet = images.read_uint8(str(folder / "émail_緑_sheet.png"))
    from lama_lab import sheets

    # The title line as the sheet module draws it: a '?' in place of each non-ASCII glyph would differ.
    ref = sheets.contact_sheet(["émail_緑"], ["x"], [""], [[np.zeros((16, 16, 3), np.uint8)]])
    wrong = sheets.contact_sheet(["?mail_?"], ["x"], [""], [[np.zeros((16, 16, 3), np.uint8)]])
    band = slice(4, 4 + sheets.line_height(sheets.TITLE_SIZE))
    w = min(sheet.shape[1], ref.shape[1], wrong.shape[1])
    assert (sheet[band, :w, :3] == ref[band, :w]).all()
    assert (sheet[band, :w, :3] != wrong[band, :w]).any()


@pytest.mark.render
def test_17_eevee_renders_the_native_implementation(tmp_path):
    proc = run_turntable("--spec", SPEC, "--out", tmp_path, "--engine", "eevee", "--frames", "1", *MICRO,
                         timeout=300)
    assert proc.returncode == 0, proc.log
    side = json.loads((tmp_path / "coated_gold" / "coated_gold.json").read_text())
    assert side["engine"] == "EEVEE" and side["implementation"] == "native"
    assert side["devices"][0].startswith("GPU")
    assert images.read(str(frame_png(tmp_path, "coated_gold", 1)))[..., :3].mean() > MIN_MEAN


@pytest.mark.render
def test_18_gpu_device_is_refused_without_a_gpu_and_auto_says_what_it_took(tmp_path):
    proc = run_turntable("--spec", SPEC, "--out", tmp_path, "--device", "gpu", "--dry-run", *TINY)
    if proc.returncode == 0:  # a machine with a GPU
        assert "GPU" in proc.stdout.splitlines()[0], proc.log
    else:
        assert proc.returncode == EXIT_BAD_INPUT, proc.log
        assert "--device gpu: Cycles finds no GPU here" in proc.stderr and "Traceback" not in proc.stderr
        proc = run_turntable("--spec", SPEC, "--out", tmp_path, "--device", "auto", "--dry-run", *TINY)
        assert proc.returncode == 0 and "no GPU found, rendering on the CPU" in proc.stdout, proc.log
    assert not any(tmp_path.iterdir())


@pytest.mark.render
def test_19_dry_run_renders_nothing(tmp_path):
    specs = [EXAMPLES / n for n in ("coated_gold.json", "car_paint.json", "water_over_skin.json")]
    proc = run_turntable("--spec", *specs, "--out", tmp_path, "--dry-run", "--light-spin", *TINY)
    assert proc.returncode == 0, proc.log
    assert "car_paint [light spin]: render frames 1-3 (3)" in proc.stdout, proc.log
    assert "side-by-side sheet" in proc.stdout
    assert not any(tmp_path.iterdir())


# -- command line ------------------------------------------------------------------------------------------


@pytest.mark.render
def test_20_help_explains_exit_codes():
    proc = run_turntable("--help")
    assert proc.returncode == 0, proc.log
    for text in ("exit codes", "--chunk", "--hdri", "--passes", "--finish-only", "studio"):
        assert text in proc.stdout, text


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    (d / "latin1.json").write_bytes('{"layer": {"top": {"dielectric": {"ior": 1.5}}, "base": "é"}}'.encode("latin-1"))
    (d / "deep.json").write_text('{"layer": ' * 100_000)
    (d / "invalid.json").write_text("{")
    (d / "unknown.json").write_text(json.dumps({"conductor": {"roughnes": 0.2}}))
    (d / "text.exr").write_text("not an image")
    (d / "notblend.blend").write_text("hello")
    (d / "afile").write_text("x")
    (d / "folder").mkdir()
    return d


def _cases(d):
    s = str(SPEC)
    return [
        (["--spec", d / "latin1.json"], "not UTF-8 text"),
        (["--spec", d / "deep.json"], "nested too deeply"),
        (["--spec", d / "folder"], "is a folder, not a spec file"),
        (["--spec", d / "nope.json"], "spec file not found"),
        (["--spec", d / "invalid.json"], "not valid JSON"),
        (["--spec", d / "unknown.json"], "conductor.roughnes: unknown key"),
        ([], "give --spec JSON ... or --blend FILE"),
        (["--spec", s, "--seed", str(2**40)], "--seed 1099511627776: must be between 0 and 2147483647"),
        (["--spec", s, "--seed", "-1"], "--seed -1"),
        (["--spec", s, "--fps", "0"], "--fps 0: must be between 1 and 240"),
        (["--spec", s, "--fps", "1000"], "--fps 1000"),
        (["--spec", s, "--fps", "x"], "argument --fps: invalid int value"),
        (["--spec", s, "--frames", "0"], "--frames 0"),
        (["--spec", s, "--frames", "-3"], "--frames -3"),
        (["--spec", s, "--frames", "100001"], "--frames 100001"),
        (["--spec", s, "--samples", "0"], "--samples 0"),
        (["--spec", s, "--samples", "x"], "argument --samples: invalid int value"),
        (["--spec", s, "--resolution", "33"], "must be even"),
        (["--spec", s, "--resolution", "0"], "--resolution '0'"),
        (["--spec", s, "--resolution", "2x3x4"], "--resolution '2x3x4'"),
        (["--spec", s, "--resolution", "abc"], "expected N or WxH"),
        (["--spec", s, "--quality", "ultra"], "argument --quality: invalid choice"),
        (["--spec", s, "--chunk", "3/2"], "I must be between 1 and N"),
        (["--spec", s, "--chunk", "0/2"], "I must be between 1 and N"),
        (["--spec", s, "--chunk", "a/b"], "expected I/N"),
        (["--spec", s, "--frames", "3", "--chunk", "1/4"], "more chunks than the 3 frames"),
        (["--spec", s, "--chunk", "1/2", "--frame-start", "1"], "either --chunk or --frame-start"),
        (["--spec", s, "--frames", "3", "--frame-start", "5"], "need 1 <= --frame-start"),
        (["--spec", s, "--frame-end", "0"], "need 1 <= --frame-start"),
        (["--spec", s, "--sheet-frames", "0"], "--sheet-frames 0"),
        (["--spec", s, "--sheet-passes", "glossy"], "--sheet-passes: needs --passes"),
        (["--spec", s, "--passes", "--sheet-passes", "specular"], "choose from"),
        (["--spec", s, "--hdri", d / "nope.exr"], "no such file, and not a Blender studio light"),
        (["--spec", s, "--hdri", d / "folder"], "is a folder, not an image"),
        (["--spec", s, "--hdri", d / "text.exr"], "cannot read it as an image"),
        (["--spec", s, "--hdri-rotation", "30"], "--hdri-rotation: needs --hdri"),
        (["--spec", s, "--hdri", "studio", "--hdri-strength", "-1"], "--hdri-strength -1"),
        (["--spec", s, "--hdri", "studio", "--hdri-strength", "nan"], "not a finite number"),
        (["--spec", s, "--hdri", "studio", "--hdri-rotation", "inf"], "not a finite number"),
        (["--spec", s, "--camera", "elevation=95"], "--camera elevation 95"),
        (["--spec", s, "--camera", "zoom=2"], "is not one of elevation"),
        (["--spec", s, "--camera", "focal=abc"], "--camera focal 'abc': not a number"),
        (["--spec", s, "--camera", "ShotCam"], "--camera ShotCam: needs --blend"),
        (["--spec", s, "--object", "Suzanne"], "--object Suzanne: needs --blend"),
        (["--spec", s, "--blend", d / "nope.blend", "--object", "X"], "nope.blend: .blend file not found"),
        (["--spec", s, "--blend", d / "folder", "--object", "X"], "is a folder, not a .blend file"),
        (["--spec", s, "--blend", d / "notblend.blend", "--object", "X"], "not a .blend file"),
        (["--spec", s, "--material", "Gold"], "--material picks materials of --blend"),
        (["--blend", d / "nope.blend"], ".blend file not found"),
        (["--spec", s, "--engine", "vulkan"], "argument --engine: invalid choice"),
        (["--spec", s, "--device", "tpu"], "argument --device: invalid choice"),
        (["--spec", s, "--engine", "eevee", "--device", "cpu"], "EEVEE renders only on the GPU"),
        (["--spec", s, "--engine", "eevee", "--passes"], "--passes: the light passes are Cycles'"),
        (["--spec", s, "--out", d / "afile"], "is a file, not a folder"),
        (["--spec", s, "--out", d / "afile" / "sub"], "cannot be created"),
        (["--spec", s, "--no-finish", "--finish-only"], "exclude each other"),
        (["--spec", s, "--finish-only", "--chunk", "1/2"], "--finish-only renders nothing"),
        (["--spec", s, "--passes=maybe"], "argument --passes: expected yes or no"),
        (["--spec", s, "--hdri-rotation", "x"], "argument --hdri-rotation: invalid number"),
        (["--spec", s, "--bogus"], "unrecognized arguments: --bogus"),
    ]


@pytest.mark.unit
def test_21_bad_input_table_exit_2_with_one_line(bad_files, capsys):
    """Issue 11: every bad option or file is exit 2 with one line naming it, no traceback, nothing written."""
    script = import_script("turntable")
    failures = []
    for argv, fragment in _cases(bad_files):
        try:
            rc = script.main([str(SCRIPT), *map(str, argv)])
        except SystemExit as e:
            rc = e.code
        captured = capsys.readouterr()
        lines = captured.err.strip().splitlines()
        if rc != EXIT_BAD_INPUT or len(lines) != 1 or fragment not in lines[0] or captured.out:
            failures.append(f"{argv}: exit {rc}, stderr {captured.err!r}, stdout {captured.out[:200]!r}")
        elif not lines[0].startswith("turntable: error: "):
            failures.append(f"{argv}: {lines[0]!r} does not start with 'turntable: error: '")
    assert not failures, "\n".join(failures)
    assert not list(bad_files.rglob("*.png"))


@pytest.mark.render
def test_22_bad_input_in_a_process_is_one_line_without_traceback(bad_files):
    """The issue's cases, as a farm log sees them (the process, not main())."""
    cases = [(["--spec", bad_files / "latin1.json"], "not UTF-8"), (["--spec", bad_files / "deep.json"], "nested"),
             (["--spec", bad_files / "folder"], "is a folder"), (["--spec", SPEC, "--seed", str(2**40)], "--seed"),
             (["--spec", SPEC, "--fps", "0"], "--fps 0")]
    for argv, fragment in cases:
        proc = run_turntable(*argv, "--out", bad_files / "out")
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == EXIT_BAD_INPUT and len(lines) == 1 and fragment in lines[0], proc.log
        assert not (bad_files / "out").exists()


@pytest.mark.unit
def test_23_arguments_after_double_dash_are_the_scripts():
    """``blender -b -P turntable.py -- ARGS`` and ``python turntable.py ARGS`` both reach argparse."""
    script = import_script("turntable")  # the script imports bpy only inside main()
    assert cli.script_args(["blender", "-b", "-P", str(SCRIPT), "--", "--frames", "3"], script.__file__) == \
        ["--frames", "3"]
    assert cli.script_args([str(SCRIPT), "--frames", "3"], script.__file__) == ["--frames", "3"]
    assert cli.script_args(["blender", "-b", "-P", str(SCRIPT)], script.__file__) == []
    assert os.path.basename(script.REPO) == REPO.name
    args = script.make_parser().parse_args(["--spec", "x.json", "--resolution=", "--samples=", "--hdri=",
                                            "--hdri-rotation=", "--camera=", "--passes=no", "--light-spin=yes"])
    assert (args.resolution, args.samples, args.hdri, args.hdri_rotation) == ("", None, "", None)
    assert (args.camera, args.passes, args.light_spin) == ("", False, True)  # farm templates pass every option


_MAKE_MATERIALS = r"""
import sys
sys.path[:0] = [sys.argv[1]]
import bpy
import lama_layers
from lama_layers import api
lama_layers.register()
bpy.ops.wm.read_factory_settings(use_empty=True)
gold = api.build_material("Gold lacquer \u2713", api.layer(api.dielectric(), api.conductor(preset=sys.argv[3]),
                                                        mode="SMOOTH_COATING"))
plain = api.build_material("Plain", api.diffuse())
gold.use_fake_user = plain.use_fake_user = True
bpy.ops.wm.save_as_mainfile(filepath=sys.argv[2])
"""


@pytest.mark.render
def test_24_materials_of_a_blend_are_fingerprinted_by_the_file(tmp_path):
    blend = tmp_path / "mats.blend"

    def make(preset):
        proc = subprocess.run([sys.executable, "-c", _MAKE_MATERIALS, str(REPO / "addon"), str(blend), preset],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stdout + proc.stderr

    make("gold")
    args = ["--blend", blend, "--out", tmp_path / "out", "--frames", "1", "--sheet-frames", "1", *MICRO]
    proc = run_turntable(*args)
    assert proc.returncode == 0, proc.log
    assert proc.stdout.count("rendered in") == 2 and "wrote side-by-side sheet" in proc.stdout, proc.log
    gold = tmp_path / "out" / "Gold_lacquer"
    side = json.loads((gold / "Gold_lacquer.json").read_text())
    assert side["label"] == "Gold lacquer \u2713" and side["mode"] == "SMOOTH COATING"
    assert side["material"]["material"] == "Gold lacquer \u2713" and len(side["material"]["blend_sha256"]) == 64
    assert json.loads((tmp_path / "out" / "Plain" / "Plain.json").read_text())["mode"] == "DIFFUSE"
    proc = run_turntable(*args)
    assert proc.returncode == 0 and "rendered in" not in proc.stdout, proc.log
    make("copper")  # the file changed: its materials' frames are stale
    proc = run_turntable(*args)
    assert proc.returncode == 0 and proc.stdout.count("made with other settings or another material") == 2, proc.log
