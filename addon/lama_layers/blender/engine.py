"""Which implementation a scene renders Lama materials with, and the bpy quirks of compiling OSL.

Every Lama node group carries two implementations of each material: an OSL
shader (exact: Cycles' own closures, ``layer()``, colour weights) and native
Blender nodes. The renderer picks, with no setting and no handler: a Mix
Shader between them is driven by an output of the OSL shader, which only OSL
runs (docs/engines.md). So

* Cycles with Open Shading Language on the CPU, or on an OptiX GPU: OSL;
* Cycles with SVM (every CUDA, HIP, Metal and oneAPI GPU, and the CPU with
  OSL off) and EEVEE (the viewport's Material Preview): native.
"""

import os
import sys

import bpy

OSL, NATIVE = "osl", "native"


def fix_oslquery_path():
    """Put Blender's bundled ``oslquery`` on sys.path (the bpy wheel ships it off sys.path).

    The bpy wheel has it in ``<LOCAL>/python/lib/python3.x/site-packages``,
    which Cycles' script-node compiler imports from. Idempotent.
    """
    local = bpy.utils.resource_path("LOCAL")
    ver = f"python{sys.version_info.major}.{sys.version_info.minor}"
    for folder in (os.path.join(local, "python", "lib", ver, "site-packages"),
                   os.path.join(local, "python", "lib", "site-packages")):
        if os.path.isdir(folder) and folder not in sys.path:
            sys.path.insert(0, folder)


def gpu_backend():
    """Cycles' compute device type in the preferences (NONE, CUDA, OPTIX, HIP, METAL, ONEAPI)."""
    prefs = bpy.context.preferences.addons.get("cycles")
    return getattr(prefs.preferences, "compute_device_type", "NONE") if prefs else "NONE"


def gpu_devices_enabled(backend):
    prefs = bpy.context.preferences.addons.get("cycles")
    if prefs is None or backend == "NONE":
        return False
    try:
        devices = prefs.preferences.get_devices_for_type(backend)
    except (AttributeError, TypeError, ValueError):
        return False
    return any(d.use and d.type == backend for d in devices)


def implementation(scene):
    """(OSL or NATIVE, a sentence saying why) for what ``scene`` renders Lama materials with."""
    engine = scene.render.engine
    if engine != "CYCLES":
        name = {"BLENDER_EEVEE": "EEVEE", "BLENDER_WORKBENCH": "Workbench"}.get(engine, engine)
        return NATIVE, f"{name} renders the native implementation"
    if not scene.cycles.shading_system:
        return NATIVE, "Cycles with SVM renders the native implementation (Open Shading Language is off)"
    if scene.cycles.device == "GPU":
        backend = gpu_backend()
        if backend == "OPTIX" and gpu_devices_enabled(backend):
            return OSL, "Cycles OSL on OptiX renders the exact OSL implementation"
        if backend not in ("NONE", "OPTIX") and gpu_devices_enabled(backend):
            return NATIVE, (f"Cycles on {backend} cannot run OSL and renders the native implementation "
                            "(only the CPU and OptiX run OSL)")
        # no usable GPU: Cycles falls back to the CPU, which runs OSL
    return OSL, "Cycles with Open Shading Language renders the exact OSL implementation"
