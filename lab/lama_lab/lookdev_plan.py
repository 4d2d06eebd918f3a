"""Turntable planning without bpy: options, frame windows and chunks, framing, paths, progress.

Everything here is plain Python (and numpy) so it is unit-tested without rendering; the bpy side
is :mod:`lama_lab.lookdev_stage` (the stage) and :mod:`lama_lab.lookdev` (rendering, finishing).
What made a frame and whether a frame on disk may be reused is :mod:`lama_lab.lookdev_state`.

Frame numbers are 1-based (``name.0001.png`` is the spin's 0 degrees); frame ``i`` of ``n`` shows
the subject turned by ``360 * (i - 1) / n`` degrees, so the loop is seamless.
"""

import math
import os
from dataclasses import dataclass, field

import numpy as np

from lama_layers.core import specs as specs_mod

from . import images
from . import lookdev_state as state

SPINS = ("object", "light")
SPIN_LABELS = {"object": "Object spin", "light": "Light spin"}
ENGINES = ("cycles", "eevee")
DEVICES = ("cpu", "gpu", "auto")

# Quality presets; --samples / --resolution override them. Preview is sized for a laptop minute,
# final for a farm: bounces high enough for a clearcoat over a metal seen in the chrome sphere.
QUALITY = {
    "preview": {"samples": 16, "resolution": (256, 256), "bounces": 6},
    "final": {"samples": 256, "resolution": (1024, 1024), "bounces": 12},
}

# Limits of the options (what Cycles, Blender and H.264 accept).
MAX_FRAMES = 10_000
MAX_FPS = 240
MAX_SEED = 2**31 - 1  # Cycles' seed is a 32-bit int
MAX_SAMPLES = 2**24  # Cycles' maximum
MAX_SIZE = 16_384

# Cycles' light passes written by --passes, as Blender names the layers of its multilayer EXR.
VIEW_LAYER = "ViewLayer"
EXR_PASSES = (
    ("combined", "Combined"),
    ("diffuse_direct", "Diffuse Direct"), ("diffuse_indirect", "Diffuse Indirect"), ("diffuse_color", "Diffuse Color"),
    ("glossy_direct", "Glossy Direct"), ("glossy_indirect", "Glossy Indirect"), ("glossy_color", "Glossy Color"),
    ("transmission_direct", "Transmission Direct"), ("transmission_indirect", "Transmission Indirect"),
    ("transmission_color", "Transmission Color"),
    ("emit", "Emission"), ("environment", "Environment"),
)
EXR_LAYERS = tuple(f"{VIEW_LAYER}.{name}" for _, name in EXR_PASSES)

# What a contact-sheet row can show: a light pass is (direct + indirect) x colour, as Cycles'
# compositor recombines them, so the rows of one frame add up to the combined image.
SHEET_PASSES = {
    "combined": ("Combined", (("Combined",), None)),
    "diffuse": ("Diffuse", (("Diffuse Direct", "Diffuse Indirect"), "Diffuse Color")),
    "diffuse_direct": ("Diffuse direct", (("Diffuse Direct",), "Diffuse Color")),
    "diffuse_indirect": ("Diffuse indirect", (("Diffuse Indirect",), "Diffuse Color")),
    "glossy": ("Glossy", (("Glossy Direct", "Glossy Indirect"), "Glossy Color")),
    "glossy_direct": ("Glossy direct", (("Glossy Direct",), "Glossy Color")),
    "glossy_indirect": ("Glossy indirect", (("Glossy Indirect",), "Glossy Color")),
    "transmission": ("Transmission", (("Transmission Direct", "Transmission Indirect"), "Transmission Color")),
    "transmission_direct": ("Transmission direct", (("Transmission Direct",), "Transmission Color")),
    "transmission_indirect": ("Transmission indirect", (("Transmission Indirect",), "Transmission Color")),
    "emission": ("Emission", (("Emission",), None)),
    "environment": ("Environment", (("Environment",), None)),
}
DEFAULT_SHEET_PASSES = ("combined", "diffuse", "glossy", "transmission")


class InputError(ValueError):
    """Bad command-line input other than a spec (missing .blend, bad chunk, unreadable HDRI, ...)."""


class RenderFailed(RuntimeError):
    """A frame, the MP4, the contact sheet or the sidecar could not be produced."""


# -- options -------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CameraChoice:
    """``--camera``: a camera named in the .blend, or elevation / focal length / distance (None: fitted)."""

    name: str = None
    elevation: float = None  # degrees above the horizon
    focal: float = None  # mm, on a 36 mm sensor
    distance: float = None  # from the subject's centre; None: the closest that keeps everything in view

    @property
    def is_default(self):
        return self == CameraChoice()

    def describe(self):
        if self.name:
            return {"camera": self.name}
        return {k: v for k, v in (("elevation", self.elevation), ("focal", self.focal),
                                  ("distance", self.distance)) if v is not None}


CAMERA_KEYS = {"elevation": (-89.0, 89.0), "focal": (1.0, 5000.0), "distance": (1e-4, 1e6)}


def parse_camera(text):
    """``elevation=20,focal=85,distance=4`` (any subset) or the name of a camera in the ``--blend`` file."""
    if text is None or not text.strip():  # empty: the default (as farm templates pass an unset value)
        return CameraChoice()
    if "=" not in text:
        return CameraChoice(name=text.strip())
    values = {}
    for part in text.split(","):
        key, sep, value = part.partition("=")
        key = key.strip().lower()
        if not sep or key not in CAMERA_KEYS:
            raise InputError(f"--camera {text!r}: {part.strip()!r} is not one of "
                             f"{', '.join(k + '=...' for k in CAMERA_KEYS)}")
        if key in values:
            raise InputError(f"--camera {text!r}: {key} given twice")
        if key == "distance" and value.strip().lower() == "auto":
            continue
        lo, hi = CAMERA_KEYS[key]
        values[key] = _number(f"--camera {key}", value, lo, hi)
    return CameraChoice(**values)


def _number(what, text, lo, hi):
    try:
        x = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{what} {text!r}: not a number") from None
    if not math.isfinite(x) or not lo <= x <= hi:
        raise InputError(f"{what} {text}: must be between {lo:g} and {hi:g}")
    return x


def check_int(what, value, lo, hi):
    if not lo <= value <= hi:
        raise InputError(f"{what} {value}: must be between {lo} and {hi}")
    return value


def check_float(what, value, lo, hi):
    return _number(what, value, lo, hi)


def parse_resolution(text):
    """``256`` or ``640x360`` -> (w, h); H.264 needs even sizes."""
    parts = text.lower().split("x")
    try:
        size = tuple(int(p) for p in parts)
    except ValueError:
        raise InputError(f"--resolution {text!r}: expected N or WxH, e.g. 256 or 640x360") from None
    if len(size) == 1:
        size = size * 2
    if len(size) != 2 or min(size) < 2 or max(size) > MAX_SIZE:
        raise InputError(f"--resolution {text!r}: expected N or WxH with sizes from 2 to {MAX_SIZE}")
    if size[0] % 2 or size[1] % 2:
        raise InputError(f"--resolution {text!r}: width and height must be even (the MP4 uses H.264 4:2:0)")
    return size


def parse_sheet_passes(text):
    names = tuple(s.strip().lower() for s in text.split(",") if s.strip())
    bad = [n for n in names if n not in SHEET_PASSES]
    if not names or bad:
        raise InputError(f"--sheet-passes {text!r}: choose from {', '.join(SHEET_PASSES)}")
    return names


def parse_chunk(chunk, frames):
    try:
        i, n = (int(p) for p in chunk.split("/"))
    except ValueError:
        raise InputError(f"--chunk {chunk!r}: expected I/N, e.g. 2/4") from None
    if not 1 <= i <= n:
        raise InputError(f"--chunk {chunk!r}: I must be between 1 and N")
    if n > frames:
        raise InputError(f"--chunk {chunk!r}: more chunks than the {frames} frames")
    return i, n


def frame_window(frames, frame_start=None, frame_end=None, chunk=None):
    """The (start, end) 1-based inclusive frames to render; ``chunk`` is ``"I/N"`` (I from 1).

    Chunks split the sequence into N contiguous parts whose sizes differ by at most one frame, so N
    farm tasks cover every frame exactly once.
    """
    if not 1 <= frames <= MAX_FRAMES:
        raise InputError(f"--frames {frames}: must be between 1 and {MAX_FRAMES}")
    if chunk is not None:
        if frame_start is not None or frame_end is not None:
            raise InputError("use either --chunk or --frame-start/--frame-end, not both")
        i, n = parse_chunk(chunk, frames)
        return (i - 1) * frames // n + 1, i * frames // n
    start = 1 if frame_start is None else frame_start
    end = frames if frame_end is None else frame_end
    if not 1 <= start <= end <= frames:
        raise InputError(f"frames {start}..{end}: need 1 <= --frame-start <= --frame-end <= --frames ({frames})")
    return start, end


# -- materials to turn ------------------------------------------------------------------------------


@dataclass
class Job:
    """One material to turn: where it comes from and how it is labelled."""

    name: str  # output folder and file prefix
    label: str  # stamped on the contact sheet
    mode: str  # layering mode(s), stamped beside the label
    spec: object = None  # a spec (from JSON) ...
    blend: str = None  # ... or a material appended from this .blend
    material_name: str = None
    _identity: dict = None

    @property
    def identity(self):
        """What the material is, for the frames' fingerprints."""
        if self._identity is None:
            self._identity = (state.spec_material(self.spec) if self.spec is not None
                              else state.blend_material(self.blend, self.material_name))
        return self._identity

    def material(self):
        """The Blender material (built from the spec, or appended from the .blend)."""
        if self.spec is not None:
            from lama_layers import api

            return api.build_material(self.label, self.spec)
        import bpy

        with bpy.data.libraries.load(self.blend, link=False) as (_src, dst):
            dst.materials = [self.material_name]
        mat = dst.materials[0]
        if mat is None:
            raise InputError(f"{self.blend}: material {self.material_name!r} could not be appended")
        return mat


def jobs_from_specs(paths):
    """One job per spec JSON file; raises ``SpecError`` naming the file and key."""
    jobs = []
    for path in paths:
        spec = specs_mod.load_spec(path)
        stem = os.path.splitext(os.path.basename(path))[0]
        jobs.append(Job(name=slug(stem), label=stem, mode=describe_modes(spec), spec=spec))
    check_unique(jobs)
    return jobs


def check_blend(path):
    """InputError unless ``path`` is a readable .blend file (checked without bpy: its header)."""
    if not os.path.exists(path):
        raise InputError(f"{path}: .blend file not found")
    if os.path.isdir(path):
        raise InputError(f"{path}: is a folder, not a .blend file")
    try:
        with open(path, "rb") as fh:
            head = fh.read(12)
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from None
    # Plain, gzip- or zstd-compressed .blend files.
    if not (head.startswith(b"BLENDER") or head[:2] == b"\x1f\x8b" or head[:4] == b"\x28\xb5\x2f\xfd"):
        raise InputError(f"{path}: not a .blend file")


def check_unique(jobs):
    seen = {}
    for job in jobs:
        if job.name in seen:
            raise InputError(f"materials {seen[job.name]!r} and {job.label!r} would share the output folder "
                             f"{job.name!r}")
        seen[job.name] = job.label


def slug(text):
    out = "".join(c if c.isalnum() or c in "-_" else "_" for c in text.strip())
    return out.strip("_") or "material"


def describe_modes(spec):
    """What a spec layers, outermost first: ``ROUGH COATING / FRESNEL BLEND``; a base's kind otherwise.

    Auto is shown with what it resolves to, because that is what renders.
    """
    if isinstance(spec, specs_mod.Layer):
        mode = specs_mod.resolve_mode(spec).replace("_", " ")
        if spec.mode == "AUTO":
            mode = f"AUTO={mode}"
        inner = describe_modes(spec.base) if isinstance(spec.base, specs_mod.Layer) else ""
        return f"{mode} / {inner}" if inner else mode
    return specs_mod.kind_of(spec).upper()



# -- HDRIs ----------------------------------------------------------------------------------------------


def studio_lights():
    """Blender's lookdev HDRIs (``datafiles/studiolights/world``): {name: path}, e.g. ``studio``, ``forest``."""
    folder = images.blender_datafiles("studiolights", "world")
    if not folder:
        return {}
    return {os.path.splitext(f)[0]: os.path.join(folder, f) for f in sorted(os.listdir(folder))
            if f.lower().endswith((".exr", ".hdr"))}


def resolve_hdri(text):
    """(path, label) for ``--hdri NAME|FILE``, checked by reading every pixel; InputError otherwise."""
    lights = studio_lights()
    if text in lights:
        path, label = lights[text], text
    else:
        path, label = os.path.abspath(text), os.path.basename(text)
        if not os.path.exists(path):
            names = ", ".join(lights) or "none found"
            raise InputError(f"--hdri {text}: no such file, and not a Blender studio light ({names})")
        if os.path.isdir(path):
            raise InputError(f"--hdri {text}: is a folder, not an image")
    try:
        px = images.read(path)
    except OSError as e:
        raise InputError(f"--hdri {text}: cannot read it as an image ({e})") from None
    if px.ndim != 3 or px.shape[0] < 2 or px.shape[1] < 2:
        raise InputError(f"--hdri {text}: image of {px.shape[1]}x{px.shape[0]} pixels is too small")
    if not np.isfinite(px).all():
        raise InputError(f"--hdri {text}: has NaN or infinite pixels")
    return path, label


# -- settings -----------------------------------------------------------------------------------------------


@dataclass
class Settings:
    frames: int = 24
    samples: int = 16
    resolution: tuple = (256, 256)
    bounces: int = 6
    frame_start: int = 1  # 1-based, inclusive
    frame_end: int = None  # None: the last frame
    overwrite: bool = False
    light_spin: bool = False
    exr: bool = False
    seed: int = 0
    # Lookdev, not measurement: clamp indirect samples so caustic fireflies (ground seeing the ball's
    # glossy lobes) do not swamp a low-sample preview. 0 turns clamping off, as render.configure pins it.
    clamp_indirect: float = 2.0
    fps: int = 24
    sheet_frames: int = 8
    sheet_columns: int = 4
    engine: str = "cycles"
    device: str = "cpu"  # asked for: cpu, gpu, auto (lookdev.resolve_device says what renders)
    hdri: str = None  # an image path; None: the procedural gradient stage with its key light
    hdri_label: str = None
    hdri_rotation: float = 0.0  # degrees
    hdri_strength: float = 1.0
    scene_blend: str = None  # the .blend --object and a named --camera come from
    object_name: str = None  # None: the shader ball
    camera: CameraChoice = field(default_factory=CameraChoice)
    passes: bool = False  # multilayer EXR of Cycles' light passes per frame
    sheet_passes: tuple = ("combined",)  # contact-sheet rows per spin
    finish: bool = True  # encode the MP4 / sheet / sidecar when the sequence is complete
    finish_only: bool = False  # render nothing; finish or fail

    @property
    def spins(self):
        return SPINS if self.light_spin else SPINS[:1]

    @property
    def frame_range(self):
        return range(self.frame_start, (self.frame_end or self.frames) + 1)

    def angle(self, frame):
        return 2 * math.pi * (frame - 1) / self.frames

    def describe(self):
        """The settings as JSON-ready values (sidecar)."""
        w, h = self.resolution
        return {"frames": self.frames, "resolution": [w, h], "samples": self.samples, "bounces": self.bounces,
                "seed": self.seed, "clamp_indirect": self.clamp_indirect, "fps": self.fps,
                "engine": self.engine, "device_requested": self.device, "light_spin": self.light_spin,
                "exr": self.exr, "passes": self.passes, "sheet_passes": list(self.sheet_passes),
                "sheet_frames": self.sheet_frames,
                "hdri": None if self.hdri is None else {"file": self.hdri, "label": self.hdri_label,
                                                       "rotation": self.hdri_rotation,
                                                       "strength": self.hdri_strength},
                "blend": self.scene_blend, "object": self.object_name, "camera": self.camera.describe()}

    def stamp(self, device_text, implementation):
        """The sheet's last title line: engine, implementation, device, light, size, samples."""
        w, h = self.resolution
        engine = {"cycles": "Cycles", "eevee": "EEVEE"}[self.engine]
        light = (f"HDRI {self.hdri_label}" + (f" {self.hdri_rotation:g}\u00b0" if self.hdri_rotation else "")
                 + (f" \u00d7{self.hdri_strength:g}" if self.hdri_strength != 1 else "")
                 if self.hdri else "gradient + key light")
        return (f"{engine} \u00b7 {implementation} \u00b7 {device_text} \u00b7 {light} \u00b7 {w}\u00d7{h} "
                f"\u00b7 {self.samples} spp")


# -- framing ---------------------------------------------------------------------------------------------------


def camera_basis(elevation_deg):
    """(right, up, forward) unit vectors of a camera on the -Y side looking at the stage ``elevation`` above it."""
    e = math.radians(elevation_deg)
    forward = np.array([0.0, math.cos(e), -math.sin(e)])
    right = np.array([1.0, 0.0, 0.0])
    up = np.cross(right, forward)
    return right, up, forward


def half_fov_tangents(focal_mm, aspect, sensor_mm=36.0):
    """tan of the half angles (horizontal, vertical) with the sensor on the larger side (Blender's AUTO fit)."""
    t = sensor_mm / 2 / focal_mm
    return (t, t / aspect) if aspect >= 1 else (t * aspect, t)


def fit_camera(points, elevation_deg, focal_mm, aspect, margin=1.08, distance=None, sensor_mm=36.0):
    """Camera location that keeps every point in view; returns (location, forward) as numpy vectors.

    The camera looks along ``forward`` (from ``elevation_deg``); with ``distance`` None it is the
    closest position with all points inside the frame shrunk by ``margin``, centred on them: each
    point p constrains |p.right - X| <= t (p.forward - Z), a linear bound on the camera's depth
    Z, so the fit is exact, not iterative. With ``distance`` the camera sits that far from the
    points' bounding-box centre along -forward.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    right, up, forward = camera_basis(elevation_deg)
    if distance is not None:
        centre = (p.min(axis=0) + p.max(axis=0)) / 2
        return centre - distance * forward, forward
    tx, ty = half_fov_tangents(focal_mm, aspect, sensor_mm)
    px, py, pz = p @ right, p @ up, p @ forward
    coords = []
    depth = math.inf
    for c, t in ((px, tx / margin), (py, ty / margin)):
        hi, lo = np.min(c + t * pz), np.max(c - t * pz)
        depth = min(depth, (hi - lo) / (2 * t))
        coords.append((hi + lo) / 2)
    return coords[0] * right + coords[1] * up + depth * forward, forward


def in_view(points, location, forward, focal_mm, aspect, sensor_mm=36.0):
    """Whether every point projects inside the frame (for tests and checks)."""
    right, up, _ = camera_basis(math.degrees(math.asin(-forward[2])))
    tx, ty = half_fov_tangents(focal_mm, aspect, sensor_mm)
    d = np.asarray(points, dtype=np.float64).reshape(-1, 3) - location
    z = d @ forward
    return bool((z > 0).all() and (np.abs(d @ right) <= tx * z + 1e-9).all() and
                (np.abs(d @ up) <= ty * z + 1e-9).all())


def cylinder_points(centre_xy, radius, z0, z1, n=24):
    """Points on the rims of the cylinder a spinning object sweeps (framing holds for every frame)."""
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    ring = np.stack([centre_xy[0] + radius * np.cos(a), centre_xy[1] + radius * np.sin(a)], axis=1)
    return np.concatenate([np.column_stack([ring, np.full(n, z)]) for z in (z0, z1)])


# -- output paths ---------------------------------------------------------------------------------------------


@dataclass
class SpinPaths:
    """Where one spin of one material writes (all under ``<out>/<job name>/``)."""

    folder: str
    prefix: str

    def png(self, frame):
        return os.path.join(self.folder, f"{self.prefix}.{frame:04d}.png")

    def exr(self, frame):
        return os.path.join(self.folder, "exr", f"{self.prefix}.{frame:04d}.exr")

    def passes_exr(self, frame):
        return os.path.join(self.folder, "passes", f"{self.prefix}.{frame:04d}.exr")

    @property
    def mp4(self):
        return os.path.join(self.folder, f"{self.prefix}.mp4")


def spin_paths(out_dir, job_name, spin):
    folder = os.path.join(out_dir, job_name)
    return SpinPaths(folder, job_name if spin == "object" else f"{job_name}_light")


def sheet_path(out_dir, job_name):
    return os.path.join(out_dir, job_name, f"{job_name}_sheet.png")


def sidecar_path(out_dir, job_name):
    return os.path.join(out_dir, job_name, f"{job_name}.json")


def lock_path(folder):
    return os.path.join(folder, ".lama_turntable.lock")


def overview_path(out_dir):
    return os.path.join(out_dir, "turntables_sheet.png")


# -- text ------------------------------------------------------------------------------------------------------


def frames_text(frames):
    """``frames 1-3,7 (4)``; ``nothing`` for none."""
    frames = sorted(frames)
    if not frames:
        return "nothing"
    runs, start, prev = [], frames[0], frames[0]
    for f in frames[1:] + [None]:
        if f is not None and f == prev + 1:
            prev = f
            continue
        runs.append(str(start) if start == prev else f"{start}-{prev}")
        if f is not None:
            start = prev = f
    return f"frames {','.join(runs)} ({len(frames)})"


def pick_frames(frames, count):
    """``count`` evenly spaced items of ``frames``, first included."""
    frames = list(frames)
    if count >= len(frames):
        return frames
    return [frames[i * len(frames) // count] for i in range(count)]


def angle_label(frame, frames):
    return f"{360 * (frame - 1) / frames:g}\u00b0"


# -- progress and argv ---------------------------------------------------------------------------------------------
