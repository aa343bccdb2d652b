"""Environment maps: an equirectangular image as the background, a light (device half:
kernels/lights.cl, HAS_ENVMAP).

Keys as the Blender exporter writes the world's Environment Texture (blender-darts-export
textures.py): ``{"type": "envmap", "filename": f, "interpolation": i, "raw": b, "output":
"color"}``, as the background itself or as the ``color`` of ``{"type": "background"}``; an
``image`` texture without a ``vector`` on the background is read the same way. pyrt adds
``strength`` (a number or color that scales the radiance; Blender's Background strength, which
the exporter does not write: default 1).

Direction convention: Blender's (Cycles' direction_to_equirectangular), in the scene's own
coordinates. The exporter writes Blender's world coordinates unchanged (Z up: its camera is
matrix_world, its OBJs are written with forward Y, up Z, i.e. no conversion) and pyrt applies no
axis change either, so for a unit direction d = (x, y, z):

    u = 0.5 - atan2(y, x) / (2 pi),   v = 0.5 + atan2(z, hypot(x, y)) / pi = 1 - theta / pi

with theta = acos(z) the polar angle from +Z. u = 0.5 (the image's centre column) looks along
+X, u = 0.25 along +Y, the left and right edges along -X; v = 1 (the top row) is +Z (up). The
image's rows are stored bottom row first (pyrt/textures.py), so v = 0 is the bottom row. The
inverse: phi = pi (1 - 2 u), theta = pi (1 - v), d = (sin theta cos phi, sin theta sin phi,
cos theta). Lookups wrap in u and clamp in v.

The exporter writes a ``vector`` where the texture's Vector input is linked, typically a
Mapping node (``{"type": "mapping", "transform": 4x4, "vector type": t, "vector": coord}``) that
turns the world: pyrt takes its linear part R (pyrt/scene.py envmap_rotation; rotations only,
which keep importance sampling exact) and looks the map up along R d.

Sampling: f(i, j) = luminance x sin(theta_j) at texel (i, j) (theta_j at the centre of row j:
the solid angle of a pixel is (2 pi / W) (pi / H) sin(theta)). Under closest lookups the density
over (u, v) is f(i, j) / sum f x W H, constant over pixel (i, j): exact for the radiance, which
is constant there too. Under linear lookups it is the bilinear interpolation of f between the
texel centres (bilinear_cells, bilinear_pdf): the lookup's own interpolation, so the radiance
over the density stays nearly constant across a small sun's rim, where a density constant per
pixel (before) made it swing by the sun's ratio to the sky within one pixel (the excess
equal-spp error against Mitsuba's bilinear warp, benchmarks/README.md "Where the error per
sample goes"). The cells: W across (the last wraps), H - 1 rows between texel rows and a half
row at each pole, constant in v there as the clamped lookups are. A row (of pixels or cells) is
picked in proportion to its mass by Walker's alias table over the rows (pyrt/lights.py
alias_table), a pixel or cell by the row's alias table, each with one uniform (its cell from the
integer part of u n, the alias coin and what is left from the rest): two table reads where a
binary search over the CDFs read about 20; within a pixel (u, v) is uniform, within a cell it
inverts the cell's bilinear density in closed form (linear in v, then linear in u given v).
Over directions: p(u, v) / (2 pi^2 sin theta).

Power for light selection: pi x mean radiance luminance over the sphere x the area of the
scene's bounding sphere (4 pi r^2): what a uniform environment of that luminance sends into the
sphere, the same measure as an area light's pi L A.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import layout
from .lights import alias_table

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


@dataclass
class Envmap:
    """A background environment map as parsed: the image (in the scene's TextureTable) and its
    radiance scale."""

    image: int
    strength: np.ndarray
    linear: bool = True
    # map direction = rotation @ scene direction (the exporter's Mapping node on the texture)
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))


def direction_to_uv(d: np.ndarray) -> np.ndarray:
    """Blender's equirectangular (u, v) of directions (..., 3) (need not be unit)."""
    d = np.asarray(d, dtype=np.float64)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    u = 0.5 - np.arctan2(y, x) / (2.0 * math.pi)
    v = 0.5 + np.arctan2(z, np.hypot(x, y)) / math.pi
    return np.stack([u, v], axis=-1)


def uv_to_direction(uv: np.ndarray) -> np.ndarray:
    """The unit direction of (u, v) (..., 2): the inverse of direction_to_uv."""
    uv = np.asarray(uv, dtype=np.float64)
    phi = math.pi * (1.0 - 2.0 * uv[..., 0])
    theta = math.pi * (1.0 - uv[..., 1])
    s = np.sin(theta)
    return np.stack([s * np.cos(phi), s * np.sin(phi), np.cos(theta)], axis=-1)


def sampling_weights(rgb: np.ndarray, linear: bool) -> np.ndarray:
    """f(i, j) of the distribution for an (H, W, 3+) image stored bottom row first: luminance x
    sin(theta_j) at texel (i, j) (theta_j at row j's centre). Closest lookups: the constant
    density of pixel (i, j). Linear lookups: the value at texel centre (i, j) of a
    piecewise-bilinear density over the cells between texel centres (bilinear_pdf)."""
    lum = np.maximum(np.asarray(rgb, dtype=np.float64)[..., :3] @ LUMINANCE, 0.0)
    h = lum.shape[0]
    theta = math.pi * (1.0 - (np.arange(h) + 0.5) / h)  # row j's centre, j = 0 at the bottom
    return lum * np.sin(theta)[:, None]


def bilinear_cells(f: np.ndarray) -> np.ndarray:
    """The masses over (u, v) of the H + 1 rows x W cells of the bilinear density of vertex
    values f (H, W): cell (r, c) spans u in [(c + 1/2) / W, (c + 3/2) / W] (the last wraps) and
    v between the centres of rows r - 1 and r (r = 0 and H: the half rows at the poles, where
    the clamped lookups are constant in v)."""
    h, w = f.shape
    below = np.concatenate([f[:1], f])  # row r - 1 (clamped)
    above = np.concatenate([f, f[-1:]])  # row r (clamped)
    corners = below + np.roll(below, -1, axis=1) + above + np.roll(above, -1, axis=1)
    heights = np.full(h + 1, 1.0 / h)
    heights[0] = heights[-1] = 0.5 / h
    return corners / 4.0 * heights[:, None] / w


ROTATION_FLOATS = 12  # the rotation's 3 rows, padded to whole float4s


def device_data(
    image: np.ndarray,
    weights: np.ndarray,
    rotation: np.ndarray | None = None,
    linear: bool = False,
) -> np.ndarray:
    """What kernels/lights.cl reads at the envmap's offset, float32: the rotation R (3 rows, in
    ROTATION_FLOATS); then one float4 record per texel, row by row (H x W, bottom row first as
    the image is stored): the texel's R, G, B (the image's float32 values) and its density
    value, which is p(u, v) = f / sum f x W H of the pixel for closest lookups and the vertex
    value f / Z at the texel centre for linear ones (Z the cells' total mass, bilinear_cells),
    so that a lookup and the density beside it come from the same cache lines; then the alias
    table of the rows (probability, alias row: H rows of pixels for closest lookups, the H + 1
    rows of cells for linear ones), then row by row each pixel's or cell's entry of its row's
    alias table (probability, alias column). Indices are stored as floats (exact below
    2^24)."""
    f = np.asarray(weights, dtype=np.float64)
    h, w = f.shape
    head = np.zeros(ROTATION_FLOATS)
    head[:9] = (np.eye(3) if rotation is None else np.asarray(rotation)).ravel()
    records = np.zeros((h, w, 4), dtype=np.float32)
    records[..., :3] = np.asarray(image, dtype=np.float32)[..., :3]
    mass = bilinear_cells(f) if linear else f
    total = mass.sum()
    if total > 0:
        records[..., 3] = f / total if linear else f / total * (w * h)
    row_prob, row_alias, _ = alias_table(mass.sum(axis=1))
    entries = np.zeros((*mass.shape, 2))
    for r in range(mass.shape[0]):
        entries[r, :, 0], entries[r, :, 1], _ = alias_table(mass[r])
    rows = np.stack([row_prob, row_alias], axis=1)
    tables = np.concatenate([rows.ravel(), entries.ravel()]).astype(np.float32)
    return np.concatenate([head.astype(np.float32), records.ravel(), tables])


def bilinear_pdf(weights: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """The density over (u, v) of linear lookups' distribution at uv (..., 2)."""
    f = np.asarray(weights, dtype=np.float64)
    h, w = f.shape
    total = bilinear_cells(f).sum()
    x = uv[..., 0] * w - 0.5
    c0 = np.floor(x).astype(int)
    s = x - c0
    c0, c1 = c0 % w, (c0 + 1) % w
    y = np.clip(uv[..., 1], 0.0, 1.0) * h - 0.5
    r0 = np.floor(y).astype(int)
    t = y - r0
    r0, r1 = np.clip(r0, 0, h - 1), np.clip(r0 + 1, 0, h - 1)
    bottom = (1 - s) * f[r0, c0] + s * f[r0, c1]
    top = (1 - s) * f[r1, c0] + s * f[r1, c1]
    return ((1 - t) * bottom + t * top) / total


def pdf_of_directions(
    weights: np.ndarray, d: np.ndarray, rotation=None, linear: bool = False
) -> np.ndarray:
    """The solid-angle pdf with which the distribution of `weights` samples directions d (the
    numpy reference of kernels/lights.cl envmap_pdf, without the light's selection pmf)."""
    f = np.asarray(weights, dtype=np.float64)
    h, w = f.shape
    total = f.sum()
    d = np.asarray(d, dtype=np.float64)
    if rotation is not None:
        d = d @ np.asarray(rotation).T  # the map's direction
    uv = direction_to_uv(d)
    cos_theta = d[..., 2] / np.linalg.norm(d, axis=-1)
    sin_theta = np.sqrt(np.maximum(0.0, 1.0 - cos_theta**2))
    if linear:
        p_uv = bilinear_pdf(f, uv)
    else:
        i = np.clip((uv[..., 0] % 1.0 * w).astype(int), 0, w - 1)
        j = np.clip((uv[..., 1] * h).astype(int), 0, h - 1)
        p_uv = f[j, i] / total * w * h
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(sin_theta > 0, p_uv / (2.0 * math.pi**2 * sin_theta), 0.0)


def mean_luminance(rgb: np.ndarray) -> float:
    """The luminance of an (H, W, 3+) equirectangular image averaged over the sphere."""
    lum = np.asarray(rgb, dtype=np.float64)[..., :3] @ LUMINANCE
    h, w = lum.shape
    # pixel (i, j) spans (2 pi / W) (cos theta_top - cos theta_bottom) steradians
    edges = math.pi * (1.0 - np.arange(h + 1) / h)
    solid = (np.cos(edges[1:]) - np.cos(edges[:-1])) * (2.0 * math.pi / w)
    return float(np.sum(lum * solid[:, None]) / (4.0 * math.pi))


def envmap_record(
    env: Envmap, image: np.ndarray, offset: int, scene_radius: float
) -> tuple[np.void, float]:
    """The LIGHT record of the environment and its power for light selection. ``offset`` is
    where its distribution starts in the texel buffer, in floats."""
    r = np.zeros(1, dtype=layout.LIGHT)[0]
    r["type"] = layout.LIGHT_ENVMAP
    r["primitive"] = -1
    r["material"] = env.image  # the image in the texture table
    r["pad0"] = offset  # the distribution (kernels/lights.cl envmap_pdf)
    r["radiance"] = env.strength
    r["radius"] = 1.0 if env.linear else 0.0  # bilinear lookup
    scaled = image[..., :3] * env.strength[None, None, :]
    power = math.pi * mean_luminance(scaled) * 4.0 * math.pi * scene_radius**2
    return r, power
