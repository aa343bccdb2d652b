"""Textures: where a material's color or number may be a texture (device half: kernels/textures.cl).

A texture is a graph of nodes that is stored as data, not compiled to code: every graph of the
scene becomes a run of ``layout.TEXTURE_NODE`` records in post order (each node after its
inputs), and one kernel function evaluates any of them with a small stack of values. Data
rather than per-scene generated code, because a scene's graphs then share one compiled
function (a new image or another checker scale changes no source, so PoCL's cache keeps the
build), and because kernel build time is the known pain of OpenCL renderers (design notes):
generated code grows with the scene. Images live in one buffer, each in the most compact of
pyrt/texels.py's formats (8-bit, gray or float) that keeps its texels exact, with a table of
offsets, sizes and formats (``layout.TEXTURE_IMAGE``). A scene without textures compiles no
texture code (``HAS_TEXTURES`` is not defined); a ``constant`` texture is folded into the plain
value, so it costs nothing either.

Where: ``color`` of every material that has one (``diffuse``, ``metal``, ``phong``,
``blinn-phong``, ``conductor``, ``rough conductor``), the dielectrics' ``reflectance`` and
``transmittance`` tints, ``roughness`` (``diffuse``: Oren-Nayar sigma; ``metal``: darts' fuzz;
the rough conductor and rough dielectric: alpha = roughness^2 along both axes), a ``mix``'s
``factor``, and the ``background`` (evaluated with the ray's direction as its position and
normal, generated and object coordinates; uv (0, 0)). A dielectric's ``ior`` (its gray, at
least 1e-5; materials.py _dielectric_ior) and an ``emission`` material's ``color``, evaluated
at a hit and, for light sampling, at the sampled point of the emitter (kernels/lights.cl
light_radiance_at; the light's selection probability comes from the placeholder 0.5). A
``transparent`` color, evaluated where a path passes the surface and where a shadow ray does
(kernels/textures.cl material_color_at, shared by both).

Texture types (``"type"``):

- ``constant``: ``color`` (or ``value``).
- ``checker``: ``color1``, ``color2`` (colors or textures), ``scale`` (default 5, Blender's),
  ``vector`` (default: generated coordinates). As Cycles' Checker Texture: with p = vector *
  scale, each component nudged to (p + 1e-6) * 0.999999 (Cycles does this against rounding
  at whole numbers) and i, j, k = |floor| of the components, color1 where (i mod 2 == j mod 2)
  == (k mod 2), else color2.
- ``marble``: darts' marble: ``scale`` (default 1), ``veins`` (default 0) and ``base`` (default
  1), colors or textures, ``vector`` (default: world position, as darts uses the hit point).
  t = (1 + sin(scale * p.z + 10 turbulence(p))) / 2 and the color (1 - t) veins + t base,
  where turbulence(p) = |sum over i < 7 of noise(2^i p) / 2^i| (the turbulence of Shirley's
  "Ray Tracing: The Next Week", which darts' Perlin class follows) and noise is Perlin's
  improved gradient noise (2002): the quintic fade 6t^5 - 15t^4 + 10t^3 and, at each lattice
  corner, the dot product of the offset with one of the 12 cube-edge gradients (+-1, +-1, 0)
  and permutations, picked by a hash of the corner (pyrt's own: kernels/textures.cl
  lattice_hash, in place of Perlin's random permutation table, so darts' exact pattern is
  not reproduced, only its construction).
- ``image``: ``filename`` (relative to the scene file: PNG, JPEG, BMP, TGA through Pillow, EXR
  through OpenEXR, HDR through OpenCV), ``raw`` (default false: 8-bit images are sRGB-decoded
  with the exact sRGB transfer function (IEC 61966-2-1, through colour-science); float images
  are linear either way), ``interpolation`` ``closest`` or ``linear`` (default; ``cubic`` and
  ``smart`` are rendered as ``linear``), the extension mode, one of ``repeat`` (default),
  ``CLAMP`` (Blender's EXTEND: the border texels continue) or ``black`` (Blender's CLIP:
  outside the image, texels are 0), given as ``extension`` or the exporter's ``wrap mode x``
  and ``wrap mode y`` (which must agree), ``output`` ``color`` (default) or ``alpha``, and
  ``vector`` (default uv). As Cycles: the texel centres are at ((i + 1/2) / width, (j + 1/2)
  / height), the row j = 0 is the image's bottom, ``closest`` takes the texel that contains
  the point, ``linear`` blends the four nearest. ``projection`` must be ``flat``.

Phase 2 (view-dependent inputs, operations, procedural patterns; formulas in README
"Textures" and at each function in kernels/textures.cl). Numbers are pushed as grays; a color
read as a number is its luminance, a gray exactly its value (texture_value):

- ``fresnel``: ``ior`` (default 1.5): F(|n . wo|, eta), eta = max(ior, 1e-5), inverted where
  dot(ng, wo) < 0 (Cycles' closed form without the refracted direction). As a mix ``factor``
  itself it stays on the fast path (materials.py factor_ior), not a texture.
- ``facing``: ``blend`` (default 0.5): 1 - |n . wo|^e, e = 1 at 1/2, else (b clamped to
  [0, 1 - 1e-5]) 2 b below 1/2, 1 / (2 (1 - b)) above.
- ``mix``: ``blend type`` (BLEND_TYPES), ``factor``, ``a``, ``b``, ``clamp factor`` (default
  true, as MixRGB always clamps), ``clamp result`` (default false).
- ``clamp``: ``value``, ``min``, ``max``, ``clamp type`` ``minmax`` or ``range``.
- ``noise``: Cycles' 3D fBm Noise Texture (Blender 4.x): ``scale``, ``detail``, ``roughness``,
  ``distortion``, ``lacunarity``, ``normalize``, ``output`` color/float, ``dimensions`` 3
  (1, 2 and 4: the fractal noise node of phase 4).
- ``gradient``: ``gradient type`` (GRADIENT_TYPES), ``vector``.
- ``color ramp``: ``factor``, ``elements`` ({position, color, alpha}; sorted stably here),
  ``interpolation`` constant/linear/ease (b-spline, cardinal as linear), ``color mode`` rgb,
  ``output`` color or float (alpha). Its elements follow the factor as TEX_RAMP_DATA records.

Phase 3 (Blender's Math and Separate nodes, the White Noise, Wave and Brick textures, as
Cycles defines them; formulas at each function in kernels/textures.cl):

- ``math``: ``operation`` (MATH_OPERATIONS, the exporter's operation.lower() with spaces;
  MATH_ALIASES: ``truncate``, ``fraction``, ``ping-pong``, ...), ``clamp`` (Blender's use
  clamp; also ``use clamp``: the result clamped to [0, 1]), operands ``a``, ``b``, ``c``
  (numbers, colors read as their luminance, or textures; default 0.5, Blender's). Only the
  operation's operands are parsed and evaluated (sqrt reads a; compare, multiply add, smooth
  min/max and wrap read all three). Cycles' svm_math and safe functions: divide, modulo, snap
  and ping-pong give 0 where the divisor is 0; power: a^0 = 1, 0^b = 0 (negative b too, as
  Cycles 5 renders it), 0 for a negative base with a fractional exponent; logarithm 0
  where a <= 0 or b <= 0 (and a / 0 for base 1: 0); sqrt of max(a, 0); inverse sqrt 0 for a
  <= 0; arcsine and arccosine of a clamped to [-1, 1]; modulo is C's fmod (the sign of a),
  floored modulo a - floor(a / b) b; round floor(a + 1/2); compare with max(c, FLT_EPSILON).
- ``white noise``: ``dimensions`` 1 to 4 (1: ``w``; 2: vector x, y; 3: vector; 4: vector
  and ``w``), ``output`` color (default) or float (``value``). Cycles' hash_float*_to_float
  (Bob Jenkins' lookup3 of the floats' bits, times 2^-32) and hash_float*_to_float3 for the
  color (the kernel equals a numpy transcription of them bit for bit). The vector defaults
  to (0, 0, 0) as Cycles' node has no default coordinates (an unlinked White Noise is one
  color).
- ``wave``: ``wave type`` bands/rings, ``direction`` (or ``bands direction`` / ``rings
  direction``) x, y, z, diagonal (bands) or spherical (rings), ``profile`` sine/saw/triangle
  (``sin``, ``tri``), ``scale`` (5), ``distortion`` (0), ``detail`` (2, clamped to [0, 15]
  as Blender's socket), ``detail scale`` (1), ``detail roughness`` (0.5), ``phase offset``
  (0), ``vector`` (default generated); the distortion is the ``noise`` node's normalized fBm
  (lacunarity 2).
- ``brick``: ``offset`` (0.5), ``offset frequency`` (2), ``squash`` (1), ``squash
  frequency`` (2) (node properties: numbers; frequencies integers in [1, 99]), ``color1``
  (0.8), ``color2`` (0.2), ``mortar`` (0), ``scale`` (5), ``mortar size`` (0.02), ``mortar
  smooth`` (0.1), ``bias`` (0), ``brick width`` (0.5), ``row height`` (0.25) (numbers,
  colors or textures), ``output`` color or float (the mortar factor), ``vector`` (default
  generated). Cycles' svm_brick, its integer noise for the tint, and its color mix.
- ``separate``: ``input`` (a color, a texture, or a vector node for Separate XYZ), ``mode``
  rgb (default), xyz, hsv, hsl (Cycles' rgb_to_hsv / rgb_to_hsl), ``component`` red, green,
  blue (the exporter's socket names in every mode), or x, y, z / hue, saturation, value,
  lightness.

Phase 4 (the Voronoi Texture, the Noise Texture's other types and the old Musgrave, Blackbody,
Wavelength, as Cycles 5 defines them; formulas at each function in kernels/textures.cl; each
compiles only where a scene has one: ``kernel_flags``):

- ``voronoi``: ``dimensions`` 1 to 4, ``feature`` (VORONOI_FEATURES, the exporter's
  feature.lower() with spaces), ``distance`` (the metric: VORONOI_METRICS), ``output``
  (VORONOI_OUTPUTS, the socket's name; only those Blender's node shows for the feature and
  dimensions), ``scale`` (5), ``randomness`` (1), ``smoothness`` (1), ``exponent`` (0.5),
  ``w`` (0), ``vector`` (default generated); Blender 4's fractal inputs, which the exporter
  does not write: ``detail`` (0), ``roughness`` (0.5), ``lacunarity`` (2), ``normalize``
  (false). All sockets are inputs (numbers, colors as their luminance, or textures).
- ``noise`` with ``noise type`` (NOISE_TYPES; Blender 4.1+'s noise_type) other than ``fbm``,
  with a textured ``lacunarity`` or ``dimensions`` other than 3: the fractal noise node, every
  socket an input (``w`` (0; read in 1D and 4D), ``scale``, ``detail``, ``roughness``,
  ``lacunarity``, ``offset`` (0), ``gain`` (1), ``distortion``); in 1D, 2D and 4D Cycles'
  Perlin noise of those dimensions (kernels/textures.cl cycles_snoise1, 2, 4).
- ``musgrave`` (Blender 4.0's node as the exporter writes it: ``fractal type``, ``scale``,
  ``detail``, ``dimension``, ``lacunarity``, ``offset``, ``gain``, ``dimensions`` 1-4, ``w``): the
  fractal noise node and Math nodes, as Blender 4.1+'s versioning converts it (_musgrave).
- ``blackbody`` (``temperature``, 1500) and ``wavelength`` (``wavelength``, 500): Cycles'
  converters; the wavelength's CIE 1931 table (cie_1931_table) is an image of 81 texels.
- ``wireframe`` (Blender's Wireframe node; phase 5): ``size`` (0.01, a number or texture), 1
  on a triangle where the point is closer than size / 2 to the line of one of its edges (for
  a point inside a triangle, its distance to the boundary), else 0 (Cycles' svm_wireframe, the
  edges of the triangulated mesh); 0 on pyrt's analytic shapes (Cycles has no such
  primitives). ``pixel size`` true (the width in pixels, from ray differentials) is an error.
- ``light path`` (Blender's Light Path node; phase 5), as Cycles reads its path flags
  (kernels/geometry.cl LP_EVAL_*): ``output`` ``is camera ray`` (1 where a camera ray found
  the point, or the background it escaped to), ``is shadow ray`` (1 where a shadow ray
  passes a transparent surface; next-event estimation's evaluation of an emitter is none,
  as Cycles evaluates it with its emission flag alone), ``ray depth`` (the bounces before
  the ray: 0 for camera rays; one more for a shadow ray's, a light sample's and the
  background's evaluation, as Cycles). ``is diffuse ray``, ``is glossy ray``, ``is
  singular ray``, ``is reflection ray``, ``is transmission ray``, ``is volume scatter ray``:
  the kind of the bounce that made the ray, as Cycles' path flags (kernels/path.cl
  bounce_ray_kind: a delta lobe is glossy and singular, the diffuse material diffuse, every
  other lobe glossy; transmitted where it leaves on the other side; a medium's scattering
  only volume scatter; a transparent surface passed keeps the kind), 0 for camera rays,
  shadow rays and next-event estimation's evaluation of an emitter (Cycles evaluates it with
  its emission flag alone). ``ray length``: the distance from where the ray started (its
  vertex, or the transparent surface it passed) to the point; at the sampled point of an
  emitter the distance from the shading point; 0 on the background, as Cycles. ``diffuse
  depth``, ``glossy depth``, ``transmission depth``, ``transparent depth``: Cycles' bounce
  counters (a reflection counts as diffuse or glossy by its lobe, any transmission as a
  transmission, a transparent surface passed as transparent; a medium's scattering in none),
  the vertex's for next-event estimation's evaluation of an emitter, and for a shadow ray
  passing a transparent surface the vertex's plus the transparent surfaces it passed before
  (Cycles adds those by batches of hits); kept in one uint of bytes, saturating at 255
  (kernels/geometry.cl COUNT_*). ``portal depth`` (LIGHT_PATH_NOT_YET) is a "not supported
  yet" error.
- ``vertex colors`` (Blender's Color Attribute / Vertex Color node, as the exporter writes it:
  no keys but ``type``; its Color output): the mesh's vertex colors (pyrt/geometry.py: OBJ
  ``v x y z r g b``, PLY ``red green blue``, trimesh's 8-bit vertex colors for the files it
  reads, decoded by the mesh's ``vertex colorspace``)
  interpolated over the triangle by the point's barycentrics; (0, 0, 0) on a mesh without
  vertex colors and on pyrt's analytic shapes, as Cycles' svm_node_vertex_color gives where
  the attribute is missing. The corner colors are one image of 3 texels per triangle
  (set_vertex_colors), made only for scenes with this node.
- NOT_YET_TYPES (written by the exporter, not evaluated yet): "not supported yet" errors.

Memory: ``FlatScene.texture_memory`` (pyrt/flatten.py) gives the bytes of texels, node
records and tables that a scene uploads (0 without textures).

Vector inputs (``vector``; a plain list, the exporter's unlinked socket, is the default):

- ``coord``: ``coordinate`` ``uv`` (triangles: their uvs, (0, 0) without; spheres: darts'
  spherical uv of the object-space direction; quads and disks: their generated x, y),
  ``generated`` (object space mapped onto [0, 1]^3 by the bounding box of the shape or mesh),
  ``object`` (the shape's object space; a mesh's is world space, as pyrt keeps meshes in
  world space), ``world``, ``normal`` (the shading normal, world space).
- ``mapping``: ``transform`` (a 4x4 matrix as 16 numbers or 4 rows, or a darts transform),
  ``vector type`` as Blender's Mapping node: ``point`` (default: M p), ``texture`` (the
  inverse: M^-1 p), ``vector`` (the 3x3 part alone), ``normal`` (the inverse transpose of the
  3x3 part, normalized), ``vector`` (its input; default: the default of the texture it feeds).
- darts' ``"mapping": {"type": "transform" | "mapping", "transform": ...}`` on a texture: the
  same mapping applied to the texture's vector.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import layout, texels
from .jsonpath import Node
from .transform import parse_transform

TEXTURE_TYPES = (
    "checker",
    "clamp",
    "color ramp",
    "constant",
    "facing",
    "fresnel",
    "gradient",
    "image",
    "marble",
    "math",
    "mix",
    "noise",
    "separate",
    "wave",
    "white noise",
    "voronoi",
    "musgrave",
    "blackbody",
    "wavelength",
    "wireframe",
    "light path",
    "vertex colors",
    "brick",  # last: tests/test_bad_input.py expects the list to begin with checker
)
# Node types the Blender exporter (blender-darts-export/textures.py) can write that pyrt does
# not evaluate yet: a distinct error from an unknown type.
NOT_YET_TYPES = ("envmap",)
BLEND_TYPES = {
    "mix": layout.TEX_BLEND_MIX,
    "add": layout.TEX_BLEND_ADD,
    "multiply": layout.TEX_BLEND_MULTIPLY,
    "subtract": layout.TEX_BLEND_SUBTRACT,
    "screen": layout.TEX_BLEND_SCREEN,
    "divide": layout.TEX_BLEND_DIVIDE,
    "difference": layout.TEX_BLEND_DIFFERENCE,
    "exclusion": layout.TEX_BLEND_EXCLUSION,
    "darken": layout.TEX_BLEND_DARKEN,
    "lighten": layout.TEX_BLEND_LIGHTEN,
    "overlay": layout.TEX_BLEND_OVERLAY,
    "dodge": layout.TEX_BLEND_DODGE,
    "burn": layout.TEX_BLEND_BURN,
    "soft light": layout.TEX_BLEND_SOFT_LIGHT,
    "linear light": layout.TEX_BLEND_LINEAR_LIGHT,
    "hue": layout.TEX_BLEND_HUE,
    "saturation": layout.TEX_BLEND_SATURATION,
    "value": layout.TEX_BLEND_VALUE,
    "color": layout.TEX_BLEND_COLOR,
}
GRADIENT_TYPES = {
    "linear": layout.TEX_GRADIENT_LINEAR,
    "quadratic": layout.TEX_GRADIENT_QUADRATIC,
    "easing": layout.TEX_GRADIENT_EASING,
    "diagonal": layout.TEX_GRADIENT_DIAGONAL,
    "spherical": layout.TEX_GRADIENT_SPHERICAL,
    "quadratic sphere": layout.TEX_GRADIENT_QUADRATIC_SPHERE,
    "radial": layout.TEX_GRADIENT_RADIAL,
}
RAMP_INTERPOLATIONS = {
    "constant": layout.TEX_RAMP_CONSTANT,
    "linear": layout.TEX_RAMP_LINEAR,
    "ease": layout.TEX_RAMP_EASE,
    "b-spline": layout.TEX_RAMP_LINEAR,  # rendered as linear
    "cardinal": layout.TEX_RAMP_LINEAR,  # rendered as linear
}
MAX_RAMP_ELEMENTS = 32  # Blender's MAXCOLORBAND
# Blender's Math operations as the exporter writes them (operation.lower() with "_" as " "),
# each with its operand count (Blender's node shows that many inputs)
MATH_OPERATIONS = {
    "add": (layout.TEX_MATH_ADD, 2),
    "subtract": (layout.TEX_MATH_SUBTRACT, 2),
    "multiply": (layout.TEX_MATH_MULTIPLY, 2),
    "divide": (layout.TEX_MATH_DIVIDE, 2),
    "multiply add": (layout.TEX_MATH_MULTIPLY_ADD, 3),
    "power": (layout.TEX_MATH_POWER, 2),
    "logarithm": (layout.TEX_MATH_LOGARITHM, 2),
    "sqrt": (layout.TEX_MATH_SQRT, 1),
    "inverse sqrt": (layout.TEX_MATH_INVERSE_SQRT, 1),
    "absolute": (layout.TEX_MATH_ABSOLUTE, 1),
    "exponent": (layout.TEX_MATH_EXPONENT, 1),
    "minimum": (layout.TEX_MATH_MINIMUM, 2),
    "maximum": (layout.TEX_MATH_MAXIMUM, 2),
    "less than": (layout.TEX_MATH_LESS_THAN, 2),
    "greater than": (layout.TEX_MATH_GREATER_THAN, 2),
    "sign": (layout.TEX_MATH_SIGN, 1),
    "compare": (layout.TEX_MATH_COMPARE, 3),
    "smooth min": (layout.TEX_MATH_SMOOTH_MIN, 3),
    "smooth max": (layout.TEX_MATH_SMOOTH_MAX, 3),
    "round": (layout.TEX_MATH_ROUND, 1),
    "floor": (layout.TEX_MATH_FLOOR, 1),
    "ceil": (layout.TEX_MATH_CEIL, 1),
    "trunc": (layout.TEX_MATH_TRUNC, 1),
    "fract": (layout.TEX_MATH_FRACT, 1),
    "modulo": (layout.TEX_MATH_MODULO, 2),
    "floored modulo": (layout.TEX_MATH_FLOORED_MODULO, 2),
    "wrap": (layout.TEX_MATH_WRAP, 3),
    "snap": (layout.TEX_MATH_SNAP, 2),
    "pingpong": (layout.TEX_MATH_PINGPONG, 2),
    "sine": (layout.TEX_MATH_SINE, 1),
    "cosine": (layout.TEX_MATH_COSINE, 1),
    "tangent": (layout.TEX_MATH_TANGENT, 1),
    "arcsine": (layout.TEX_MATH_ARCSINE, 1),
    "arccosine": (layout.TEX_MATH_ARCCOSINE, 1),
    "arctangent": (layout.TEX_MATH_ARCTANGENT, 1),
    "arctan2": (layout.TEX_MATH_ARCTAN2, 2),
    "sinh": (layout.TEX_MATH_SINH, 1),
    "cosh": (layout.TEX_MATH_COSH, 1),
    "tanh": (layout.TEX_MATH_TANH, 1),
    "radians": (layout.TEX_MATH_RADIANS, 1),
    "degrees": (layout.TEX_MATH_DEGREES, 1),
}
# other spellings of the same operations (the UI's labels, Blender's enum names)
MATH_ALIASES = {
    "truncate": "trunc",
    "fraction": "fract",
    "ping-pong": "pingpong",
    "ping pong": "pingpong",
    "inv sqrt": "inverse sqrt",
    "square root": "sqrt",
    "inverse square root": "inverse sqrt",
    "exp": "exponent",
    "arctan 2": "arctan2",
}
WAVE_TYPES = {"bands": layout.TEX_WAVE_BANDS, "rings": layout.TEX_WAVE_RINGS}
WAVE_DIRECTIONS = {
    "bands": {"x": 0, "y": 1, "z": 2, "diagonal": 3},
    "rings": {"x": 0, "y": 1, "z": 2, "spherical": 3},
}
WAVE_PROFILES = {
    "sine": layout.TEX_WAVE_SINE,
    "sin": layout.TEX_WAVE_SINE,
    "saw": layout.TEX_WAVE_SAW,
    "triangle": layout.TEX_WAVE_TRIANGLE,
    "tri": layout.TEX_WAVE_TRIANGLE,
}
SEPARATE_MODES = {
    "rgb": layout.TEX_SEPARATE_RGB,
    "xyz": layout.TEX_SEPARATE_RGB,
    "hsv": layout.TEX_SEPARATE_HSV,
    "hsl": layout.TEX_SEPARATE_HSL,
}
# the output a separate node reads, by mode: Blender names the sockets red, green and blue in
# every mode of Separate Color (hue, saturation, value or lightness are their labels)
SEPARATE_COMPONENTS = {
    "rgb": {"red": 0, "green": 1, "blue": 2, "r": 0, "g": 1, "b": 2},
    "xyz": {"x": 0, "y": 1, "z": 2},
    "hsv": {"red": 0, "green": 1, "blue": 2, "hue": 0, "saturation": 1, "value": 2},
    "hsl": {"red": 0, "green": 1, "blue": 2, "hue": 0, "saturation": 1, "lightness": 2},
}
# the Voronoi Texture as the exporter writes it (node.feature.lower() with spaces, the metric
# as "distance", the output socket's name lower-cased)
VORONOI_FEATURES = {
    "f1": layout.TEX_VORONOI_F1,
    "f2": layout.TEX_VORONOI_F2,
    "smooth f1": layout.TEX_VORONOI_SMOOTH_F1,
    "distance to edge": layout.TEX_VORONOI_EDGE,
    "n sphere radius": layout.TEX_VORONOI_RADIUS,
}
VORONOI_METRICS = {
    "euclidean": layout.TEX_VORONOI_EUCLIDEAN,
    "manhattan": layout.TEX_VORONOI_MANHATTAN,
    "chebychev": layout.TEX_VORONOI_CHEBYCHEV,
    "minkowski": layout.TEX_VORONOI_MINKOWSKI,
}
VORONOI_OUTPUTS = {
    "distance": layout.TEX_VORONOI_OUT_DISTANCE,
    "color": layout.TEX_VORONOI_OUT_COLOR,
    "position": layout.TEX_VORONOI_OUT_POSITION,
    "w": layout.TEX_VORONOI_OUT_W,
    "radius": layout.TEX_VORONOI_OUT_RADIUS,
}
VORONOI_KEYS = {
    "type",
    "dimensions",
    "feature",
    "distance",
    "output",
    "normalize",
    "scale",
    "randomness",
    "smoothness",
    "exponent",
    "detail",
    "roughness",
    "lacunarity",
    "w",
    "vector",
    "mapping",
}
# the Noise Texture's types (Blender 4.1+'s noise_type, lower-cased with spaces) and the old
# Musgrave Texture's (its musgrave_type, which the exporter writes as "fractal type")
NOISE_TYPES = {
    "fbm": layout.TEX_NOISE_FBM,
    "multifractal": layout.TEX_NOISE_MULTIFRACTAL,
    "ridged multifractal": layout.TEX_NOISE_RIDGED_MULTIFRACTAL,
    "hybrid multifractal": layout.TEX_NOISE_HYBRID_MULTIFRACTAL,
    "hetero terrain": layout.TEX_NOISE_HETERO_TERRAIN,
}
# the kernel code each node type needs beyond the common texture code (kernels/textures.cl)
KERNEL_FLAGS = {
    layout.TEX_VORONOI: "HAS_TEX_VORONOI",
    layout.TEX_FRACTAL_NOISE: "HAS_TEX_FRACTAL_NOISE",
    layout.TEX_BLACKBODY: "HAS_TEX_BLACKBODY",
    layout.TEX_WAVELENGTH: "HAS_TEX_WAVELENGTH",
    layout.TEX_WIREFRAME: "HAS_TEX_WIREFRAME",
    layout.TEX_LIGHT_PATH: "HAS_TEX_LIGHT_PATH",
    layout.TEX_VERTEX_COLOR: "HAS_TEX_VERTEX_COLOR",
}
VERTEX_COLORS_KEY = ("<vertex colors>", True)  # the corner colors' image (vertex_colors)
# Blender's Light Path outputs (the exporter writes the socket's name, lower case) that pyrt
# evaluates, and the others
LIGHT_PATH_OUTPUTS = {
    "is camera ray": layout.TEX_LIGHT_PATH_CAMERA,
    "is shadow ray": layout.TEX_LIGHT_PATH_SHADOW,
    "ray depth": layout.TEX_LIGHT_PATH_DEPTH,
    "is diffuse ray": layout.TEX_LIGHT_PATH_DIFFUSE,
    "is glossy ray": layout.TEX_LIGHT_PATH_GLOSSY,
    "is singular ray": layout.TEX_LIGHT_PATH_SINGULAR,
    "is reflection ray": layout.TEX_LIGHT_PATH_REFLECT,
    "is transmission ray": layout.TEX_LIGHT_PATH_TRANSMIT,
    "is volume scatter ray": layout.TEX_LIGHT_PATH_VOLUME,
    "ray length": layout.TEX_LIGHT_PATH_LENGTH,
    "diffuse depth": layout.TEX_LIGHT_PATH_DIFFUSE_DEPTH,
    "glossy depth": layout.TEX_LIGHT_PATH_GLOSSY_DEPTH,
    "transmission depth": layout.TEX_LIGHT_PATH_TRANSMISSION_DEPTH,
    "transparent depth": layout.TEX_LIGHT_PATH_TRANSPARENT_DEPTH,
}
LIGHT_PATH_NOT_YET = ("portal depth",)
VECTOR_TYPES = ("coord", "mapping")
COORDINATES = {
    "uv": layout.COORD_UV,
    "generated": layout.COORD_GENERATED,
    "object": layout.COORD_OBJECT,
    "world": layout.COORD_WORLD,
    "normal": layout.COORD_NORMAL,
}
EXTENSIONS = {
    "repeat": 0,
    "clamp": layout.TEX_IMAGE_CLAMP,
    "extend": layout.TEX_IMAGE_CLAMP,
    "black": layout.TEX_IMAGE_BLACK,
    "clip": layout.TEX_IMAGE_BLACK,
}
INTERPOLATIONS = {"closest": 0, "linear": 1, "cubic": 1, "smart": 1}
MAPPING_TYPES = ("point", "texture", "vector", "normal")
IMAGE_KEYS = {
    "type",
    "filename",
    "raw",
    "interpolation",
    "extension",
    "wrap mode x",
    "wrap mode y",
    "output",
    "projection",
    "projection blend",
    "vector",
    "mapping",
}


@dataclass
class TextureTable:
    """The scene's texture graphs (node records in post order) and images."""

    scene_dir: Path = field(default_factory=Path)
    nodes: list[np.void] = field(default_factory=list)
    images: list[np.ndarray] = field(default_factory=list)  # (H, W, 4) float32, bottom row first
    image_index: dict[tuple[str, bool], int] = field(default_factory=dict)
    # images that only an envmap reads: it keeps its own copy (pyrt/envmap.py device_data)
    envmap_only: set[int] = field(default_factory=set)
    stack_depth: int = 0  # the most values any graph keeps on the stack at once

    # --- parsing -------------------------------------------------------------------------
    def color(self, node: Node, key: str, default: float) -> tuple[np.ndarray, int]:
        """A color value that may be a texture: (its constant value, -1) or (a placeholder,
        the texture's root node)."""
        value = node.get(key)
        if value is None or not value.is_dict():
            return node.vector(key, default), -1
        return self.color_of(value)

    def color_of(self, texture: Node) -> tuple[np.ndarray, int]:
        """The same for a texture object."""
        constant = _constant(texture)
        if constant is not None:
            return constant, -1
        return np.full(3, 0.5), self.texture(texture)

    def number(self, node: Node, key: str, default: float) -> tuple[float, int]:
        value = node.get(key)
        if value is None or not value.is_dict():
            return node.number(key, default), -1
        constant = _constant(value)
        if constant is not None:
            return float(np.mean(constant)), -1
        return 0.5, self.texture(value)

    def texture(self, node: Node) -> int:
        """Append the graph of texture ``node``; its root node's index."""
        first = len(self.nodes)
        depth = self._texture(node)
        self.stack_depth = max(self.stack_depth, depth)
        self._sizes(first)
        return len(self.nodes) - 1

    def _sizes(self, first: int) -> None:
        """Each node's subgraph size, from the post order and every node's input count (a
        color ramp's data records count as inputs of size 1)."""
        stack: list[int] = []
        for i in range(first, len(self.nodes)):
            kind = int(self.nodes[i]["type"])
            arity = _ARITY[kind]
            if kind == layout.TEX_MATH:  # as many operands as the operation takes
                arity = int(self.nodes[i]["image"])
            if kind == layout.TEX_RAMP:
                arity += (int(self.nodes[i]["image"]) + 1) // 2
            size = 1 + sum(stack[-arity:]) if arity else 1
            if arity:
                del stack[-arity:]
            self.nodes[i]["size"] = size
            stack.append(size)

    def _append(self, kind: int, mode: int = 0, image: int = -1, params=()) -> None:
        record = np.zeros((), dtype=layout.TEXTURE_NODE)
        record["type"], record["mode"], record["image"] = kind, mode, image
        values = np.asarray(params, dtype=np.float64).ravel()
        record["params"][: len(values)] = values
        self.nodes.append(record)

    def _texture(self, node: Node) -> int:
        """Append the nodes of a color texture in post order; the stack depth it needs."""
        if not node.is_dict():
            self._append(layout.TEX_CONSTANT, params=node.as_vector(3))
            return 1
        kind = node.string("type")
        if kind == "constant":
            node.check_keys({"type", "color", "value"})
            key = "value" if node.has("value") else "color"
            self._append(layout.TEX_CONSTANT, params=node.vector(key))
            return 1
        if kind == "checker":
            node.check_keys({"type", "color1", "color2", "scale", "vector", "mapping"})
            depth = self._vector_input(node, "generated")
            depth = max(depth, 1 + self._color_input(node, "color1", 0.8))
            depth = max(depth, 2 + self._color_input(node, "color2", 0.2))
            self._append(layout.TEX_CHECKER, params=[_scale(node, 5.0)])
            return depth
        if kind == "marble":
            node.check_keys({"type", "veins", "base", "scale", "vector", "mapping"})
            depth = self._vector_input(node, "world")
            depth = max(depth, 1 + self._color_input(node, "veins", 0.0))
            depth = max(depth, 2 + self._color_input(node, "base", 1.0))
            self._append(layout.TEX_MARBLE, params=[_scale(node, 1.0)])
            return depth
        if kind == "image":
            return self._image(node)
        if kind in _PHASE2:
            return _PHASE2[kind](self, node)
        if kind in VECTOR_TYPES:
            node.child("type").fail(f"a '{kind}' node gives a vector, not a color")
        if kind in NOT_YET_TYPES:
            node.child("type").fail(f"the '{kind}' texture node is not supported yet")
        node.child("type").fail(
            f"unknown texture type '{kind}' (supported: {', '.join(TEXTURE_TYPES)})"
        )

    def _color_input(self, node: Node, key: str, default: float) -> int:
        value = node.get(key)
        if value is None:
            self._append(layout.TEX_CONSTANT, params=np.full(3, default))
            return 1
        if not value.is_dict():
            color = value.as_vector(3)
            if np.any(color < 0):
                value.fail("color components must be >= 0")
            self._append(layout.TEX_CONSTANT, params=color)
            return 1
        return self._texture(value)

    def _any_input(self, node: Node, key: str, default: float) -> int:
        """A color or number input of any sign (a texture, a number or a color); numbers are
        pushed as grays, which the kernel reads back exactly (texture_value)."""
        value = node.get(key)
        if value is None:
            self._append(layout.TEX_CONSTANT, params=np.full(3, default))
            return 1
        if not value.is_dict():
            self._append(layout.TEX_CONSTANT, params=_vector3(value))
            return 1
        return self._texture(value)

    def _inputs(self, *pushes) -> int:
        """Push inputs in order (each a function that appends one and returns its depth); the
        stack depth they need together."""
        return max(k + push() for k, push in enumerate(pushes))

    def _fresnel(self, node: Node) -> int:
        node.check_keys({"type", "ior"})
        ior = float(_vector3(node.child("ior"))[0]) if node.has("ior") else 1.5
        if not ior > 0.0:
            node.child("ior").fail("ior must be > 0")
        self._append(layout.TEX_FRESNEL, params=[ior])
        return 1

    def _facing(self, node: Node) -> int:
        node.check_keys({"type", "blend"})
        depth = self._any_input(node, "blend", 0.5)
        self._append(layout.TEX_FACING)
        return depth

    def _mix(self, node: Node) -> int:
        node.check_keys({"type", "blend type", "clamp result", "clamp factor", "factor", "a", "b"})
        blend = node.string("blend type", "mix").lower()
        if blend not in BLEND_TYPES:
            node.child("blend type").fail(
                f"unknown blend type '{blend}' (supported: {', '.join(BLEND_TYPES)})"
            )
        mode = BLEND_TYPES[blend]
        if node.boolean("clamp factor", True):
            mode |= layout.TEX_MIX_CLAMP_FACTOR
        if node.boolean("clamp result", False):
            mode |= layout.TEX_MIX_CLAMP_RESULT
        depth = self._inputs(
            lambda: self._any_input(node, "factor", 0.5),
            lambda: self._any_input(node, "a", 0.5),
            lambda: self._any_input(node, "b", 0.5),
        )
        self._append(layout.TEX_MIX, mode=mode)
        return depth

    def _clamp(self, node: Node) -> int:
        node.check_keys({"type", "clamp type", "value", "min", "max"})
        clamp_type = node.string("clamp type", "minmax").lower()
        if clamp_type not in ("minmax", "range"):
            node.child("clamp type").fail(
                f"unknown clamp type '{clamp_type}' (supported: minmax, range)"
            )
        depth = self._inputs(
            lambda: self._any_input(node, "value", 1.0),
            lambda: self._any_input(node, "min", 0.0),
            lambda: self._any_input(node, "max", 1.0),
        )
        self._append(layout.TEX_CLAMP, mode=layout.TEX_CLAMP_RANGE * (clamp_type == "range"))
        return depth

    def _noise(self, node: Node) -> int:
        node.check_keys(
            {
                "type",
                "noise type",
                "scale",
                "detail",
                "roughness",
                "distortion",
                "lacunarity",
                "offset",
                "gain",
                "dimensions",
                "normalize",
                "output",
                "w",
                "vector",
                "mapping",
            }
        )
        dimensions = _dimensions(node)
        kind = _choice(node, "noise type", "fbm", NOISE_TYPES, "noise type")
        normalize = node.boolean("normalize", True)
        color = _output(node, ("float", "color"), "color") == "color"
        lacunarity = node.get("lacunarity")
        if kind != "fbm" or (lacunarity is not None and lacunarity.is_dict()) or dimensions != 3:
            # Blender 4.1+'s other types, a textured lacunarity, dimensions other than 3: every
            # socket an input
            return self._fractal_noise(node, NOISE_TYPES[kind], normalize, color, dimensions)
        mode = layout.TEX_NOISE_NORMALIZE * normalize | layout.TEX_NOISE_COLOR * color
        lacunarity = float(_vector3(lacunarity)[0]) if lacunarity is not None else 2.0
        depth = self._inputs(
            lambda: self._vector_input(node, "generated"),
            lambda: self._any_input(node, "scale", 5.0),
            lambda: self._any_input(node, "detail", 2.0),
            lambda: self._any_input(node, "roughness", 0.5),
            lambda: self._any_input(node, "distortion", 0.0),
        )
        self._append(layout.TEX_NOISE, mode=mode, params=[lacunarity])
        return depth

    def _fractal_noise(
        self,
        node: Node,
        kind: int,
        normalize: bool,
        color: bool,
        dimensions: int,
        detail=None,
        roughness=None,
        lacunarity=None,
    ) -> int:
        """A Noise Texture of type ``kind`` in ``dimensions`` with its sockets as inputs: the
        node's own, or for detail, roughness and lacunarity the pushes given (the Musgrave
        Texture's versioned inputs). 1D reads w alone, 2D and 3D the vector alone."""
        mode = kind | layout.TEX_FRACTAL_NORMALIZE * normalize | layout.TEX_FRACTAL_COLOR * color
        mode |= dimensions << layout.TEX_FRACTAL_DIMENSIONS_SHIFT
        depth = self._inputs(
            (lambda: self._vector_input(node, "generated"))
            if dimensions != 1
            else (lambda: self._const(0.0)),
            (lambda: self._any_input(node, "w", 0.0))
            if dimensions in (1, 4)
            else (lambda: self._const(0.0)),
            lambda: self._any_input(node, "scale", 5.0),
            detail or (lambda: self._any_input(node, "detail", 2.0)),
            roughness or (lambda: self._any_input(node, "roughness", 0.5)),
            lacunarity or (lambda: self._any_input(node, "lacunarity", 2.0)),
            lambda: self._any_input(node, "offset", 0.0),
            lambda: self._any_input(node, "gain", 1.0),
            lambda: self._any_input(node, "distortion", 0.0),
        )
        self._append(layout.TEX_FRACTAL_NOISE, mode=mode)
        return depth

    def _musgrave(self, node: Node) -> int:
        """Blender 4.0's Musgrave Texture as Blender 4.1+ opens it (versioning_replace_musgrave
        _texture_node): a Noise Texture of the same type, not normalized, with roughness =
        lacunarity^-dimension, detail less 1 (capped at 14; ridged multifractal and hetero
        terrain keep a detail below 1 and take 1 off only above it), and where the detail
        is below 1 (fBm, multifractal, hybrid multifractal) the value times the detail
        (multifractal: plus 1 - detail) at detail 0. The lacunarity and a dimension of a
        number are kept above 1e-5; a textured one above -1e-5 (Blender's Maximum nodes)."""
        node.check_keys(
            {
                "type",
                "fractal type",
                "scale",
                "detail",
                "dimension",
                "lacunarity",
                "offset",
                "gain",
                "dimensions",
                "w",
                "vector",
                "mapping",
            }
        )
        dimensions = _dimensions(node)
        kind = _choice(node, "fractal type", "fbm", NOISE_TYPES, "fractal type")
        peaks = kind in ("ridged multifractal", "hetero terrain")
        detail, dimension, lacunarity = (
            _socket_number(node, key, 2.0) for key in ("detail", "dimension", "lacunarity")
        )

        # pushes of the graph Blender's versioning makes (each returns the stack depth)
        def linked(key):
            return lambda: self._texture(node.child(key))

        def const(value):
            return lambda: self._const(value)

        def math(operation, *operands, clamp=False):
            return lambda: self._math_node(operation, *operands, clamp=clamp)

        def clamp01(operand):
            return lambda: self._clamp_node(operand, 0.0, 1.0)

        scale = add = None  # the Math nodes after the value where the detail is below 1
        if detail is None:
            one_off = math("greater than", linked("detail"), const(1.0)) if peaks else const(1.0)
            detail_in = math("minimum", math("subtract", linked("detail"), one_off), const(14.0))
            if not peaks:
                scale = clamp01(linked("detail"))
                if kind == "multifractal":
                    add = math("subtract", const(1.0), linked("detail"), clamp=True)
        else:
            if detail < 1.0 and not peaks:
                scale = const(detail)
                add = const(1.0 - detail) if kind == "multifractal" else None
                detail = 0.0
            elif detail >= 1.0:
                detail = min(detail - 1.0, 14.0)
            detail_in = const(detail)
        if lacunarity is None:
            lacunarity_in = math("maximum", linked("lacunarity"), const(-1e-5))
        else:
            lacunarity = max(lacunarity, 1e-5)
            lacunarity_in = const(lacunarity)
        if dimension is None:
            minus = math(
                "multiply", math("maximum", linked("dimension"), const(-1e-5)), const(-1.0)
            )
            roughness_in = math("power", lacunarity_in, minus)
        elif lacunarity is None:
            roughness_in = math("power", lacunarity_in, const(-max(dimension, 1e-5)))
        else:  # in float32, as Blender's std::pow of floats
            power = np.power(np.float32(lacunarity), np.float32(-max(dimension, 1e-5)))
            roughness_in = const(float(power))

        def value() -> int:
            return self._fractal_noise(
                node,
                NOISE_TYPES[kind],
                False,
                False,
                dimensions,
                detail_in,
                roughness_in,
                lacunarity_in,
            )

        if scale is not None:
            value = math("multiply", value, scale)
        if add is not None:
            value = math("add", value, add)
        return value()

    def _const(self, value: float) -> int:
        self._append(layout.TEX_CONSTANT, params=np.full(3, value))
        return 1

    def _math_node(self, operation: str, *pushes, clamp: bool = False) -> int:
        """A Math node of the operands pushed (for the graphs pyrt builds itself)."""
        depth = self._inputs(*pushes)
        op, operands = MATH_OPERATIONS[operation]
        assert operands == len(pushes)
        self._append(layout.TEX_MATH, mode=op | layout.TEX_MATH_CLAMP * clamp, image=operands)
        return depth

    def _clamp_node(self, push, lo: float, hi: float) -> int:
        depth = self._inputs(push, lambda: self._const(lo), lambda: self._const(hi))
        self._append(layout.TEX_CLAMP)
        return depth

    def _voronoi(self, node: Node) -> int:
        node.check_keys(VORONOI_KEYS)
        dimensions = node.integer("dimensions", 3)
        if not 1 <= dimensions <= 4:
            node.child("dimensions").fail(f"dimensions must be 1, 2, 3 or 4, got {dimensions}")
        feature = _choice(node, "feature", "f1", VORONOI_FEATURES, "voronoi feature")
        metric = _choice(node, "distance", "euclidean", VORONOI_METRICS, "distance metric")
        # the outputs Blender's node shows for the feature and dimensions
        if feature == "distance to edge":
            outputs = ["distance"]
        elif feature == "n sphere radius":
            outputs = ["radius"]
        else:
            outputs = ["distance", "color"]
            outputs += ["position"] if dimensions != 1 else []
            outputs += ["w"] if dimensions in (1, 4) else []
        output = node.string("output", outputs[0]).lower()
        if output not in VORONOI_OUTPUTS:
            node.child("output").fail(
                f"unknown output '{output}' (supported: {', '.join(VORONOI_OUTPUTS)})"
            )
        if output not in outputs:
            node.child("output").fail(
                f"a {dimensions}D '{feature}' voronoi has no '{output}' output (outputs: "
                f"{', '.join(outputs)})"
            )
        mode = dimensions | VORONOI_FEATURES[feature] << 3 | VORONOI_METRICS[metric] << 6
        mode |= VORONOI_OUTPUTS[output] << 8
        mode |= layout.TEX_VORONOI_NORMALIZE * node.boolean("normalize", False)
        depth = self._inputs(
            (lambda: self._vector_input(node, "generated"))
            if dimensions != 1
            else (lambda: self._const(0.0)),  # 1D reads w alone
            lambda: self._any_input(node, "w", 0.0),
            lambda: self._any_input(node, "scale", 5.0),
            lambda: self._any_input(node, "detail", 0.0),
            lambda: self._any_input(node, "roughness", 0.5),
            lambda: self._any_input(node, "lacunarity", 2.0),
            lambda: self._any_input(node, "smoothness", 1.0),
            lambda: self._any_input(node, "exponent", 0.5),
            lambda: self._any_input(node, "randomness", 1.0),
        )
        self._append(layout.TEX_VORONOI, mode=mode)
        return depth

    def _blackbody(self, node: Node) -> int:
        node.check_keys({"type", "temperature"})
        depth = self._any_input(node, "temperature", 1500.0)
        self._append(layout.TEX_BLACKBODY)
        return depth

    def _wavelength(self, node: Node) -> int:
        node.check_keys({"type", "wavelength"})
        depth = self._any_input(node, "wavelength", 500.0)
        self._append(layout.TEX_WAVELENGTH, image=self._cie_table(), params=xyz_to_rec709())
        return depth

    def _wireframe(self, node: Node) -> int:
        node.check_keys({"type", "size", "pixel size"})
        if node.boolean("pixel size", False):
            node.child("pixel size").fail(
                "a wireframe's size in pixels is not supported yet (it needs ray differentials)"
            )
        depth = self._any_input(node, "size", 0.01)
        self._append(layout.TEX_WIREFRAME)
        return depth

    def _light_path(self, node: Node) -> int:
        node.check_keys({"type", "output"})
        output = node.string("output", "is camera ray").lower()
        if output not in LIGHT_PATH_OUTPUTS:
            known = output in LIGHT_PATH_NOT_YET
            node.child("output").fail(
                f"the light path output '{output}' is "
                + ("not supported yet" if known else "unknown")
                + f" (supported: {', '.join(LIGHT_PATH_OUTPUTS)})"
            )
        self._append(layout.TEX_LIGHT_PATH, mode=LIGHT_PATH_OUTPUTS[output])
        return 1

    def _vertex_colors(self, node: Node) -> int:
        node.check_keys({"type"})  # the exporter writes no layer name: the mesh's one layer
        if VERTEX_COLORS_KEY not in self.image_index:
            self.image_index[VERTEX_COLORS_KEY] = len(self.images)
            self.images.append(np.zeros((1, 1, 4), np.float32))  # flatten: set_vertex_colors
        self._append(layout.TEX_VERTEX_COLOR, image=self.image_index[VERTEX_COLORS_KEY])
        return 1

    @property
    def uses_vertex_colors(self) -> bool:
        return VERTEX_COLORS_KEY in self.image_index

    def set_vertex_colors(self, corner_colors: np.ndarray) -> None:
        """The vertex colors node's image: (T, 3, 3) linear colors of every triangle's corners,
        triangles in device order, as one row of 3 T texels (corner k of triangle t is texel
        3 t + k; alpha 0)."""
        image = np.zeros((1, max(3 * len(corner_colors), 1), 4), np.float32)
        image[0, : 3 * len(corner_colors), :3] = corner_colors.reshape(-1, 3)
        self.images[self.image_index[VERTEX_COLORS_KEY]] = image

    def _cie_table(self) -> int:
        """The CIE 1931 table of the wavelength nodes, as an image of 81 texels (x, y, z, 0)."""
        key = ("<CIE 1931 2 degree observer>", True)
        if key not in self.image_index:
            self.image_index[key] = len(self.images)
            table = np.zeros((1, 81, 4), np.float32)
            table[0, :, :3] = cie_1931_table()
            self.images.append(table)
        return self.image_index[key]

    def _gradient(self, node: Node) -> int:
        node.check_keys({"type", "gradient type", "vector", "mapping"})
        kind = node.string("gradient type", "linear").lower()
        if kind not in GRADIENT_TYPES:
            node.child("gradient type").fail(
                f"unknown gradient type '{kind}' (supported: {', '.join(GRADIENT_TYPES)})"
            )
        depth = self._vector_input(node, "generated")
        self._append(layout.TEX_GRADIENT, mode=GRADIENT_TYPES[kind])
        return depth

    def _color_ramp(self, node: Node) -> int:
        node.check_keys(
            {
                "type",
                "factor",
                "color mode",
                "interpolation",
                "hue interpolation",
                "elements",
                "output",
            }
        )
        color_mode = node.string("color mode", "rgb").lower()
        if color_mode != "rgb":
            node.child("color mode").fail(
                f"the '{color_mode}' color ramp mode is not supported yet (supported: rgb)"
            )
        interpolation = node.string("interpolation", "linear").lower()
        if interpolation not in RAMP_INTERPOLATIONS:
            node.child("interpolation").fail(
                f"unknown interpolation '{interpolation}' (supported: "
                f"{', '.join(RAMP_INTERPOLATIONS)})"
            )
        mode = RAMP_INTERPOLATIONS[interpolation]
        if _output(node, ("color", "float", "alpha"), "color") != "color":
            mode |= layout.TEX_RAMP_ALPHA
        elements = _ramp_elements(node.child("elements"))
        depth = self._any_input(node, "factor", 0.5)
        for k in range(0, len(elements), 2):
            self._append(layout.TEX_RAMP_DATA, params=np.concatenate(elements[k : k + 2]))
        self._append(layout.TEX_RAMP, mode=mode, image=len(elements))
        return depth

    def _math(self, node: Node) -> int:
        node.check_keys({"type", "operation", "clamp", "use clamp", "a", "b", "c"})
        name = node.string("operation", "add").lower().replace("_", " ")
        name = MATH_ALIASES.get(name, name)
        if name not in MATH_OPERATIONS:
            node.child("operation").fail(
                f"unknown math operation '{name}' (supported: {', '.join(MATH_OPERATIONS)})"
            )
        operation, operands = MATH_OPERATIONS[name]
        clamp_key = "use clamp" if node.has("use clamp") else "clamp"
        mode = operation | layout.TEX_MATH_CLAMP * node.boolean(clamp_key, False)
        # Blender's three Value inputs default to 0.5; an operation reads only its operands
        depth = self._inputs(
            *(lambda key=key: self._any_input(node, key, 0.5) for key in "abc"[:operands])
        )
        self._append(layout.TEX_MATH, mode=mode, image=operands)
        return depth

    def _white_noise(self, node: Node) -> int:
        node.check_keys({"type", "dimensions", "output", "w", "vector", "mapping"})
        dimensions = node.integer("dimensions", 3)
        if not 1 <= dimensions <= 4:
            node.child("dimensions").fail(f"dimensions must be 1, 2, 3 or 4, got {dimensions}")
        mode = dimensions
        mode |= layout.TEX_WHITE_NOISE_COLOR * (
            _output(node, ("float", "value", "color"), "color") == "color"
        )
        # Cycles' White Noise has no default coordinates: an unlinked vector is (0, 0, 0)
        depth = self._inputs(
            lambda: self._point_input(node),
            lambda: self._any_input(node, "w", 0.0),
        )
        self._append(layout.TEX_WHITE_NOISE, mode=mode)
        return depth

    def _point_input(self, node: Node) -> int:
        """White noise's vector: a vector node, else (0, 0, 0) (through a mapping if given)."""
        vector = node.get("vector")
        if vector is not None and vector.is_dict():
            return self._vector_input(node, "generated")
        self._append(layout.TEX_CONSTANT, params=np.zeros(3))
        mapping = node.get("mapping")
        if mapping is not None:
            mapping.check_keys({"type", "transform", "vector type"})
            self._mapping(mapping)
        return 1

    def _wave(self, node: Node) -> int:
        node.check_keys(
            {
                "type",
                "wave type",
                "direction",
                "bands direction",
                "rings direction",
                "profile",
                "scale",
                "distortion",
                "detail",
                "detail scale",
                "detail roughness",
                "phase offset",
                "output",
                "vector",
                "mapping",
            }
        )
        wave_type = _choice(node, "wave type", "bands", WAVE_TYPES, "wave type")
        directions = WAVE_DIRECTIONS[wave_type]
        key = "direction" if node.has("direction") else f"{wave_type} direction"
        direction = _choice(node, key, "x", directions, "wave direction")
        profile = _choice(node, "profile", "sine", WAVE_PROFILES, "wave profile")
        _output(node, ("color", "float", "fac"), "color")  # the same value either way
        mode = WAVE_TYPES[wave_type] | directions[direction] << 1 | WAVE_PROFILES[profile] << 3
        depth = self._inputs(
            lambda: self._vector_input(node, "generated"),
            lambda: self._any_input(node, "scale", 5.0),
            lambda: self._any_input(node, "distortion", 0.0),
            lambda: self._any_input(node, "detail", 2.0),
            lambda: self._any_input(node, "detail scale", 1.0),
            lambda: self._any_input(node, "detail roughness", 0.5),
            lambda: self._any_input(node, "phase offset", 0.0),
        )
        self._append(layout.TEX_WAVE, mode=mode)
        return depth

    def _brick(self, node: Node) -> int:
        node.check_keys(
            {
                "type",
                "offset",
                "offset frequency",
                "squash",
                "squash frequency",
                "color1",
                "color2",
                "mortar",
                "scale",
                "mortar size",
                "mortar smooth",
                "bias",
                "brick width",
                "row height",
                "output",
                "vector",
                "mapping",
            }
        )
        offset = _plain_number(node, "offset", 0.5)
        squash = _plain_number(node, "squash", 1.0)
        frequencies = []
        for key in ("offset frequency", "squash frequency"):
            value = node.integer(key, 2)
            if not 1 <= value <= 99:
                node.child(key).fail(f"{key} must be an integer in [1, 99], got {value}")
            frequencies.append(value)
        output = _output(node, ("color", "float", "fac"), "color")
        depth = self._inputs(
            lambda: self._vector_input(node, "generated"),
            lambda: self._any_input(node, "color1", 0.8),
            lambda: self._any_input(node, "color2", 0.2),
            lambda: self._any_input(node, "mortar", 0.0),
            lambda: self._any_input(node, "scale", 5.0),
            lambda: self._any_input(node, "mortar size", 0.02),
            lambda: self._any_input(node, "mortar smooth", 0.1),
            lambda: self._any_input(node, "bias", 0.0),
            lambda: self._any_input(node, "brick width", 0.5),
            lambda: self._any_input(node, "row height", 0.25),
        )
        mode = layout.TEX_BRICK_FAC * (output != "color")
        params = [offset, frequencies[0], squash, frequencies[1]]
        self._append(layout.TEX_BRICK, mode=mode, params=params)
        return depth

    def _separate(self, node: Node) -> int:
        node.check_keys({"type", "input", "color", "vector", "mode", "component"})
        mode = node.string("mode", "rgb").lower()
        if mode not in SEPARATE_MODES:
            node.child("mode").fail(
                f"unknown separate mode '{mode}' (supported: {', '.join(SEPARATE_MODES)})"
            )
        names = SEPARATE_COMPONENTS[mode]
        component = node.string("component", next(iter(names))).lower()
        if component not in names:
            node.child("component").fail(
                f"unknown component '{component}' for mode {mode} (supported: {', '.join(names)})"
            )
        key = next((k for k in ("input", "color", "vector") if node.has(k)), "input")
        value = node.get(key)
        if value is not None and value.is_dict() and value.string("type") in VECTOR_TYPES:
            depth = self._vector(value, "generated")  # Separate XYZ of a vector
        else:
            depth = self._any_input(node, key, 0.8)  # Blender's default color
        self._append(layout.TEX_SEPARATE, mode=names[component] | SEPARATE_MODES[mode] << 2)
        return depth

    def _vector_input(self, node: Node, default: str) -> int:
        """The texture's ``vector`` (else the default coordinates), through darts' ``mapping``
        when the texture has one. A plain list is the exporter's unlinked socket (its hidden
        default value, which Blender ignores): the default coordinates too."""
        vector = node.get("vector")
        if vector is not None and not vector.is_dict():
            vector = None
        depth = self._vector(vector, default) if vector is not None else self._coord(default)
        mapping = node.get("mapping")
        if mapping is not None:
            mapping.check_keys({"type", "transform", "vector type"})
            kind = mapping.string("type", "transform")
            if kind not in ("transform", "mapping"):
                mapping.child("type").fail(
                    f"unknown mapping type '{kind}' (supported: transform, mapping)"
                )
            self._mapping(mapping)
        return depth

    def _coord(self, coordinate: str) -> int:
        self._append(layout.TEX_COORD, mode=COORDINATES[coordinate])
        return 1

    def _vector(self, node: Node, default: str) -> int:
        if not node.is_dict():
            node.fail("expected a vector node: {'type': 'coord'} or {'type': 'mapping'}")
        kind = node.string("type")
        if kind == "coord":
            node.check_keys({"type", "coordinate"})
            coordinate = node.string("coordinate", "generated").lower()
            if coordinate not in COORDINATES:
                node.child("coordinate").fail(
                    f"texture coordinates '{coordinate}' are not supported (supported: "
                    f"{', '.join(COORDINATES)})"
                )
            return self._coord(coordinate)
        if kind == "mapping":
            node.check_keys({"type", "transform", "vector type", "vector"})
            inner = node.get("vector")
            depth = self._vector(inner, default) if inner is not None else self._coord(default)
            self._mapping(node)
            return depth
        node.child("type").fail(
            f"unknown vector node type '{kind}' (supported: {', '.join(VECTOR_TYPES)})"
        )

    def _mapping(self, node: Node) -> None:
        """A mapping node's matrix as kernels/textures.cl applies it: out = A v + b."""
        m = _matrix(node.child("transform"))
        vector_type = node.string("vector type", "point").lower()
        if vector_type not in MAPPING_TYPES:
            node.child("vector type").fail(
                f"unknown vector type '{vector_type}' (supported: {', '.join(MAPPING_TYPES)})"
            )
        mode = 0
        if vector_type == "texture":
            m = np.linalg.inv(m)
        elif vector_type == "vector":
            m = np.block([[m[:3, :3], np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]])
        elif vector_type == "normal":
            inverse_transpose = np.linalg.inv(m[:3, :3]).T
            m = np.eye(4)
            m[:3, :3] = inverse_transpose
            mode = layout.TEX_MAPPING_NORMALIZE
        self._append(layout.TEX_MAPPING, mode=mode, params=m[:3, :4])

    def _image(self, node: Node) -> int:
        node.check_keys(IMAGE_KEYS)
        depth = self._vector_input(node, "uv")
        projection = node.string("projection", "flat").lower()
        if projection != "flat":
            node.child("projection").fail(
                f"'{projection}' image projection is not supported (supported: flat)"
            )
        interpolation = node.string("interpolation", "linear").lower()
        if interpolation not in INTERPOLATIONS:
            node.child("interpolation").fail(
                f"unknown interpolation '{interpolation}' (supported: {', '.join(INTERPOLATIONS)})"
            )
        mode = layout.TEX_IMAGE_LINEAR * INTERPOLATIONS[interpolation]
        mode |= _extension(node)
        output = node.string("output", "color").lower()
        if output not in ("color", "alpha"):
            node.child("output").fail(f"unknown output '{output}' (supported: color, alpha)")
        if output == "alpha":
            mode |= layout.TEX_IMAGE_ALPHA
        raw = node.boolean("raw", False)
        image = self._load(node.child("filename"), raw)
        self.envmap_only.discard(image)
        self._append(layout.TEX_IMAGE, mode=mode, image=image)
        return depth

    def envmap_image(self, filename: Node, raw: bool) -> int:
        """Load an environment map's image. The envmap reads its own copy of the texels
        (pyrt/envmap.py device_data) and only the image's size from the table, so the table
        stores no texels for it unless an image node reads the same file."""
        known = len(self.images)
        image = self._load(filename, raw)
        if image >= known:  # first loaded here: no image node has it yet
            self.envmap_only.add(image)
        return image

    def _load(self, filename: Node, raw: bool) -> int:
        path = (self.scene_dir / filename.as_str()).resolve()
        key = (str(path), raw)
        if key not in self.image_index:
            self.image_index[key] = len(self.images)
            self.images.append(load_image(path, raw, filename))
        return self.image_index[key]

    # --- device data ---------------------------------------------------------------------
    def node_records(self) -> np.ndarray:
        out = np.zeros(max(len(self.nodes), 1), dtype=layout.TEXTURE_NODE)
        for i, record in enumerate(self.nodes):
            out[i] = record
        return out

    def image_records(self, compact: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(the image table, the texel buffer as float32 words): pyrt/texels.py pack."""
        return texels.pack(self.images, compact, sizes_only=self.envmap_only)

    @property
    def kernel_flags(self) -> set[str]:
        """The kernel flags of the node types the scene's graphs use (KERNEL_FLAGS): a scene
        without a Voronoi, fractal noise, Blackbody or Wavelength node compiles none of them."""
        kinds = {int(record["type"]) for record in self.nodes}
        return {flag for kind, flag in KERNEL_FLAGS.items() if kind in kinds}


# Inputs each node type pops off the stack.
_ARITY = {
    layout.TEX_CONSTANT: 0,
    layout.TEX_COORD: 0,
    layout.TEX_MAPPING: 1,
    layout.TEX_CHECKER: 3,
    layout.TEX_MARBLE: 3,
    layout.TEX_IMAGE: 1,
    layout.TEX_FRESNEL: 0,
    layout.TEX_FACING: 1,
    layout.TEX_MIX: 3,
    layout.TEX_CLAMP: 3,
    layout.TEX_NOISE: 5,
    layout.TEX_GRADIENT: 1,
    layout.TEX_RAMP: 1,  # and its data records
    layout.TEX_RAMP_DATA: 0,
    layout.TEX_MATH: 3,  # at most; the record's `image` holds the operation's count
    layout.TEX_WHITE_NOISE: 2,
    layout.TEX_WAVE: 7,
    layout.TEX_BRICK: 10,
    layout.TEX_SEPARATE: 1,
    layout.TEX_VORONOI: 9,
    layout.TEX_FRACTAL_NOISE: 9,
    layout.TEX_BLACKBODY: 1,
    layout.TEX_WAVELENGTH: 1,
    layout.TEX_WIREFRAME: 1,
    layout.TEX_LIGHT_PATH: 0,
    layout.TEX_VERTEX_COLOR: 0,
}

_PHASE2 = {
    "fresnel": TextureTable._fresnel,
    "facing": TextureTable._facing,
    "mix": TextureTable._mix,
    "clamp": TextureTable._clamp,
    "noise": TextureTable._noise,
    "gradient": TextureTable._gradient,
    "color ramp": TextureTable._color_ramp,
    "math": TextureTable._math,
    "white noise": TextureTable._white_noise,
    "wave": TextureTable._wave,
    "brick": TextureTable._brick,
    "separate": TextureTable._separate,
    "voronoi": TextureTable._voronoi,
    "musgrave": TextureTable._musgrave,
    "blackbody": TextureTable._blackbody,
    "wavelength": TextureTable._wavelength,
    "wireframe": TextureTable._wireframe,
    "light path": TextureTable._light_path,
    "vertex colors": TextureTable._vertex_colors,
}


def _choice(node: Node, key: str, default: str, table: dict, what: str) -> str:
    value = node.string(key, default).lower()
    if value not in table:
        node.child(key).fail(f"unknown {what} '{value}' (supported: {', '.join(table)})")
    return value


def _plain_number(node: Node, key: str, default: float) -> float:
    """A node property (not a socket): a number, or the exporter's color of equal parts."""
    value = node.get(key)
    if value is None:
        return default
    if value.is_dict():
        value.fail(f"'{key}' is a property of the node: give a number, not a texture")
    return float(_vector3(value)[0])


def _dimensions(node: Node) -> int:
    """A noise node's ``dimensions``: 1 to 4 (default 3)."""
    dimensions = node.integer("dimensions", 3)
    if not 1 <= dimensions <= 4:
        node.child("dimensions").fail(f"dimensions must be 1, 2, 3 or 4, got {dimensions}")
    return dimensions


def _socket_number(node: Node, key: str, default: float) -> float | None:
    """A socket's number (a number, or the exporter's color of equal parts), None where it is
    a texture."""
    value = node.get(key)
    if value is None:
        return default
    if value.is_dict():
        constant = _constant(value)
        return None if constant is None else float(constant[0])
    return float(_vector3(value)[0])


def cie_1931_table() -> np.ndarray:
    """Cycles' table for the Wavelength node: the CIE 1931 2 degree standard observer's color
    matching functions (x, y, z) from 380 to 780 nm by 5 nm, rounded to 4 decimals (equal to
    Cycles' cie_color_match), as float32 (81, 3)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # colour warns about optional plotting dependencies
        import colour
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    return np.round(cmfs[np.arange(380, 781, 5)], 4).astype(np.float32)


def xyz_to_rec709() -> np.ndarray:
    """CIE XYZ (D65) to linear Rec. 709, Blender's scene linear space: the inverse of the
    normalized primary matrix of the Rec. 709 primaries and the D65 white (colour-science;
    what Cycles takes from Blender's OpenColorIO config, to within 1e-7)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import colour
    space = colour.RGB_COLOURSPACES["ITU-R BT.709"]
    npm = colour.normalised_primary_matrix(space.primaries, space.whitepoint)
    return np.linalg.inv(npm)


def _vector3(node: Node) -> np.ndarray:
    """A number (as a gray) or a color of 3 components (of 4, the exporter's RGBA: alpha
    dropped)."""
    if node.is_list() and len(node.value) == 4:
        return np.array(node.floats(4)[:3])
    return node.as_vector(3)


def _output(node: Node, allowed: tuple[str, ...], default: str) -> str:
    output = node.string("output", default).lower()
    if output not in allowed:
        node.child("output").fail(f"unknown output '{output}' (supported: {', '.join(allowed)})")
    return output


def _ramp_elements(node: Node) -> list[np.ndarray]:
    """A color ramp's elements as (position, r, g, b, alpha), sorted by position (stably:
    Blender keeps them sorted; equal positions keep their order)."""
    if not node.is_list() or not 1 <= len(node.value) <= MAX_RAMP_ELEMENTS:
        node.fail(f"expected a list of 1 to {MAX_RAMP_ELEMENTS} color ramp elements")
    elements = []
    for item in node.items():
        item.check_keys({"position", "color", "alpha"})
        position = item.number("position")
        if not 0.0 <= position <= 1.0:
            item.child("position").fail(f"a position must be in [0, 1], got {position:g}")
        color = _vector3(item.child("color")) if item.has("color") else np.zeros(3)
        elements.append(np.array([position, *color, item.number("alpha", 1.0)]))
    return sorted(elements, key=lambda e: e[0])


def _constant(node: Node) -> np.ndarray | None:
    """The color of a ``constant`` texture (folded into the plain value), else None."""
    if node.string("type") != "constant":
        return None
    node.check_keys({"type", "color", "value"})
    key = "value" if node.has("value") else "color"
    return node.vector(key)


def _scale(node: Node, default: float) -> float:
    """A scale given as a number, a color of equal components (the exporter writes an
    unlinked float socket through its color converter) or a constant texture."""
    value = node.get("scale")
    if value is None:
        return default
    if value.is_dict():
        constant = _constant(value)
        if constant is None:
            value.fail("a textured scale is not supported (give a number)")
        return float(constant[0])
    return float(value.as_vector(3)[0])


def _extension(node: Node) -> int:
    given = [key for key in ("extension", "wrap mode x", "wrap mode y") if node.has(key)]
    modes = []
    for key in given:
        name = node.string(key)
        if name.lower() not in EXTENSIONS:
            node.child(key).fail(
                f"unknown extension mode '{name}' (supported: repeat, CLAMP, black)"
            )
        modes.append(EXTENSIONS[name.lower()])
    if len(set(modes)) > 1:
        node.child(given[-1]).fail("the extension modes of x and y must be the same")
    return modes[0] if modes else 0


def _matrix(node: Node) -> np.ndarray:
    """A 4x4 matrix: 16 numbers, 4 rows of 4, or a darts transform."""
    value = node.value
    if isinstance(value, list) and len(value) == 16 and not any(isinstance(v, list) for v in value):
        m = np.array(node.floats(16)).reshape(4, 4)
    elif isinstance(value, list) and len(value) == 4 and all(isinstance(v, list) for v in value):
        m = np.array([row.floats(4) for row in node.items()])
    else:
        return parse_transform(node)
    if not np.array_equal(m[3], [0.0, 0.0, 0.0, 1.0]):
        node.fail("the last row must be [0, 0, 0, 1] (projective transforms are not supported)")
    if abs(np.linalg.det(m[:3, :3])) < 1e-12:
        node.fail("the matrix is singular")
    return m


def texture_matrix(node: Node) -> np.ndarray:
    """A mapping's 4x4 ``transform`` as the texture nodes read it (for pyrt/scene.py's envmap)."""
    return _matrix(node)


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    """The exact sRGB transfer function (IEC 61966-2-1), inverted: encoded values to linear."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # colour warns about optional plotting dependencies
        import colour
    return np.asarray(colour.cctf_decoding(encoded, function="sRGB"))


def load_image(path: Path, raw: bool, where: Node) -> np.ndarray:
    """An image file as (H, W, 4) float32 RGBA, its bottom row first; 8- and 16-bit color
    channels sRGB-decoded unless ``raw``. Any failure is a SceneError at ``where``."""
    if not path.is_file():
        where.fail(f"cannot read the image '{path}': no such file")
    suffix = path.suffix.lower()
    try:
        if suffix == ".exr":
            rgba, encoded = _read_exr(path), False
        elif suffix == ".hdr":
            rgba, encoded = _read_hdr(path), False
        else:
            rgba, encoded = _read_ldr(path), True
    except Exception as exc:  # noqa: BLE001 - any reader's failure is the file's problem
        message = " ".join(str(exc).split()) or type(exc).__name__
        where.fail(f"cannot read the image '{path}': {message}")
    if not np.all(np.isfinite(rgba)):
        where.fail(f"the image '{path}' has non-finite texels")
    if encoded and not raw:
        rgba[..., :3] = srgb_decode(rgba[..., :3])
    return np.ascontiguousarray(rgba[::-1], dtype=np.float32)


def _read_ldr(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as image:
        image.load()
        if image.mode in ("I;16", "I;16B", "I;16L", "I"):
            gray = np.asarray(image, dtype=np.float64) / 65535.0
            return np.dstack([gray, gray, gray, np.ones_like(gray)])
        return np.asarray(image.convert("RGBA"), dtype=np.float64) / 255.0


def _read_exr(path: Path) -> np.ndarray:
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        channels = {
            name: np.asarray(ch.pixels, dtype=np.float64) for name, ch in f.channels().items()
        }
    if "RGBA" in channels:
        return channels["RGBA"]
    if "RGB" in channels:
        rgb = channels["RGB"]
        return np.dstack([rgb, np.ones(rgb.shape[:2])])
    for name in ("Y", "R"):
        if name in channels:
            gray = channels[name]
            return np.dstack([gray, gray, gray, np.ones_like(gray)])
    raise ValueError(f"no RGB, RGBA or Y channels (found {', '.join(channels)})")


def _read_hdr(path: Path) -> np.ndarray:
    try:
        import cv2
    except ImportError:
        raise ValueError(
            "Radiance .hdr images need OpenCV: pip install opencv-python-headless "
            '(or pip install ".[hdr]")'
        ) from None

    bgr = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if bgr is None:
        raise ValueError("not a Radiance HDR image OpenCV can read")
    rgb = bgr[..., ::-1].astype(np.float64)
    return np.dstack([rgb, np.ones(rgb.shape[:2])])


def texture_spaces(
    shapes: list, meshes: list, triangle_source: np.ndarray, world_offset=None
) -> tuple[np.ndarray, np.ndarray]:
    """The object spaces (layout.TEXTURE_SPACE) of the shapes, then of the meshes, and the
    space of every primitive as the kernels number them (shapes, then triangles in their
    device order; ``triangle_source`` maps that order to the meshes' triangles).

    ``world_offset`` (pyrt/flatten.py world_offset): the shapes and meshes are given moved by
    -world_offset, and so are the points the kernel maps (the shapes' transforms were moved
    with them, so their object spaces are unchanged); a mesh's object space, world space, maps
    the moved point p to p + world_offset."""
    spaces = np.zeros(max(len(shapes) + len(meshes), 1), dtype=layout.TEXTURE_SPACE)
    kinds = {
        layout.SHAPE_SPHERE: layout.SPACE_SPHERE,
        layout.SHAPE_QUAD: layout.SPACE_QUAD,
        layout.SHAPE_DISK: layout.SPACE_DISK,
    }
    for i, shape in enumerate(shapes):
        if shape.transform is not None:
            to_object, extent = np.linalg.inv(shape.transform), shape.object_extent
        else:  # a light's sphere: centred, unrotated
            to_object = np.eye(4)
            to_object[:3, 3] = -shape.center
            extent = np.full(3, shape.radius)
        _space(spaces[i], to_object, np.zeros(3), extent, kinds[shape.type])
    to_world = np.eye(4)
    if world_offset is not None:
        to_world[:3, 3] = world_offset
    for j, mesh in enumerate(meshes):
        lo, hi = mesh.positions.min(axis=0), mesh.positions.max(axis=0)
        centre = (lo + hi) / 2 + to_world[:3, 3]
        _space(spaces[len(shapes) + j], to_world, centre, (hi - lo) / 2, layout.SPACE_MESH)
    counts = np.array([len(mesh.indices) for mesh in meshes], dtype=np.int64)
    mesh_of = np.searchsorted(np.cumsum(counts), triangle_source, side="right")
    primitive = np.concatenate([np.arange(len(shapes)), len(shapes) + mesh_of]).astype(np.int32)
    return spaces, primitive if len(primitive) else np.zeros(1, dtype=np.int32)


def _space(
    record: np.void, to_object: np.ndarray, center: np.ndarray, half: np.ndarray, kind: int
) -> None:
    record["to_object"] = to_object[:3, :4].ravel()
    record["generated_center"] = center
    extent = 2.0 * np.asarray(half, dtype=np.float64)
    record["generated_scale"] = np.divide(1.0, extent, out=np.zeros(3), where=extent > 0)
    record["kind"] = kind
