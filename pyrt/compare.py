"""Cross-checks against Mitsuba 3: export a loaded pyrt Scene as a Mitsuba scene dict, render it,
and compare images statistically.

Mitsuba is an optional dependency (the ``test`` and ``compare`` extras): it is imported inside
the functions only. The dict holds Mitsuba objects (transforms, in-memory meshes) of the variant
that is active when it is built; ``scalar_rgb`` is set if no variant is.

Use ``mitsuba_scene_dict(scene)`` for ``mi.load_dict``, ``render_mitsuba(scene, spp, seed)``
for one image, ``render_mitsuba_seeds(scene, spp, seeds)`` for K independent images of a scene
loaded once (``render_scene_dict_seeds`` for an edited dict), and
``compare_images(pyrt_result, mitsuba_images)`` for the region-mean test (bounds from both
estimators' variances) that tests/test_mitsuba_crosscheck.py and test_media_crosscheck.py use.

The mapping (anything without an exact Mitsuba equivalent raises a ValueError naming it):

- camera: ``perspective`` (``thinlens`` with an aperture), ``fov_axis`` "y", a ``box`` pixel
  filter as pyrt's. pyrt cameras look along local -z with x to the right, Mitsuba's along +z
  with x to the left, so ``to_world = pyrt_to_world @ diag(-1, 1, -1, 1)``.
- integrator: ``path`` with ``max_depth = max bounces + 1`` (Mitsuba counts path segments,
  pyrt scattering events) and ``rr_depth`` equal to pyrt's Russian roulette start depth.
  pyrt's ``volpath`` (every scene with media or transparent surfaces): Mitsuba's ``volpath``, or
  ``volpathmis`` with ``volpath="volpathmis"`` (spectral MIS: volpath follows one colour channel
  per path, unbiased but noisy in chromatic media), with the same ``max_depth`` (both count
  medium and non-null surface scattering, not null crossings); both start Russian roulette once
  ``depth > rr_depth`` (``path``: ``>=``), so ``rr_depth`` is one less for the same vertex.
- quad: ``rectangle`` (spans [-1, 1]^2, normal +z), or a two-triangle mesh for a sheared quad;
  disk: ``disk`` (an ellipse is brought to principal axes); sphere: ``sphere``; triangles and
  meshes: an in-memory ``mi.Mesh`` with vertex normals when pyrt has them.
- diffuse: ``twosided`` ``diffuse``; dielectric: ``dielectric`` (int_ior = ior, ext_ior = 1,
  reflectance/transmittance tints); darts metal with roughness 0: a two-sided perfect mirror
  (``conductor``, material "none") tinted by its color; emission: a black BSDF with a one-sided
  ``area`` emitter on the front side (the side of the normal, in both renderers).
- mix: ``blendbsdf`` (weight = pyrt's factor, the weight of b = bsdf_1); a fresnel factor, an
  ``add`` and emission in a mix are refused.
- textures (quads and spheres only; the Textures section below has the uv algebra): ``image``
  -> ``bitmap`` (the same file, ``raw: True`` where pyrt's is raw, filter ``nearest`` for
  closest and ``bilinear`` for linear, wrap ``repeat`` or ``clamp``; ``to_uv`` the affine map
  from Mitsuba's uv to pyrt's image coordinates, v flipped: Mitsuba's row 0 is the top);
  ``checker`` -> ``checkerboard`` where Cycles' 3D checker equals it (its third coordinate
  constant over the surface; to_uv halves the period, its parity picks color0); a textured mix
  factor -> the blendbsdf weight (gray textures only: the two renderers' luminance weights
  differ). Refused: other texture nodes, black (CLIP) extension, alpha, textures on disks,
  meshes or sheared quads, coordinates that are not affine in Mitsuba's uv there, textured
  roughness, normal and bump maps, a textured background.
- envmap background: ``envmap`` from an in-memory bitmap resampled to Mitsuba's rows (exact for
  bilinear lookups; closest is refused), to_world from pyrt's axes (_envmap_dict).
- background: ``constant``; point light: ``point`` (intensity power / (4 pi)) or, with a
  radius, a ``sphere`` with an ``area`` emitter of radiance power / (4 pi^2 r^2); spot light with
  blur 0 and radius 0: ``spot`` (cutoff_angle = beam_width = the cutoff); sun light with angle
  0: ``directional`` (irradiance E, same direction of travel).
- media: ``homogeneous`` with sigma_t = sigma_a + sigma_s (as an rgb at most 1 times ``scale``
  = its largest channel: Mitsuba reads rgb values as reflectances), albedo = sigma_s / sigma_t
  (0 where sigma_t is 0), phase ``hg`` with pyrt's g, ``isotropic`` for g = 0. pyrt's null part
  sigma_n (``real fraction`` < 1) changes how the kernels sample, not the image: dropped.
- transparent (a null, index-matched boundary): ``null``; with a tint (``color`` != 1, each
  channel at most 1) ``thindielectric`` with int_ior = ext_ior = 1, whose Fresnel reflectance is
  then 0 and whose transmission is a null event weighted by specular_transmittance = the tint,
  as is its next-event transmission. Only a lobe sample of exactly 0 (one in 2^23) picks its
  reflection, which specular_reflectance 0 makes black.
- medium boundaries: pyrt enters a material's interior medium across a closed surface against
  its outward normal and otherwise keeps the ray's medium, as Mitsuba does where a shape has no
  medium interface; so only the spheres and meshes whose material has an interior medium get
  ``interior`` (that medium) and ``exterior``: the interior medium of the innermost (smallest)
  larger such surface that contains a point on the shape (a sphere's point along +x, a mesh's
  first vertex; a point is inside a mesh where its winding number is not 0), else the camera's
  medium. (Not the sphere's centre: an outer sphere's centre may lie in an inner one.) This
  assumes that such surfaces are nested or apart: two spheres that cross, or a camera inside
  one, raise a ValueError (meshes are not checked for crossing). The camera's medium is the
  sensor's
  ``medium``. With a camera medium the far clip is moved out (a camera ray's free flight ends
  there in Mitsuba), and a background or a sun light is refused: Mitsuba's next-event rays to
  them cross a finite stretch (the scene's bounding sphere) of the world medium, while a path
  in an infinite medium never leaves it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from . import layout
from .geometry import Mesh, Shape
from .lights import PunctualLight
from .materials import Material
from .media import Medium
from .render import RenderResult
from .scene import Scene

# Russian roulette in kernels/path.cl starts after the scattering event at this depth
# (RR_START_DEPTH); Mitsuba's path integrator applies it once its depth counter, incremented
# after each scattering event, reaches rr_depth: the same vertex.
PYRT_RR_START_DEPTH = 3
NO_RUSSIAN_ROULETTE_DEPTH = 2**31 - 1
VOLPATH_INTEGRATORS = ("volpath", "volpathmis")
# With a camera medium the far clip (where Mitsuba ends camera rays) is this many scene extents
# away, so that a free flight is not cut short unless exp(-sigma_t x this x extent) matters.
MEDIUM_FAR_CLIP = 1e6

MATERIAL_NAMES = {
    layout.MAT_DIFFUSE: "diffuse",
    layout.MAT_METAL: "metal",
    layout.MAT_DIELECTRIC: "dielectric",
    layout.MAT_PHONG: "phong",
    layout.MAT_BLINN_PHONG: "blinn-phong",
    layout.MAT_EMISSION: "emission",
    layout.MAT_CONDUCTOR: "conductor",
    layout.MAT_ROUGH_CONDUCTOR: "rough conductor",
    layout.MAT_TRANSPARENT: "transparent",
    layout.MAT_ROUGH_DIELECTRIC: "rough dielectric",
    layout.MAT_THIN_DIELECTRIC: "thin dielectric",
    layout.MAT_MIX: "mix",
    layout.MAT_ADD: "add",
}


def _mitsuba():
    import mitsuba as mi

    if mi.variant() is None:
        mi.set_variant("scalar_rgb")
    return mi


def _rgb(value) -> dict:
    return {"type": "rgb", "value": [float(c) for c in np.broadcast_to(value, 3)]}


def _transform(mi, matrix: np.ndarray):
    return mi.ScalarTransform4f(np.asarray(matrix, dtype=np.float64))


def _material_label(material: Material, index: int) -> str:
    name = f" '{material.name}'" if material.name else ""
    return f"material {index}{name} ({MATERIAL_NAMES.get(material.type, material.type)})"


# ---------------------------------------------------------------------------------------------
# Materials


def _conductor_bsdf(material: Material) -> dict:
    """Mitsuba BSDF of a ``conductor`` / ``rough conductor`` material: ``conductor`` or
    ``roughconductor`` (distribution "ggx", visible-normal sampling) with the same eta, k and
    tint, and the alphas the kernels use (raised to GGX_MIN_ALPHA = 1e-4 in
    kernels/conductor.cl). Mitsuba's conductors reflect on the front side only and pyrt's on
    both, hence ``twosided``. Mitsuba aligns alpha_u with dP/du, as pyrt does."""
    min_alpha = 1e-4  # GGX_MIN_ALPHA of kernels/conductor.cl
    common = {
        "eta": _rgb(material.eta),
        "k": _rgb(material.k),
        "specular_reflectance": _rgb(material.color),
    }
    if material.type == layout.MAT_CONDUCTOR:
        return {"type": "twosided", "bsdf": {"type": "conductor", **common}}
    rough = {
        "type": "roughconductor",
        "distribution": "ggx",
        "sample_visible": True,
        "alpha_u": max(float(material.alpha_u), min_alpha),
        "alpha_v": max(float(material.alpha_v), min_alpha),
        **common,
    }
    return {"type": "twosided", "bsdf": rough}


def _transparent_bsdf(material: Material, index: int) -> dict:
    """A null boundary: Mitsuba's ``null``, or with a tint an index-matched ``thindielectric``
    (Fresnel 0 at eta 1: every sample is its null transmission, weighted by the tint)."""
    tint = np.broadcast_to(np.asarray(material.color, dtype=np.float64), 3)
    if np.all(tint == 1.0):
        return {"type": "null"}
    if np.any(tint > 1.0):
        raise ValueError(
            f"{_material_label(material, index)}: a tint above 1 (color "
            f"{', '.join(f'{c:g}' for c in tint)}) has no Mitsuba equivalent"
        )
    return {
        "type": "thindielectric",
        "int_ior": 1.0,
        "ext_ior": 1.0,
        "specular_reflectance": _rgb(0.0),
        "specular_transmittance": _rgb(tint),
    }


def _bsdf(
    material: Material,
    index: int,
    textures: _TextureExport | None = None,
    child: Callable[[int], dict] | None = None,
) -> dict:
    """The Mitsuba BSDF of a material. ``textures`` exports its textures on the surface it is
    on (None: a textured material is an error); ``child`` gives a mix's a and b."""
    kind = material.type
    label = _material_label(material, index)
    if material.perturb != layout.PERTURB_NONE:
        raise ValueError(f"{label}: a normal or bump map has no Mitsuba equivalent")
    if material.textures[layout.TEXTURED_ROUGHNESS] >= 0:
        raise ValueError(f"{label}: a textured roughness has no Mitsuba equivalent")
    if material.is_textured and textures is None:
        raise ValueError(f"{label}: textures are exported on quads and spheres only")

    def color(slot: int, value: np.ndarray) -> dict:
        root = material.textures[slot]
        return _rgb(value) if root < 0 else textures.color(root)

    if kind == layout.MAT_DIFFUSE:
        return {
            "type": "twosided",
            "bsdf": {
                "type": "diffuse",
                "reflectance": color(layout.TEXTURED_COLOR, material.color),
            },
        }
    if kind in (layout.MAT_DIELECTRIC, layout.MAT_ROUGH_DIELECTRIC, layout.MAT_THIN_DIELECTRIC):
        if material.textures[layout.TEXTURED_IOR] >= 0:
            raise ValueError(f"{label}: a textured ior has no Mitsuba equivalent")
    if kind == layout.MAT_DIELECTRIC:
        return {
            "type": "dielectric",
            "int_ior": float(material.ior),
            "ext_ior": 1.0,
            "specular_reflectance": color(layout.TEXTURED_COLOR, material.color),
            "specular_transmittance": color(layout.TEXTURED_COLOR2, material.color2),
        }
    if kind == layout.MAT_ROUGH_DIELECTRIC:
        beckmann = material.distribution == layout.MICROFACET_BECKMANN
        return {
            "type": "roughdielectric",
            "distribution": "beckmann" if beckmann else "ggx",
            "sample_visible": True,
            "alpha_u": float(material.alpha_u),
            "alpha_v": float(material.alpha_v),
            "int_ior": float(material.ior),
            "ext_ior": 1.0,
            "specular_reflectance": color(layout.TEXTURED_COLOR, material.color),
            "specular_transmittance": color(layout.TEXTURED_COLOR2, material.color2),
        }
    if kind == layout.MAT_METAL:
        if material.roughness != 0.0:
            raise ValueError(
                f"{label}: darts' fuzzy metal (roughness {material.roughness:g} > 0) has no "
                "Mitsuba equivalent"
            )
        # roughness 0 is a perfect mirror whose sample weight is the color
        mirror = {
            "type": "conductor",
            "material": "none",
            "specular_reflectance": color(layout.TEXTURED_COLOR, material.color),
        }
        return {"type": "twosided", "bsdf": mirror}
    if kind == layout.MAT_EMISSION:
        # pyrt's emitters absorb everything that hits them, on both sides
        return {"type": "diffuse", "reflectance": _rgb(0.0)}
    if kind in (layout.MAT_CONDUCTOR, layout.MAT_ROUGH_CONDUCTOR):
        out = _conductor_bsdf(material)
        out["bsdf"]["specular_reflectance"] = color(layout.TEXTURED_COLOR, material.color)
        return out
    if kind == layout.MAT_TRANSPARENT:
        if material.textures[layout.TEXTURED_COLOR] >= 0:  # a textured tint, as below
            return {
                "type": "thindielectric",
                "int_ior": 1.0,
                "ext_ior": 1.0,
                "specular_reflectance": _rgb(0.0),
                "specular_transmittance": color(layout.TEXTURED_COLOR, material.color),
            }
        return _transparent_bsdf(material, index)
    if kind == layout.MAT_MIX and child is not None:
        if material.factor_ior > 0.0:
            raise ValueError(f"{label}: a fresnel mix factor has no Mitsuba equivalent")
        root = material.textures[layout.TEXTURED_FACTOR]
        # pyrt's factor weighs b; blendbsdf's weight weighs bsdf_1
        weight = float(material.factor) if root < 0 else textures.color(root, gray=True)
        a, b = material.children
        return {"type": "blendbsdf", "weight": weight, "bsdf_0": child(a), "bsdf_1": child(b)}
    raise ValueError(f"{label} has no Mitsuba equivalent")


def _uses_textures(scene: Scene, index: int) -> bool:
    """Whether a material or a material it mixes is textured."""
    material = scene.materials[index]
    if material.is_textured:
        return True
    if material.type in (layout.MAT_MIX, layout.MAT_ADD):
        return any(_uses_textures(scene, k) for k in material.children)
    return False


def _area_emitter(material: Material, textures: _TextureExport | None = None) -> dict | None:
    """Mitsuba's area emitter of an emission material; a textured color needs ``textures``
    (the surface it is on)."""
    if material.type == layout.MAT_EMISSION and material.is_emissive:
        root = material.emission_texture
        if root < 0:
            return {"type": "area", "radiance": _rgb(material.color)}
        if textures is None:
            raise ValueError("a textured emission is exported on quads and spheres only")
        return {"type": "area", "radiance": textures.color(root)}
    return None


# ---------------------------------------------------------------------------------------------
# Textures
#
# Image and checker textures, and a textured mix factor, on quads (Mitsuba ``rectangle``) and
# spheres. Every texture coordinate pyrt evaluates on these shapes is an affine function of
# Mitsuba's uv there, which Mitsuba's ``to_uv`` (a 2D affine map) then reproduces exactly:
#
# - rectangle: uv = (local + 1) / 2 over its [-1, 1]^2, so the world point, pyrt's object and
#   generated coordinates, and pyrt's quad uv (its generated x, y) are affine in uv; the map is
#   fitted from three points.
# - sphere: exported (textured only) with to_world = pyrt's object transform, a rotation by pi
#   about local z; then Mitsuba's uv (phi / 2 pi, theta / pi of the local direction) is
#   (u, 1 - v) of darts' spherical uv that pyrt uses, (phi / 2 pi - 1/2 wrapped, 1 - theta / pi).
#   Other coordinates on a sphere are not affine in uv: refused.
# - Mitsuba's bitmap row 0 is the image's top at v = 0, pyrt's the bottom: v -> 1 - v.
# - Cycles' checker is 3D: the first color where a ^ b ^ c = 1, a, b, c the parities of
#   floor((s p + 1e-6) 0.999999); Mitsuba's ``checkerboard`` is color0 where the parities of
#   floor(2 uv') agree. So uv' = (s p + 1e-6) 0.999999 / 2 on x, y, and where the third
#   component is constant over the surface (a planar coordinate on a quad; uv anywhere) its
#   parity c picks which color is color0. Otherwise refused.

TEXTURE_NAMES = {
    layout.TEX_CONSTANT: "constant",
    layout.TEX_COORD: "coord",
    layout.TEX_MAPPING: "mapping",
    layout.TEX_CHECKER: "checker",
    layout.TEX_MARBLE: "marble",
    layout.TEX_IMAGE: "image",
    layout.TEX_FRESNEL: "fresnel",
    layout.TEX_FACING: "facing",
    layout.TEX_MIX: "mix",
    layout.TEX_CLAMP: "clamp",
    layout.TEX_NOISE: "noise",
    layout.TEX_GRADIENT: "gradient",
    layout.TEX_RAMP: "color ramp",
}
COORDINATE_NAMES = {
    layout.COORD_UV: "uv",
    layout.COORD_GENERATED: "generated",
    layout.COORD_OBJECT: "object",
    layout.COORD_WORLD: "world",
    layout.COORD_NORMAL: "normal",
}
# rotation by pi about z: Mitsuba's sphere uv u then equals darts' (pyrt's) spherical u
_TURN_Z = np.diag([-1.0, -1.0, 1.0, 1.0])


@dataclass
class _UvSurface:
    """A shape as Mitsuba parameterizes it: ``coords(kind)`` is the 3x3 matrix A with pyrt's
    coordinate vector = A (u, v, 1) in Mitsuba's uv, or None where it is not affine in uv."""

    label: str
    coords: Callable[[int], np.ndarray | None]


def _rectangle_surface(shape: Shape, frame: np.ndarray, label: str) -> _UvSurface:
    """pyrt's coordinates on a quad exported as a rectangle with to_world ``frame``."""
    to_object = np.linalg.inv(shape.transform)
    extent = 2.0 * np.asarray(shape.object_extent, dtype=np.float64)
    scale = np.divide(1.0, extent, out=np.zeros(3), where=extent > 0.0)

    def coordinate(kind: int, uv: tuple[float, float]) -> np.ndarray:
        world = frame @ np.array([2.0 * uv[0] - 1.0, 2.0 * uv[1] - 1.0, 0.0, 1.0])
        obj = to_object @ world
        generated = obj[:3] * scale + 0.5
        if kind == layout.COORD_UV:
            return np.array([generated[0], generated[1], 0.0])
        if kind == layout.COORD_GENERATED:
            return generated
        if kind == layout.COORD_OBJECT:
            return obj[:3]
        return world[:3]  # COORD_WORLD

    def coords(kind: int) -> np.ndarray | None:
        if kind == layout.COORD_NORMAL:
            return None
        p0, pu, pv = (coordinate(kind, uv) for uv in ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0)))
        return np.column_stack([pu - p0, pv - p0, p0])

    return _UvSurface(label, coords)


def _sphere_surface(label: str) -> _UvSurface:
    """pyrt's uv on a sphere exported with _sphere_to_world: (u_m, 1 - v_m, 0)."""
    uv = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, 0.0]])
    return _UvSurface(label, lambda kind: uv if kind == layout.COORD_UV else None)


def _sphere_to_world(shape: Shape) -> np.ndarray:
    """A textured sphere's Mitsuba to_world: pyrt's object transform (a similarity placing the
    sphere of radius object_extent), scaled to the unit sphere, turned by pi about z."""
    if shape.transform is None:  # a light's sphere: centred, unrotated
        m = np.eye(4)
        m[:3, 3] = shape.center
        return m @ np.diag([shape.radius] * 3 + [1.0]) @ _TURN_Z
    radius = float(shape.object_extent[0])
    return shape.transform @ np.diag([radius] * 3 + [1.0]) @ _TURN_Z


def _inputs(nodes: list, index: int, arity: int) -> list[int]:
    """The root nodes of a node's inputs, first input first (post order: each input's
    subgraph ends right before the next one starts)."""
    out, j = [], index - 1
    for _ in range(arity):
        out.append(j)
        j -= int(nodes[j]["size"])
    return out[::-1]


class _TextureExport:
    """Mitsuba texture dicts for pyrt's texture graphs on one surface."""

    def __init__(self, scene: Scene, surface: _UvSurface):
        self.scene, self.surface = scene, surface
        self.nodes = scene.textures.nodes
        self.files = {i: key for key, i in scene.textures.image_index.items()}

    def fail(self, what: str) -> None:
        raise ValueError(f"{self.surface.label}: {what} has no Mitsuba equivalent")

    def vector(self, index: int) -> np.ndarray:
        """The vector input at node ``index`` as A with vector = A (u, v, 1)."""
        record = self.nodes[index]
        kind = int(record["type"])
        if kind == layout.TEX_COORD:
            a = self.surface.coords(int(record["mode"]))
            if a is None:
                self.fail(
                    f"a texture in '{COORDINATE_NAMES[int(record['mode'])]}' coordinates (not "
                    "an affine function of Mitsuba's uv there)"
                )
            return a
        if kind == layout.TEX_MAPPING:
            if int(record["mode"]) & layout.TEX_MAPPING_NORMALIZE:
                self.fail("a 'normal' mapping (normalized)")
            m = np.asarray(record["params"], dtype=np.float64).reshape(3, 4)
            out = m[:, :3] @ self.vector(_inputs(self.nodes, index, 1)[0])
            out[:, 2] += m[:, 3]
            return out
        self.fail(f"a '{TEXTURE_NAMES.get(kind, kind)}' node as a texture vector")

    def color(self, index: int, gray: bool = False) -> dict:
        """The Mitsuba texture (or rgb) of the graph ending at node ``index``. ``gray``: it is
        read as a number (a mix factor), which pyrt takes as the luminance of a color and
        Mitsuba with other coefficients: only grays (equal channels) are exported."""
        record = self.nodes[index]
        kind = int(record["type"])
        if kind == layout.TEX_CONSTANT:
            value = np.asarray(record["params"][:3], dtype=np.float64)
            if gray and not np.all(value == value[0]):
                self.fail(
                    "a color read as a number (pyrt's luminance: 0.2126, 0.7152, 0.0722; "
                    "Mitsuba's 0.212671, 0.715160, 0.072169)"
                )
            return _rgb(value)
        if kind == layout.TEX_IMAGE:
            return self.image(index, record, gray)
        if kind == layout.TEX_CHECKER:
            vector, color1, color2 = _inputs(self.nodes, index, 3)
            return self.checker(vector, float(record["params"][0]), color1, color2, gray)
        self.fail(f"the '{TEXTURE_NAMES.get(kind, kind)}' texture node")

    def image(self, index: int, record: np.void, gray: bool) -> dict:
        mode = int(record["mode"])
        path, raw = self.files[int(record["image"])]
        texels = self.scene.textures.images[int(record["image"])]
        if mode & layout.TEX_IMAGE_ALPHA:
            self.fail(f"the alpha output of the image '{path}'")
        if mode & layout.TEX_IMAGE_BLACK:
            self.fail(f"the image '{path}' with extension 'black' (Blender's CLIP)")
        if np.any(texels[..., 3] != 1.0):
            self.fail(f"the image '{path}' with an alpha channel below 1 (its color)")
        if gray and not (
            np.array_equal(texels[..., 0], texels[..., 1])
            and np.array_equal(texels[..., 0], texels[..., 2])
        ):
            self.fail(
                f"the color image '{path}' read as a number (pyrt's luminance: 0.2126, "
                "0.7152, 0.0722; Mitsuba's 0.212671, 0.715160, 0.072169)"
            )
        a = self.vector(_inputs(self.nodes, index, 1)[0])
        # pyrt looks up (x, y) with y from the bottom row, Mitsuba (s, t) with t from the top
        to_uv = np.array([a[0], [-a[1, 0], -a[1, 1], 1.0 - a[1, 2]], [0.0, 0.0, 1.0]])
        out = {
            "type": "bitmap",
            "filename": path,
            "filter_type": "bilinear" if mode & layout.TEX_IMAGE_LINEAR else "nearest",
            "wrap_mode": "clamp" if mode & layout.TEX_IMAGE_CLAMP else "repeat",
            "to_uv": _mitsuba().ScalarTransform3f(to_uv),
        }
        if raw:
            out["raw"] = True
        return out

    def checker(self, vector: int, scale: float, color1: int, color2: int, gray: bool) -> dict:
        a = self.vector(vector)
        if a[2, 0] != 0.0 or a[2, 1] != 0.0:
            self.fail(
                "a checker whose third coordinate varies over the surface (Cycles' checker "
                "is 3D, Mitsuba's checkerboard 2D in uv)"
            )
        nudge = 0.999999  # Cycles' (p + 1e-6) 0.999999, halved: Mitsuba's period is 1/2
        q = (scale * a) * (0.5 * nudge)
        q[:, 2] += 1e-6 * 0.5 * nudge
        k = abs(math.floor((scale * a[2, 2] + 1e-6) * nudge)) & 1
        first, second = self.color(color1, gray), self.color(color2, gray)
        return {
            "type": "checkerboard",
            "color0": first if k else second,
            "color1": second if k else first,
            "to_uv": _mitsuba().ScalarTransform3f(np.array([q[0], q[1], [0.0, 0.0, 1.0]])),
        }


# ---------------------------------------------------------------------------------------------
# Media


# Mitsuba's envmap reads a local direction l at u = atan2(l.x, -l.z) / (2 pi) (mod 1) and
# v_top = acos(l.y) / pi, its columns centred at (i + 0.5) / W as pyrt's, but its rows at
# v_top = k / (H - 1) (pole to pole), where pyrt's (Blender's) are at (j + 0.5) / H. pyrt's map
# direction m = (l.z, l.x, l.y) gives the same (u, v), and a bitmap of 2H + 1 rows at
# v_top = k / (2H) holds every one of pyrt's knots (odd k) and the midpoints between them, so
# Mitsuba's bilinear lookup equals pyrt's exactly (pyrt/envmap.py).
_MITSUBA_ENVMAP_AXES = np.array(
    [[0.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


def _envmap_dict(mi, scene: Scene) -> dict:
    env = scene.envmap
    if not env.linear:
        raise ValueError("an envmap with closest interpolation has no exact Mitsuba equivalent")
    rgb = np.asarray(scene.textures.images[env.image], dtype=np.float64)[::-1, :, :3]  # top first
    h = rgb.shape[0]
    y = np.arange(2 * h + 1) / 2.0 - 0.5  # row k of Mitsuba's bitmap at pyrt's row coordinate
    below = np.floor(y).astype(int)
    lo, hi = np.clip(below, 0, h - 1), np.clip(below + 1, 0, h - 1)  # clamped at the poles
    t = (y - below)[:, None, None]
    rows = (1.0 - t) * rgb[lo] + t * rgb[hi]
    rows = rows * np.asarray(env.strength)[None, None, :]
    to_world = np.eye(4)
    to_world[:3, :3] = np.asarray(env.rotation).T  # scene d = R^T m
    return {
        "type": "envmap",
        "bitmap": mi.Bitmap(np.ascontiguousarray(rows, dtype=np.float32)),
        "to_world": _transform(mi, to_world @ _MITSUBA_ENVMAP_AXES),
    }


def _medium_dict(medium: Medium) -> dict:
    """Mitsuba's ``homogeneous`` medium with pyrt's real extinction and albedo (sigma_n, the null
    part, is dropped). Mitsuba reads an rgb as a reflectance (at most 1), so sigma_t is given as
    sigma_t / max(sigma_t) times ``scale`` = max(sigma_t)."""
    sigma_s = np.broadcast_to(np.asarray(medium.sigma_s, dtype=np.float64), 3)
    sigma_t = np.broadcast_to(np.asarray(medium.sigma_a, dtype=np.float64), 3) + sigma_s
    scale = float(sigma_t.max())
    albedo = np.divide(sigma_s, sigma_t, out=np.zeros(3), where=sigma_t > 0.0)
    g = float(medium.g)
    return {
        "type": "homogeneous",
        "sigma_t": _rgb(sigma_t / scale if scale > 0.0 else 0.0),
        "scale": scale if scale > 0.0 else 1.0,
        "albedo": _rgb(np.clip(albedo, 0.0, 1.0)),
        "phase": {"type": "isotropic"} if g == 0.0 else {"type": "hg", "g": g},
    }


@dataclass
class _Bounded:
    """A closed surface (sphere or mesh) whose material has an interior medium."""

    key: str  # its entry in the scene dict: "shape_<i>" or "mesh_<i>"
    label: str
    medium: int
    volume: float
    point: np.ndarray  # a point on the surface (not a sphere's centre: it may lie in a smaller one)
    contains: Callable[[np.ndarray], bool]


def _row_dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", u, v)


def _winding_number(positions: np.ndarray, indices: np.ndarray, p: np.ndarray) -> float:
    """The winding number of a closed triangle mesh around p: the triangles' signed solid
    angles (Van Oosterom and Strackee's formula) over 4 pi; +-1 inside, 0 outside."""
    a, b, c = (positions[indices[:, k]] - p for k in range(3))
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    det = _row_dot(a, np.cross(b, c))
    denom = la * lb * lc + _row_dot(a, b) * lc + _row_dot(b, c) * la + _row_dot(c, a) * lb
    return float(2.0 * np.arctan2(det, denom).sum() / (4.0 * math.pi))


def _bounded_surfaces(scene: Scene) -> list[_Bounded]:
    out = []
    for i, shape in enumerate(scene.shapes):
        medium = scene.materials[shape.material].interior_medium
        if medium < 0:
            continue
        if shape.type != layout.SHAPE_SPHERE:  # pyrt's loader refuses open surfaces
            raise ValueError(f"shape {i}: an interior medium needs a closed surface")
        c, r = shape.center, float(shape.radius)
        out.append(
            _Bounded(
                f"shape_{i}",
                f"sphere {i}",
                medium,
                4.0 / 3.0 * math.pi * r**3,
                c + np.array([r, 0.0, 0.0]),
                lambda p, c=c, r=r: bool(np.linalg.norm(p - c) < r),
            )
        )
    for i, mesh in enumerate(scene.meshes):
        medium = scene.materials[mesh.material].interior_medium
        if medium < 0:
            continue
        pos, idx = np.asarray(mesh.positions, np.float64), np.asarray(mesh.indices)
        corners = pos[idx]
        volume = _row_dot(corners[:, 0], np.cross(corners[:, 1], corners[:, 2]))
        out.append(
            _Bounded(
                f"mesh_{i}",
                f"mesh {i}",
                medium,
                abs(float(volume.sum())) / 6.0,
                pos[idx[0, 0]],
                lambda p, pos=pos, idx=idx: abs(_winding_number(pos, idx, p)) > 0.5,
            )
        )
    return out


def _exterior_media(scene: Scene) -> dict[str, int]:
    """For each closed surface with an interior medium (by scene dict key), the medium outside
    it: the interior medium of the smallest larger such surface that contains a point on it,
    else the camera's (world) medium; -1 is vacuum. Nested or apart surfaces only."""
    bounded = _bounded_surfaces(scene)
    spheres = [(b, scene.shapes[int(b.key[6:])]) for b in bounded if b.key.startswith("shape_")]
    for n, (b1, s1) in enumerate(spheres):
        for b2, s2 in spheres[n + 1 :]:
            d = float(np.linalg.norm(s1.center - s2.center))
            if abs(s1.radius - s2.radius) < d < s1.radius + s2.radius:
                raise ValueError(
                    f"{b1.label} and {b2.label} bound media and cross each other: the medium "
                    "between them is not defined by nesting, which the export needs"
                )
    eye = scene.camera.to_world[:3, 3]
    for b in bounded:
        if b.contains(eye):
            raise ValueError(
                f"the camera is inside {b.label}, which bounds a medium: pyrt's camera medium is "
                "the world medium (outside every closed surface)"
            )
    out = {}
    for b in bounded:
        around = [o for o in bounded if o.volume > b.volume and o.contains(b.point)]
        inner = min(around, key=lambda o: o.volume, default=None)
        out[b.key] = inner.medium if inner is not None else scene.camera.medium
    return out


# ---------------------------------------------------------------------------------------------
# Shapes


def _right_handed_frame(
    a: np.ndarray, b: np.ndarray, normal: np.ndarray, center: np.ndarray
) -> np.ndarray:
    """Columns a, b, unit normal, center; b is negated if needed so that a x b points along the
    normal (the rectangle and the disk are symmetric under b -> -b)."""
    n = normal / np.linalg.norm(normal)
    if np.dot(np.cross(a, b), n) < 0.0:
        b = -b
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = a, b, n, center
    return m


def _planar_mesh(shape: Shape) -> Mesh:
    """A parallelogram quad as two triangles wound so that their normal is the quad's."""
    c, u, v = shape.center, shape.axis_u, shape.axis_v
    corners = np.array(
        [c - 0.5 * u - 0.5 * v, c + 0.5 * u - 0.5 * v, c + 0.5 * u + 0.5 * v, c - 0.5 * u + 0.5 * v]
    )
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    if np.dot(np.cross(u, v), shape.normal) < 0.0:
        faces = faces[:, ::-1]
    return Mesh(corners, faces, shape.material)


def _is_sheared_quad(shape: Shape) -> bool:
    """Mitsuba's rectangle refuses a shear: such a quad is exported as a mesh."""
    if shape.type != layout.SHAPE_QUAD:
        return False
    u, v = shape.axis_u, shape.axis_v
    return abs(np.dot(u, v)) > 1e-6 * np.linalg.norm(u) * np.linalg.norm(v)


def _shape_dict(mi, shape: Shape) -> dict:
    """An analytic shape that is not a sheared quad, without its BSDF."""
    if shape.type == layout.SHAPE_SPHERE:
        return {
            "type": "sphere",
            "center": [float(x) for x in shape.center],
            "radius": float(shape.radius),
        }
    u, v = shape.axis_u, shape.axis_v
    if shape.type == layout.SHAPE_QUAD:
        frame = _right_handed_frame(0.5 * u, 0.5 * v, shape.normal, shape.center)
        return {"type": "rectangle", "to_world": _transform(mi, frame)}
    # c + cos(t) u + sin(t) v is the same ellipse as c + cos(s) s0 e0 + sin(s) s1 e1 with the
    # singular values s and left singular vectors e of [u v]: principal axes, no shear.
    left, singular, _ = np.linalg.svd(np.column_stack([u, v]), full_matrices=False)
    frame = _right_handed_frame(
        left[:, 0] * singular[0], left[:, 1] * singular[1], shape.normal, shape.center
    )
    return {"type": "disk", "to_world": _transform(mi, frame)}


def _mitsuba_mesh(
    mi,
    mesh: Mesh,
    name: str,
    bsdf: dict | None = None,
    emitter: dict | None = None,
    media: dict | None = None,
):
    """An in-memory Mitsuba mesh; ``media`` holds its ``interior`` / ``exterior`` Mitsuba media
    (objects: a mesh takes them at construction)."""
    props = mi.Properties()
    if bsdf is not None:
        props["bsdf"] = mi.load_dict(bsdf)
    if emitter is not None:
        props["emitter"] = mi.load_dict(emitter)
    for key, medium in (media or {}).items():
        props[key] = medium
    has_normals = mesh.normals is not None
    out = mi.Mesh(
        name, len(mesh.positions), len(mesh.indices), props, has_vertex_normals=has_normals
    )
    params = mi.traverse(out)
    float_array, index_array = type(params["vertex_positions"]), type(params["faces"])
    params["vertex_positions"] = float_array(np.asarray(mesh.positions, np.float32).ravel())
    params["faces"] = index_array(np.asarray(mesh.indices, np.uint32).ravel())
    if has_normals:
        normals = np.asarray(mesh.normals, np.float64)
        lengths = np.linalg.norm(normals, axis=1, keepdims=True)
        normals = normals / np.where(lengths > 0.0, lengths, 1.0)
        params["vertex_normals"] = float_array(normals.astype(np.float32).ravel())
    params.update()
    return out


# ---------------------------------------------------------------------------------------------
# Lights


def _light_dicts(mi, light: PunctualLight, index: int) -> dict:
    label = f"light {index}"
    if light.type == layout.LIGHT_POINT:
        if light.radius > 0.0:
            return {
                "type": "sphere",
                "center": [float(x) for x in light.position],
                "radius": float(light.radius),
                "bsdf": {"type": "diffuse", "reflectance": _rgb(0.0)},
                "emitter": {"type": "area", "radiance": _rgb(light.sphere_radiance)},
            }
        return {
            "type": "point",
            "position": [float(x) for x in light.position],
            "intensity": _rgb(light.power / (4.0 * math.pi)),
        }
    if light.type == layout.LIGHT_SPOT:
        if light.radius > 0.0:
            raise ValueError(f"{label}: a spot light with a radius has no Mitsuba equivalent")
        if light.blur > 0.0:
            raise ValueError(
                f"{label}: a spot light with cutoff blur {light.blur:g} > 0 (Blender's smoothstep "
                "falloff) has no Mitsuba equivalent"
            )
        cutoff = math.degrees(math.acos(max(-1.0, min(1.0, light.cos_cutoff))))
        return {
            "type": "spot",
            "to_world": _transform(mi, _frame_along(light.position, light.direction)),
            "cutoff_angle": cutoff,
            "beam_width": cutoff,
            "intensity": _rgb(light.power / (4.0 * math.pi)),
        }
    if light.type == layout.LIGHT_SUN:
        if light.angle_degrees > 0.0:
            raise ValueError(
                f"{label}: a sun light with angle {light.angle_degrees:g} > 0 has no Mitsuba "
                "equivalent"
            )
        return {
            "type": "directional",
            "direction": [float(x) for x in light.direction],
            "irradiance": _rgb(light.power),
        }
    raise ValueError(f"{label}: light type {light.type} has no Mitsuba equivalent")


def _frame_along(origin: np.ndarray, z: np.ndarray) -> np.ndarray:
    """A rotation whose local +z is ``z`` (Mitsuba's spot axis), placed at ``origin``."""
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, np.cross(z, x), z, origin
    return m


# ---------------------------------------------------------------------------------------------
# Camera and scene


def _scene_extent(scene: Scene, eye: np.ndarray) -> float:
    """Distance from the eye to the farthest corner of the scene's bounds (1 if empty)."""
    corners = []
    for s in scene.shapes:
        corners.extend(s.bounds())
    for m in scene.meshes:
        corners.extend([m.positions.min(axis=0), m.positions.max(axis=0)])
    for light in scene.lights:
        if light.type == layout.LIGHT_POINT and light.radius > 0.0:
            corners.extend([light.position - light.radius, light.position + light.radius])
    if not corners:
        return 1.0
    lo, hi = np.min(corners, axis=0), np.max(corners, axis=0)
    box = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    return max(float(np.linalg.norm(box - eye, axis=1).max()), 1e-6)


def _sensor_dict(mi, scene: Scene, spp: int, seed: int, medium=None) -> dict:
    """The sensor; ``medium`` is the Mitsuba medium around the camera (None: vacuum)."""
    cam = scene.camera
    # pyrt normalizes the frame's axes (Camera.record); do the same before flipping x and z
    axes = [cam.to_world[:3, i] / np.linalg.norm(cam.to_world[:3, i]) for i in range(3)]
    to_world = np.eye(4)
    to_world[:3, 0], to_world[:3, 1], to_world[:3, 2] = -axes[0], axes[1], -axes[2]
    to_world[:3, 3] = cam.to_world[:3, 3]
    extent = _scene_extent(scene, to_world[:3, 3])
    sensor = {
        "type": "perspective",
        "fov_axis": "y",
        "fov": float(cam.vertical_fov),
        "to_world": _transform(mi, to_world),
        "near_clip": 1e-5 * extent,
        "far_clip": (10.0 if medium is None else MEDIUM_FAR_CLIP) * extent,
        "film": {
            "type": "hdrfilm",
            "width": int(cam.width),
            "height": int(cam.height),
            "rfilter": {"type": "box"},
            "pixel_format": "rgb",
            "component_format": "float32",
        },
        "sampler": {"type": "independent", "sample_count": int(spp), "seed": int(seed)},
    }
    if cam.aperture_radius > 0.0:
        if cam.aperture_blades >= 3:
            raise ValueError(
                "camera: a polygonal aperture (aperture blades) has no Mitsuba equivalent"
            )
        if cam.aperture_ratio != 1.0:
            raise ValueError("camera: an aperture ratio other than 1 has no Mitsuba equivalent")
        sensor["type"] = "thinlens"
        sensor["aperture_radius"] = float(cam.aperture_radius)
        sensor["focus_distance"] = float(cam.focus_distance)
    if medium is not None:
        sensor["medium"] = medium
    return sensor


def _integrator_dict(scene: Scene, volpath: str) -> dict:
    integ = scene.integrator
    if integ.kind != "volpath":
        rr_depth = PYRT_RR_START_DEPTH
        kind = "path"
    else:
        if volpath not in VOLPATH_INTEGRATORS:
            raise ValueError(
                f"volpath must be one of {', '.join(VOLPATH_INTEGRATORS)} (got '{volpath}')"
            )
        rr_depth = PYRT_RR_START_DEPTH - 1  # Mitsuba's volpath tests depth > rr_depth
        kind = volpath
    return {
        "type": kind,
        "max_depth": int(integ.max_bounces) + 1,
        "rr_depth": rr_depth if integ.russian_roulette else NO_RUSSIAN_ROULETTE_DEPTH,
    }


def _check_world_medium(scene: Scene) -> None:
    """Emitters at infinity seen through a world medium have no exact Mitsuba equivalent."""
    if scene.camera.medium < 0:
        return
    name = scene.media[scene.camera.medium].name
    if np.any(np.asarray(scene.background) > 0.0) or scene.envmap is not None:
        raise ValueError(
            f"a background with a camera (world) medium '{name}': Mitsuba's volpath attenuates "
            "its next-event rays over the scene's bounding sphere only, while paths in an "
            "infinite medium never leave it; no exact Mitsuba equivalent"
        )
    for i, light in enumerate(scene.lights):
        if light.type == layout.LIGHT_SUN:
            raise ValueError(
                f"light {i}: a sun light with a camera (world) medium '{name}': Mitsuba's "
                "volpath attenuates its next-event rays over the scene's bounding sphere only; "
                "no exact Mitsuba equivalent"
            )


def mitsuba_scene_dict(
    scene: Scene, spp: int | None = None, seed: int = 0, volpath: str = "volpath"
) -> dict:
    """A Mitsuba 3 scene dict (for ``mi.load_dict``) equivalent to a loaded pyrt scene.

    ``spp`` defaults to the scene's sampler count. ``volpath`` is the Mitsuba integrator for
    pyrt's volumetric path tracer: ``volpath`` or ``volpathmis``. Raises ValueError for
    anything without an exact Mitsuba equivalent (phong, blinn-phong, fuzzy metal, spot blur,
    sun angle, crossing medium boundaries, ...).
    """
    mi = _mitsuba()
    _check_world_medium(scene)
    exteriors = _exterior_media(scene)
    media = [None] * len(scene.media)

    def medium_of(index: int):
        """One Mitsuba medium object per pyrt medium, shared by every reference to it."""
        if index < 0:
            return None
        if media[index] is None:
            media[index] = mi.load_dict(_medium_dict(scene.media[index]))
        return media[index]

    def interface(key: str, material: Material) -> dict:
        if key not in exteriors:  # no interior medium: the shape keeps the ray's medium
            return {}
        out = {"interior": medium_of(material.interior_medium)}
        exterior = medium_of(exteriors[key])
        if exterior is not None:
            out["exterior"] = exterior
        return out

    out: dict = {
        "type": "scene",
        "integrator": _integrator_dict(scene, volpath),
        "sensor": _sensor_dict(
            mi,
            scene,
            scene.samples if spp is None else spp,
            seed,
            medium_of(scene.camera.medium),
        ),
    }
    if np.any(np.asarray(scene.background) > 0.0):
        out["background"] = {"type": "constant", "radiance": _rgb(scene.background)}

    if scene.background_texture >= 0:
        raise ValueError("a textured background has no Mitsuba equivalent")
    if scene.envmap is not None:
        out["background"] = _envmap_dict(mi, scene)
    bsdfs = [None] * len(scene.materials)

    def bsdf_of(index: int, textures: _TextureExport | None = None) -> dict:
        """A material's BSDF; a textured one (``_uses_textures``) per surface, ``textures``."""
        if textures is None and bsdfs[index] is not None:
            return bsdfs[index]

        def child(k: int) -> dict:
            if scene.materials[k].is_emissive and scene.materials[k].type in (
                layout.MAT_EMISSION,
                layout.MAT_MIX,
            ):
                raise ValueError(
                    f"{_material_label(scene.materials[k], k)}: emission in a mix has no "
                    "Mitsuba equivalent"
                )
            return bsdf_of(k, textures if _uses_textures(scene, k) else None)

        out = _bsdf(scene.materials[index], index, textures, child)
        if textures is None:
            bsdfs[index] = out
        return out

    for i, shape in enumerate(scene.shapes):
        material = scene.materials[shape.material]
        if _uses_textures(scene, shape.material) and not _is_sheared_quad(shape):
            # Mitsuba's uv on the shape decides the textures' to_uv: a BSDF per shape
            label = f"shape {i} ({_material_label(material, shape.material)})"
            if shape.type == layout.SHAPE_SPHERE:
                entry = {"type": "sphere", "to_world": _transform(mi, _sphere_to_world(shape))}
                surface = _sphere_surface(label)
            elif shape.type == layout.SHAPE_QUAD:
                entry = _shape_dict(mi, shape)
                frame = np.asarray(entry["to_world"].matrix, dtype=np.float64)
                surface = _rectangle_surface(shape, frame, label)
            else:
                raise ValueError(f"{label}: textures on a disk have no Mitsuba equivalent")
            export = _TextureExport(scene, surface)
            entry["bsdf"] = bsdf_of(shape.material, export)
            emitter = _area_emitter(material, export)
            if emitter is not None:
                entry["emitter"] = emitter
            entry.update(interface(f"shape_{i}", material))
            out[f"shape_{i}"] = entry
            continue
        if _is_sheared_quad(shape):  # an in-memory mesh takes its BSDF and emitter up front
            entry = _mitsuba_mesh(
                mi,
                _planar_mesh(shape),
                f"shape_{i}",
                bsdf_of(shape.material),
                _area_emitter(material),
            )
        else:
            entry = _shape_dict(mi, shape)
            entry["bsdf"] = bsdf_of(shape.material)
            emitter = _area_emitter(material)
            if emitter is not None:
                entry["emitter"] = emitter
            entry.update(interface(f"shape_{i}", material))
        out[f"shape_{i}"] = entry
    for i, mesh in enumerate(scene.meshes):
        material = scene.materials[mesh.material]
        out[f"mesh_{i}"] = _mitsuba_mesh(
            mi,
            mesh,
            f"mesh_{i}",
            bsdf_of(mesh.material),
            _area_emitter(material),
            interface(f"mesh_{i}", material),
        )
    for i, light in enumerate(scene.lights):
        out[f"light_{i}"] = _light_dicts(mi, light, i)
    return out


# ---------------------------------------------------------------------------------------------
# Rendering


def render_mitsuba_seeds(
    scene: Scene,
    spp: int,
    seeds: list[int] | range,
    variant: str = "scalar_rgb",
    volpath: str = "volpath",
) -> np.ndarray:
    """Independent Mitsuba renders, one per seed, of the scene loaded once: (K, H, W, 3) float32.
    ``volpath`` as for mitsuba_scene_dict."""
    import mitsuba as mi

    mi.set_variant(variant)
    return render_scene_dict_seeds(mitsuba_scene_dict(scene, spp, 0, volpath), spp, seeds)


def render_scene_dict_seeds(scene_dict: dict, spp: int, seeds: list[int] | range) -> np.ndarray:
    """Independent renders of a Mitsuba scene dict (built in the active variant, for example
    an edited mitsuba_scene_dict), one per seed: (K, H, W, 3) float32."""
    import mitsuba as mi

    loaded = mi.load_dict(scene_dict)
    images = [
        np.asarray(mi.render(loaded, spp=int(spp), seed=int(s)), dtype=np.float32)[..., :3]
        for s in seeds
    ]
    return np.stack(images)


def render_mitsuba(
    scene: Scene,
    spp: int,
    seed: int = 0,
    variant: str = "scalar_rgb",
    volpath: str = "volpath",
) -> np.ndarray:
    """Render the scene with Mitsuba 3: the (H, W, 3) float32 mean radiance."""
    return render_mitsuba_seeds(scene, spp, [seed], variant, volpath)[0]


# ---------------------------------------------------------------------------------------------
# Statistical comparison


@dataclass
class Comparison:
    """Region means of pyrt and Mitsuba and their z-scores (difference / standard error)."""

    pyrt_means: np.ndarray  # (blocks_y, blocks_x, 3), then the whole image as (3,)
    mitsuba_means: np.ndarray
    z: np.ndarray  # same shape as the means
    image_z: np.ndarray  # (3,) for the whole-image means
    image_means: tuple[np.ndarray, np.ndarray]
    image_sigma: np.ndarray  # (3,) standard error of the whole-image difference
    threshold: float

    @property
    def max_z(self) -> float:
        return float(max(np.abs(self.z).max(), np.abs(self.image_z).max()))

    @property
    def ok(self) -> bool:
        return self.max_z <= self.threshold

    def report(self) -> str:
        by, bx, c = np.unravel_index(int(np.argmax(np.abs(self.z))), self.z.shape)
        return (
            f"max |z| {self.max_z:.2f} (threshold {self.threshold:.2f}); worst block ({by}, {bx}) "
            f"channel {c}: pyrt {self.pyrt_means[by, bx, c]:.5f} vs Mitsuba "
            f"{self.mitsuba_means[by, bx, c]:.5f} (z {self.z[by, bx, c]:.2f}); whole image pyrt "
            f"{np.round(self.image_means[0], 5)} vs Mitsuba {np.round(self.image_means[1], 5)} "
            f"(z {np.round(self.image_z, 2)})"
        )


def _block_sums(a: np.ndarray, blocks: int) -> np.ndarray:
    h, w = a.shape[:2]
    ys = np.linspace(0, h, blocks + 1).astype(int)
    xs = np.linspace(0, w, blocks + 1).astype(int)
    return np.array(
        [
            [a[ys[i] : ys[i + 1], xs[j] : xs[j + 1]].sum(axis=(0, 1)) for j in range(blocks)]
            for i in range(blocks)
        ]
    )


def compare_images(
    pyrt_result: RenderResult,
    mitsuba_images: np.ndarray,
    blocks: int = 4,
    alpha: float = 1e-4,
    rounding: float = 1e-5,
) -> Comparison:
    """Compare pyrt's image with K independent Mitsuba renders (K, H, W, 3), K >= 2.

    Each of the blocks x blocks regions (and the whole image) is compared per channel: the
    standard error of a region mean is sqrt of the sum of its pixels' variances of the mean
    over the pixel count squared (pixels are independent in both renderers); pyrt's comes from
    its Welford statistics, Mitsuba's from the spread of the K renders at each pixel. The
    threshold is the two-sided normal quantile at the Sidak-corrected level for all the tests,
    so the whole comparison fails by chance with probability about ``alpha``. A relative
    ``rounding`` term is added to each standard error for float32 accumulation, so regions
    without noise (the background) compare equal when they agree to float precision.
    """
    k = mitsuba_images.shape[0]
    if k < 2:
        raise ValueError("compare_images needs at least 2 Mitsuba renders for their variance")
    m_mean = mitsuba_images.mean(axis=0)
    m_var = mitsuba_images.var(axis=0, ddof=1) / k
    p_mean = pyrt_result.image.astype(np.float64)
    p_var = pyrt_result.variance_of_mean.astype(np.float64)
    counts = _block_sums(np.ones(p_mean.shape[:2] + (1,)), blocks)
    pyrt_means = _block_sums(p_mean, blocks) / counts
    mitsuba_means = _block_sums(m_mean, blocks) / counts
    variance = (_block_sums(p_var, blocks) + _block_sums(m_var, blocks)) / counts**2
    variance += (rounding * np.maximum(np.abs(pyrt_means), np.abs(mitsuba_means))) ** 2
    z = (pyrt_means - mitsuba_means) / np.sqrt(np.maximum(variance, 1e-30))
    n_pixels = p_mean.shape[0] * p_mean.shape[1]
    image_p, image_m = p_mean.mean(axis=(0, 1)), m_mean.mean(axis=(0, 1))
    image_var = (p_var.sum(axis=(0, 1)) + m_var.sum(axis=(0, 1))) / n_pixels**2
    image_var += (rounding * np.maximum(np.abs(image_p), np.abs(image_m))) ** 2
    image_sigma = np.sqrt(np.maximum(image_var, 1e-30))
    image_z = (image_p - image_m) / image_sigma
    tests = z.size + image_z.size
    per_test = 1.0 - (1.0 - alpha) ** (1.0 / tests)
    threshold = NormalDist().inv_cdf(1.0 - per_test / 2.0)
    return Comparison(
        pyrt_means, mitsuba_means, z, image_z, (image_p, image_m), image_sigma, threshold
    )
