"""Flatten a parsed Scene into the typed arrays the kernels read, plus the feature flags that
select which kernel code is compiled (see pyrt/program.py)."""

from __future__ import annotations

import dataclasses
import math
import threading
from dataclasses import dataclass, field

import numpy as np

from . import layout, texels
from .bvh import BVH, empty_bvh, start_bvh
from .envmap import device_data, envmap_record, sampling_weights
from .errors import SceneError
from .geometry import Shape, shape_records
from .lights import alias_table, area_light_record, light_record, point_light_records
from .materials import FLAGS as MATERIAL_FLAGS
from .materials import MAX_NESTING, Material, material_records
from .media import medium_records
from .scene import Scene
from .textures import texture_spaces

LIGHT_FLAGS = {
    layout.LIGHT_POINT: "HAS_LIGHT_POINT",
    layout.LIGHT_SPOT: "HAS_LIGHT_SPOT",
    layout.LIGHT_SUN: "HAS_LIGHT_SUN",
    layout.LIGHT_SHAPE: "HAS_LIGHT_AREA",
    layout.LIGHT_TRIANGLE: "HAS_LIGHT_AREA",
    layout.LIGHT_ENVMAP: "HAS_ENVMAP",
}
SHAPE_FLAGS = {
    layout.SHAPE_SPHERE: "HAS_SPHERE",
    layout.SHAPE_QUAD: "HAS_QUAD",
    layout.SHAPE_DISK: "HAS_DISK",
}


def light_flags(lights: np.ndarray) -> set[str]:
    """The light kinds present (kernels/lights.cl compiles only those): one flag per kind, plus
    HAS_LIGHT_SPHERE for point/spot lights with a radius (emissive spheres) and
    HAS_LIGHT_DELTA_POINT for those of radius 0."""
    # a set, not np.unique: that one's first call in a process takes 0.02-0.04 s
    flags = {LIGHT_FLAGS[t] for t in set(lights["type"].tolist())}
    point_like = np.isin(lights["type"], [layout.LIGHT_POINT, layout.LIGHT_SPOT])
    if np.any(point_like & (lights["primitive"] >= 0)):
        flags.add("HAS_LIGHT_SPHERE")
    if np.any(point_like & (lights["primitive"] < 0)):
        flags.add("HAS_LIGHT_DELTA_POINT")
    return flags


@dataclass
class FlatScene:
    shapes: np.ndarray
    triangles: np.ndarray  # layout.TRIANGLE: info and corner normals, in leaf order (host copy)
    positions: np.ndarray  # float32 (V * 3); on the host only, the device has `corners`
    normals: np.ndarray  # float32 (V * 3) per vertex; on the host only (triangles' normal)
    uvs: np.ndarray  # float32 (V * 2) per vertex; on the host only (triangle_uvs)
    bvh: BVH
    materials: np.ndarray
    lights: np.ndarray
    alias_probability: np.ndarray
    alias_index: np.ndarray
    camera: np.ndarray
    background: np.ndarray
    scene_radius: float
    shape_count: int
    light_count: int
    flags: set[str] = field(default_factory=set)
    defines: dict[str, int] = field(default_factory=dict)
    # triangle i of `triangles` is triangle triangle_source[i] of the scene's meshes, counted
    # over all meshes in order (they are stored in BVH leaf order: _leaf_order)
    triangle_source: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    # float32, BLOCK_ROWS per triangle in blocks (triangle_blocks): its corners' positions,
    # which is what traversal reads, and its record (`triangles`); what the device gets of them
    corners: np.ndarray = field(default_factory=lambda: np.zeros(BLOCK_ROWS, dtype=np.float32))
    # int32 (T, 3): every triangle's vertex indices into positions, normals and uvs (host only)
    triangle_vertices: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int32))
    # float32, 6 per triangle where any has uvs (its corners' u, v), else one unused entry:
    # per triangle like `triangles`, so that a hit reads no vertex indices
    triangle_uvs: np.ndarray = field(default_factory=lambda: np.zeros(6, dtype=np.float32))
    # layout.MEDIUM records of the scene's media (one unused entry without any)
    media: np.ndarray = field(default_factory=lambda: medium_records([]))
    # Textures (pyrt/textures.py; one unused entry each without HAS_TEXTURES): the nodes of
    # every texture graph, the image table and all texels (pyrt/texels.py), the object spaces
    # and every primitive's space (shapes, then triangles in device order), and the root node
    # of the background's texture (-1: the plain background color)
    texture_nodes: np.ndarray = field(default_factory=lambda: np.zeros(1, layout.TEXTURE_NODE))
    texture_images: np.ndarray = field(default_factory=lambda: np.zeros(1, layout.TEXTURE_IMAGE))
    texels: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=np.float32))
    texture_spaces: np.ndarray = field(default_factory=lambda: np.zeros(1, layout.TEXTURE_SPACE))
    primitive_space: np.ndarray = field(default_factory=lambda: np.zeros(1, dtype=np.int32))
    background_texture: int = -1
    # float64 (3,): what was subtracted from every world position before the float32 packing
    # (world_offset below; 0 for a scene near the origin). A position p of these arrays, the
    # camera's origin included, is the world point p + world_offset.
    world_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def texture_memory(self) -> dict[str, int]:
        """Bytes the scene's textures take on the device: ``texels`` (every image in its
        pyrt/texels.py format, and an environment map's sampling tables, stored after them),
        ``nodes`` (the texture graphs' node records), ``tables`` (the image table and the
        object spaces), ``total``; all 0 for a scene without textures (HAS_TEXTURES unset)."""
        if "HAS_TEXTURES" not in self.flags:
            return {"texels": 0, "nodes": 0, "tables": 0, "total": 0}
        tables = self.texture_images.nbytes + self.texture_spaces.nbytes
        tables += self.primitive_space.nbytes
        out = {"texels": self.texels.nbytes, "nodes": self.texture_nodes.nbytes, "tables": tables}
        return {**out, "total": sum(out.values())}

    @property
    def triangle_count(self) -> int:
        return 0 if "HAS_TRIANGLES" not in self.flags else len(self.triangles)

    @property
    def triangle_material(self) -> np.ndarray:
        """The material index of every triangle (emissive ones name it in their light)."""
        info = self.triangles["info"][: self.triangle_count]
        index = info & layout.TRI_INDEX_MASK
        emissive = (info & layout.TRI_EMISSIVE) != 0
        return np.where(emissive, self.lights["material"][np.where(emissive, index, 0)], index)

    @property
    def leaf_index(self) -> np.ndarray:
        """What the kernel's primitive index holds: the BVH's, unless every leaf is a run of
        triangles (layout.LEAF_TRIANGLE_RUN), which reads none; then one unused entry."""
        leaf = self.bvh.nodes["count"] > 0
        if np.all(self.bvh.nodes["count"][leaf] & layout.LEAF_TRIANGLE_RUN):
            return np.zeros(1, dtype=np.int32)
        return self.bvh.primitive_index


# Triangles are stored in blocks of this many, row by row (triangle_blocks), so that
# kernels/bvh.cl tests a leaf's triangles 8 at a time with vector loads (the kernels are
# written for 8: a leaf holds at most 8 triangles, bvh.WIDE and bvh.MESH). A block's rows:
# 9 of corner coordinates (3 k + axis), which is all traversal reads, then the shading record
# (layout.TRIANGLE: info, then the 3 packed corner normals), which a hit reads next to them.
CORNER_BLOCK = 8
BLOCK_ROWS = 9 + 4


def triangle_blocks(
    positions: np.ndarray,
    vertices: np.ndarray,
    records: np.ndarray | None = None,
    block: int | None = None,
) -> np.ndarray:
    """The corners of the T triangles ``vertices`` ((T, 3) indices into the float32 (V, 3)
    ``positions``) and their T layout.TRIANGLE records as the kernels read them
    (kernels/scene.cl corner_row): float32 blocks of `block` triangles, each BLOCK_ROWS rows of
    `block` entries (the records' words as float32 bit patterns); the last block padded with
    zeros (degenerate triangles, which no leaf names). Filled row by row from 1-D gathers of
    one coordinate (1.31M triangles: 0.13 s -> 0.05 s against gathering (T, 3, 3) corners and
    transposing them)."""
    block = block or CORNER_BLOCK
    blocks = max(1, -(-len(vertices) // block))
    out = np.zeros((blocks, BLOCK_ROWS, block), dtype=np.float32)
    words = out.view(np.uint32)

    def put(target: np.ndarray, row: int, values: np.ndarray) -> None:
        full, rest = divmod(len(values), block)
        target[:full, row, :] = values[: full * block].reshape(full, block)
        if rest:
            target[full, row, :rest] = values[full * block :]

    coordinate = [np.ascontiguousarray(positions[:, a]) for a in range(3)]
    for k in range(3):
        corner = np.ascontiguousarray(vertices[:, k])
        for a in range(3):
            put(out, 3 * k + a, coordinate[a][corner])
    if records is not None and len(records):
        put(words, 9, records["info"].astype(np.int32).view(np.uint32))
        for k in range(3):
            put(words, 10 + k, np.ascontiguousarray(records["normal"][:, k]))
    return out.ravel()


def octahedral_encode(n: np.ndarray) -> np.ndarray:
    """Unit vectors (N, 3) as uint32: the octahedral map's two coordinates (Meyer et al. 2010,
    "On floating-point normal vectors") as snorm16, x in the low half. Decoded and normalized
    (kernels/common.h octahedral_decode), a direction is off by at most about 4e-5 rad."""
    n = np.asarray(n, dtype=np.float64)
    length = np.abs(n).sum(axis=1, keepdims=True)
    p = n[:, :2] / np.where(length > 0, length, 1.0)
    # the lower half folds over the diagonals onto the square's corners
    sign = np.where(p >= 0.0, 1.0, -1.0)
    folded = (1.0 - np.abs(p[:, ::-1])) * sign
    p = np.where(n[:, 2:3] < 0.0, folded, p)
    q = np.round(np.clip(p, -1.0, 1.0) * 32767.0).astype(np.int64) & 0xFFFF
    return (q[:, 0] | (q[:, 1] << 16)).astype(np.uint32)


def triangle_info(material: np.ndarray, flags: np.ndarray, file: str) -> np.ndarray:
    """layout.TRIANGLE's info word (int32) of triangles with these materials and TRI_* flags
    (emissive_info then names the lights of the emissive ones)."""
    _check_info_index(material, file)
    return (material | flags).astype(np.int32, copy=False)


def emissive_info(info: np.ndarray, light: np.ndarray, file: str) -> np.ndarray:
    """The info words ``info`` of emissive triangles with their lights ``light`` in place of
    their materials, flagged TRI_EMISSIVE."""
    _check_info_index(light, file)
    return (info & ~layout.TRI_INDEX_MASK) | light | layout.TRI_EMISSIVE


def _check_info_index(index: np.ndarray, file: str) -> None:
    if len(index) and int(index.max()) > layout.TRI_INDEX_MASK:
        raise SceneError(
            file, "", f"more than {layout.TRI_INDEX_MASK} materials or emissive triangles"
        )


def packed_triangles(
    positions: np.ndarray, vertices: np.ndarray, info: np.ndarray, normals: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """The records (layout.TRIANGLE) and the corner blocks (triangle_blocks) of the T triangles
    ``vertices`` ((T, 3) indices into the float32 (V, 3) ``positions``) with info words
    ``info`` and, where the info has TRI_HAS_NORMALS, the corner normals ``normals`` (uint32
    per vertex: octahedral_encode); at least one record (zeros) when T is 0."""
    records = np.zeros(max(len(vertices), 1), dtype=layout.TRIANGLE)
    records["info"][: len(info)] = info
    if normals is not None and len(vertices):
        # each vertex encoded once, then gathered per corner: a mesh has about half as many
        # vertices as triangles, so 1/6 of the encodings (1.31M triangles: 1.32 s -> 0.2 s)
        with_normals = (info & layout.TRI_HAS_NORMALS) != 0
        every = bool(with_normals.all())
        for k in range(3):  # corner by corner: 1-D gathers (1.31M: 0.095 s -> 0.02 s)
            corner = np.take(normals, vertices[:, k])
            records["normal"][:, k] = corner if every else np.where(with_normals, corner, 0)
    return records, triangle_blocks(positions, vertices, records[: len(vertices)])


def triangle_bounds(
    positions: np.ndarray,
    vertices: np.ndarray,
    lo: np.ndarray | None = None,
    hi: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The float32 (T, 3) boxes of the triangles ``vertices`` (indices into the float32 (V, 3)
    ``positions``), coordinate by coordinate from 1-D gathers (1.31M triangles: 0.2 s ->
    0.06 s against (T, 3) gathers of float64 rows); written into ``lo`` and ``hi`` where they
    are given (bounds_arrays)."""
    lo, hi = bounds_arrays(len(vertices), lo, hi)
    corner_index = np.ascontiguousarray(vertices.T)
    for a in range(3):
        column = np.ascontiguousarray(positions[:, a])
        c0, c1, c2 = (np.take(column, corner_index[k]) for k in range(3))
        lo[:, a] = np.minimum(np.minimum(c0, c1), c2)
        hi[:, a] = np.maximum(np.maximum(c0, c1), c2)
    return lo, hi


def bounds_arrays(
    count: int, lo: np.ndarray | None, hi: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """``lo`` and ``hi``, C-contiguous float32 (count, 3) arrays, or new ones where None."""
    out = []
    for given in (lo, hi):
        if given is None:
            given = np.empty((count, 3), dtype=np.float32)
        if given.shape != (count, 3) or given.dtype != np.float32:
            raise ValueError(f"bounds need float32 ({count}, 3) arrays")
        if not given.flags.c_contiguous:
            raise ValueError("bounds need C-contiguous arrays")
        out.append(given)
    return out[0], out[1]


def _mark_triangle_runs(bvh: BVH, shape_count: int) -> None:
    """Point every leaf slot of triangles only straight at its first triangle, flagged with
    layout.LEAF_TRIANGLE_RUN (the leaf-order numbering makes its triangles consecutive): the
    kernel then loads the triangles without the primitive index in between."""
    nodes, index = bvh.nodes, bvh.primitive_index
    # the slots as flat copies, written back whole: the node records' fields are strided
    count, child = nodes["count"].ravel(), nodes["child"].ravel()
    leaf = np.flatnonzero(count > 0)
    first, n = child[leaf], count[leaf]
    # a leaf holds only triangles when no shape's entry of the leaf order lies in its range
    # (a scene has few shapes: their entries' positions, searched)
    shape_at = np.flatnonzero(index < shape_count)
    only_triangles = np.searchsorted(shape_at, first) == np.searchsorted(shape_at, first + n)
    child[leaf] = np.where(only_triangles, index[first] - shape_count, first)
    count[leaf] = np.where(only_triangles, n | layout.LEAF_TRIANGLE_RUN, n)
    nodes["child"] = child.reshape(len(nodes), -1)
    nodes["count"] = count.reshape(len(nodes), -1)


def _leaf_order(index: np.ndarray, shape_count: int) -> np.ndarray:
    """The triangles' order in the BVH's leaves (new triangle i is old triangle order[i]); the
    BVH's primitive ``index`` is renumbered to match (_mark_triangle_runs then points the
    leaves of triangles only straight at them).

    A leaf's triangles are then consecutive records and their vertices mostly a few nearby
    cache lines, whatever the order of the mesh file. Measured on 1M triangles (500k
    incoherent rays, one process): 1.76 -> 1.83 Mrays/s for the generator's already coherent
    order, and 1.59 for the same mesh in random order, which this turns into the 1.83 case.
    Nothing else refers to triangle or vertex numbers yet (mesh lights come after this)."""
    is_triangle = index >= shape_count
    order = index[is_triangle] - shape_count
    index[is_triangle] = shape_count + np.arange(len(order), dtype=index.dtype)
    return order


def leaf_vertex_order(
    vertices: np.ndarray, order: np.ndarray, vertex_count: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The triangles ``vertices`` ((T, 3) indices into vertex_count vertices) in leaf order
    (new triangle i is triangle order[i]), and their vertices numbered in the order of their
    first use by them, the unused ones after those in their old order: (the leaf-order
    triangles' old vertex numbers, the old number of each new vertex, their new vertex numbers
    (int32), how many vertices are used). What a stable argsort of the first uses gives,
    without the sort."""
    leaf = np.take(vertices, order, axis=0)
    used = leaf.ravel()
    position_type = np.int32 if len(used) < 2**31 else np.int64
    first_use = np.full(vertex_count, len(used), dtype=position_type)
    position = np.arange(len(used), dtype=position_type)
    np.minimum.at(first_use, used, position)
    first_seen = used[np.take(first_use, used) == position]
    vertex_order = first_seen
    if len(first_seen) < vertex_count:
        vertex_order = np.concatenate([first_seen, np.flatnonzero(first_use == len(used))])
    new_number = np.empty(vertex_count, dtype=np.int32)
    new_number[vertex_order] = np.arange(vertex_count, dtype=np.int32)
    return leaf, vertex_order, np.take(new_number, leaf), len(first_seen)


# From this many triangles on, flatten packs them (triangle_bounds, packed_triangles) with
# OpenCL kernels on the BVH builder's device (pyrt/triangle_packing.py), as pyrt/bvh.py builds
# their BVH there.
PACK_ON_DEVICE_FROM = 50_000
PACK_ON_DEVICE_UP_TO = (2**31 - 1) // 3  # the kernels number corners 3 t + k in int32


def _device_packer(triangles: int):
    """pyrt.triangle_packing's packer for a mesh of this many triangles, or None (numpy): too
    few, or no usable OpenCL device."""
    if not PACK_ON_DEVICE_FROM <= triangles <= PACK_ON_DEVICE_UP_TO:
        return None
    import pyopencl as cl

    from .device import DeviceError
    from .triangle_packing import packer

    try:
        return packer()
    except (DeviceError, cl.Error):
        return None


def _packed(on_device, in_numpy, *args):
    """``in_numpy(*args)``, by ``on_device`` (a method of a triangle_packing packer: the same
    arrays bit for bit) where that is not None and its kernels run."""
    if on_device is not None:
        import pyopencl as cl

        try:
            return on_device(*args)
        except cl.Error:
            pass
    return in_numpy(*args)


def _joined(parts: list[np.ndarray], empty: tuple[int, int]) -> np.ndarray:
    """The meshes' per-vertex arrays as one (no copy of a single one); zeros without any."""
    if not parts:
        return np.zeros(empty)
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


def _in_vertex_order(values: np.ndarray, vertex_order: np.ndarray, present: bool) -> np.ndarray:
    """A float32 per-vertex attribute as FlatScene stores it: renumbered, flat."""
    return (np.take(values, vertex_order, axis=0) if present else values).ravel()


def _vertex_attributes(
    normals: np.ndarray, uvs: np.ndarray, any_normals: bool
) -> tuple[np.ndarray | None, np.ndarray, np.ndarray]:
    """The normals packed (octahedral_encode; None without any) and the normals and uvs as
    float32, per vertex in the meshes' order."""
    encoded = octahedral_encode(normals) if any_normals else None
    return encoded, normals.astype(np.float32), uvs.astype(np.float32)


class _Beside:
    """``function(*args)`` run in a thread beside the caller (numpy releases the GIL in its
    loops); ``result()`` waits for it and returns it, or raises what it raised."""

    def __init__(self, function, *args) -> None:
        self._done: dict[str, object] = {}
        self._thread = threading.Thread(target=self._run, args=(function, args), daemon=True)
        self._thread.start()

    def _run(self, function, args) -> None:
        try:
            self._done["value"] = function(*args)
        except BaseException as exc:  # given to the caller of result()
            self._done["error"] = exc

    def result(self):
        self._thread.join()
        if "error" in self._done:
            raise self._done["error"]  # type: ignore[misc]
        return self._done["value"]


# Scenes of analytic shapes only, at most this many, are rendered by the packet path tracer
# (kernels/packet.cl), which intersects the rays of 8 paths with every shape in vector code.
# Against the scalar tracer, which culls with the BVH (`python benchmarks/bench_ab.py
# packet-limit`): 1.39x at 16 shapes, 1.29x at 32, 0.95x at 64, 0.69x at 128.
PACKET_MAX_SHAPES = 32
PACKET_LANES = 8


def stack_size_define(bvh: BVH) -> int:
    """BVH_STACK_SIZE for kernels/bvh.cl: the tree's worst case rounded up to a multiple of 64,
    so the trees of nearly every scene (64 entries) share one kernel binary."""
    return 64 * max(1, -(-bvh.stack_bound // 64))


# Camera-relative coordinates. Far from the origin float32 resolves a coordinate only to
# 6e-8 |p| (0.06 at 1e6) and offset_origin (kernels/common.h) spawns rays 2e-6 |p| off the
# surface (2 units at 1e6): a 64-unit box 1e6 away rendered 6.8% too bright, its shadow rays
# starting past the occluders they touch. Where the scene's coordinates are more than
# FAR_RATIO times larger than they are around the camera, flatten translates everything by
# the camera's position (rounded to a grid of OFFSET_BITS significant bits, so that the
# offset is exact in float32 and the same for nearby cameras), in float64 before the float32
# packing; scenes around the origin keep offset 0 and exactly today's arrays.
FAR_RATIO = 16.0
OFFSET_BITS = 16


def world_offset(scene: Scene) -> np.ndarray:
    """The float64 offset flatten subtracts from every world position (module comment): the
    camera's position rounded to a power-of-two grid where that makes the largest coordinate
    of the scene's bounds (its shapes, meshes, point and spot lights and the camera) FAR_RATIO
    times smaller, else exactly 0."""
    eye = np.asarray(scene.camera.to_world[:3, 3], dtype=np.float64)
    points = [eye[None]]
    for s in scene.shapes:
        points += [np.asarray(b, dtype=np.float64)[None] for b in s.bounds()]
    for mesh in scene.meshes:
        if len(mesh.positions):
            points += [mesh.positions.min(axis=0)[None], mesh.positions.max(axis=0)[None]]
    placed = [light.position for light in scene.lights if light.type != layout.LIGHT_SUN]
    if placed:
        points.append(np.array(placed, dtype=np.float64).reshape(-1, 3))
    lo = np.min([p.min(axis=0) for p in points], axis=0)
    hi = np.max([p.max(axis=0) for p in points], axis=0)
    reach = float(np.max(np.abs([lo, hi])))
    size = float(np.max(np.abs(eye)))
    if not (np.isfinite(reach) and size > 0.0):
        return np.zeros(3)
    grid = 2.0 ** (math.ceil(math.log2(size)) - OFFSET_BITS)
    offset = np.round(eye / grid) * grid
    if float(np.max(np.abs([lo - offset, hi - offset]))) * FAR_RATIO > reach:
        return np.zeros(3)
    return offset


def _translated(scene: Scene, offset: np.ndarray) -> tuple[list[Shape], list, list]:
    """Copies of the scene's shapes, meshes and lights moved by -offset (float64); the texture
    spaces of the shapes follow (their transforms are moved too)."""
    move = np.eye(4)
    move[:3, 3] = -offset
    shapes = [
        dataclasses.replace(
            s,
            center=s.center - offset,
            transform=None if s.transform is None else move @ s.transform,
        )
        for s in scene.shapes
    ]
    meshes = [dataclasses.replace(m, positions=m.positions - offset) for m in scene.meshes]
    lights = [dataclasses.replace(li, position=li.position - offset) for li in scene.lights]
    return shapes, meshes, lights


def flatten(scene: Scene, compact_texels: bool = True) -> FlatScene:
    offset = world_offset(scene)
    far = bool(np.any(offset != 0.0))
    camera = scene.camera.record()
    scene_lights, scene_meshes = scene.lights, scene.meshes
    materials: list[Material] = list(scene.materials)
    shapes: list[Shape] = list(scene.shapes)
    if far:
        shapes, scene_meshes, scene_lights = _translated(scene, offset)
        camera["origin"] = scene.camera.to_world[:3, 3] - offset

    # Point and spot lights with a radius are emissive spheres (hittable, so MIS applies).
    sphere_lights: list[tuple[int, int]] = []  # (light index in scene.lights, shape index)
    for i, light in enumerate(scene_lights):
        if light.type in (layout.LIGHT_POINT, layout.LIGHT_SPOT) and light.radius > 0:
            materials.append(Material(layout.MAT_EMISSION, color=light.sphere_radiance))
            shapes.append(
                Shape(layout.SHAPE_SPHERE, len(materials) - 1, light.position, light.radius)
            )
            sphere_lights.append((i, len(shapes) - 1))

    # Triangles from all meshes, column by column (vertex indices into one vertex array,
    # material, attribute flags), in the meshes' order until the BVH gives its leaf order.
    any_normals = any(m.normals is not None for m in scene_meshes)
    any_uvs = any(m.uvs is not None for m in scene_meshes)
    n_tri = sum(len(m.indices) for m in scene_meshes)
    tri_vertices = np.empty((n_tri, 3), dtype=np.int32)
    tri_material = np.empty(n_tri, dtype=np.int32)
    tri_flags = np.empty(n_tri, dtype=np.int32)
    positions, normals, uvs = [], [], []
    vertex_offset = first = 0
    for mesh in scene_meshes:
        last = first + len(mesh.indices)
        np.add(mesh.indices, vertex_offset, out=tri_vertices[first:last], casting="unsafe")
        tri_material[first:last] = mesh.material
        positions.append(mesh.positions)
        flag = 0
        if any_normals:
            normals.append(
                mesh.normals if mesh.normals is not None else np.zeros_like(mesh.positions)
            )
            flag |= layout.TRI_HAS_NORMALS if mesh.normals is not None else 0
        if any_uvs:
            uvs.append(mesh.uvs if mesh.uvs is not None else np.zeros((len(mesh.positions), 2)))
            flag |= layout.TRI_HAS_UVS if mesh.uvs is not None else 0
        tri_flags[first:last] = flag
        vertex_offset += len(mesh.positions)
        first = last
    normal_array = _joined(normals, (1, 3))
    uv_array = _joined(uvs, (1, 2))
    # what does not depend on the leaf order, in a thread beside the bounds and the BVH
    # build below (whose host steps leave a core idle)
    vertex_attributes = _Beside(_vertex_attributes, normal_array, uv_array, any_normals)
    tri_info = triangle_info(tri_material, tri_flags, scene.file)  # their lights: emissive_info
    pos = _joined(positions, (1, 3))
    pos32 = pos.astype(np.float32)

    # Bounds of everything, for the BVH and the scene radius (the sun's power): the primitives'
    # boxes in float32, as build_bvh takes them, the shapes' first, written in place.
    shape_bounds = [s.bounds() for s in shapes]
    prim_lo = np.empty((len(shapes) + n_tri, 3), dtype=np.float32)
    prim_hi = np.empty_like(prim_lo)
    scene_lo, scene_hi = np.full(3, np.inf), np.full(3, -np.inf)
    packer = None
    if shapes:
        shape_lo = np.array([b[0] for b in shape_bounds])
        shape_hi = np.array([b[1] for b in shape_bounds])
        prim_lo[: len(shapes)], prim_hi[: len(shapes)] = shape_lo, shape_hi
        scene_lo, scene_hi = shape_lo.min(axis=0), shape_hi.max(axis=0)
    if n_tri:
        # The triangles' boxes from the float32 positions: rounding to float32 keeps order,
        # so they are the float64 boxes' rounding bit for bit. The scene's bounds stay float64
        # (those of the vertices that the triangles use, below). Big meshes on the device, as
        # their BVH.
        packer = _device_packer(n_tri)
        _packed(
            packer and packer.triangle_bounds,
            triangle_bounds,
            pos32,
            tri_vertices,
            prim_lo[len(shapes) :],
            prim_hi[len(shapes) :],
        )
    pending = None
    if len(prim_lo):
        # the collapse into wide nodes runs beside the triangles' renumbering and packing below,
        # which need only the leaf order (1.31M triangles: ~0.15 s of each, on two cores)
        pending = start_bvh(prim_lo, prim_hi, triangles=n_tri)
    # the vertex colors node's corner colors, per triangle as the scene's meshes list them
    # (only for a scene with that node: pyrt/textures.py set_vertex_colors)
    corner_colors = None
    if scene.textures.uses_vertex_colors and n_tri:
        colors = [
            m.colors if m.colors is not None else np.zeros((len(m.positions), 3))
            for m in scene_meshes
        ]
        corner_colors = np.concatenate(colors).astype(np.float32)[tri_vertices]
    triangle_source = np.arange(n_tri)
    vertex_order = np.arange(len(pos))
    leaf_vertices = new_vertices = tri_vertices  # old and new vertex numbers, in leaf order
    if n_tri:
        triangle_source = _leaf_order(pending.primitive_index, len(shapes))
        leaf_vertices, vertex_order, new_vertices, used_count = _packed(
            packer and packer.leaf_vertex_order,
            leaf_vertex_order,
            tri_vertices,
            triangle_source,
            len(pos),
        )
        tri_info = np.take(tri_info, triangle_source)
        for a in range(3):
            column = pos[:, a] if used_count == len(pos) else pos[vertex_order[:used_count], a]
            scene_lo[a] = min(scene_lo[a], column.min())
            scene_hi[a] = max(scene_hi[a], column.max())
    scene_radius = float(0.5 * np.linalg.norm(scene_hi - scene_lo)) if len(prim_lo) else 1.0
    scene_radius = max(scene_radius, 1e-6)

    if corner_colors is not None:  # in device order, before the images are packed below
        scene.textures.set_vertex_colors(np.take(corner_colors, triangle_source, axis=0))

    # Lights: the suns first (escaped rays look only at that prefix, kernels/lights.cl), then
    # emissive shapes and triangles, then point and spot lights.
    records: list[np.ndarray] = []  # chunks of LIGHT records
    powers: list[np.ndarray] = []
    count = 0

    def add(chunk: np.ndarray, power) -> int:
        nonlocal count
        records.append(np.atleast_1d(chunk))
        powers.append(np.atleast_1d(np.asarray(power, dtype=np.float64)))
        count += len(records[-1])
        return count - len(records[-1])

    sphere_of = dict(sphere_lights)
    suns = [i for i, light in enumerate(scene_lights) if light.type == layout.LIGHT_SUN]
    others = [i for i, light in enumerate(scene_lights) if light.type != layout.LIGHT_SUN]
    for i in suns:
        add(*light_record(scene_lights[i], -1, scene_radius))
    # The environment map right after the suns (kernels/lights.cl ENVMAP_LIGHT); its sampling
    # distribution goes after the texels (pyrt/envmap.py device_data).
    envmap_light, envmap_data = -1, np.zeros(0, dtype=np.float32)
    packed_images = None  # (the image table, the texel buffer): pyrt/texels.py
    if scene.envmap is not None:
        image = scene.textures.images[scene.envmap.image]
        linear = scene.envmap.linear
        envmap_data = device_data(
            image, sampling_weights(image, linear), scene.envmap.rotation, linear
        )
        envmap_data = np.pad(envmap_data, (0, -len(envmap_data) % 4))  # whole float4s
        packed_images = scene.textures.image_records(compact_texels)
        texel_words = len(packed_images[1])
        envmap_light = add(*envmap_record(scene.envmap, image, texel_words, scene_radius))
    sphere_shapes = set(sphere_of.values())
    # (light, root texture node) of the emitters whose color is a texture
    textured_emitters: list[tuple[np.ndarray | int, np.ndarray | int]] = []
    emission_roots = np.array([m.emission_texture for m in materials] or [-1])
    for index, s in enumerate(shapes):
        if materials[s.material].is_emissive and index not in sphere_shapes:
            color = materials[s.material].color
            s.light = add(*area_light_record(layout.LIGHT_SHAPE, index, color, s.area))
            if emission_roots[s.material] >= 0:
                textured_emitters.append((s.light, emission_roots[s.material]))
    if n_tri:
        emissive = np.array([m.is_emissive for m in materials] or [False])
        tri_ids = np.zeros(0, dtype=np.int64)
        if any(emissive[m.material] for m in scene_meshes):  # (not just an emissive shape's)
            tri_material = tri_info & layout.TRI_INDEX_MASK
            tri_ids = np.flatnonzero(emissive[tri_material])
        if len(tri_ids):
            corners = pos[leaf_vertices[tri_ids]]
            areas = 0.5 * np.linalg.norm(
                np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1
            )
            tri_records = np.zeros(len(tri_ids), dtype=layout.LIGHT)
            tri_records["type"] = layout.LIGHT_TRIANGLE
            tri_records["primitive"] = tri_ids
            tri_records["material"] = tri_material[tri_ids]
            radiance = np.array([m.color for m in materials])[tri_material[tri_ids]]
            tri_records["radiance"] = radiance
            lum = 0.2126 * radiance[:, 0] + 0.7152 * radiance[:, 1] + 0.0722 * radiance[:, 2]
            first = add(tri_records, lum * math.pi * areas)
            tri_info[tri_ids] = emissive_info(
                tri_info[tri_ids], first + np.arange(len(tri_ids)), scene.file
            )
            roots = emission_roots[tri_records["material"]]
            if np.any(roots >= 0):
                textured_emitters.append((first + np.arange(len(tri_ids)), roots))
    if others:  # point and spot lights, in one vectorized chunk
        prims = np.array([sphere_of.get(i, -1) for i in others], dtype=np.int32)
        first = add(*point_light_records([scene_lights[i] for i in others], prims))
        for k in np.flatnonzero(prims >= 0):
            shapes[int(prims[k])].light = first + int(k)
    lights = np.zeros(max(count, 1), dtype=layout.LIGHT)
    if records:
        lights[:count] = np.concatenate(records)
    lights["emission_texture"] = -1
    for index, root in textured_emitters:
        lights["emission_texture"][index] = root
    prob, alias, pmf = alias_table(np.concatenate(powers) if powers else np.zeros(0))
    lights["pmf"][: len(pmf)] = pmf

    encoded, normal32, uv32 = vertex_attributes.result()
    records, corners = _packed(
        packer and packer.packed_triangles,
        packed_triangles,
        pos32,
        leaf_vertices,
        tri_info,
        encoded,
    )
    bvh = pending.result() if pending is not None else empty_bvh()
    if n_tri:
        _mark_triangle_runs(bvh, len(shapes))

    flags: set[str] = set()
    for s in shapes:
        flags.add(SHAPE_FLAGS[s.type])
    if shapes:
        flags.add("HAS_SHAPES")
    if n_tri:
        flags.add("HAS_TRIANGLES")
    for m in materials:
        flags.add(MATERIAL_FLAGS[m.type])
        if m.is_anisotropic:
            flags.add("HAS_ANISOTROPY")
        if m.emission_texture >= 0:
            flags.add("HAS_TEXTURED_EMISSION")
        if m.type == layout.MAT_ROUGH_DIELECTRIC and m.textures[layout.TEXTURED_IOR] >= 0:
            flags.add("HAS_MAT_THIN_DIELECTRIC")  # where its ior is 1 (textured_material)
    # normal and bump maps (kernels/path.cl perturbed_normal) evaluate their maps as textures
    perturbed = any(m.perturb != layout.PERTURB_NONE for m in materials)
    if perturbed:
        flags.add("HAS_NORMAL_MAPS")
    textured = (
        scene.background_texture >= 0
        or scene.envmap is not None
        or perturbed
        or any(m.is_textured for m in materials)
    )
    if textured:
        flags.add("HAS_TEXTURES")
        flags |= scene.textures.kernel_flags  # the node types beyond the common ones
        packed_images = packed_images or scene.textures.image_records(compact_texels)
        flags |= texels.kernel_flags(packed_images[0])  # the texel formats
    flags |= light_flags(lights[:count])
    integ = scene.integrator
    flags.add(
        {
            "mats": "INTEGRATOR_MATS",
            "nee": "INTEGRATOR_NEE",
            "mis": "INTEGRATOR_MIS",
            "volpath": "INTEGRATOR_VOLPATH",
            "mixture": "INTEGRATOR_MIXTURE",
            "ao": "INTEGRATOR_AO",
            "normals": "INTEGRATOR_NORMALS",
        }[integ.kind]
    )
    if integ.kind == "mixture":
        # the MIS path tracer whose vertices each use one of its two strategies, picked
        # evenly: one-sample MIS, balance heuristic (kernels/path.cl)
        flags |= {"INTEGRATOR_MIS", "MIS_BALANCE"}
    if scene.uses_media:
        flags.add("HAS_MEDIA")
        if any(m.is_chromatic for m in scene.media):
            flags.add("HAS_CHROMATIC_MEDIA")
    if integ.russian_roulette:
        flags.add("RUSSIAN_ROULETTE")
    if integ.mis_power == 1.0:
        flags.add("MIS_BALANCE")
    defines = {
        "MAX_BOUNCES": integ.max_bounces,
        "MAX_MATERIAL_NESTING": MAX_NESTING,
        "BVH_WIDTH": bvh.width,
        "BVH_STACK_SIZE": stack_size_define(bvh),
        "CORNER_BLOCK": CORNER_BLOCK,
        "BLOCK_ROWS": BLOCK_ROWS,
    }
    if textured:
        defines["TEXTURE_STACK_SIZE"] = max(scene.textures.stack_depth, 1)
        if far:  # world coordinates add it back (kernels/textures.cl); exact in float32
            xyz = ",".join(f"{float(np.float32(v))!r}f" for v in offset)
            defines["WORLD_OFFSET"] = f"(float3)({xyz})"
    if envmap_light >= 0:
        defines["ENVMAP_LIGHT"] = envmap_light
    if integ.mis_power not in (1.0, 2.0):
        defines["MIS_POWER"] = f"{integ.mis_power!r}f"  # the power heuristic's exponent
    if integ.kind in ("volpath", "ao", "normals"):
        # media and null boundaries are carried by one implementation (kernels/media.cl,
        # kernels/volpath.cl) on the one-ray traversal, and so are darts' ao and normals
        # integrators (kernels/utility_integrators.cl); packets and bundles carry neither
        pass
    elif not n_tri and 0 < len(shapes) <= PACKET_MAX_SHAPES:
        flags.add("PACKET_PATHS")
        defines["PACKET_LANES"] = PACKET_LANES
    elif n_tri or shapes:
        # a pixel's camera rays, and their first shadow rays, traced 8 at a time through the
        # BVH (kernels/bundle.cl), with the same image bit for bit: 1.13-1.16x on the
        # 1M-triangle render of benchmarks/bench_meshes.py, 1.14x and 1.10x on 128 and 400
        # spheres (one process each); 16 at a time where the device has 16-lane vectors
        # (pyrt.program.bundle_rays), 1.10x more on that render
        flags.add("RAY_BUNDLES")

    texture_data = {}
    if textured:
        images, texel_words = packed_images
        if len(envmap_data):
            texel_words = np.concatenate([texel_words, envmap_data])
        spaces, primitive_space = texture_spaces(shapes, scene_meshes, triangle_source, offset)
        texture_data = {
            "texture_nodes": scene.textures.node_records(),
            "texture_images": images,
            "texels": texel_words,
            "texture_spaces": spaces,
            "primitive_space": primitive_space,
            "background_texture": scene.background_texture,
        }
    return FlatScene(
        shapes=shape_records(shapes),
        triangles=records,
        positions=np.take(pos32, vertex_order, axis=0).ravel(),
        normals=_in_vertex_order(normal32, vertex_order, any_normals),
        uvs=_in_vertex_order(uv32, vertex_order, any_uvs),
        bvh=bvh,
        materials=material_records(materials),
        lights=lights,
        alias_probability=prob,
        alias_index=alias,
        camera=camera,
        background=scene.background.astype(np.float32),
        scene_radius=scene_radius,
        shape_count=len(shapes),
        light_count=count,
        flags=flags,
        defines=defines,
        triangle_source=triangle_source,
        corners=corners,
        triangle_vertices=new_vertices,
        triangle_uvs=(
            np.take(uv32, leaf_vertices, axis=0).ravel()
            if any_uvs and n_tri
            else np.zeros(6, dtype=np.float32)
        ),
        media=medium_records(scene.media),
        world_offset=offset,
        **texture_data,
    )
