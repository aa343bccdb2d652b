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
/ 2, 0.3). The parameters go into the file as JSON ("cases"), with Blender's version, so
tests/test_texture_nodes.py builds the same nodes."""

import json
import sys

import bpy
import numpy as np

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


def setup():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 1
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = False
    scene.cycles.filter_width = 0.01
    scene.cycles.max_bounces = 0
    scene.render.resolution_x = scene.render.resolution_y = N
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    world = bpy.data.worlds.new("world")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
    scene.world = world
    bpy.ops.mesh.primitive_plane_add(size=2.0, location=(0, 0, 0))
    plane = bpy.context.active_object
    camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    camera.data.type = "ORTHO"
    camera.data.ortho_scale = 2.0
    camera.location = (0, 0, 5)
    scene.collection.objects.link(camera)
    scene.camera = camera
    material = bpy.data.materials.new("material")
    material.use_nodes = True
    plane.data.materials.append(material)
    tree = material.node_tree
    for node in list(tree.nodes):
        tree.nodes.remove(node)
    return scene, tree


scene, tree = setup()
output = tree.nodes.new("ShaderNodeOutputMaterial")
emission = tree.nodes.new("ShaderNodeEmission")
emission.inputs["Strength"].default_value = 1.0
tree.links.new(emission.outputs[0], output.inputs["Surface"])
position = tree.nodes.new("ShaderNodeSeparateXYZ")
tree.links.new(tree.nodes.new("ShaderNodeNewGeometry").outputs["Position"], position.inputs[0])


def math(op, *inputs):
    node = tree.nodes.new("ShaderNodeMath")
    node.operation = op
    for k, value in enumerate(inputs):
        if isinstance(value, (int, float)):
            node.inputs[k].default_value = value
        else:
            tree.links.new(value, node.inputs[k])
    return node.outputs[0]


def combine(x, y, z):
    node = tree.nodes.new("ShaderNodeCombineXYZ")
    for k, value in enumerate((x, y, z)):
        if isinstance(value, (int, float)):
            node.inputs[k].default_value = value
        else:
            tree.links.new(value, node.inputs[k])
    return node.outputs[0]


half = N / 2
qx, qy = (
    math(
        "DIVIDE", math("ADD", math("FLOOR", math("MULTIPLY", position.outputs[a], half)), 0.5), half
    )
    for a in ("X", "Y")
)
q = combine(qx, qy, 0.3)


def render(socket):
    for link in list(emission.inputs["Color"].links):
        tree.links.remove(link)
    tree.links.new(socket, emission.inputs["Color"])
    scene.render.filepath = "/tmp/cycles_texture_nodes.exr"
    bpy.ops.render.render(write_still=True)
    image = bpy.data.images.load(scene.render.filepath, check_existing=False)
    pixels = np.array(image.pixels[:], dtype=np.float32).reshape(N, N, 4)[::-1, :, :3]
    bpy.data.images.remove(image)
    return pixels.copy()  # row 0 the top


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
    for k, value in enumerate(operands):
        if isinstance(value, float):
            node.inputs[k].default_value = value
        else:
            tree.links.new(value, node.inputs[k])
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
cases = {
    "blender": bpy.app.version_string,
    "n": N,
    "math": [op.lower().replace("_", " ") for op in MATH],
    "waves": [dict(zip(WAVE_KEYS, w, strict=True)) for w in WAVES],
    "gradients": GRADIENTS,
    "checker scales": CHECKER_SCALES,
    "noises": [dict(zip(NOISE_KEYS, n, strict=True)) for n in NOISES],
    "bricks": [{**dict(zip(BRICK_KEYS, b, strict=True)), **BRICK_COLORS} for b in BRICKS],
}
np.savez_compressed(sys.argv[-1], cases=json.dumps(cases), **results)
print("wrote", sys.argv[-1], "with Blender", bpy.app.version_string)
