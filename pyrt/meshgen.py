"""Procedural meshes for tests and benchmarks, so that no large mesh file is committed.

- ``displaced_sphere``: a closed, watertight latitude-longitude sphere of about any triangle
  count whose radius is displaced by a smooth sum of sinusoids (a bumpy, statue-like surface),
  with per-vertex normals and uvs.
- ``triangle_soup``: independent random triangles in a box.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class GeneratedMesh:
    positions: np.ndarray  # (V, 3) float64
    indices: np.ndarray  # (T, 3) int64
    normals: np.ndarray | None = None  # (V, 3), unit length
    uvs: np.ndarray | None = None  # (V, 2)

    @property
    def triangle_count(self) -> int:
        return len(self.indices)

    def write(self, path: str | Path, ascii: bool = False) -> Path:
        """Write the mesh with trimesh (the format follows the suffix: .ply, .obj, .stl, .glb);
        ``ascii`` selects ASCII PLY or STL."""
        import trimesh

        mesh = trimesh.Trimesh(
            self.positions, self.indices, vertex_normals=self.normals, process=False
        )
        if self.uvs is not None:
            mesh.visual = trimesh.visual.TextureVisuals(uv=self.uvs)
        path = Path(path)
        suffix = path.suffix.lower()[1:]
        if ascii and suffix == "ply":
            data = mesh.export(file_type="ply", encoding="ascii")
        elif ascii and suffix == "stl":
            data = mesh.export(file_type="stl_ascii")
        else:
            data = mesh.export(file_type=suffix)
        path.write_bytes(data if isinstance(data, bytes) else data.encode())
        return path


def displaced_sphere(
    triangles: int, displacement: float = 0.15, frequency: float = 6.0, seed: int = 0
) -> GeneratedMesh:
    """A unit sphere with radius 1 + displacement * bumps, about ``triangles`` triangles.

    ``rows`` latitude bands of ``cols = 2 rows`` quads, the polar bands being fans, give
    2 cols (rows - 1) triangles. The vertex normals are the normalized gradient of the implicit
    surface |p| - r(p / |p|), computed from the analytic derivative of the bumps.
    """
    if triangles < 8:
        raise ValueError("a displaced sphere needs at least 8 triangles")
    rows = max(2, int(round(0.5 + 0.5 * np.sqrt(1.0 + triangles))))
    while 4 * rows * (rows - 1) > triangles and rows > 2:
        rows -= 1
    cols = 2 * rows
    rng = np.random.default_rng(seed)
    waves = rng.normal(size=(8, 3))
    waves *= frequency / np.linalg.norm(waves, axis=1, keepdims=True)
    phases = rng.uniform(0, 2 * np.pi, size=8)
    amplitudes = displacement / np.sqrt(8) * rng.uniform(0.5, 1.0, size=8)

    theta = np.pi * np.arange(1, rows) / rows  # ring latitudes, poles excluded
    phi = 2 * np.pi * np.arange(cols) / cols
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    ring_dirs = np.stack(
        [
            st * np.cos(phi)[None, :],
            st * np.sin(phi)[None, :],
            np.broadcast_to(ct, (rows - 1, cols)),
        ],
        axis=-1,
    ).reshape(-1, 3)
    dirs = np.concatenate([[[0.0, 0.0, 1.0]], ring_dirs, [[0.0, 0.0, -1.0]]])
    arg = dirs @ waves.T + phases  # (V, 8)
    radius = 1.0 + np.sin(arg) @ amplitudes
    positions = dirs * radius[:, None]
    # Implicit f(p) = |p| - r(p/|p|): grad = d - (I - d d^T) grad_d(r) / |p|, d = p/|p|.
    grad_r = (np.cos(arg) * amplitudes) @ waves  # d r / d d, (V, 3)
    tangential = grad_r - np.sum(grad_r * dirs, axis=1, keepdims=True) * dirs
    normals = dirs - tangential / radius[:, None]
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    uvs = np.concatenate(
        [
            [[0.5, 0.0]],
            np.stack(
                np.broadcast_arrays(phi[None, :] / (2 * np.pi), theta[:, None] / np.pi), -1
            ).reshape(-1, 2),
            [[0.5, 1.0]],
        ]
    )

    def ring(r: np.ndarray, c: np.ndarray) -> np.ndarray:
        return 1 + r * cols + (c % cols)

    c = np.arange(cols)
    north = np.stack([np.zeros(cols, dtype=np.int64), ring(0, c), ring(0, c + 1)], axis=1)
    south_pole = len(dirs) - 1
    south = np.stack([ring(rows - 2, c), np.full(cols, south_pole), ring(rows - 2, c + 1)], axis=1)
    r, cc = np.meshgrid(np.arange(rows - 2), c, indexing="ij")
    r, cc = r.ravel(), cc.ravel()
    a, b, d, e = ring(r, cc), ring(r + 1, cc), ring(r + 1, cc + 1), ring(r, cc + 1)
    bands = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, e], 1)])
    indices = np.concatenate([north, bands, south]).astype(np.int64)
    return GeneratedMesh(positions, indices, normals, uvs)


def triangle_soup(
    count: int, seed: int = 0, size: float = 1.0, scale: float = 0.1
) -> GeneratedMesh:
    """``count`` independent triangles: random centres in [-size, size]^3, edges about ``scale``."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-size, size, size=(count, 1, 3))
    corners = centres + scale * rng.normal(size=(count, 3, 3))
    return GeneratedMesh(
        corners.reshape(-1, 3), np.arange(3 * count, dtype=np.int64).reshape(count, 3)
    )
