"""Directional albedo of the layering modes against the stochastic reference (issue #10 item 4, second half).

The issue's targets for every mode that claims coating physics: mean |error| <= 0.008 and max <= 0.025
against the random walk (``lama_lab.stochastic.reference_table()``), over diffuse, smooth and rough
conductor and dielectric bases, coats of IOR 1.1-3, roughness 0-0.6, clear or absorbing, views 0-85
degrees. They are NOT met; these tests hold the measured level so that a regression fails, and the
exact identities of the probe. Method and the full-grid numbers: ``docs/albedo_check.md``
(``scripts/albedo_check.py``).

Measured on this file's subset (``SUBSET``: 13 slabs spanning the grid; 9 on the native backend, which
cannot express a dielectric base that only reflects), 1024 px strip, 16 spp, Blender 5.0.1 (mean / max
|error| over slabs x 6 views x RGB):

    backend mode            all              views 0-75       coats of roughness 0
    osl     ROUGH_COATING   0.0067 / 0.0705  0.0061 / 0.0433  0.0007 / 0.0071
    osl     SMOOTH_COATING  0.0063 / 0.0691  0.0057 / 0.0433  0.0007 / 0.0071
    native  ROUGH_COATING   0.0085 / 0.0724  0.0077 / 0.0615  0.0011 / 0.0043
    native  SMOOTH_COATING  0.0078 / 0.0745  0.0071 / 0.0444  0.0011 / 0.0043

(with a rough coat's reflected light let out at a second facet, rough_escape's ROUGH_ESCAPE_AGAIN: on the full grid
OSL Rough 0.0060 -> 0.0058, native 0.0079 -> 0.0076; on this subset its smooth gold under a tinted 0.3-rough IOR-1.1
coat, already too bright at 85 deg, brightens there, the max 0.0665 -> 0.0705. Before it: OSL Rough 0.0066 / 0.0665
(0.0060 / 0.0430 at 0-75), Smooth 0.0062 / 0.0653, native Rough 0.0083 / 0.0679 (0.0075 / 0.0616), Smooth 0.0076 /
0.0690, with the top's scattering taken narrower inside the coat, SCATTER_INSIDE, and the forward share refitted
with it. On the full grid every coating mode improved, OSL Rough 0.0066 -> 0.0060, native 0.0085 -> 0.0079; this
subset's mean rose, because two of its nine metals are among the slabs it made worse: rough gold under a clear
0.3-rough IOR-3 coat, brighter near the normal (max 0.009 -> 0.021), and rough gold under a tinted 0.6-rough
IOR-1.5 one.
Before it, at 475e5cd: OSL Rough 0.0063 / 0.0668 (0.0057 / 0.0435 at 0-75), Smooth 0.0059 / 0.0656, native Rough
0.0078 / 0.0683 (0.0067 / 0.0587), Smooth 0.0072 / 0.0694. With a rough coat letting out more of a diffuse base's
light, rough_let_out, at fb0cfc8. Before it, at 647b6ed:
OSL Rough 0.0068 / 0.0668 (0.0062 / 0.0435 at 0-75), Smooth 0.0064 / 0.0656, native Rough 0.0085 / 0.0683 (0.0074 /
0.0587), Smooth 0.0078 / 0.0694. With the native top's albedo at a cosine shifted in quadrature, top_albedo.
Before it, at 3f5492a: OSL Rough 0.0070 / 0.0685 (0.0064 / 0.0440 at 0-75), Smooth 0.0067 / 0.0670, native Rough
0.0091 / 0.0757 (0.0073 / 0.0520), Smooth 0.0084 / 0.0765 (0.0068 / 0.0359). With the light a rough top lets in at
grazing leaving as trapped light, forward_share. Before it, at c688fbf: OSL
Rough 0.0083 / 0.0769 (0.0070 / 0.0527 at 0-75), Smooth 0.0079 / 0.0758, native Rough 0.0109 / 0.0844 (0.0079 /
0.0583), Smooth 0.0102 / 0.0848. With a glass's totally reflected light leaving as trapped light, beyond_tint;
the native top's albedo fitted to the walk, TOP_ALBEDO_FIT; and Smooth Coating weighting its base as Rough Coating
does, scatter_floor. Before them,
at 4f440b0: OSL Rough 0.0110 / 0.0945, Smooth 0.0157 / 0.1012, native Rough 0.0129 / 0.0859 (0.0096 / 0.0399 at
0-75), Smooth 0.0180 / 0.0897. With a glass base's total reflection of what a rough coat refracts beyond its
critical angle, tir_share; before it,
at fa29e48, OSL Rough 0.0119 / 0.1022. With the rough coat's absorption path, its totally reflected light and the
trapped light's escape through it: docs/NOTES.md. Before them, at 1fe3d87: OSL Rough 0.0167 / 0.1108, Smooth
0.0195 / 0.1680, native Rough 0.0187 / 0.1144, Smooth 0.0233 / 0.1684.
At 5e02dd1, the escape model rebuilt: docs/NOTES.md. Before it, at 4d84ca7: OSL Rough 0.0194 / 0.1290 (0.0170 /
0.1109 at 0-75), Smooth 0.0222 / 0.1677, native Rough 0.0209 / 0.1357 (0.0181 / 0.0931), Smooth 0.0258 / 0.1680.
At 4d84ca7, the lobe energy: a metal's lobes drawn wider than the metal no longer darken as a rougher one.
That raised this subset's levels, which is mostly rough gold, while the full grid's Rough Coating improved
(OSL 0.0140 -> 0.0134, native 0.0183 -> 0.0152): the darkening had offset the escape model's excess on rough
gold at 35-75 deg (docs/NOTES.md). At 06e1c67, the rough coat's escape: OSL Rough 0.0188 / 0.1289, Smooth
0.0215 / 0.1662, native Rough 0.0198 / 0.1357 (0.0171 / 0.0782 at 0-75), Smooth 0.0237 / 0.1629; at
446af72-era physics OSL Rough 0.0222 / 0.1557, Smooth 0.0290 / 0.2800, native Rough 0.0238 / 0.1668, Smooth
0.0339 / 0.2746.)

Before two fixes this check found (add-on at 446af72): OSL 0.0276 / 0.2495 (a glass base under a denser
coat was totally reflecting at the outside angle: +0.43; now ``glass_eta``) and native 0.0632 / 0.4744
(the native top reflected the smooth Fresnel whatever its roughness: +0.47 at 85 deg; now ``top_albedo``).
The full grid (150 slabs, 32 spp) after them: OSL Rough Coating 0.0153 / 0.1696, Smooth 0.0282 / 0.3753;
native Rough 0.0179 / 0.1757, Smooth 0.0372 / 0.3722; with the rough coat's escape (rough_escape): OSL
Rough 0.0140 / 0.1614, Smooth 0.0200 / 0.2130, native Rough 0.0183 / 0.1689, Smooth 0.0250 / 0.2215; with
the lobe energy: OSL Rough 0.0134 / 0.1616, Smooth 0.0204 / 0.2130, native Rough 0.0152 / 0.1699, Smooth
0.0260 / 0.2215; with the escape model rebuilt: OSL Rough 0.0129 / 0.1666, Smooth 0.0195 / 0.2126, native Rough
0.0143 / 0.1714, Smooth 0.0245 / 0.2215; with the rough coat's path, total reflection and escape: OSL Rough
0.0095 / 0.1208, Smooth 0.0129 / 0.1533, native Rough 0.0120 / 0.0963, Smooth 0.0162 / 0.1675; with a glass base's
total reflection under a rough denser coat: OSL Rough 0.0082 / 0.1002 (docs/albedo_check.md).
What is left: glass under 0.6-rough dense coats at 75-85 deg (the light it reflects whole leaves too fast), metals
under 0.3-rough coats at 65-85 deg and under 0.6-rough dense coats near the normal, and Smooth Coating under rough
coats (it does not roughen the base, by definition). Bare bases with an exact answer (Lambert, smooth gold, smooth
glass) agree with the reference to 1e-3 at every view, 85 included: the probe and its reading are exact; the errors
are the layering's (and, for rough bases, up to 0.03 at 85 deg, Cycles' own multiple-scattering GGX closures).
"""

import numpy as np
import pytest

from lama_lab import albedo_check as A
from lama_lab import stochastic as S

from .helpers import import_script

RESOLUTION = 1024  # the strip (lama_lab.albedo_check.Strip): 85 deg needs pixels this small
SAMPLES = 16  # noise (SE of a view) up to 0.004 at 85 deg, median 3e-4

SUBSET = (
    "diffuse|ior=1.5|r=0.0|clear",
    "diffuse|ior=2.2|r=0.3|tinted",
    "diffuse|ior=3.0|r=0.6|clear",
    "gold|ior=1.1|r=0.3|tinted",
    "gold|ior=2.2|r=0.0|clear",
    "rough_gold|ior=1.5|r=0.6|tinted",
    "rough_gold|ior=3.0|r=0.3|clear",
    "rough_copper|ior=1.5|r=0.3|clear",
    "rough_copper|ior=2.2|r=0.6|tinted",
    "glass|ior=1.1|r=0.0|tinted",
    "glass|ior=3.0|r=0.3|clear",
    "rough_glass|ior=1.5|r=0.0|tinted",
    "rough_glass|ior=2.2|r=0.6|clear",
)

# Measured on SUBSET (module docstring): (mean |error|, max |error|) per (backend, mode), over all of the
# backend's slabs and views, and over the parts the docstring names. The test allows 10 % or 0.002 more,
# whichever is larger (renders are deterministic for a seed; the margin is for other Blender builds).
# Lower the numbers when the physics improves. (Native Rough Coating's max at 0-75 deg rose 0.0399 -> 0.0583 when
# the native top's albedo was fitted to the walk, formulas.TOP_ALBEDO_FIT: metals under 0.6-rough tinted coats at
# 65-75 deg, where the top's too-dark reflection had offset a too-bright base, as in the OSL implementation; its
# mean fell, 0.0096 -> 0.0079. It rose again, 0.0520 -> 0.0587, and Smooth Coating's 0.0359 -> 0.0414, when that fit
# took a quadrature shift: the top's reflection now right at 65-80 deg under 0.6-rough coats, rough copper under a
# tinted IOR-2.2 one shows at 75 deg the base's excess the OSL implementation has (full grid, RGB mean: +0.032 where
# it was +0.023, OSL +0.014); the means fell. The subset's means rose with SCATTER_INSIDE and ROUGH_ESCAPE_AGAIN, the
# full grid's fell: the module docstring.)
MEASURED = {
    ("osl", "ROUGH_COATING"): (0.0067, 0.0705),
    ("osl", "SMOOTH_COATING"): (0.0063, 0.0691),
    ("native", "ROUGH_COATING"): (0.0085, 0.0724),
    ("native", "SMOOTH_COATING"): (0.0078, 0.0745),
}
MEASURED_0_75 = {
    ("osl", "ROUGH_COATING"): (0.0061, 0.0433),
    ("osl", "SMOOTH_COATING"): (0.0057, 0.0433),
    ("native", "ROUGH_COATING"): (0.0077, 0.0615),
    ("native", "SMOOTH_COATING"): (0.0071, 0.0444),
}
# Coats of roughness 0 (both modes are the same there): within the targets on this subset (not on
# the full grid: max 0.084, rough copper and gold under smooth coats at 65-85 deg).
MEASURED_SMOOTH_COATS = {"osl": (0.0007, 0.0071), "native": (0.0011, 0.0043)}
# A bare base with an exact answer against the table, measured at 16 spp: 5e-4 (Lambert, at 0 deg: noise), 3e-4
# (smooth gold, 85 deg), 6e-4 (smooth glass, 85 deg: the quadratic's residue where Fresnel bends fastest).
BARE_EXACT = 2e-3


def _allowed(measured):
    return measured + max(0.1 * measured, 0.002)


@pytest.fixture(scope="module")
def table():
    return S.reference_table()


@pytest.fixture
def probe(scene, tmp_path):
    return A.Probe(scene, str(tmp_path), RESOLUTION, SAMPLES)


def _err(table, label, reading):
    ref, _ = table.row(label)
    return reading.mean - ref


# -- bpy-free: the mapping, the reading, the summaries, the CLI's arguments -------------------------------


@pytest.mark.unit
def test_01_every_slab_maps_to_a_spec_or_says_why(table):
    from lama_layers.core import specs

    for label, slab in zip(table.labels, table.slabs, strict=True):
        for backend in A.BACKENDS:
            try:
                spec = A.spec_for(slab, "SMOOTH_COATING", backend)
            except A.Unsupported as e:
                assert backend == "native" and label.split("|")[0] in ("glass", "rough_glass"), (label, e)
                assert "Glass BSDF" in str(e)
                continue
            info = A.parse_label(label)
            if "ior" not in info:
                assert not isinstance(spec, specs.Layer)
                continue
            assert isinstance(spec, specs.Layer) and spec.mode == "SMOOTH_COATING"
            coat = slab.coats[0]
            assert (spec.top.ior, spec.top.roughness, spec.top_thickness) == (coat.ior, coat.roughness, coat.thickness)
            assert spec.top.absorption_color == coat.absorption_color
            assert spec.top.absorption_radius == coat.absorption_radius
            assert (spec.top.ior, spec.top.roughness) == (info["ior"], info["roughness"])
    gold = A.spec_for(table.slabs[table.labels.index("rough_gold")], "AUTO", "osl")
    assert (gold.preset, gold.roughness) == ("gold", 0.3)
    glass = A.spec_for(table.slabs[table.labels.index("rough_glass|ior=2.2|r=0.6|clear")], "AUTO", "osl")
    assert glass.base.transmission_tint == (0.0, 0.0, 0.0) and (glass.base.ior, glass.base.roughness) == (1.5, 0.3)
    assert A.claims_coating("AUTO", glass) and not A.claims_coating("FRESNEL_BLEND", glass)
    diffuse = A.spec_for(table.slabs[table.labels.index("diffuse|ior=1.5|r=0.3|tinted")], "AUTO", "osl")
    assert not A.claims_coating("AUTO", diffuse) and A.resolved_mode(diffuse) == "FRESNEL_BLEND"


@pytest.mark.unit
def test_02_view_reading_recovers_a_known_albedo():
    """A synthetic strip whose pixels are a known function of the cosine (Fresnel-like, steep at grazing),
    with noise: the reading is within its own error of the truth at every view, 85 included."""
    strip = A.Strip.around(RESOLUTION)
    cos = strip.cos_view()
    mask = strip.inside()
    rng = np.random.default_rng(1)

    def truth(c):
        return np.stack([0.04 + 0.96 * (1 - c) ** 5, 0.5 + 0.2 * c, 0.3 + 0.0 * c], axis=-1)

    px = truth(np.nan_to_num(cos)) + rng.normal(0, 0.01, cos.shape + (3,))
    reading = A.view_albedo(px, cos, mask)
    expect = truth(np.cos(np.radians(S.TABLE_VIEWS_DEG)))
    assert (reading.pixels >= A.MIN_PIXELS).all()
    assert np.all(np.abs(reading.mean - expect) < 5 * reading.stderr + 1e-4)
    assert reading.stderr.max() < 0.003


@pytest.mark.unit
def test_03_summary_and_report_of_a_synthetic_result():
    views = list(S.TABLE_VIEWS_DEG)
    rows = []
    for mode, err in (("ROUGH_COATING", 0.01), ("FRESNEL_BLEND", 0.2)):
        for label in ("gold|ior=1.5|r=0.0|clear", "diffuse|ior=1.5|r=0.0|clear"):
            e = np.full((6, 3), err)
            e[-1, 2] = 3 * err
            rows.append({"backend": "osl", "mode": mode, "label": label, **A.parse_label(label),
                         "claims_coating": mode == "ROUGH_COATING", "error": e.tolist(),
                         "stderr": np.full((6, 3), 1e-3).tolist()})
    result = {"rows": rows, "unsupported": [], "settings": {"views_deg": views, "resolution": 1024, "samples": 16,
                                                            "renders": 4, "render_seconds": 1.0, "table_paths": 1,
                                                            "table_seed": 0}}
    s = A.summarize(result)["osl"]
    assert s["ROUGH_COATING"]["mean_abs"] == pytest.approx(0.01 * (17 + 3) / 18)
    assert s["ROUGH_COATING"]["max_abs"] == pytest.approx(0.03)
    assert s["ROUGH_COATING"]["worst"]["view_deg"] == 85 and s["ROUGH_COATING"]["worst"]["channel"] == "B"
    assert s["ROUGH_COATING"]["without_85"]["max_abs"] == pytest.approx(0.01)
    assert not s["ROUGH_COATING"]["meets_targets"] and not s["FRESNEL_BLEND"]["holds_to_targets"]
    assert set(s["ROUGH_COATING"]["by_base"]) == {"gold", "diffuse"}
    md = A.markdown(result)
    assert "| osl | ROUGH_COATING | 2 |" in md and "not held" in md


BAD_ARGS = [
    (["--modes", "fresnel"], "unknown mode 'FRESNEL'"),
    (["--modes", ","], "--modes is empty"),
    (["--backend", "eevee"], "unknown backend 'eevee'"),
    (["--backend", "osl,osl"], "listed twice"),
    (["--slabs", "0"], "--slabs 0 is out of range"),
    (["--slabs", "many"], "expected all or a whole number"),
    (["--samples", "0"], "--samples 0 is out of range"),
    (["--samples", "lots"], "expected a whole number"),
    (["--resolution", "256"], "--resolution 256 is out of range"),
    (["--out", "{file}"], "is a file, not a folder"),
]


@pytest.mark.unit
@pytest.mark.parametrize("argv,message", BAD_ARGS, ids=[" ".join(a) for a, _ in BAD_ARGS])
def test_04_cli_bad_arguments_are_one_line_and_exit_2(argv, message, tmp_path, capsys):
    cli = import_script("albedo_check")
    f = tmp_path / "a_file"
    f.write_text("")
    argv = [a.replace("{file}", str(f)) for a in argv]
    with pytest.raises(SystemExit) as e:
        cli.parse_args(["--out", str(tmp_path / "out"), *argv])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message.replace("{file}", str(f)) in err, err


@pytest.mark.unit
def test_05_cli_good_arguments(tmp_path):
    cli = import_script("albedo_check")
    a = cli.parse_args(["--out", str(tmp_path), "--modes", "rough_coating,AUTO", "--backend", "all", "--slabs", "12"])
    assert a.modes == ("ROUGH_COATING", "AUTO") and a.backend == A.BACKENDS and a.slabs == 12
    assert len(A.subset(S.reference_table(), 12)) == 12


# -- renders ---------------------------------------------------------------------------------------------


@pytest.mark.render
@pytest.mark.parametrize("backend", A.BACKENDS)
def test_06_bare_bases_with_an_exact_answer_are_the_reference(probe, table, backend):
    """Lambert (its albedo), smooth gold (exact Fresnel), smooth glass over black (exact Fresnel; OSL only):
    the probe read at the table's views is the reference within BARE_EXACT, 85 degrees included -- the
    probe, its calibration and the reading add nothing measurable."""
    for label in ("diffuse", "gold", "glass"):
        slab = table.slabs[table.labels.index(label)]
        try:
            spec = A.spec_for(slab, backend=backend)
        except A.Unsupported:
            assert backend == "native" and label == "glass"
            continue
        reading, _ = probe.measure(spec, backend)
        err = _err(table, label, reading)
        assert np.abs(err).max() < BARE_EXACT, (label, err)
        assert reading.stderr.max() < 1e-3, (label, reading.stderr)


@pytest.mark.render
@pytest.mark.parametrize("backend", A.BACKENDS)
def test_07_auto_renders_as_the_mode_it_resolves_to(probe, table, backend):
    """Auto is Rough Coating over a glossy base and Fresnel Blend over a diffuse one: the same image."""
    for label, resolved in (("rough_copper|ior=2.2|r=0.6|tinted", "ROUGH_COATING"),
                            ("diffuse|ior=2.2|r=0.3|tinted", "FRESNEL_BLEND")):
        slab = table.slabs[table.labels.index(label)]
        auto = probe.render(A.spec_for(slab, "AUTO", backend), backend)
        same = probe.render(A.spec_for(slab, resolved, backend), backend)
        assert np.abs(auto - same).max() < 1e-6, label


@pytest.mark.render
@pytest.mark.parametrize("mode", A.COATING_MODES)
@pytest.mark.parametrize("backend", A.BACKENDS)
def test_08_coating_modes_hold_their_measured_level(probe, table, backend, mode):
    """Rough and Smooth Coating over SUBSET: mean and max |error| against the random walk no worse than
    measured (module docstring; the issue's targets, 0.008 / 0.025, are not met)."""
    rows = []
    for label in SUBSET:
        slab = table.slabs[table.labels.index(label)]
        try:
            spec = A.spec_for(slab, mode, backend)
        except A.Unsupported:
            continue
        reading, _ = probe.measure(spec, backend)
        rows.append((label, _err(table, label, reading)))
    assert len(rows) == (13 if backend == "osl" else 9)
    report = []

    def check(name, measured, rows_, views=slice(None)):
        e = np.abs(np.array([e for _, e in rows_]))[:, views]
        mean, worst = float(e.mean()), float(e.max())
        report.append(f"{backend} {mode} {name}: mean {mean:.4f} max {worst:.4f}")
        assert mean <= _allowed(measured[0]) and worst <= _allowed(measured[1]), report[-1]

    check("all", MEASURED[(backend, mode)], rows)
    check("views 0-75", MEASURED_0_75[(backend, mode)], rows, slice(0, 5))
    check("coats of roughness 0", MEASURED_SMOOTH_COATS[backend],
          [(label, e) for label, e in rows if "|r=0.0|" in label])
    print("\n".join(report))
