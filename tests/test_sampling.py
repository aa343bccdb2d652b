"""Chi-square goodness-of-fit tests for every sampling warp in kernels/common.h (through
kernels/warp_tests.cl) and for BSDF sampling of diffuse, phong and blinn-phong (through
bsdf_sample_batch / bsdf_eval_batch in kernels/bsdf.cl), on PoCL.

Uniform inputs come from numpy with fixed seeds, so every run sees the same samples; each
parameterized suite passes its size to the Sidak correction (tests/chi2.py)."""

from __future__ import annotations

import math

import harness
import numpy as np
import pytest
from chi2 import (
    assert_directions_follow_pdf,
    assert_points_follow_pdf,
    cos_edges_near_pole,
)

from pyrt import layout

N = 200_000
WARP_COSINE_HEMISPHERE, WARP_UNIFORM_CONE, WARP_UNIFORM_SPHERE, WARP_COSINE_POWER = range(4)
WARP_CONCENTRIC_DISK, WARP_UNIFORM_TRIANGLE, WARP_COS_SIN_TURN, WARP_ATAN2_POLY = range(4)


@pytest.fixture(scope="module")
def h() -> harness.Harness:
    scene = harness.scene_from_dict(
        {
            "camera": {"resolution": [4, 4]},
            "materials": [
                {"type": "diffuse", "name": "d"},
                {"type": "phong", "name": "p"},
                {"type": "blinn-phong", "name": "b"},
            ],
            "surfaces": [
                {"type": "sphere", "material": m, "transform": {"translate": [3 * i, 0, 0]}}
                for i, m in enumerate("dpb")
            ],
        }
    )
    return harness.harness(scene)


def uniforms(n: int, seed: int, dims: int = 2) -> np.ndarray:
    return np.random.default_rng(seed).random((n, dims), dtype=np.float32)


def warp_directions(h, warp: int, param: float, u: np.ndarray) -> np.ndarray:
    out, buf = h.output((len(u), 3))
    h.run(
        "warp_directions",
        len(u),
        np.int32(warp),
        np.float32(param),
        np.int32(len(u)),
        h.buffer(u.astype(np.float32)),
        buf,
    )
    return h.read(out, buf).astype(np.float64)


def warp_pdfs(h, warp: int, param: float, dirs: np.ndarray) -> np.ndarray:
    out, buf = h.output(len(dirs))
    h.run(
        "warp_pdfs",
        len(dirs),
        np.int32(warp),
        np.float32(param),
        np.int32(len(dirs)),
        h.buffer(dirs.astype(np.float32)),
        buf,
    )
    return h.read(out, buf).astype(np.float64)


def warp_points(h, warp: int, u: np.ndarray) -> np.ndarray:
    out, buf = h.output((len(u), 2))
    u32 = h.buffer(u.astype(np.float32))
    h.run("warp_points", len(u), np.int32(warp), np.int32(len(u)), u32, buf)
    return h.read(out, buf).astype(np.float64)


def random_directions(n: int, seed: int) -> np.ndarray:
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


# ---- direction warps ----


def cone_edge(one_minus_cos: float) -> float:
    """Where the float kernel puts the cone's edge: 1 - x rounded to float, less a float ulp."""
    return float(np.float32(1.0) - np.float32(one_minus_cos)) - 1.2e-7


def cone_pdf(one_minus_cos: float):
    edge = cone_edge(one_minus_cos)
    return lambda w: np.where(w[:, 2] >= edge, 1.0 / (2 * np.pi * one_minus_cos), 0.0)


def power_pdf(n: float):
    return lambda w: np.where(
        w[:, 2] > 0, (n + 1) / (2 * np.pi) * np.maximum(w[:, 2], 0.0) ** n, 0.0
    )


def cosine_pdf(w: np.ndarray) -> np.ndarray:
    return np.maximum(w[:, 2], 0.0) / np.pi


def sphere_pdf(w: np.ndarray) -> np.ndarray:
    return np.full(len(w), 1.0 / (4.0 * np.pi))


# (name, warp, parameter, analytic solid-angle pdf, on the hemisphere z >= 0)
DIRECTION_CASES = [
    ("cosine hemisphere", WARP_COSINE_HEMISPHERE, 0.0, cosine_pdf, True),
    ("uniform sphere", WARP_UNIFORM_SPHERE, 0.0, sphere_pdf, False),
    ("cone 1-cos=1e-3", WARP_UNIFORM_CONE, 1e-3, cone_pdf(1e-3), False),
    ("cone 1-cos=0.1", WARP_UNIFORM_CONE, 0.1, cone_pdf(0.1), False),
    ("cone 1-cos=0.5", WARP_UNIFORM_CONE, 0.5, cone_pdf(0.5), False),
    ("cone hemisphere", WARP_UNIFORM_CONE, 1.0, cone_pdf(1.0), True),
    ("cone sphere", WARP_UNIFORM_CONE, 2.0, cone_pdf(2.0), False),
    ("cosine power 0", WARP_COSINE_POWER, 0.0, power_pdf(0.0), True),
    ("cosine power 1", WARP_COSINE_POWER, 1.0, power_pdf(1.0), True),
    ("cosine power 10", WARP_COSINE_POWER, 10.0, power_pdf(10.0), True),
    ("cosine power 100", WARP_COSINE_POWER, 100.0, power_pdf(100.0), True),
    ("cosine power 5000", WARP_COSINE_POWER, 5000.0, power_pdf(5000.0), True),
]
CASE_IDS = [c[0] for c in DIRECTION_CASES]


def cos_grid(warp: int, param: float, hemisphere: bool) -> int | np.ndarray:
    lo = 0.0 if hemisphere else -1.0
    if warp == WARP_UNIFORM_CONE and cone_edge(param) > lo:
        # the pdf jumps at the cone's edge, so it must be a cell edge; 20 bins inside
        edge = cone_edge(param)
        inside = 1.0 - np.geomspace(1.0 - edge, 1e-3 * (1.0 - edge), 20)
        return np.concatenate([np.linspace(lo, edge, 6)[:-1], inside, [1.0]])
    if warp == WARP_COSINE_POWER and param >= 10:
        return cos_edges_near_pole(20, 1.0 / (param + 1), hemisphere=True)
    return 20


@pytest.mark.parametrize("case", DIRECTION_CASES, ids=CASE_IDS)
def test_direction_warp_chi2(h, case):
    name, warp, param, pdf, hemisphere = case
    dirs = warp_directions(h, warp, param, uniforms(N, seed=1 + CASE_IDS.index(name)))
    assert_directions_follow_pdf(
        dirs,
        pdf,
        n_tests=len(DIRECTION_CASES),
        hemisphere=hemisphere,
        cos_bins=cos_grid(warp, param, hemisphere),
        what=name,
    )


PDF_CASES = [c for c in DIRECTION_CASES if c[1] != WARP_UNIFORM_SPHERE]  # it has no pdf function


@pytest.mark.parametrize("case", PDF_CASES, ids=[c[0] for c in PDF_CASES])
def test_direction_warp_pdf_functions(h, case):
    """The pdf functions of common.h equal the analytic pdf on random and sampled directions."""
    name, warp, param, pdf, _ = case
    dirs = np.concatenate(
        [random_directions(5000, seed=7), warp_directions(h, warp, param, uniforms(5000, 8))]
    )
    dirs = dirs.astype(np.float32).astype(np.float64)  # exactly what the kernel sees
    got = warp_pdfs(h, warp, param, dirs)
    # atol: float32 cannot hold values below its normal range (PoCL may flush denormals)
    np.testing.assert_allclose(got, pdf(dirs), rtol=2e-5, atol=1e-37, err_msg=name)


def test_tiny_cone_stays_inside_its_angle(h):
    """A sun of 1e-4 degrees: sample angles stay within the half-angle and fill it."""
    half_angle = math.radians(1e-4)
    one_minus_cos = 2.0 * math.sin(half_angle / 2.0) ** 2  # exact in double
    dirs = warp_directions(h, WARP_UNIFORM_CONE, one_minus_cos, uniforms(20_000, seed=11))
    sin_theta = np.hypot(dirs[:, 0], dirs[:, 1])
    theta = np.arctan2(sin_theta, dirs[:, 2])
    assert np.all(np.isfinite(dirs))
    assert theta.max() <= half_angle * (1 + 1e-4)
    # uniform in solid angle: theta^2 / half_angle^2 is uniform on [0, 1] (small angles)
    fraction = (theta / half_angle) ** 2
    assert abs(fraction.mean() - 0.5) < 5 * math.sqrt(1 / 12 / len(fraction))


def test_one_minus_cos_from_sin2_is_accurate(h):
    sin2 = np.concatenate([np.geomspace(1e-30, 1.0, 2000), [0.0, 0.5, 0.75, 1.0]]).astype(
        np.float32
    )
    out, buf = h.output(len(sin2))
    h.run("warp_one_minus_cos", len(sin2), np.int32(len(sin2)), h.buffer(sin2), buf)
    got = h.read(out, buf).astype(np.float64)
    s2 = sin2.astype(np.float64)
    reference = s2 / (1.0 + np.sqrt(1.0 - s2))  # 1 - sqrt(1 - s2) without cancellation
    np.testing.assert_allclose(got, reference, rtol=1e-6, atol=1e-37)


# ---- point warps ----

POINT_CASES = [
    ("concentric disk", WARP_CONCENTRIC_DISK, "disk", lambda p: np.full(len(p), 1.0 / np.pi)),
    ("uniform triangle", WARP_UNIFORM_TRIANGLE, "triangle", lambda p: np.full(len(p), 2.0)),
]


@pytest.mark.parametrize("case", POINT_CASES, ids=[c[0] for c in POINT_CASES])
def test_point_warp_chi2(h, case):
    name, warp, domain, pdf = case
    points = warp_points(h, warp, uniforms(N, seed=21 + POINT_CASES.index(case)))
    assert_points_follow_pdf(points, pdf, domain, n_tests=len(POINT_CASES), what=name)


def test_point_warps_on_the_square_boundary(h):
    """The corners and edges of the unit square map into the closed disk / triangle; the
    centre of the square is the centre of the disk, and the square's boundary the circle."""
    t = np.linspace(0.0, 1.0, 257, dtype=np.float32)
    zeros, ones = np.zeros_like(t), np.full_like(t, np.float32(1.0) - np.float32(2**-24))
    edges = np.concatenate(
        [np.stack(e, axis=1) for e in [(t, zeros), (t, ones), (zeros, t), (ones, t)]]
    )
    disk = warp_points(h, WARP_CONCENTRIC_DISK, edges)
    assert np.all(np.isfinite(disk))
    np.testing.assert_allclose(np.hypot(disk[:, 0], disk[:, 1]), 1.0, atol=2e-6)
    centre = warp_points(h, WARP_CONCENTRIC_DISK, np.array([[0.5, 0.5]], np.float32))
    assert np.array_equal(centre, [[0.0, 0.0]])
    tri = warp_points(h, WARP_UNIFORM_TRIANGLE, edges)
    assert np.all(tri >= 0.0) and np.all(tri.sum(axis=1) <= 1.0 + 1e-6)


def test_cos_sin_turn_is_cos_and_sin_of_the_turn(h):
    """cos_sin_turn(u) (the azimuth of the direction warps, the GGX visible normals and the
    phase function) against float64 cos and sin of 2 pi u, within 2 float ulps of 1, on a
    dense grid of [0, 1], the quarter turns and the points half way between them (where the
    nearest quarter turn changes) and their float neighbours."""
    grid = np.linspace(0.0, 1.0, 100_001, dtype=np.float32)
    marks = np.arange(9, dtype=np.float32) / 8.0
    neighbours = [np.nextafter(marks, np.float32(-1)), np.nextafter(marks, np.float32(2))]
    u = np.clip(np.concatenate([grid, marks, *neighbours]), 0.0, 1.0).astype(np.float32)
    got = warp_points(h, WARP_COS_SIN_TURN, np.stack([u, np.zeros_like(u)], axis=1))
    angle = 2.0 * np.pi * u.astype(np.float64)
    assert np.abs(got[:, 0] - np.cos(angle)).max() <= 2.0 * 2.0**-23
    assert np.abs(got[:, 1] - np.sin(angle)).max() <= 2.0 * 2.0**-23
    quarters = warp_points(
        h, WARP_COS_SIN_TURN, np.array([[q / 4, 0] for q in range(5)], np.float32)
    )
    assert np.array_equal(quarters, [[1, 0], [0, 1], [-1, 0], [0, -1], [1, 0]])


def test_atan2_poly_is_atan2(h):
    """atan2_poly(y, x) (the envmap's u of escaping rays) against float64 atan2 within 2.5
    float ulps of the result, on random points of every octant, the unit circle densely, the
    axes and diagonals (their signs included), and (0, 0) -> 0."""
    rng = np.random.default_rng(7)
    t = np.linspace(-np.pi, np.pi, 200_001)
    marks = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, 1), (1, -1), (-1, -1), (0, 0)]
    xy = np.concatenate(
        [rng.normal(size=(200_000, 2)) * rng.uniform(1e-3, 1e3, size=(200_000, 1)),
         np.stack([np.cos(t), np.sin(t)], axis=1), marks]
    ).astype(np.float32)  # fmt: skip
    got = warp_points(h, WARP_ATAN2_POLY, xy)[:, 0].astype(np.float64)
    want = np.arctan2(xy[:, 1].astype(np.float64), xy[:, 0].astype(np.float64))
    ulp = np.spacing(np.abs(want).astype(np.float32)).astype(np.float64)
    away = np.abs(want) > 1e-3  # near 0 the error is measured against the float ulp of 1e-3
    assert np.max(np.abs(got - want)[away] / ulp[away]) <= 2.5
    assert np.max(np.abs(got - want)[~away]) <= 2.5 * np.spacing(np.float32(1e-3))
    assert got[-1] == 0.0


# ---- BSDF sampling: bsdf_sample_batch against bsdf_pdf and the analytic pdfs ----

COLOR = np.array([0.8, 0.5, 0.2])


def material_table() -> tuple[np.ndarray, dict[tuple[str, float], int]]:
    """One record per (type, exponent) of the BSDF cases."""
    entries = [("diffuse", 0.0)] + [(t, n) for t in ("phong", "blinn-phong") for n in EXPONENTS]
    kinds = {"diffuse": layout.MAT_DIFFUSE, "phong": layout.MAT_PHONG}
    kinds["blinn-phong"] = layout.MAT_BLINN_PHONG
    table = np.zeros(len(entries), dtype=layout.MATERIAL)
    for i, (kind, n) in enumerate(entries):
        table[i]["type"] = kinds[kind]
        table[i]["color"] = COLOR
        table[i]["exponent"] = n
        table[i]["medium_inside"] = -1
    return table, {e: i for i, e in enumerate(entries)}


EXPONENTS = [1.0, 10.0, 100.0]
VIEW_ANGLES = [0.0, 40.0, 80.0]  # degrees from the normal
BSDF_CASES = [("diffuse", 0.0, a) for a in (0.0, 45.0, 89.0)] + [
    (kind, n, a) for kind in ("phong", "blinn-phong") for n in EXPONENTS for a in VIEW_ANGLES
]
BSDF_IDS = [f"{k}-n{n:g}-theta{a:g}" for k, n, a in BSDF_CASES]


def view_direction(theta_degrees: float) -> np.ndarray:
    theta, phi = math.radians(theta_degrees), math.radians(30.0)  # off-axis phi on purpose
    return np.array(
        [math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)]
    )


def analytic_pdf(kind: str, n: float, wo: np.ndarray, wi: np.ndarray) -> np.ndarray:
    """Solid-angle pdfs of darts' lobes (phong.cl's header comment), written independently."""
    above = (wi[:, 2] > 0) & (wo[2] > 0)
    if kind == "diffuse":
        return np.where(above, np.maximum(wi[:, 2], 0.0) / np.pi, 0.0)
    if kind == "phong":
        mirror = np.array([-wo[0], -wo[1], wo[2]])
        c = wi @ mirror
        lobe = (n + 1) / (2 * np.pi) * np.maximum(c, 0.0) ** n
        return np.where(above & (c > 0), lobe, 0.0)
    half = wi + wo
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    wo_h = half @ wo
    lobe = (n + 1) / (2 * np.pi) * np.maximum(half[:, 2], 0.0) ** n / (4 * np.maximum(wo_h, 1e-30))
    return np.where(above & (wo_h > 0) & (half[:, 2] > 0), lobe, 0.0)


@pytest.fixture(scope="module")
def bsdfs(h):
    table, index = material_table()
    return h, h.buffer(table), index


def bsdf_sample(bsdfs, kind, n, wo, u):
    h, table, index = bsdfs
    count = len(u)
    wo_all = np.tile(wo.astype(np.float32), (count, 1))
    wi, wib = h.output((count, 3))
    weight, wb = h.output((count, 3))
    pdf, pb = h.output(count)
    eval_pdf, epb = h.output(count)
    value, vb = h.output((count, 3))
    h.run(
        "bsdf_sample_batch",
        count,
        table,
        np.int32(index[(kind, n)]),
        np.int32(count),
        h.buffer(wo_all),
        h.buffer(u.astype(np.float32)),
        wib,
        wb,
        pb,
        epb,
        vb,
    )
    return tuple(
        h.read(a, b).astype(np.float64)
        for a, b in [(wi, wib), (weight, wb), (pdf, pb), (eval_pdf, epb), (value, vb)]
    )


def bsdf_eval(bsdfs, kind, n, wo, wi):
    h, table, index = bsdfs
    count = len(wi)
    wo_all = np.tile(wo.astype(np.float32), (count, 1))
    pdf, pb = h.output(count)
    value, vb = h.output((count, 3))
    h.run(
        "bsdf_eval_batch",
        count,
        table,
        np.int32(index[(kind, n)]),
        np.int32(count),
        h.buffer(wo_all),
        h.buffer(wi.astype(np.float32)),
        pb,
        vb,
    )
    return h.read(pdf, pb).astype(np.float64), h.read(value, vb).astype(np.float64)


@pytest.mark.parametrize("case", BSDF_CASES, ids=BSDF_IDS)
def test_bsdf_sampling_chi2(bsdfs, case):
    """Sampled directions follow bsdf_pdf (the pdf MIS uses); rejected samples (below the
    horizon) are counted against the lobe's mass below it."""
    kind, n, angle = case
    wo = view_direction(angle)
    u = uniforms(N, seed=100 + BSDF_CASES.index(case), dims=4)
    wi, _, pdf, _, _ = bsdf_sample(bsdfs, kind, n, wo, u)
    ok = pdf > 0
    if n >= 100 and angle == 0.0:
        edges = cos_edges_near_pole(20, 1.0 / (n + 1), hemisphere=True)
    else:
        edges = 20 if n < 100 else 40

    def device_pdf(dirs: np.ndarray) -> np.ndarray:
        return bsdf_eval(bsdfs, kind, n, wo, dirs)[0]

    result = assert_directions_follow_pdf(
        wi[ok],
        device_pdf,
        n_tests=len(BSDF_CASES),
        hemisphere=True,
        n_samples=N,
        cos_bins=edges,
        phi_bins=40 if n < 100 else 80,
        sub=10,  # the lobes have kinks (max(0, cos)) and cut-offs inside cells
        what=f"{kind} n={n:g} at {angle:g} deg",
    )
    assert result.total_probability <= 1.0 + 1e-4


@pytest.mark.parametrize("case", BSDF_CASES, ids=BSDF_IDS)
def test_bsdf_pdf_eval_and_weight(bsdfs, case):
    """bsdf_pdf equals the analytic pdf; a sample's pdf is bsdf_pdf at its direction; its
    weight is f cos / pdf from bsdf_eval; for these lobes f cos = color * pdf."""
    kind, n, angle = case
    wo = view_direction(angle).astype(np.float32).astype(np.float64)
    wi = random_directions(20_000, seed=3).astype(np.float32).astype(np.float64)
    pdf, value = bsdf_eval(bsdfs, kind, n, wo, wi)
    reference = analytic_pdf(kind, n, wo, wi)
    # float32: a cosine computed from float directions is off by a few ulps of 1 (2.4e-7),
    # and d pdf / d cos <= n * max pdf, plus pow's relative error
    max_pdf = (n + 1) / (2 * np.pi) if kind != "diffuse" else 1 / np.pi
    atol = (n + 1) * max_pdf * 2.4e-7 / (4 * 0.08 if kind == "blinn-phong" else 1.0)
    np.testing.assert_allclose(pdf, reference, rtol=1e-5, atol=atol)
    f_cos = reference if kind != "diffuse" else np.maximum(wi[:, 2], 0) / np.pi * (wo[2] > 0)
    np.testing.assert_allclose(value, COLOR * f_cos[:, None], rtol=1e-5, atol=atol)

    u = uniforms(20_000, seed=4, dims=4)
    wi_s, weight, pdf_s, eval_pdf, value_s = bsdf_sample(bsdfs, kind, n, wo, u)
    ok = pdf_s > 0
    assert ok.sum() > 5000  # the acceptance rate itself is tested by the chi-square
    assert np.all(weight[~ok] == 0)
    np.testing.assert_allclose(np.linalg.norm(wi_s[ok], axis=1), 1.0, atol=1e-5)
    assert np.all(wi_s[ok, 2] > 0)
    np.testing.assert_allclose(pdf_s[ok], eval_pdf[ok], rtol=1e-4)
    np.testing.assert_allclose(weight[ok], value_s[ok] / pdf_s[ok, None], rtol=1e-4)
    # the same through bsdf_eval_batch, the entry point the integrator's MIS side uses
    pdf_e, value_e = bsdf_eval(bsdfs, kind, n, wo, wi_s[ok])
    np.testing.assert_allclose(pdf_e, pdf_s[ok], rtol=1e-4)
    np.testing.assert_allclose(weight[ok], value_e / pdf_e[:, None], rtol=1e-4)
    np.testing.assert_allclose(weight[ok], np.broadcast_to(COLOR, weight[ok].shape), rtol=1e-6)


@pytest.mark.parametrize("kind", ["diffuse", "phong", "blinn-phong"])
def test_bsdf_sampling_from_below_fails(bsdfs, kind):
    """wo below the shading frame's horizon: no sample, zero pdf and zero value."""
    n = 0.0 if kind == "diffuse" else 10.0
    wo = np.array([0.3, 0.2, -0.9]) / np.linalg.norm([0.3, 0.2, -0.9])
    _, weight, pdf, _, _ = bsdf_sample(bsdfs, kind, n, wo, uniforms(1000, seed=5, dims=4))
    assert np.all(pdf == 0) and np.all(weight == 0)
    pdf_e, value = bsdf_eval(bsdfs, kind, n, wo, random_directions(1000, seed=6))
    assert np.all(pdf_e == 0) and np.all(value == 0)


# ---- the chi-square helper itself (tests/chi2.py) can fail ----


def test_chi2_helper_rejects_wrong_distributions():
    """numpy samples of known distributions pass against their own pdfs and fail against
    slightly different ones, so a pass above means something."""
    u = np.random.default_rng(12).random((N, 2))
    c = u[:, 0] ** (1 / 11)  # cosine power 10
    s = np.sqrt(1 - c * c)
    phi = 2 * np.pi * u[:, 1]
    dirs = np.stack([s * np.cos(phi), s * np.sin(phi), c], axis=1)
    edges = cos_edges_near_pole(20, 1 / 11, hemisphere=True)
    assert_directions_follow_pdf(dirs, power_pdf(10.0), hemisphere=True, cos_bins=edges)
    with pytest.raises(AssertionError, match="does not follow"):
        assert_directions_follow_pdf(dirs, power_pdf(10.5), hemisphere=True, cos_bins=edges)
    with pytest.raises(AssertionError, match="integrates to more than 1"):
        assert_directions_follow_pdf(dirs, lambda w: 1.01 * power_pdf(10.0)(w), hemisphere=True)
    # half the samples "rejected": passes only when they are accounted for
    kept = dirs[dirs[:, 0] > 0]
    half_pdf = lambda w: np.where(w[:, 0] > 0, power_pdf(10.0)(w), 0.0)  # noqa: E731
    assert_directions_follow_pdf(kept, half_pdf, hemisphere=True, n_samples=N, cos_bins=edges)
    with pytest.raises(AssertionError, match="does not follow"):
        assert_directions_follow_pdf(kept[: len(kept) // 2], half_pdf, hemisphere=True, n_samples=N)
    # triangle: the wrong (non-square-root) parameterization is caught
    wrong = np.stack([1 - u[:, 0], u[:, 1] * u[:, 0]], axis=1)
    with pytest.raises(AssertionError, match="does not follow"):
        assert_points_follow_pdf(wrong, lambda p: np.full(len(p), 2.0), "triangle")
