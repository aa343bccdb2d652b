"""Light sampling on PoCL through light_sample_batch / light_pdf_batch (kernels/lights.cl):
chi-square tests (tests/chi2.py) of every extended light's sampling routine against its
solid-angle pdf, the pdf MIS uses for BSDF-sampled hits against the one sampling returns, the
delta lights' values against their formulas, a spot sphere's samples against the falloff of
their own direction, the alias table (numpy and the kernel's pick), and the kernel feature
flags of each light kind.

Uniform inputs come from numpy with fixed seeds, so every run sees the same samples."""

from __future__ import annotations

import math
import subprocess
import sys
import time

import harness
import numpy as np
import pytest
from chi2 import (
    assert_points_follow_pdf,
    pearson_pooled,
    sidak_alpha,
)
from numpy.typing import ArrayLike
from scipy import stats

from pyrt import layout
from pyrt.lights import alias_table, alias_table_pmf

N = 200_000
WHITE = {"name": "white", "type": "diffuse", "color": 0.5}
CHI2_TESTS = 10  # chi-square tests in this file, for the Sidak correction


def scene(surfaces: list[dict], **top) -> dict:
    data = {"camera": {"resolution": [4, 4]}, "materials": [WHITE], "surfaces": surfaces}
    data.update(top)
    return data


def build(surfaces: list[dict]) -> harness.Harness:
    return harness.harness(harness.scene_from_dict(scene(surfaces)))


def uniforms(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).random((n, 4), dtype=np.float32)


def sample(h: harness.Harness, ref, u: np.ndarray):
    """light_sample_batch from one reference point: (wi, dist, li, pdf) as float64."""
    n = len(u)
    refs = np.broadcast_to(np.asarray(ref, np.float32), (n, 3))  # one point, or one per sample
    wi, wb = h.output((n, 3))
    dist, db = h.output(n)
    li, lb = h.output((n, 3))
    pdf, pb = h.output(n)
    h.run(
        "light_sample_batch", n, *h.scene_args, np.int32(n),
        h.buffer(refs.astype(np.float32)), h.buffer(u.astype(np.float32)), wb, db, lb, pb,
    )  # fmt: skip
    return [h.read(a, b).astype(np.float64) for a, b in ((wi, wb), (dist, db), (li, lb), (pdf, pb))]


def light_pdf(h: harness.Harness, light: int, ref, hits: np.ndarray, normals: np.ndarray):
    n = len(hits)
    refs = np.broadcast_to(np.asarray(ref, np.float32), (n, 3))
    out, ob = h.output(n)
    h.run(
        "light_pdf_batch", n, *h.scene_args, np.int32(n),
        h.buffer(np.full(n, light, np.int32)), h.buffer(refs.astype(np.float32)),
        h.buffer(hits.astype(np.float32)), h.buffer(normals.astype(np.float32)), ob,
    )  # fmt: skip
    return h.read(out, ob).astype(np.float64)


def frame(axis) -> np.ndarray:
    """Rows t, b, n of an orthonormal frame with n = axis."""
    n = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    t = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    t /= np.linalg.norm(t)
    return np.stack([t, np.cross(n, t), n])


def assert_uniform_in_cone(wi: np.ndarray, axis, one_minus_cos: float, what: str) -> None:
    """Directions uniform in the cone around axis with the given 1 - cos(half-angle): mapped to
    ((1 - cos theta) / (1 - cos a), phi / 2 pi), uniform on the unit square. 1 - cos theta comes
    from the perpendicular components, so cones far below float resolution near 1 are tested."""
    local = wi @ frame(axis).T
    sin2 = local[:, 0] ** 2 + local[:, 1] ** 2
    z = local[:, 2]
    one_minus_cos_theta = np.where(z > 0, sin2 / (1.0 + np.abs(z)), 1.0 - z)
    x = one_minus_cos_theta / one_minus_cos
    # float32 directions: 1 - cos is known to about 2.4e-7 sqrt(2 (1 - cos)) absolutely
    tolerance = 1e-4 + 2.4e-7 * math.sqrt(2.0 / one_minus_cos)
    assert x.max() <= 1.0 + tolerance, f"{what}: a direction outside the cone ({x.max()})"
    phi = np.mod(np.arctan2(local[:, 1], local[:, 0]), 2 * np.pi) / (2 * np.pi)
    assert_points_follow_pdf(
        np.stack([np.minimum(x, 1.0), phi], axis=1),
        lambda p: np.ones(p.shape[:-1]),
        n_tests=CHI2_TESTS,
        what=what,
    )


# ---- spheres: the cone they subtend -------------------------------------------------------


@pytest.mark.parametrize(
    "radius, distance, axis",
    [
        (0.5, 2.0, (1.0, 2.0, 3.0)),
        (1e-3, 3.0, (0.0, 0.0, 1.0)),
        (1.0, 1.0 + 1e-3, (0.0, -1.0, 0.2)),
    ],
)
def test_sphere_light_samples_its_cone_uniformly(radius, distance, axis):
    ref = np.array([0.3, -0.2, 0.1])
    axis_n = np.asarray(axis) / np.linalg.norm(axis)
    center = ref + distance * axis_n
    h = build(
        [
            {
                "type": "point light",
                "power": 10,
                "radius": radius,
                "transform": {"translate": center.tolist()},
            }
        ]
    )
    wi, dist, li, pdf = sample(h, ref, uniforms(N, 11))
    assert np.all(pdf > 0)
    sin2 = (radius / distance) ** 2
    one_minus_cos = sin2 / (1.0 + math.sqrt(1.0 - sin2))
    cone_pdf = 1.0 / (2.0 * math.pi * one_minus_cos)
    np.testing.assert_allclose(pdf, cone_pdf, rtol=2e-3)
    np.testing.assert_allclose(li, 10 / (4 * math.pi**2 * radius**2), rtol=1e-5)
    # the shadow ray ends just before the sphere: every endpoint lies outside it, within
    # the float error bound of the coordinates
    ends = ref + wi * dist[:, None]
    gap = np.linalg.norm(ends - center, axis=1) - radius
    assert gap.min() >= -1e-6 * (np.abs(center).max() + radius) and gap.max() < 1e-3 * distance
    assert_uniform_in_cone(wi, axis, one_minus_cos, f"sphere light r={radius} d={distance}")


def test_no_sphere_light_sample_from_inside_it():
    h = build([{"type": "point light", "power": 1, "radius": 1.0, "transform": {"translate": 0}}])
    _, _, li, pdf = sample(h, [0.2, 0.3, -0.1], uniforms(1000, 1))
    assert np.all(pdf == 0) and np.all(li == 0)


# ---- planar shapes and triangles: uniform by area -----------------------------------------


def plane_hits(ref, wi, center, normal):
    t = ((center - ref) @ normal) / (wi @ normal)
    return ref + t[:, None] * wi, t


def area_pdf_of_directions(ref, center, axis_u, axis_v, normal, inside, area):
    """Solid-angle pdf of uniform area sampling of a planar shape, front side only."""

    def density(d: np.ndarray) -> np.ndarray:
        shape = d.shape[:-1]
        d = d.reshape(-1, 3)
        denom = d @ normal
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((center - ref) @ normal) / denom
        p = ref + t[:, None] * d - center
        dual_u = np.cross(axis_v, normal) / np.dot(axis_u, np.cross(axis_v, normal))
        dual_v = np.cross(normal, axis_u) / np.dot(axis_v, np.cross(normal, axis_u))
        u, v = p @ dual_u, p @ dual_v
        hit = (t > 0) & (denom < 0) & inside(u, v)
        cos_l = np.abs(denom)
        out = np.where(hit, t**2 / (area * np.maximum(cos_l, 1e-30)), 0.0)
        return out.reshape(shape)

    return density


@pytest.mark.parametrize("kind", ["quad", "disk"])
def test_planar_light_samples_by_area(kind):
    # a sheared, rotated emitter seen from the front at an angle
    transform = [
        {"matrix": [1, 0.4, 0, 0, 0, 0.7, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]},
        {"rotate": [30, 1, 0.5, 0]},
        {"translate": [0.2, 0.1, 1.5]},
    ]
    size = {"size": [1.0, 0.6]} if kind == "quad" else {"radius": 0.5}
    h = build(
        [
            {
                "type": kind,
                **size,
                "material": {"type": "emission", "color": [2, 3, 4]},
                "transform": transform,
            }
        ]
    )
    s = h.flat.shapes[0]
    center, au, av, normal = (
        s[k].astype(np.float64) for k in ("center", "axis_u", "axis_v", "normal")
    )
    ref = center + 2.0 * normal + np.array([0.3, 0.2, 0.0])
    assert (ref - center) @ normal > 0  # in front: emission is one-sided
    wi, dist, li, pdf = sample(h, ref, uniforms(N, 12))
    assert np.all(pdf > 0)
    np.testing.assert_allclose(li, np.broadcast_to([2, 3, 4], li.shape), rtol=1e-6)
    if kind == "quad":

        def inside(u, v):
            return (np.abs(u) <= 0.5) & (np.abs(v) <= 0.5)
    else:

        def inside(u, v):
            return u * u + v * v <= 1.0

    area = float(s["area"])
    density = area_pdf_of_directions(ref, center, au, av, normal, inside, area)
    np.testing.assert_allclose(pdf, density(wi), rtol=1e-3)
    # MIS evaluates the same pdf for a BSDF ray that hits the emitter
    hits, _ = plane_hits(ref, wi[:2000], center, normal)
    mis_pdf = light_pdf(h, 0, ref, hits, np.broadcast_to(normal, hits.shape))
    np.testing.assert_allclose(mis_pdf, pdf[:2000], rtol=1e-3)
    # the shadow ray stops short of the emitter by no more than its float error bound
    _, t = plane_hits(ref, wi, center, normal)
    assert np.all(dist <= t) and np.all(t - dist <= 1e-5 * np.abs(hits).max() + 1e-4 * t)
    # area sampling is uniform in the shape's own (u, v) coordinates
    dual_u = np.cross(av, normal) / np.dot(au, np.cross(av, normal))
    dual_v = np.cross(normal, au) / np.dot(av, np.cross(normal, au))
    points, _ = plane_hits(ref, wi, center, normal)
    uv = np.stack([(points - center) @ dual_u, (points - center) @ dual_v], axis=1)
    if kind == "quad":
        assert_points_follow_pdf(
            uv + 0.5, lambda p: np.ones(p.shape[:-1]), "square", CHI2_TESTS, what="quad light"
        )
    else:
        assert_points_follow_pdf(
            uv, lambda p: np.full(p.shape[:-1], 1 / math.pi), "disk", CHI2_TESTS, what="disk light"
        )


def test_planar_light_is_one_sided():
    h = build(
        [{"type": "quad", "size": 1, "material": {"type": "emission", "color": 1}}]
    )  # normal +z
    _, _, _, pdf_front = sample(h, [0.1, 0.0, 1.0], uniforms(1000, 2))
    _, _, _, pdf_back = sample(h, [0.1, 0.0, -1.0], uniforms(1000, 2))
    assert np.all(pdf_front > 0) and np.all(pdf_back == 0)


def test_mesh_light_picks_triangles_by_area_and_samples_them_uniformly():
    # a fan of triangles of very different areas, all facing the reference point (-z side)
    tris = [
        [[0, 0, 0], [0.8, 0, 0], [0, 0.9, 0]],
        [[0, 0, 0], [0, -0.3, 0], [-0.2, 0, 0]],
        [[0, 0, 0], [-0.1, 0.6, 0], [-0.7, 0.1, 0]],
        [[0.1, -0.1, 0], [0.12, -0.6, 0], [0.6, -0.2, 0]],
    ]
    surfaces = [
        {
            "type": "triangle",
            "positions": t,
            "material": {"type": "emission", "color": 1.5},
            "transform": {"translate": [0, 0, 1]},
        }
        for t in tris
    ]
    h = build(surfaces)
    positions = h.flat.positions.reshape(-1, 3).astype(np.float64)
    corners = positions[h.flat.triangle_vertices[: len(tris)]]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    areas = 0.5 * np.linalg.norm(normals, axis=1)
    normals /= 2 * areas[:, None]
    ref = np.array([0.05, 0.05, 2.0])
    # emission is on the side of cross(p1 - p0, p2 - p0): the second triangle faces away, so
    # the table picks it (power ~ area) but sampling rejects it
    front = ((ref - corners[:, 0]) * normals).sum(axis=1) > 0
    front_in_input_order = np.empty_like(front)
    front_in_input_order[h.flat.triangle_source] = front  # stored in BVH leaf order
    assert list(front_in_input_order) == [True, False, True, True]
    pmf = areas / areas.sum()
    wi, dist, li, pdf = sample(h, ref, uniforms(N, 13))

    def density(d: np.ndarray) -> np.ndarray:
        shape = d.shape[:-1]
        d = d.reshape(-1, 3)
        total = np.zeros(len(d))
        for k in np.flatnonzero(front):
            p0, p1, p2 = corners[k]
            n = normals[k]
            denom = d @ n
            with np.errstate(divide="ignore", invalid="ignore"):
                t = ((p0 - ref) @ n) / denom
                x = ref + t[:, None] * d
            m = np.linalg.inv(np.stack([(p1 - p0)[:2], (p2 - p0)[:2]], axis=1))
            b = (x[:, :2] - p0[:2]) @ m.T
            hit = (t > 0) & (b[:, 0] >= 0) & (b[:, 1] >= 0) & (b.sum(axis=1) <= 1)
            pdf_k = t**2 / (areas[k] * np.maximum(np.abs(denom), 1e-30))
            total += np.where(hit, pmf[k] * pdf_k, 0.0)
        return total.reshape(shape)

    np.testing.assert_allclose(pdf[pdf > 0], density(wi[pdf > 0]), rtol=2e-3)
    np.testing.assert_allclose(li[pdf > 0], 1.5, rtol=1e-6)
    # which triangle each sample lies on (the back-facing one yields none), and where on it
    hit_k = np.full(N, len(tris))  # len(tris): rejected
    bary = np.zeros((N, 2))
    for k in np.flatnonzero(front):
        p0, p1, p2 = corners[k]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((p0 - ref) @ normals[k]) / (wi @ normals[k])
            x = ref + t[:, None] * wi
        m = np.linalg.inv(np.stack([(p1 - p0)[:2], (p2 - p0)[:2]], axis=1))
        b = (x[:, :2] - p0[:2]) @ m.T
        on = (pdf > 0) & (b[:, 0] >= -1e-5) & (b[:, 1] >= -1e-5) & (b.sum(axis=1) <= 1 + 1e-5)
        hit_k[on] = k
        bary[on] = b[on]
    assert np.all((hit_k < len(tris)) == (pdf > 0))
    counts = np.bincount(hit_k, minlength=len(tris) + 1)
    expected = N * np.r_[np.where(front, pmf, 0.0), pmf[~front].sum()]
    _, _, p_value, worst = pearson_pooled(counts[expected > 0], expected[expected > 0])
    assert p_value >= sidak_alpha(0.01, CHI2_TESTS), f"p = {p_value:.3g}: {worst}"
    largest = int(np.flatnonzero(h.flat.triangle_source == 0)[0])  # the input's first one
    assert_points_follow_pdf(
        np.clip(bary[hit_k == largest], 0.0, 1.0),
        lambda q: np.full(q.shape[:-1], 2.0),
        "triangle",
        CHI2_TESTS,
        what="triangle light",
    )


# ---- the sun ------------------------------------------------------------------------------


def test_sun_cone_of_half_angle_5_degrees():
    direction = np.array([0.3, -1.0, -0.4])  # light travels this way
    angle = 5.0
    h = build(
        [
            {
                "type": "sun light",
                "irradiance": 2.0,
                "angle": angle,
                "transform": {"from": (-direction).tolist(), "at": [0, 0, 0], "up": [0, 0, 1]},
            }
        ]
    )
    wi, dist, li, pdf = sample(h, [0, 0, 0], uniforms(N, 14))
    a = math.radians(angle)
    one_minus_cos = 1.0 - math.cos(a)
    assert np.all(np.isinf(dist))
    np.testing.assert_allclose(li, 2.0 / (math.pi * math.sin(a) ** 2), rtol=1e-5)
    np.testing.assert_allclose(pdf, 1.0 / (2 * math.pi * one_minus_cos), rtol=1e-4)
    assert_uniform_in_cone(wi, -direction, one_minus_cos, "sun of 5 degrees")


def test_sun_cone_of_1e_4_degrees_stays_uniform_in_float():
    # 1 - cos(a) = 1.5e-12 is far below float resolution near 1
    angle = 1e-4
    h = build(
        [
            {
                "type": "sun light",
                "irradiance": 1.0,
                "angle": angle,
                "transform": {"from": [0, 0, 1], "at": [0, 0, 0], "up": [0, 1, 0]},
            }
        ]
    )
    wi, _, li, pdf = sample(h, [0, 0, 0], uniforms(N, 15))
    a = math.radians(angle)
    one_minus_cos = 2 * math.sin(a / 2) ** 2
    assert np.all(np.isfinite(li)) and np.all(np.isfinite(pdf)) and np.all(pdf > 0)
    np.testing.assert_allclose(li, 1.0 / (math.pi * math.sin(a) ** 2), rtol=1e-4)
    assert_uniform_in_cone(wi, [0.0, 0.0, 1.0], one_minus_cos, "sun of 1e-4 degrees")


# ---- delta lights: exact values -----------------------------------------------------------


def smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


@pytest.mark.parametrize(
    "cutoff, blur", [(30.0, 0.0), (30.0, 0.5), (30.0, 1.0), (0.1, 0.3), (89.9, 1.0)]
)
def test_point_and_spot_light_values(cutoff, blur):
    position = np.array([0.2, 0.4, 2.0])
    power = np.array([30.0, 20.0, 10.0])
    h = build(
        [
            {
                "type": "spot light",
                "power": power.tolist(),
                "cutoff angle": cutoff,
                "cutoff blur": blur,
                "transform": {"from": position.tolist(), "at": [0.2, 0.4, 0.0], "up": [0, 1, 0]},
            },
        ]
    )
    # reference points on a spiral of emission directions through the blurred edge
    theta = np.radians(min(1.2 * cutoff, 179.0)) * np.linspace(0.0, 1.0, 400)
    phi = np.linspace(0, 6 * np.pi, 400)
    emit = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), -np.cos(theta)], 1)
    refs = (position + 2.0 * emit).astype(np.float32).astype(np.float64)
    wi, _, li, _ = sample(h, refs, uniforms(len(refs), 16))
    to = refs - position
    d2 = (to**2).sum(axis=1)
    emit = to / np.sqrt(d2)[:, None]
    one_minus_cos_t = 0.5 * ((emit - [0, 0, -1]) ** 2).sum(axis=1)
    one_minus_cos_c = 1.0 - math.cos(math.radians(cutoff))
    t = one_minus_cos_c - one_minus_cos_t
    s = one_minus_cos_c * blur
    falloff = np.where(t <= 0, 0.0, np.where(t >= s, 1.0, smoothstep(t / max(s, 1e-300))))
    expected = power / (4 * math.pi) * (falloff / d2)[:, None]
    # float error: 1 - cos theta is known to |e - axis| * ulp ~ sqrt(2 (1 - cos)) 2.4e-7, and
    # smoothstep(t / s) has slope <= 1.5 / s
    slope_error = 1.5 * 2.4e-7 * math.sqrt(2 * one_minus_cos_c) / s if s > 0 else 0.0
    np.testing.assert_allclose(li, expected, rtol=1e-4, atol=expected.max() * (1e-6 + slope_error))
    lit = falloff > 0
    np.testing.assert_allclose(wi[lit], -emit[lit], atol=1e-6)
    assert lit.any() and (~lit).any()
    if blur > 0:
        assert np.any((falloff > 0.05) & (falloff < 0.95)), "no reference point on the blurred edge"


# ---- spot lights with a radius: the falloff of each sample's own direction ----------------


def spot_lit_fraction(
    position: ArrayLike,
    axis: ArrayLike,
    radius: float,
    cos_cutoff: float,
    refs: np.ndarray,
    nodes: int = 512,
) -> np.ndarray:
    """The fraction of the cone of directions from each ref to the sphere along which the spot
    sends light (falloff > 0). With c towards the centre and t along the part of -axis across
    c, w = cos(th) c + sin(th) (cos(ph) t + sin(ph) b) makes the cosine of -w to the axis
    A cos(th) + B sin(th) cos(ph) (A = -axis.c, B = |-axis across c|): above cos(cutoff) for
    |ph| < arccos((cos(cutoff) - A cos(th)) / (B sin(th))). Light sampling is uniform in
    1 - cos(th) on [0, 1 - cos(alpha)] and in ph; Gauss-Legendre over the first."""
    axis = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    to = np.asarray(position, np.float64) - refs
    d = np.linalg.norm(to, axis=1)
    c = to / d[:, None]
    sin2 = (radius / d) ** 2
    omc_alpha = sin2 / (1 + np.sqrt(1 - sin2))
    axis_c = c @ axis
    big_b = np.linalg.norm(axis_c[:, None] * c - axis, axis=1)
    g, w = np.polynomial.legendre.leggauss(nodes)
    omc = omc_alpha[:, None] * 0.5 * (g + 1)
    cos_t, sin_t = 1 - omc, np.sqrt(omc * (2 - omc))
    a0, b0 = -axis_c[:, None] * cos_t, big_b[:, None] * sin_t
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(b0 > 0, (cos_cutoff - a0) / b0, np.where(a0 > cos_cutoff, -np.inf, np.inf))
    return (np.arccos(np.clip(k, -1, 1)) / np.pi * 0.5 * w).sum(axis=1)


@pytest.mark.parametrize("cutoff, blur", [(30.0, 0.0), (30.0, 0.5), (10.0, 1.0)])
def test_spot_sphere_samples_carry_the_falloff_of_their_own_direction(cutoff: float, blur: float):
    # a spot of radius r is a sphere whose point y sends L f((ref - y) / |ref - y|) to ref:
    # a sample along wi carries L f(-wi), so from a ref near the cone's edge the samples of one
    # ref differ, and those along which the sphere sends nothing are not returned (pdf 0)
    position = np.array([0.2, 0.4, 2.0])
    radius, power = 0.3, np.array([30.0, 20.0, 10.0])
    h = build(
        [
            {
                "type": "spot light",
                "power": power.tolist(),
                "radius": radius,
                "cutoff angle": cutoff,
                "cutoff blur": blur,
                "transform": {"from": position.tolist(), "at": [0.2, 0.4, 0.0], "up": [0, 1, 0]},
            }
        ]
    )
    # reference points 2.5 from the centre, at angles to the axis across the edge (the
    # sphere's half-angle is 6.9 degrees), on a spiral around the axis
    refs_count, per_ref = 48, 4000
    theta = np.radians(cutoff + np.linspace(-10.0, 10.0, refs_count))
    phi = np.linspace(0, 4 * np.pi, refs_count)
    emit = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), -np.cos(theta)], 1)
    refs = (position + 2.5 * emit).astype(np.float32).astype(np.float64)
    wi, _, li, pdf = sample(h, np.repeat(refs, per_ref, axis=0), uniforms(refs_count * per_ref, 21))
    radiance = power / (4 * math.pi**2 * radius**2)
    one_minus_cos_c = 1.0 - math.cos(math.radians(cutoff))
    t = one_minus_cos_c - 0.5 * ((-wi - [0.0, 0.0, -1.0]) ** 2).sum(axis=1)
    s = one_minus_cos_c * blur
    falloff = np.where(t <= 0, 0.0, np.where(t >= s, 1.0, smoothstep(t / max(s, 1e-300))))
    lit = pdf > 0
    # float error of t (as test_point_and_spot_light_values): a hard edge may flip within it
    t_error = 4 * 2.4e-7 * math.sqrt(2 * one_minus_cos_c)
    slope_error = 1.5 * t_error / s if s > 0 else 0.0
    exact = lit & ((np.abs(t) > t_error) | (s > 0))
    np.testing.assert_allclose(
        li[exact], radiance * falloff[exact, None], rtol=1e-5, atol=radiance.max() * slope_error
    )
    assert np.all(falloff[exact] > 0), "a sample returned along which the sphere sends nothing"
    # the returned ones are the cone's samples with f > 0: per ref, their count is binomial
    # with the lit fraction of the cone (exact test, Sidak-corrected over the refs)
    fraction = spot_lit_fraction(position, [0, 0, -1], radius, 1.0 - one_minus_cos_c, refs)
    counts = lit.reshape(refs_count, per_ref).sum(axis=1)
    level = sidak_alpha(1e-3, refs_count)
    for count, p in zip(counts, fraction, strict=True):
        p = min(max(p, 0.0), 1.0)
        if p in (0.0, 1.0):
            assert count == p * per_ref
        else:
            assert stats.binomtest(int(count), per_ref, p).pvalue > level, (count, p * per_ref)
    partial = (fraction > 0.05) & (fraction < 0.95)
    assert partial.sum() >= 10 and (fraction == 0).any() and (fraction >= 1 - 1e-12).any()
    # the negative control: the falloff of the direction from the sphere's centre (pyrt
    # before) gives each ref one value and lights all of its samples or none
    centre_dir = refs - position
    centre_dir /= np.linalg.norm(centre_dir, axis=1)[:, None]
    t_centre = one_minus_cos_c - 0.5 * ((centre_dir - [0.0, 0.0, -1.0]) ** 2).sum(axis=1)
    old_lit = np.repeat(t_centre > 0, per_ref)
    assert np.mean(old_lit != lit) > 0.05


# ---- the alias table ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "weights",
    [
        np.array([1.0]),
        np.array([1.0, 1.0, 1.0]),
        np.array([0.0, 3.0, 0.0, 1.0]),
        np.random.default_rng(1).random(1000) ** 6,
        np.random.default_rng(2).lognormal(0.0, 4.0, 100_000),
        np.r_[np.full(999, 1e-9), 1.0],
    ],
    ids=["one", "equal", "zeros", "skewed", "lognormal", "one-dominant"],
)
def test_alias_table_reproduces_its_pmf(weights):
    probability, alias, pmf = alias_table(weights)
    np.testing.assert_allclose(pmf, weights / weights.sum(), rtol=1e-12)
    assert np.all((probability >= 0) & (probability <= 1))
    assert np.all((alias >= 0) & (alias < len(weights)))
    # float32 probabilities: each cell is exact to half an ulp of 1
    np.testing.assert_allclose(
        alias_table_pmf(probability, alias), pmf, rtol=1e-6, atol=1e-7 / len(weights)
    )
    assert np.all(alias_table_pmf(probability, alias)[pmf == 0] == 0)


def test_alias_table_of_a_million_lights_is_exact():
    weights = np.random.default_rng(3).lognormal(0.0, 3.0, 1_000_000)
    start = time.perf_counter()
    probability, alias, pmf = alias_table(weights)
    seconds = time.perf_counter() - start
    np.testing.assert_allclose(alias_table_pmf(probability, alias), pmf, rtol=1e-6, atol=1e-13)
    assert seconds >= 0  # the time is measured in benchmarks/bench_lights.py, not asserted


def test_kernel_picks_lights_in_proportion_to_power():
    # 200 point lights on a sphere of directions around ref; the sampled direction says which
    rng = np.random.default_rng(4)
    n = 200
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    powers = rng.lognormal(0.0, 1.0, n)
    h = build(
        [
            {"type": "point light", "power": float(p), "transform": {"translate": (3 * d).tolist()}}
            for p, d in zip(powers, dirs, strict=True)
        ]
    )
    assert h.flat.light_count == n and "HAS_LIGHT_SPHERE" not in h.flat.flags
    wi, _, li, pdf = sample(h, [0, 0, 0], uniforms(N, 17))
    picked = np.argmax(wi @ dirs.T, axis=1)
    assert np.all((wi * dirs[picked]).sum(axis=1) > 1 - 1e-5)
    pmf = powers / powers.sum()
    np.testing.assert_allclose(pdf, pmf[picked], rtol=1e-5)
    np.testing.assert_allclose(li[:, 0], powers[picked] / (4 * math.pi * 9), rtol=1e-5)
    counts = np.bincount(picked, minlength=n)
    statistic, dof, p_value, worst = pearson_pooled(counts, N * pmf)
    assert p_value >= sidak_alpha(0.01, CHI2_TESTS), f"p = {p_value:.3g}: {worst}"


# ---- feature flags ------------------------------------------------------------------------

LIGHTS = {
    "point": {"type": "point light", "power": 1, "transform": {"translate": [0, 1, 0]}},
    "sphere": {
        "type": "point light",
        "power": 1,
        "radius": 0.1,
        "transform": {"translate": [0, 1, 0]},
    },
    "spot": {"type": "spot light", "power": 1, "transform": {"translate": [0, 1, 0]}},
    "spot sphere": {
        "type": "spot light",
        "power": 1,
        "radius": 0.1,
        "transform": {"translate": [0, 1, 0]},
    },
    "sun": {
        "type": "directional light",
        "irradiance": 1,
        "transform": {"from": [0.3, 1, 0.2], "at": [0, 0, 0]},
    },
    "area": {"type": "disk", "radius": 0.1, "material": {"type": "emission", "color": 1}},
}
LIGHT_FLAG_NAMES = {
    "HAS_LIGHT_POINT",
    "HAS_LIGHT_SPOT",
    "HAS_LIGHT_SUN",
    "HAS_LIGHT_AREA",
    "HAS_LIGHT_SPHERE",
    "HAS_LIGHT_DELTA_POINT",
}


@pytest.mark.parametrize(
    "kinds, flags",
    [
        ((), set()),
        (("point",), {"HAS_LIGHT_POINT", "HAS_LIGHT_DELTA_POINT"}),
        (("sphere",), {"HAS_LIGHT_POINT", "HAS_LIGHT_SPHERE"}),
        (("spot",), {"HAS_LIGHT_SPOT", "HAS_LIGHT_DELTA_POINT"}),
        (("spot sphere",), {"HAS_LIGHT_SPOT", "HAS_LIGHT_SPHERE"}),
        (("sun",), {"HAS_LIGHT_SUN"}),
        (("area",), {"HAS_LIGHT_AREA"}),
        (
            ("point", "sun", "area"),
            {"HAS_LIGHT_POINT", "HAS_LIGHT_DELTA_POINT", "HAS_LIGHT_SUN", "HAS_LIGHT_AREA"},
        ),
    ],
)
def test_each_light_kind_sets_only_its_flags(kinds, flags):
    floor = {
        "type": "quad",
        "size": 4,
        "material": "white",
        "transform": {"rotate": [-90, 1, 0, 0]},
    }
    data = scene([floor, *(LIGHTS[k] for k in kinds)])
    flat = harness.flatten(harness.scene_from_dict(data))
    assert flat.flags & LIGHT_FLAG_NAMES == flags
    if kinds in (("point",), ("sphere",), ("spot sphere",), ("sun",)):
        # the program builds with only these flags (the code behind the others left out); the
        # other kinds build in the sampling tests above
        h = harness.harness(flat)
        _, _, _, pdf = sample(h, [0.3, 0.2, 0.1], uniforms(64, 18))
        assert np.all(np.isfinite(pdf))


def test_print_kernel_flags_of_a_scene_without_spots(tmp_path):
    import json

    floor = {
        "type": "quad",
        "size": 4,
        "material": "white",
        "transform": {"rotate": [-90, 1, 0, 0]},
    }
    path = tmp_path / "point.json"
    path.write_text(json.dumps(scene([floor, LIGHTS["point"], LIGHTS["sun"]])))
    out = subprocess.run(
        [sys.executable, "-m", "pyrt.cli", "render", str(path), "--print-kernel-flags"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    assert "-DHAS_LIGHT_POINT" in out and "-DHAS_LIGHT_SUN" in out
    assert "-DHAS_LIGHT_SPOT" not in out and "-DHAS_LIGHT_AREA" not in out
    assert "-DHAS_LIGHT_SPHERE" not in out


def test_suns_come_first_in_the_light_array():
    floor = {
        "type": "quad",
        "size": 4,
        "material": "white",
        "transform": {"rotate": [-90, 1, 0, 0]},
    }
    sun2 = dict(LIGHTS["sun"], angle=2.0)
    flat = harness.flatten(
        harness.scene_from_dict(
            scene([floor, LIGHTS["point"], LIGHTS["area"], LIGHTS["sun"], sun2])
        )
    )
    types = flat.lights["type"][: flat.light_count]
    assert list(types[:2]) == [layout.LIGHT_SUN] * 2 and layout.LIGHT_SUN not in types[2:]
    # the emissive disk's light index still names its record
    disk = int(np.flatnonzero(flat.shapes["type"] == layout.SHAPE_DISK)[0])
    assert flat.lights["primitive"][flat.shapes["light"][disk]] == disk
