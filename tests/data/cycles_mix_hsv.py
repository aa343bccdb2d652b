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
from cycles_plane import EmissionPlane

N = 16
BLENDS = ["HUE", "SATURATION", "VALUE", "COLOR"]

plane = EmissionPlane(N)
tree = plane.tree


def rgb(r, g, b):
    node = tree.nodes.new("ShaderNodeCombineColor")
    plane.link_inputs(node, (r, g, b))
    return node.outputs[0]


def to_unit_interval(x):  # (x + 1) / 2: [-1, 1] to [0, 1]
    return plane.math("MULTIPLY", plane.math("ADD", x, 1.0), 0.5)


ux, uy = to_unit_interval(plane.qx), to_unit_interval(plane.qy)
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
        results[f"{grid} {blend.lower()}"] = plane.render(mix.outputs[2], "/tmp/cycles_mix_hsv.exr")
meta = {"blender": bpy.app.version_string, "N": N}
np.savez_compressed(sys.argv[-1], meta=json.dumps(meta), **results)
