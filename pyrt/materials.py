"""Materials of the darts format (device half: kernels/bsdf.cl and one file per BSDF).

Parameters, by ``"type"``:

- ``diffuse``: ``color`` (albedo, default 0.8), ``roughness`` in [0, 1] (Blender's Diffuse BSDF
  roughness, which the exporter writes for every diffuse material; default 0): 0 is Lambert,
  above 0 Fujii's improved Oren-Nayar model with sigma = roughness, the model of Cycles'
  Oren-Nayar closure (kernels/diffuse.cl).
- ``metal``: ``color`` (default 1), ``roughness`` in [0, 1] (darts' fuzz radius, default 0).
- ``dielectric``: ``ior`` (default 1.5), ``reflectance`` and ``transmittance`` tints (default 1).
  The ``ior`` of every dielectric may be a texture (its gray at each hit).
- ``rough dielectric``: rough glass, microfacet reflection and refraction (Walter et al. 2007;
  kernels/rough_dielectric.cl) from either side (inside, the index ratio inverts): ``ior``
  (default 1.5), ``reflectance`` and ``transmittance`` tints (default 1; the exporter writes both
  as the Glass color), ``distribution`` and the roughness as for the rough conductor (below:
  ``roughness`` r with alpha = r^2, ``alpha``, or ``alpha u`` and ``alpha v``, ``anisotropy``;
  default alpha 0.1). Alphas both 0 make it the smooth ``dielectric``; ``ior`` 1 makes it the
  ``thin dielectric`` of index 1, which passes all light straight through (an index-matched
  interface neither reflects nor bends light, however rough).
- ``thin dielectric``: a thin slab of glass (the exporter's Glass with IOR exactly 1, darts'
  thin dielectric): ``ior`` (default 1.5), ``reflectance`` and ``transmittance`` tints. It reflects
  R' = R + T^2 R / (1 - R^2) = 2 R / (1 + R) of the light (R the Fresnel reflectance of one
  interface, T = 1 - R) into the mirror direction and lets the rest pass undeflected, both delta
  lobes (kernels/thin_dielectric.cl); it changes no medium, unless it names an ``interior
  medium``: then, like any surface, it is the boundary of that medium.
- ``phong`` and ``blinn-phong``: ``color`` (default 1), ``exponent`` (default 20).
- ``emission``: ``color``, the emitted radiance of the front side (default 1; a texture is
  evaluated at each point of the emitter, by rays that hit it and by light sampling).
- ``transparent``: a null boundary (index matched: no bending, no reflection) that only
  separates media; ``color`` tints what passes through (Blender's Transparent BSDF, default 1;
  a texture is evaluated where a path or a shadow ray passes).
  It is no scattering event: the volumetric integrator (kernels/volpath.cl) passes through it.
- ``mix``: ``a`` and ``b`` (materials: a name in the ``materials`` list or an object inline,
  nested to any depth up to MAX_NESTING), ``factor`` the weight of ``b`` (default 0.5): a number
  in [0, 1], a texture (pyrt/textures.py), or darts' ``{"type": "fresnel", "ior": n}`` (kept
  on an untextured fast path, factor_ior), the Fresnel reflectance of a dielectric
  of index n for the direction of view (Blender's Fresnel node: past the interface from the back
  side the ratio inverts). f = (1 - factor) f_a + factor f_b.
- ``add``: ``a`` and ``b``; f = f_a + f_b (Blender's Add Shader; energy is the user's to keep).
  A mix or add is resolved at each path vertex to one of its leaf materials, picked with the
  probability of its weight (an add picks each half the time and doubles it), which is unbiased
  for the mixture and needs nothing of the BSDFs but their own sampling (kernels/bsdf.cl
  resolve_material). An emission leaf emits its radiance times its weight (from the front
  side, as emission does) and scatters nothing: Blender's glowing Mix and Add; under a
  ``fresnel`` factor it is an error.
- ``two sided``: ``both sides``, the material to use on both sides (a name or an object); the
  Blender exporter wraps every opaque material in one. pyrt's opaque materials are two-sided
  already, so the wrapper is its material, and a named wrapper names its material.
- ``normal map`` and ``bump map``: wrap ``nested`` (a name or an object) and take over its
  ``name``; the shading normal of the BSDF frame becomes the map's (kernels/path.cl
  perturbed_normal; the geometric normal keeps deciding sides and offsets). Around a mix or add
  each leaf is copied with the map. ``normal map``: ``normals`` (a color or texture c, usually
  a raw image), ``strength`` s (default 1, >= 0): Blender's tangent-space Normal Map node, m =
  2 c - 1, n_map = normalize(m.x t + m.y b + m.z n) in the frame of the shading normal n, the
  tangent t (dP/du made orthogonal to n) and b = sign n x t (sign: the side of dP/dv), then
  n' = normalize(n + s (n_map - n)). ``bump map``: ``height`` (a texture; its luminance),
  ``strength`` s and ``distance`` d (numbers or textures, default 1), ``invert`` (negates d):
  Blender's Bump node, n' = normalize(s normalize(n - d g) + (1 - s) n), s clamped to >= 0,
  with g the height's surface gradient from central differences at +-2^-10 in the uvs along
  dP/du and dP/dv (pyrt has no ray differentials for Blender's screen-space ones):
  g = (h_u (dP/dv x n) + h_v (n x dP/du)) / (dP/du . (dP/dv x n)), exact for heights linear
  along the surface. Without uvs, the anisotropy code's fallback tangent (world x made
  orthogonal to n). A normal that would mirror the view below the geometric surface is bent
  as Cycles' ensure_valid_reflection does. A map that cannot change the normal (constant
  strength 0, constant color (0.5, 0.5, 1), constant height, distance 0) is the nested
  material itself. Other keys are errors.
- An entry of the ``materials`` list needs a ``name``, except the one the Blender exporter
  writes for a material with a volume and no surface, ``{"type": "transparent", "interior
  medium": "<name> volume"}``: it is named ``<name>``, as the mesh faces that use it say.
- Any material may name an ``interior medium`` (pyrt/media.py): the medium inside the closed
  surfaces that use it; the name, or a medium object inline as the exporter writes volumes.
- ``conductor`` (a smooth metal mirror) and ``rough conductor`` (GGX microfacets): ``color`` (a
  tint, default 1); the complex index of refraction as ``eta`` and ``k`` (colors, both or
  neither) or ``material``, a named metal (pyrt/metals.py: Cu, Au, Ag, Al, Cr, stainless, none);
  with neither, a perfect mirror (F = 1). Both take ``distribution`` and the roughness (a
  ``conductor`` without one is the smooth mirror), one of: ``roughness`` r (alpha = r^2,
  Blender), ``alpha`` (directly, Mitsuba and pbrt), or ``alpha u`` and
  ``alpha v`` (anisotropic, along the tangent dP/du and the bitangent). ``anisotropy`` a in [-1,
  1] with ``roughness`` (or ``alpha``) maps as Cycles' Glossy BSDF does: a clamped to [-0.99,
  0.99], then alpha_u = alpha (1 - a), alpha_v = alpha / (1 - a) for a >= 0 and alpha_u = alpha
  / (1 + a), alpha_v = alpha (1 + a) for a < 0. Default alpha 0.1 (Mitsuba's). A rough conductor
  whose alphas are both 0 is the smooth conductor; other alphas below 1e-4 act as 1e-4 in the
  kernels (kernels/microfacet.h).
- ``distribution`` of the rough conductor and the rough dielectric (kernels/microfacet.h):
  ``"ggx"`` (default), ``"beckmann"``, or ``"blinn"``, which the exporter writes for Blender's
  Ashikhmin-Shirley and which pyrt renders as Beckmann with the same alpha: Cycles turns that
  alpha into the Blinn-Phong exponent n = 2 / alpha^2 - 2, the correspondence with which Walter
  et al. 2007 make the Blinn-Phong normal distribution nearly coincide with Beckmann's (its
  shape differs by under a few percent where the lobe has its mass, for alpha up to about 0.5),
  so of the two distributions pyrt has, Beckmann is its closest; the Ashikhmin-Shirley BRDF's
  own normalization and Fresnel term are not reproduced.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from . import layout, metals
from .jsonpath import Node
from .textures import TextureTable

TYPES = {
    "diffuse": layout.MAT_DIFFUSE,
    "lambertian": layout.MAT_DIFFUSE,
    "metal": layout.MAT_METAL,
    "dielectric": layout.MAT_DIELECTRIC,
    "rough dielectric": layout.MAT_ROUGH_DIELECTRIC,
    "thin dielectric": layout.MAT_THIN_DIELECTRIC,
    "phong": layout.MAT_PHONG,
    "blinn-phong": layout.MAT_BLINN_PHONG,
    "emission": layout.MAT_EMISSION,
    "diffuse light": layout.MAT_EMISSION,
    "conductor": layout.MAT_CONDUCTOR,
    "rough conductor": layout.MAT_ROUGH_CONDUCTOR,
    "transparent": layout.MAT_TRANSPARENT,
    "mix": layout.MAT_MIX,
    "add": layout.MAT_ADD,
}
# Wrappers that become the material they wrap.
WRAPPERS = {"two sided"}
# Wrappers that perturb the shading normal of the material they wrap (kernels/path.cl).
PERTURBERS = {"normal map": layout.PERTURB_NORMAL_MAP, "bump map": layout.PERTURB_BUMP_MAP}
PERTURBER_KEYS = {
    layout.PERTURB_NORMAL_MAP: {"type", "name", "interior medium", "nested", "normals", "strength"},
    layout.PERTURB_BUMP_MAP: {
        "type",
        "name",
        "interior medium",
        "nested",
        "height",
        "strength",
        "distance",
        "invert",
    },
}
COMPOSITES = (layout.MAT_MIX, layout.MAT_ADD)
# How deep mixes and adds may nest (kernels/bsdf.cl walks them with a stack of this size).
MAX_NESTING = 8

# Feature flag compiled in when a material type occurs in the scene.
FLAGS = {
    layout.MAT_DIFFUSE: "HAS_MAT_DIFFUSE",
    layout.MAT_METAL: "HAS_MAT_METAL",
    layout.MAT_DIELECTRIC: "HAS_MAT_DIELECTRIC",
    layout.MAT_ROUGH_DIELECTRIC: "HAS_MAT_ROUGH_DIELECTRIC",
    layout.MAT_THIN_DIELECTRIC: "HAS_MAT_THIN_DIELECTRIC",
    layout.MAT_PHONG: "HAS_MAT_PHONG",
    layout.MAT_BLINN_PHONG: "HAS_MAT_BLINN_PHONG",
    layout.MAT_EMISSION: "HAS_MAT_EMISSION",
    layout.MAT_CONDUCTOR: "HAS_MAT_CONDUCTOR",
    layout.MAT_ROUGH_CONDUCTOR: "HAS_MAT_ROUGH_CONDUCTOR",
    layout.MAT_TRANSPARENT: "HAS_MAT_TRANSPARENT",
    layout.MAT_MIX: "HAS_MAT_COMPOSITE",
    layout.MAT_ADD: "HAS_MAT_COMPOSITE",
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
    distribution: int = layout.MICROFACET_GGX  # rough conductor and rough dielectric
    interior_medium: int = -1  # index into Scene.media (resolved by pyrt/scene.py)
    interior_node: Node | None = None  # the 'interior medium' value, while it is resolved
    children: tuple[int, int] = (-1, -1)  # mix and add: the indices of a and b
    factor: float = 0.5  # mix: the weight of b
    factor_ior: float = 0.0  # mix: > 0, the weight of b is the Fresnel reflectance of this IOR
    tangent_rotation: float = 0.0  # anisotropic microfacets: the tangent's turn, radians
    # root texture nodes of the textured fields (pyrt/textures.py), by layout.TEXTURED_*
    textures: list[int] = field(default_factory=lambda: [-1, -1, -1, -1])
    # a normal or bump map around the material (layout.PERTURB_*): its texture roots by
    # layout.PERTURB_SLOT_* and its constants (layout.MATERIAL perturb_params)
    perturb: int = layout.PERTURB_NONE
    perturb_textures: tuple[int, int, int] = (-1, -1, -1)
    perturb_params: np.ndarray = field(default_factory=lambda: np.zeros(8))

    @property
    def is_textured(self) -> bool:
        return any(t >= 0 for t in self.textures)

    @property
    def is_emissive(self) -> bool:
        emits = self.type == layout.MAT_EMISSION or self.type in COMPOSITES
        return emits and bool(np.any(self.color > 0))

    @property
    def emission_texture(self) -> int:
        """The root texture node of an emission material's color, else -1."""
        return self.textures[layout.TEXTURED_COLOR] if self.type == layout.MAT_EMISSION else -1

    @property
    def is_anisotropic(self) -> bool:
        """Needs a tangent frame (compiled in with HAS_ANISOTROPY)."""
        microfacet = (layout.MAT_ROUGH_CONDUCTOR, layout.MAT_ROUGH_DIELECTRIC)
        return self.type in microfacet and self.alpha_u != self.alpha_v


def _nonnegative_color(node: Node, key: str, default: float) -> np.ndarray:
    c = node.color(key, default)
    if np.any(c < 0):
        node.child(key).fail("color components must be >= 0")
    return c


def _textured_color(
    node: Node, key: str, default: float, textures: TextureTable, slots: list[int], slot: int
) -> np.ndarray:
    """A color that may be a texture: its root node goes to slots[slot]."""
    value = node.get(key)
    if value is None or not value.is_dict():
        return _nonnegative_color(node, key, default)
    color, slots[slot] = textures.color(node, key, default)
    return color


def _textured_roughness(
    node: Node, textures: TextureTable, slots: list[int], default: float = 0.0
) -> float | None:
    """``roughness`` as a number in [0, 1], or None where a texture gives it (slots)."""
    value = node.get("roughness")
    if value is not None and value.is_dict():
        roughness, slots[layout.TEXTURED_ROUGHNESS] = textures.number(node, "roughness", 0.0)
        if slots[layout.TEXTURED_ROUGHNESS] >= 0:
            return None
    else:
        roughness = node.number("roughness", default)
    if not 0.0 <= roughness <= 1.0:
        node.child("roughness").fail("roughness must be in [0, 1]")
    return roughness


def parse_material(node: Node, textures: TextureTable | None = None) -> Material:
    type_name = node.string("type")
    if type_name not in TYPES:
        node.child("type").fail(
            f"unknown material type '{type_name}' (supported: {', '.join(sorted(TYPES))})"
        )
    slots = [-1, -1, -1, -1]
    material = _parse_material(
        node, TYPES[type_name], textures if textures is not None else TextureTable(), slots
    )
    material.textures = slots
    material.interior_node = node.get("interior medium")
    return material


class MaterialTable:
    """The scene's materials in one list: the named ones of the ``materials`` list and the
    inline ones of surfaces and of mixes. A mix or add refers to its children by index, so they
    come before it; names may be used before the entry that defines them, and a cycle of names
    is an error. ``resolve_interior`` turns a material's ``interior medium`` into an index."""

    def __init__(
        self, resolve_interior: Callable[[Material], None], textures: TextureTable | None = None
    ) -> None:
        self.materials: list[Material] = []
        self.textures = textures if textures is not None else TextureTable()
        self.named: dict[str, int] = {}
        self._resolve_interior = resolve_interior
        self._declared: dict[str, Node] = {}
        self._resolving: list[str] = []

    def declare(self, items: Node) -> None:
        """Read the ``materials`` list: every entry named once; then resolve them in order."""
        if not items.is_list():
            items.fail("'materials' must be a list of materials")
        for item in items.items():
            name = item.string("name", "") if item.is_dict() else ""
            if not name:
                name = _exporter_volume_name(item)
            if not name:
                item.fail("a material in the 'materials' list needs a 'name'")
            if name in self._declared:
                item.child("name").fail(f"duplicate material name '{name}'")
            self._declared[name] = item
        for name, item in self._declared.items():
            self.by_name(name, item.get("name") or item)

    def by_name(self, name: str, where: Node) -> int:
        if name in self.named:
            return self.named[name]
        if name in self._resolving:
            loop = " -> ".join([*self._resolving[self._resolving.index(name) :], name])
            where.fail(f"materials refer to each other in a cycle: {loop}")
        if name not in self._declared:
            known = ", ".join(f"'{n}'" for n in self._declared) or "none"
            where.fail(f"unknown material '{name}' (known materials: {known})")
        self._resolving.append(name)
        index = self.add(self._declared[name])
        if not self.materials[index].name:
            self.materials[index].name = name  # a wrapper's, or one the exporter left out
        self._resolving.pop()
        self.named[name] = index
        return index

    def reference(self, node: Node, depth: int = 0) -> int:
        """A material given by name or inline; its index."""
        if node.is_str():
            return self.by_name(node.as_str(), node)
        if not node.is_dict():
            node.fail("expected a material: its name or an object")
        return self.add(node, depth)

    def add(self, node: Node, depth: int = 0) -> int:
        if depth > MAX_NESTING:
            node.fail(f"materials nest deeper than {MAX_NESTING} levels")
        type_name = node.string("type")
        if type_name in WRAPPERS:
            node.check_keys({"type", "name", "both sides", "interior medium"})
            index = self.reference(node.child("both sides"), depth + 1)
            if not node.has("interior medium"):
                return index
            # a medium on the wrapper: the wrapped material with it, as a material of its own
            inner = replace(self.materials[index], interior_node=node.get("interior medium"))
            return self._append(inner)
        if type_name in PERTURBERS:
            return self._perturbed(node, PERTURBERS[type_name], depth)
        material = parse_material(node, self.textures)
        if material.type in COMPOSITES:
            a, b = (self.reference(node.child(key), depth + 1) for key in ("a", "b"))
            material.children = (a, b)
            material.color = self._emitted(material, node)
        return self._append(material)

    def _perturbed(self, node: Node, kind: int, depth: int) -> int:
        """A ``normal map`` or ``bump map`` around its ``nested`` material: a copy of it (of each
        leaf, for a mix or add) that carries the map; the wrapper's name and interior medium
        are the copy's. A map that can change no normal (see parse_perturbation) is the nested
        material itself."""
        node.check_keys(PERTURBER_KEYS[kind])
        nested = node.child("nested")
        perturbation = parse_perturbation(node, kind, self.textures)
        index = self.reference(nested, depth + 1)
        if perturbation is None and not node.has("interior medium"):
            return index
        copy = (
            self._perturb(index, perturbation, nested)
            if perturbation is not None
            else replace(self.materials[index])
        )
        if node.has("interior medium"):
            copy = replace(copy, interior_node=node.get("interior medium"))
        copy.name = node.string("name", "")
        return self._append(copy)

    def _perturb(self, index: int, perturbation: Material, where: Node) -> Material:
        """Material ``index`` with the map of ``perturbation``, as a new record (its leaves'
        copies appended first, for a composite)."""
        m = self.materials[index]
        if m.type in COMPOSITES:
            a, b = (self._append(self._perturb(c, perturbation, where)) for c in m.children)
            return replace(m, children=(a, b))
        if m.perturb != layout.PERTURB_NONE:
            where.fail(
                "a normal or bump map around a material that has one already is not supported"
            )
        return replace(
            m,
            perturb=perturbation.perturb,
            perturb_textures=perturbation.perturb_textures,
            perturb_params=perturbation.perturb_params.copy(),
        )

    def _emitted(self, composite: Material, node: Node) -> np.ndarray:
        """The radiance a composite emits: its emission leaves' radiance times their weights
        (a path vertex that picks an emission leaf scatters nothing, so the rest is right)."""
        weights = (
            (1.0, 1.0)
            if composite.type == layout.MAT_ADD
            else (1 - composite.factor, composite.factor)
        )
        emitted = np.zeros(3)
        for key, index, weight in zip(("a", "b"), composite.children, weights, strict=True):
            child = self.materials[index]
            if child.type == layout.MAT_EMISSION or (
                child.type in COMPOSITES and child.is_emissive
            ):
                if composite.factor_ior > 0.0:
                    node.child(key).fail(
                        "emission under a fresnel mix factor is not supported (its weight "
                        "would depend on the view)"
                    )
                if composite.textures[layout.TEXTURED_FACTOR] >= 0:
                    node.child(key).fail(
                        "emission under a textured mix factor is not supported yet (its weight "
                        "would depend on the point)"
                    )
                if child.is_textured:
                    node.child(key).fail(
                        "a textured emission under a mix or add is not supported yet (its light "
                        "would be the mix's, of one radiance)"
                    )
                emitted = emitted + weight * child.color
        return emitted

    def _append(self, material: Material) -> int:
        self._resolve_interior(material)
        self.materials.append(material)
        return len(self.materials) - 1


def parse_perturbation(node: Node, kind: int, textures: TextureTable) -> Material | None:
    """The map of a ``normal map`` or ``bump map`` wrapper (its record fields on a Material),
    or None where it cannot change the normal: strength 0, the flat normal color (0.5, 0.5, 1),
    a constant height or distance 0 (all constants)."""
    params = np.zeros(8)
    slots = [-1, -1, -1]
    strength, slots[layout.PERTURB_SLOT_STRENGTH] = textures.number(node, "strength", 1.0)
    if slots[layout.PERTURB_SLOT_STRENGTH] < 0 and strength < 0.0:
        node.child("strength").fail("strength must be >= 0")
    params[3] = strength
    strength_zero = slots[layout.PERTURB_SLOT_STRENGTH] < 0 and strength == 0.0
    if kind == layout.PERTURB_NORMAL_MAP:
        normals = node.child("normals")
        if normals.is_dict():
            color, slots[layout.PERTURB_SLOT_MAP] = textures.color_of(normals)
        else:
            color = node.vector("normals")
        params[0:3] = color
        flat = slots[layout.PERTURB_SLOT_MAP] < 0 and bool(np.all(color == [0.5, 0.5, 1.0]))
        if strength_zero or flat:
            return None
    else:
        height = node.child("height")
        if height.is_dict():
            _, slots[layout.PERTURB_SLOT_MAP] = textures.number(node, "height", 0.0)
        else:
            height.as_float()
        distance, slots[layout.PERTURB_SLOT_DISTANCE] = textures.number(node, "distance", 1.0)
        params[4] = distance
        params[5] = -1.0 if node.boolean("invert", False) else 1.0
        constant_height = slots[layout.PERTURB_SLOT_MAP] < 0
        no_distance = slots[layout.PERTURB_SLOT_DISTANCE] < 0 and distance == 0.0
        if strength_zero or constant_height or no_distance:
            return None
    return Material(
        layout.MAT_DIFFUSE, perturb=kind, perturb_textures=tuple(slots), perturb_params=params
    )


def _exporter_volume_name(item: Node) -> str:
    """The Blender exporter writes a material that has a volume and no surface shader as
    ``{"type": "transparent", "interior medium": "<name> volume"}`` without its name, while
    the mesh's faces name it ``<name>``: the name the medium reference implies, or ""."""
    medium = item.get("interior medium") if item.is_dict() else None
    if medium is None or not medium.is_str():
        return ""
    reference = medium.as_str()
    return reference[: -len(" volume")] if reference.endswith(" volume") else ""


def _parse_composite(
    node: Node, kind: int, name: str, textures: TextureTable, slots: list[int]
) -> Material:
    common = {"type", "name", "interior medium", "a", "b"}
    if kind == layout.MAT_ADD:
        node.check_keys(common)
        return Material(kind, name)
    node.check_keys(common | {"factor"})
    factor = node.get("factor")
    if factor is None:
        return Material(kind, name, factor=0.5)
    if not factor.is_dict():
        value = factor.as_float()
        if not 0.0 <= value <= 1.0:
            factor.fail(f"a mix factor must be in [0, 1], got {value:g}")
        return Material(kind, name, factor=value)
    texture = factor.string("type")
    if texture not in ("constant", "fresnel"):  # any other texture: evaluated at the hit
        value, slots[layout.TEXTURED_FACTOR] = textures.number(node, "factor", 0.5)
        return Material(kind, name, factor=value)
    if texture == "constant":
        factor.check_keys({"type", "color", "value"})
        key = "value" if factor.has("value") else "color"
        value = float(np.mean(factor.color(key)))
        if not 0.0 <= value <= 1.0:
            factor.child(key).fail(f"a mix factor must be in [0, 1], got {value:g}")
        return Material(kind, name, factor=value)
    # fresnel: the fast path (factor_ior, kernels/mix.cl mix_weight_b), which needs no texture
    # code; the same reflectance as the fresnel texture node elsewhere
    factor.check_keys({"type", "ior"})
    ior = factor.number("ior", 1.5)
    if not ior > 0.0:
        factor.child("ior").fail("ior must be > 0")
    return Material(kind, name, factor=0.0, factor_ior=ior)


def _parse_material(node: Node, kind: int, textures: TextureTable, slots: list[int]) -> Material:
    common = {"type", "name", "interior medium"}
    name = node.string("name", "")
    if kind in COMPOSITES:
        return _parse_composite(node, kind, name, textures, slots)
    if kind in (layout.MAT_DIFFUSE, layout.MAT_METAL):
        node.check_keys(common | {"color", "roughness"})
        roughness = _textured_roughness(node, textures, slots)
        default = 0.8 if kind == layout.MAT_DIFFUSE else 1.0
        color = _textured_color(node, "color", default, textures, slots, layout.TEXTURED_COLOR)
        # a textured roughness: the placeholder 0.5 keeps Oren-Nayar and the fuzz compiled
        return Material(kind, name, color=color, roughness=0.5 if roughness is None else roughness)
    if kind in (layout.MAT_DIELECTRIC, layout.MAT_ROUGH_DIELECTRIC, layout.MAT_THIN_DIELECTRIC):
        tints = {
            "color": _textured_color(
                node, "reflectance", 1.0, textures, slots, layout.TEXTURED_COLOR
            ),
            "color2": _textured_color(
                node, "transmittance", 1.0, textures, slots, layout.TEXTURED_COLOR2
            ),
        }
    if kind == layout.MAT_DIELECTRIC:
        node.check_keys(common | {"ior", "reflectance", "transmittance"})
        return Material(kind, name, ior=_dielectric_ior(node, textures, slots), **tints)
    if kind in (layout.MAT_ROUGH_DIELECTRIC, layout.MAT_THIN_DIELECTRIC):
        return _parse_rough_or_thin_dielectric(node, kind, name, tints, textures, slots)
    if kind in (layout.MAT_PHONG, layout.MAT_BLINN_PHONG):
        node.check_keys(common | {"color", "exponent"})
        exponent = node.number("exponent", 20.0)
        if exponent < 0.0:
            node.child("exponent").fail("exponent must be >= 0")
        color = _textured_color(node, "color", 1.0, textures, slots, layout.TEXTURED_COLOR)
        return Material(kind, name, color=color, exponent=exponent)
    if kind in (layout.MAT_CONDUCTOR, layout.MAT_ROUGH_CONDUCTOR):
        return _parse_conductor(node, kind, name, textures, slots)
    if kind == layout.MAT_TRANSPARENT:
        node.check_keys(common | {"color"})
        color = _textured_color(node, "color", 1.0, textures, slots, layout.TEXTURED_COLOR)
        return Material(kind, name, color=color)
    node.check_keys(common | {"color", "emit"})
    key = "emit" if node.has("emit") else "color"
    color = _textured_color(node, key, 1.0, textures, slots, layout.TEXTURED_COLOR)
    return Material(kind, name, color=color)


CONDUCTOR_KEYS = {"type", "name", "color", "eta", "k", "material", "interior medium"}
ROUGHNESS_KEYS = {
    "distribution",
    "roughness",
    "alpha",
    "alpha u",
    "alpha v",
    "anisotropy",
    "rotation",
}
DEFAULT_ALPHA = 0.1


def _parse_conductor(
    node: Node, kind: int, name: str, textures: TextureTable, slots: list[int]
) -> Material:
    # Both names take the roughness keys (the exporter writes them with either); a
    # ``conductor`` without any is the smooth mirror.
    node.check_keys(CONDUCTOR_KEYS | ROUGHNESS_KEYS)
    tint = _textured_color(node, "color", 1.0, textures, slots, layout.TEXTURED_COLOR)
    eta, k = _conductor_ior(node)
    if kind == layout.MAT_CONDUCTOR and not any(
        node.has(key) for key in ROUGHNESS_KEYS - {"rotation"}
    ):
        return Material(kind, name, color=tint, eta=eta, k=k)
    kind = layout.MAT_ROUGH_CONDUCTOR
    distribution = _distribution(node)
    alpha_u, alpha_v = _microfacet_alphas(node, textures, slots)
    if alpha_u == 0.0 and alpha_v == 0.0:
        kind = layout.MAT_CONDUCTOR  # no roughness at all: the smooth mirror
    return Material(
        kind,
        name,
        color=tint,
        eta=eta,
        k=k,
        alpha_u=alpha_u,
        alpha_v=alpha_v,
        distribution=distribution,
        tangent_rotation=_tangent_rotation(node),
    )


def _tangent_rotation(node: Node) -> float:
    """Blender's Rotation of the anisotropy tangent, a fraction of a turn (0.25 = 90 degrees)
    counter-clockwise about the normal: radians."""
    return 2.0 * math.pi * (node.number("rotation", 0.0) % 1.0)


DIELECTRIC_KEYS = {"type", "name", "interior medium", "ior", "reflectance", "transmittance"}


def _parse_rough_or_thin_dielectric(
    node: Node,
    kind: int,
    name: str,
    tints: dict[str, np.ndarray],
    textures: TextureTable,
    slots: list[int],
) -> Material:
    rough = kind == layout.MAT_ROUGH_DIELECTRIC
    node.check_keys(DIELECTRIC_KEYS | (ROUGHNESS_KEYS if rough else set()))
    ior = _dielectric_ior(node, textures, slots)
    optics = {**tints, "ior": ior}
    if kind == layout.MAT_THIN_DIELECTRIC:
        return Material(kind, name, **optics)
    distribution = _distribution(node)
    alpha_u, alpha_v = _microfacet_alphas(node, textures, slots)
    if slots[layout.TEXTURED_ROUGHNESS] >= 0 and ior == 1.0:
        slots[layout.TEXTURED_ROUGHNESS] = -1  # index matched: no roughness matters
    if ior == 1.0:  # an index-matched interface: no reflection, no bending, however rough
        return Material(layout.MAT_THIN_DIELECTRIC, name, **optics)
    if alpha_u == 0.0 and alpha_v == 0.0:
        return Material(layout.MAT_DIELECTRIC, name, **optics)  # no roughness: smooth glass
    return Material(
        kind,
        name,
        alpha_u=alpha_u,
        alpha_v=alpha_v,
        distribution=distribution,
        tangent_rotation=_tangent_rotation(node),
        **optics,
    )


def _dielectric_ior(node: Node, textures: TextureTable, slots: list[int]) -> float:
    """``ior``: a number > 0, or a texture (slots[TEXTURED_IOR]; its gray at each hit, at least
    1e-5 as Cycles' glass clamps it). A textured ior returns the placeholder 1.5, which keeps
    the material what its type says (an ior of exactly 1 would make it a thin dielectric)."""
    value = node.get("ior")
    if value is not None and value.is_dict():
        ior, slots[layout.TEXTURED_IOR] = textures.number(node, "ior", 1.5)
        if slots[layout.TEXTURED_IOR] >= 0:
            return 1.5
    else:
        ior = node.number("ior", 1.5)
    if not ior > 0.0:
        node.child("ior").fail("ior must be > 0")
    return ior


# Microfacet distributions by name; "blinn" (the exporter's name for Blender's Ashikhmin-Shirley)
# is rendered as Beckmann with the same alpha (see the module docstring for why).
DISTRIBUTIONS = {
    "ggx": layout.MICROFACET_GGX,
    "beckmann": layout.MICROFACET_BECKMANN,
    "blinn": layout.MICROFACET_BECKMANN,
}


def _distribution(node: Node) -> int:
    name = node.string("distribution", "ggx")
    if name.lower() not in DISTRIBUTIONS:
        node.child("distribution").fail(
            f"unsupported distribution '{name}' (supported: {', '.join(sorted(DISTRIBUTIONS))})"
        )
    return DISTRIBUTIONS[name.lower()]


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


def _microfacet_alphas(
    node: Node, textures: TextureTable | None = None, slots: list[int] | None = None
) -> tuple[float, float]:
    """(alpha_u, alpha_v) from one of: alpha u + alpha v, roughness, alpha (+ anisotropy).
    A textured ``roughness`` r (slots) gives alpha = r^2 on both axes at each hit; here a
    placeholder alpha 0.25, which keeps the material rough."""
    given = node.get("roughness")
    folded: float | None = None  # a constant texture's roughness
    if given is not None and given.is_dict():
        for key in ("alpha", "alpha u", "alpha v", "anisotropy"):
            if node.has(key):
                node.child(key).fail(f"'{key}' with a textured 'roughness' is not supported yet")
        folded = _textured_roughness(
            node, textures if textures is not None else TextureTable(), slots or [-1] * 4
        )
        if folded is None:
            return 0.25, 0.25
        return folded * folded, folded * folded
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
        r["tangent_rotation"] = m.tangent_rotation
        r["distribution"] = m.distribution
        r["child"] = m.children
        r["factor"] = m.factor
        r["factor_ior"] = m.factor_ior
        r["texture"] = m.textures
        r["perturb"] = m.perturb
        r["perturb_texture"] = m.perturb_textures
        r["perturb_params"] = m.perturb_params
    return out
