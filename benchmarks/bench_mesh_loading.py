"""Mesh loading: pyrt's binary PLY and OBJ readers against trimesh's loaders on the same files.

    python benchmarks/bench_mesh_loading.py [--sizes 1000000,1310000] [--repeats 5]
                                            [--formats ply,obj] [--json results/mesh_loading.json]

For each size, pyrt.meshgen.displaced_sphere (with vertex normals and uvs) is written once as a
binary little-endian PLY and as an OBJ (``v``/``vt``/``vn`` and ``f a/b/c`` lines), both by
trimesh's exporter (meshgen's ``write``). Then, interleaved in each of ``--repeats`` rounds:

- ``pyrt reader``: the file's bytes read and parsed (``pyrt.ply.read_ply``, ``pyrt.obj.read_obj``);
- ``trimesh``: ``trimesh.load(path, process=False, maintain_order=True)``, as pyrt called it;
- ``load_mesh``: ``pyrt.geometry.load_mesh`` end to end (read, checks, transform, area test),
  what a scene load pays per mesh;
- for PLY, ``load_mesh (trimesh)``: the same with pyrt's PLY reader switched off, i.e. the
  PLY path before pyrt.ply.

Times are medians over the rounds (and the min and max), in one process after one untimed
load of each (so trimesh's import is not counted); ratios are trimesh's median over pyrt's.
The files' contents from both readers are compared once.

``--process-sizes`` (PLY only; default the 1.31M mesh of issue 16): whole processes, each
``python -c`` importing pyrt.geometry and running load_mesh on the file, with pyrt's PLY
reader and with it switched off (trimesh, and its import, as before), interleaved, medians
of ``--repeats``: what a ``pyrt render`` of a PLY scene pays for its mesh.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from pyrt import geometry, meshgen
from pyrt.jsonpath import Node
from pyrt.obj import read_obj
from pyrt.ply import PlyUnsupported, read_ply


def load_mesh(path: Path):
    node = Node({"type": "mesh", "filename": path.name, "material": 0}, str(path.parent / "s"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # trimesh's OBJ names "material_0", no scene material
        return geometry.load_mesh(node, np.eye(4), 0, path.parent, {})


def load_mesh_trimesh(path: Path):
    def unsupported(data):
        raise PlyUnsupported("switched off by the benchmark")

    fast = geometry.read_ply
    geometry.read_ply = unsupported
    try:
        return load_mesh(path)
    finally:
        geometry.read_ply = fast


def trimesh_load(path: Path):
    import trimesh

    return trimesh.load(str(path), process=False, maintain_order=True)


PROCESS = """
import sys
from pathlib import Path
import numpy as np
from pyrt import geometry
from pyrt.jsonpath import Node
from pyrt.ply import PlyUnsupported
path = Path(sys.argv[1])
if sys.argv[2] == "trimesh":
    def unsupported(data):
        raise PlyUnsupported("switched off by the benchmark")
    geometry.read_ply = unsupported
node = Node({"type": "mesh", "filename": path.name, "material": 0}, str(path.parent / "s"))
(mesh,) = geometry.load_mesh(node, np.eye(4), 0, path.parent, {})
assert len(mesh.indices) > 0
"""


def process_time(path: Path, reader: str) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", PROCESS, str(path), reader], check=True)
    return time.perf_counter() - start


def check(fmt: str, path: Path, g: meshgen.GeneratedMesh) -> None:
    """Both readers give the same mesh (for OBJ: the same triangle corners)."""
    t = trimesh_load(path)
    if fmt == "ply":
        p = read_ply(path.read_bytes())
        assert np.array_equal(p.positions, t.vertices) and np.array_equal(p.triangles, t.faces)
        assert np.array_equal(p.normals, t.vertex_normals)
        assert np.array_equal(p.uvs, t.visual.uv)
    else:
        o = read_obj(path.read_bytes())
        assert np.array_equal(o.positions[o.triangles], t.vertices[t.faces])
        assert np.allclose(o.normals[o.triangles], t.vertex_normals[t.faces], atol=1e-7)
        assert np.array_equal(o.uvs[o.triangles], t.visual.uv[t.faces])
    assert len(t.faces) == g.triangle_count


def timed(fn, path: Path) -> float:
    start = time.perf_counter()
    fn(path)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000000,1310000")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--formats", default="ply,obj")
    parser.add_argument("--process-sizes", default="1310000", help="'' for none")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",") if s]
    formats = args.formats.split(",")
    print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load {os.getloadavg()[0]:.1f}, python {sys.version.split()[0]}"
    )
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for size in sizes:
            g = meshgen.displaced_sphere(size)
            for fmt in formats:
                path = g.write(Path(tmp) / f"sphere_{size}.{fmt}")
                readers = {
                    "pyrt reader": (read_ply if fmt == "ply" else read_obj),
                    "trimesh": None,
                    "load_mesh": load_mesh,
                }
                if fmt == "ply":
                    readers["load_mesh (trimesh)"] = load_mesh_trimesh
                fns = {
                    "pyrt reader": lambda p, r=readers["pyrt reader"]: r(p.read_bytes()),
                    "trimesh": trimesh_load,
                    "load_mesh": load_mesh,
                    "load_mesh (trimesh)": load_mesh_trimesh,
                }
                fns = {k: fns[k] for k in readers}
                check(fmt, path, g)
                for fn in fns.values():
                    fn(path)  # untimed: imports, page cache
                times = {k: [] for k in fns}
                for _ in range(args.repeats):
                    for name, fn in fns.items():
                        times[name].append(timed(fn, path))
                med = {k: statistics.median(v) for k, v in times.items()}
                row = {
                    "format": fmt,
                    "triangles": g.triangle_count,
                    "vertices": len(g.positions),
                    "bytes": path.stat().st_size,
                    "median_s": med,
                    "min_s": {k: min(v) for k, v in times.items()},
                    "max_s": {k: max(v) for k, v in times.items()},
                    "trimesh_over_pyrt_reader": med["trimesh"] / med["pyrt reader"],
                    "load_avg": os.getloadavg()[0],
                }
                if fmt == "ply":
                    row["load_mesh_before_over_after"] = (
                        med["load_mesh (trimesh)"] / med["load_mesh"]
                    )
                results.append(row)
                print(
                    f"{fmt.upper()} {g.triangle_count} triangles ({row['bytes'] / 1e6:.0f} MB): "
                    + ", ".join(
                        f"{k} {med[k]:.3f} s [{row['min_s'][k]:.3f}-{row['max_s'][k]:.3f}]"
                        for k in fns
                    )
                    + f"; trimesh / pyrt reader {row['trimesh_over_pyrt_reader']:.2f}x"
                    + (
                        f", load_mesh before / after {row['load_mesh_before_over_after']:.2f}x"
                        if fmt == "ply"
                        else ""
                    ),
                    flush=True,
                )
                path.unlink()
        for size in [int(s) for s in args.process_sizes.split(",") if s]:
            g = meshgen.displaced_sphere(size)
            path = g.write(Path(tmp) / f"sphere_{size}.ply")
            process_time(path, "pyrt")  # untimed: page cache
            times = {"pyrt": [], "trimesh": []}
            for _ in range(args.repeats):
                for reader in times:
                    times[reader].append(process_time(path, reader))
            med = {k: statistics.median(v) for k, v in times.items()}
            results.append(
                {
                    "format": "ply",
                    "whole_process": True,
                    "triangles": g.triangle_count,
                    "median_s": med,
                    "min_s": {k: min(v) for k, v in times.items()},
                    "max_s": {k: max(v) for k, v in times.items()},
                    "trimesh_over_pyrt": med["trimesh"] / med["pyrt"],
                    "load_avg": os.getloadavg()[0],
                }
            )
            print(
                f"PLY {g.triangle_count} triangles, whole process (python -c, load_mesh): "
                f"pyrt reader {med['pyrt']:.3f} s [{min(times['pyrt']):.3f}-"
                f"{max(times['pyrt']):.3f}], trimesh {med['trimesh']:.3f} s "
                f"[{min(times['trimesh']):.3f}-{max(times['trimesh']):.3f}]; "
                f"{med['trimesh'] / med['pyrt']:.2f}x",
                flush=True,
            )
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
