"""Image files of the lab through OpenImageIO: checked, atomic writes, metadata, multilayer EXR.

Every process uses Blender's own ``OpenImageIO`` module (3.0.x). The bpy wheel ships it off
sys.path, in ``bpy/<X.Y>/python/lib/pythonX.Y/site-packages`` beside ``oslquery``; it imports
without bpy (its libraries are found through its RPATH), so bpy-free code -- the contact sheets,
unit tests -- and bpy processes read and write images with the same library. Measured
(bpy 5.0.1): the import takes 0.1 s without bpy; the PyPI OpenImageIO wheel cannot share a
process with bpy's ``oslquery``, Blender's module can (it *is* the library bpy loads).

Pixels are float32 or uint8 HxWxC arrays, top row first. A write goes to a unique temporary name
beside the target (so two processes writing the same file never collide), is read back in full
and compared, and only then renamed over the target: a failed or short write -- a full disk --
raises :class:`ImageWriteError` and leaves nothing that a later run could take as done.

String metadata (``meta``) is stored in the file's header (PNG text chunks, EXR attributes) under
``lama:<key>``: a frame carries the fingerprint of what made it (``lookdev_state``).
"""

import errno
import glob
import importlib.util
import os
import sys
import uuid

import numpy as np

from .metrics import linear_to_srgb

META_PREFIX = "lama:"


class ImageWriteError(OSError):
    """An image could not be written completely (the message says which and why)."""


class ImageReadError(OSError):
    """An image is missing, truncated or unreadable."""


class ImageSizeError(ImageReadError):
    """An image is readable but not of the expected size."""


# -- finding Blender's OpenImageIO (and its other data files) without importing bpy ------------------


def bpy_package_dir():
    """The installed bpy package's folder (the wheel's ``bpy/``), found without importing it; None if absent."""
    mod = sys.modules.get("bpy")
    path = getattr(mod, "__file__", None) if mod is not None else None
    if path:
        return os.path.dirname(path)
    try:
        spec = importlib.util.find_spec("bpy")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    return list(spec.submodule_search_locations)[0]


def blender_version_dirs():
    """``bpy/<X.Y>/`` folders of the installed bpy wheel (or of the running Blender), newest first."""
    roots = []
    if "bpy" in sys.modules:
        try:
            import bpy

            roots.append(os.path.dirname(bpy.utils.resource_path("LOCAL").rstrip(os.sep)))
        except (AttributeError, RuntimeError):
            pass
    base = bpy_package_dir()
    if base:
        roots.append(base)
    found = []
    for root in roots:
        for d in sorted(glob.glob(os.path.join(root, "[0-9]*.[0-9]*")), reverse=True):
            if os.path.isdir(d) and d not in found:
                found.append(d)
    return found


def blender_datafiles(*parts):
    """A path under Blender's ``datafiles`` (fonts, studio lights), or None if not found."""
    for d in blender_version_dirs():
        path = os.path.join(d, "datafiles", *parts)
        if os.path.exists(path):
            return path
    return None


def _oiio_folder():
    for d in blender_version_dirs():
        for sp in glob.glob(os.path.join(d, "python", "lib", "python3*", "site-packages")):
            if os.path.isdir(os.path.join(sp, "OpenImageIO")):
                return sp
    return None


_OIIO = None


def oiio():
    """Blender's OpenImageIO module (imported once)."""
    global _OIIO
    if _OIIO is None:
        if "bpy" in sys.modules:
            from lama_layers.blender import engine

            engine.fix_oslquery_path()
        folder = _oiio_folder()
        if folder and folder not in sys.path:
            sys.path.insert(0, folder)
        try:
            import OpenImageIO
        except ImportError as e:
            raise ImportError("OpenImageIO not found: the lab uses the module inside the bpy wheel "
                              f"(pip install -r requirements.txt) ({e})") from None
        _OIIO = OpenImageIO
    return _OIIO


def _msg(text):
    """An OpenImageIO error as one line."""
    return "; ".join(line.strip() for line in str(text).splitlines() if line.strip())


# -- reading ------------------------------------------------------------------------------------------


def _open(path):
    o = oiio()
    if not os.path.isfile(path):
        raise ImageReadError(errno.ENOENT, f"{path}: no such image file")
    inp = o.ImageInput.open(str(path))
    if inp is None:
        raise ImageReadError(f"{path}: cannot read image ({_msg(o.geterror()) or 'unknown format'})")
    return inp


def _read_subimage(inp, path, fmt):
    o = oiio()
    spec = inp.spec()
    px = inp.read_image(fmt)
    if px is None or inp.has_error:
        raise ImageReadError(f"{path}: cannot read image ({_msg(inp.geterror()) or _msg(o.geterror())})")
    px = np.asarray(px)
    return px.reshape(spec.height, spec.width, spec.nchannels)


def _read(path, fmt, dtype):
    inp = _open(path)
    try:
        return _read_subimage(inp, path, fmt).astype(dtype, copy=False)
    finally:
        inp.close()


def read(path):
    """Float pixels (HxWxC float32, top row first): linear for an EXR, display values in [0, 1] for a PNG."""
    return _read(path, oiio().FLOAT, np.float32)


def read_uint8(path):
    """8-bit pixels (HxWxC uint8) of an 8-bit image, as stored."""
    return _read(path, oiio().UINT8, np.uint8)


def _meta_of(spec):
    out = {}
    for attr in spec.extra_attribs:
        if attr.name.startswith(META_PREFIX):
            out[attr.name[len(META_PREFIX):]] = str(attr.value)
    return out


def read_meta(path):
    """The ``lama:`` metadata of an image's header (no pixels read)."""
    inp = _open(path)
    try:
        return _meta_of(inp.spec())
    finally:
        inp.close()


def verify(path, size=None, layers=None):
    """Read every pixel of every subimage; return the header's ``lama:`` metadata.

    Raises :class:`ImageReadError` if the file is missing, truncated or unreadable, if its size is
    not ``size`` (w, h), or if it lacks one of ``layers`` (subimage names, for multilayer EXR).
    """
    inp = _open(path)
    try:
        meta = _meta_of(inp.spec())
        names, i = [], 0
        while inp.seek_subimage(i, 0):
            spec = inp.spec()
            if size is not None and (spec.width, spec.height) != tuple(size):
                raise ImageSizeError(f"{path}: is {spec.width}x{spec.height}, expected {size[0]}x{size[1]}")
            _read_subimage(inp, path, oiio().FLOAT)
            names.append(spec.getattribute("name") or "")
            i += 1
        missing = [n for n in (layers or ()) if n not in names]
        if missing:
            raise ImageReadError(f"{path}: has no layer {', '.join(missing)}")
        return meta
    finally:
        inp.close()


def readable(path, size=None):
    """Whether ``path`` is a complete, readable image (of ``size`` if given)."""
    try:
        verify(path, size)
        return True
    except OSError:
        return False


def read_layers(path):
    """A multilayer (multi-part) EXR as ``{subimage name: HxWxC float32}``, channel names dropped."""
    inp = _open(path)
    out = {}
    try:
        i = 0
        while inp.seek_subimage(i, 0):
            name = inp.spec().getattribute("name") or f"subimage{i}"
            out[name] = _read_subimage(inp, path, oiio().FLOAT).astype(np.float32, copy=False)
            i += 1
    finally:
        inp.close()
    return out


def layer_channels(path):
    """``{subimage name: channel names}`` of an image (header only)."""
    inp = _open(path)
    out = {}
    try:
        i = 0
        while inp.seek_subimage(i, 0):
            spec = inp.spec()
            out[spec.getattribute("name") or f"subimage{i}"] = tuple(spec.channelnames)
            i += 1
    finally:
        inp.close()
    return out


# -- writing ------------------------------------------------------------------------------------------


def temp_name(path):
    """A unique temporary name beside ``path`` (same folder, so the rename is atomic)."""
    folder, base = os.path.split(os.path.abspath(path))
    root, ext = os.path.splitext(base)
    return os.path.join(folder, f".{root}.{uuid.uuid4().hex[:12]}.part{ext}")


def _space_hint(folder):
    try:
        st = os.statvfs(folder)
    except OSError:
        return ""
    free = st.f_bavail * st.f_frsize
    return f"; {free} bytes free on the disk: is it full?" if free < 4 * 1024 * 1024 else ""


def _write_parts(parts, path, meta, compare=True):
    """Write ``parts`` = [(spec, pixels)] (one per subimage) to ``path`` atomically, checked by reading back."""
    o = oiio()
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    tmp = temp_name(path)
    try:
        for spec, _ in parts:
            for k, v in (meta or {}).items():
                spec.attribute(META_PREFIX + k, str(v))
            if path.lower().endswith(".exr"):
                spec.attribute("compression", "zip")
        out = o.ImageOutput.create(tmp)
        if out is None:
            raise ImageWriteError(f"{path}: no image writer for it ({_msg(o.geterror())})")
        if len(parts) > 1:
            ok = out.open(tmp, [s for s, _ in parts])
        else:
            ok = out.open(tmp, parts[0][0])
        for i, (spec, px) in enumerate(parts):
            if i:
                ok = ok and out.open(tmp, spec, "AppendSubimage")
            ok = ok and out.write_image(px)
        ok = out.close() and ok
        if not ok:
            raise ImageWriteError(f"{path}: write failed ({_msg(out.geterror()) or _msg(o.geterror())}"
                                  f"{_space_hint(folder)})")
        try:
            inp = _open(tmp)
        except ImageReadError:
            raise ImageWriteError(f"{path}: short write, the file written cannot be read back"
                                  f"{_space_hint(folder)}") from None
        try:
            for i, (spec, px) in enumerate(parts):
                if not inp.seek_subimage(i, 0):
                    raise ImageWriteError(f"{path}: part {i} missing after writing{_space_hint(folder)}")
                try:
                    back = _read_subimage(inp, tmp, spec.format)
                except ImageReadError:
                    raise ImageWriteError(f"{path}: short write, the file written cannot be read back"
                                          f"{_space_hint(folder)}") from None
                if back.shape != px.shape or (compare and not np.array_equal(back, px, equal_nan=True)):
                    raise ImageWriteError(f"{path}: what was read back differs from what was written"
                                          f"{_space_hint(folder)}")
        finally:
            inp.close()
        os.replace(tmp, path)
    except OSError as e:
        if os.path.exists(tmp):
            os.remove(tmp)
        if isinstance(e, ImageWriteError):
            raise
        if e.errno == errno.ENOSPC:
            raise ImageWriteError(errno.ENOSPC, f"{path}: no space left on the disk") from None
        raise ImageWriteError(f"{path}: cannot write image ({e.strerror or e}{_space_hint(folder)})") from None
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path


def _spec(px, fmt, channelnames=None, name=None):
    o = oiio()
    h, w = px.shape[:2]
    c = 1 if px.ndim == 2 else px.shape[2]
    spec = o.ImageSpec(w, h, c, fmt)
    if channelnames:
        spec.channelnames = tuple(channelnames)
    if name:
        spec.attribute("name", name)
    return spec


def write_exr(pixels, path, meta=None):
    """Write float pixels (linear) as a 32-bit float EXR (ZIP)."""
    px = np.ascontiguousarray(pixels, np.float32)
    return _write_parts([(_spec(px, oiio().FLOAT), px)], path, meta)


def write_png(pixels, path, meta=None):
    """Write display-encoded pixels (floats in [0, 1], or uint8) as an 8-bit PNG."""
    px = np.asarray(pixels)
    if px.dtype != np.uint8:
        px = np.round(np.clip(np.nan_to_num(px, nan=0.0), 0.0, 1.0) * 255.0).astype(np.uint8)
    px = np.ascontiguousarray(px)
    return _write_parts([(_spec(px, oiio().UINT8), px)], path, meta)


def write_layers(layers, path, meta=None):
    """Write a multi-part EXR: ``layers`` = [(subimage name, channel names, HxWxC float pixels)].

    The parts are named as Blender names them (``ViewLayer.Diffuse Direct``, channels
    ``ViewLayer.Diffuse Direct.R`` ...), so Blender, Nuke and OpenImageIO read the file as
    Blender's own multilayer EXR.
    """
    parts = []
    for name, channels, px in layers:
        px = np.ascontiguousarray(px, np.float32)
        parts.append((_spec(px, oiio().FLOAT, channels, name), px))
    return _write_parts(parts, path, meta)


def copy_exr_layers(src, path, meta=None):
    """Rewrite a multilayer EXR (every part, channel names kept) to ``path`` with ``meta`` added."""
    channels = layer_channels(src)
    pixels = read_layers(src)
    return write_layers([(n, channels[n], pixels[n]) for n in channels], path, meta)


def srgb_to_linear(x):
    x = np.asarray(x, np.float64)
    return np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4))


def linear_to_display(pixels):
    """Linear RGB(A) -> sRGB-encoded floats in [0, 1] (alpha kept as is)."""
    px = np.asarray(pixels, np.float64)
    out = linear_to_srgb(np.clip(np.nan_to_num(px[..., :3], nan=0.0), 0.0, 1.0))
    if px.shape[-1] == 4:
        out = np.concatenate([out, px[..., 3:4]], axis=-1)
    return out


def write_linear_png(pixels, path, meta=None):
    """Write linear RGB(A) pixels as an sRGB-encoded 8-bit PNG (alpha kept as is)."""
    return write_png(linear_to_display(pixels), path, meta)
