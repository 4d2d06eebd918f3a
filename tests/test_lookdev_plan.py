"""Turntable planning without rendering: chunks, options, framing, fingerprints, resume decisions,
atomic writes and the finishing lock (issues 8, 12, 13). No bpy: Blender's OpenImageIO and numpy only."""

import errno
import json
import math
import multiprocessing
import os
import time

import numpy as np
import pytest

from lama_lab import cli, images
from lama_lab import lookdev_plan as plan
from lama_lab import lookdev_state as state

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SPEC = os.path.join(REPO, "scripts", "examples", "coated_gold.json")


# -- frame windows and options -------------------------------------------------------------------------


@pytest.mark.unit
def test_01_chunks_cover_every_frame_exactly_once():
    for frames in (1, 2, 3, 7, 24, 100):
        for n in range(1, min(frames, 9) + 1):
            covered = []
            for i in range(1, n + 1):
                start, end = plan.frame_window(frames, chunk=f"{i}/{n}")
                covered.extend(range(start, end + 1))
                assert end - start + 1 in (frames // n, frames // n + 1)
            assert covered == list(range(1, frames + 1))
    assert plan.frame_window(10, 3, 5) == (3, 5)
    assert plan.frame_window(10) == (1, 10)
    for args, match in (((3, None, None, "4/3"), "I must be between"), ((3, None, None, "1/4"), "more chunks"),
                        ((3, None, None, "a/b"), "expected I/N"), ((3, 1, None, "1/2"), "either --chunk"),
                        ((3, 2, 1), "frame-start"), ((0,), "--frames 0"), ((10_001,), "--frames 10001")):
        with pytest.raises(plan.InputError, match=match):
            plan.frame_window(*args)


@pytest.mark.unit
def test_02_resolution_camera_and_pass_options():
    assert plan.parse_resolution("64") == (64, 64)
    assert plan.parse_resolution("640x360") == (640, 360)
    for bad in ("33", "0", "2x3x4", "abc", "64x", "40000"):
        with pytest.raises(plan.InputError, match="--resolution"):
            plan.parse_resolution(bad)
    assert plan.parse_camera(None).is_default and plan.parse_camera(" ").is_default
    assert plan.parse_camera("ShotCam") == plan.CameraChoice(name="ShotCam")
    assert plan.parse_camera("elevation=20, focal=85,distance=auto") == plan.CameraChoice(elevation=20.0, focal=85.0)
    assert plan.parse_camera("distance=4").distance == 4.0
    for bad, match in (("elevation=95", "between"), ("zoom=2", "not one of"), ("focal=abc", "not a number"),
                       ("focal=nan", "between"), ("elevation=1,elevation=2", "twice"), ("elevation=", "not a number")):
        with pytest.raises(plan.InputError, match=match):
            plan.parse_camera(bad)
    assert plan.parse_sheet_passes("combined, glossy") == ("combined", "glossy")
    with pytest.raises(plan.InputError, match="choose from"):
        plan.parse_sheet_passes("glossy,specular")
    # Every sheet pass is made of layers the passes EXR has.
    layers = {name for _, name in plan.EXR_PASSES}
    for _label, (light, colour) in plan.SHEET_PASSES.values():
        assert set(light) <= layers and (colour is None or colour in layers)


@pytest.mark.unit
def test_03_studio_lights_are_found_by_name_and_bad_hdris_refused(tmp_path):
    lights = plan.studio_lights()
    assert {"studio", "forest", "city", "sunset"} <= set(lights)
    path, label = plan.resolve_hdri("studio")
    assert label == "studio" and os.path.isfile(path) and path.endswith(".exr")
    own = tmp_path / "sky.exr"
    images.write_exr(np.ones((8, 16, 3), np.float32), str(own))
    assert plan.resolve_hdri(str(own)) == (str(own), "sky.exr")
    (tmp_path / "text.exr").write_text("not an image")
    (tmp_path / "nan.exr").write_bytes(b"")
    images.write_exr(np.full((8, 16, 3), np.nan, np.float32), str(tmp_path / "nan.exr"))
    for bad, match in ((tmp_path / "nope.exr", "no such file"), (tmp_path, "is a folder"),
                       (tmp_path / "text.exr", "cannot read it"), (tmp_path / "nan.exr", "NaN")):
        with pytest.raises(plan.InputError, match=match):
            plan.resolve_hdri(str(bad))


@pytest.mark.unit
def test_04_argv_after_double_dash_and_progress():
    script = "/x/scripts/turntable.py"
    assert cli.script_args(["blender", "-b", "-P", script, "--", "--frames", "3"], script) == ["--frames", "3"]
    assert cli.script_args([script, "--frames", "3"], script) == ["--frames", "3"]
    assert cli.script_args([script, "--", "--frames", "3"], script) == ["--frames", "3"]
    assert cli.script_args(["blender", "-b", "-P", script], script) == []
    now = [0.0]
    progress = cli.Progress(4, clock=lambda: now[0])  # four equal jobs: the mean time per job
    now[0] = 10.0
    assert progress.record(0, 10.0) == "elapsed 0:10, remaining ~0:30"
    now[0] = 40.0
    assert progress.record(1, 30.0) == "elapsed 0:40, remaining ~0:40"
    now[0] = 3700.0
    assert progress.record(3, 3660.0) == "elapsed 1:01:40, remaining ~0:00"
    assert plan.frames_text([5, 1, 2, 3, 7]) == "frames 1-3,5,7 (5)"
    assert plan.frames_text([]) == "nothing"
    assert plan.pick_frames(range(1, 9), 4) == [1, 3, 5, 7]
    assert plan.angle_label(3, 8) == "90\u00b0"


# -- framing -------------------------------------------------------------------------------------------------


@pytest.mark.unit
def test_05_fitted_camera_keeps_every_point_in_view_and_is_tight():
    rng = np.random.default_rng(3)
    for trial in range(40):
        scale = 10.0 ** rng.uniform(-2, 2)  # a 1 cm asset to a 100 m one
        points = rng.normal(size=(30, 3)) * scale * rng.uniform(0.2, 3, 3) + rng.normal(size=3) * scale
        elevation = rng.uniform(-30, 60)
        focal = rng.uniform(18, 200)
        aspect = rng.choice([1.0, 16 / 9, 9 / 16])
        loc, fwd = plan.fit_camera(points, elevation, focal, aspect, margin=1.0)
        assert plan.in_view(points, loc, fwd, focal, aspect), trial
        assert math.degrees(math.asin(-fwd[2])) == pytest.approx(elevation)
        # Tight: a step forward puts some point out of view.
        closer = loc + fwd * 1e-3 * scale
        assert not plan.in_view(points, closer, fwd, focal, aspect), trial
    # A given distance is measured from the points' bounding-box centre.
    pts = np.array([[-1.0, -1, 0], [1, 1, 2]])
    loc, fwd = plan.fit_camera(pts, 0.0, 50, 1.0, distance=5.0)
    assert loc == pytest.approx([0.0, -5.0, 1.0])
    ring = plan.cylinder_points((1.0, 2.0), 0.5, 0.0, 3.0, n=8)
    assert ring.shape == (16, 3) and np.allclose(np.hypot(ring[:, 0] - 1, ring[:, 1] - 2), 0.5)


# -- fingerprints and resume decisions ---------------------------------------------------------------------------


def _settings(**kw):
    return plan.Settings(**{"frames": 4, "samples": 4, "resolution": (8, 8), **kw})


INFO = {"engine": "Cycles", "implementation": "OSL (exact)", "device": "CPU", "device_kind": "cpu"}


@pytest.mark.unit
def test_06_frame_keys_change_with_everything_that_changes_pixels(tmp_path):
    spec = plan.jobs_from_specs([SPEC])[0]
    base = state.render_identity(_settings(), INFO, "5.0.1")
    key = state.frame_key(spec.identity, base, "object", 1)
    assert key == state.frame_key(plan.jobs_from_specs([SPEC])[0].identity, state.render_identity(
        _settings(), INFO, "5.0.1"), "object", 1)  # deterministic
    hdri = tmp_path / "sky.exr"
    images.write_exr(np.ones((4, 8, 3), np.float32), str(hdri))
    variants = [
        state.render_identity(_settings(samples=8), INFO, "5.0.1"),
        state.render_identity(plan.Settings(frames=4, samples=4, resolution=(16, 8)), INFO, "5.0.1"),
        state.render_identity(_settings(seed=1), INFO, "5.0.1"),
        state.render_identity(plan.Settings(frames=8, samples=4, resolution=(8, 8)), INFO, "5.0.1"),
        state.render_identity(_settings(hdri=str(hdri)), INFO, "5.0.1"),
        state.render_identity(_settings(hdri=str(hdri), hdri_rotation=10.0), INFO, "5.0.1"),
        state.render_identity(_settings(camera=plan.CameraChoice(elevation=20.0)), INFO, "5.0.1"),
        state.render_identity(_settings(), {**INFO, "device_kind": "cuda", "implementation": "native"}, "5.0.1"),
        state.render_identity(_settings(), INFO, "5.2.3"),
        state.render_identity(_settings(engine="eevee"), INFO, "5.0.1"),
        state.render_identity(_settings(passes=True), INFO, "5.0.1"),
    ]
    keys = {state.frame_key(spec.identity, v, "object", 1) for v in variants}
    keys |= {state.frame_key(spec.identity, base, "light", 1), state.frame_key(spec.identity, base, "object", 2)}
    other = tmp_path / "other.json"
    doc = json.loads(open(SPEC).read())
    doc["layer"]["top_thickness"] = 0.25
    other.write_text(json.dumps(doc))
    keys.add(state.frame_key(plan.jobs_from_specs([str(other)])[0].identity, base, "object", 1))
    assert key not in keys and len(keys) == len(variants) + 3
    # The HDRI is identified by its bytes, not its name.
    before = state.render_identity(_settings(hdri=str(hdri)), INFO, "5.0.1")
    time.sleep(0.01)
    images.write_exr(np.full((4, 8, 3), 2.0, np.float32), str(hdri))
    assert state.render_identity(_settings(hdri=str(hdri)), INFO, "5.0.1") != before


@pytest.mark.unit
def test_07_resume_reuses_only_complete_matching_frames(tmp_path):
    """Stale, truncated, 0-byte, wrong-size and missing frames are all re-rendered (issue 12)."""
    settings = _settings()
    paths = plan.spin_paths(str(tmp_path), "m", "object")
    px = np.full((8, 8, 3), 0.5)
    for f in (1, 2, 3, 4):
        images.write_linear_png(px, paths.png(f), {"key": f"k{f}"})
    assert state.plan_frames(paths, range(1, 5), settings, lambda f: f"k{f}") == {}
    data = open(paths.png(2), "rb").read()
    open(paths.png(2), "wb").write(data[: len(data) // 2])  # truncated
    open(paths.png(3), "wb").close()  # 0 bytes (a full disk)
    images.write_linear_png(np.full((4, 8, 3), 0.5), paths.png(4), {"key": "k4"})  # wrong size
    images.write_linear_png(px, paths.png(1), {"key": "old"})  # made with other settings
    todo = state.plan_frames(paths, range(1, 6), settings, lambda f: f"k{f}")
    assert set(todo) == {1, 2, 3, 4, 5}
    assert todo[1].startswith("stale") and todo[2].startswith("unreadable") and todo[3].startswith("unreadable")
    assert todo[4].startswith("wrong size") and todo[5].startswith("missing")
    # With --exr a frame needs its EXR too; with --overwrite every frame is redone.
    images.write_linear_png(px, paths.png(1), {"key": "k1"})
    assert state.plan_frames(paths, [1], _settings(exr=True), lambda f: f"k{f}") == {1: "missing m.0001.exr"}
    assert state.plan_frames(paths, [1], _settings(overwrite=True), lambda f: f"k{f}") == {1: "overwrite"}
    # A tuple of keys accepts any of them (a finishing task that does not know the chunks' device).
    assert state.plan_frames(paths, [1], settings, lambda f: ("x", f"k{f}")) == {}


@pytest.mark.unit
def test_08_passes_exr_must_hold_every_light_pass(tmp_path):
    settings = _settings(passes=True)
    paths = plan.spin_paths(str(tmp_path), "m", "object")
    images.write_linear_png(np.zeros((8, 8, 3)), paths.png(1), {"key": "k"})
    layers = [(name, [f"{name}.{c}" for c in "RGB"], np.zeros((8, 8, 3))) for name in plan.EXR_LAYERS[:-1]]
    images.write_layers(layers, paths.passes_exr(1), {"key": "k"})
    ok, why = state.check_frame(paths, 1, settings, "k")
    assert not ok and why.startswith("unreadable")  # Environment is missing
    layers.append((plan.EXR_LAYERS[-1], ["R", "G", "B"], np.zeros((8, 8, 3))))
    images.write_layers(layers, paths.passes_exr(1), {"key": "k"})
    assert state.check_frame(paths, 1, settings, "k") == (True, "")
    assert set(images.layer_channels(paths.passes_exr(1))) == set(plan.EXR_LAYERS)


@pytest.mark.unit
def test_09_finish_key_follows_the_frames_bytes():
    a = state.finish_key({"object": ["h1", "h2"]}, {"fps": 24})
    assert a == state.finish_key({"object": ["h1", "h2"]}, {"fps": 24})
    assert a != state.finish_key({"object": ["h1", "h3"]}, {"fps": 24})
    assert a != state.finish_key({"object": ["h1", "h2"]}, {"fps": 25})


# -- atomic, checked writes ------------------------------------------------------------------------------------


class _ShortOutput:
    """Stands in for OpenImageIO's ImageOutput: reports success but writes half the file (a short write)."""

    def __init__(self, real):
        self.real = real
        self.path = None

    def open(self, path, spec, *mode):
        self.path = path
        return self.real.open(path, spec, *mode)

    def write_image(self, px):
        return self.real.write_image(px)

    def close(self):
        ok = self.real.close()
        data = open(self.path, "rb").read()
        open(self.path, "wb").write(data[: len(data) // 2])
        return ok

    def geterror(self):
        return ""


@pytest.mark.unit
def test_10_a_short_write_raises_and_leaves_nothing(tmp_path, monkeypatch):
    oiio = images.oiio()
    target = tmp_path / "frame.png"
    real = oiio.ImageOutput

    class Fake:
        @staticmethod
        def create(path):
            return _ShortOutput(real.create(path))

    monkeypatch.setattr(oiio, "ImageOutput", Fake)
    with pytest.raises(images.ImageWriteError, match="frame.png"):
        images.write_png(np.full((16, 16, 3), 0.5), str(target), {"key": "k"})
    assert not any(tmp_path.iterdir())  # no target, no temporary file


@pytest.mark.unit
def test_11_json_writes_are_atomic_and_a_full_disk_is_named(tmp_path, monkeypatch):
    path = tmp_path / "side.json"
    state.write_json(str(path), {"a": "Émail 緑"})
    assert state.read_json(str(path)) == {"a": "Émail 緑"}
    real_open = open

    def full_disk(name, mode="r", *a, **kw):
        fh = real_open(name, mode, *a, **kw)
        if "w" in mode and ".part" in str(name):
            def write(data):
                raise OSError(errno.ENOSPC, "No space left on device")
            fh.write = write
        return fh

    monkeypatch.setattr("builtins.open", full_disk)
    with pytest.raises(state.OutputError, match="no space left"):
        state.write_json(str(path), {"a": 2})
    monkeypatch.undo()
    assert state.read_json(str(path)) == {"a": "Émail 緑"}  # the old file is intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["side.json"]
    (tmp_path / "broken.json").write_text("{")
    assert state.read_json(str(tmp_path / "broken.json")) is None


def _hold_lock(path, log, hold):
    with state.FinishLock(path):
        with open(log, "a") as fh:
            fh.write(f"in {os.getpid()}\n")
        time.sleep(hold)
        with open(log, "a") as fh:
            fh.write(f"out {os.getpid()}\n")


@pytest.mark.unit
def test_12_finish_lock_is_exclusive_between_processes(tmp_path):
    lock, log = str(tmp_path / ".lock"), str(tmp_path / "log")
    ctx = multiprocessing.get_context("spawn")
    procs = [ctx.Process(target=_hold_lock, args=(lock, log, 0.4)) for _ in range(3)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    lines = open(log).read().split()
    events = [lines[i] for i in range(0, len(lines), 2)]
    assert events == ["in", "out"] * 3  # never two holders at once
