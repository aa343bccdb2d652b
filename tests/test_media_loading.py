"""Participating media as the loader reads them (pyrt/media.py, pyrt/scene.py), no rendering:
the coefficients of homogeneous and exporter-style nanovdb media, how materials and the camera
name their media (the exporter's "<name> volume" / "<name>_volume" spelling, inline objects),
which integrator and feature flags a scene gets, the closed-surface rule for interior media,
bad input (one-line SceneErrors naming the JSON path; exit code 2 from the CLI with the
existing output untouched), and the shipped scenes/media_*.json."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from harness import scene_from_dict

import pyrt
from pyrt.flatten import flatten

SCENES = Path(__file__).resolve().parent.parent / "scenes"

FOG = {"name": "fog", "type": "homogeneous", "albedo": 0.9, "total": 0.5}
WHITE = {"name": "white", "type": "diffuse", "color": 0.5}


def scene_with(medium: dict | None = None, surface: dict | None = None, **top: Any) -> dict:
    """A small scene: one medium ``m`` inside a transparent sphere (or ``surface``)."""
    media = [{**medium, "name": "m"}] if medium is not None else []
    shell = {"name": "shell", "type": "transparent", "interior medium": "m"}
    sphere = {"type": "sphere", "radius": 1, "material": "shell"}
    scene = {
        "camera": {"transform": {"from": [0, 0, 4], "at": [0, 0, 0]}, "resolution": [8, 8]},
        "media": media,
        "materials": [WHITE, shell] if medium is not None else [WHITE],
        "surfaces": [surface or sphere] if medium is not None or surface else [],
    }
    scene.update(top)
    return scene


def load(data: dict, directory: Path | str = ".") -> pyrt.scene.Scene:
    return scene_from_dict(data, directory)


def only_medium(data: dict) -> pyrt.media.Medium:
    scene = load(data)
    assert len(scene.media) == 1
    return scene.media[0]


# ---- homogeneous --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "albedo, real, total",
    [
        (0.8, 1.0, 2.0),
        ([0.9, 0.5, 0.1], 0.25, [1.0, 2.0, 4.0]),
        (1.0, 0.5, 3.0),  # scattering only
        (0.0, 1.0, [0.2, 2.0, 20.0]),  # absorbing only
        (0.3, 0.0, 1.5),  # all null
    ],
)
def test_homogeneous_coefficients(albedo, real, total):
    data = {"type": "homogeneous", "albedo": albedo, "total": total, "real fraction": real}
    scene = load(scene_with(data))
    m = scene.media[0]
    a, t = np.broadcast_to(albedo, 3), np.broadcast_to(total, 3)
    assert np.allclose(m.sigma_s, a * real * t)
    assert np.allclose(m.sigma_a, (1 - a) * real * t)
    assert np.allclose(m.sigma_n, (1 - real) * t)
    assert np.allclose(m.sigma_t, real * t)
    assert m.g == 0.0
    # the device record: the majorant is the whole of "total"
    record = flatten(scene).media[0]
    assert np.allclose(record["sigma_maj"], t)
    assert np.allclose(record["sigma_s"], a * real * t)
    assert np.allclose(record["sigma_a"], (1 - a) * real * t)
    assert record["scatters"] == int(np.any(a * real * t > 0))
    assert record["has_null"] == int(real < 1)


def test_homogeneous_defaults():
    m = only_medium(scene_with({"type": "homogeneous"}))  # albedo 0.5, total 1, real 1
    assert np.allclose(m.sigma_s, 0.5) and np.allclose(m.sigma_a, 0.5)
    assert np.all(m.sigma_n == 0.0)
    assert m.g == 0.0  # isotropic
    assert not m.is_chromatic


@pytest.mark.parametrize(
    "phase, g",
    [
        ({"type": "isotropic"}, 0.0),
        ({"type": "hg", "g": 0.7}, 0.7),
        ({"type": "hg", "g": -0.999}, -0.999),
        ({"type": "hg", "g": 0.999}, 0.999),
        ({"type": "hg"}, 0.0),
        ({"type": "henyey-greenstein", "g": 0.3}, 0.3),
    ],
)
def test_phase_functions(phase, g):
    scene = load(scene_with({"type": "homogeneous", "phase function": phase}))
    assert scene.media[0].g == pytest.approx(g)
    assert flatten(scene).media[0]["g"] == pytest.approx(g)


# ---- nanovdb, as the Blender exporter writes a Principled Volume --------------------------------


def principled(density: float, color=(0.8, 0.6, 0.4), absorption=(0.0, 0.5, 0.0), **extra):
    """What blender-darts-export writes for a Principled Volume node."""
    c, ab = np.array(color), np.array(absorption)
    return {
        "type": "nanovdb",
        "density": density,
        "sigma_s": c.tolist(),
        "sigma_a": ((1 - c) * (1 - ab)).tolist(),
        "phase function": {"type": "hg", "g": 0.25},
        **extra,
    }


@pytest.mark.parametrize("density", [1.0, 0.5, 0.0, 7.5])
def test_principled_volume_without_grid_is_homogeneous(density):
    data = principled(density, gridname="density")  # Blender's default density attribute
    m = only_medium(scene_with(data))
    assert np.allclose(m.sigma_s, density * np.array(data["sigma_s"]))
    assert np.allclose(m.sigma_a, density * np.array(data["sigma_a"]))
    assert np.all(m.sigma_n == 0.0)
    assert m.g == pytest.approx(0.25)


def test_nanovdb_defaults_and_transform_accepted():
    m = only_medium(scene_with({"type": "nanovdb", "transform": {"translate": [1, 2, 3]}}))
    assert np.allclose(m.sigma_s, 1.0) and np.allclose(m.sigma_a, 0.0)


def test_nanovdb_with_a_grid_file_is_an_error():
    data = scene_with(principled(1.0, gridname="density", filename="smoke.nvdb"))
    with pytest.raises(pyrt.SceneError) as info:
        load(data)
    assert info.value.path == "media[0].filename"
    assert "heterogeneous" in info.value.message and "not support" in info.value.message
    assert "\n" not in str(info.value)


def test_exporter_volume_absorption_has_no_scattering():
    """Volume Absorption: albedo 0, total = 1 - sqrt(color) per channel, isotropic."""
    total = (1 - np.sqrt([0.9, 0.5, 0.1])).tolist()
    data = {
        "type": "homogeneous",
        "albedo": 0,
        "total": total,
        "phase function": {"type": "isotropic"},
    }
    scene = load(scene_with(data))
    m = scene.media[0]
    assert np.all(m.sigma_s == 0.0)
    assert np.allclose(m.sigma_a, total)
    assert m.is_chromatic
    record = flatten(scene).media[0]
    assert record["scatters"] == 0 and record["has_null"] == 0


def test_exporter_volume_scatter_reads_albedo_and_total():
    data = {"type": "homogeneous", "albedo": [0.8, 0.8, 0.8], "total": 2.0, "real fraction": 1,
            "phase function": {"type": "hg", "g": 0.4}}  # fmt: skip
    m = only_medium(scene_with(data))
    assert np.allclose(m.sigma_s, 1.6) and np.allclose(m.sigma_a, 0.4) and m.g == 0.4


def test_chromatic_flag():
    chromatic = flatten(load(scene_with({"type": "homogeneous", "total": [0.2, 2, 20]})))
    grey = flatten(load(scene_with({"type": "homogeneous", "total": 2})))
    tinted = flatten(load(scene_with({"type": "homogeneous", "albedo": [1, 0.5, 0.5]})))
    assert "HAS_CHROMATIC_MEDIA" in chromatic.flags
    assert "HAS_CHROMATIC_MEDIA" not in grey.flags
    assert "HAS_CHROMATIC_MEDIA" in tinted.flags  # equal sigma_t, different sigma_s


# ---- how media are named ------------------------------------------------------------------------


def test_exporter_volume_name_resolves_to_the_sanitized_entry():
    """The exporter refers to "<material> volume" and names the entry "<material>_volume"."""
    data = scene_with(principled(1.0))
    data["media"] = [
        {"name": "Other_volume", **principled(2.0)},
        {"name": "Smoke_volume", **principled(1.0)},
    ]
    smoke = {"name": "Smoke", "type": "transparent", "interior medium": "Smoke volume"}
    data["materials"][1] = smoke
    data["surfaces"][0]["material"] = "Smoke"
    scene = load(data)
    smoke = next(m for m in scene.materials if m.name == "Smoke")
    assert smoke.interior_medium == 1 and scene.media[1].name == "Smoke_volume"
    flat = flatten(scene)
    assert (
        int(flat.materials[[m.name for m in scene.materials].index("Smoke")]["medium_inside"]) == 1
    )


def test_exact_medium_name_wins_over_the_sanitized_one():
    data = scene_with(FOG)
    data["media"] = [{**FOG, "name": "a_b"}, {**FOG, "name": "a b"}]
    data["materials"][1]["interior medium"] = "a b"
    assert load(data).materials[1].interior_medium == 1


def test_inline_medium_on_listed_and_inline_materials():
    inline = {"type": "homogeneous", "albedo": 1, "total": 3}
    data = scene_with(FOG)
    data["materials"][1]["interior medium"] = inline
    data["surfaces"].append(
        {
            "type": "sphere",
            "radius": 0.5,
            "transform": {"translate": [3, 0, 0]},
            "material": {
                "type": "dielectric",
                "ior": 1.5,
                "interior medium": {**inline, "total": 5},
            },
        }
    )
    scene = load(data)
    assert len(scene.media) == 3  # "m" plus the two inline ones
    shell = scene.materials[1]
    assert np.allclose(scene.media[shell.interior_medium].sigma_s, 3.0)
    glass = scene.materials[-1]
    assert np.allclose(scene.media[glass.interior_medium].sigma_s, 5.0)
    assert "HAS_MEDIA" in flatten(scene).flags


def test_camera_medium_resolves():
    data = scene_with(FOG)
    data["media"].append({**FOG, "name": "world_medium", "total": 0.1})
    data["camera"]["medium"] = "world medium"  # as the exporter writes the world volume
    scene = load(data)
    assert scene.camera.medium == 1
    flat = flatten(scene)
    assert int(flat.camera["medium"].item()) == 1 and "HAS_MEDIA" in flat.flags
    # a camera medium alone (no interior media) makes the scene a media scene too
    alone = {
        "camera": {"resolution": [8, 8], "medium": "fog"},
        "media": [FOG],
        "materials": [WHITE],
        "surfaces": [{"type": "sphere", "material": "white"}],
    }
    scene = load(alone)
    assert scene.camera.medium == 0 and scene.integrator.kind == "volpath"
    assert "HAS_MEDIA" in flatten(scene).flags
    # without a medium the camera is in vacuum
    assert int(flatten(load(scene_with(FOG))).camera["medium"].item()) == -1


# ---- integrator and feature flags ---------------------------------------------------------------


@pytest.mark.parametrize("name", ["volpath", "volume path tracer mis", "volume path tracer"])
def test_volpath_integrator_names(name):
    scene = load(scene_with(FOG, integrator={"type": name, "max bounces": 17}))
    assert scene.integrator.kind == "volpath" and scene.integrator.max_bounces == 17
    # and without media too (a plain surface scene rendered by the volumetric tracer)
    assert load(scene_with(integrator={"type": name})).integrator.kind == "volpath"


@pytest.mark.parametrize("name", ["path tracer mis", "path tracer nee", "path tracer mats"])
def test_media_scene_gets_volpath_whatever_integrator(name):
    scene = load(scene_with(FOG, integrator={"type": name, "max bounces": 9}))
    assert scene.integrator.kind == "volpath" and scene.integrator.max_bounces == 9


def _surface_scene(mesh: bool, tmp_path: Path) -> dict:
    data = scene_with()
    data["surfaces"] = [{"type": "sphere", "radius": 1, "material": "white"}]
    if mesh:
        (tmp_path / "cube.obj").write_text(cube_obj())
        data["surfaces"].append({"type": "mesh", "filename": "cube.obj", "material": "white"})
    return data


@pytest.mark.parametrize("mesh", [False, True], ids=["spheres", "mesh"])
def test_unreferenced_media_compile_no_media_code(mesh, tmp_path):
    plain = _surface_scene(mesh, tmp_path)
    del plain["media"]
    empty = copy.deepcopy(plain) | {"media": []}
    unused = copy.deepcopy(plain) | {"media": [FOG, {**FOG, "name": "smoke"}]}
    flats = [flatten(load(d, tmp_path)) for d in (plain, empty, unused)]
    for flat in flats:
        assert flat.flags == flats[0].flags and flat.defines == flats[0].defines
        assert not {"HAS_MEDIA", "HAS_CHROMATIC_MEDIA", "INTEGRATOR_VOLPATH"} & flat.flags
        assert "INTEGRATOR_MIS" in flat.flags
    assert ("RAY_BUNDLES" if mesh else "PACKET_PATHS") in flats[0].flags
    assert load(unused, tmp_path).integrator.kind == "mis"
    assert len(load(unused, tmp_path).media) == 2  # parsed (and checked), just not used


@pytest.mark.parametrize("mesh", [False, True], ids=["spheres", "mesh"])
def test_referenced_media_compile_volpath_without_packets_or_bundles(mesh, tmp_path):
    data = _surface_scene(mesh, tmp_path)
    data["media"] = [FOG]
    data["camera"]["medium"] = "fog"
    flat = flatten(load(data, tmp_path))
    assert {"HAS_MEDIA", "INTEGRATOR_VOLPATH"} <= flat.flags
    assert not {"PACKET_PATHS", "RAY_BUNDLES", "INTEGRATOR_MIS"} & flat.flags


# ---- the closed-surface rule --------------------------------------------------------------------


def cube_quads(split: bool = False) -> tuple[list, list, list]:
    """A cube [-1, 1]^3: positions, its six faces as outward-wound quads (1-based indices into
    the positions) and their normals; ``split``: 4 positions per face (24), as OBJ exporters
    write flat-shaded cubes once normals are per face."""
    corners = [2.0 * np.array(c) - 1.0 for c in np.ndindex(2, 2, 2)]
    positions = [] if split else [c.tolist() for c in corners]
    quads, normals = [], []
    for axis in range(3):
        for side in (-1.0, 1.0):
            normal = np.zeros(3)
            normal[axis] = side
            u, v = (axis + 1) % 3, (axis + 2) % 3
            face = sorted(
                (c for c in corners if c[axis] == side), key=lambda c: np.arctan2(c[v], c[u])
            )
            if np.dot(np.cross(face[1] - face[0], face[2] - face[0]), normal) < 0:
                face.reverse()
            normals.append(normal.tolist())
            if split:
                quads.append([len(positions) + k for k in (1, 2, 3, 4)])
                positions += [c.tolist() for c in face]
            else:
                quads.append([positions.index(c.tolist()) + 1 for c in face])
    return positions, quads, normals


def cube_obj(
    inward: bool = False, drop_faces: int = 0, split: bool = False, normals: bool | None = None
) -> str:
    """The cube as OBJ text; ``normals`` (default: ``split``): one ``vn`` per face, which the
    faces name (``f 1//1 ...``), as the Blender exporter writes flat-shaded meshes."""
    positions, quads, face_normals = cube_quads(split)
    normals = split if normals is None else normals
    lines = [f"v {x:g} {y:g} {z:g}" for x, y, z in positions]
    if normals:
        lines += [f"vn {x:g} {y:g} {z:g}" for x, y, z in face_normals]
    triangles = []
    for i, q in enumerate(quads):
        tris = [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
        triangles += [(t[::-1] if inward else t, i + 1) for t in tris]
    for tri, n in triangles[: len(triangles) - drop_faces]:
        lines.append("f " + " ".join(f"{k}//{n}" if normals else f"{k}" for k in tri))
    return "\n".join(lines) + "\n"


def signed_volume(mesh) -> float:
    p = mesh.positions[mesh.indices]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


def mesh_scene(tmp_path: Path, obj: str, transform: Any = None) -> dict:
    (tmp_path / "box.obj").write_text(obj)
    surface = {"type": "mesh", "filename": "box.obj", "material": "shell"}
    if transform is not None:
        surface["transform"] = transform
    data = scene_with(FOG)
    data["surfaces"].append(surface)
    return data


def test_cube_helper_is_outward():
    positions, quads, _ = cube_quads()
    assert len(positions) == 8 and len(quads) == 6


def test_closed_cube_loads_and_keeps_its_winding(tmp_path):
    scene = load(mesh_scene(tmp_path, cube_obj()), tmp_path)
    assert len(scene.meshes) == 1 and len(scene.meshes[0].indices) == 12
    assert signed_volume(scene.meshes[0]) == pytest.approx(8.0)
    assert "HAS_MEDIA" in flatten(scene).flags


def test_inward_cube_is_turned_outward(tmp_path):
    scene = load(mesh_scene(tmp_path, cube_obj(inward=True)), tmp_path)
    assert signed_volume(scene.meshes[0]) == pytest.approx(8.0)


def test_mirrored_cube_is_turned_outward(tmp_path):
    """A transform with a negative determinant turns an outward file inward in world space."""
    scene = load(mesh_scene(tmp_path, cube_obj(), {"scale": [-0.5, 0.5, 0.5]}), tmp_path)
    assert signed_volume(scene.meshes[0]) == pytest.approx(1.0)


def test_split_vertex_cube_counts_as_closed(tmp_path):
    obj = cube_obj(split=True)
    assert obj.count("\nv ") + obj.startswith("v ") == 24 and obj.count("vn ") == 6
    scene = load(mesh_scene(tmp_path, obj), tmp_path)
    assert len(scene.meshes[0].positions) == 24
    assert signed_volume(scene.meshes[0]) == pytest.approx(8.0)
    inward = load(mesh_scene(tmp_path, cube_obj(split=True, inward=True)), tmp_path)
    assert signed_volume(inward.meshes[0]) == pytest.approx(8.0)


def test_exporter_style_cube_counts_as_closed(tmp_path):
    """8 positions and 6 face normals named by the faces (the exporter's flat-shaded cube)."""
    for inward in (False, True):
        obj = cube_obj(inward=inward, normals=True)
        assert obj.count("v ") == 8 and obj.count("vn ") == 6 and "//" in obj
        scene = load(mesh_scene(tmp_path, obj), tmp_path)
        assert signed_volume(scene.meshes[0]) == pytest.approx(8.0)


def test_open_mesh_with_interior_medium_is_an_error(tmp_path):
    data = mesh_scene(tmp_path, cube_obj(drop_faces=2))  # one side of the cube missing
    with pytest.raises(pyrt.SceneError) as info:
        load(data, tmp_path)
    assert info.value.path == "surfaces[1].filename"
    assert "closed surface" in info.value.message and "4 open edges" in info.value.message
    assert "\n" not in str(info.value)


def test_open_mesh_without_a_medium_is_fine(tmp_path):
    data = mesh_scene(tmp_path, cube_obj(drop_faces=2))
    data["surfaces"][1]["material"] = "white"
    assert len(load(data, tmp_path).meshes) == 1


OPEN_SURFACES = {
    "quad": {"type": "quad", "size": 1},
    "disk": {"type": "disk", "radius": 1},
    "triangle": {"type": "triangle", "positions": [[0, 0, 0], [1, 0, 0], [0, 1, 0]]},
}


@pytest.mark.parametrize("kind", OPEN_SURFACES)
@pytest.mark.parametrize("inline", [False, True], ids=["named", "inline"])
def test_open_shape_with_interior_medium_is_an_error(kind, inline):
    data = scene_with(FOG)
    material = copy.deepcopy(data["materials"][1]) if inline else "shell"
    if inline:
        del material["name"]
    data["surfaces"].append({**OPEN_SURFACES[kind], "material": material})
    with pytest.raises(pyrt.SceneError) as info:
        load(data)
    assert info.value.path == "surfaces[1].material"
    message = info.value.message
    assert "interior medium" in message and "closed surface" in message
    assert f"a {kind} is open" in message
    # the same shape with an ordinary material loads
    data["surfaces"][1]["material"] = "white"
    load(data)


# ---- bad input ----------------------------------------------------------------------------------

BAD_BASE: dict[str, Any] = {
    "camera": {"transform": {"from": [0, 0, 3], "at": [0, 0, 0]}, "resolution": [8, 8]},
    "media": [FOG],
    "materials": [WHITE, {"name": "shell", "type": "transparent", "interior medium": "fog"}],
    "surfaces": [{"type": "sphere", "radius": 1, "material": "shell"}],
}
OUTPUT_BYTES = b"an existing output image that must survive\n"


def bad(change) -> dict:
    scene = copy.deepcopy(BAD_BASE)
    change(scene)
    return scene


def set_medium(**values):
    return lambda s: s["media"][0].update(values)


def add_surface(surface: dict):
    return lambda s: s["surfaces"].append(surface)


def replace_medium(medium: dict):
    return lambda s: s["media"].__setitem__(0, {"name": "fog", **medium})


@dataclass
class Bad:
    name: str
    scene: dict
    path: str
    messages: tuple[str, ...]
    files: dict[str, str] = field(default_factory=dict)


BAD = [
    Bad(
        "unknown medium name",
        bad(lambda s: s["materials"][1].update({"interior medium": "smoke"})),
        "materials[1].interior medium",
        ("unknown medium 'smoke'", "known media: 'fog'"),
    ),
    Bad(
        "unknown camera medium",
        bad(lambda s: s["camera"].update({"medium": "world medium"})),
        "camera.medium",
        ("unknown medium 'world medium'", "'fog'"),
    ),
    Bad(
        "unknown medium without any media",
        bad(lambda s: s.update({"media": []})),
        "materials[1].interior medium",
        ("unknown medium 'fog'", "no 'media'"),
    ),
    Bad(
        "duplicate medium name",
        bad(lambda s: s["media"].append({**FOG, "total": 2})),
        "media[1].name",
        ("duplicate medium name 'fog'",),
    ),
    Bad(
        "medium without a name",
        bad(lambda s: s["media"][0].pop("name")),
        "media[0]",
        ("needs a 'name'",),
    ),
    Bad(
        "media not a list",
        bad(lambda s: s.update({"media": FOG})),
        "media",
        ("must be a list",),
    ),
    Bad(
        "g = 1",
        bad(set_medium(**{"phase function": {"type": "hg", "g": 1}})),
        "media[0].phase function.g",
        ("g must be in (-1, 1)", "got 1"),
    ),
    Bad(
        "g = -1.5",
        bad(set_medium(**{"phase function": {"type": "hg", "g": -1.5}})),
        "media[0].phase function.g",
        ("g must be in (-1, 1)", "got -1.5"),
    ),
    Bad(
        "g that rounds to 1 in float32",
        bad(set_medium(**{"phase function": {"type": "hg", "g": 0.99999998}})),
        "media[0].phase function.g",
        ("g must be in (-1, 1)", "float32"),
    ),
    Bad(
        "density x sigma beyond float32",
        bad(replace_medium({"type": "nanovdb", "density": 1e20, "sigma_s": 1e20})),
        "media[0].density",
        ("beyond the supported 1e+30",),
    ),
    Bad(
        "negative total",
        bad(set_medium(total=[1, -0.5, 1])),
        "media[0].total",
        ("must be >= 0", "-0.5"),
    ),
    Bad(
        "negative sigma_s",
        bad(replace_medium(principled(1.0, (0.5, -0.2, 0.5)))),
        "media[0].sigma_s",
        ("must be >= 0", "-0.2"),
    ),
    Bad(
        "negative sigma_a",
        bad(replace_medium({"type": "nanovdb", "sigma_a": -1})),
        "media[0].sigma_a",
        ("must be >= 0",),
    ),
    Bad(
        "negative density",
        bad(replace_medium(principled(-1.0))),
        "media[0].density",
        ("density must be >= 0",),
    ),
    Bad(
        "albedo > 1",
        bad(set_medium(albedo=[0.5, 1.2, 0.5])),
        "media[0].albedo",
        ("must be in [0, 1]", "1.2"),
    ),
    Bad(
        "negative albedo",
        bad(set_medium(albedo=-0.1)),
        "media[0].albedo",
        ("must be >= 0",),
    ),
    Bad(
        "real fraction > 1",
        bad(set_medium(**{"real fraction": 1.5})),
        "media[0].real fraction",
        ("real fraction must be in [0, 1]", "1.5"),
    ),
    Bad(
        "real fraction < 0",
        bad(set_medium(**{"real fraction": -0.25})),
        "media[0].real fraction",
        ("real fraction must be in [0, 1]", "-0.25"),
    ),
    Bad(
        "unknown medium type",
        bad(set_medium(type="heterogeneous")),
        "media[0].type",
        ("unknown medium type 'heterogeneous'", "homogeneous", "nanovdb"),
    ),
    Bad(
        "unknown phase function type",
        bad(set_medium(**{"phase function": {"type": "rayleigh"}})),
        "media[0].phase function.type",
        ("unknown phase function 'rayleigh'", "isotropic", "hg"),
    ),
    Bad(
        "unknown key in a phase function",
        bad(set_medium(**{"phase function": {"type": "isotropic", "g": 0.5}})),
        "media[0].phase function.g",
        ("unknown key 'g'",),
    ),
    Bad(
        "unknown key in a medium",
        bad(set_medium(colour=0.5)),
        "media[0].colour",
        ("unknown key 'colour'",),
    ),
    Bad(
        "unknown key in a nanovdb medium",
        bad(replace_medium({**principled(1.0), "albedo": 1})),
        "media[0].albedo",
        ("unknown key 'albedo'",),
    ),
    Bad(
        "unknown key in an inline medium",
        bad(lambda s: s["materials"][1].update({"interior medium": {**FOG, "density": 2}})),
        "materials[1].interior medium.density",
        ("unknown key 'density'",),
    ),
    Bad(
        "nanovdb grid file",
        bad(replace_medium(principled(1.0, filename="a.nvdb"))),
        "media[0].filename",
        ("heterogeneous",),
    ),
    Bad(
        "interior medium on a quad",
        bad(add_surface({"type": "quad", "material": "shell"})),
        "surfaces[1].material",
        ("closed surface", "a quad is open"),
    ),
    Bad(
        "interior medium on an open mesh",
        bad(add_surface({"type": "mesh", "filename": "open.obj", "material": "shell"})),
        "surfaces[1].filename",
        ("closed surface", "4 open edges"),
        {"open.obj": cube_obj(drop_faces=2)},
    ),
]


def write_bad(case: Bad, directory: Path) -> tuple[Path, Path]:
    scene = directory / "bad.json"
    scene.write_text(json.dumps(case.scene))
    for name, text in case.files.items():
        (directory / name).write_text(text)
    out = directory / "out.png"
    out.write_bytes(OUTPUT_BYTES)
    return scene, out


def test_bad_base_is_valid():
    scene = load(BAD_BASE)
    assert scene.materials[1].interior_medium == 0 and "HAS_MEDIA" in flatten(scene).flags


@pytest.mark.parametrize("case", BAD, ids=[c.name for c in BAD])
def test_bad_medium_raises_one_line_scene_error(case: Bad, tmp_path: Path):
    scene, _ = write_bad(case, tmp_path)
    with pytest.raises(pyrt.SceneError) as info:
        pyrt.load_scene(scene)
    error = info.value
    assert error.file == str(scene)
    assert error.path == case.path, error
    for fragment in case.messages:
        assert fragment in error.message, error
    assert "\n" not in str(error)


@pytest.mark.parametrize("case", BAD, ids=[c.name for c in BAD])
def test_bad_medium_cli_exit_code_2_and_output_kept(case: Bad, tmp_path: Path):
    import os

    scene, out = write_bad(case, tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    proc = subprocess.run(
        [sys.executable, "-m", "pyrt.cli", "render", str(scene), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        env=dict(os.environ, PYTHONWARNINGS="default"),
        cwd=tmp_path,
    )
    assert proc.returncode == 2, f"exit code {proc.returncode}: {proc.stderr}"
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"pyrt: error: {scene}: {case.path}: "), lines[0]
    for fragment in case.messages:
        assert fragment in lines[0], lines[0]
    assert proc.stdout == ""
    assert out.read_bytes() == OUTPUT_BYTES, "the existing output was changed"
    assert sorted(p.name for p in tmp_path.iterdir()) == before


# ---- the shipped example scenes -----------------------------------------------------------------

MEDIA_SCENES = sorted(SCENES.glob("media_*.json"))


def test_media_scenes_exist():
    names = {p.stem for p in MEDIA_SCENES}
    assert {
        "media_principled_density_1",
        "media_principled_density_0_5",
        "media_scattering_only",
        "media_nested_fog",
        "media_chromatic_smoke",
        "media_glass_scattering",
        "media_fog_spotlight",
    } <= names


@pytest.mark.parametrize("path", MEDIA_SCENES, ids=[p.stem for p in MEDIA_SCENES])
def test_media_scene_loads_and_flattens(path: Path):
    scene = pyrt.load_scene(path)
    flat = flatten(scene)
    assert "HAS_MEDIA" in flat.flags and "INTEGRATOR_VOLPATH" in flat.flags
    assert scene.integrator.kind == "volpath" and scene.integrator.max_bounces == 64
    assert scene.camera.width * scene.camera.height <= 320 * 240
    assert json.loads(path.read_text())["integrator"]["type"] == "volpath"
