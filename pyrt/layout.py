"""Struct layouts shared by Python and the OpenCL kernels: the one source of truth.

Every struct the host uploads is declared here once, as a numpy dtype made only of 4-byte
fields (float32, int32, uint32 and fixed arrays of them), so there is no padding to disagree
about. ``c_declarations()`` generates the matching C ``typedef struct`` text that is put in
front of the kernel sources; nothing in ``kernels/`` declares these structs by hand.
"""

from __future__ import annotations

import numpy as np

F = np.float32
I = np.int32  # noqa: E741
U = np.uint32

# Analytic shapes: spheres, quads (parallelograms) and disks (ellipses), in world space.
# Planar shapes are p = center + u * axis_u + v * axis_v; (u, v) are recovered from a hit point
# with the dual vectors dual_u, dual_v (dot(p - center, dual_u) = u), so any affine transform
# of the darts shape is exact. A quad covers |u|, |v| <= 1/2, a disk u^2 + v^2 <= 1.
SHAPE = np.dtype(
    [
        ("type", I),  # SHAPE_SPHERE, SHAPE_QUAD, SHAPE_DISK
        ("material", I),
        ("light", I),  # index into the light array, -1 if not emissive
        ("flags", I),
        ("center", F, 3),
        ("radius", F),  # spheres
        ("axis_u", F, 3),
        ("area", F),
        ("axis_v", F, 3),
        ("pad0", F),
        ("normal", F, 3),
        ("pad1", F),
        ("dual_u", F, 3),
        ("pad2", F),
        ("dual_v", F, 3),
        ("pad3", F),
    ]
)

# A triangle's shading record: one packed word, `info` (the low TRI_INDEX_BITS bits hold the
# material index, or for an emissive triangle (TRI_EMISSIVE) its light index, whose light
# record names the material; the bits above are TRI_* flags), and the shading normals of its
# three corners where TRI_HAS_NORMALS, each a unit vector in 32 bits (two snorm16 octahedral
# coordinates: pyrt/flatten.py octahedral_encode, kernels/common.h octahedral_decode). The
# device keeps it in the triangle's block, in rows after its corners' positions
# (pyrt/flatten.py triangle_blocks, kernels/scene.cl corner_row), so that a hit's shading
# reads memory next to what its intersection test just read, and no vertex indices. 16 bytes:
# it counts against the mesh memory budget (issue 5).
TRIANGLE = np.dtype([("info", I), ("normal", U, 3)])

# Wide BVH node: the boxes of up to `width` children, component-major (lo[axis][slot]), so
# the kernel tests a ray against all of them with one vector operation per slab plane (what a
# CPU's SIMD units do for a single ray; children's boxes live in the parent, one fetch per
# step). child[i] is a node index when count[i] == 0, else the first entry of a leaf's
# primitive range in the primitive index array (or its first triangle, when count[i] carries
# LEAF_TRIANGLE_RUN); count[i] < 0 marks an empty slot, whose box
# is (+inf, -inf) so that every ray misses it. pyrt/bvh.py picks the width per scene; the
# kernel is built for that one (BVH_WIDTH, and BVHNode is BVHNode4 or BVHNode8).
BVH_WIDTHS = (4, 8)


def bvh_node(width: int) -> np.dtype:
    return np.dtype(
        [
            ("lo", F, (3, width)),
            ("hi", F, (3, width)),
            ("child", I, width),
            ("count", I, width),
        ]
    )


MATERIAL = np.dtype(
    [
        ("type", I),
        ("flags", I),
        ("medium_inside", I),
        ("distribution", I),  # microfacet materials: MICROFACET_GGX or MICROFACET_BECKMANN
        ("color", F, 3),  # albedo, tint or emitted radiance
        ("exponent", F),  # phong and blinn-phong
        ("color2", F, 3),  # dielectric transmittance tint
        ("ior", F),  # dielectric index of refraction
        ("eta", F, 3),  # conductor: complex index of refraction eta + i k
        ("roughness", F),  # darts metal: fuzz radius
        ("k", F, 3),
        ("alpha_u", F),  # GGX alpha along the tangent
        ("tangent_rotation", F),  # anisotropic microfacets: radians about the normal
        ("pad1", F, 2),
        ("alpha_v", F),  # GGX alpha along the bitangent
        # Textured parameters (pyrt/textures.py, kernels/textures.cl): the root node of the
        # texture that replaces the field at a hit, -1 where the field is a constant; indexed
        # by TEXTURED_COLOR, TEXTURED_COLOR2, TEXTURED_ROUGHNESS, TEXTURED_FACTOR
        ("texture", I, 4),
        # Composite materials (mix, add: pyrt/materials.py), resolved to one of their two
        # children at each vertex (kernels/bsdf.cl resolve_material)
        ("child", I, 2),  # material indices of a and b
        ("factor", F),  # mix: the weight of b
        ("factor_ior", F),  # mix: > 0 makes the weight of b the Fresnel reflectance for this IOR
        # Normal and bump maps (pyrt/materials.py, kernels/path.cl perturbed_normal): PERTURB_*;
        # the root texture nodes by PERTURB_SLOT_* (-1: the constant in perturb_params), and
        # perturb_params: the constant normal map color (0-2), strength (3), bump distance (4),
        # its sign (5: -1 for invert)
        ("perturb", I),
        ("perturb_texture", I, 3),
        ("perturb_params", F, 8),
    ]
)

# One node of a texture graph (pyrt/textures.py). A graph is stored in post order, so the
# nodes of any node's subgraph are the `size` nodes that end at it; kernels/textures.cl
# evaluates them in that order with a stack of values: each node pops its inputs (pushed by
# the nodes before it) and pushes its result. `mode` and `image` mean what the type says
# (pyrt/textures.py); params: constant: its color; mapping: a 3x4 matrix, row major;
# checker and marble: params[0] is the scale; fresnel: params[0] the ior; color ramp: `image`
# is its element count; a TEX_RAMP_DATA record: two elements as (position, r, g, b, alpha);
# wavelength: `image` is the CIE 1931 table (an image of 81 texels, x, y, z), params the XYZ to
# RGB matrix, row major.
TEXTURE_NODE = np.dtype(
    [
        ("type", I),  # TEX_*
        ("mode", I),
        ("image", I),  # image textures: index into the image table
        ("size", I),  # nodes in this node's subgraph, itself included
        ("params", F, 12),
    ]
)

# An image of a scene's textures: its texels in one buffer, row by row from the bottom row up
# (Blender's y = 0 is the image's bottom), starting at `offset` 32-bit words, stored as
# `format` says (TEXEL_*, pyrt/texels.py).
TEXTURE_IMAGE = np.dtype([("offset", I), ("width", I), ("height", I), ("format", I)])

# The object space of a primitive, for texture coordinates (one per shape and per mesh):
# object = to_object (3x4, row major) applied to the world position; generated = (object -
# generated_center) * generated_scale + 0.5, the object's bounding box mapped onto [0, 1]^3
# (an axis along which the object is flat has scale 0: generated 0.5).
TEXTURE_SPACE = np.dtype(
    [
        ("to_object", F, 12),
        ("generated_center", F, 3),
        ("kind", I),  # SPACE_SPHERE, SPACE_QUAD, SPACE_DISK, SPACE_MESH: how uvs are made
        ("generated_scale", F, 3),
        ("pad", F),
    ]
)

# One light of any kind. Area lights name their primitive; point, spot and sun lights carry
# their own geometry. pmf is the probability that light selection picks this light.
LIGHT = np.dtype(
    [
        ("type", I),
        ("primitive", I),  # shape index, or triangle index for LIGHT_TRIANGLE
        ("material", I),  # LIGHT_TRIANGLE: the triangle's material (its info holds the light)
        ("pad0", I),
        ("radiance", F, 3),  # area and sphere lights: L; point/spot: intensity I; sun: L or E
        ("pmf", F),
        ("position", F, 3),
        ("radius", F),
        ("direction", F, 3),  # spot axis / direction light travels for the sun
        ("cos_cutoff", F),
        ("cos_angle", F),  # sun: cos of the half-angle of its disk
        ("blur_width", F),  # spot: (1 - cos_cutoff) * blur
        ("one_minus_cos_angle", F),  # sun: 1 - cos_angle, computed in double (tiny suns)
        # area lights of a textured emission color: its root texture node, else -1
        # (kernels/lights.cl light_radiance_at)
        ("emission_texture", I),
    ]
)

# A homogeneous medium (pyrt/media.py, kernels/media.cl): absorption, scattering and the
# majorant sigma_maj = sigma_a + sigma_s + sigma_n (sigma_n: null scattering), per scene unit.
MEDIUM = np.dtype(
    [
        ("sigma_s", F, 3),
        ("g", F),  # Henyey-Greenstein asymmetry (0: isotropic)
        ("sigma_a", F, 3),
        ("scatters", I),  # any sigma_s > 0; else the medium only attenuates
        ("sigma_maj", F, 3),
        ("has_null", I),  # any null scattering: free flights sample null collisions
    ]
)

# Per-pixel running statistics (Welford): sample count, mean and M2 of the RGB estimate.
# Welford statistics of one pixel's samples. The mean is a float-float pair (mean + mean_lo,
# Neumaier's compensated sum): samples 1e4 +- 1e-3 then keep their variance in float32, where
# plain Welford loses 2e-4 of it, and a first sample of 1e6 before 1e-3s costs nothing
# (tests/test_adaptive.py).
PIXEL_STATS = np.dtype(
    [
        ("mean", F, 3),
        ("count", F),
        ("m2", F, 3),
        ("dropped", F),  # NaN/Inf samples detected and left out
        ("mean_lo", F, 3),  # the low part of the mean
    ]
)

# Uniform parameters of one render.
CAMERA = np.dtype(
    [
        ("origin", F, 3),
        ("lens_radius", F),
        ("right", F, 3),  # camera-to-world x axis
        ("focus_distance", F),
        ("up", F, 3),
        ("tan_half_fov", F),
        ("forward", F, 3),  # the direction the camera looks (its local -z)
        ("aspect", F),
        ("width", I),
        ("height", I),
        ("aperture_blades", I),  # < 3: a round aperture
        ("aperture_rotation", F),  # radians
        ("aperture_ratio", F),  # Blender's anamorphic ratio: lens x is divided by it
        ("medium", I),  # the medium around the camera (the world medium); -1: vacuum
        ("pad", F, 2),
    ]
)

# Enumerations shared with the kernels (emitted as #defines).
SHAPE_SPHERE, SHAPE_QUAD, SHAPE_DISK = 0, 1, 2
MAT_DIFFUSE, MAT_METAL, MAT_DIELECTRIC, MAT_PHONG, MAT_BLINN_PHONG, MAT_EMISSION = range(6)
MAT_CONDUCTOR, MAT_ROUGH_CONDUCTOR, MAT_TRANSPARENT = 6, 7, 8
MAT_ROUGH_DIELECTRIC, MAT_THIN_DIELECTRIC, MAT_MIX, MAT_ADD = 9, 10, 11, 12
MICROFACET_GGX, MICROFACET_BECKMANN = 0, 1
LIGHT_SHAPE, LIGHT_TRIANGLE, LIGHT_POINT, LIGHT_SPOT, LIGHT_SUN = range(5)
LIGHT_ENVMAP = 5  # the background's environment map (pyrt/envmap.py)
TRI_INDEX_BITS = 27
TRI_INDEX_MASK = (1 << TRI_INDEX_BITS) - 1
TRI_HAS_NORMALS, TRI_HAS_UVS, TRI_EMISSIVE = (1 << (TRI_INDEX_BITS + k) for k in range(3))
# A BVH leaf slot whose count carries this bit holds only triangles, and its child is the first
# of them in the triangle array (they are consecutive there: pyrt/flatten.py _leaf_order),
# so the kernel skips the primitive index for it.
LEAF_TRIANGLE_RUN = 1 << 24
# Texture nodes (pyrt/textures.py) and what their `mode` selects.
TEX_CONSTANT, TEX_COORD, TEX_MAPPING, TEX_CHECKER, TEX_MARBLE, TEX_IMAGE = range(6)
# phase 2: view-dependent inputs, color and number operations, procedural patterns; a color
# ramp's elements follow its factor as TEX_RAMP_DATA records (two elements each), which the
# kernel skips
(
    TEX_FRESNEL,
    TEX_FACING,
    TEX_MIX,
    TEX_CLAMP,
    TEX_NOISE,
    TEX_GRADIENT,
    TEX_RAMP,
    TEX_RAMP_DATA,
) = range(6, 14)
# phase 3: Blender's Math node (its operand count in `image`: 1 to 3), White Noise, Wave and
# Brick textures, Separate Color / XYZ
TEX_MATH, TEX_WHITE_NOISE, TEX_WAVE, TEX_BRICK, TEX_SEPARATE = range(14, 19)
# phase 4: the Voronoi Texture, the Noise Texture of any type with all its sockets as inputs
# (Blender 4.1+'s noise types, and the old Musgrave Texture), Blackbody and Wavelength; each
# compiled only where a scene has one (kernel flags HAS_TEX_VORONOI, HAS_TEX_FRACTAL_NOISE,
# HAS_TEX_BLACKBODY, HAS_TEX_WAVELENGTH)
TEX_VORONOI, TEX_FRACTAL_NOISE, TEX_BLACKBODY, TEX_WAVELENGTH = range(19, 23)
# phase 5: Blender's Wireframe (kernel flag HAS_TEX_WIREFRAME: the Surface then keeps its
# primitive)
TEX_WIREFRAME = 23
# Blender's Light Path (kernel flag HAS_TEX_LIGHT_PATH: the Surface then keeps the path's depth,
# whether a shadow ray evaluates it, the kind of the ray and its length); mode: the output. The
# ray kinds DIFFUSE..VOLUME are bit (mode - TEX_LIGHT_PATH_DIFFUSE) of Surface.ray_kind
TEX_LIGHT_PATH = 24
TEX_LIGHT_PATH_CAMERA, TEX_LIGHT_PATH_SHADOW, TEX_LIGHT_PATH_DEPTH = range(3)
TEX_LIGHT_PATH_DIFFUSE, TEX_LIGHT_PATH_GLOSSY, TEX_LIGHT_PATH_SINGULAR = range(3, 6)
TEX_LIGHT_PATH_REFLECT, TEX_LIGHT_PATH_TRANSMIT, TEX_LIGHT_PATH_VOLUME = range(6, 9)
TEX_LIGHT_PATH_LENGTH = 9
# the bounces by kind (Cycles' counters): byte (mode - TEX_LIGHT_PATH_DIFFUSE_DEPTH) of
# Surface.path_counts
TEX_LIGHT_PATH_DIFFUSE_DEPTH, TEX_LIGHT_PATH_GLOSSY_DEPTH = 10, 11
TEX_LIGHT_PATH_TRANSMISSION_DEPTH, TEX_LIGHT_PATH_TRANSPARENT_DEPTH = 12, 13
# Blender's Color Attribute (Vertex Color) node (kernel flag HAS_TEX_VERTEX_COLOR: the Surface
# then keeps its primitive); image: the scene's corner colors (TextureTable.vertex_colors)
TEX_VERTEX_COLOR = 25
# voronoi: mode = dimensions (1 to 4) | feature << 3 | metric << 6 | output << 8 | normalize
TEX_VORONOI_F1, TEX_VORONOI_F2, TEX_VORONOI_SMOOTH_F1, TEX_VORONOI_EDGE, TEX_VORONOI_RADIUS = range(
    5
)
(
    TEX_VORONOI_EUCLIDEAN,
    TEX_VORONOI_MANHATTAN,
    TEX_VORONOI_CHEBYCHEV,
    TEX_VORONOI_MINKOWSKI,
) = range(4)
(
    TEX_VORONOI_OUT_DISTANCE,
    TEX_VORONOI_OUT_COLOR,
    TEX_VORONOI_OUT_POSITION,
    TEX_VORONOI_OUT_W,
    TEX_VORONOI_OUT_RADIUS,
) = range(5)
TEX_VORONOI_NORMALIZE = 1 << 11
# fractal noise: mode = noise type | TEX_FRACTAL_COLOR | TEX_FRACTAL_NORMALIZE | dimensions << 5
(
    TEX_NOISE_FBM,
    TEX_NOISE_MULTIFRACTAL,
    TEX_NOISE_RIDGED_MULTIFRACTAL,
    TEX_NOISE_HYBRID_MULTIFRACTAL,
    TEX_NOISE_HETERO_TERRAIN,
) = range(5)
TEX_FRACTAL_COLOR, TEX_FRACTAL_NORMALIZE = 8, 16
TEX_FRACTAL_DIMENSIONS_SHIFT = 5  # mode >> 5: the dimensions, 1 to 4
# math operations (mode & TEX_MATH_OP_MASK; textures.MATH_OPERATIONS names them) and use clamp
(
    TEX_MATH_ADD,
    TEX_MATH_SUBTRACT,
    TEX_MATH_MULTIPLY,
    TEX_MATH_DIVIDE,
    TEX_MATH_MULTIPLY_ADD,
    TEX_MATH_POWER,
    TEX_MATH_LOGARITHM,
    TEX_MATH_SQRT,
    TEX_MATH_INVERSE_SQRT,
    TEX_MATH_ABSOLUTE,
    TEX_MATH_EXPONENT,
    TEX_MATH_MINIMUM,
    TEX_MATH_MAXIMUM,
    TEX_MATH_LESS_THAN,
    TEX_MATH_GREATER_THAN,
    TEX_MATH_SIGN,
    TEX_MATH_COMPARE,
    TEX_MATH_SMOOTH_MIN,
    TEX_MATH_SMOOTH_MAX,
    TEX_MATH_ROUND,
    TEX_MATH_FLOOR,
    TEX_MATH_CEIL,
    TEX_MATH_TRUNC,
    TEX_MATH_FRACT,
    TEX_MATH_MODULO,
    TEX_MATH_FLOORED_MODULO,
    TEX_MATH_WRAP,
    TEX_MATH_SNAP,
    TEX_MATH_PINGPONG,
    TEX_MATH_SINE,
    TEX_MATH_COSINE,
    TEX_MATH_TANGENT,
    TEX_MATH_ARCSINE,
    TEX_MATH_ARCCOSINE,
    TEX_MATH_ARCTANGENT,
    TEX_MATH_ARCTAN2,
    TEX_MATH_SINH,
    TEX_MATH_COSH,
    TEX_MATH_TANH,
    TEX_MATH_RADIANS,
    TEX_MATH_DEGREES,
) = range(41)
TEX_MATH_OP_MASK, TEX_MATH_CLAMP = 0xFF, 0x100
# white noise: mode = dimensions (1 to 4) | TEX_WHITE_NOISE_COLOR
TEX_WHITE_NOISE_COLOR = 8
# wave: mode = type | direction << 1 | profile << 3
TEX_WAVE_BANDS, TEX_WAVE_RINGS = 0, 1
TEX_WAVE_X, TEX_WAVE_Y, TEX_WAVE_Z, TEX_WAVE_DIAGONAL = range(4)  # rings: 3 is spherical
TEX_WAVE_SINE, TEX_WAVE_SAW, TEX_WAVE_TRIANGLE = range(3)
# brick: mode = TEX_BRICK_FAC for the fac output (else the color); params: offset, offset
# frequency, squash, squash frequency
TEX_BRICK_FAC = 1
# separate: mode = component (0 to 2) | conversion << 2
TEX_SEPARATE_RGB, TEX_SEPARATE_HSV, TEX_SEPARATE_HSL = range(3)
# mix blend types (mode & TEX_MIX_BLEND_MASK) and flags
(
    TEX_BLEND_MIX,
    TEX_BLEND_ADD,
    TEX_BLEND_MULTIPLY,
    TEX_BLEND_SUBTRACT,
    TEX_BLEND_SCREEN,
    TEX_BLEND_DIVIDE,
    TEX_BLEND_DIFFERENCE,
    TEX_BLEND_EXCLUSION,
    TEX_BLEND_DARKEN,
    TEX_BLEND_LIGHTEN,
    TEX_BLEND_OVERLAY,
    TEX_BLEND_DODGE,
    TEX_BLEND_BURN,
    TEX_BLEND_SOFT_LIGHT,
    TEX_BLEND_LINEAR_LIGHT,
    TEX_BLEND_HUE,
    TEX_BLEND_SATURATION,
    TEX_BLEND_VALUE,
    TEX_BLEND_COLOR,
) = range(19)
TEX_MIX_BLEND_MASK, TEX_MIX_CLAMP_FACTOR, TEX_MIX_CLAMP_RESULT = 0xFF, 0x100, 0x200
TEX_CLAMP_RANGE = 1  # clamp type range: min and max swap where min > max
TEX_NOISE_COLOR, TEX_NOISE_NORMALIZE = 1, 2
(
    TEX_GRADIENT_LINEAR,
    TEX_GRADIENT_QUADRATIC,
    TEX_GRADIENT_EASING,
    TEX_GRADIENT_DIAGONAL,
    TEX_GRADIENT_SPHERICAL,
    TEX_GRADIENT_QUADRATIC_SPHERE,
    TEX_GRADIENT_RADIAL,
) = range(7)
TEX_RAMP_CONSTANT, TEX_RAMP_LINEAR, TEX_RAMP_EASE = range(3)  # mode & 3
TEX_RAMP_ALPHA = 4  # output the alpha (the exporter's "float"), not the color
COORD_UV, COORD_GENERATED, COORD_OBJECT, COORD_WORLD, COORD_NORMAL = range(5)
TEX_IMAGE_LINEAR, TEX_IMAGE_CLAMP, TEX_IMAGE_BLACK, TEX_IMAGE_ALPHA = 1, 2, 4, 8
# texel formats (pyrt/texels.py): format & TEXEL_FORMAT_MASK, TEXEL_SRGB the 8-bit decode table
TEXEL_RGBA32F, TEXEL_GRAY32F, TEXEL_RGBA8, TEXEL_GRAY8 = range(4)
TEXEL_FORMAT_MASK, TEXEL_SRGB = 3, 4
TEX_MAPPING_NORMALIZE = 1  # a normal mapping: the result is normalized
TEXTURED_COLOR, TEXTURED_COLOR2, TEXTURED_ROUGHNESS, TEXTURED_FACTOR = range(4)
TEXTURED_IOR = TEXTURED_FACTOR  # the dielectrics' ior: the slot of a mix's factor (no leaf has one)
PERTURB_NONE, PERTURB_NORMAL_MAP, PERTURB_BUMP_MAP = range(3)
PERTURB_SLOT_MAP, PERTURB_SLOT_STRENGTH, PERTURB_SLOT_DISTANCE = range(3)
SPACE_SPHERE, SPACE_QUAD, SPACE_DISK, SPACE_MESH = range(4)

ENUMS: dict[str, int] = {
    name: value
    for name, value in globals().items()
    if name.isupper()
    and name.split("_")[0]
    in (
        "SHAPE",
        "MAT",
        "LIGHT",
        "TRI",
        "LEAF",
        "MICROFACET",
        "TEX",
        "TEXEL",
        "COORD",
        "TEXTURED",
        "SPACE",
        "PERTURB",
    )
    and isinstance(value, int)
}

STRUCTS: dict[str, np.dtype] = {
    "Shape": SHAPE,
    **{f"BVHNode{w}": bvh_node(w) for w in BVH_WIDTHS},
    "Material": MATERIAL,
    "Light": LIGHT,
    "TextureNode": TEXTURE_NODE,
    "TextureImage": TEXTURE_IMAGE,
    "TextureSpace": TEXTURE_SPACE,
    "Medium": MEDIUM,
    "PixelStats": PIXEL_STATS,
    "Camera": CAMERA,
}

_C_TYPES = {np.dtype(np.float32): "float", np.dtype(np.int32): "int", np.dtype(np.uint32): "uint"}


def c_struct(name: str, dtype: np.dtype) -> str:
    """The C declaration of ``dtype``; fails on anything but packed 4-byte fields."""
    lines = [f"typedef struct {name} {{"]
    offset = 0
    for field in dtype.names or ():
        sub, field_offset = dtype.fields[field][:2]
        if field_offset != offset:
            raise ValueError(f"{name}.{field}: unexpected padding")
        base, shape = (sub.base, sub.shape) if sub.subdtype else (sub, ())
        if base not in _C_TYPES:
            raise ValueError(f"{name}.{field}: unsupported type {base}")
        dims = "".join(f"[{n}]" for n in shape)
        lines.append(f"    {_C_TYPES[base]} {field}{dims};")
        offset += sub.itemsize
    if offset != dtype.itemsize:
        raise ValueError(f"{name}: trailing padding")
    lines.append(f"}} {name};")
    return "\n".join(lines)


def c_declarations() -> str:
    defines = "\n".join(f"#define {name} {value}" for name, value in ENUMS.items())
    structs = "\n\n".join(c_struct(name, dtype) for name, dtype in STRUCTS.items())
    return defines + "\n\n" + structs + "\n"
