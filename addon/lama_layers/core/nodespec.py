"""What each Lama node exposes, bpy-free: OSL shader, extra inputs, metadata.

The group interface of a Lama base node is built from its OSL shader's
``Main`` parameters (labels, help, ranges) plus the few inputs below that no
shader reads directly (they travel in the bundle). Each entry is
``(lama_name, label, socket type, default, min, max, help)``.
"""


BASE_NODES = {
    # node kind: (OSL shader, bl_idname, label, is_diffuse)
    "diffuse": ("lama_diffuse", "ShaderNodeLamaDiffuse", "Lama Diffuse", True),
    "conductor": ("lama_conductor", "ShaderNodeLamaConductor", "Lama Conductor", False),
    "dielectric": ("lama_dielectric", "ShaderNodeLamaDielectric", "Lama Dielectric", False),
    "shader": ("lama_shader", "ShaderNodeLamaShader", "Lama Shader", False),
}

LAYER_IDNAME = "ShaderNodeLamaLayer"

EXTRA_INPUTS = {
    "dielectric": (
        ("absorptionColor", "Absorption Color", "COLOR", (1.0, 1.0, 1.0), 0.0, 1.0,
         "Interior transmittance reached after Absorption Radius; also the coating colour as a top"),
        ("absorptionRadius", "Absorption Radius", "FLOAT", 1.0, 1e-6, 1e6,
         "Distance (world units) at which the Absorption Color is reached"),
    ),
    "shader": (
        ("roughness", "Roughness", "FLOAT", 0.0, 0.0, 1.0,
         "Roughness the wrapped shader has, for the layer above (its own roughness cannot be changed)"),
        ("IOR", "IOR", "FLOAT", 1.0, 1.0, 3.0,
         "IOR of the wrapped shader's interior, when it is used as a top"),
    ),
}

LAYER_INPUTS = (
    ("top", "Top", "BUNDLE", None, None, None, "The Lama material on top (connect a Lama output)"),
    ("base", "Base", "BUNDLE", None, None, None, "The Lama material underneath (connect a Lama output)"),
    ("topMix", "Top Mix", "FLOAT", 1.0, 0.0, 1.0, "Coverage of the top: 0 shows the base alone, as in air"),
    ("topThickness", "Top Thickness", "FLOAT", 0.0, 0.0, 1e6,
     "Thickness of the top, for its interior effects (absorption); passed to a top layer's base"),
)

# The layering modes: (id, label, description). Order is the dropdown's order.
MODES = (
    ("AUTO", "Auto", "Fresnel Blend over a diffuse base, Rough Coating otherwise (decided when the tree is built)"),
    ("FRESNEL_BLEND", "Fresnel Blend",
     "Weighted addition: the base is weighted by the top's transmission (1 - its albedo at the view angle)"),
    ("ROUGH_COATING", "Rough Coating",
     "Attenuation of both rays (Fresnel, absorption), refraction, relative IOR, base roughness clamped to the top's"),
    ("SMOOTH_COATING", "Smooth Coating", "Rough Coating without the roughness clamp"),
)

DIELECTRIC_VOLUME_OUTPUT = "Volume"
