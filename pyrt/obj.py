"""Wavefront OBJ files, parsed with vectorized numpy (pyrt/geometry.py turns them into meshes).

Read: ``v`` (x y z, then optionally a w, which is ignored, or the r g b of a vertex color, as
Blender's OBJ exporter writes them; any other count of values is an error naming the line. The
file has vertex colors if some ``v`` line has them; vertices without get 0, as pyrt's texture
node gives where a mesh has none), ``vt`` (u [v [w]]), ``vn``, ``f`` with corners ``v``,
``v/vt``, ``v//vn`` or ``v/vt/vn`` (negative indices count back from the last element
defined so far; a polygon becomes a fan of triangles around its first corner, as in darts),
and ``usemtl``. Every other statement
(``o``, ``g``, ``s``, ``mtllib``, ``l``, ``p``, curves) is skipped, as are comments and a
backslash that continues a line.

Each face corner keeps its own normal and uv: a vertex is one distinct (v, vt, vn) index triple,
so a flat-shaded cube (8 positions, 24 normals) stays flat and uv seams stay. The file has normals
(or uvs) only if every corner names one; darts ignores them otherwise too.

Text that is not UTF-8 is decoded by its byte-order mark (UTF-16, UTF-32) or else by
charset_normalizer's guess (Latin-1 and other legacy encodings). Problems are ObjError, which
names the line.
"""

from __future__ import annotations

import codecs
import re
from dataclasses import dataclass

import numpy as np

# usemtl names meaning "no material": Blender's OBJ exporter writes an empty name for a face
# without a material, its legacy Python exporter "(null)"
NO_MATERIAL = {"", "(null)"}

_SPACE, _NEWLINE, _SLASH, _HASH = 32, 10, 47, 35
_SKIP, _V, _VT, _VN, _F, _OTHER = 0, 1, 2, 3, 4, 5
_OTHER_WHITESPACE = bytes.maketrans(b"\t\v\f", b"   ")
# what numpy's parser reads as one number (checked token by token only to find a bad one)
_FLOAT = re.compile(rb"[+-]?((\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|nan|inf|infinity)", re.IGNORECASE)
_INDEX = re.compile(rb"[+-]?\d+")
_BYTE_ORDER_MARKS = [  # UTF-32 first: its little-endian mark starts like UTF-16's
    (codecs.BOM_UTF32_LE, "utf-32"),
    (codecs.BOM_UTF32_BE, "utf-32"),
    (codecs.BOM_UTF16_LE, "utf-16"),
    (codecs.BOM_UTF16_BE, "utf-16"),
]


class ObjError(ValueError):
    """A problem with an OBJ file; ``line`` is its 1-based line number (0: the whole file)."""

    def __init__(self, problem: str, line: int = 0, text: str = "") -> None:
        self.problem, self.line, self.text = problem, line, text
        where = f" (line {line}: {text})" if line else ""
        super().__init__(f"{problem}{where}")


@dataclass
class ObjMesh:
    positions: np.ndarray  # (V, 3) float64, one per distinct (v, vt, vn) index triple
    triangles: np.ndarray  # (T, 3) int64 into positions
    normals: np.ndarray | None  # (V, 3) as written (not normalized), or None
    uvs: np.ndarray | None  # (V, 2), or None
    colors: np.ndarray | None  # (V, 3) the v lines' r g b as written, or None
    material_names: list[str]  # the usemtl names, in order of first use
    material_lines: list[int]  # the line of each name's first usemtl
    triangle_material: np.ndarray  # (T,) int32 index into material_names; -1: no material


def read_obj(data: bytes) -> ObjMesh:
    return _Reader(_utf8(data)).read()


def _utf8(data: bytes) -> bytes:
    if data.startswith(codecs.BOM_UTF8):
        return data[len(codecs.BOM_UTF8) :]
    try:
        data.decode("utf-8")
        return data
    except UnicodeDecodeError:
        pass
    for mark, codec in _BYTE_ORDER_MARKS:
        if data.startswith(mark):
            try:
                return data.decode(codec).encode("utf-8")
            except UnicodeDecodeError as exc:
                raise ObjError(f"not valid {codec.upper()} text (byte {exc.start})") from None
    import charset_normalizer  # only for files that are not UTF-8

    best = charset_normalizer.from_bytes(data).best()
    if best is None:
        raise ObjError("not a text file (neither UTF-8 nor another text encoding)")
    return str(best).encode("utf-8")


def _token_starts(section: np.ndarray, separator: np.ndarray) -> np.ndarray:
    """Positions where a run of non-separator bytes begins."""
    inside = ~separator
    start = inside.copy()
    start[1:] &= separator[:-1]
    return np.flatnonzero(start)


class _Reader:
    def __init__(self, text: bytes) -> None:
        if b"\r" in text:
            text = text.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
        if b"\t" in text or b"\v" in text or b"\f" in text:
            text = text.translate(_OTHER_WHITESPACE)
        if not text.endswith(b"\n"):
            text += b"\n"
        self.physical_ends: np.ndarray | None = None
        if b"\\\n" in text:
            self.physical_ends = np.flatnonzero(np.frombuffer(text, np.uint8) == _NEWLINE)
            text = text.replace(b"\\\n", b"  ")  # keeps every byte offset: lines count as before
        self.counts: dict[int, np.ndarray] = {}  # values per line of each kind (floats)
        self.text = text
        self.buf = np.frombuffer(text, dtype=np.uint8)
        self.ends = np.flatnonzero(self.buf == _NEWLINE)
        self.starts = np.concatenate([[0], self.ends[:-1] + 1])

    # --- lines ------------------------------------------------------------------------------
    def line_number(self, line: int) -> int:
        if self.physical_ends is None:
            return line + 1
        return int(np.searchsorted(self.physical_ends, self.starts[line])) + 1

    def fail(self, problem: str, line: int) -> ObjError:
        text = self.text[self.starts[line] : self.ends[line]].decode("utf-8", "replace").strip()
        if len(text) > 80:
            text = text[:77] + "..."
        return ObjError(problem, self.line_number(line), text)

    def classify(self) -> None:
        buf, starts = self.buf, self.starts
        head = starts.copy()  # where each line's keyword begins
        for i in np.flatnonzero(buf[starts] == _SPACE):
            line = self.text[starts[i] : self.ends[i] + 1]
            head[i] += len(line) - len(line.lstrip(b" "))
        last = len(buf) - 1
        c0 = buf[head]
        c1 = buf[np.minimum(head + 1, last)]
        c2 = buf[np.minimum(head + 2, last)]
        kind = np.full(len(starts), _OTHER, dtype=np.uint8)
        kind[(c0 == _NEWLINE) | (c0 == _HASH)] = _SKIP
        is_v = c0 == ord("v")
        kind[is_v & (c1 == _SPACE)] = _V
        kind[is_v & (c1 == ord("t")) & (c2 == _SPACE)] = _VT
        kind[is_v & (c1 == ord("n")) & (c2 == _SPACE)] = _VN
        kind[(c0 == ord("f")) & (c1 == _SPACE)] = _F
        self.head, self.kind = head, kind

    def section(self, kind: int) -> tuple[np.ndarray, np.ndarray]:
        """The lines of one kind without their keyword (or with it blanked), each ending in a
        newline, as one byte array; and the index of each of those lines in the file."""
        lines = np.flatnonzero(self.kind == kind)
        if not len(lines):
            return np.zeros(0, np.uint8), lines
        keyword = 2 if kind in (_VT, _VN) else 1
        first, last = int(lines[0]), int(lines[-1])
        if last - first + 1 == len(lines):
            # one block of lines, as exporters write them: a copy with the keywords as spaces
            base = self.starts[first]
            out = self.buf[base : self.ends[last] + 1].copy()
            for k in range(keyword):
                out[self.head[lines] - base + k] = _SPACE
            return out, lines
        lengths = self.ends - self.starts + 1
        owner = np.repeat(self.kind == kind, lengths)
        for k in range(keyword):
            owner[self.head[lines] + k] = False
        return self.buf[owner], lines

    def other_lines(self) -> tuple[list[int], list[str]]:
        """The usemtl lines (index, name); a v/vt/vn/f keyword without values is an error."""
        usemtl_lines, names = [], []
        for i in np.flatnonzero(self.kind == _OTHER):
            words = self.text[self.head[i] : self.ends[i]].split(None, 1)
            keyword = words[0]
            if keyword == b"usemtl":
                name = words[1].strip() if len(words) > 1 else b""
                usemtl_lines.append(int(i))
                names.append(name.decode("utf-8", "replace"))
            elif keyword in (b"v", b"vt", b"vn", b"f"):
                raise self.fail(f"'{keyword.decode()}' without values", int(i))
        return usemtl_lines, names

    # --- numbers ----------------------------------------------------------------------------
    def numbers(self, section: np.ndarray, lines: np.ndarray, dtype) -> np.ndarray:
        """Every number of a section, in order (face sections with their slashes as spaces)."""
        raw = section.tobytes()
        if dtype is not np.float64:
            raw = raw.replace(b"/", b" ")
        try:
            return np.fromstring(raw, dtype=dtype, sep=" ")
        except ValueError:
            raise self.bad_number(section, lines, dtype) from None

    def bad_number(self, section: np.ndarray, lines: np.ndarray, dtype) -> ObjError:
        """The first token that is not a number, found line by line (only on error)."""
        number, what = (_FLOAT, "a number") if dtype is np.float64 else (_INDEX, "an index")
        for j, line in enumerate(section.tobytes().split(b"\n")[: len(lines)]):
            for token in line.split():
                parts = [token] if number is _FLOAT else [p for p in token.split(b"/") if p]
                for part in parts:
                    if not number.fullmatch(part):
                        text = part.decode("utf-8", "replace")
                        return self.fail(f"'{text}' is not {what}", lines[j])
        return self.fail(f"a value is not {what}", lines[0])

    def floats(self, kind: int, least: int, most: int, exact: tuple[int, ...] = ()) -> np.ndarray:
        """(lines, most) values of the v, vt or vn lines; lines with fewer than ``most`` values
        (at least ``least``) get zeros, values after ``most`` are ignored; with ``exact``, a
        line must have one of those counts."""
        section, lines = self.section(kind)
        if not len(lines):
            return np.zeros((0, most))
        values = self.numbers(section, lines, np.float64)
        starts = _token_starts(section, (section == _SPACE) | (section == _NEWLINE))
        if len(values) != len(starts):  # e.g. "1-2", read as two numbers
            raise self.bad_number(section, lines, np.float64)
        ends = np.flatnonzero(section == _NEWLINE)
        counts = np.diff(np.searchsorted(starts, ends), prepend=0)
        self.counts[kind] = counts
        if exact:
            wrong = np.flatnonzero(~np.isin(counts, exact))
            if len(wrong) and counts[wrong[0]] >= least:  # too few: the message below
                forms = ", ".join(str(c) for c in exact[:-1]) + f" or {exact[-1]}"
                raise self.fail(
                    f"a vertex has {counts[wrong[0]]} values (expected {forms}: x y z [w], "
                    "or x y z r g b)",
                    lines[wrong[0]],
                )
        if np.all(counts == counts[0]) and counts[0] >= least:  # the usual file: one form
            same = values.reshape(-1, counts[0])[:, :most]
            if counts[0] >= most:
                return same
            return np.concatenate([same, np.zeros((len(same), most - counts[0]))], axis=1)
        short = np.flatnonzero(counts < least)
        if len(short):
            name = {_V: "a vertex", _VT: "a texture coordinate", _VN: "a normal"}[kind]
            raise self.fail(f"{name} needs at least {least} values", lines[short[0]])
        first = np.cumsum(counts) - counts
        take = np.arange(most)
        out = values[np.minimum(first[:, None] + take, len(values) - 1)]
        return np.where(take < counts[:, None], out, 0.0)

    # --- faces ------------------------------------------------------------------------------
    def faces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every face corner's (v, vt, vn) as written (0: absent), its face, and every face's
        line and corner count."""
        section, lines = self.section(_F)
        if not len(lines):
            empty = np.zeros(0, np.int64)
            return np.zeros((0, 3), np.int64), empty, lines, empty
        values = self.numbers(section, lines, np.int64)
        separator = (section == _SPACE) | (section == _NEWLINE)
        slash = section == _SLASH
        corner_starts = _token_starts(section, separator)
        ends = np.flatnonzero(section == _NEWLINE)
        corners = np.diff(np.searchsorted(corner_starts, ends), prepend=0)
        face_of_corner = np.repeat(np.arange(len(lines)), corners)
        number_starts = _token_starts(section, separator | slash)
        if len(values) != len(number_starts):
            raise self.bad_number(section, lines, np.int64)
        slashes = np.flatnonzero(slash)
        corner_ends = np.flatnonzero(~separator[:-1] & separator[1:]) + 1
        first_slash = np.searchsorted(slashes, corner_starts)
        per_corner = np.searchsorted(slashes, corner_ends) - first_slash
        if np.any(per_corner > 2):
            bad = face_of_corner[np.argmax(per_corner > 2)]
            raise self.fail("a face corner has more than three indices", lines[bad])
        indices = np.zeros((len(corner_starts), 3), np.int64)
        uniform = len(corner_starts) > 0 and np.all(per_corner == per_corner[0])
        if uniform and len(values) == len(corner_starts) * (per_corner[0] + 1):
            # the usual file: every corner has the same complete form
            indices[:, : per_corner[0] + 1] = values.reshape(len(corner_starts), -1)
        else:
            corner = np.searchsorted(corner_starts, number_starts, side="right") - 1
            part = np.searchsorted(slashes, number_starts) - first_slash[corner]
            indices[corner, part] = values
        zero = np.flatnonzero(values == 0)
        if len(zero):  # 0 stands for an absent index below
            corner = np.searchsorted(corner_starts, number_starts[zero[0]], side="right") - 1
            raise self.fail("index 0 (OBJ indices start at 1)", lines[face_of_corner[corner]])
        return indices, face_of_corner, lines, corners

    def resolve(
        self,
        written: np.ndarray,
        face_of_corner: np.ndarray,
        face_lines: np.ndarray,
        kind: int,
        count: int,
        name: str,
    ) -> np.ndarray:
        """0-based indices from 1-based or negative (relative) ones, range-checked where
        written (0: absent)."""
        index = written - 1
        negative = written < 0
        if np.any(negative):
            defined_before = np.cumsum(self.kind == kind)[face_lines][face_of_corner]
            index = np.where(negative, defined_before + written, index)
        bad = np.flatnonzero((written != 0) & ((index < 0) | (index >= count)))
        if len(bad):
            i = bad[0]
            raise self.fail(
                f"{name} index {written[i]} is out of range ({count} defined)",
                face_lines[face_of_corner[i]],
            )
        return index

    def read(self) -> ObjMesh:
        self.classify()
        usemtl_lines, usemtl_names = self.other_lines()
        vertex_values = self.floats(_V, 3, 6, exact=(3, 4, 6))
        positions = np.ascontiguousarray(vertex_values[:, :3])
        colors = None
        if len(vertex_values) and np.any(self.counts[_V] == 6):
            # a w (4 values) is no color
            colors = np.where((self.counts[_V] == 6)[:, None], vertex_values[:, 3:], 0.0)
        bad = np.flatnonzero(~np.isfinite(positions).all(axis=1))
        if len(bad):
            raise self.fail("non-finite vertex", np.flatnonzero(self.kind == _V)[bad[0]])
        texcoords = self.floats(_VT, 1, 2)
        normals = self.floats(_VN, 3, 3)
        written, face_of_corner, face_lines, corners = self.faces()
        few = np.flatnonzero(corners < 3)
        if len(few):
            raise self.fail("a face needs at least 3 corners", face_lines[few[0]])
        absent = written == 0
        if np.any(absent[:, 0]):
            bad = face_of_corner[np.argmax(absent[:, 0])]
            raise self.fail("a face corner has no vertex index", face_lines[bad])
        v = self.resolve(written[:, 0], face_of_corner, face_lines, _V, len(positions), "vertex")
        vt = self.resolve(written[:, 1], face_of_corner, face_lines, _VT, len(texcoords), "texture")
        vn = self.resolve(written[:, 2], face_of_corner, face_lines, _VN, len(normals), "normal")
        if len(written) == 0 or np.any(absent[:, 1]):
            vt = None
        if len(written) == 0 or np.any(absent[:, 2]):
            vn = None

        # polygons as fans around their first corner
        fan = corners - 2
        first_corner = np.cumsum(corners) - corners
        face_of_triangle = np.repeat(np.arange(len(corners)), fan)
        step = np.arange(len(face_of_triangle)) - np.repeat(np.cumsum(fan) - fan, fan)
        a = first_corner[face_of_triangle]
        corner_triangles = np.stack([a, a + step + 1, a + step + 2], axis=1)

        corner_of_vertex, corner_vertex = _split_vertices(v, vt, vn, len(positions))
        triangles = corner_vertex[corner_triangles]
        material_names, material_lines, face_material = self.face_materials(
            usemtl_lines, usemtl_names, face_lines
        )
        return ObjMesh(
            positions=positions if corner_of_vertex is None else positions[v[corner_of_vertex]],
            triangles=triangles,
            normals=None if vn is None else _take(normals, vn, corner_of_vertex, len(positions)),
            uvs=None if vt is None else _take(texcoords, vt, corner_of_vertex, len(positions)),
            colors=None
            if colors is None
            else (colors if corner_of_vertex is None else colors[v[corner_of_vertex]]),
            material_names=material_names,
            material_lines=material_lines,
            triangle_material=face_material[face_of_triangle],
        )

    def face_materials(
        self, usemtl_lines: list[int], usemtl_names: list[str], face_lines: np.ndarray
    ) -> tuple[list[str], list[int], np.ndarray]:
        names: list[str] = []
        first_lines: list[int] = []
        number: dict[str, int] = {}
        group = []
        for line, name in zip(usemtl_lines, usemtl_names, strict=True):
            if name in NO_MATERIAL:
                group.append(-1)
                continue
            if name not in number:
                number[name] = len(names)
                names.append(name)
                first_lines.append(self.line_number(line))
            group.append(number[name])
        group_of = np.array([-1, *group], dtype=np.int32)
        last_usemtl = np.searchsorted(np.array(usemtl_lines, np.int64), face_lines, side="right")
        return names, first_lines, group_of[last_usemtl]


def _split_vertices(
    v: np.ndarray, vt: np.ndarray | None, vn: np.ndarray | None, positions: int
) -> tuple[np.ndarray | None, np.ndarray]:
    """One vertex per distinct (v, vt, vn): a corner of each vertex (its first) and every
    corner's vertex. Where every corner's vt and vn equal its v (or are absent), the file's
    vertices are the vertices: (None, v)."""
    parts = [p for p in (vt, vn) if p is not None]
    if all(np.array_equal(p, v) for p in parts):
        return None, v
    sizes = [positions] + [int(p.max()) + 1 for p in parts]
    if float(np.prod(sizes, dtype=np.float64)) < 2.0**62:
        key = v.copy()
        for p, size in zip(parts, sizes[1:], strict=True):
            key = key * size + p
        _, first, corner_vertex = np.unique(key, return_index=True, return_inverse=True)
    else:  # too many for one int64 key
        _, first, corner_vertex = np.unique(
            np.stack([v, *parts], axis=1), axis=0, return_index=True, return_inverse=True
        )
    return first, corner_vertex.reshape(-1)


def _take(
    values: np.ndarray, index: np.ndarray, corner_of_vertex: np.ndarray | None, positions: int
) -> np.ndarray:
    """Per-vertex values: where the file's vertices are the vertices (corner_of_vertex None,
    every corner's index equal to its v), value i belongs to vertex i."""
    if corner_of_vertex is not None:
        return values[index[corner_of_vertex]]
    out = np.zeros((positions, values.shape[1]))
    out[: len(values)] = values[:positions]
    return out
