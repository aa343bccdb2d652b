"""Binary PLY files read with numpy (pyrt/geometry.py turns them into meshes).

Read: the ``vertex`` element's ``x y z`` and, where the file has them, ``nx ny nz`` and uvs
(``texture_u texture_v``, ``u v``, ``s t`` in trimesh's order of preference, then
``texture_s texture_t``, which trimesh does not read) and vertex colors (``red green blue``:
integer types as a fraction of their largest value, 255 for uchar; floats as written), of any
scalar type; the ``face`` element's ``vertex_indices`` (or ``vertex_index``) list, of any count
and index type. Other vertex and face properties of fixed size are skipped, as are elements of
fixed size before, between or after these. Little- and big-endian files.

The result equals what trimesh's loader gives (``process=False, maintain_order=True``, as
``_read_with_trimesh`` called it before): positions, normals and uvs as float64 from the file's
values, faces in trimesh's order: a file of triangles as written; quads split into (0, 1, 2)
for every quad and then (2, 3, 0) for every quad; mixed polygons as all triangles, then the
quads so split, then each larger polygon as a fan (0, i, i + 1); faces of fewer than three
corners dropped. Two differences, both where trimesh loses information: a file with uvs and
vertices that no face uses keeps those vertices and its normals (trimesh drops both), and
binary files whose faces do not all have the first face's corner count load (trimesh's binary
reader assumes they do and fails).

What this reader does not handle raises ``PlyUnsupported`` (the caller then uses trimesh):
ASCII files, list properties other than the face indices (per-corner ``texcoord`` lists, lists
in other elements), no vertex or face element, float index types. A broken file raises
``PlyError`` with a one-line message: a bad header, a file shorter or longer than its header
says, a face index out of range. Face numbers in messages count from 0, as in the file.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# PLY's type names and the aliases in the wild that trimesh also reads
TYPES = {
    "char": "i1",
    "uchar": "u1",
    "short": "i2",
    "ushort": "u2",
    "int": "i4",
    "uint": "u4",
    "float": "f4",
    "double": "f8",
    "int8": "i1",
    "uint8": "u1",
    "int16": "i2",
    "uint16": "u2",
    "int32": "i4",
    "uint32": "u4",
    "int64": "i8",
    "uint64": "u8",
    "float16": "f2",
    "float32": "f4",
    "float64": "f8",
}
UV_NAMES = [("texture_u", "texture_v"), ("u", "v"), ("s", "t"), ("texture_s", "texture_t")]
INDEX_NAMES = ("vertex_indices", "vertex_index")


class PlyError(ValueError):
    """A broken PLY file (the message does not name the file: the caller does)."""


class PlyUnsupported(Exception):
    """A PLY file this reader leaves to trimesh."""


@dataclass
class PlyMesh:
    positions: np.ndarray  # (V, 3) float64
    triangles: np.ndarray  # (T, 3) int64 into positions
    normals: np.ndarray | None  # (V, 3) float64 as written, or None
    uvs: np.ndarray | None  # (V, 2) float64, or None
    colors: np.ndarray | None = None  # (V, 3) float64 red green blue in [0, 1], or None


@dataclass
class _Property:
    name: str
    dtype: np.dtype  # the value's, or for a list its items'
    count: np.dtype | None = None  # a list's count type; None for a scalar


@dataclass
class _Element:
    name: str
    length: int
    properties: list[_Property]

    def fixed(self) -> bool:
        return all(p.count is None for p in self.properties)

    def record(self, names=None) -> np.dtype:
        """The structured dtype of one record of fixed-size properties (only ``names``
        as fields; the others are padding)."""
        fields, offset = {}, 0
        for p in self.properties:
            if names is None or p.name in names:
                fields[p.name] = (p.dtype, offset)
            offset += p.dtype.itemsize
        return np.dtype(
            {
                "names": list(fields),
                "formats": [f[0] for f in fields.values()],
                "offsets": [f[1] for f in fields.values()],
                "itemsize": offset,
            }
        )


def read_ply(data: bytes) -> PlyMesh:
    elements, start = _header(data)
    vertex = next((e for e in elements if e.name == "vertex"), None)
    face = next((e for e in elements if e.name == "face"), None)
    if vertex is None or not vertex.length or face is None:
        raise PlyUnsupported("no vertex or no face element")
    if not vertex.fixed():
        raise PlyUnsupported("a list property in the vertex element")
    names = {p.name for p in vertex.properties}
    if not {"x", "y", "z"} <= names:
        raise PlyUnsupported("vertices without x, y and z")
    lists = [p for p in face.properties if p.count is not None]
    if len(lists) != 1 or lists[0].name not in INDEX_NAMES:
        raise PlyUnsupported("face lists other than one vertex_indices")
    if lists[0].dtype.kind not in "iu":
        raise PlyUnsupported("face indices that are not integers")
    for e in elements:
        if e is not face and not e.fixed():
            raise PlyUnsupported(f"a list property in element '{e.name}'")

    offset = start
    positions = normals = uvs = colors = None
    triangles = None
    for index, e in enumerate(elements):
        if e is face:
            triangles, offset = _faces(data, offset, face, vertex.length, elements[index + 1 :])
            continue
        size = e.length * e.record().itemsize
        if offset + size > len(data):
            raise _truncated(data, offset, elements[index:])
        if e is vertex:
            positions, normals, uvs, colors = _vertices(data, offset, vertex)
        offset += size
    if offset != len(data):
        raise PlyError(f"the file has {len(data)} bytes, its header describes {offset}")
    return PlyMesh(positions, triangles, normals, uvs, colors)


# --- header -------------------------------------------------------------------------------


def _header(data: bytes) -> tuple[list[_Element], int]:
    """The elements the header declares and where the data begins."""
    first = data[: data.find(b"\n")]
    if first.strip() != b"ply":
        if b"ply" in first.lower():
            raise PlyUnsupported("a first line other than 'ply'")  # trimesh is lenient here
        raise PlyError("not a PLY file (it does not start with 'ply')")
    end = data.find(b"end_header")
    if end < 0:
        raise PlyError("the header has no 'end_header' line")
    newline = data.find(b"\n", end)
    if newline < 0:
        raise PlyError("the file ends after 'end_header'")
    try:
        text = data[:end].decode("ascii")
    except UnicodeDecodeError as exc:
        raise PlyError(f"the header is not ASCII text (byte {exc.start})") from None
    lines = text.splitlines()[1:]
    fmt = lines[0].split() if lines else []
    if len(fmt) < 2 or fmt[0] != "format":
        raise PlyError("the second line of the header is not 'format ...'")
    if fmt[1] == "ascii":
        raise PlyUnsupported("ASCII PLY")
    endian = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(fmt[1])
    if endian is None:
        raise PlyUnsupported(f"format '{fmt[1]}'")
    elements: list[_Element] = []
    for number, line in enumerate(lines[1:], start=3):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise PlyError(f"header line {number} '{line.strip()}' is not 'element NAME COUNT'")
            elements.append(_Element(words[1], int(words[2]), []))
        elif words[0] == "property":
            if not elements:
                raise PlyError(f"header line {number}: a property before any element")
            elements[-1].properties.append(_property(words, number, line, endian))
        # other keywords are ignored, as trimesh does
    repeated = any(len({p.name for p in e.properties}) != len(e.properties) for e in elements)
    if repeated or len({e.name for e in elements}) != len(elements):
        raise PlyUnsupported("repeated element or property names")
    return elements, newline + 1


def _property(words: list[str], number: int, line: str, endian: str) -> _Property:
    def dtype(name: str) -> np.dtype:
        if name not in TYPES:
            raise PlyError(f"header line {number}: unknown property type '{name}'")
        return np.dtype(endian + TYPES[name])

    if len(words) == 3 and words[1] != "list":
        return _Property(words[2], dtype(words[1]))
    if len(words) == 5 and words[1] == "list":
        count = dtype(words[2])
        if count.kind not in "iu":
            raise PlyError(f"header line {number}: a list's count type must be an integer type")
        return _Property(words[4], dtype(words[3]), count)
    raise PlyError(
        f"header line {number} '{line.strip()}' is not 'property TYPE NAME' or "
        "'property list COUNT_TYPE TYPE NAME'"
    )


def _truncated(data: bytes, offset: int, rest: list[_Element]) -> PlyError:
    """The file ends inside the fixed-size elements ``rest`` (which begin at ``offset``)."""
    promised, exact = offset, True
    for e in rest:
        if e.fixed():
            promised += e.length * e.record().itemsize
        else:
            exact = False  # the faces' size depends on their corner counts
    least = "" if exact else "at least "
    return PlyError(f"the file ends at byte {len(data)}, its header promises {least}{promised}")


# --- vertices -----------------------------------------------------------------------------


def _vertices(data: bytes, offset: int, vertex: _Element):
    names = {p.name for p in vertex.properties}
    uv = next((pair for pair in UV_NAMES if set(pair) <= names), None)
    normal = ("nx", "ny", "nz") if {"nx", "ny", "nz"} <= names else None
    color = ("red", "green", "blue") if {"red", "green", "blue"} <= names else None
    record = vertex.record()
    raw = np.frombuffer(data, np.uint8, vertex.length * record.itemsize, offset)
    raw = raw.reshape(vertex.length, record.itemsize)

    def columns(keys):
        """The properties ``keys`` as float64 columns; properties of one type side by side
        in the record (x y z as usual) are converted in one step."""
        out = np.empty((vertex.length, len(keys)))
        k = 0
        while k < len(keys):
            dtype, at = record.fields[keys[k]]
            run = 1
            while k + run < len(keys):
                next_dtype, next_at = record.fields[keys[k + run]]
                if next_dtype != dtype or next_at != at + run * dtype.itemsize:
                    break
                run += 1
            with np.errstate(invalid="ignore"):  # a signalling NaN in the file
                out[:, k : k + run] = raw[:, at : at + run * dtype.itemsize].view(dtype)
            k += run
        return out

    return (
        columns(("x", "y", "z")),
        None if normal is None else columns(normal),
        None if uv is None else columns(uv),
        None if color is None else _color_fractions(columns(color), record, color),
    )


def _color_fractions(values: np.ndarray, record: np.dtype, keys: tuple[str, ...]) -> np.ndarray:
    """Color properties as fractions: an integer type's values over its largest value."""
    for k, key in enumerate(keys):
        dtype = record.fields[key][0]
        if dtype.kind in "iu":
            values[:, k] /= np.iinfo(dtype).max
    return values


# --- faces --------------------------------------------------------------------------------


def _faces(
    data: bytes, offset: int, face: _Element, vertices: int, after: list[_Element]
) -> tuple[np.ndarray, int]:
    """The triangles (trimesh's order) and where the face element ends."""
    prefix = 0
    for p in face.properties:
        if p.count is not None:
            break
        prefix += p.dtype.itemsize
    lst = next(p for p in face.properties if p.count is not None)
    suffix = sum(p.dtype.itemsize for p in face.properties if p.count is None) - prefix
    n = face.length
    if n == 0:
        return np.zeros((0, 3), np.int64), offset
    csize, isize = lst.count.itemsize, lst.dtype.itemsize
    if offset + prefix + csize > len(data):
        raise _truncated(data, offset, [face, *after])
    first = int(np.frombuffer(data, lst.count, 1, offset + prefix)[0])
    if first < 0:
        raise PlyError(f"face 0 has a negative corner count ({first})")
    size = prefix + csize + first * isize + suffix
    fit = min(n, (len(data) - offset) // size)
    names, formats, offsets = ["n"], [lst.count], [prefix]
    if first:
        names, formats, offsets = (
            ["n", "i"],
            [lst.count, (lst.dtype, (first,))],
            [prefix, prefix + csize],
        )
    record = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": size})
    records = np.frombuffer(data, record, fit, offset)
    uniform = bool(np.all(records["n"] == first))
    if uniform and fit == n:  # the usual file: every face has the first one's corners
        if first < 3:
            return np.zeros((0, 3), np.int64), offset + n * size
        corners = records["i"].reshape(n, first)
        return _triangulate({first: (np.arange(n), corners)}, vertices), offset + n * size
    if uniform:
        # every face that fits is like the first (so those are the first faces): the file is
        # cut short, or its last faces have fewer corners; the scan tells
        promised = offset + n * size + sum(e.length * e.record().itemsize for e in after)
        try:
            starts, counts = _scan(data, offset, n, prefix, lst.count, isize, suffix)
        except PlyError as exc:
            raise PlyError(
                f"{exc}, its header promises {promised} if all are like face 0"
            ) from None
    else:
        starts, counts = _scan(data, offset, n, prefix, lst.count, isize, suffix)
    groups = {}
    buf = np.frombuffer(data, np.uint8)
    for c in np.unique(counts):
        faces = np.flatnonzero(counts == c)
        if c == 0:
            continue
        # each face's index bytes as one row of a window sliding over the file, gathered at once
        windows = np.lib.stride_tricks.sliding_window_view(buf, int(c) * isize)
        raw = windows[starts[faces] + (prefix + csize)]
        groups[int(c)] = (faces, raw.view(lst.dtype))
    end = int(starts[-1]) + prefix + csize + int(counts[-1]) * isize + suffix
    return _triangulate(groups, vertices), end


def _scan(
    data: bytes, offset: int, n: int, prefix: int, count_type: np.dtype, isize: int, suffix: int
) -> tuple[np.ndarray, np.ndarray]:
    """Where each face record starts and its corner count, for faces of different counts.

    A record's place depends on the counts before it, so the records are found run by run: at
    a face of count c, the next faces are assumed to have c corners too, and the counts at
    those places are read at once (numpy); the run ends at the first that differs. Runs of one
    count are the usual case (quads with some triangles); where the count changes every few
    faces, the next 4096 faces are followed one by one (a tight loop that only reads counts)
    before runs are tried again."""
    buf = np.frombuffer(data, np.uint8)
    csize = count_type.itemsize
    fixed = prefix + csize + suffix
    byteorder = "big" if count_type.byteorder == ">" else "little"
    signed = count_type.kind == "i"
    run_counts: list[int] = []  # the counts, run by run
    run_lengths: list[int] = []
    i, at, chunk = 0, offset, 256

    def ends_inside(face: int) -> PlyError:
        return PlyError(f"the file ends at byte {len(data)} inside face {face} of {n}")

    def count_at(position: int, face: int) -> int:
        if position + prefix + csize > len(data):
            raise ends_inside(face - 1 if position > len(data) else face)
        where = position + prefix
        c = int.from_bytes(data[where : where + csize], byteorder, signed=signed)
        if c < 0:
            raise PlyError(f"face {face} has a negative corner count ({c})")
        return c

    while i < n:
        c = count_at(at, i)
        size = fixed + c * isize
        if at + size > len(data):
            raise ends_inside(i)
        m = min(n - i, chunk, (len(data) - at) // size)
        places = at + prefix + size * np.arange(m)
        if csize == 1:
            seen = buf[places].view(count_type)
        else:
            seen = buf[places[:, None] + np.arange(csize)].view(count_type).ravel()
        differs = seen != c
        k = int(np.argmax(differs)) if differs.any() else m
        run_counts.append(c)
        run_lengths.append(k)
        i += k
        at += k * size
        if k == m:
            chunk *= 2
            continue
        chunk = 256
        if k >= 16:
            continue
        # short runs: face by face
        stop = min(n, i + 4096)
        counts: list[int] = []
        if csize == 1 and not signed:
            where = at + prefix
            try:
                while i < stop:
                    c = data[where]
                    counts.append(c)
                    where += fixed + c * isize
                    i += 1
            except IndexError:
                raise ends_inside(i - 1 if where - prefix > len(data) else i) from None
            at = where - prefix
        else:
            while i < stop:
                c = count_at(at, i)
                counts.append(c)
                at += fixed + c * isize
                i += 1
        run_counts += counts
        run_lengths += [1] * len(counts)
    counts = np.repeat(np.array(run_counts, np.int64), run_lengths)
    sizes = fixed + counts * isize
    starts = offset + np.cumsum(sizes) - sizes
    if int(starts[-1] + sizes[-1]) > len(data):
        raise ends_inside(n - 1)
    return starts, counts


def _triangulate(groups: dict[int, tuple[np.ndarray, np.ndarray]], vertices: int) -> np.ndarray:
    """Triangles from faces grouped by corner count ({count: (face numbers, (F, count)
    indices)}), range-checked, in trimesh's order (see the module docstring)."""
    groups = {c: (faces, corners.astype(np.int64)) for c, (faces, corners) in groups.items()}
    first_bad = None  # (face, value) of the first face with an index out of range
    for c, (faces, corners) in groups.items():
        if c < 3 or not len(faces) or (corners.min() >= 0 and corners.max() < vertices):
            continue
        row, col = np.argwhere((corners < 0) | (corners >= vertices))[0]
        if first_bad is None or faces[row] < first_bad[0]:
            first_bad = (int(faces[row]), int(corners[row, col]))
    if first_bad is not None:
        face, value = first_bad
        if value < 0:
            raise PlyError(f"face {face} has a negative index {value}")
        raise PlyError(f"face {face} has index {value} >= {vertices} vertices")
    parts = []
    if 3 in groups:
        parts.append(groups[3][1])
    if 4 in groups:
        quads = groups[4][1]
        parts += [quads[:, [0, 1, 2]], quads[:, [2, 3, 0]]]
    polygons = [(c, g) for c, g in sorted(groups.items()) if c > 4]
    if polygons:  # each larger polygon as a fan around its first corner, polygon by polygon
        fans, owner = [], []
        for c, (faces, corners) in polygons:
            first = np.repeat(corners[:, :1], c - 2, axis=1)
            fans.append(np.stack([first, corners[:, 1:-1], corners[:, 2:]], -1).reshape(-1, 3))
            owner.append(np.repeat(faces, c - 2))
        order = np.argsort(np.concatenate(owner), kind="stable")
        parts.append(np.concatenate(fans)[order])
    if not parts:
        return np.zeros((0, 3), np.int64)
    return np.concatenate(parts) if len(parts) > 1 else parts[0]
