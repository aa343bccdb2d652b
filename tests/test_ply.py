"""Binary PLY files through pyrt's reader (pyrt/ply.py): equal to trimesh's loader on the files
both read, trimesh for the rest (ASCII, per-corner uv lists), one-line errors for broken files."""

from __future__ import annotations

import struct
import warnings
from pathlib import Path

import numpy as np
import pytest
from harness import scene_from_dict

from pyrt import meshgen
from pyrt.errors import SceneError
from pyrt.geometry import _read_ply, _read_with_trimesh
from pyrt.jsonpath import Node
from pyrt.ply import PlyError, PlyMesh, PlyUnsupported, read_ply
from pyrt.transform import transform_normal

NAMES = {
    "i1": "char",
    "u1": "uchar",
    "i2": "short",
    "u2": "ushort",
    "i4": "int",
    "u4": "uint",
    "f4": "float",
    "f8": "double",
}


def write_ply(
    path: Path,
    positions: np.ndarray,
    faces: list | np.ndarray,
    normals: np.ndarray | None = None,
    uvs: np.ndarray | None = None,
    uv_names: tuple[str, str] = ("s", "t"),
    endian: str = "<",
    vertex_type: str = "f4",
    count_type: str = "u1",
    index_type: str = "i4",
    extra_vertex: list[tuple[str, str]] = (),  # (name, type) after x y z
    face_before: list[tuple[str, str]] = (),  # fixed face properties before the index list
    face_after: list[tuple[str, str]] = (),
    before: list[tuple[str, int, list[tuple[str, str]]]] = (),  # elements before "vertex"
    after: list[tuple[str, int, list[tuple[str, str]]]] = (),  # elements after "face"
    ascii: bool = False,
    seed: int = 0,
) -> Path:
    """A PLY file written value by value, so its layout is exactly the one asked for; extra
    properties and elements get random values."""
    rng = np.random.default_rng(seed)
    vertex_props = [("x", vertex_type), ("y", vertex_type), ("z", vertex_type)]
    vertex_props += list(extra_vertex)
    if normals is not None:
        vertex_props += [("nx", vertex_type), ("ny", vertex_type), ("nz", vertex_type)]
    if uvs is not None:
        vertex_props += [(uv_names[0], vertex_type), (uv_names[1], vertex_type)]

    def random_values(props, n):
        return [
            rng.integers(0, 100, n) if t[0] in "iu" else rng.uniform(-1, 1, n) for _, t in props
        ]

    columns = [positions[:, 0], positions[:, 1], positions[:, 2]]
    columns += random_values(extra_vertex, len(positions))
    if normals is not None:
        columns += [normals[:, 0], normals[:, 1], normals[:, 2]]
    if uvs is not None:
        columns += [uvs[:, 0], uvs[:, 1]]
    elements = [(name, n, props, random_values(props, n)) for name, n, props in before]
    elements.append(("vertex", len(positions), vertex_props, columns))
    elements.append(("face", len(faces), None, None))
    elements += [(name, n, props, random_values(props, n)) for name, n, props in after]

    fmt = "ascii" if ascii else {"<": "binary_little_endian", ">": "binary_big_endian"}[endian]
    header = ["ply", f"format {fmt} 1.0", "comment written by tests/test_ply.py"]
    for name, n, props, _ in elements:
        header.append(f"element {name} {n}")
        if name == "face":
            props = [*face_before, ("LIST", ""), *face_after]
        for prop, t in props:
            if prop == "LIST":
                header.append(
                    f"property list {NAMES[count_type]} {NAMES[index_type]} vertex_indices"
                )
            else:
                header.append(f"property {NAMES[t]} {prop}")
    header.append("end_header")
    out = bytearray(("\n".join(header) + "\n").encode())
    face_extra_before = random_values(face_before, len(faces))
    face_extra_after = random_values(face_after, len(faces))

    def pack(t, value):
        if ascii:
            return (repr(float(value)) if t[0] == "f" else str(int(value))).encode() + b" "
        code = {"i1": "b", "u1": "B", "i2": "h", "u2": "H", "i4": "i", "u4": "I"}.get(t)
        code = code or {"f4": "f", "f8": "d"}[t]
        return struct.pack(endian + code, value.item() if hasattr(value, "item") else value)

    for name, n, props, values in elements:
        for i in range(n):
            if name == "face":
                for (_, t), column in zip(face_before, face_extra_before, strict=True):
                    out += pack(t, column[i])
                out += pack(count_type, len(faces[i]))
                for index in faces[i]:
                    out += pack(index_type, int(index))
                for (_, t), column in zip(face_after, face_extra_after, strict=True):
                    out += pack(t, column[i])
            else:
                for (_, t), column in zip(props, values, strict=True):
                    out += pack(t, column[i])
            if ascii:
                out[-1:] = b"\n"
    path.write_bytes(bytes(out))
    return path


def by_trimesh(path: Path):
    """What pyrt's trimesh path gives for the file (pyrt.geometry._read_with_trimesh), less
    its vertex colors."""
    return _read_with_trimesh(Node(str(path), "<test>", "filename"), path)[:4]


def by_pyrt(path: Path):
    """What pyrt's PLY path gives (pyrt.geometry._read_ply), after checking that pyrt's
    reader takes the file (rather than trimesh)."""
    read_ply(path.read_bytes())
    return _read_ply(Node(str(path), "<test>", "filename"), path)


def assert_equal_to(ply, expected) -> None:
    """``ply``: a PlyMesh, or the tuple of by_pyrt."""
    if isinstance(ply, tuple):
        ply = PlyMesh(*ply)
    positions, faces, normals, uvs = expected
    np.testing.assert_array_equal(ply.positions, positions)
    np.testing.assert_array_equal(ply.triangles, faces)
    assert ply.triangles.dtype == np.int64 and ply.positions.dtype == np.float64
    assert (ply.normals is None) == (normals is None)
    assert (ply.uvs is None) == (uvs is None)
    if normals is not None:
        np.testing.assert_array_equal(ply.normals, normals)
    if uvs is not None:
        np.testing.assert_array_equal(ply.uvs, uvs)


def sphere(triangles: int = 600, seed: int = 1) -> meshgen.GeneratedMesh:
    return meshgen.displaced_sphere(triangles, seed=seed)


def random_polygons(rng, count: int, vertices: int, sizes) -> list[np.ndarray]:
    return [rng.integers(0, vertices, rng.choice(sizes)) for _ in range(count)]


def load_file_scene(path: Path):
    entry = {"type": "mesh", "filename": str(path), "material": {"type": "diffuse"}}
    return scene_from_dict({"camera": {}, "surfaces": [entry]})


def scene_error(path: Path) -> str:
    with pytest.raises(SceneError) as err:
        load_file_scene(path)
    message = str(err.value)
    assert "\n" not in message and path.name in message, message
    return message


# ---- equal to trimesh ----------------------------------------------------------------------


@pytest.mark.parametrize("endian", ["<", ">"])
@pytest.mark.parametrize("attributes", ["none", "normals", "uvs", "both"])
@pytest.mark.parametrize("vertex_type", ["f4", "f8"])
@pytest.mark.parametrize("count_type, index_type", [("u1", "i4"), ("u1", "u4"), ("u2", "u2")])
def test_triangles_equal_trimesh(tmp_path, endian, attributes, vertex_type, count_type, index_type):
    g = sphere()
    path = write_ply(
        tmp_path / "m.ply",
        g.positions,
        g.indices,
        normals=g.normals if attributes in ("normals", "both") else None,
        uvs=g.uvs if attributes in ("uvs", "both") else None,
        endian=endian,
        vertex_type=vertex_type,
        count_type=count_type,
        index_type=index_type,
    )
    assert_equal_to(by_pyrt(path), by_trimesh(path))


def test_meshgen_files_equal_trimesh(tmp_path):
    """The files trimesh writes (float normals, double uvs, as the benchmarks use)."""
    for seed in (1, 2):
        g = sphere(2000, seed)
        path = g.write(tmp_path / f"m{seed}.ply")
        assert_equal_to(by_pyrt(path), by_trimesh(path))


@pytest.mark.parametrize("uv_names", [("texture_u", "texture_v"), ("u", "v"), ("s", "t")])
def test_uv_names_equal_trimesh(tmp_path, uv_names):
    g = sphere()
    path = write_ply(tmp_path / "m.ply", g.positions, g.indices, uvs=g.uvs, uv_names=uv_names)
    ply = read_ply(path.read_bytes())
    assert_equal_to(ply, by_trimesh(path))
    np.testing.assert_array_equal(ply.uvs, g.uvs.astype(np.float32))


def test_texture_s_t_uvs_which_trimesh_does_not_read(tmp_path):
    g = sphere()
    path = write_ply(
        tmp_path / "m.ply", g.positions, g.indices, uvs=g.uvs, uv_names=("texture_s", "texture_t")
    )
    ply = read_ply(path.read_bytes())
    np.testing.assert_array_equal(ply.uvs, g.uvs.astype(np.float32))
    positions, faces, _, uvs = by_trimesh(path)
    assert uvs is None
    np.testing.assert_array_equal(ply.positions, positions)
    np.testing.assert_array_equal(ply.triangles, faces)


@pytest.mark.parametrize("endian", ["<", ">"])
def test_quads_equal_trimesh(tmp_path, endian):
    rng = np.random.default_rng(3)
    positions = rng.uniform(-1, 1, (50, 3))
    quads = rng.integers(0, 50, (80, 4))
    path = write_ply(tmp_path / "q.ply", positions, quads, endian=endian, index_type="u4")
    ply = read_ply(path.read_bytes())
    assert_equal_to(ply, by_trimesh(path))
    assert len(ply.triangles) == 160


@pytest.mark.parametrize(
    "pattern",
    [
        "random",  # counts 3..8 and a few of 1 and 2, changing every face
        "runs",  # long runs: quads, then triangles, then hexagons, then quads
        "alternating",  # 3, 4, 3, 4, ... over more than the face-by-face stretch
    ],
)
@pytest.mark.parametrize("endian", ["<", ">"])
def test_mixed_polygons_equal_trimesh_on_the_same_mesh_in_ascii(tmp_path, pattern, endian):
    """trimesh's binary reader assumes every face has the first face's count, so the binary
    file is compared with trimesh's reading of the same mesh written as ASCII PLY."""
    rng = np.random.default_rng(4)
    vertices = 300
    positions = rng.uniform(-1, 1, (vertices, 3))
    normals = rng.normal(size=(vertices, 3))
    uvs = rng.uniform(0, 1, (vertices, 2))
    if pattern == "random":
        faces = random_polygons(rng, 400, vertices, [1, 2, 3, 3, 4, 4, 5, 6, 7, 8])
    elif pattern == "runs":
        faces = [rng.integers(0, vertices, c) for c in [4] * 700 + [3] * 500 + [6] * 40 + [4] * 9]
    else:
        faces = [rng.integers(0, vertices, 3 + i % 2) for i in range(9000)]
    kwargs = dict(normals=normals, uvs=uvs, uv_names=("u", "v"), index_type="i4")
    binary = write_ply(tmp_path / "b.ply", positions, faces, endian=endian, **kwargs)
    text = write_ply(tmp_path / "a.ply", positions, faces, ascii=True, **kwargs)
    ours = by_pyrt(binary)
    assert_equal_to(ours, by_trimesh(text))
    corners = np.array([len(f) for f in faces])
    assert len(ours[1]) == np.sum(np.maximum(corners - 2, 0))


def test_extra_vertex_and_face_properties_and_elements_equal_trimesh(tmp_path):
    g = sphere()
    path = write_ply(
        tmp_path / "x.ply",
        g.positions,
        g.indices,
        normals=g.normals,
        uvs=g.uvs,
        extra_vertex=[("red", "u1"), ("green", "u1"), ("blue", "u1"), ("psz", "f8")],
        face_before=[("flags", "i4")],
        face_after=[("red", "u1"), ("quality", "f4")],
        before=[("camera", 1, [("view_px", "f4"), ("k", "i2")])],
        after=[("material", 3, [("ambient_red", "u1"), ("power", "f4")])],
        endian=">",
    )
    assert_equal_to(by_pyrt(path), by_trimesh(path))


def test_mixed_polygons_with_extra_face_properties(tmp_path):
    rng = np.random.default_rng(5)
    positions = rng.uniform(-1, 1, (40, 3))
    faces = random_polygons(rng, 300, 40, [3, 4, 5])
    kwargs = dict(face_before=[("a", "u2")], face_after=[("b", "f8"), ("c", "i1")])
    binary = write_ply(tmp_path / "b.ply", positions, faces, count_type="u4", **kwargs)
    text = write_ply(tmp_path / "a.ply", positions, faces, ascii=True)
    assert_equal_to(by_pyrt(binary), by_trimesh(text))


def test_vertices_no_face_uses_keep_their_normals(tmp_path):
    """trimesh drops unused vertices of a file with uvs, and then its normals; pyrt keeps
    both, so every triangle corner has the same position and uv and keeps its normal."""
    g = sphere()
    rng = np.random.default_rng(6)
    extra = rng.uniform(-1, 1, (5, 3))
    positions = np.concatenate([g.positions, extra])
    normals = np.concatenate([g.normals, extra])
    uvs = np.concatenate([g.uvs, extra[:, :2]])
    path = write_ply(tmp_path / "u.ply", positions, g.indices, normals=normals, uvs=uvs)
    ply = read_ply(path.read_bytes())
    t_positions, t_faces, t_normals, t_uvs = by_trimesh(path)
    assert t_normals is None and len(t_positions) == len(g.positions)
    np.testing.assert_array_equal(ply.positions[ply.triangles], t_positions[t_faces])
    np.testing.assert_array_equal(ply.uvs[ply.triangles], t_uvs[t_faces])
    np.testing.assert_array_equal(ply.normals, normals.astype(np.float32))
    assert len(ply.positions) == len(positions)


def test_scene_loading_uses_the_fast_reader_and_equals_the_trimesh_path(tmp_path, monkeypatch):
    g = sphere(3000)
    path = g.write(tmp_path / "s.ply")
    (fast,) = load_file_scene(path).meshes
    import pyrt.ply  # pyrt.geometry imports its read_ply where it reads a mesh

    def unsupported(data):
        raise PlyUnsupported("forced")

    monkeypatch.setattr(pyrt.ply, "read_ply", unsupported)
    (slow,) = load_file_scene(path).meshes
    for key in ("positions", "indices", "normals", "uvs"):
        np.testing.assert_array_equal(getattr(fast, key), getattr(slow, key))


# ---- what trimesh reads --------------------------------------------------------------------


def test_ascii_falls_back_to_trimesh(tmp_path):
    g = sphere()
    path = g.write(tmp_path / "a.ply", ascii=True)
    with pytest.raises(PlyUnsupported):
        read_ply(path.read_bytes())
    (mesh,) = load_file_scene(path).meshes
    positions, faces, normals, uvs = by_trimesh(path)
    np.testing.assert_array_equal(mesh.indices, faces)
    np.testing.assert_array_equal(mesh.positions, positions)
    # the mesh's transform (the identity) normalizes the normals once more
    np.testing.assert_array_equal(mesh.normals, transform_normal(np.eye(4), normals))
    np.testing.assert_array_equal(mesh.uvs, uvs)


def test_per_corner_texcoord_lists_fall_back_to_trimesh(tmp_path):
    """A face 'texcoord' list (uvs per corner, which trimesh splits vertices for)."""
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], np.float32)
    header = (
        "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\n"
        "property float y\nproperty float z\nelement face 2\n"
        "property list uchar int vertex_indices\nproperty list uchar float texcoord\n"
        "end_header\n"
    )
    data = header.encode() + positions.tobytes()
    for corners, uv in (([0, 1, 2], [0, 0, 1, 0, 0, 1]), ([1, 3, 2], [1, 0, 1, 1, 0, 1])):
        data += struct.pack("<B3i", 3, *corners) + struct.pack("<B6f", 6, *uv)
    path = tmp_path / "tc.ply"
    path.write_bytes(data)
    with pytest.raises(PlyUnsupported):
        read_ply(data)
    (mesh,) = load_file_scene(path).meshes
    assert len(mesh.indices) == 2 and mesh.uvs is not None


def test_corpus_ply_files_equal_trimesh():
    """Debian's assimp-testmodels PLY files (installed as test_meshes.py's corpus test does):
    every one the reader takes equals trimesh's reading (cube_binary.ply; the others are
    ASCII, or pond.0.ply, a point cloud), and the broken ones fail in trimesh too."""
    from test_meshes import CORPUS, ensure_corpus

    ensure_corpus()
    files = sorted(CORPUS.rglob("*.ply"))
    assert len(files) >= 5
    taken = 0
    for path in files:
        try:
            ours = by_pyrt(path)
        except PlyUnsupported:
            continue
        except PlyError:
            with pytest.raises(SceneError):
                by_trimesh(path)  # broken for trimesh too
            continue
        taken += 1
        assert_equal_to(ours, by_trimesh(path))
    assert taken >= 1


# ---- broken files --------------------------------------------------------------------------


def test_truncated_files_are_one_line_errors(tmp_path):
    g = sphere()
    whole = g.write(tmp_path / "whole.ply").read_bytes()
    header = whole.index(b"end_header\n") + len(b"end_header\n")
    for cut, where in ((header + 100, "vertices"), (len(whole) - 7, "faces")):
        path = tmp_path / f"cut_{where}.ply"
        path.write_bytes(whole[:cut])
        message = scene_error(path)
        assert f"the file ends at byte {cut - 0}" in message, message
        if where == "faces":
            assert f"inside face {g.triangle_count - 1} of {g.triangle_count}" in message, message
            assert f"promises {len(whole)} if all are like face 0" in message
    # the last faces with fewer corners: not cut short
    positions = np.eye(3)
    path = write_ply(tmp_path / "last.ply", positions, [[0, 1, 2, 0]] * 10 + [[0, 1, 2]])
    assert len(by_pyrt(path)[1]) == 21
    rng = np.random.default_rng(7)
    faces = random_polygons(rng, 50, 10, [3, 4, 5])
    mixed = write_ply(tmp_path / "mixed.ply", rng.uniform(size=(10, 3)), faces).read_bytes()
    path = tmp_path / "cut_mixed.ply"
    path.write_bytes(mixed[:-3])
    assert "inside face 49 of 50" in scene_error(path)
    path.write_bytes(whole + b"\n")
    assert f"has {len(whole) + 1} bytes, its header describes {len(whole)}" in scene_error(path)


def test_out_of_range_and_negative_indices_are_one_line_errors(tmp_path):
    positions = np.eye(3)
    faces = [[0, 1, 2]] * 12 + [[0, 99, 1]] + [[0, 1, 2]]
    path = write_ply(tmp_path / "range.ply", positions, faces)
    assert "face 12 has index 99 >= 3 vertices" in scene_error(path)
    faces = [[0, 1, 2], [0, 1, 2, 1], [2, 1, 0, -4, 1]]
    path = write_ply(tmp_path / "negative.ply", positions, faces)
    assert "face 2 has a negative index -4" in scene_error(path)


@pytest.mark.parametrize(
    "header, problem",
    [
        ("ply\nformat binary_little_endian 1.0\nelement vertex 3\n", "no 'end_header'"),
        ("ply\nformat binary_little_endian 1.0\nproperty float x\nend_header\n", "before any"),
        ("ply\nformat binary_little_endian 1.0\nelement vertex three\nend_header\n", "line 3"),
        (
            "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty flaot x\n"
            "end_header\n",
            "unknown property type 'flaot'",
        ),
        (
            "ply\nformat binary_little_endian 1.0\nelement face 3\n"
            "property list float int vertex_indices\nend_header\n",
            "count type",
        ),
        ("format binary_little_endian 1.0\nend_header\n", "not a PLY file"),
        ("ply\nelement vertex 3\nend_header\n", "'format ...'"),
    ],
)
def test_bad_headers_are_one_line_errors(tmp_path, header, problem):
    path = tmp_path / "bad.ply"
    path.write_bytes(header.encode() + bytes(40))
    with pytest.raises(PlyError):
        read_ply(path.read_bytes())
    assert problem in scene_error(path)


def test_empty_and_face_less_files(tmp_path):
    path = tmp_path / "empty.ply"
    path.write_bytes(b"")
    scene_error(path)
    path = write_ply(tmp_path / "points.ply", np.eye(3), [])
    assert "contains no triangles" in scene_error(path)
    path = write_ply(tmp_path / "lines.ply", np.eye(3), [[0, 1], [1, 2]])
    assert "contains no triangles" in scene_error(path)
    nan = np.eye(3)
    nan[1, 1] = np.nan
    path = write_ply(tmp_path / "nan.ply", nan, [[0, 1, 2]])
    assert "non-finite vertex 1" in scene_error(path)


def test_cut_flipped_and_dropped_bytes_give_a_mesh_or_a_ply_error(tmp_path):
    """Random damage to three files (triangles with normals and uvs; big-endian mixed
    polygons with a signed count, short indices and a face property after the list; ushort
    counts, uchar indices and an element after the faces): read_ply returns a mesh, raises
    PlyError or leaves the file to trimesh, without a warning; through a scene, a SceneError
    of one line naming the file."""
    rng = np.random.default_rng(8)
    g = sphere(200)
    files = [
        write_ply(tmp_path / "a.ply", g.positions, g.indices, normals=g.normals, uvs=g.uvs),
        write_ply(
            tmp_path / "b.ply",
            rng.uniform(size=(30, 3)),
            random_polygons(rng, 100, 30, [1, 3, 4, 5, 7]),
            endian=">",
            count_type="i1",
            index_type="i2",
            face_after=[("q", "f4")],
        ),
        write_ply(
            tmp_path / "c.ply",
            rng.uniform(size=(30, 3)),
            random_polygons(rng, 100, 30, [3, 4]),
            count_type="u2",
            index_type="u1",
            after=[("m", 2, [("a", "u1")])],
        ),
    ]
    outcomes = {"mesh": 0, "error": 0, "trimesh": 0}
    for number, path in enumerate(files):
        data = path.read_bytes()
        for trial in range(400):
            damaged = bytearray(data)
            if trial % 3 == 0:
                damaged = damaged[: rng.integers(0, len(damaged))]
            elif trial % 3 == 1:
                for _ in range(rng.integers(1, 4)):
                    damaged[rng.integers(0, len(damaged))] = rng.integers(0, 256)
            else:
                at = rng.integers(0, len(damaged))
                damaged = damaged[:at] + damaged[at + rng.integers(1, 5) :]
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                try:
                    read_ply(bytes(damaged))
                    outcomes["mesh"] += 1
                except PlyError:
                    outcomes["error"] += 1
                except PlyUnsupported:
                    outcomes["trimesh"] += 1
            if trial % 40 == 0:  # some through a scene: a mesh or one line naming the file
                damaged_path = tmp_path / f"damaged_{number}_{trial}.ply"
                damaged_path.write_bytes(bytes(damaged))
                try:
                    load_file_scene(damaged_path)
                except SceneError as err:
                    assert "\n" not in str(err) and damaged_path.name in str(err), str(err)
    assert min(outcomes.values()) > 0, outcomes
