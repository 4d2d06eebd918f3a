"""Rendering helpers shared by tests, scripts and the add-on.

Everything that renders goes through :func:`configure_cycles` so every image
of the project is made with the same pinned settings: Cycles on CPU with OSL,
a fixed seed, no denoiser, no adaptive sampling, the Standard view transform
and float EXR output (DESIGN.md: exact-value tests need colour management
pinned).
"""

import os
import sys
import time

import bpy
import numpy as np

from ..core.metrics import linear_to_srgb


class OSLUnavailable(RuntimeError):
    """The scene cannot render Lama nodes (OSL off, or a device without OSL)."""


def fix_oslquery_path():
    """Put Blender's bundled ``oslquery`` on sys.path (DESIGN.md, bpy quirks).

    The bpy wheel ships it in ``<LOCAL>/python/lib/python3.11/site-packages``
    without adding that folder to sys.path, and Cycles' script-node compiler
    imports it. Idempotent.
    """
    local = bpy.utils.resource_path("LOCAL")
    ver = f"python{sys.version_info.major}.{sys.version_info.minor}"
    for folder in (os.path.join(local, "python", "lib", ver, "site-packages"),
                   os.path.join(local, "python", "lib", "site-packages")):
        if os.path.isdir(folder) and folder not in sys.path:
            sys.path.insert(0, folder)


def osl_problem(scene):
    """A sentence saying why ``scene`` cannot render Lama nodes, or None."""
    if scene.render.engine != "CYCLES":
        return f"render engine is {scene.render.engine}; Lama nodes need Cycles"
    if not scene.cycles.shading_system:
        return ("Cycles renders with SVM; Lama nodes need Open Shading Language "
                "(Render Properties > Open Shading Language)")
    if scene.cycles.device != "CPU":
        # OSL runs on CPU (and OptiX); CUDA/HIP/Metal/oneAPI silently fall back to SVM.
        prefs = bpy.context.preferences.addons.get("cycles")
        backend = getattr(prefs.preferences, "compute_device_type", "NONE") if prefs else "NONE"
        if backend not in ("NONE", "OPTIX"):
            return f"device GPU ({backend}) cannot run OSL; render on CPU (or OptiX)"
    return None


def enable_osl(scene):
    """Switch ``scene`` to Cycles with OSL on the CPU."""
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.shading_system = True


def require_osl(scene):
    problem = osl_problem(scene)
    if problem:
        raise OSLUnavailable(problem + " -- run `lama.enable_osl` or call lama_layers.blender.render.enable_osl(scene)")


def configure_cycles(scene, *, samples=16, resolution=(32, 32), seed=0, bounces=8,
                     film_filter=1.5, threads=0, transparent=False):
    """Pin every setting that changes pixel values (see module docstring)."""
    fix_oslquery_path()
    enable_osl(scene)
    c = scene.cycles
    c.samples = samples
    c.seed = seed
    c.use_animated_seed = False
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.max_bounces = bounces
    c.diffuse_bounces = bounces
    c.glossy_bounces = bounces
    c.transmission_bounces = bounces
    c.transparent_max_bounces = bounces
    c.volume_bounces = bounces
    c.sample_clamp_direct = 0.0
    c.sample_clamp_indirect = 0.0
    c.caustics_reflective = True
    c.caustics_refractive = True
    c.blur_glossy = 0.0
    c.filter_width = film_filter
    c.pixel_filter_type = "BOX" if film_filter <= 0.01 else "BLACKMAN_HARRIS"
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = transparent
    scene.render.threads_mode = "FIXED" if threads else "AUTO"
    if threads:
        scene.render.threads = threads
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    scene.display_settings.display_device = "sRGB"


def render_exr(scene, path):
    """Render ``scene`` to a float EXR at ``path``; return (pixels RGBA float32 HxWx4, seconds)."""
    require_osl(scene)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    settings = scene.render.image_settings
    settings.media_type = "IMAGE"
    settings.file_format = "OPEN_EXR"
    settings.color_depth = "32"
    settings.exr_codec = "ZIP"
    scene.render.filepath = path
    start = time.perf_counter()
    bpy.ops.render.render(write_still=True, scene=scene.name)
    seconds = time.perf_counter() - start
    return read_exr(path), seconds


def read_exr(path):
    """Float RGBA pixels of an image file, top row first (HxWx4 float32): linear for an EXR,
    the stored (display-encoded) values for an 8-bit PNG."""
    img = bpy.data.images.load(path, check_existing=False)
    try:
        w, h = img.size
        px = np.empty(w * h * 4, dtype=np.float32)
        img.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(img)
    return px.reshape(h, w, 4)[::-1].copy()


def write_png(pixels, path):
    """Write linear RGB(A) float pixels (top row first) as an sRGB 8-bit PNG."""
    h, w = pixels.shape[:2]
    rgba = np.ones((h, w, 4), dtype=np.float32)
    rgba[..., :3] = linear_to_srgb(np.clip(pixels[..., :3], 0.0, 1.0))
    img = bpy.data.images.new("lama_png_tmp", w, h, alpha=True, float_buffer=False)
    try:
        img.colorspace_settings.name = "Non-Color"  # pixels are already display-encoded
        img.pixels.foreach_set(rgba[::-1].ravel())
        img.filepath_raw = path
        img.file_format = "PNG"
        img.save()
    finally:
        bpy.data.images.remove(img)

