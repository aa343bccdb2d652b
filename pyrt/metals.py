"""Named metals for ``conductor`` and ``rough conductor``: ``"material": "Au"`` instead of eta/k.

Each entry is the complex index of refraction eta + i k in linear sRGB (the R, G, B channels),
relative to vacuum/air.

- ``Cu``, ``Au`` and ``stainless``: the RGB values this project's seed used (listed in the shared
  scene-format notes; their source is not stated there). Cu and Au agree to 3-4 digits with
  the reduction below of the same metals' tabulated data.
- ``Ag``, ``Al``, ``Cr``: the spectral optical constants n(lambda), k(lambda) shipped with
  Mitsuba 3 (``mitsuba/data/ior/{Ag,Al,Cr}.{eta,k}.spd``, taken from the luxpop.com database,
  which compiles Palik's *Handbook of Optical Constants of Solids*), reduced to linear sRGB by
  Mitsuba 3.9.1's RGB mode: the value of
  ``mi.traverse(mi.load_dict({"type": "conductor", "material": NAME}))`` under ``scalar_rgb``.
  The same call gives Cu eta (0.201005, 0.92375, 1.10222), k (3.91326, 2.45305, 2.14209) and Au
  eta (0.143036, 0.375307, 1.44205), k (3.983, 2.38556, 1.60336), next to the seed's values.
- Note: the seed's "stainless" eta/k coincide (to 1e-4) with that reduction of aluminium
  (Al eta (1.6575, 0.880405, 0.521244), k (9.22381, 6.2695, 4.837)); the seed probably took
  them from an aluminium table. ``stainless`` keeps the seed's numbers, so its scenes render
  as before, and ``Al`` is listed separately.
- ``none``: eta 0, k 1, for which the Fresnel reflectance is exactly 1 at every angle (a
  perfect mirror; Mitsuba's ``"none"``). It is the default when a conductor gives no metal.
"""

from __future__ import annotations

import numpy as np

# name -> (eta, k), RGB
METALS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "Cu": ((0.200438, 0.924033, 1.10221), (3.91295, 2.45285, 2.14219)),
    "Au": ((0.143119, 0.374957, 1.44248), (3.98316, 2.38572, 1.60322)),
    "stainless": ((1.65746, 0.880369, 0.521229), (9.22387, 6.26952, 4.837)),
    "Ag": ((0.155276, 0.116728, 0.138388), (4.82835, 3.12222, 2.1469)),
    "Al": ((1.6575, 0.880405, 0.521244), (9.22381, 6.2695, 4.837)),
    "Cr": ((4.36967, 2.91651, 1.6549), (5.20655, 4.23131, 3.7547)),
    "none": ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)),
}

# Other spellings accepted for the same entries (looked up case-insensitively).
ALIASES: dict[str, str] = {
    "copper": "Cu",
    "gold": "Au",
    "silver": "Ag",
    "aluminium": "Al",
    "aluminum": "Al",
    "chromium": "Cr",
    "stainless steel": "stainless",
}


def lookup(name: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(eta, k) of a named metal, or None if the name is unknown."""
    folded = {key.lower(): key for key in METALS}
    key = folded.get(name.lower()) or ALIASES.get(name.lower())
    if key is None:
        return None
    eta, k = METALS[key]
    return np.array(eta, dtype=np.float64), np.array(k, dtype=np.float64)


def names() -> list[str]:
    return list(METALS)
