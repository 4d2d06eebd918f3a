"""Rendering helpers of the lab: every image the lab makes goes through :func:`configure`.

Pinned so images are comparable: a fixed seed, no denoiser, no adaptive
sampling, the Standard view transform and float EXR output. ``backend``
picks what renders the Lama materials:

* ``osl``   -- Cycles with Open Shading Language on the CPU (the exact OSL implementation);
* ``svm``   -- Cycles with SVM on the CPU (the native implementation, as every non-OptiX GPU);
* ``eevee`` -- EEVEE (the native implementation, as the viewport's Material Preview).
"""

import os
import time

import bpy
import numpy as np

from lama_layers.blender import engine

BACKENDS = ("osl", "svm", "eevee")
# Blender 5.0's default is Tabulated Sobol, 5.2's Automatic, which draws other samples: unpinned, a
# 5.2 render differs from the 5.0 one of the same seed as another seed would (measured). Pinned, 5.2.3
# renders 5.0.1's truth to an RMSE of 1e-5 (float rounding; seed to seed: 0.056).
SAMPLING_PATTERN = "TABULATED_SOBOL"


class RenderError(RuntimeError):
    """A render produced no image, or an image that cannot be right."""


def configure(scene, *, backend="osl", samples=16, resolution=(32, 32), seed=0, bounces=8, film_filter=1.5,
              threads=0, transparent=False):
    """Pin every setting that changes pixel values (see the module docstring)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r} is not one of {', '.join(BACKENDS)}")
    engine.fix_oslquery_path()
    if backend == "eevee":
        scene.render.engine = "BLENDER_EEVEE"
        e = scene.eevee
        e.taa_render_samples = samples
        e.use_raytracing = True
    else:
        scene.render.engine = "CYCLES"
        scene.cycles.device = "CPU"
        scene.cycles.shading_system = backend == "osl"
    c = scene.cycles
    c.samples = samples
    c.seed = seed
    c.use_animated_seed = False
    c.use_adaptive_sampling = False
    c.sampling_pattern = SAMPLING_PATTERN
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
    scene.render.filter_size = max(film_filter, 0.0)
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


def backend_of(scene):
    if scene.render.engine != "CYCLES":
        return "eevee"
    return "osl" if scene.cycles.shading_system else "svm"


def set_exr_output(scene, multilayer=False):
    settings = scene.render.image_settings
    settings.media_type = "MULTI_LAYER_IMAGE" if multilayer else "IMAGE"
    settings.file_format = "OPEN_EXR_MULTILAYER" if multilayer else "OPEN_EXR"
    settings.color_depth = "32"
    settings.exr_codec = "ZIP"


def render_still(scene, path, multilayer=False):
    """Render ``scene`` to a float EXR (every pass in a multilayer one) at ``path``; return the seconds."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    set_exr_output(scene, multilayer)
    scene.render.filepath = path
    if os.path.exists(path):
        os.remove(path)
    start = time.perf_counter()
    bpy.ops.render.render(write_still=True, scene=scene.name)
    seconds = time.perf_counter() - start
    if not os.path.isfile(path):
        raise RenderError(f"{path}: the render wrote no image")
    return seconds


def render_exr(scene, path):
    """Render ``scene`` to a float EXR at ``path``; return (pixels RGBA float32 HxWx4, top row first, seconds)."""
    seconds = render_still(scene, path)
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
