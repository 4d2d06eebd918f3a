"""Image and value tolerances, named once, each with its reason."""

# Monte Carlo noise of a 32x32, 16 spp furnace probe: per-pixel values of a
# white diffuse in a white world vary by ~1e-3 (importance sampling is exact
# for it); a layered lobe adds GGX sampling noise. Region means of >= 200 px.
FURNACE_MAX = 1.01          # energy: the mean albedo may not exceed 1 + noise
FURNACE_LOSSLESS_MIN = 0.80  # lossless coat over white diffuse, single-scatter light-side estimate (see test)
SAME_IMAGE_RMSE = 2e-3      # two renders of what should be the same shader, same seed
CONDUCTOR_VS_METALLIC = 5e-3  # same closure family; differs only by node path and MIS noise
DIFFUSE_VS_LAMBERT = 2e-3   # Oren-Nayar at roughness 0 is Lambert
WEIGHT_VS_NUMPY = 0.03      # base weight recovered from probes vs numpy (noise of the division, tiny E_base)
CONVERT_IDENTICAL = 1e-6    # plain groups render the same tree: bit-identical up to float noise
# furnace albedo vs the exact thin-layer integral: measured 0.0012 (Cycles LUT for the top, noise)
LAYERED_ALBEDO_EXACT = 0.005
# Parity of one formula across numpy (float64), node math and OSL (float32): float32 rounding of
# values up to ~400 (an artistic IOR), relative to max(1, |value|).
PARITY = 1e-5
# ... except where a formula's output is ill-conditioned in float32 inputs: mirror_view's cosine near the escape
# cone's edge moves by eta^2 cm / cos_m times its inside cosine cm (about 35 at cos_m 0.17, eta 2.5), which the
# vectors' float32 dot products round to 1e-7: measured 1.4e-5 (Blender 5.0 and 5.2, two of the grid's points).
PARITY_ILL_CONDITIONED = {"mirror_view": 1e-4}
# EEVEE holds textures and the render result in half floats (11-bit mantissa): median error.
PARITY_EEVEE = 2e-3
# Native (Blender's own BSDF nodes) against the exact OSL implementation, furnace mean per channel: the
# native conductor under a coat is a glossy lobe coloured by the Fresnel at the view angle, a native top's
# albedo a fit of the rough dielectric's albedo to the walk, where Cycles takes its LUT (docs/engines.md).
NATIVE_VS_OSL_MEAN = 0.03
# EEVEE against Cycles: a Principled-coat control's own gap, plus this (the 5 %).
EEVEE_MARGIN = 0.05
