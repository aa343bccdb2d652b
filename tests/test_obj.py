"""OBJ files as darts and its Blender exporter write them (pyrt/obj.py, pyrt/geometry.py):
per-corner normals and uvs, usemtl groups resolved against the scene's materials, encodings,
closed flat-shaded boundaries of media, and one-line errors for broken lines."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from harness import scene_from_dict

import pyrt
from pyrt import layout, meshgen
from pyrt.errors import SceneError, SceneWarning
from pyrt.flatten import flatten
from pyrt.obj import read_obj

# The cube's corners are (+-1, +-1, +-1); corner 4x + 2y + z has coordinates 2 (x, y, z) - 1.
CORNERS = np.array(
    [[2 * x - 1, 2 * y - 1, 2 * z - 1] for x in (0, 1) for y in (0, 1) for z in (0, 1)]
)
# Its faces: four corners counter-clockwise seen from outside, and the outward normal.
CUBE_FACES = [
    ([0, 1, 3, 2], [-1, 0, 0]),
    ([4, 6, 7, 5], [1, 0, 0]),
    ([0, 4, 5, 1], [0, -1, 0]),
    ([2, 3, 7, 6], [0, 1, 0]),
    ([0, 2, 6, 4], [0, 0, -1]),
    ([1, 5, 7, 3], [0, 0, 1]),
]
QUAD_UVS = [[0, 0], [1, 0], [1, 1], [0, 1]]


def flat_cube_obj(
    usemtl: list[str] | None = None, drop_faces: int = 0, inward: bool = False
) -> tuple[str, dict[str, np.ndarray]]:
    """A flat-shaded cube as Blender writes it: 8 v, 24 vn (one per face corner), 4 vt, and
    12 triangles ``f v/vt/vn``; ``usemtl[k]`` (if given) before face k's two triangles. Also
    what each triangle corner must get: its position, normal and uv, (T, 3, k)."""
    lines = [f"v {x} {y} {z}" for x, y, z in CORNERS]
    lines += [f"vn {n[0]} {n[1]} {n[2]}" for _, n in CUBE_FACES for _ in range(4)]
    lines += [f"vt {u} {v}" for u, v in QUAD_UVS]
    expected: dict[str, list] = {"positions": [], "normals": [], "uvs": []}
    triangles = [(face, k) for face in range(6) for k in ((0, 1, 2), (0, 2, 3))]
    for t, (face, k) in enumerate(triangles[: len(triangles) - drop_faces]):
        if usemtl is not None and t % 2 == 0:
            lines.append(f"usemtl {usemtl[face]}")
        quad, normal = CUBE_FACES[face]
        order = k[::-1] if inward else k
        lines.append("f " + " ".join(f"{quad[c] + 1}/{c + 1}/{4 * face + c + 1}" for c in order))
        expected["positions"].append([CORNERS[quad[c]] for c in order])
        expected["normals"].append([normal] * 3)
        expected["uvs"].append([QUAD_UVS[c] for c in order])
    return "\n".join(lines) + "\n", {k: np.array(v, float) for k, v in expected.items()}


def uv_sphere_obj(rows: int = 8, cols: int = 12) -> tuple[str, dict[str, np.ndarray]]:
    """A unit latitude-longitude sphere with a uv seam: the positions of longitude 0 are
    written once, their texture coordinates twice (u = 0 and u = 1), as Blender writes a UV
    sphere; smooth normals, one per position. Also the expected corner data, as above."""
    positions = [[0.0, 0.0, 1.0]]
    for i in range(1, rows):
        theta = np.pi * i / rows
        for j in range(cols):
            phi = 2 * np.pi * j / cols
            positions.append(
                [np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)]
            )
    positions.append([0.0, 0.0, -1.0])
    south = len(positions) - 1
    uvs = [[0.5, 1.0], [0.5, 0.0]]  # the poles
    for i in range(1, rows):
        uvs += [[j / cols, 1.0 - i / rows] for j in range(cols + 1)]

    def v(i: int, j: int) -> int:  # 0-based position of ring i, longitude j
        return 0 if i == 0 else south if i == rows else 1 + (i - 1) * cols + j % cols

    def vt(i: int, j: int) -> int:
        return 0 if i == 0 else 1 if i == rows else 2 + (i - 1) * (cols + 1) + j

    triangles = []
    for i in range(rows):
        for j in range(cols):
            a, b, c, d = (i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)
            if i > 0:
                triangles.append((a, b, d))
            if i < rows - 1:
                triangles.append((b, c, d))
    lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in positions]
    lines += [f"vt {u:.9f} {w:.9f}" for u, w in uvs]
    lines += [f"vn {x:.9f} {y:.9f} {z:.9f}" for x, y, z in positions]
    for tri in triangles:
        lines.append("f " + " ".join(f"{v(*c) + 1}/{vt(*c) + 1}/{v(*c) + 1}" for c in tri))
    p = np.array(positions)
    uv = np.array(uvs)
    corner_v = np.array([[v(*c) for c in tri] for tri in triangles])
    corner_vt = np.array([[vt(*c) for c in tri] for tri in triangles])
    expected = {"positions": p[corner_v], "normals": p[corner_v], "uvs": uv[corner_vt]}
    return "\n".join(lines) + "\n", expected


def mesh_scene(
    directory: Path, obj: str | bytes, materials: list | None = None, **entry
) -> pyrt.scene.Scene:
    path = directory / "mesh.obj"
    path.write_bytes(obj if isinstance(obj, bytes) else obj.encode())
    surface = {"type": "mesh", "filename": "mesh.obj", "material": "default"} | entry
    data = {
        "camera": {},
        "materials": materials or [{"type": "diffuse", "name": "default", "color": 0.2}],
        "surfaces": [surface],
    }
    return scene_from_dict(data, directory)


def corner_data(scene: pyrt.scene.Scene) -> dict[str, np.ndarray]:
    """Every triangle corner's position, normal and uv, over the scene's meshes in order."""
    out: dict[str, list] = {"positions": [], "normals": [], "uvs": []}
    for mesh in scene.meshes:
        out["positions"].append(mesh.positions[mesh.indices])
        out["normals"].append(mesh.normals[mesh.indices])
        out["uvs"].append(mesh.uvs[mesh.indices])
    return {k: np.concatenate(v) for k, v in out.items()}


# ---- per-corner normals and uvs ----------------------------------------------------------------


def test_flat_cube_keeps_one_normal_and_uv_per_face_corner(tmp_path):
    import trimesh

    obj, expected = flat_cube_obj()
    scene = mesh_scene(tmp_path, obj)
    (mesh,) = scene.meshes
    assert len(mesh.indices) == 12 and len(mesh.positions) == 24  # split by (v, vt, vn)
    got = corner_data(scene)
    for key in ("positions", "normals", "uvs"):
        np.testing.assert_allclose(got[key], expected[key], atol=1e-12, err_msg=key)
    # trimesh's own per-face data of the file (it splits corners unless told to keep order)
    reference = trimesh.load(str(tmp_path / "mesh.obj"), process=False)
    np.testing.assert_allclose(got["positions"], reference.vertices[reference.faces], atol=1e-12)
    np.testing.assert_allclose(
        got["normals"], reference.vertex_normals[reference.faces], atol=1e-12
    )
    np.testing.assert_allclose(got["uvs"], reference.visual.uv[reference.faces], atol=1e-12)


def test_uv_sphere_keeps_both_uvs_at_its_seam(tmp_path):
    obj, expected = uv_sphere_obj()
    scene = mesh_scene(tmp_path, obj)
    got = corner_data(scene)
    for key in ("positions", "normals", "uvs"):
        np.testing.assert_allclose(got[key], expected[key], atol=1e-8, err_msg=key)
    (mesh,) = scene.meshes
    # the seam's positions (longitude 0, y = 0, x > 0) are two vertices each: u = 0 and u = 1
    seam = (np.abs(mesh.positions[:, 1]) < 1e-9) & (mesh.positions[:, 0] > 1e-6)
    assert sorted(set(mesh.uvs[seam, 0].round(9))) == [0.0, 1.0]
    assert len(np.unique(mesh.positions[seam].round(9), axis=0)) == seam.sum() // 2


def test_flat_cube_renders_flat(tmp_path):
    """Every pixel's normal AOV is one of the three visible faces' normals (one sample per
    pixel: a pixel sees one face); averaged vertex normals would vary across each face."""
    obj, _ = flat_cube_obj()
    (tmp_path / "cube.obj").write_text(obj)
    data = {
        "camera": {
            "transform": {"from": [3, 2.5, 4], "at": [0, 0, 0], "up": [0, 1, 0]},
            "vertical fov": 45,
            "resolution": [24, 24],
        },
        "surfaces": [{"type": "mesh", "filename": "cube.obj", "material": {"type": "diffuse"}}],
    }
    result = pyrt.Renderer(scene_from_dict(data, tmp_path), aovs=("normal",)).render(spp=1)
    normals = result.aovs["normal"].reshape(-1, 3)
    hit = np.linalg.norm(normals, axis=1) > 0.5
    faces = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    distance = np.linalg.norm(normals[hit][:, None] - faces[None], axis=2)
    assert distance.min(axis=1).max() < 2e-4  # the packed normals' precision
    assert np.all(np.bincount(distance.argmin(axis=1), minlength=3) >= 20)  # all three seen


def test_polygons_become_fans_and_negative_indices_count_back(tmp_path):
    pentagon_file = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 1.5 0\nf 1 2 3 5 4\n"
    obj = pentagon_file + "v 5 0 0\nv 6 0 0\nv 5 1 0\nf -3 -2 -1\n"
    (mesh,) = mesh_scene(tmp_path, obj).meshes
    corners = mesh.positions[mesh.indices]
    pentagon = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0.5, 1.5, 0], [0, 1, 0]])
    fans = [[pentagon[0], pentagon[k], pentagon[k + 1]] for k in (1, 2, 3)]
    np.testing.assert_array_equal(corners[:3], fans)
    np.testing.assert_array_equal(corners[3], [[5, 0, 0], [6, 0, 0], [5, 1, 0]])
    assert mesh.normals is None and mesh.uvs is None


def test_corners_without_normals_drop_the_files_normals(tmp_path):
    """Normals only where every corner names one (darts ignores partial normals too)."""
    obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\nf 1 3 2\n"
    (mesh,) = mesh_scene(tmp_path, obj).meshes
    assert mesh.normals is None and len(mesh.indices) == 2


def test_continued_lines_crlf_and_indented_statements(tmp_path):
    obj = "v 0 0 0\r\n  v 1 0 0\r\nv 0 \\\r\n1 0\r\n\tf 1 2 3\r\n"
    (mesh,) = mesh_scene(tmp_path, obj).meshes
    np.testing.assert_array_equal(
        mesh.positions[mesh.indices[0]], [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    )


# ---- usemtl ------------------------------------------------------------------------------------

EXPORTER_MATERIALS = [
    {"type": "diffuse", "name": "default", "color": 0.2},
    {
        "type": "two sided",
        "name": "Red_Paint",
        "both sides": {"type": "diffuse", "color": [0.8, 0.1, 0.1], "roughness": 0},
    },
    {
        "type": "two sided",
        "name": "Green_Paint",
        "both sides": {"type": "diffuse", "color": [0.1, 0.8, 0.1], "roughness": 0},
    },
    {"type": "emission", "name": "Lamp", "color": [4, 4, 4]},
]


def materials_of(scene: pyrt.scene.Scene) -> list[tuple[str, int]]:
    """(material name, triangle count) of every mesh, in order."""
    return [(scene.materials[m.material].name, len(m.indices)) for m in scene.meshes]


def test_exporter_scene_faces_take_their_usemtl_materials(tmp_path):
    """The exporter's single OBJ: faces before any usemtl and after an empty usemtl (Blender:
    no material) take the entry's "default"; the others the material of their usemtl name."""
    obj, _ = flat_cube_obj(usemtl=["Red_Paint", "Green_Paint", "", "Red_Paint", "default", "Lamp"])
    obj = obj.replace("usemtl Red_Paint\n", "", 1)  # face 0 comes before any usemtl
    scene = mesh_scene(
        tmp_path, obj, EXPORTER_MATERIALS, name="scene", **{"vertex colorspace": "srgb"}
    )
    # one mesh per material, in the order of first use; the wrapped ones by their color
    colors = [(scene.materials[m.material].color.tolist(), len(m.indices)) for m in scene.meshes]
    default, green, red, lamp = [0.2] * 3, [0.1, 0.8, 0.1], [0.8, 0.1, 0.1], [4.0] * 3
    assert colors == [(default, 6), (green, 2), (red, 2), (lamp, 2)]
    # every mesh keeps its corners' own normals: the faces are still flat
    for mesh in scene.meshes:
        n = mesh.normals[mesh.indices]
        assert np.all(np.abs(n - n[:, :1]).max(axis=(1, 2)) == 0.0)
    # the lamp's faces are lights (one per triangle), the others are not
    flat = flatten(scene)
    lights = flat.lights[: flat.light_count]
    assert np.count_nonzero(lights["type"] == layout.LIGHT_TRIANGLE) == 2


def test_usemtl_names_with_spaces_written_as_underscores_and_material_prefix(tmp_path):
    materials = [
        {"type": "diffuse", "name": "default", "color": 0.2},
        {"type": "diffuse", "name": "obj_Old Brick", "color": 0.5},
        {"type": "diffuse", "name": "obj_glass", "color": 0.7},
    ]
    obj, _ = flat_cube_obj(usemtl=["Old_Brick"] * 3 + ["glass"] * 3)
    scene = mesh_scene(tmp_path, obj, materials, **{"material prefix": "obj_"})
    assert materials_of(scene) == [("obj_Old Brick", 6), ("obj_glass", 6)]


def test_unknown_usemtl_name_is_a_one_line_error_from_the_cli(tmp_path):
    obj, _ = flat_cube_obj(
        usemtl=["Red_Paint", "Green_Paint", "Lamp", "Blue_Paint", "Lamp", "Lamp"]
    )
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "scene.obj").write_text(obj)
    line = obj.splitlines().index("usemtl Blue_Paint") + 1
    data = {
        "camera": {"resolution": [8, 8]},
        "materials": EXPORTER_MATERIALS,
        "surfaces": [
            {"type": "sphere", "radius": 0.1, "material": "default"},
            {"type": "mesh", "filename": "meshes/scene.obj", "material": "default"},
        ],
    }
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(data))
    proc = subprocess.run(
        [sys.executable, "-m", "pyrt.cli", "render", str(scene), "-o", str(tmp_path / "o.exr")],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    (message,) = proc.stderr.splitlines()
    assert message.startswith(f"pyrt: error: {scene}: surfaces[1].filename: "), message
    assert (
        f"usemtl 'Blue_Paint' at line {line} of meshes/scene.obj names no material; "
        "known: 'default', 'Red_Paint', 'Green_Paint', 'Lamp'"
    ) in message
    assert not (tmp_path / "o.exr").exists()


def test_an_obj_with_only_its_own_material_names_uses_the_entry_material(tmp_path):
    """An OBJ whose usemtl names are all foreign to the scene (its own .mtl): darts warns and
    uses the mesh entry's material; pyrt does the same."""
    obj, _ = flat_cube_obj(usemtl=["material_0", "material_1"] * 3)
    with pytest.warns(SceneWarning, match=r"usemtl names of mesh\.obj \('material_0', 'mater"):
        scene = mesh_scene(tmp_path, obj, material={"type": "diffuse", "color": 0.4})
    (mesh,) = scene.meshes
    assert len(mesh.indices) == 12
    np.testing.assert_allclose(scene.materials[mesh.material].color, 0.4)


def test_usemtl_groups_render_their_own_colors(tmp_path):
    """Three quads in one OBJ, each in a usemtl group of its own diffuse color, and a fourth
    before any usemtl (the entry's material): under a white sky of radiance 1 a diffuse
    plane facing it returns its albedo."""
    colors = {"red": [0.8, 0.1, 0.1], "green": [0.1, 0.8, 0.1], "blue": [0.1, 0.1, 0.8]}
    lines, faces = [], []
    for k, name in enumerate([None, "red", "green", "blue"]):
        x = -1.65 + 1.1 * k
        lines += [
            f"v {x + dx} {dy} 0" for dx, dy in ((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5))
        ]
        if name:
            faces.append(f"usemtl {name}")
        faces += [
            f"f {4 * k + 1} {4 * k + 2} {4 * k + 3}",
            f"f {4 * k + 1} {4 * k + 3} {4 * k + 4}",
        ]
    (tmp_path / "quads.obj").write_text("\n".join(lines + faces) + "\n")
    data = {
        "camera": {
            "transform": {"from": [0, 0, 4], "at": [0, 0, 0], "up": [0, 1, 0]},
            "vertical fov": 30,
            "resolution": [64, 16],
        },
        "background": 1.0,
        "integrator": {"type": "path tracer mis", "max bounces": 1},
        "materials": [{"type": "diffuse", "name": "grey", "color": 0.3}]
        + [{"type": "diffuse", "name": n, "color": c} for n, c in colors.items()],
        "surfaces": [{"type": "mesh", "filename": "quads.obj", "material": "grey"}],
    }
    image = pyrt.render(scene_from_dict(data, tmp_path), spp=8, seed=1).image
    # quad k's centre x = -1.65 + 1.1 k; the image spans x = +-4 tan(15 deg) * 4 (aspect 4)
    half_width = 4 * np.tan(np.radians(15)) * 4
    for k, color in enumerate([[0.3] * 3, *colors.values()]):
        column = int((-1.65 + 1.1 * k) / half_width * 32 + 32)
        block = image[6:10, column - 1 : column + 2].reshape(-1, 3)
        np.testing.assert_allclose(block.mean(axis=0), color, atol=0.02, err_msg=f"quad {k}")


def test_emissive_usemtl_group_lights_the_scene(tmp_path):
    """A lamp that is a usemtl group of the scene's one OBJ lights the floor (light sampling
    only) as the same lamp given as a mesh of its own does."""
    floor = ["v -2 -2 0", "v 2 -2 0", "v 2 2 0", "v -2 2 0"]
    lamp = ["v -0.3 -0.3 1", "v -0.3 0.3 1", "v 0.3 0.3 1", "v 0.3 -0.3 1"]  # facing down
    floor_faces = ["usemtl floor", "f 1 2 3", "f 1 3 4"]
    one = "\n".join(floor + lamp + floor_faces + ["usemtl lamp", "f 5 6 7", "f 5 7 8"]) + "\n"
    (tmp_path / "one.obj").write_text(one)
    (tmp_path / "floor.obj").write_text("\n".join(floor + floor_faces) + "\n")
    (tmp_path / "lamp.obj").write_text("\n".join(lamp + ["f 1 2 3", "f 1 3 4"]) + "\n")

    def scene(surfaces: list) -> pyrt.scene.Scene:
        data = {
            "camera": {
                "transform": {"from": [0, -3, 2.5], "at": [0, 0, 0], "up": [0, 0, 1]},
                "vertical fov": 50,
                "resolution": [16, 16],
            },
            "integrator": {"type": "path tracer nee", "max bounces": 1},
            "materials": [
                {"type": "diffuse", "name": "floor", "color": 0.7},
                {"type": "emission", "name": "lamp", "color": 10},
            ],
            "surfaces": surfaces,
        }
        return scene_from_dict(data, tmp_path)

    grouped = scene([{"type": "mesh", "filename": "one.obj", "material": "floor"}])
    separate = scene(
        [
            {"type": "mesh", "filename": "floor.obj", "material": "floor"},
            {"type": "mesh", "filename": "lamp.obj", "material": "lamp"},
        ]
    )
    flat = flatten(grouped)
    assert np.count_nonzero(flat.lights[: flat.light_count]["type"] == layout.LIGHT_TRIANGLE) == 2
    a = pyrt.render(grouped, spp=32, seed=3)
    b = pyrt.render(separate, spp=32, seed=4)
    assert a.image.mean() > 0.05
    mean_a, mean_b = a.image.mean(axis=(0, 1)), b.image.mean(axis=(0, 1))
    error = np.sqrt(a.variance_of_mean.mean(axis=(0, 1)) + b.variance_of_mean.mean(axis=(0, 1)))
    error /= np.sqrt(a.image.shape[0] * a.image.shape[1])
    assert np.all(np.abs(mean_a - mean_b) < 5 * error + 1e-6), (mean_a, mean_b, error)


# ---- encodings, vertex colorspace ----------------------------------------------------------------


def test_utf16_and_legacy_encoded_objs_load(tmp_path):
    obj, expected = flat_cube_obj(usemtl=["Matériau_rötlich"] * 6)
    materials = [
        {"type": "diffuse", "name": "default", "color": 0.2},
        {"type": "diffuse", "name": "Matériau rötlich", "color": 0.6},
    ]
    text = "# Würfel, exportiert unter Windows\n" + obj
    for encoding in ("utf-16", "utf-16-le", "cp1252"):  # with a byte-order mark, without, 8-bit
        scene = mesh_scene(tmp_path, text.encode(encoding), materials)
        assert materials_of(scene) == [("Matériau rötlich", 12)], encoding
        got = corner_data(scene)
        np.testing.assert_allclose(got["normals"], expected["normals"], err_msg=encoding)


def test_vertex_colorspace_is_accepted_and_checked(tmp_path):
    obj, _ = flat_cube_obj()
    obj = obj.replace("v 1 1 1", "v 1 1 1 0.5 0.2 0.1")  # a vertex color (the others: 0)
    scene = mesh_scene(tmp_path, obj, **{"vertex colorspace": "sRGB"})
    assert len(scene.meshes[0].indices) == 12
    with pytest.raises(SceneError) as err:
        mesh_scene(tmp_path, obj, **{"vertex colorspace": 2.2})
    assert err.value.path == "surfaces[0].vertex colorspace"


# ---- closed boundaries of media ------------------------------------------------------------------

MEDIUM_MATERIALS = [
    {"type": "diffuse", "name": "default", "color": 0.2},
    {"type": "transparent", "name": "Smoke", "interior medium": "smoke"},
]


def medium_scene(directory: Path, obj: str, material: str = "Smoke") -> pyrt.scene.Scene:
    (directory / "box.obj").write_text(obj)
    data = {
        "camera": {},
        "media": [{"name": "smoke", "type": "homogeneous", "albedo": 0.9, "total": 0.5}],
        "materials": MEDIUM_MATERIALS,
        "surfaces": [{"type": "mesh", "filename": "box.obj", "material": material}],
    }
    return scene_from_dict(data, directory)


def signed_volume(mesh) -> float:
    p = mesh.positions[mesh.indices]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


@pytest.mark.parametrize("inward", [False, True])
def test_flat_shaded_cube_bounds_a_medium(tmp_path, inward):
    """24 split vertices at 8 positions: welded by position, the cube is closed."""
    obj, _ = flat_cube_obj(inward=inward)
    scene = medium_scene(tmp_path, obj)
    (mesh,) = scene.meshes
    assert len(mesh.positions) == 24
    assert signed_volume(mesh) == pytest.approx(8.0)  # turned outwards where wound inwards


def test_medium_usemtl_group_is_checked_on_its_own(tmp_path):
    """In one OBJ, a closed cube whose usemtl group has a medium next to an open floor; the
    group must be closed by itself."""
    cube, _ = flat_cube_obj(usemtl=["Smoke"] * 6)
    floor = "v -3 -3 -1\nv 3 -3 -1\nv 3 3 -1\nv -3 3 -1\nusemtl default\nf 9 10 11\nf 9 11 12\n"
    scene = medium_scene(tmp_path, cube + floor, material="default")
    assert materials_of(scene) == [("Smoke", 12), ("default", 2)]
    assert signed_volume(scene.meshes[0]) == pytest.approx(8.0)
    open_cube, _ = flat_cube_obj(usemtl=["Smoke"] * 6, drop_faces=1)
    with pytest.raises(SceneError) as err:
        medium_scene(tmp_path, open_cube + floor, material="default")
    assert "material 'Smoke' has an interior medium" in str(err.value)
    assert "its usemtl group has 3 open edges" in str(err.value)


def test_open_flat_shaded_mesh_with_a_medium_is_an_error(tmp_path):
    obj, _ = flat_cube_obj(drop_faces=2)
    with pytest.raises(SceneError) as err:
        medium_scene(tmp_path, obj)
    assert err.value.path == "surfaces[0].filename"
    assert "this mesh has 4 open edges" in str(err.value)


# ---- broken lines ------------------------------------------------------------------------------

TRIANGLE = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n"


FACE_PROBLEMS = [
    ("f 1 2 4", "vertex index 4 is out of range (3 defined)"),
    ("f 1 2 -4", "vertex index -4 is out of range (3 defined)"),
    ("f 1 2 0", "index 0 (OBJ indices start at 1)"),
    ("f 1 2 three", "'three' is not an index"),
    ("f 1 2 3.0", "'3.0' is not an index"),
    ("f 1 2-3", "'2-3' is not an index"),
    ("f 1/1 2/2 3/1", "texture index 2 is out of range (1 defined)"),
    ("f 1//1 2//1 3//9", "normal index 9 is out of range (1 defined)"),
    ("f 1 2", "a face needs at least 3 corners"),
    ("f 1/1/1/1 2 3", "a face corner has more than three indices"),
    ("f /1 2/1 3/1", "a face corner has no vertex index"),
    ("f", "'f' without values"),
]


@pytest.mark.parametrize("face, problem", FACE_PROBLEMS)
def test_broken_face_lines_name_the_file_and_line(tmp_path, face, problem):
    obj = TRIANGLE + "f 1 2 3\r\n# a comment\n\n" + face + "\nf 1 2 3\n"
    with pytest.raises(SceneError) as err:
        mesh_scene(tmp_path, obj)
    message = str(err.value)
    assert err.value.path == "surfaces[0].filename"
    assert f"mesh 'mesh.obj': {problem} (line 9: {face})" in message, message
    assert "\n" not in message


@pytest.mark.parametrize(
    "line, problem",
    [
        ("v 1 2", "a vertex needs at least 3 values"),
        ("v 1 2 x", "'x' is not a number"),
        ("vn 0 1", "a normal needs at least 3 values"),
        ("v 1 nan 0", "non-finite vertex"),
    ],
)
def test_broken_vertex_lines_name_the_file_and_line(tmp_path, line, problem):
    """Line numbers count physical lines, also after a continued line."""
    obj = TRIANGLE + "v 0 \\\n0 1\n" + line + "\nf 1 2 3\n"
    with pytest.raises(SceneError) as err:
        mesh_scene(tmp_path, obj)
    assert f"mesh 'mesh.obj': {problem} (line 8: {line})" in str(err.value)


@pytest.mark.parametrize("face, problem", FACE_PROBLEMS)
def test_broken_face_lines_in_one_block_of_face_lines(tmp_path, face, problem):
    """The same errors and lines where the f lines are one block (read as one slice of the
    file) rather than lines between others."""
    obj = TRIANGLE + "f 1 2 3\nf 1 2 3\n" + face + "\nf 1 2 3\n"
    with pytest.raises(SceneError) as err:
        mesh_scene(tmp_path, obj)
    assert f"mesh 'mesh.obj': {problem} (line 8: {face})" in str(err.value)


@pytest.mark.parametrize(
    "lines, number, problem",
    [
        (["v 0 0 0", "v 1 2", "v 0 1 0"], 2, "a vertex needs at least 3 values"),
        (["v 0 0 0", "v 1 0 0", "v 1 2 x"], 3, "'x' is not a number"),
        (["  v 0 0 0", "v 1 0 0", "v 1 inf 0"], 3, "non-finite vertex"),
    ],
)
def test_broken_vertex_lines_in_one_block(tmp_path, lines, number, problem):
    obj = "\n".join(lines) + "\nvt 0 0\nvn 0 0 1\nvn 0 1\nf 1 2 3\n"
    with pytest.raises(SceneError) as err:
        mesh_scene(tmp_path, obj)
    assert f"mesh 'mesh.obj': {problem} (line {number}: {lines[number - 1].strip()})" in str(
        err.value
    )
    obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nvn 0 1\nf 1 2 3\n"
    with pytest.raises(SceneError, match=r"a normal needs at least 3 values \(line 6: vn 0 1\)"):
        mesh_scene(tmp_path, obj)


def test_blocks_of_lines_read_as_lines_between_others():
    """A file whose v, vt, vn and f lines are blocks (each read as one slice) gives the same
    mesh as the same lines with a comment after each (each kind read line by line)."""
    g = meshgen.displaced_sphere(600, seed=3)
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in g.positions.tolist()]
    lines += [f"  vt {u!r} {v!r}" for u, v in g.uvs.tolist()]
    lines += [f"vn {x!r} {y!r} {z!r}" for x, y, z in g.normals.tolist()]
    lines += ["f " + " ".join(f"{i + 1}/{i + 1}/{i + 1}" for i in t) for t in g.indices]
    lines.insert(len(lines) - 5, "f 1 2 3 4")  # a quad with another form
    blocks = read_obj(("\n".join(lines) + "\n").encode())
    mixed = read_obj(("\n# comment\n".join(lines) + "\n").encode())
    for key in ("positions", "triangles", "normals", "uvs", "triangle_material"):
        np.testing.assert_array_equal(getattr(blocks, key), getattr(mixed, key))
    assert blocks.normals is None  # the quad's corners have no normals
    np.testing.assert_array_equal(
        blocks.positions[blocks.triangles[:5]], g.positions[g.indices[:5]]
    )


def test_binary_garbage_is_not_a_text_file(tmp_path):
    with pytest.raises(SceneError, match="mesh 'mesh.obj': not a text file"):
        mesh_scene(tmp_path, bytes(range(256)) * 4)


def test_read_obj_keeps_usemtl_names_lines_and_groups():
    groups = ["", "usemtl a", "usemtl", "usemtl b", "usemtl a"]
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\n" + "".join(f"{g}\nf 1 2 3\n" for g in groups)[1:]
    assert text.splitlines()[4] == "usemtl a" and text.splitlines()[8] == "usemtl b"
    obj = read_obj(text.encode())
    assert obj.material_names == ["a", "b"] and obj.material_lines == [5, 9]
    np.testing.assert_array_equal(obj.triangle_material, [-1, 0, -1, 1, 0])


def test_vertex_colors_w_and_long_texture_coordinates():
    """``v x y z r g b`` gives colors (vertices of 3 values among them: 0), ``v x y z w`` none
    (w is ignored), and a uniform file with more values than read (``vt u v w``) still loads;
    5 values on a ``v`` line is an error naming the line."""
    colored = read_obj(b"v 0 0 0 1 0.5 0\nv 1 0 0\nv 0 1 0 0 0 0.25\nf 1 2 3\n")
    np.testing.assert_array_equal(colored.colors, [[1, 0.5, 0], [0, 0, 0], [0, 0, 0.25]])
    np.testing.assert_array_equal(colored.positions, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    weighted = read_obj(
        b"v 0 0 0 1\nv 1 0 0 1\nv 0 1 0 1\nvt 0 0 0\nvt 1 0 0\nvt 0 1 0\nf 1/1 2/2 3/3\n"
    )
    assert weighted.colors is None
    np.testing.assert_array_equal(weighted.uvs, [[0, 0], [1, 0], [0, 1]])
    with pytest.raises(ValueError, match=r"a vertex has 5 values .*\(line 2: v 1 0 0 1 1\)"):
        read_obj(b"v 0 0 0\nv 1 0 0 1 1\nv 0 1 0\nf 1 2 3\n")
