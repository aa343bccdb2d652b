"""Renders the reference tests/data/cycles_texture_nodes.npz with Blender's Cycles (run it with a
Python that has `pip install bpy`; the project's tests only read the file):

    python tests/data/cycles_texture_nodes.py tests/data/cycles_texture_nodes.npz

An orthographic camera looks down at an emission plane, one pixel per point of an N x N grid;
the plane's color is a texture node of exact inputs: the shading position is quantized to the
pixel's centre, q = (floor(N/2 P) + 1/2) / (N/2) (robust to Cycles' pixel jitter, filter width
0.01), so every pixel evaluates the node at a point pyrt can evaluate too. Math nodes take a =
3 qx, b = 3 qy, c = qx + 1, and on the "edge" grid a = floor(4 qx) / 2, b = floor(4 qy) / 2, c
= 0 (zero divisors, negative and zero logarithms, integer and fractional powers of negative
bases); White Noise, Wave, Brick, Noise (fBm, 3D) and Checker the vector (qx, qy, 0.3) (White
Noise's w = qx), Gradient (1.3 qx, qy, 0.3); Separate Color the color ((qx + 1) / 2, (qy + 1)
/ 2, 0.3); Voronoi the vector q and w = qx + qy / 16 (1D, 4D), every output its feature shows;
the Noise Texture's types (and Musgrave, as Blender 5 opens it: musgrave() below) q, in 1D,
2D and 4D also w = qx + qy / 16;
Blackbody the temperature 7500 + 7168 qx + 256 qy K, Wavelength 580 + 224 qx + 4 qy nm (exact
in float32); last, the Wireframe on two triangles that replace the plane, at the pixel
centres. The parameters go into the file as JSON ("cases"), with Blender's version, so
tests/test_texture_nodes.py builds the same nodes. Regenerating keeps every earlier case's
values bit for bit (checked when the phase 4 cases were added)."""

import json
import sys

import bpy
import numpy as np
from cycles_plane import EmissionPlane

N = 32
MATH = [
    "ADD", "SUBTRACT", "MULTIPLY", "DIVIDE", "MULTIPLY_ADD", "POWER", "LOGARITHM", "SQRT",
    "INVERSE_SQRT", "ABSOLUTE", "EXPONENT", "MINIMUM", "MAXIMUM", "LESS_THAN", "GREATER_THAN",
    "SIGN", "COMPARE", "SMOOTH_MIN", "SMOOTH_MAX", "ROUND", "FLOOR", "CEIL", "TRUNC", "FRACT",
    "MODULO", "FLOORED_MODULO", "WRAP", "SNAP", "PINGPONG", "SINE", "COSINE", "TANGENT",
    "ARCSINE", "ARCCOSINE", "ARCTANGENT", "ARCTAN2", "SINH", "COSH", "TANH", "RADIANS",
    "DEGREES",
]  # fmt: skip
WAVE_KEYS = ("wave type", "direction", "profile", "scale", "distortion", "detail",
             "detail scale", "detail roughness", "phase offset")  # fmt: skip
WAVES = [
    ("bands", "x", "sine", 5.0, 0.0, 2.0, 1.0, 0.5, 0.0),
    ("bands", "y", "saw", 3.0, 0.0, 2.0, 1.0, 0.5, 1.3),
    ("bands", "z", "triangle", 2.0, 0.0, 2.0, 1.0, 0.5, -0.7),
    ("bands", "diagonal", "sine", 4.0, 2.5, 3.0, 1.5, 0.6, 0.0),
    ("rings", "x", "triangle", 2.0, 1.0, 2.5, 2.0, 0.5, 0.4),
    ("rings", "y", "saw", 1.5, 0.0, 2.0, 1.0, 0.5, 0.0),
    ("rings", "z", "sine", 3.0, 4.0, 0.0, 0.8, 0.5, 2.0),
    ("rings", "spherical", "sine", 1.0, 1.5, 7.5, 1.0, 0.5, 0.0),
]
BRICKS = [
    # scale, mortar size, smooth, bias, width, height, offset, frequency, squash, frequency
    (5.0, 0.02, 0.1, 0.0, 0.5, 0.25, 0.5, 2, 1.0, 2),
    (3.0, 0.05, 0.0, 0.3, 0.7, 0.3, 0.25, 3, 0.6, 2),
    (2.0, 0.08, 1.0, -0.4, 0.4, 0.2, 1.0, 1, 2.0, 3),
    (7.0, 0.1, 0.5, 0.2, 0.3, 0.15, 0.7, 2, 1.5, 1),
]
BRICK_KEYS = ("scale", "mortar size", "mortar smooth", "bias", "brick width", "row height",
              "offset", "offset frequency", "squash", "squash frequency")  # fmt: skip
NOISES = [
    # scale, detail, roughness, distortion, lacunarity, normalize
    (5.0, 2.0, 0.5, 0.0, 2.0, True),
    (2.5, 3.4, 0.7, 0.8, 2.0, True),
    (1.0, 0.0, 0.5, 0.0, 2.0, False),
    (1.5, 4.5, 0.6, -0.4, 2.5, True),
]
NOISE_KEYS = ("scale", "detail", "roughness", "distortion", "lacunarity", "normalize")
GRADIENTS = ["linear", "quadratic", "easing", "diagonal", "spherical", "quadratic sphere", "radial"]
CHECKER_SCALES = [5.0, 3.0, 1.7]
BRICK_COLORS = {"color1": [0.9, 0.3, 0.1], "color2": [0.1, 0.4, 0.8], "mortar": [0.05, 0.05, 0.02]}
# Voronoi (pyrt's keys, the exporter's spelling; Blender's defaults where a key is absent:
# scale 5, randomness 1, smoothness 1, exponent 0.5, detail 0, roughness 0.5, lacunarity 2,
# normalize false, metric euclidean); 1D and 4D take w = qx + qy / 16
VORONOIS = [
    {"dimensions": 3, "feature": "f1", "distance": "euclidean", "scale": 5.0},
    {"dimensions": 3, "feature": "f2", "distance": "manhattan", "scale": 3.0, "randomness": 0.8},
    {"dimensions": 3, "feature": "smooth f1", "distance": "chebychev", "scale": 4.0,
     "smoothness": 0.7},
    {"dimensions": 3, "feature": "f1", "distance": "minkowski", "exponent": 1.5, "scale": 2.5,
     "randomness": 0.6},
    {"dimensions": 3, "feature": "distance to edge", "scale": 4.0, "randomness": 0.9},
    {"dimensions": 3, "feature": "n sphere radius", "scale": 3.5},
    {"dimensions": 3, "feature": "f1", "scale": 2.0, "detail": 2.5, "roughness": 0.6,
     "lacunarity": 2.2, "normalize": True},
    {"dimensions": 3, "feature": "f2", "scale": 2.0, "randomness": 0.7, "detail": 1.0,
     "normalize": True},
    {"dimensions": 3, "feature": "smooth f1", "scale": 3.0, "smoothness": 0.4, "detail": 1.7,
     "lacunarity": 1.8},
    {"dimensions": 3, "feature": "distance to edge", "scale": 2.0, "detail": 2.3,
     "roughness": 0.55, "lacunarity": 2.1, "normalize": True},
    {"dimensions": 2, "feature": "f1", "distance": "euclidean", "scale": 5.0},
    {"dimensions": 2, "feature": "f2", "distance": "minkowski", "exponent": 0.8, "scale": 4.0},
    {"dimensions": 2, "feature": "smooth f1", "distance": "manhattan", "scale": 3.0,
     "randomness": 0.8},
    {"dimensions": 2, "feature": "distance to edge", "scale": 5.0},
    {"dimensions": 2, "feature": "n sphere radius", "scale": 4.0, "randomness": 0.7},
    {"dimensions": 2, "feature": "f1", "distance": "chebychev", "scale": 3.0, "detail": 3.0,
     "roughness": 0.7, "normalize": True},
    {"dimensions": 1, "feature": "f1", "scale": 3.0},
    {"dimensions": 1, "feature": "f2", "scale": 2.0, "randomness": 0.8},
    {"dimensions": 1, "feature": "smooth f1", "scale": 4.0, "smoothness": 0.5},
    {"dimensions": 1, "feature": "distance to edge", "scale": 3.0},
    {"dimensions": 1, "feature": "n sphere radius", "scale": 5.0},
    {"dimensions": 1, "feature": "f1", "scale": 2.0, "detail": 2.0, "normalize": True},
    {"dimensions": 4, "feature": "f1", "distance": "euclidean", "scale": 2.0},
    {"dimensions": 4, "feature": "f2", "distance": "manhattan", "scale": 2.5},
    {"dimensions": 4, "feature": "smooth f1", "scale": 2.0, "smoothness": 0.6},
    {"dimensions": 4, "feature": "distance to edge", "scale": 3.0},
    {"dimensions": 4, "feature": "n sphere radius", "scale": 2.0},
]  # fmt: skip
VORONOI_SOCKETS = ("scale", "randomness", "smoothness", "exponent", "detail", "roughness",
                   "lacunarity")  # fmt: skip
# Noise Texture types of Blender 4.1+ (3D, color output)
NOISE_TYPES = [
    {"noise type": "multifractal", "scale": 3.0, "detail": 2.0, "roughness": 0.5},
    {"noise type": "ridged multifractal", "scale": 2.5, "detail": 3.5, "roughness": 0.6,
     "lacunarity": 2.1, "offset": 1.0, "gain": 2.0},
    {"noise type": "hybrid multifractal", "scale": 2.0, "detail": 4.3, "roughness": 0.55,
     "lacunarity": 1.9, "offset": 0.3, "gain": 1.5},
    {"noise type": "hetero terrain", "scale": 4.0, "detail": 2.7, "roughness": 0.5,
     "offset": 0.5},
    {"noise type": "multifractal", "scale": 1.5, "detail": 5.5, "roughness": 0.4,
     "lacunarity": 2.5, "distortion": 0.6},
    {"noise type": "ridged multifractal", "scale": 3.0, "detail": 0.0, "offset": 0.8,
     "gain": 1.0},
    {"noise type": "hybrid multifractal", "scale": 3.0, "detail": 6.0, "roughness": 0.7,
     "offset": 0.0, "gain": 0.5, "distortion": -0.3},
    {"noise type": "fbm", "scale": 2.0, "detail": 3.0, "roughness": 0.5, "lacunarity": 3.0,
     "normalize": False},
]  # fmt: skip
NOISE_TYPE_SOCKETS = ("scale", "detail", "roughness", "lacunarity", "offset", "gain", "distortion")
# Blender 4.0's Musgrave Texture (3D) as pyrt reads the exporter's "musgrave" node; Blender
# 4.1+ opens such a node as a Noise Texture (versioning_replace_musgrave_texture_node), which
# musgrave() below builds the same way: the rendered reference is that Noise Texture's Fac
MUSGRAVES = [
    {"fractal type": "fbm", "scale": 3.0, "detail": 2.0, "dimension": 2.0, "lacunarity": 2.0},
    {"fractal type": "multifractal", "scale": 2.5, "detail": 0.6, "dimension": 1.0,
     "lacunarity": 2.0},
    {"fractal type": "ridged multifractal", "scale": 2.0, "detail": 4.0, "dimension": 1.0,
     "lacunarity": 2.2, "offset": 1.0, "gain": 2.0},
    {"fractal type": "hybrid multifractal", "scale": 2.0, "detail": 3.5, "dimension": 0.5,
     "lacunarity": 2.0, "offset": 0.7, "gain": 1.0},
    {"fractal type": "hetero terrain", "scale": 3.0, "detail": 0.5, "dimension": 1.5,
     "lacunarity": 1.8, "offset": 0.5},
    {"fractal type": "fbm", "scale": 4.0, "detail": 0.4, "dimension": 0.0, "lacunarity": 2.0},
    {"fractal type": "multifractal", "scale": 2.0, "detail": 17.0, "dimension": 0.8,
     "lacunarity": 1.7},
]  # fmt: skip
MUSGRAVE_DEFAULTS = {"scale": 5.0, "detail": 2.0, "dimension": 2.0, "lacunarity": 2.0,
                     "offset": 0.0, "gain": 1.0}  # fmt: skip
# the Noise Texture in 1D, 2D and 4D (1D and 4D take w = qx + qy / 16), color output, and the
# Musgrave Texture in those dimensions
NOISE_DIMENSIONS = [
    {"dimensions": 1, "noise type": "fbm", "scale": 3.0, "detail": 2.0, "roughness": 0.5},
    {"dimensions": 1, "noise type": "fbm", "scale": 2.0, "detail": 3.4, "roughness": 0.6,
     "distortion": 0.7},
    {"dimensions": 1, "noise type": "ridged multifractal", "scale": 2.5, "detail": 3.0,
     "roughness": 0.6, "offset": 1.0, "gain": 2.0},
    {"dimensions": 2, "noise type": "fbm", "scale": 5.0, "detail": 2.0, "roughness": 0.5},
    {"dimensions": 2, "noise type": "fbm", "scale": 2.5, "detail": 4.5, "roughness": 0.7,
     "lacunarity": 2.0, "distortion": 0.8, "normalize": False},
    {"dimensions": 2, "noise type": "hybrid multifractal", "scale": 2.0, "detail": 4.3,
     "roughness": 0.55, "lacunarity": 1.9, "offset": 0.3, "gain": 1.5},
    {"dimensions": 2, "noise type": "hetero terrain", "scale": 4.0, "detail": 2.7,
     "roughness": 0.5, "offset": 0.5},
    {"dimensions": 4, "noise type": "fbm", "scale": 2.0, "detail": 2.0, "roughness": 0.5},
    {"dimensions": 4, "noise type": "fbm", "scale": 1.5, "detail": 3.5, "roughness": 0.6,
     "distortion": -0.5},
    {"dimensions": 4, "noise type": "multifractal", "scale": 2.0, "detail": 3.0,
     "roughness": 0.5},
    {"dimensions": 4, "noise type": "ridged multifractal", "scale": 3.0, "detail": 2.0,
     "roughness": 0.5, "offset": 0.8, "gain": 1.0},
]  # fmt: skip
# the Wireframe node on a mesh of two triangles (one of them very obtuse) in z = 0, replacing
# the plane; the value at the pixel centres (it reads the hit point, which no input quantizes)
WIREFRAME_TRIANGLES = [
    [[-0.95, -0.2, 0.0], [0.95, -0.2, 0.0], [0.0, 0.05, 0.0]],
    [[-0.9, 0.3, 0.0], [0.9, 0.3, 0.0], [0.0, 0.9, 0.0]],
]
WIREFRAME_SIZES = [0.1, 0.3]
MUSGRAVE_DIMENSIONS = [
    {"dimensions": 1, "fractal type": "fbm", "scale": 3.0, "detail": 2.0, "dimension": 2.0,
     "lacunarity": 2.0},
    {"dimensions": 2, "fractal type": "ridged multifractal", "scale": 2.0, "detail": 4.0,
     "dimension": 1.0, "lacunarity": 2.2, "offset": 1.0, "gain": 2.0},
    {"dimensions": 4, "fractal type": "hetero terrain", "scale": 2.0, "detail": 2.5,
     "dimension": 1.5, "lacunarity": 1.8, "offset": 0.5},
]  # fmt: skip


plane = EmissionPlane(N)
scene, tree, qx, qy = plane.scene, plane.tree, plane.qx, plane.qy
math = plane.math


def combine(x, y, z):
    node = tree.nodes.new("ShaderNodeCombineXYZ")
    plane.link_inputs(node, (x, y, z))
    return node.outputs[0]


q = combine(qx, qy, 0.3)


def render(socket):
    return plane.render(socket, "/tmp/cycles_texture_nodes.exr")


results = {}
grids = {
    "math": (math("MULTIPLY", qx, 3.0), math("MULTIPLY", qy, 3.0), math("ADD", qx, 1.0)),
    "math edge": (
        math("MULTIPLY", math("FLOOR", math("MULTIPLY", qx, 4.0)), 0.5),
        math("MULTIPLY", math("FLOOR", math("MULTIPLY", qy, 4.0)), 0.5),
        0.0,
    ),
}
for grid, operands in grids.items():
    node = tree.nodes.new("ShaderNodeMath")
    plane.link_inputs(node, operands)
    for op in MATH:
        node.operation = op
        results[f"{grid} {op.lower().replace('_', ' ')}"] = render(node.outputs[0])[..., 0]
for dimensions in (1, 2, 3, 4):
    node = tree.nodes.new("ShaderNodeTexWhiteNoise")
    node.noise_dimensions = f"{dimensions}D"
    if "Vector" in node.inputs:
        tree.links.new(q, node.inputs["Vector"])
    if "W" in node.inputs:
        tree.links.new(qx, node.inputs["W"])
    results[f"white noise {dimensions}"] = render(node.outputs["Color"])
for k, values in enumerate(WAVES):
    wave = dict(zip(WAVE_KEYS, values, strict=True))
    node = tree.nodes.new("ShaderNodeTexWave")
    node.wave_type = wave["wave type"].upper()
    if node.wave_type == "BANDS":
        node.bands_direction = wave["direction"].upper()
    else:
        node.rings_direction = wave["direction"].upper()
    node.wave_profile = {"sine": "SIN", "saw": "SAW", "triangle": "TRI"}[wave["profile"]]
    for key in WAVE_KEYS[3:]:
        node.inputs[key.title()].default_value = wave[key]
    tree.links.new(q, node.inputs["Vector"])
    results[f"wave {k}"] = render(node.outputs["Color"])[..., 0]
for k, values in enumerate(BRICKS):
    brick = dict(zip(BRICK_KEYS, values, strict=True))
    node = tree.nodes.new("ShaderNodeTexBrick")
    node.offset, node.offset_frequency = brick["offset"], brick["offset frequency"]
    node.squash, node.squash_frequency = brick["squash"], brick["squash frequency"]
    for key, color in BRICK_COLORS.items():
        node.inputs[key.title()].default_value = (*color, 1.0)
    for key in BRICK_KEYS[:6]:
        node.inputs[key.title()].default_value = brick[key]
    tree.links.new(q, node.inputs["Vector"])
    results[f"brick {k}"] = render(node.outputs["Color"])
    results[f"brick {k} fac"] = render(node.outputs["Fac"])[..., 0]
for k, values in enumerate(NOISES):
    noise = dict(zip(NOISE_KEYS, values, strict=True))
    node = tree.nodes.new("ShaderNodeTexNoise")
    node.noise_dimensions = "3D"
    node.normalize = noise["normalize"]
    for key in NOISE_KEYS[:5]:
        node.inputs[key.title()].default_value = noise[key]
    tree.links.new(q, node.inputs["Vector"])
    results[f"noise {k}"] = render(node.outputs["Color"])
for kind in GRADIENTS:
    node = tree.nodes.new("ShaderNodeTexGradient")
    node.gradient_type = kind.upper().replace(" ", "_")
    tree.links.new(combine(math("MULTIPLY", qx, 1.3), qy, 0.3), node.inputs[0])
    results[f"gradient {kind}"] = render(node.outputs["Fac"])[..., 0]
for k, scale in enumerate(CHECKER_SCALES):
    node = tree.nodes.new("ShaderNodeTexChecker")
    node.inputs["Color1"].default_value = (0.9, 0.3, 0.1, 1.0)
    node.inputs["Color2"].default_value = (0.1, 0.4, 0.8, 1.0)
    node.inputs["Scale"].default_value = scale
    tree.links.new(q, node.inputs["Vector"])
    results[f"checker {k}"] = render(node.outputs["Color"])
for mode in ("RGB", "HSV", "HSL"):
    color = combine(
        math("MULTIPLY", math("ADD", qx, 1.0), 0.5),
        math("MULTIPLY", math("ADD", qy, 1.0), 0.5),
        0.3,
    )
    node = tree.nodes.new("ShaderNodeSeparateColor")
    node.mode = mode
    tree.links.new(color, node.inputs["Color"])
    joined = tree.nodes.new("ShaderNodeCombineColor")  # its RGB mode: the components as r, g, b
    for k in range(3):
        tree.links.new(node.outputs[k], joined.inputs[k])
    results[f"separate {mode.lower()}"] = render(joined.outputs[0])
w = math("MULTIPLY_ADD", qy, 0.0625, qx)  # qx + qy / 16, exact
for k, voronoi in enumerate(VORONOIS):
    node = tree.nodes.new("ShaderNodeTexVoronoi")
    node.voronoi_dimensions = f"{voronoi['dimensions']}D"
    node.feature = voronoi["feature"].upper().replace(" ", "_")
    node.distance = voronoi.get("distance", "euclidean").upper()
    node.normalize = voronoi.get("normalize", False)
    for key in VORONOI_SOCKETS:
        if key in voronoi:
            node.inputs[key.title()].default_value = voronoi[key]
    if voronoi["dimensions"] != 1:
        tree.links.new(q, node.inputs["Vector"])
    if voronoi["dimensions"] in (1, 4):
        tree.links.new(w, node.inputs["W"])
    if voronoi["feature"] == "n sphere radius":
        results[f"voronoi {k} radius"] = render(node.outputs["Radius"])[..., 0]
        continue
    results[f"voronoi {k} distance"] = render(node.outputs["Distance"])[..., 0]
    if voronoi["feature"] == "distance to edge":
        continue
    results[f"voronoi {k} color"] = render(node.outputs["Color"])
    if voronoi["dimensions"] != 1:
        results[f"voronoi {k} position"] = render(node.outputs["Position"])
    if voronoi["dimensions"] in (1, 4):
        results[f"voronoi {k} w"] = render(node.outputs["W"])[..., 0]


def noise_node(noise):
    """A Noise Texture of pyrt's keys (3D unless "dimensions" says; 1D and 4D read w)."""
    dimensions = noise.get("dimensions", 3)
    node = tree.nodes.new("ShaderNodeTexNoise")
    node.noise_dimensions = f"{dimensions}D"
    node.noise_type = noise["noise type"].upper().replace(" ", "_")
    node.normalize = noise.get("normalize", True)
    for key in NOISE_TYPE_SOCKETS:
        if key in noise:
            node.inputs[key.title()].default_value = noise[key]
    if dimensions != 1:
        tree.links.new(q, node.inputs["Vector"])
    if dimensions in (1, 4):
        tree.links.new(w, node.inputs["W"])
    return node


for k, noise in enumerate(NOISE_TYPES):
    results[f"noise type {k}"] = render(noise_node(noise).outputs["Color"])


def musgrave(params):
    """The Noise Texture (and Math nodes) that Blender 4.1+ makes of a Musgrave Texture whose
    inputs are not linked (versioning_replace_musgrave_texture_node): its Fac socket."""
    m = {**MUSGRAVE_DEFAULTS, **params}
    kind = m["fractal type"]
    node = tree.nodes.new("ShaderNodeTexNoise")
    dimensions = m.get("dimensions", 3)
    node.noise_dimensions = f"{dimensions}D"
    node.noise_type = kind.upper().replace(" ", "_")
    node.normalize = False
    if dimensions != 1:
        tree.links.new(q, node.inputs["Vector"])
    if dimensions in (1, 4):
        tree.links.new(w, node.inputs["W"])
    fac, detail = node.outputs["Fac"], m["detail"]
    if detail < 1.0:
        if kind not in ("ridged multifractal", "hetero terrain"):
            fac = math("MULTIPLY", fac, detail)
            if kind == "multifractal":
                fac = math("ADD", fac, 1.0 - detail)
            detail = 0.0
    else:
        detail = min(detail - 1.0, 14.0)
    lacunarity = max(m["lacunarity"], 1e-5)
    roughness = lacunarity ** -max(m["dimension"], 1e-5)
    for key, value in (
        ("scale", m["scale"]),
        ("detail", detail),
        ("roughness", roughness),
        ("lacunarity", lacunarity),
        ("offset", m["offset"]),
        ("gain", m["gain"]),
    ):
        if key.title() in node.inputs:  # offset and gain only where the type has them
            node.inputs[key.title()].default_value = value
    return fac


for k, params in enumerate(MUSGRAVES):
    results[f"musgrave {k}"] = render(musgrave(params))[..., 0]
for k, noise in enumerate(NOISE_DIMENSIONS):
    results[f"noise dimensions {k}"] = render(noise_node(noise).outputs["Color"])
for k, params in enumerate(MUSGRAVE_DIMENSIONS):
    results[f"musgrave dimensions {k}"] = render(musgrave(params))[..., 0]
blackbody = tree.nodes.new("ShaderNodeBlackbody")  # T = 7500 + 7168 qx + 256 qy, exact
temperature = math("MULTIPLY_ADD", qy, 256.0, math("MULTIPLY_ADD", qx, 7168.0, 7500.0))
tree.links.new(temperature, blackbody.inputs["Temperature"])
results["blackbody"] = render(blackbody.outputs["Color"])
wavelength = tree.nodes.new("ShaderNodeWavelength")  # 580 + 224 qx + 4 qy nm, exact
nanometres = math("MULTIPLY_ADD", qy, 4.0, math("MULTIPLY_ADD", qx, 224.0, 580.0))
tree.links.new(nanometres, wavelength.inputs["Wavelength"])
results["wavelength"] = render(wavelength.outputs["Color"])
corners = [tuple(c) for tri in WIREFRAME_TRIANGLES for c in tri]
triangles = bpy.data.meshes.new("triangles")
triangles.from_pydata(corners, [], [(0, 1, 2), (3, 4, 5)])
triangles.update()
triangles.materials.append(bpy.data.materials["material"])
scene.collection.objects.link(bpy.data.objects.new("triangles", triangles))
bpy.data.objects["Plane"].hide_render = True
wireframe = tree.nodes.new("ShaderNodeWireframe")
wireframe.use_pixel_size = False
for k, size in enumerate(WIREFRAME_SIZES):
    wireframe.inputs["Size"].default_value = size
    results[f"wireframe {k}"] = render(wireframe.outputs["Fac"])[..., 0]
cases = {
    "blender": bpy.app.version_string,
    "n": N,
    "math": [op.lower().replace("_", " ") for op in MATH],
    "waves": [dict(zip(WAVE_KEYS, w, strict=True)) for w in WAVES],
    "gradients": GRADIENTS,
    "checker scales": CHECKER_SCALES,
    "noises": [dict(zip(NOISE_KEYS, n, strict=True)) for n in NOISES],
    "bricks": [{**dict(zip(BRICK_KEYS, b, strict=True)), **BRICK_COLORS} for b in BRICKS],
    "voronois": VORONOIS,
    "noise types": NOISE_TYPES,
    "musgraves": MUSGRAVES,
    "noise dimensions": NOISE_DIMENSIONS,
    "musgrave dimensions": MUSGRAVE_DIMENSIONS,
    "wireframe triangles": WIREFRAME_TRIANGLES,
    "wireframe sizes": WIREFRAME_SIZES,
}
np.savez_compressed(sys.argv[-1], cases=json.dumps(cases), **results)
print("wrote", sys.argv[-1], "with Blender", bpy.app.version_string)
