"""Measured complex IOR (n, k) of metals at three wavelengths for RGB.

Source: refractiveindex.info, sampled at about 650 nm (R), 550 nm (G) and
450 nm (B) -- Au, Ag, Cu from P. B. Johnson and R. W. Christy, "Optical
Constants of the Noble Metals", Phys. Rev. B 6, 4370 (1972); Al from A. D.
Rakic, "Algorithm for the determination of intrinsic optical constants of
metal films", Appl. Opt. 34, 4755 (1995). The gold row also matches the
default of MaterialX's LamaConductor (0.18, 0.42, 1.37 / 3.42, 2.35, 1.77).
RGB sampling of a spectral quantity is an approximation: colours are close
to, not equal to, a spectral render.
"""

CONDUCTORS = {
    #            n (R, G, B)                   k (R, G, B)
    "gold": ((0.18299, 0.42108, 1.37340), (3.42420, 2.34590, 1.77040)),
    "silver": ((0.15943, 0.14512, 0.13547), (3.92910, 3.19000, 2.38080)),
    "copper": ((0.27105, 0.67693, 1.31640), (3.60920, 2.62480, 2.29210)),
    "aluminium": ((1.34560, 0.96521, 0.61722), (7.47460, 6.39950, 5.30310)),
}

SOURCES = {
    "gold": "Johnson & Christy 1972",
    "silver": "Johnson & Christy 1972",
    "copper": "Johnson & Christy 1972",
    "aluminium": "Rakic 1995",
}

# Common spellings a user may type.
ALIASES = {"aluminum": "aluminium", "au": "gold", "ag": "silver", "cu": "copper", "al": "aluminium"}


def conductor(name):
    """(n, k) for a preset name; raises ValueError listing the valid names."""
    key = ALIASES.get(name.lower(), name.lower())
    if key not in CONDUCTORS:
        raise ValueError(f"unknown conductor preset {name!r}; choose one of {sorted(CONDUCTORS)}")
    return CONDUCTORS[key]
