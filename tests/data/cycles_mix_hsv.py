"""Renders tests/data/cycles_mix_hsv.npz with Blender's Cycles (run it with a Python that has
`pip install bpy`; the tests only read the file):

    python tests/data/cycles_mix_hsv.py tests/data/cycles_mix_hsv.npz

Blender's Mix node (color, blend types Hue, Saturation, Value, Color) on an emission plane seen
by an orthographic camera, one pixel per point of an N x N grid (the position quantized to the
pixel centre q, as tests/data/cycles_texture_nodes.py does), u = (q + 1) / 2, factor ux:
"color" a = (ux, uy, 0.3), b = (0.9, 0.25, 0.6); "swapped" the two exchanged; "gray" a = (ux,
ux, ux) and b = (0.4, 0.4, 0.4) (no saturation on either side)."""

import json
import sys

import bpy
import numpy as np

N = 16
BLENDS = ["HUE", "SATURATION", "VALUE", "COLOR"]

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
output = tree.nodes.new("ShaderNodeOutputMaterial")
emission = tree.nodes.new("ShaderNodeEmission")
tree.links.new(emission.outputs[0], output.inputs["Surface"])
position = tree.nodes.new("ShaderNodeSeparateXYZ")
tree.links.new(tree.nodes.new("ShaderNodeNewGeometry").outputs["Position"], position.inputs[0])


def math(op, x, y=0.0):
    node = tree.nodes.new("ShaderNodeMath")
    node.operation = op
    for k, value in enumerate((x, y)):
        if isinstance(value, (int, float)):
            node.inputs[k].default_value = value
        else:
            tree.links.new(value, node.inputs[k])
    return node.outputs[0]


def rgb(r, g, b):
    node = tree.nodes.new("ShaderNodeCombineColor")
    for k, value in enumerate((r, g, b)):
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
ux, uy = math("MULTIPLY", math("ADD", qx, 1.0), 0.5), math("MULTIPLY", math("ADD", qy, 1.0), 0.5)
factor = ux
const = rgb(0.9, 0.25, 0.6)
grids = {
    "color": (rgb(ux, uy, 0.3), const),
    "swapped": (const, rgb(ux, uy, 0.3)),
    "gray": (rgb(ux, ux, ux), rgb(0.4, 0.4, 0.4)),
}
results = {}
for grid, (a, b) in grids.items():
    for blend in BLENDS:
        mix = tree.nodes.new("ShaderNodeMix")
        mix.data_type = "RGBA"
        mix.blend_type = blend
        tree.links.new(factor, mix.inputs["Factor"])
        tree.links.new(a, mix.inputs[6])
        tree.links.new(b, mix.inputs[7])
        for link in list(emission.inputs["Color"].links):
            tree.links.remove(link)
        tree.links.new(mix.outputs[2], emission.inputs["Color"])
        scene.render.filepath = "/tmp/cycles_mix_hsv.exr"
        bpy.ops.render.render(write_still=True)
        image = bpy.data.images.load(scene.render.filepath, check_existing=False)
        pixels = np.array(image.pixels[:], dtype=np.float32).reshape(N, N, 4)[::-1, :, :3]
        bpy.data.images.remove(image)
        results[f"{grid} {blend.lower()}"] = pixels.copy()  # row 0 the top
meta = {"blender": bpy.app.version_string, "N": N}
np.savez_compressed(sys.argv[-1], meta=json.dumps(meta), **results)
