"""Surfaces: analytic shapes (sphere, quad, disk) and triangles (single triangles and meshes).

Device half: kernels/geometry.cl. Every darts transform is baked into world space here:

- ``quad``: ``size`` (number or ``[sx, sy]``, default 1), spanning -size/2..size/2 in the
  local xy plane; normal local +z.
- ``disk``: ``radius`` (default 1) in the local xy plane; normal local +z.
- ``sphere``: ``radius`` (default 1) at the local origin. Its transform must scale uniformly.
- ``triangle``: ``positions`` (three points), optional ``normals`` and ``uvs`` (three each).
- ``mesh``: ``filename``, relative to the scene file: OBJ (pyrt/obj.py), binary PLY
  (pyrt/ply.py; ASCII PLY and what that reader leaves out through trimesh), or STL, glTF/GLB
  through trimesh. Vertex colors (OBJ ``v x y z r g b``, PLY ``red green blue``, trimesh's
  8-bit vertex colors for the files it reads) are kept per vertex for the ``vertex colors``
  texture node; ``vertex colorspace`` says how they are stored, as in darts: ``srgb`` (the
  default, and what the exporter writes: decoded to linear with pyrt/textures.py
  srgb_decode) or ``linear`` / ``raw`` (as written).

OBJ faces keep their own normal and uv per corner: vertices are split by (v, vt, vn) index, so
a flat-shaded cube (8 positions, 24 normals) stays flat and uv seams stay. ``usemtl NAME``
gives the faces after it the scene material named ``material prefix`` + NAME (darts' key,
default empty), or failing that the material whose name with spaces as underscores is that
(Blender's OBJ exporter writes spaces as underscores, and so does darts' exporter in material
names). Faces before any usemtl, or after an empty one (Blender's "no material"), take the
mesh entry's ``material``; so do the exporter's ``"material": "default"`` faces. A usemtl name
that matches no material is an error naming the line, unless none of the file's names is a
scene material (an OBJ with its own .mtl): then, as in darts, all faces take the entry's
material, with a warning. A mesh file becomes one Mesh per material it uses.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import layout
from .errors import SceneWarning
from .jsonpath import Node
from .transform import transform_normal, transform_point, transform_vector

if TYPE_CHECKING:  # the mesh readers are imported where a mesh is read
    from .obj import ObjMesh


@dataclass
class Shape:
    """An analytic shape already in world space."""

    type: int
    material: int
    center: np.ndarray
    radius: float = 0.0
    axis_u: np.ndarray | None = None
    axis_v: np.ndarray | None = None
    normal: np.ndarray | None = None
    light: int = -1
    # its object space, for texture coordinates (pyrt/textures.py): the darts transform
    # (object to world) and the half extents of its bounding box there
    transform: np.ndarray | None = None
    object_extent: np.ndarray | None = None

    @property
    def area(self) -> float:
        if self.type == layout.SHAPE_SPHERE:
            return 4.0 * math.pi * self.radius**2
        cross = float(np.linalg.norm(np.cross(self.axis_u, self.axis_v)))
        return cross if self.type == layout.SHAPE_QUAD else math.pi * cross

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if self.type == layout.SHAPE_SPHERE:
            return self.center - self.radius, self.center + self.radius
        if self.type == layout.SHAPE_QUAD:
            corners = np.array(
                [
                    self.center + su * self.axis_u + sv * self.axis_v
                    for su in (-0.5, 0.5)
                    for sv in (-0.5, 0.5)
                ]
            )
            return corners.min(axis=0), corners.max(axis=0)
        # An ellipse c + cos(t) a + sin(t) b spans +-sqrt(a_i^2 + b_i^2) along axis i.
        half = np.sqrt(self.axis_u**2 + self.axis_v**2)
        return self.center - half, self.center + half


@dataclass
class Mesh:
    """Triangles in world space; normals and uvs are per vertex when present."""

    positions: np.ndarray  # (V, 3) float64
    indices: np.ndarray  # (T, 3) int64
    material: int
    normals: np.ndarray | None = None
    uvs: np.ndarray | None = None
    colors: np.ndarray | None = None  # (V, 3) float64 linear vertex colors


COLORSPACES = {"srgb": False, "linear": True, "raw": True}  # vertex colorspace: raw?


def _uniform_scale(m: np.ndarray, node: Node) -> float:
    singular = np.linalg.svd(m[:3, :3], compute_uv=False)
    if singular.max() - singular.min() > 1e-5 * singular.max():
        node.fail("a sphere's transform must scale uniformly (an ellipsoid is not supported)")
    return float(singular.mean())


def make_sphere(node: Node, m: np.ndarray, material: int) -> Shape:
    radius = node.number("radius", 1.0)
    if radius <= 0.0:
        node.child("radius").fail("radius must be > 0")
    scale = _uniform_scale(m, node.get("transform") or node)
    sphere = Shape(layout.SHAPE_SPHERE, material, transform_point(m, np.zeros(3)), radius * scale)
    sphere.transform, sphere.object_extent = m, np.full(3, radius)
    return sphere


def make_planar(kind: int, node: Node, m: np.ndarray, material: int) -> Shape:
    if kind == layout.SHAPE_QUAD:
        size_node = node.get("size")
        size = np.ones(2) if size_node is None else size_node.as_vector(2)
        if np.any(size <= 0.0):
            (size_node or node).fail("a quad's size must be > 0")
        extent_u, extent_v = size
    else:
        radius = node.number("radius", 1.0)
        if radius <= 0.0:
            node.child("radius").fail("radius must be > 0")
        extent_u = extent_v = radius
    axis_u = transform_vector(m, [extent_u, 0.0, 0.0])
    axis_v = transform_vector(m, [0.0, extent_v, 0.0])
    normal = transform_normal(m, [0.0, 0.0, 1.0])
    if np.linalg.norm(np.cross(axis_u, axis_v)) <= 0.0:
        node.fail("the shape has zero area after its transform")
    shape = Shape(kind, material, transform_point(m, np.zeros(3)), 0.0, axis_u, axis_v, normal)
    half = 0.5 if kind == layout.SHAPE_QUAD else 1.0
    shape.transform, shape.object_extent = m, np.array([half * extent_u, half * extent_v, 0.0])
    return shape


def shape_records(shapes: list[Shape]) -> np.ndarray:
    out = np.zeros(max(len(shapes), 1), dtype=layout.SHAPE)
    for i, s in enumerate(shapes):
        r = out[i]
        r["type"], r["material"], r["light"] = s.type, s.material, s.light
        r["center"], r["radius"], r["area"] = s.center, s.radius, s.area
        if s.type != layout.SHAPE_SPHERE:
            n = s.normal
            r["axis_u"], r["axis_v"], r["normal"] = s.axis_u, s.axis_v, n
            bn = np.cross(s.axis_v, n)
            na = np.cross(n, s.axis_u)
            r["dual_u"] = bn / np.dot(s.axis_u, bn)
            r["dual_v"] = na / np.dot(s.axis_v, na)
    return out


def make_triangle(node: Node, m: np.ndarray, material: int) -> Mesh:
    positions = np.array([p.as_vector(3) for p in _three(node, "positions")])
    normals = None
    uvs = None
    if node.has("normals"):
        normals = transform_normal(m, np.array([n.as_vector(3) for n in _three(node, "normals")]))
    if node.has("uvs"):
        uvs = np.array([uv.as_vector(2) for uv in _three(node, "uvs")])
    world = transform_point(m, positions)
    if np.linalg.norm(np.cross(world[1] - world[0], world[2] - world[0])) <= 0.0:
        node.child("positions").fail("the triangle has zero area")
    return Mesh(world, np.array([[0, 1, 2]]), material, normals, uvs)


def _three(node: Node, key: str) -> list[Node]:
    items = list(node.child(key).items())
    if len(items) != 3:
        node.child(key).fail(f"expected 3 entries, got {len(items)}")
    return items


def load_mesh(
    node: Node,
    m: np.ndarray,
    material: int,
    scene_dir: Path,
    named: Mapping[str, int] | None = None,
) -> list[Mesh]:
    """The triangles of a mesh file, one Mesh per material its faces use (OBJ usemtl groups,
    resolved against ``named``: pyrt/obj.py, _usemtl_materials); ``material`` for the rest."""
    filename_node = node.child("filename")
    filename = filename_node.as_str()
    colorspace = node.string("vertex colorspace", "srgb").lower()
    if colorspace not in COLORSPACES:
        node.child("vertex colorspace").fail(
            f"unknown vertex colorspace '{colorspace}' (known: {', '.join(COLORSPACES)})"
        )
    path = (scene_dir / filename).resolve()
    if not path.is_file():
        problem = "is not a file" if path.exists() else "not found"
        filename_node.fail(f"mesh file '{filename}' {problem} (looked in {path})")
    if path.suffix.lower() == ".obj":
        positions, faces, normals, uvs, colors, face_material = _read_obj(
            node, path, material, named
        )
    elif path.suffix.lower() == ".ply":
        positions, faces, normals, uvs, colors = _read_ply(filename_node, path)
        face_material = np.full(len(faces), material)
    else:
        positions, faces, normals, uvs, colors = _read_with_trimesh(filename_node, path)
        face_material = np.full(len(faces), material)
    world = transform_point(m, positions)
    if not np.all(np.isfinite(world)):
        filename_node.fail(f"mesh '{filename}' has a vertex that is not finite after its transform")
    if not _any_area(world, faces):
        filename_node.fail(
            f"mesh '{filename}' has zero area (all {len(faces)} triangles are degenerate)"
        )
    shading_normals = None
    if normals is not None:
        # A zero or non-finite normal becomes 0: the kernel then shades with the geometric one.
        shading_normals = transform_normal(m, normals)
        if not np.isfinite(shading_normals).all():  # the rows only where some are not
            shading_normals[~np.isfinite(shading_normals).all(axis=1)] = 0.0
    if uvs is not None:
        uvs = np.where(np.isfinite(uvs), uvs, 0.0)
    if colors is not None:
        colors = np.where(np.isfinite(colors), colors, 0.0)
        if not COLORSPACES[colorspace]:
            from .textures import srgb_decode

            colors = srgb_decode(colors)
    return _split_by_material(world, faces, shading_normals, uvs, colors, face_material)


def _any_area(world: np.ndarray, faces: np.ndarray) -> bool:
    """Whether some triangle has an area (the first thousand are tried first: a big mesh
    usually has one there, and the whole mesh is only needed when it does not)."""
    for part in (faces[:1000], faces[1000:]):
        corners = world[part]
        doubled_area = np.linalg.norm(
            np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1
        )
        if np.any(doubled_area > 0.0):
            return True
    return False


def _read_obj(
    node: Node, path: Path, material: int, named: Mapping[str, int] | None
) -> tuple[
    np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None, np.ndarray
]:
    from .obj import ObjError, read_obj

    filename_node = node.child("filename")
    filename = filename_node.as_str()
    try:
        data = path.read_bytes()
    except OSError as exc:
        filename_node.fail(f"cannot read mesh '{filename}': {exc.strerror or exc}")
    try:
        obj = read_obj(data)
    except ObjError as exc:
        filename_node.fail(f"mesh '{filename}': {exc}")
    if not len(obj.triangles):
        filename_node.fail(f"mesh '{filename}' contains no triangles")
    face_material = _usemtl_materials(node, obj, material, named or {})
    return obj.positions, obj.triangles, obj.normals, obj.uvs, obj.colors, face_material


def _read_ply(
    filename_node: Node, path: Path
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """Binary PLY through pyrt/ply.py; what it does not handle (ASCII PLY, per-corner uv
    lists, ...) through trimesh, as before."""
    from .ply import PlyError, PlyUnsupported, read_ply

    filename = filename_node.as_str()
    try:
        data = path.read_bytes()
    except OSError as exc:
        filename_node.fail(f"cannot read mesh '{filename}': {exc.strerror or exc}")
    try:
        ply = read_ply(data)
    except PlyUnsupported:
        return _read_with_trimesh(filename_node, path)
    except PlyError as exc:
        filename_node.fail(f"cannot read mesh '{filename}': {exc}")
    if not len(ply.triangles):
        filename_node.fail(f"mesh '{filename}' contains no triangles")
    if not np.isfinite(ply.positions).all():  # the rows only where some are not
        bad = int(np.argmin(np.isfinite(ply.positions).all(axis=1)))
        filename_node.fail(f"mesh '{filename}' has a non-finite vertex {bad}")
    # normalized as the trimesh path's placement in the file (the identity) does
    normals = None if ply.normals is None else transform_normal(np.eye(4), ply.normals)
    return ply.positions, ply.triangles, normals, ply.uvs, ply.colors


def _usemtl_materials(
    node: Node, obj: ObjMesh, material: int, named: Mapping[str, int]
) -> np.ndarray:
    """Every triangle's material from its usemtl name (darts' ``material prefix`` put before
    it): the scene's material of that name, or of that name with spaces as underscores (what
    Blender's OBJ exporter and darts' exporter both write for a name with spaces). Faces with
    no usemtl (or an empty one) take the mesh entry's ``material``. A name that no material
    has is an error, unless no name of the file is a scene material at all (an OBJ with its
    own .mtl materials): then, as in darts, the entry's material is used and pyrt warns."""
    filename_node = node.child("filename")
    prefix = node.string("material prefix", "")
    if not obj.material_names:
        return np.full(len(obj.triangles), material)
    underscored: dict[str, list[str]] = {}
    for name in named:
        underscored.setdefault(name.replace(" ", "_"), []).append(name)
    resolved: list[int | None] = []
    for usemtl, line in zip(obj.material_names, obj.material_lines, strict=True):
        name = prefix + usemtl
        candidates = [name] if name in named else underscored.get(name, [])
        if len(candidates) > 1:
            filename_node.fail(
                f"usemtl '{usemtl}' at line {line} of {filename_node.as_str()} could name "
                f"either of the materials {', '.join(repr(c) for c in candidates)}"
            )
        resolved.append(named[candidates[0]] if candidates else None)
    missing = [i for i, index in enumerate(resolved) if index is None]
    if missing and len(missing) == len(resolved):
        names = ", ".join(f"'{n}'" for n in obj.material_names[:5])
        more = f" and {len(missing) - 5} more" if len(missing) > 5 else ""
        warnings.warn(
            SceneWarning(
                node.file,
                filename_node.path,
                f"the usemtl names of {filename_node.as_str()} ({names}{more}) name no "
                "material of the scene; its faces use the mesh's own material",
            ),
            stacklevel=2,
        )
        return np.full(len(obj.triangles), material)
    if missing:
        first = missing[0]
        known = ", ".join(f"'{n}'" for n in list(named)[:10]) or "none"
        if len(named) > 10:
            known += f" and {len(named) - 10} more"
        filename_node.fail(
            f"usemtl '{obj.material_names[first]}' at line {obj.material_lines[first]} of "
            f"{filename_node.as_str()} names no material; known: {known}"
        )
    lookup = np.array([*resolved, material], dtype=np.int64)  # index -1: the entry's
    return lookup[obj.triangle_material]


def _split_by_material(
    world: np.ndarray,
    faces: np.ndarray,
    normals: np.ndarray | None,
    uvs: np.ndarray | None,
    colors: np.ndarray | None,
    face_material: np.ndarray,
) -> list[Mesh]:
    """One Mesh per material, in the order of their first face, each with the vertices its
    faces use (a Mesh has one material, which flatten, the lights and compare.py read)."""
    if np.all(face_material == face_material[0]):
        # one material (every PLY, STL and glTF mesh): no sorting of the faces
        return [Mesh(world, faces, int(face_material[0]), normals, uvs, colors)]
    kinds, first = np.unique(face_material, return_index=True)
    order = np.argsort(face_material, kind="stable")
    bounds = np.searchsorted(face_material[order], kinds)
    meshes = []
    for k in np.argsort(first):
        group = faces[order[bounds[k] : bounds[k + 1] if k + 1 < len(kinds) else None]]
        used, local = np.unique(group, return_inverse=True)
        meshes.append(
            Mesh(
                world[used],
                local.reshape(-1, 3),
                int(kinds[k]),
                None if normals is None else normals[used],
                None if uvs is None else uvs[used],
                None if colors is None else colors[used],
            )
        )
    return meshes


def _read_with_trimesh(
    filename_node: Node, path: Path
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """PLY, STL, glTF: positions, faces, normals, uvs and vertex colors of every object in the
    file, each placed by its node's transform. Colors: trimesh's 8-bit vertex colors (its
    ``visual.vertex_colors`` where the visual's kind is ``vertex``) over 255, (0, 0, 0) on the
    objects of the file without them; None where no object has any."""
    import trimesh  # imported here: loading trimesh costs ~0.3 s and most scenes have no mesh

    filename = filename_node.as_str()
    try:
        loaded = trimesh.load(str(path), process=False, maintain_order=True)
    except Exception as exc:  # trimesh raises many exception types for bad files
        reason = f"{type(exc).__name__}: {exc}".splitlines()[0]
        filename_node.fail(f"cannot read mesh '{filename}': {reason}")
    meshes = _collect_meshes(loaded)
    if not meshes:
        filename_node.fail(f"mesh '{filename}' contains no triangles")
    positions, indices, normals, uvs, colors = [], [], [], [], []
    has_normals = all(_has_file_normals(mm) for mm, _ in meshes)
    has_uvs = all(_uvs_of(mm) is not None for mm, _ in meshes)
    has_colors = any(_colors_of(mm) is not None for mm, _ in meshes)
    offset = 0
    for mm, node_transform in meshes:
        v = np.asarray(mm.vertices, dtype=np.float64)
        f = np.asarray(mm.faces, dtype=np.int64)
        if not np.all(np.isfinite(v)):
            bad = int(np.argwhere(~np.isfinite(v).all(axis=1))[0, 0])
            filename_node.fail(f"mesh '{filename}' has a non-finite vertex {bad}")
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            filename_node.fail(f"mesh '{filename}' has a face index out of range")
        positions.append(transform_point(node_transform, v))  # the object's place in the file
        indices.append(f + offset)
        if has_normals:
            normals.append(
                transform_normal(node_transform, np.asarray(mm.vertex_normals, np.float64))
            )
        if has_uvs:
            uvs.append(_uvs_of(mm))
        if has_colors:
            c = _colors_of(mm)
            colors.append(np.zeros((len(v), 3)) if c is None else c)
        offset += len(v)
    return (
        np.concatenate(positions),
        np.concatenate(indices),
        np.concatenate(normals) if has_normals else None,
        np.concatenate(uvs) if has_uvs else None,
        np.concatenate(colors) if has_colors else None,
    )


def _collect_meshes(loaded) -> list:
    """(trimesh.Trimesh, 4x4 placement in the file) for every triangle mesh in what was loaded."""
    import trimesh

    if isinstance(loaded, trimesh.Trimesh):
        return [(loaded, np.eye(4))] if len(loaded.faces) else []
    if isinstance(loaded, trimesh.Scene):
        # several objects per file, each instance with its node's transform; the transform is
        # applied here (not with Scene.dump) so the file's own normals survive
        out = []
        for node_name in loaded.graph.nodes_geometry:
            transform, geometry_name = loaded.graph[node_name]
            geometry = loaded.geometry.get(geometry_name)
            if isinstance(geometry, trimesh.Trimesh) and len(geometry.faces):
                out.append((geometry, np.asarray(transform, dtype=np.float64)))
        return out
    return []


def _has_file_normals(mesh) -> bool:
    # trimesh keeps normals read from the file in its cache; otherwise it would compute them
    return "vertex_normals" in mesh._cache.cache


def _colors_of(mesh) -> np.ndarray | None:
    """The mesh's vertex colors in [0, 1] (trimesh keeps them as 8-bit RGBA), or None."""
    visual = getattr(mesh, "visual", None)
    if getattr(visual, "kind", None) != "vertex":
        return None
    rgba = np.asarray(visual.vertex_colors)
    if rgba.ndim != 2 or len(rgba) != len(mesh.vertices) or rgba.shape[1] < 3:
        return None
    return rgba[:, :3].astype(np.float64) / 255.0


def _uvs_of(mesh) -> np.ndarray | None:
    uv = getattr(getattr(mesh, "visual", None), "uv", None)
    if uv is None or len(uv) != len(mesh.vertices):
        return None
    return np.asarray(uv, dtype=np.float64)
