// The situation a Lama material is evaluated in: the inputs of the bundle's
// `build` closure (addon/lama_layers/core/protocol.py, BUILD_INPUTS). Every
// material shader declares them with this macro so the names stay in one place.
#ifndef LAMA_SITUATION_H
#define LAMA_SITUATION_H

#define LAMA_SITUATION_PARAMS                                                              \
    float outside_ior = 1.0 [[ string label = "Outside IOR", string page = "Situation",   \
        string help = "Absolute IOR of the medium above (1 = air; the top's IOR under a coat)", \
        float min = 1.0, float max = 3.0 ]],                                                \
    float roughness_floor = 0.0 [[ string label = "Roughness Floor", string page = "Situation", \
        string help = "Minimum roughness imposed by a rough layer above", float min = 0.0, float max = 1.0 ]], \
    float as_top = 0.0 [[ string label = "As Top", string page = "Situation",              \
        string help = "1: evaluated as the top of a layer (only the lobes seen above, over Below)", \
        float min = 0.0, float max = 1.0 ]],                                                \
    float top_weight = 1.0 [[ string label = "Top Weight", string page = "Situation",      \
        string help = "Coverage when evaluated as a top (the layer's topMix)", float min = 0.0, float max = 1.0 ]], \
    closure color below = 0 [[ string label = "Below", string page = "Situation",          \
        string help = "The attenuated shader under this material when evaluated as a top" ]], \
    float view_eta = 1.0 [[ string label = "View Eta", string page = "Situation",          \
        string help = "Relative IOR of the smooth interfaces this material is seen through (1 = none)", \
        float min = 1.0, float max = 3.0 ]],                                                \
    normal above_normal = normal(0) [[ string label = "Above Normal", string page = "Situation", \
        string help = "Shading normal of the interface above (a bumpy coat); (0,0,0) = flat" ]]

// Put `lobe` over `below` when evaluated as a top; Cycles' layer() scales the
// base by 1 - albedo(top) at the view angle (LAYERING_PHYSICS.md section 3).
#define LAMA_RETURN(lobe)                                 \
    if (as_top > 0.5)                                     \
        bsdf = layer(clamp(top_weight, 0.0, 1.0) * (lobe), below); \
    else                                                  \
        bsdf = (lobe);

#endif  // LAMA_SITUATION_H
