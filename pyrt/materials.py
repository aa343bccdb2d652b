"""Materials of the darts format (device half: kernels/bsdf.cl and one file per BSDF).

Parameters, by ``"type"``:

- ``diffuse``: ``color`` (albedo, default 0.8).
- ``metal``: ``color`` (default 1), ``roughness`` in [0, 1] (darts' fuzz radius, default 0).
- ``dielectric``: ``ior`` (default 1.5), ``reflectance`` and ``transmittance`` tints (default 1).
- ``phong`` and ``blinn-phong``: ``color`` (default 1), ``exponent`` (default 20).
- ``emission``: ``color``, the emitted radiance of the front side (default 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import layout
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

    @property
    def is_emissive(self) -> bool:
        return self.type == layout.MAT_EMISSION and bool(np.any(self.color > 0))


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
    kind = TYPES[type_name]
    common = {"type", "name"}
    name = node.string("name", "")
    if kind == layout.MAT_DIFFUSE:
        node.check_keys(common | {"color"})
        return Material(kind, name, color=_nonnegative_color(node, "color", 0.8))
    if kind == layout.MAT_METAL:
        node.check_keys(common | {"color", "roughness"})
        roughness = node.number("roughness", 0.0)
        if not 0.0 <= roughness <= 1.0:
            node.child("roughness").fail("roughness must be in [0, 1]")
        return Material(kind, name, color=_nonnegative_color(node, "color", 1.0), roughness=roughness)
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
    node.check_keys(common | {"color", "emit"})
    key = "emit" if node.has("emit") else "color"
    return Material(kind, name, color=_nonnegative_color(node, key, 1.0))


def material_records(materials: list[Material]) -> np.ndarray:
    out = np.zeros(max(len(materials), 1), dtype=layout.MATERIAL)
    for i, m in enumerate(materials):
        r = out[i]
        r["type"] = m.type
        r["medium_inside"] = -1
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
