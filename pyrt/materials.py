"""Materials of the darts format (device half: kernels/bsdf.cl and one file per BSDF).

Parameters, by ``"type"``:

- ``diffuse``: ``color`` (albedo, default 0.8).
- ``metal``: ``color`` (default 1), ``roughness`` in [0, 1] (darts' fuzz radius, default 0).
- ``dielectric``: ``ior`` (default 1.5), ``reflectance`` and ``transmittance`` tints (default 1).
- ``phong`` and ``blinn-phong``: ``color`` (default 1), ``exponent`` (default 20).
- ``emission``: ``color``, the emitted radiance of the front side (default 1).
- ``transparent``: a null boundary (index matched: no bending, no reflection) that only
  separates media; ``color`` tints what passes through (Blender's Transparent BSDF, default 1).
  It is no scattering event: the volumetric integrator (kernels/volpath.cl) passes through it.
- Any material may name an ``interior medium`` (pyrt/media.py): the medium inside the closed
  surfaces that use it; the name, or a medium object inline as the exporter writes volumes.
- ``conductor`` (a smooth metal mirror) and ``rough conductor`` (GGX microfacets): ``color`` (a
  tint, default 1); the complex index of refraction as ``eta`` and ``k`` (colors, both or
  neither) or ``material``, a named metal (pyrt/metals.py: Cu, Au, Ag, Al, Cr, stainless, none);
  with neither, a perfect mirror (F = 1). Both take ``distribution`` (only ``"ggx"``) and the
  roughness (a ``conductor`` without one is the smooth mirror), one of: ``roughness`` r (GGX
  alpha = r^2, Blender), ``alpha`` (GGX alpha directly, Mitsuba and pbrt), or ``alpha u`` and
  ``alpha v`` (anisotropic, along the tangent dP/du and the bitangent). ``anisotropy`` a in [-1,
  1] with ``roughness`` (or ``alpha``) maps as Cycles' Glossy BSDF does: a clamped to [-0.99,
  0.99], then alpha_u = alpha (1 - a), alpha_v = alpha / (1 - a) for a >= 0 and alpha_u = alpha
  / (1 + a), alpha_v = alpha (1 + a) for a < 0. Default alpha 0.1 (Mitsuba's). A rough conductor
  whose alphas are both 0 is the smooth conductor; other alphas below 1e-4 act as 1e-4 in the
  kernels (kernels/conductor.cl).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import layout, metals
from .jsonpath import Node

TYPES = {
    "diffuse": layout.MAT_DIFFUSE,
    "lambertian": layout.MAT_DIFFUSE,
    "metal": layout.MAT_METAL,
    "dielectric": layout.MAT_DIELECTRIC,
    "phong": layout.MAT_PHONG,
    "blinn-phong": layout.MAT_BLINN_PHONG,
    "emission": layout.MAT_EMISSION,
    "diffuse light": layout.MAT_EMISSION,
    "conductor": layout.MAT_CONDUCTOR,
    "rough conductor": layout.MAT_ROUGH_CONDUCTOR,
    "transparent": layout.MAT_TRANSPARENT,
}

# Feature flag compiled in when a material type occurs in the scene.
FLAGS = {
    layout.MAT_DIFFUSE: "HAS_MAT_DIFFUSE",
    layout.MAT_METAL: "HAS_MAT_METAL",
    layout.MAT_DIELECTRIC: "HAS_MAT_DIELECTRIC",
    layout.MAT_PHONG: "HAS_MAT_PHONG",
    layout.MAT_BLINN_PHONG: "HAS_MAT_BLINN_PHONG",
    layout.MAT_EMISSION: "HAS_MAT_EMISSION",
    layout.MAT_CONDUCTOR: "HAS_MAT_CONDUCTOR",
    layout.MAT_ROUGH_CONDUCTOR: "HAS_MAT_ROUGH_CONDUCTOR",
    layout.MAT_TRANSPARENT: "HAS_MAT_TRANSPARENT",
}


@dataclass
class Material:
    type: int
    name: str = ""
    color: np.ndarray = field(default_factory=lambda: np.ones(3))
    color2: np.ndarray = field(default_factory=lambda: np.ones(3))
    exponent: float = 0.0
    ior: float = 1.5
    roughness: float = 0.0
    eta: np.ndarray = field(default_factory=lambda: np.ones(3))
    k: np.ndarray = field(default_factory=lambda: np.zeros(3))
    alpha_u: float = 0.0
    alpha_v: float = 0.0
    interior_medium: int = -1  # index into Scene.media (resolved by pyrt/scene.py)
    interior_node: Node | None = None  # the 'interior medium' value, while it is resolved

    @property
    def is_emissive(self) -> bool:
        return self.type == layout.MAT_EMISSION and bool(np.any(self.color > 0))

    @property
    def is_anisotropic(self) -> bool:
        """Needs a tangent frame (compiled in with HAS_ANISOTROPY)."""
        return self.type == layout.MAT_ROUGH_CONDUCTOR and self.alpha_u != self.alpha_v


def _nonnegative_color(node: Node, key: str, default: float) -> np.ndarray:
    c = node.color(key, default)
    if np.any(c < 0):
        node.child(key).fail("color components must be >= 0")
    return c


def parse_material(node: Node) -> Material:
    type_name = node.string("type")
    if type_name not in TYPES:
        node.child("type").fail(
            f"unknown material type '{type_name}' (supported: {', '.join(sorted(TYPES))})"
        )
    material = _parse_material(node, TYPES[type_name])
    material.interior_node = node.get("interior medium")
    return material


def _parse_material(node: Node, kind: int) -> Material:
    common = {"type", "name", "interior medium"}
    name = node.string("name", "")
    if kind == layout.MAT_DIFFUSE:
        node.check_keys(common | {"color"})
        return Material(kind, name, color=_nonnegative_color(node, "color", 0.8))
    if kind == layout.MAT_METAL:
        node.check_keys(common | {"color", "roughness"})
        roughness = node.number("roughness", 0.0)
        if not 0.0 <= roughness <= 1.0:
            node.child("roughness").fail("roughness must be in [0, 1]")
        return Material(
            kind, name, color=_nonnegative_color(node, "color", 1.0), roughness=roughness
        )
    if kind == layout.MAT_DIELECTRIC:
        node.check_keys(common | {"ior", "reflectance", "transmittance"})
        ior = node.number("ior", 1.5)
        if ior <= 0.0:
            node.child("ior").fail("ior must be > 0")
        return Material(
            kind,
            name,
            color=_nonnegative_color(node, "reflectance", 1.0),
            color2=_nonnegative_color(node, "transmittance", 1.0),
            ior=ior,
        )
    if kind in (layout.MAT_PHONG, layout.MAT_BLINN_PHONG):
        node.check_keys(common | {"color", "exponent"})
        exponent = node.number("exponent", 20.0)
        if exponent < 0.0:
            node.child("exponent").fail("exponent must be >= 0")
        return Material(kind, name, color=_nonnegative_color(node, "color", 1.0), exponent=exponent)
    if kind in (layout.MAT_CONDUCTOR, layout.MAT_ROUGH_CONDUCTOR):
        return _parse_conductor(node, kind, name)
    if kind == layout.MAT_TRANSPARENT:
        node.check_keys(common | {"color"})
        return Material(kind, name, color=_nonnegative_color(node, "color", 1.0))
    node.check_keys(common | {"color", "emit"})
    key = "emit" if node.has("emit") else "color"
    return Material(kind, name, color=_nonnegative_color(node, key, 1.0))


CONDUCTOR_KEYS = {"type", "name", "color", "eta", "k", "material", "interior medium"}
ROUGHNESS_KEYS = {"distribution", "roughness", "alpha", "alpha u", "alpha v", "anisotropy"}
DEFAULT_ALPHA = 0.1


def _parse_conductor(node: Node, kind: int, name: str) -> Material:
    # Both names take the roughness keys (the exporter writes them with either); a
    # ``conductor`` without any is the smooth mirror.
    node.check_keys(CONDUCTOR_KEYS | ROUGHNESS_KEYS)
    tint = _nonnegative_color(node, "color", 1.0)
    eta, k = _conductor_ior(node)
    if kind == layout.MAT_CONDUCTOR and not any(node.has(key) for key in ROUGHNESS_KEYS):
        return Material(kind, name, color=tint, eta=eta, k=k)
    kind = layout.MAT_ROUGH_CONDUCTOR
    distribution = node.string("distribution", "ggx")
    if distribution.lower() != "ggx":
        node.child("distribution").fail(
            f"unsupported distribution '{distribution}' (supported: ggx)"
        )
    alpha_u, alpha_v = _ggx_alphas(node)
    if alpha_u == 0.0 and alpha_v == 0.0:
        kind = layout.MAT_CONDUCTOR  # no roughness at all: the smooth mirror
    return Material(kind, name, color=tint, eta=eta, k=k, alpha_u=alpha_u, alpha_v=alpha_v)


def _conductor_ior(node: Node) -> tuple[np.ndarray, np.ndarray]:
    """(eta, k) from ``material`` or ``eta`` + ``k``; a perfect mirror when none is given."""
    given = [key for key in ("eta", "k") if node.has(key)]
    if node.has("material"):
        if given:
            node.child(given[0]).fail("give a named 'material' or 'eta' and 'k', not both")
        metal = node.child("material")
        found = metals.lookup(metal.as_str())
        if found is None:
            metal.fail(f"unknown metal '{metal.value}' (known: {', '.join(metals.names())})")
        return found
    if len(given) == 1:
        missing = "k" if given[0] == "eta" else "eta"
        node.child(given[0]).fail(f"'{given[0]}' needs '{missing}' too (a conductor's eta + i k)")
    if not given:
        return metals.lookup("none")  # type: ignore[return-value]
    return _nonnegative_color(node, "eta", 0.0), _nonnegative_color(node, "k", 0.0)


def _nonnegative(node: Node, key: str) -> float:
    value = node.number(key)
    if value < 0.0:
        node.child(key).fail(f"'{key}' must be >= 0")
    return value


def _ggx_alphas(node: Node) -> tuple[float, float]:
    """(alpha_u, alpha_v) from one of: alpha u + alpha v, roughness, alpha (+ anisotropy)."""
    uv_keys = [key for key in ("alpha u", "alpha v") if node.has(key)]
    if uv_keys:
        for key in ("roughness", "alpha", "anisotropy"):
            if node.has(key):
                node.child(key).fail(f"give '{key}' or 'alpha u' and 'alpha v', not both")
        if len(uv_keys) == 1:
            node.child(uv_keys[0]).fail("'alpha u' and 'alpha v' go together")
        return _nonnegative(node, "alpha u"), _nonnegative(node, "alpha v")
    if node.has("roughness") and node.has("alpha"):
        node.child("alpha").fail("give 'roughness' (alpha = roughness^2) or 'alpha', not both")
    if node.has("roughness"):
        roughness = node.number("roughness")
        if not 0.0 <= roughness <= 1.0:
            node.child("roughness").fail("roughness must be in [0, 1]")
        alpha = roughness * roughness
    elif node.has("alpha"):
        alpha = _nonnegative(node, "alpha")
    else:
        alpha = DEFAULT_ALPHA
    if not node.has("anisotropy"):
        return alpha, alpha
    anisotropy = node.number("anisotropy")
    if not -1.0 <= anisotropy <= 1.0:
        node.child("anisotropy").fail("anisotropy must be in [-1, 1]")
    a = min(max(anisotropy, -0.99), 0.99)  # Cycles' Glossy BSDF mapping
    if a >= 0.0:
        return alpha * (1.0 - a), alpha / (1.0 - a)
    return alpha / (1.0 + a), alpha * (1.0 + a)


def material_records(materials: list[Material]) -> np.ndarray:
    out = np.zeros(max(len(materials), 1), dtype=layout.MATERIAL)
    for i, m in enumerate(materials):
        r = out[i]
        r["type"] = m.type
        r["medium_inside"] = m.interior_medium
        r["color"] = m.color
        r["color2"] = m.color2
        r["exponent"] = m.exponent
        r["ior"] = m.ior
        r["roughness"] = m.roughness
        r["eta"] = m.eta
        r["k"] = m.k
        r["alpha_u"] = m.alpha_u
        r["alpha_v"] = m.alpha_v
    return out
