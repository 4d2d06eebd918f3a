"""Directional albedo of every layering mode against the stochastic reference (issue #10 item 4).

The reference is ``stochastic.reference_table()``: a random walk through a flat slab, 150 slabs (six
bases, bare and under coats of IOR 1.1-3, roughness 0-0.6, clear or tinted) at the views
``TABLE_VIEWS_DEG``. Here each slab becomes the closest Lama spec (``spec_for``: exact, or
``Unsupported`` with the reason), is rendered in the white furnace (``probe``: a unit sphere, an
orthographic camera, a uniform white world; a pixel's value is the directional albedo at its view
angle) and read at the table's views (``view_albedo``), and the two are compared.

Reading a view. Three things of the probe matter at grazing views:

* Cycles' box pixel filter is one pixel wide whatever ``film_filter`` says: a pixel averages its whole
  footprint, so a pixel that straddles the silhouette mixes in the white world (at 96 px a bare
  Lambertian read +0.17 at 85 degrees). Only pixels wholly on the mesh are read (``Strip.inside``).
* The sphere is a 128 x 64 UV sphere: a hit lies on a flat facet and its normal is interpolated, so the
  cosine a pixel's shader sees is not ``probe.cos_view`` (off by up to 0.06, a std of 0.015-0.02 near
  85 degrees at 48-96 px). ``Probe.calibrate`` renders the cosine the shader sees (Geometry Normal .
  Incoming as emission in a black world: the same pixels, footprints and filter) once.
* At 85 degrees a pixel of a 96 px probe spans 0.2 in cosine and lies within a pixel of the
  silhouette. The probe is therefore rendered at ``DEFAULT_RESOLUTION`` = 1024 px but only in a border
  ``Strip`` through the centre out to the right limb (|y| <= 0.04 radii; about 22 000 pixels, the cost
  of a 150 px probe): wholly-inside pixels reach 86.7 degrees and a pixel spans 0.02 in cosine there.

At each view the readable pixels whose calibrated angle lies within a window of it (+-2.5 degrees,
widened in 0.5 degree steps until ``MIN_PIXELS`` are in; at 0 degrees a disc) are fitted per channel
with a quadratic in the cosine; its value at the view's cosine is the albedo, and its standard error
(from the fit's residuals: Monte Carlo noise plus what the quadratic misses) the noise estimate. On
smooth gold, whose pixels match the exact Fresnel at their calibrated cosine to 4e-4, the reading is
within 1e-4 of the exact value at 0-75 degrees and 5e-4 at 85 (smooth glass: 8e-4; 32 spp).

Errors are measured - reference per slab, view and channel (no interpolation of the table).
``summarize`` gives per backend and mode the mean and max |error|, the worst slab / view / channel,
and the same split by base, coat IOR, coat roughness, absorption and view. A mode "claims coating
physics" (``COATING_MODES``; Auto where it resolves to Rough Coating, i.e. over a non-diffuse base)
and is held to the issue's targets ``TARGET_MEAN`` / ``TARGET_MAX``; Fresnel Blend is measured and
reported only.

``Probe`` and ``check`` need bpy and the registered add-on; ``spec_for``, ``Strip``, ``view_albedo``,
``summarize`` and ``markdown`` are bpy-free.
"""

from __future__ import annotations

import dataclasses
import os
import time

import numpy as np

from lama_lab import stochastic as S

MODES = ("FRESNEL_BLEND", "ROUGH_COATING", "SMOOTH_COATING", "AUTO")
COATING_MODES = ("ROUGH_COATING", "SMOOTH_COATING")
BACKENDS = ("osl", "native")
RENDERER = {"osl": "osl", "native": "svm"}  # lama_lab.render.configure's backend
BACKEND_LABELS = {"osl": "Cycles OSL", "native": "Cycles SVM (native)"}
TARGET_MEAN = 0.008  # issue #10 item 4: mean |error| over the grid
TARGET_MAX = 0.025  # and the largest
DEFAULT_RESOLUTION = 1024
DEFAULT_SAMPLES = 32
SEED = 0
MIN_PIXELS = 24  # pixels a view's fit needs at least
FIT_ORDER = 2  # polynomial in the cosine fitted over a view's window (a line leaves +0.002 at 85 deg on gold)
CALIBRATION_SAMPLES = 16  # the cosine render (4 leave it off by up to 0.004 on a pixel)
WINDOW_DEG = 2.5  # first half-width of a view's window
MAX_WINDOW_DEG = 10.0
SILHOUETTE_R = 0.9997  # the probe's UV sphere (128 x 64) reaches at least this far from its centre, in radii
STRIP_HALF_HEIGHT = 0.04  # the rendered strip: |y| <= this, x from STRIP_X_FROM to the limb (sphere radii)
STRIP_X_FROM = -0.03
CHANNELS = "RGB"


class Unsupported(ValueError):
    """A slab that has no exact Lama spec on a backend (the message says why)."""


# -- slabs as Lama specs (bpy-free) -----------------------------------------------------------------


def _conductor_spec(base):
    from lama_layers.core import presets, specs

    for name, (n, k) in presets.CONDUCTORS.items():
        if np.allclose(n, base.n, rtol=0, atol=1e-12) and np.allclose(k, base.k, rtol=0, atol=1e-12):
            return specs.Conductor(preset=name, roughness=base.roughness)
    return specs.Conductor(preset="custom", ior=tuple(base.n), extinction=tuple(base.k), roughness=base.roughness)


def base_spec(slab, backend="osl"):
    """(the Lama spec of the slab's base, the coats left above it, outermost first)."""
    from lama_layers.core import specs

    coats = list(slab.coats)
    base = slab.base
    if isinstance(base, S.Lambert):
        return specs.Diffuse(color=tuple(base.albedo), roughness=0.0), coats
    if isinstance(base, S.Conductor):
        return _conductor_spec(base), coats
    if isinstance(base, S.Black):
        if not coats:
            raise Unsupported("a black slab is no Lama material")
        inner = coats.pop()
        if inner.thickness > 0 and min(inner.absorption_color) < 1.0:
            raise Unsupported("an absorbing dielectric over black: its interior is not a Lama input")
        if backend != "osl":
            raise Unsupported("a dielectric base that only reflects needs transmission tint 0, and the native "
                              "glass (Blender's Glass BSDF) takes one colour for both lobes: it would be black")
        return specs.Dielectric(ior=inner.ior, roughness=inner.roughness, transmission_tint=(0.0, 0.0, 0.0)), coats
    raise Unsupported(f"unknown base {base!r}")


def spec_for(slab, mode="ROUGH_COATING", backend="osl"):
    """The Lama spec of a ``stochastic.Slab``: each coat a Lama Dielectric on top of a Lama Layer in ``mode``
    (absorption colour and radius on the dielectric, the thickness as the layer's top_thickness); a
    Lambert base a Lama Diffuse of roughness 0, a conductor a Lama Conductor (its preset where n, k are
    one), a dielectric over black a Lama Dielectric with transmission tint 0 (Cycles OSL only). A bare
    base is its spec alone (``mode`` does not apply). ``Unsupported`` where no spec is exact."""
    from lama_layers.core import specs

    if mode not in MODES:
        raise ValueError(f"mode {mode!r} is not one of {', '.join(MODES)}")
    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r} is not one of {', '.join(BACKENDS)}")
    spec, coats = base_spec(slab, backend)
    for coat in reversed(coats):
        top = specs.Dielectric(ior=coat.ior, roughness=coat.roughness, absorption_color=tuple(coat.absorption_color),
                               absorption_radius=coat.absorption_radius)
        spec = specs.Layer(top=top, base=spec, mode=mode, top_thickness=coat.thickness)
    return spec


def resolved_mode(spec):
    """The mode the outermost layer really uses (None for a bare base)."""
    from lama_layers.core import specs

    return specs.resolve_mode(spec) if isinstance(spec, specs.Layer) else None


def claims_coating(mode, spec):
    """Whether a render in ``mode`` claims coating physics: Rough and Smooth Coating, Auto where it is Rough
    Coating (over a non-diffuse base)."""
    return resolved_mode(spec) in COATING_MODES and mode in COATING_MODES + ("AUTO",)


def parse_label(label):
    """{"base", "ior", "roughness", "absorption"} of a table label ("rough_gold|ior=2.2|r=0.3|tinted");
    a bare base has only "base"."""
    parts = label.split("|")
    out = {"base": parts[0]}
    if len(parts) == 4:
        out.update(ior=float(parts[1].split("=")[1]), roughness=float(parts[2].split("=")[1]), absorption=parts[3])
    return out


def subset(table, n):
    """``n`` slabs of the table spread evenly over it (in table order, the first and last included)."""
    n = int(n)
    if not 1 <= n <= len(table.labels):
        raise ValueError(f"a subset of {n} slabs: the table has {len(table.labels)}")
    idx = np.unique(np.round(np.linspace(0, len(table.labels) - 1, n)).astype(int))
    return [table.labels[i] for i in idx]


# -- reading the probe at the table's views (bpy-free) -------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Strip:
    """The part of the furnace probe that is rendered: a border strip through the sphere's centre out to its
    right limb, at a resolution where a pixel is small enough for 85 degrees. Pixel i (0-based) of the full
    ``resolution`` spans [i, i + 1) / resolution of the frame; the strip is pixels x0..x1-1, y0..y1-1
    (counted from the bottom, as Blender's border)."""

    resolution: int
    x0: int
    x1: int
    y0: int
    y1: int

    @classmethod
    def around(cls, resolution, half_height=None, x_from=None):
        half_height = STRIP_HALF_HEIGHT if half_height is None else half_height
        x_from = STRIP_X_FROM if x_from is None else x_from
        res = int(resolution)

        def px(u):  # frame coordinate in sphere radii (-1..1) -> pixel index
            return int(np.floor((u + 1.0) / 2.0 * res))

        return cls(res, px(x_from), res, px(-half_height), px(half_height) + 1)

    def border(self):
        """(min_x, max_x, min_y, max_y) for Blender's render border: a quarter pixel inside each pixel
        boundary, so Blender's truncation to whole pixels lands on x0, x1, y0, y1."""
        r = self.resolution
        return ((self.x0 + 0.25) / r, min((self.x1 + 0.25) / r, 1.0),
                (self.y0 + 0.25) / r, min((self.y1 + 0.25) / r, 1.0))

    @property
    def shape(self):
        return (self.y1 - self.y0, self.x1 - self.x0)

    def centres(self):
        """(x, y) of the strip's pixel centres in sphere radii, (H, W) each, top row first (as read_exr)."""
        r = self.resolution
        xs = (np.arange(self.x0, self.x1) + 0.5) / r * 2.0 - 1.0
        ys = (np.arange(self.y0, self.y1) + 0.5) / r * 2.0 - 1.0
        x, y = np.meshgrid(xs, ys[::-1])
        return x, y

    def inside(self):
        """Pixels whose whole footprint (a one-pixel box: Cycles' box filter) lies on the mesh: the centre's
        radius plus the half-diagonal inside the UV sphere's silhouette (SILHOUETTE_R)."""
        x, y = self.centres()
        return np.sqrt(x * x + y * y) + np.sqrt(2.0) / self.resolution < SILHOUETTE_R

    def cos_view(self):
        """cos_o of a perfect sphere at the pixel centres (NaN off it)."""
        x, y = self.centres()
        r2 = x * x + y * y
        with np.errstate(invalid="ignore"):
            return np.where(r2 < 1.0, np.sqrt(1.0 - r2), np.nan)


@dataclasses.dataclass
class ViewReading:
    mean: np.ndarray  # (M, 3) albedo at each view
    stderr: np.ndarray  # (M, 3) its standard error from the fit
    pixels: np.ndarray  # (M,) pixels used
    window_deg: np.ndarray  # (M,) half-width of the window


def view_albedo(px, cos_px, mask, views_deg=S.TABLE_VIEWS_DEG, min_pixels=MIN_PIXELS):
    """Albedo at each view from an (H, W, 3) furnace image, the cosine each pixel's shader sees (H, W) and
    the pixels to read (H, W): per view a quadratic in the cosine fitted over the pixels within a window
    of its angle (module docstring)."""
    px = np.asarray(px, float)[..., :3]
    c = np.asarray(cos_px, float)[mask]
    v = px[mask]
    theta = np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))
    views = np.asarray(views_deg, float)
    mean = np.zeros((views.size, 3))
    err = np.zeros_like(mean)
    count = np.zeros(views.size, int)
    width = np.zeros(views.size)
    for j, deg in enumerate(views):
        w = WINDOW_DEG
        while True:
            sel = np.abs(theta - deg) <= w
            if sel.sum() >= min_pixels or w >= MAX_WINDOW_DEG:
                break
            w += 0.5
        if sel.sum() < 3:
            raise ValueError(f"view {deg:g} deg: {int(sel.sum())} pixels within {w:g} deg (resolution too low)")
        mu = np.cos(np.radians(deg))
        order = FIT_ORDER if sel.sum() >= 4 * (FIT_ORDER + 1) else 1
        X = np.stack([(c[sel] - mu) ** i for i in range(order + 1)], axis=1)
        coef, *_ = np.linalg.lstsq(X, v[sel], rcond=None)
        resid = v[sel] - X @ coef
        dof = max(int(sel.sum()) - order - 1, 1)
        s2 = (resid**2).sum(axis=0) / dof
        cov00 = np.linalg.inv(X.T @ X)[0, 0]
        mean[j], err[j] = coef[0], np.sqrt(s2 * cov00)
        count[j], width[j] = int(sel.sum()), w
    return ViewReading(mean, err, count, width)


# -- rendering (bpy) -----------------------------------------------------------------------------------


def _cos_material():
    import bpy

    mat = bpy.data.materials.new("lama_albedo_check_cos")
    nt = mat.node_tree
    nt.nodes.clear()
    geo = nt.nodes.new("ShaderNodeNewGeometry")
    dot = nt.nodes.new("ShaderNodeVectorMath")
    dot.operation = "DOT_PRODUCT"
    em = nt.nodes.new("ShaderNodeEmission")
    em.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(geo.outputs["Normal"], dot.inputs[0])
    nt.links.new(geo.outputs["Incoming"], dot.inputs[1])
    nt.links.new(dot.outputs["Value"], em.inputs["Strength"])
    nt.links.new(em.outputs[0], out.inputs["Surface"])
    return mat


class Probe:
    """The furnace probe (``lama_lab.probe``) built once per backend, rendered in the border ``Strip`` only;
    ``render`` swaps the material."""

    def __init__(self, scene, folder, resolution=DEFAULT_RESOLUTION, samples=DEFAULT_SAMPLES, seed=SEED):
        self.scene, self.folder = scene, folder
        self.strip = Strip.around(resolution)
        self.resolution, self.samples, self.seed = int(resolution), int(samples), int(seed)
        self._state = None
        self._obj = None
        self._count = 0
        self.cos_px = None
        self.mask = None
        self.seconds = 0.0
        self.renders = 0

    def _build(self, material, backend, world, samples):
        from lama_lab import probe

        self._obj = probe.build(self.scene, material, kind="furnace", resolution=self.resolution, samples=samples,
                                seed=self.seed, world=world, backend=RENDERER[backend])
        r = self.scene.render
        r.use_border, r.use_crop_to_border = True, True
        r.border_min_x, r.border_max_x, r.border_min_y, r.border_max_y = self.strip.border()
        self._state = (backend, world, samples)

    def _render(self, material, backend, world=1.0, samples=None):
        from lama_lab import render

        samples = samples or self.samples
        if self._state != (backend, world, samples):
            self._build(material, backend, world, samples)
        self._obj.data.materials[0] = material
        self._count += 1
        path = os.path.join(self.folder, f"albedo_{self._count:05d}.exr")
        px, seconds = render.render_exr(self.scene, path)
        os.remove(path)
        if px.shape[:2] != self.strip.shape:
            raise ValueError(f"the border render is {px.shape[:2]}, expected {self.strip.shape}")
        self.seconds += seconds
        self.renders += 1
        return px[..., :3]

    def calibrate(self):
        """Render the view cosine each pixel's shader sees (Geometry Normal . Incoming, emission, black world);
        the pixels to read are those wholly on the mesh. Checks the strip's pixel mapping on the way."""
        import bpy

        if self.cos_px is None:
            mat = _cos_material()
            try:
                c = self._render(mat, "osl", world=0.0, samples=CALIBRATION_SAMPLES)[..., 0].astype(float)
            finally:
                bpy.data.materials.remove(mat)
            mask = self.strip.inside()
            off = np.abs(c[mask] - self.strip.cos_view()[mask])
            if not off.size or off.max() > 0.05:
                raise ValueError(f"the probe's pixels are not where the strip expects them (cosine off by "
                                 f"{off.max() if off.size else float('nan'):.3f})")
            self.cos_px, self.mask = c, mask
        return self.cos_px, self.mask

    def render(self, spec_or_material, backend):
        """(H, W, 3) furnace image (the strip) of a spec (built, rendered, removed) or of a material."""
        import bpy

        from lama_layers import api

        self.calibrate()
        if isinstance(spec_or_material, bpy.types.Material):
            return self._render(spec_or_material, backend)
        mat = api.build_material("lama_albedo_check", spec_or_material)
        try:
            return self._render(mat, backend)
        finally:
            bpy.data.materials.remove(mat)

    def measure(self, spec, backend, views_deg=S.TABLE_VIEWS_DEG):
        """ViewReading of a spec on a backend, and its image."""
        px = self.render(spec, backend)
        if not np.isfinite(px).all():
            raise ValueError("the render has non-finite pixels")
        return view_albedo(px, self.cos_px, self.mask, views_deg), px


# -- the grid ------------------------------------------------------------------------------------------


def check(probe_, table, labels, modes=MODES, backends=BACKENDS, log=None):
    """Render every (backend, mode, slab) and compare with the table. Returns the result dict ``summarize``
    and ``markdown`` read: "rows" (one per rendered slab x mode x backend; a bare slab once per backend,
    mode None), "unsupported", "settings"."""
    rows, unsupported = [], []
    t0 = time.perf_counter()
    for backend in backends:
        for li, label in enumerate(labels):
            slab = table.slabs[table.labels.index(label)]
            ref, ref_se = table.row(label)
            info = parse_label(label)
            bare = "ior" not in info
            for mode in ([None] if bare else modes):
                try:
                    spec = spec_for(slab, mode or "ROUGH_COATING", backend)
                except Unsupported as e:  # the base decides: every mode alike
                    unsupported.append({"backend": backend, "label": label, "reason": str(e)})
                    break
                reading, _ = probe_.measure(spec, backend, tuple(S.TABLE_VIEWS_DEG))
                err = reading.mean - ref
                rows.append({
                    "backend": backend, "mode": mode, "label": label, **info,
                    "resolved_mode": resolved_mode(spec),
                    "claims_coating": bool(mode is not None and claims_coating(mode, spec)),
                    "albedo": reading.mean.tolist(), "stderr": reading.stderr.tolist(),
                    "pixels": reading.pixels.tolist(), "reference": np.asarray(ref).tolist(),
                    "reference_stderr": np.asarray(ref_se).tolist(), "error": err.tolist(),
                })
                if log:
                    log(f"{backend} {mode or 'bare':14s} {li + 1}/{len(labels)} {label:34s} "
                        f"max |err| {np.abs(err).max():.4f} (noise {reading.stderr.max():.4f}) "
                        f"{time.perf_counter() - t0:.0f} s")
    return {"rows": rows, "unsupported": unsupported,
            "settings": {"resolution": probe_.resolution, "samples": probe_.samples, "seed": probe_.seed,
                         "views_deg": list(S.TABLE_VIEWS_DEG), "table_paths": table.paths,
                         "table_seed": table.seed, "min_pixels": MIN_PIXELS, "renders": probe_.renders,
                         "render_seconds": round(probe_.seconds, 1)}}


# -- summaries (bpy-free) ------------------------------------------------------------------------------


def _stats(rows, views_deg=S.TABLE_VIEWS_DEG, view_mask=None):
    if not rows:
        return None
    err = np.array([r["error"] for r in rows])  # (n, M, 3)
    se = np.array([r["stderr"] for r in rows])
    if view_mask is not None:
        err, se = err[:, view_mask], se[:, view_mask]
        views_deg = np.asarray(views_deg)[view_mask]
    a = np.abs(err)
    i, j, c = np.unravel_index(int(np.argmax(a)), a.shape)
    return {"n": int(err.size), "slabs": len(rows), "mean_abs": float(a.mean()), "max_abs": float(a.max()),
            "bias": float(err.mean()), "rms": float(np.sqrt((err**2).mean())),
            "within_target_max": float((a <= TARGET_MAX).mean()),
            "worst": {"label": rows[i]["label"], "view_deg": float(views_deg[j]), "channel": CHANNELS[c],
                      "error": float(err[i, j, c])},
            "noise_median": float(np.median(se)), "noise_max": float(se.max())}


def _group(rows, key):
    values = sorted({r[key] for r in rows if key in r}, key=str)
    return {str(v): _stats([r for r in rows if r.get(key) == v]) for v in values}


def summarize(result):
    """{backend: {mode: stats}} with stats: mean/max |error|, bias, worst, and "by_base", "by_ior",
    "by_roughness", "by_absorption", "by_view"; "bare" for the bare bases. For Auto the stats are over
    the slabs where it claims coating physics ("claimed") and over all. ``meets_targets`` per mode."""
    rows = result["rows"]
    views = np.asarray(result["settings"]["views_deg"])
    out = {}
    for backend in sorted({r["backend"] for r in rows}, key=BACKENDS.index):
        mine = [r for r in rows if r["backend"] == backend]
        b = {"bare": _stats([r for r in mine if r["mode"] is None])}
        if b["bare"]:
            b["bare"]["by_base"] = _group([r for r in mine if r["mode"] is None], "base")
        for mode in [m for m in MODES if any(r["mode"] == m for r in mine)]:
            m_rows = [r for r in mine if r["mode"] == mode]
            claimed = [r for r in m_rows if r["claims_coating"]]
            s = _stats(m_rows)
            s["claimed"] = _stats(claimed) if claimed and len(claimed) != len(m_rows) else None
            held = _stats(claimed)
            s["holds_to_targets"] = held is not None
            s["meets_targets"] = (held is not None and held["mean_abs"] <= TARGET_MEAN
                                  and held["max_abs"] <= TARGET_MAX)
            s["without_85"] = _stats(m_rows, views, views < 84.0)
            for key in ("base", "ior", "roughness", "absorption"):
                s["by_" + key] = _group(m_rows, key)
            s["by_view"] = {f"{v:g}": _stats(m_rows, views, views == v) for v in views}
            b[mode] = s
        out[backend] = b
    return out


def _f(x):
    return "-" if x is None else f"{x:.4f}"


def _worst(w):
    """The worst case as a markdown table cell (a label's "|" would split the cell)."""
    return f"{w['label'].replace('|', chr(92) + '|')} {w['view_deg']:g} {w['channel']} {w['error']:+.4f}"


def markdown(result, summary=None):
    """A short markdown report: per backend and mode the mean/max |error|, worst case, by base and by view."""
    summary = summary or summarize(result)
    st = result["settings"]
    lines = [f"# Directional albedo vs the stochastic reference ({st['resolution']} px, {st['samples']} spp)", "",
             f"Targets for modes that claim coating physics: mean |error| <= {TARGET_MEAN}, max <= {TARGET_MAX}.",
             "", "| backend | mode | slabs | mean abs | max abs | bias | worst (slab, view, channel) | "
             "mean / max without 85 deg | meets targets |", "|---|---|---|---|---|---|---|---|---|"]
    for backend, b in summary.items():
        if b.get("bare"):
            s = b["bare"]
            w = s["worst"]
            lines.append(f"| {backend} | bare bases | {s['slabs']} | {_f(s['mean_abs'])} | {_f(s['max_abs'])} | "
                         f"{s['bias']:+.4f} | {_worst(w)} | | |")
        for mode in MODES:
            if mode not in b:
                continue
            s = b[mode]
            for name, t in ((mode, s), (f"{mode} (claimed: non-diffuse bases)", s.get("claimed"))):
                if t is None:
                    continue
                w, n85 = t["worst"], s["without_85"] if t is s else None
                meets = ("yes" if s["meets_targets"] else "no") if s["holds_to_targets"] else "not held"
                lines.append(f"| {backend} | {name} | {t['slabs']} | {_f(t['mean_abs'])} | {_f(t['max_abs'])} | "
                             f"{t['bias']:+.4f} | {_worst(w)} | "
                             + (f"{_f(n85['mean_abs'])} / {_f(n85['max_abs'])}" if n85 else "") + f" | {meets} |")
    for key, title in (("by_base", "base"), ("by_ior", "coat IOR"), ("by_roughness", "coat roughness"),
                       ("by_absorption", "absorption"), ("by_view", "view (deg)")):
        lines += ["", f"Mean / max |error| by {title}:", ""]
        cols = []
        for b in summary.values():
            for mode in MODES:
                cols += [c for c in b.get(mode, {}).get(key, {}) if c not in cols]
        if key != "by_view":
            cols.sort(key=lambda c: (float(c), c) if c.replace(".", "", 1).isdigit() else (0.0, c))
        lines += ["| backend | mode | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
        for backend, b in summary.items():
            for mode in MODES:
                if mode not in b:
                    continue
                groups = b[mode][key]
                cells = [f"{_f(groups[c]['mean_abs'])} / {_f(groups[c]['max_abs'])}" if groups.get(c) else "-"
                         for c in cols]
                lines.append(f"| {backend} | {mode} | " + " | ".join(cells) + " |")
    if result["unsupported"]:
        lines += ["", "Not rendered (no exact Lama spec):", ""]
        groups = {}
        for u in result["unsupported"]:
            groups.setdefault((u["backend"], u["reason"]), []).append(u["label"])
        for (backend, reason), labels in groups.items():
            bases = sorted({label.split("|")[0] for label in labels})
            lines.append(f"- {backend}: {len(labels)} slab(s) (bases {', '.join(bases)}, bare and coated): {reason}")
    lines += ["", f"{st['renders']} renders, {st['render_seconds']:.0f} s of rendering; reference: "
              f"{st['table_paths']} paths per point (seed {st['table_seed']}); median render noise "
              f"(SE of a view) per backend: " + ", ".join(
                  f"{k} {_f(np.median([v[m]['noise_median'] for m in MODES if m in v]))}"
                  for k, v in summary.items() if any(m in v for m in MODES)), ""]
    return "\n".join(lines)
