"""The Weidlich-Wilkie comparison set: cases, their ground truth and peer (bpy-free).

This module is the data half of ``scripts/comparison_set.py``; the Blender
half is ``comparison_stage`` (stage, truth model as geometry), ``comparison_cache``
(truth cache and its key) and ``comparison_run`` (renders, tasks, merge); the
bpy-free planning (tasks, chunks, parts, farm estimate) is ``comparison_plan``
and the report ``comparison_report``.

Sets (Weidlich & Wilkie 2007, "Arbitrarily Layered Micro-Facet Surfaces",
and the issue that asked for them):

==================  ==========================================================
set                 cases (one column each)
==================  ==========================================================
``ior``             rough gold under a clear dielectric, top IOR 1.0 ... 3.0
``thickness``       red-absorbing dielectric over white diffuse,
                    ``top_thickness`` 1.0 ... 3.2
``rough_coat``      smooth gold under a rough, bumpy purple coat
``bumpy_base``      rough, bumpy gold under a smooth purple coat (refraction
                    still changes the look)
``surface_types``   car paint (Diffuse < Specular < Clearcoat, three levels),
                    coated diffuse plastic, coated rough conductor
==================  ==========================================================

Each case holds one Layer spec *template*; :meth:`Case.spec` gives it in any
layering mode by setting the mode of every Layer in the stack (so a
three-level stack is one mode throughout, and Auto decides per level).

The ground truth of a case is :func:`truth_stack`: the layers as nested thin
glass shells with absorbing interiors over the base material, which
``comparison_stage`` models as geometry. The peer is
:func:`principled_equivalent`: the Principled BSDF inputs a Blender user
would pick for the same material without this add-on.
"""

import dataclasses
import math
from dataclasses import dataclass

from lama_layers.core import specs
from lama_layers.core.specs import Bump, Conductor, Dielectric, Diffuse, Layer, SpecError

from . import comparison_keys as keys

SETS = ("ior", "thickness", "rough_coat", "bumpy_base", "surface_types")
LAYER_MODES = ("FRESNEL_BLEND", "ROUGH_COATING", "SMOOTH_COATING", "AUTO")
GROUND_TRUTH = "GROUND_TRUTH"
PEER = "PRINCIPLED_COAT"
ALL_MODES = LAYER_MODES + (PEER,)
# Rows of a contact sheet, top to bottom: the modes, then the two references.
SHEET_ROWS = LAYER_MODES + (GROUND_TRUTH, PEER)
MODE_LABELS = {
    "FRESNEL_BLEND": "FRESNEL BLEND",
    "ROUGH_COATING": "ROUGH COATING",
    "SMOOTH_COATING": "SMOOTH COATING",
    "AUTO": "AUTO",
    GROUND_TRUTH: "GROUND TRUTH",
    PEER: "PRINCIPLED COAT",
}

# Bump this whenever the truth's modelling changes (shell geometry, volume
# convention, lighting of the truth, ...): it is part of every truth cache key,
# so stale cached truths are never reused (see comparison_cache).
TRUTH_VERSION = "truth-4"

# Colours of the sets (linear). Chosen so every coat is clearly visible at
# top_thickness = 1 without hiding the base: round-trip transmittance at
# normal incidence is absorption_color^(2 d / radius).
PURPLE = (0.70, 0.45, 0.85)
THICKNESS_RED = (0.95, 0.60, 0.55)  # d = 1: (0.90, 0.36, 0.30) pink-red; d = 3.2: (0.72, 0.04, 0.02) deep red
WHITE_DIFFUSE = (0.80, 0.80, 0.80)
BUMP = Bump(strength=0.3, scale=20.0, distance=0.02)


@dataclass(frozen=True)
class Case:
    """One column of a set: a layered material and its label."""

    set: str
    name: str  # file-system safe, unique within the set
    label: str  # column label of the contact sheet
    template: Layer
    parameter: float | None = None  # the swept value, where the set sweeps one

    @property
    def key(self):
        """``set/name``: unique over all sets (``--only`` takes it, or the bare name)."""
        return f"{self.set}/{self.name}"

    def spec(self, mode):
        """The case's material in layering ``mode`` (every Layer of the stack)."""
        if mode not in specs.MODES:
            raise SpecError(f"mode {mode!r} is not one of {', '.join(specs.MODES)}")
        return with_mode(self.template, mode)

    def truth(self):
        return truth_stack(self.template)

    def peer(self):
        return principled_equivalent(self.template)

    def describe(self):
        """JSON-able description (the mode-independent template)."""
        return {"set": self.set, "case": self.name, "label": self.label, "parameter": self.parameter,
                "spec": specs.spec_to_dict(self.template)}


def with_mode(spec, mode):
    """``spec`` with every Layer's mode set to ``mode`` (other fields unchanged)."""
    if isinstance(spec, Layer):
        return dataclasses.replace(spec, mode=mode, top=with_mode(spec.top, mode), base=with_mode(spec.base, mode))
    return spec


def cases(set_name):
    """The cases of ``set_name``, in column order."""
    if set_name not in _BUILDERS:
        raise SpecError(f"unknown comparison set {set_name!r}; choose from {', '.join(SETS)}")
    out = _BUILDERS[set_name]()
    for c in out:
        c.template.validate()
    return out


def all_cases(set_names=SETS, per_set=None):
    """Cases of several sets; ``per_set`` keeps only the first n of each (CI runs)."""
    out = []
    for s in set_names:
        cs = cases(s)
        out.extend(cs if per_set is None else cs[:per_set])
    return out


def _ior_set():
    gold = Conductor(preset="gold", roughness=0.3)
    out = []
    for ior in (1.0, 1.5, 2.0, 2.5, 3.0):
        top = Dielectric(ior=ior, roughness=0.1)
        out.append(Case("ior", f"ior_{ior:.2f}", f"IOR {ior:.1f}", Layer(top=top, base=gold), ior))
    return out


def _thickness_set():
    white = Diffuse(color=WHITE_DIFFUSE)
    top = Dielectric(ior=1.5, roughness=0.1, absorption_color=THICKNESS_RED, absorption_radius=1.0)
    out = []
    for d in (1.0, 1.55, 2.1, 2.65, 3.2):
        out.append(Case("thickness", f"thickness_{d:.2f}", f"THICK {d:.2f}",
                        Layer(top=top, base=white, top_thickness=d), d))
    return out


def _rough_coat_set():
    top = Dielectric(ior=1.5, roughness=0.35, absorption_color=PURPLE, bump=BUMP)
    base = Conductor(preset="gold", roughness=0.0)
    return [Case("rough_coat", "rough_bumpy_coat", "ROUGH BUMPY COAT", Layer(top=top, base=base, top_thickness=1.0))]


def _bumpy_base_set():
    top = Dielectric(ior=1.5, roughness=0.0, absorption_color=PURPLE)
    base = Conductor(preset="gold", roughness=0.3, bump=Bump(strength=0.4, scale=20.0, distance=0.02))
    return [Case("bumpy_base", "bumpy_gold_smooth_coat", "BUMPY BASE", Layer(top=top, base=base, top_thickness=1.0))]


def _surface_types_set():
    # Car paint after Weidlich & Wilkie: a blue diffuse paint, a rough tinted
    # "specular" binder layer, a smooth clear coat. The binder's IOR differs
    # from the clear coat's so the inner interface (relative IOR 1.8/1.5) exists.
    paint = Diffuse(color=(0.05, 0.15, 0.60))
    binder = Dielectric(ior=1.8, roughness=0.3, absorption_color=(0.55, 0.70, 0.95))
    clear = Dielectric(ior=1.5, roughness=0.0)
    car_paint = Layer(top=clear, base=Layer(top=binder, base=paint, top_thickness=0.5))
    plastic = Layer(top=Dielectric(ior=1.5, roughness=0.1), base=Diffuse(color=(0.70, 0.15, 0.10)))
    metal = Layer(top=Dielectric(ior=1.5, roughness=0.05), base=Conductor(preset="copper", roughness=0.4))
    return [
        Case("surface_types", "car_paint", "CAR PAINT", car_paint),
        Case("surface_types", "coated_plastic", "COATED PLASTIC", plastic),
        Case("surface_types", "coated_rough_conductor", "COATED METAL", metal),
    ]


_BUILDERS = {
    "ior": _ior_set,
    "thickness": _thickness_set,
    "rough_coat": _rough_coat_set,
    "bumpy_base": _bumpy_base_set,
    "surface_types": _surface_types_set,
}


# -- ground truth --------------------------------------------------------------

# Optical depths are taken of max(c, this): -ln 0 is infinite
# (docs/physics.md section 6, "Black absorption colour").
MIN_ABSORPTION_COLOR = 1e-6
# |IOR - 1| below this is "no interface": Cycles' refraction is singular at
# IOR 1 (docs/physics.md section 6), and physically nothing is there.
IOR_EPS = 1e-3


@dataclass(frozen=True)
class Shell:
    """One coating layer of the truth, modelled as a thin glass shell.

    ``ior_relative`` is what the shell's Glass BSDF gets: the layer's IOR over
    that of the medium above it (the next shell out, or air).
    ``optical_depth`` is per channel, for one pass at normal incidence:
    tau_c = -ln(absorption_color_c) * top_thickness / absorption_radius, so
    exp(-tau_c) = absorption_color_c^(top_thickness / absorption_radius), the
    transmittance Lama's absorption assigns to one straight crossing of the
    top (docs/physics.md section 4, LamaDielectric: sigma_a = -ln(c) / radius).
    Oblique paths get their 1/cos factor from the geometry itself.
    """

    ior: float
    ior_relative: float
    roughness: float
    bump: Bump | None
    optical_depth: tuple

    @property
    def has_interface(self):
        return abs(self.ior_relative - 1.0) >= IOR_EPS

    @property
    def absorbs(self):
        return any(t > 0.0 for t in self.optical_depth)


@dataclass(frozen=True)
class TruthStack:
    """Shells outermost first, then the base material evaluated under ``base_outside_ior``."""

    shells: tuple
    base: object  # a non-layer spec
    base_outside_ior: float

    def describe(self):
        return {
            "shells": [dataclasses.asdict(s) for s in self.shells],
            "base": specs.spec_to_dict(self.base),
            "base_outside_ior": self.base_outside_ior,
        }


def truth_stack(spec, outside_ior=1.0):
    """The geometric model of ``spec``: ``Layer(top, Layer(top2, ... base))``.

    Only what a glass shell can represent is accepted: a Dielectric top with
    full coverage and white tints (a shell has no partial coverage, and its
    tints would be non-physical). Anything else raises SpecError naming why,
    rather than producing a truth that silently models something else.
    """
    shells = []
    above = outside_ior
    node, path = spec, "layer"
    if not isinstance(node, Layer):
        raise SpecError(f"{path}: the ground truth models layers; got a {type(node).__name__}")
    while isinstance(node, Layer):
        top = node.top
        if not isinstance(top, Dielectric):
            raise SpecError(f"{path}.top: the ground truth's shell is glass, so the top must be a Dielectric, "
                            f"got {type(top).__name__}")
        if node.top_mix != 1.0:
            raise SpecError(f"{path}.top_mix: a shell covers everything; top_mix {node.top_mix} is not modelled")
        if top.reflection_tint != (1.0, 1.0, 1.0) or top.transmission_tint != (1.0, 1.0, 1.0):
            raise SpecError(f"{path}.top: tinted reflection/transmission has no physical shell; "
                            "use absorption_color for a coloured coat")
        ior = top.effective_ior
        depth = tuple(-math.log(max(c, MIN_ABSORPTION_COLOR)) * node.top_thickness / top.absorption_radius
                      for c in top.absorption_color)
        shells.append(Shell(ior=ior, ior_relative=ior / above, roughness=top.roughness, bump=top.bump,
                            optical_depth=tuple(max(0.0, d) for d in depth)))
        above = ior
        node, path = node.base, path + ".base"
    return TruthStack(shells=tuple(shells), base=node, base_outside_ior=above)


def shell_densities(stack, shell_thickness):
    """Per-shell absorption coefficient (1/length, RGB) to put in each shell's volume.

    Shell k's geometric thickness is ``shell_thickness``, so its coefficient
    is sigma_k = tau_k / shell_thickness. Cycles *adds* the volumes of nested
    objects (measured: a slab inside a slab transmits exp(-(s1 + s2) L), within
    0.4 %), and shell k's mesh encloses every region inside it, so the volume
    assigned to shell k is the difference sigma_k - sigma_(k-1) of its own
    coefficient and that of the shell outside it. A negative difference
    (an inner layer absorbing less than the one around it) cannot be
    expressed with Volume Absorption and raises.
    """
    if shell_thickness <= 0.0:
        raise SpecError(f"shell thickness must be positive, got {shell_thickness}")
    out, outer = [], (0.0, 0.0, 0.0)
    for k, shell in enumerate(stack.shells):
        sigma = tuple(t / shell_thickness for t in shell.optical_depth)
        delta = tuple(s - o for s, o in zip(sigma, outer, strict=True))
        if min(delta) < -1e-9:
            raise SpecError(f"shell {k}: absorbs less than the shell around it ({sigma} < {outer}); "
                            "nested Volume Absorption only adds -- reorder or give the outer layer less absorption")
        out.append(tuple(max(0.0, d) for d in delta))
        outer = sigma
    return out


# -- peer: Principled BSDF ------------------------------------------------------


def fresnel_conductor(cos_theta, n, k):
    """Unpolarised Fresnel reflectance of a conductor, complex IOR n + ik, from air.

    Exact form (e.g. pbrt-v4 ``FrComplex``): r_s = (cos - t)/(cos + t) and
    r_p = (t cos - s)/... with t = sqrt(eta^2 - sin^2), computed with complex
    numbers; returns (|r_s|^2 + |r_p|^2) / 2.
    """
    eta = complex(n, k)
    c = complex(cos_theta, 0.0)
    sin2 = 1.0 - cos_theta * cos_theta
    t = (eta * eta - sin2) ** 0.5
    r_s = (c - t) / (c + t)
    r_p = (eta * eta * c - t) / (eta * eta * c + t)
    return (abs(r_s) ** 2 + abs(r_p) ** 2) / 2.0


def _schlick(f0, cos_theta):
    return f0 + (1.0 - f0) * (1.0 - cos_theta) ** 5


def conductor_principled_colors(n, k):
    """(base_color, specular_tint) of Principled's F82-tint metal closest to (n, k).

    Principled metals use F82-tint (Hoffman 2023, "Generalization of Adobe's
    Fresnel Model"; Cycles ``bsdf_microfacet.h``): Schlick from F0 = base
    colour, bent so that at cos = 1/7 (about 82 deg) it reaches
    specular_tint * Schlick(F0, 1/7). Matching F0 and F(1/7) of the exact
    conductor Fresnel fixes both colours.
    """
    base, tint = [], []
    for nc, kc in zip(n, k, strict=True):
        f0 = fresnel_conductor(1.0, nc, kc)
        f82 = fresnel_conductor(1.0 / 7.0, nc, kc)
        base.append(min(1.0, f0))
        tint.append(min(1.0, f82 / _schlick(f0, 1.0 / 7.0)))
    return tuple(base), tuple(tint)


def _round_trip(top, thickness):
    """Round-trip transmittance at normal incidence: c^(2 d / radius)."""
    return tuple(max(c, MIN_ABSORPTION_COLOR) ** (2.0 * thickness / top.absorption_radius)
                 for c in top.absorption_color)


def _principled_base(spec, path):
    """Principled inputs for a base material (Diffuse, Conductor, or Dielectric over Diffuse)."""
    if isinstance(spec, Diffuse):
        # Specular IOR Level 0 removes Principled's dielectric specular: a
        # Lama Diffuse has none.
        return {"Base Color": spec.color, "Metallic": 0.0, "Diffuse Roughness": spec.roughness,
                "Specular IOR Level": 0.0, "Roughness": 0.5}, {"Normal": spec.bump}
    if isinstance(spec, Conductor):
        if spec.fresnel_mode == "artistic":
            base, tint = spec.reflectivity, spec.edge_color
        else:
            base, tint = conductor_principled_colors(*spec.nk)
        base = tuple(b * t for b, t in zip(base, spec.tint, strict=True))
        return {"Base Color": base, "Metallic": 1.0, "Specular Tint": tint,
                "Roughness": spec.roughness}, {"Normal": spec.bump}
    if isinstance(spec, Layer) and isinstance(spec.top, Dielectric) and isinstance(spec.base, Diffuse):
        # Principled's own dielectric base *is* "specular over diffuse": the
        # layer's top becomes the specular lobe (its IOR and roughness), and its
        # absorption tints the diffuse colour by the round trip.
        top, diffuse = spec.top, spec.base
        tint = _round_trip(top, spec.top_thickness)
        return {"Base Color": tuple(c * t for c, t in zip(diffuse.color, tint, strict=True)), "Metallic": 0.0,
                "IOR": top.effective_ior, "Roughness": top.roughness, "Specular IOR Level": 0.5 * spec.top_mix,
                "Diffuse Roughness": diffuse.roughness}, {"Normal": top.bump or diffuse.bump}
    raise SpecError(f"{path}: Principled BSDF has one coat over a diffuse/specular/metal base; "
                    f"{type(spec).__name__} has no nearest equivalent here")


def principled_equivalent(spec):
    """(inputs, bumps) of the Principled BSDF nearest to a two- or three-level ``spec``.

    ``inputs`` maps Principled input identifiers to values; ``bumps`` maps
    "Normal"/"Coat Normal" to the Bump spec to wire there (or None). The
    coat gets the top's weight, IOR and roughness, and as Coat Tint the
    round-trip transmittance at normal incidence: Cycles tints the coat by
    tint^(1/cos theta_t) along one refracted view path
    (docs/physics.md section 3, Principled coat), so at normal incidence
    it shows exactly the tint. Principled has no base-IOR adjustment and no
    roughening under the coat: that is the peer's approximation, not ours.
    """
    if not isinstance(spec, Layer) or not isinstance(spec.top, Dielectric):
        raise SpecError("principled_equivalent: expected a Layer with a Dielectric top")
    inputs, bumps = _principled_base(spec.base, "layer.base")
    top = spec.top
    inputs.update({"Coat Weight": spec.top_mix, "Coat IOR": top.effective_ior, "Coat Roughness": top.roughness,
                   "Coat Tint": _round_trip(top, spec.top_thickness)})
    bumps["Coat Normal"] = top.bump
    return inputs, bumps


# -- quality presets and run settings ---------------------------------------------

# What renders the Lama materials (``--backend``): the exact OSL implementation in Cycles with OSL on
# the CPU; the native one in Cycles SVM on the CPU (what every non-OptiX GPU renders) and in EEVEE.
# The ground truth is always Cycles with OSL (its base is a Lama material under a real shell).
BACKENDS = ("osl", "native", "eevee")
RENDERER = {"osl": "osl", "native": "svm", "eevee": "eevee"}  # lama_lab.render.configure's backend
BACKEND_LABELS = {"osl": "Cycles OSL", "native": "Cycles SVM", "eevee": "EEVEE"}
# The main job renders the exact implementation and the native one as every non-OptiX GPU renders
# it; EEVEE on request (--backend all): without a GPU it runs on a software OpenGL (Mesa llvmpipe;
# measured here, 64^2: ~1 s per sample and ~4 s per render call), which would add ~40 min to a
# preview run, and its time per sample would say nothing about EEVEE on a GPU.
DEFAULT_BACKENDS = ("osl", "native")
TRUTH_BACKEND = "osl"

# Render settings per quality. Mode renders are BSDF renders (low noise); the
# truth is a path-traced shell (docs/ground_truth.md: ~0.14 s per sample at 256^2 and far
# noisier), rendered with two seeds for the noise floor and cached.
# ``trade_samples``: further sample counts of every mode render for the speed/accuracy plot;
# ``truth_trade_samples``: the truth's own curve (a third, independent seed, cached like the truth).
# EEVEE has its own counts: its samples are anti-aliasing and soft-shadow passes, converged in a
# few (measured at 24^2: error 0.093 at 2, 0.092 at 8), and each costs ~1 s on a software OpenGL.
QUALITIES = {
    "ci": {"resolution": 24, "samples": 8, "truth_samples": 16, "per_set": 1, "trade_per_set": None,
           "trade_samples": (2,), "truth_trade_samples": (4, 16), "eevee_samples": 2, "eevee_trade_samples": (1,)},
    # Preview draws the trade on the first case of each set (5 of 15): the curve is an average, and
    # its renders would otherwise double the run.
    "preview": {"resolution": 64, "samples": 256, "truth_samples": 1024, "per_set": None, "trade_per_set": 1,
                "trade_samples": (4, 16, 64), "truth_trade_samples": (4, 16, 64, 256, 1024),
                "eevee_samples": 16, "eevee_trade_samples": (1, 4)},
    "final": {"resolution": 128, "samples": 256, "truth_samples": 8192, "per_set": None, "trade_per_set": None,
              "trade_samples": (4, 16, 64), "truth_trade_samples": (8, 32, 128, 512, 2048, 8192),
              "eevee_samples": 64, "eevee_trade_samples": (4, 16)},
}
TRUTH_SEEDS = (0, 1)
TRADE_SEED = 2  # the truth's curve: independent of the two seeds it is compared against
MODE_BOUNCES = 8  # one convex object in an environment: 8 is far more than its BSDF paths need
# Light crosses two interfaces of each shell and bounces inside it (docs/ground_truth.md: measured with 32).
TRUTH_BOUNCES = 32
MAX_SAMPLES = 1 << 24  # Cycles' limit
# Cycles' sampling pattern, as ``render.configure`` pins it for every render (a test holds the two
# equal; this module is bpy-free): pinned, 5.0 and 5.2 share cached truths (comparison_keys).
SAMPLING_PATTERN = "TABULATED_SOBOL"
MAX_RESOLUTION = 8192


@dataclass(frozen=True)
class Settings:
    """Everything a run renders with (``scripts/comparison_set.py`` fills it from argv)."""

    resolution: int
    samples: int
    truth_samples: int
    sets: tuple = SETS
    modes: tuple = ALL_MODES
    per_set: int | None = None
    truth_seeds: tuple = TRUTH_SEEDS
    bounces: int = MODE_BOUNCES
    truth_bounces: int = TRUTH_BOUNCES
    quality: str = "custom"
    backends: tuple = (TRUTH_BACKEND,)
    trade_samples: tuple = ()
    truth_trade_samples: tuple = ()
    eevee_samples: int = 16
    eevee_trade_samples: tuple = ()
    trade_per_set: int | None = None  # cases per set that draw the trade (None: every case)

    def validate(self):
        if not isinstance(self.resolution, int) or not 8 <= self.resolution <= MAX_RESOLUTION:
            raise SpecError(f"resolution {self.resolution} is out of range (8 to {MAX_RESOLUTION} px)")
        for name, v in (("samples", self.samples), ("truth samples", self.truth_samples),
                        ("EEVEE samples", self.eevee_samples)):
            if not isinstance(v, int) or not 1 <= v <= MAX_SAMPLES:
                raise SpecError(f"{name} {v} is out of range (1 to {MAX_SAMPLES})")
        if not self.sets:
            raise SpecError(f"no set chosen; choose from {', '.join(SETS)}")
        for s in self.sets:
            if s not in SETS:
                raise SpecError(f"unknown set {s!r}; choose from {', '.join(SETS)}")
        for m in self.modes:
            if m not in ALL_MODES:
                raise SpecError(f"unknown mode {m!r}; choose from {', '.join(ALL_MODES)}")
        if self.per_set is not None and (not isinstance(self.per_set, int) or self.per_set < 1):
            raise SpecError(f"cases per set must be at least 1, got {self.per_set}")
        if self.trade_per_set is not None and (not isinstance(self.trade_per_set, int) or self.trade_per_set < 1):
            raise SpecError(f"trade cases per set must be at least 1, got {self.trade_per_set}")
        if len(set(self.truth_seeds)) != 2 or TRADE_SEED in self.truth_seeds:
            raise SpecError(f"the noise floor needs exactly two different truth seeds, other than {TRADE_SEED}")
        if self.modes and not self.backends:
            raise SpecError(f"no backend chosen; choose from {', '.join(BACKENDS)}")
        for b in self.backends:
            if b not in BACKENDS:
                raise SpecError(f"unknown backend {b!r}; choose from {', '.join(BACKENDS)}, all")
        if len(set(self.backends)) != len(self.backends):
            raise SpecError(f"backend listed twice: {', '.join(self.backends)}")
        for name, counts, low, top in (("trade samples", self.trade_samples, 1, self.samples),
                                       ("truth trade samples", self.truth_trade_samples, 1, MAX_SAMPLES),
                                       ("EEVEE trade samples", self.eevee_trade_samples, 1, self.eevee_samples)):
            for n in counts:
                if not isinstance(n, int) or not low <= n <= top:
                    raise SpecError(f"{name}: {n} is out of range ({low} to {top})")
            if len(set(counts)) != len(counts):
                raise SpecError(f"{name}: a sample count is listed twice ({counts})")
        return self

    def draws_trade(self, case):
        """Whether ``case`` is rendered for the trade plot (its set's first ``trade_per_set`` cases)."""
        if not (self.trade_samples or self.truth_trade_samples or self.eevee_trade_samples):
            return False
        return self.trade_per_set is None or case.name in [c.name for c in cases(case.set)[:self.trade_per_set]]

    def samples_for(self, backend):
        """Samples of a mode render on ``backend``."""
        return self.eevee_samples if backend == "eevee" else self.samples

    def trade_counts(self, backend):
        """Sample counts of a mode's speed/accuracy curve on ``backend``, ascending, the main render
        included; () when the run draws no trade."""
        small = self.eevee_trade_samples if backend == "eevee" else self.trade_samples
        return tuple(sorted(set(small) | {self.samples_for(backend)})) if small else ()

    def to_dict(self):
        d = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def settings_for(quality, **overrides):
    """Settings of a named quality with explicit overrides (None = keep the preset)."""
    if quality not in QUALITIES:
        raise SpecError(f"unknown quality {quality!r}; choose from {', '.join(QUALITIES)}")
    base = dict(QUALITIES[quality])
    base.update({k: v for k, v in overrides.items() if v is not None})
    for samples, trade in (("samples", "trade_samples"), ("eevee_samples", "eevee_trade_samples")):
        if overrides.get(samples) is not None and overrides.get(trade) is None:
            # A preset's curve is for its own sample count: keep the counts below the new one.
            base[trade] = tuple(n for n in base[trade] if n < base[samples])
    s = Settings(quality=quality, **base)
    s.validate()
    return s


def truth_key(description):
    """Cache key of a truth render (``comparison_keys.truth_key``)."""
    return keys.truth_key(description)


# -- progress ----------------------------------------------------------------------
