"""Image files of the lab: read and write through OpenImageIO, checked and atomic.

In a process that imports bpy this is Blender's own ``OpenImageIO`` module
(3.0.x, importable once ``lama_layers.blender.engine.fix_oslquery_path`` put
Blender's site-packages on sys.path); the PyPI OpenImageIO wheel cannot
share a process with bpy (docs/NOTES.md). Pixels are float32 HxWxC arrays,
top row first. A write goes to a temporary name beside the target, is read
back, and only then renamed: a failed or short write (a full disk) raises
:class:`ImageWriteError` and leaves nothing a later run could take as done.
"""

import os
import uuid

import numpy as np

from .metrics import linear_to_srgb


class ImageWriteError(OSError):
    """An image could not be written completely (the message says which and why)."""


def _oiio():
    from lama_layers.blender import engine

    engine.fix_oslquery_path()
    import OpenImageIO

    return OpenImageIO


def read(path):
    """Float pixels (HxWxC float32, top row first): linear for an EXR, display values in [0, 1] for a PNG."""
    oiio = _oiio()
    buf = oiio.ImageBuf(str(path))
    if buf.has_error:
        raise OSError(f"{path}: cannot read image ({buf.geterror()})")
    px = buf.get_pixels(oiio.FLOAT)
    if px is None or px.size == 0:
        raise OSError(f"{path}: cannot read image ({buf.geterror() or 'no pixels'})")
    return np.asarray(px, np.float32).reshape(buf.spec().height, buf.spec().width, buf.spec().nchannels)


def readable(path):
    """Whether ``path`` is a complete, readable image."""
    try:
        read(path)
        return True
    except OSError:
        return False


def _write(pixels, path, fmt):
    oiio = _oiio()
    pixels = np.ascontiguousarray(pixels)
    h, w = pixels.shape[:2]
    c = 1 if pixels.ndim == 2 else pixels.shape[2]
    folder = os.path.dirname(os.path.abspath(path)) or "."
    os.makedirs(folder, exist_ok=True)
    root, ext = os.path.splitext(path)
    tmp = f"{root}.{uuid.uuid4().hex[:8]}.part{ext}"
    try:
        spec = oiio.ImageSpec(w, h, c, fmt)
        if ext.lower() == ".exr":
            spec.attribute("compression", "zip")
        out = oiio.ImageOutput.create(tmp)
        if out is None:
            raise ImageWriteError(f"{path}: no image writer for {ext!r} ({oiio.geterror()})")
        ok = out.open(tmp, spec) and out.write_image(pixels)
        ok = out.close() and ok
        if not ok:
            raise ImageWriteError(f"{path}: write failed ({out.geterror() or oiio.geterror()})")
        back = read(tmp)
        if back.shape[:2] != (h, w):
            raise ImageWriteError(f"{path}: wrote {back.shape[:2]}, expected {(h, w)} (disk full?)")
        os.replace(tmp, path)
    except OSError as e:
        if os.path.exists(tmp):
            os.remove(tmp)
        if isinstance(e, ImageWriteError):
            raise
        raise ImageWriteError(f"{path}: cannot write image ({e})") from None
    return path


def write_exr(pixels, path):
    """Write float pixels (linear) as a 32-bit float EXR (ZIP)."""
    return _write(np.asarray(pixels, np.float32), path, _oiio().FLOAT)


def write_png(pixels, path):
    """Write display-encoded pixels (floats in [0, 1], or uint8) as an 8-bit PNG."""
    px = np.asarray(pixels)
    if px.dtype != np.uint8:
        px = np.round(np.clip(np.nan_to_num(px, nan=0.0), 0.0, 1.0) * 255.0).astype(np.uint8)
    return _write(px, path, _oiio().UINT8)


def srgb_to_linear(x):
    x = np.asarray(x, np.float64)
    return np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4))


def write_linear_png(pixels, path):
    """Write linear RGB(A) pixels as an sRGB-encoded 8-bit PNG (alpha kept as is)."""
    px = np.asarray(pixels, np.float64)
    out = linear_to_srgb(np.clip(px[..., :3], 0.0, 1.0))
    if px.shape[-1] == 4:
        out = np.concatenate([out, px[..., 3:4]], axis=-1)
    return write_png(out, path)
