"""Image error metrics for comparing renders with a noisy ground truth (bpy-free).

Every function takes linear, scene-referred float images laid out HxWxC
(C = 3 or 4; alpha is ignored), top row first, as
``lama_layers.blender.render.read_exr`` returns them, and an optional
boolean HxW ``mask`` (True = pixel of the object) that restricts the
statistic to the object.

Why so many metrics: the geometric ground truth is far noisier than a BSDF
render (docs/ground_truth.md, "References that measure accuracy": seed-to-seed RMSE
0.04-0.05 at 1024 spp), so a per-pixel RMSE is dominated by the truth's own
fireflies. Region means and downsampled images average that noise away, and
:func:`noise_floor` measures how much of each metric the truth's noise alone
explains, so a reader can see which differences are real.

=========================  ===================================================
metric                     definition
=========================  ===================================================
``rmse``                   sqrt(mean over mask and RGB of (test - ref)^2)
``mean_rel_error``         mean over mask and RGB of |test - ref| / (ref + eps),
                           eps = :data:`REL_EPS` (keeps dark, fully absorbed
                           channels from dividing by noise)
``flip``                   mean LDR-FLIP (Andersson et al. 2020, "FLIP: A
                           Difference Evaluator for Alternating Images", HPG)
                           over the mask, computed on the sRGB display image
                           the PNGs show (Standard view transform, clipped to
                           [0, 1]) at the evaluator's default 67 pixels/degree
``flip_hdr``               the same with HDR-FLIP on the linear images (sees
                           highlights above 1 that the display clips)
``rmse_down<k>``           RMSE of k x k box-downsampled images over blocks that
                           lie wholly inside the mask (truth noise / k)
``region_mean_rel_error``  |mean_mask(test) - mean_mask(ref)| / mean_mask(ref)
                           of the Rec.709 luminance: the brightness bias of
                           the whole object, nearly free of noise
``region_mean_rgb``        per-channel mask means of the test image
=========================  ===================================================

FLIP comes from the ``flip_evaluator`` PyPI package. It is a compiled
extension that links only libstdc++/libgomp and imports no OpenImageIO, so
(unlike the PyPI OpenImageIO wheel, docs/ground_truth.md "Known quirks") it is safe to
import in a process that imports bpy; it is imported lazily so the rest of
this module works without it.
"""

import numpy as np

# Rec. ITU-R BT.709 luminance weights of linear RGB.
LUMINANCE = np.array([0.2126, 0.7152, 0.0722], dtype=np.float64)

# Offset in the relative-error denominator, in linear radiance. Scene values
# of the lookdev stage are about 0.05-1; a fully absorbed channel (green
# under a thick red coat) is ~1e-3 and pure noise, so dividing by it would
# let a handful of black pixels dominate the mean.
REL_EPS = 0.01

# Default downsampling factor for ``rmse_down<k>``: 4 x 4 blocks divide
# independent per-pixel noise by 4 while keeping a 96 px sphere 24 blocks wide.
DOWNSAMPLE = 4


class MetricsError(ValueError):
    """Images cannot be compared (shape mismatch, NaN/Inf, empty mask)."""


def rgb(img, what="image"):
    """The RGB channels of ``img`` as float64, after checking shape and finiteness."""
    a = np.asarray(img)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise MetricsError(f"{what}: expected an HxWx3 or HxWx4 image, got shape {a.shape}")
    a = a[..., :3].astype(np.float64)
    bad = ~np.isfinite(a)
    if bad.any():
        raise MetricsError(f"{what}: {int(bad.any(axis=2).sum())} pixel(s) are NaN or infinite")
    return a


def _pair(test, ref, mask):
    t = rgb(test, "test image")
    r = rgb(ref, "reference image")
    if t.shape != r.shape:
        raise MetricsError(f"test image is {t.shape[1]}x{t.shape[0]} but reference is {r.shape[1]}x{r.shape[0]}")
    m = full_mask(t) if mask is None else np.asarray(mask, dtype=bool)
    if m.shape != t.shape[:2]:
        raise MetricsError(f"mask shape {m.shape} does not match image {t.shape[:2]}")
    if not m.any():
        raise MetricsError("mask selects no pixel")
    return t, r, m


def full_mask(img):
    return np.ones(np.asarray(img).shape[:2], dtype=bool)


def luminance(img):
    return rgb(img) @ LUMINANCE


def rmse(test, ref, mask=None):
    t, r, m = _pair(test, ref, mask)
    return float(np.sqrt(np.mean((t[m] - r[m]) ** 2)))


def mean_relative_error(test, ref, mask=None, eps=REL_EPS):
    t, r, m = _pair(test, ref, mask)
    return float(np.mean(np.abs(t[m] - r[m]) / (np.abs(r[m]) + eps)))


def region_mean(img, mask=None):
    """Per-channel mean of ``img`` over ``mask`` (RGB, float)."""
    a = rgb(img)
    m = full_mask(a) if mask is None else np.asarray(mask, dtype=bool)
    if not m.any():
        raise MetricsError("mask selects no pixel")
    return a[m].mean(axis=0)


def region_mean_rel_error(test, ref, mask=None):
    """Relative difference of the luminance means over ``mask``: a brightness bias."""
    t, r, m = _pair(test, ref, mask)
    lt = float(t[m].mean(axis=0) @ LUMINANCE)
    lr = float(r[m].mean(axis=0) @ LUMINANCE)
    return abs(lt - lr) / max(abs(lr), 1e-12)


def downsample(img, factor, mask=None):
    """Box-average ``img`` in ``factor`` x ``factor`` blocks.

    Returns (small image, block mask): a block is kept only where every one
    of its pixels is in ``mask``, so the object's silhouette (where the
    background mixes in) does not enter the statistic. Rows/columns that do
    not fill a whole block are dropped.
    """
    if factor < 1 or int(factor) != factor:
        raise MetricsError(f"downsampling factor must be a positive integer, got {factor!r}")
    a = rgb(img)
    h, w = (a.shape[0] // factor) * factor, (a.shape[1] // factor) * factor
    if h == 0 or w == 0:
        raise MetricsError(f"image {a.shape[1]}x{a.shape[0]} is smaller than one {factor}x{factor} block")
    m = full_mask(a) if mask is None else np.asarray(mask, dtype=bool)
    blocks = a[:h, :w].reshape(h // factor, factor, w // factor, factor, 3).mean(axis=(1, 3))
    keep = m[:h, :w].reshape(h // factor, factor, w // factor, factor).all(axis=(1, 3))
    return blocks, keep


def downsampled_rmse(test, ref, factor=DOWNSAMPLE, mask=None):
    t, r, m = _pair(test, ref, mask)
    ts, keep = downsample(t, factor, m)
    rs, _ = downsample(r, factor, m)
    if not keep.any():
        raise MetricsError(f"no {factor}x{factor} block lies wholly inside the mask")
    return float(np.sqrt(np.mean((ts[keep] - rs[keep]) ** 2)))


def linear_to_srgb(x):
    """IEC 61966-2-1 sRGB encoding of linear values clipped to [0, 1]."""
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(np.maximum(x, 0.0031308), 1 / 2.4) - 0.055)


def flip_available():
    """Whether the optional ``flip_evaluator`` package imports (the FLIP metrics need it)."""
    try:
        import flip_evaluator  # noqa: F401
    except ImportError:
        return False
    return True


def flip_map(test, ref, dynamic_range="LDR"):
    """Per-pixel FLIP error (HxW, 0 = identical) of two linear images.

    LDR: both images are display-encoded first (sRGB of the clipped linear
    values, what the Standard view transform shows). HDR: the linear values,
    clipped at 0 (FLIP rejects negatives), tone-mapped by FLIP itself.
    """
    import flip_evaluator  # lazy: optional dependency, see module docstring

    t = rgb(test, "test image")
    r = rgb(ref, "reference image")
    if t.shape != r.shape:
        raise MetricsError(f"test image is {t.shape[1]}x{t.shape[0]} but reference is {r.shape[1]}x{r.shape[0]}")
    if dynamic_range == "LDR":
        t, r = linear_to_srgb(t), linear_to_srgb(r)
        kwargs = {"inputsRGB": True}
    elif dynamic_range == "HDR":
        t, r = np.maximum(t, 0.0), np.maximum(r, 0.0)
        kwargs = {}
    else:
        raise MetricsError(f"dynamic_range must be 'LDR' or 'HDR', got {dynamic_range!r}")
    if dynamic_range == "HDR" and r.max() <= 0.0:
        # HDR-FLIP derives its exposure range from the reference's luminance; an all-black
        # reference has none (it would take log(0)). Black against black is no error.
        return np.where(t.max(axis=2) > 0.0, 1.0, 0.0)
    err, _, _ = flip_evaluator.evaluate(
        np.ascontiguousarray(r, dtype=np.float32), np.ascontiguousarray(t, dtype=np.float32),
        dynamic_range, applyMagma=False, computeMeanError=False, **kwargs)
    return np.asarray(err, dtype=np.float64).reshape(t.shape[:2])


def flip(test, ref, mask=None, dynamic_range="LDR"):
    """Mean FLIP error over ``mask`` (FLIP itself is computed on the whole image)."""
    t, r, m = _pair(test, ref, mask)
    return float(flip_map(t, r, dynamic_range)[m].mean())


def compare(test, ref, mask=None, downsample_factor=DOWNSAMPLE, with_flip=True):
    """Every metric of ``test`` against ``ref`` as a dict (names in the module docstring)."""
    t, r, m = _pair(test, ref, mask)
    out = {
        "rmse": rmse(t, r, m),
        "mean_rel_error": mean_relative_error(t, r, m),
        f"rmse_down{downsample_factor}": downsampled_rmse(t, r, downsample_factor, m),
        "region_mean_rel_error": region_mean_rel_error(t, r, m),
        "region_mean_rgb": [float(v) for v in region_mean(t, m)],
    }
    if with_flip:
        out["flip"] = flip(t, r, m, "LDR")
        out["flip_hdr"] = flip(t, r, m, "HDR")
    return out


def average(*images):
    """Pixel mean of images rendered with different seeds (one, less noisy, truth)."""
    if not images:
        raise MetricsError("average() needs at least one image")
    arrays = [np.asarray(i, dtype=np.float64) for i in images]
    for i, a in enumerate(arrays):
        if a.shape != arrays[0].shape:
            raise MetricsError(f"image {i} has shape {a.shape}, image 0 has {arrays[0].shape}")
    return np.mean(arrays, axis=0)


def noise_floor(truth_a, truth_b, mask=None, downsample_factor=DOWNSAMPLE, with_flip=True):
    """How much of each metric the truth's own noise explains, from two seeds.

    Renders compare against the two-seed average T = (A + B) / 2. For
    independent, zero-mean noise of per-pixel deviation s in each seed,
    T deviates from the noiseless truth by s / sqrt(2), and so does
    A - T = (A - B) / 2 -- the same distribution. So ``compare(A, T)`` is,
    metric by metric (FLIP included, which is not linear), the error a
    perfect, noiseless render would score against T: a render whose error is
    not clearly above it differs from the truth by less than the truth's noise.

    Returns ``compare``'s dict with each key prefixed ``noise_floor_``, plus
    ``truth_seed_rmse`` = RMSE(A, B) (the plain seed-to-seed figure docs/ground_truth.md
    quotes; it is 2x ``noise_floor_rmse``).
    """
    a = rgb(truth_a, "truth seed A")
    b = rgb(truth_b, "truth seed B")
    if a.shape != b.shape:
        raise MetricsError(f"truth seeds differ in shape: {a.shape} vs {b.shape}")
    t = average(a, b)
    floor = compare(a, t, mask, downsample_factor, with_flip)
    floor.pop("region_mean_rgb")
    out = {"noise_floor_" + k: v for k, v in floor.items()}
    out["truth_seed_rmse"] = rmse(a, b, mask)
    return out


def signed_difference(test, ref):
    """Luminance of (test - ref), HxW: positive where the test is brighter."""
    return luminance(test) - luminance(ref)
