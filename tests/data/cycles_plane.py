"""The Cycles set-up that tests/data's reference scripts share (run under a Python with
`pip install bpy`): an orthographic camera looking down at a 2 x 2 emission plane, one pixel
per point of an N x N grid, one sample, no bounces, no filter to speak of (width 0.01), the
Standard view transform, so a pixel is the emission color's value at its point, written as a
32-bit EXR; and the shading position quantized to the pixel's centre, q = (floor(N/2 P) + 1/2)
/ (N/2), which Cycles' pixel jitter cannot move, so every pixel evaluates its node at a point
pyrt can evaluate too."""

import bpy
import numpy as np


class EmissionPlane:
    """The scene, its plane's node tree, the emission node and the quantized position."""

    def __init__(self, n: int) -> None:
        self.n = n
        bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = self.scene = bpy.context.scene
        scene.render.engine = "CYCLES"
        scene.cycles.device = "CPU"
        scene.cycles.samples = 1
        scene.cycles.use_adaptive_sampling = False
        scene.cycles.use_denoising = False
        scene.cycles.filter_width = 0.01
        scene.cycles.max_bounces = 0
        scene.render.resolution_x = scene.render.resolution_y = n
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
        self.plane = bpy.context.active_object
        camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
        camera.data.type = "ORTHO"
        camera.data.ortho_scale = 2.0
        camera.location = (0, 0, 5)
        scene.collection.objects.link(camera)
        scene.camera = camera
        material = bpy.data.materials.new("material")
        material.use_nodes = True
        self.plane.data.materials.append(material)
        tree = self.tree = material.node_tree
        for node in list(tree.nodes):
            tree.nodes.remove(node)
        output = tree.nodes.new("ShaderNodeOutputMaterial")
        self.emission = tree.nodes.new("ShaderNodeEmission")
        self.emission.inputs["Strength"].default_value = 1.0
        tree.links.new(self.emission.outputs[0], output.inputs["Surface"])
        self.position = tree.nodes.new("ShaderNodeSeparateXYZ")
        geometry = tree.nodes.new("ShaderNodeNewGeometry")
        tree.links.new(geometry.outputs["Position"], self.position.inputs[0])
        half = n / 2

        def quantized(axis: str):
            scaled = self.math("MULTIPLY", self.position.outputs[axis], half)
            return self.math("DIVIDE", self.math("ADD", self.math("FLOOR", scaled), 0.5), half)

        self.qx, self.qy = quantized("X"), quantized("Y")

    def link_inputs(self, node, inputs) -> None:
        """Each input a number (the socket's value) or a socket (linked)."""
        for k, value in enumerate(inputs):
            if isinstance(value, (int, float)):
                node.inputs[k].default_value = value
            else:
                self.tree.links.new(value, node.inputs[k])

    def math(self, op: str, *inputs):
        node = self.tree.nodes.new("ShaderNodeMath")
        node.operation = op
        self.link_inputs(node, inputs)
        return node.outputs[0]

    def render(self, socket, path: str) -> np.ndarray:
        """The N x N x 3 image with `socket` as the emission color, row 0 the top."""
        for link in list(self.emission.inputs["Color"].links):
            self.tree.links.remove(link)
        self.tree.links.new(socket, self.emission.inputs["Color"])
        self.scene.render.filepath = path
        bpy.ops.render.render(write_still=True)
        image = bpy.data.images.load(path, check_existing=False)
        pixels = np.array(image.pixels[:], dtype=np.float32).reshape(self.n, self.n, 4)
        bpy.data.images.remove(image)
        return pixels[::-1, :, :3].copy()
