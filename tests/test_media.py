"""Participating media on PoCL: the device functions of kernels/media.cl through test kernels
(kernels/warp_tests.cl), and the volumetric path tracer (kernels/volpath.cl) by rendering
small scenes whose answers are known in closed form.

- Henyey-Greenstein: hg_sample's directions against the HG pdf written here in numpy
  (chi-square, Sidak-corrected, for g from -0.999 to 0.999 about an off-axis direction), the
  pdf's normalization, and hg_pdf against hg_sample's pdf and the numpy formula.
- Free flights (sample_medium): distances of real scattering events against
  sigma_s exp(-sigma_t t), with passes and absorptions as the rejected cell; the event split;
  null collisions leave the real events' distribution alone; the spectral-MIS weights of a
  chromatic medium give unbiased per-channel estimates.
- Transmittance: segment_transmittance against exp(-sigma_t d) (0, tiny, huge optical depths,
  channels 1e-6 .. 1e5 apart), ratio tracking's mean against exp(-sigma_real d), and
  shadow_transmittance through nested and tinted transparent spheres against chords in numpy.
- Renders with closed forms: furnaces (albedo-1 media behind transparent and glass
  boundaries, a diffuse sphere inside fog, grazing views), absorbing media in front of an
  emitter (sphere chords, nested spheres, touching boxes, a 1e-4 thin slab, scene scales 1e-3
  and 1e3), single scattering from a point light (the camera in world fog; the light inside a
  medium sphere) against scipy quadrature, and a light inside nested absorbing spheres.

Every bound comes from the estimator's own variance (renders: the per-pixel variance of the
mean) or a chi-square, Sidak-corrected over the cells, pixels or cases of a test; seeds are
fixed, so results repeat."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import harness
import numpy as np
import pytest
from chi2 import assert_directions_follow_pdf, assert_values_follow_pdf, cos_edges_near_pole
from scipy import integrate
from scipy.stats import norm

import pyrt
from pyrt.flatten import flatten
from pyrt.media import Medium, medium_records

ALPHA = 1e-3  # chance that one whole test fails although the code is right (normal bounds)
MEDIUM_PASS, MEDIUM_SCATTER, MEDIUM_ABSORB = 0, 1, 2
N = 200_000


def sidak_alpha_level(tests: int, alpha: float = ALPHA) -> float:
    """Per-test level such that ``tests`` independent tests all pass with 1 - alpha."""
    return -math.expm1(math.log1p(-alpha) / max(tests, 1))


def sidak_z(tests: int, alpha: float = ALPHA) -> float:
    """Two-sided normal quantile at the Sidak-corrected level of ``tests`` tests."""
    return float(norm.isf(sidak_alpha_level(tests, alpha) / 2.0))


def f32(x) -> np.ndarray:
    """What the device holds: the value rounded to float32, back in float64."""
    return np.asarray(x, dtype=np.float32).astype(np.float64)


# ---- the test harness: one program for all kernel-level tests ------------------------------

# Spheres for shadow rays: A (radius 1) around B (radius 0.5), both at the origin; a tinted
# transparent sphere C at (3, 0, 0); an opaque diffuse sphere at (0, 3, 0). The world medium
# ("fog") is the camera's, so the program is built with HAS_MEDIA and INTEGRATOR_VOLPATH.
SPHERES = {  # name: (centre, radius, material)
    "a": ((0.0, 0.0, 0.0), 1.0, "shell a"),
    "b": ((0.0, 0.0, 0.0), 0.5, "shell b"),
    "c": ((3.0, 0.0, 0.0), 0.5, "tinted"),
    "wall": ((0.0, 3.0, 0.0), 0.5, "wall"),
}
TINT = np.array([0.5, 0.8, 1.0])
HARNESS_SCENE = {
    "camera": {"resolution": [4, 4], "medium": "fog"},
    "media": [
        {"name": "a", "type": "homogeneous", "albedo": 0.5, "total": 1.0},
        {"name": "b", "type": "homogeneous", "albedo": 0.5, "total": 2.0},
        {"name": "c", "type": "homogeneous", "albedo": 0.5, "total": 3.0},
        {"name": "fog", "type": "homogeneous", "albedo": 0.5, "total": 0.1},
    ],
    "materials": [
        {"name": "shell a", "type": "transparent", "interior medium": "a"},
        {"name": "shell b", "type": "transparent", "interior medium": "b"},
        {"name": "tinted", "type": "transparent", "color": TINT.tolist(), "interior medium": "c"},
        {"name": "wall", "type": "diffuse", "color": 0.5},
    ],
    "surfaces": [
        {"type": "sphere", "radius": r, "material": m, "transform": {"translate": list(c)}}
        for c, r, m in SPHERES.values()
    ],
}
MEDIUM_INDEX = {"a": 0, "b": 1, "c": 2, "fog": 3}
MATERIAL_INDEX = {"shell a": 0, "shell b": 1, "tinted": 2, "wall": 3}


@pytest.fixture(scope="module")
def h() -> harness.Harness:
    return harness.harness(harness.scene_from_dict(HARNESS_SCENE))


def homogeneous(total, albedo=0.5, real=1.0, g=0.0) -> Medium:
    """A medium as pyrt/media.py parses "homogeneous" (albedo, total, real fraction)."""
    total, albedo = np.broadcast_to(total, 3).astype(float), np.broadcast_to(albedo, 3)
    sigma_real = total * real
    return Medium("m", sigma_real * (1 - albedo), sigma_real * albedo, total - sigma_real, g)


def device_coefficients(m: Medium) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sigma_s, sigma_a, sigma_maj) as the device record holds them (float32)."""
    r = medium_records([m])[0]
    return f32(r["sigma_s"]), f32(r["sigma_a"]), f32(r["sigma_maj"])


# ---- Henyey-Greenstein ----------------------------------------------------------------------

HG_DIR = f32(np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8]))
HG_UNIT = HG_DIR / np.linalg.norm(HG_DIR)  # the float32 dir is unit only to ~1e-8
HG_G = [-0.999, -0.5, 0.0, 0.5, 0.999]


def hg_numpy(g: float, cos_theta: np.ndarray) -> np.ndarray:
    """(1 - g^2) / (4 pi (1 + g^2 - 2 g cos theta)^(3/2)), in float64."""
    return (1 - g * g) / (4 * np.pi * (1 + g * g - 2 * g * cos_theta) ** 1.5)


def hg_numpy_omc(g: float, omc: np.ndarray) -> np.ndarray:
    """The same in 1 - cos theta, without cancellation for |g| near 1."""
    return (1 - g * g) / (4 * np.pi * ((1 - g) ** 2 + 2 * g * omc) ** 1.5)


def rotation_to_z(axis: np.ndarray) -> np.ndarray:
    """An orthonormal matrix (float64) that takes the unit vector axis to +z."""
    a = axis / np.linalg.norm(axis)
    t = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    t /= np.linalg.norm(t)
    return np.stack([t, np.cross(a, t), a])


def hg_sample(h, g: float, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = len(u)
    out, ob = h.output((n, 3))
    pdf, pb = h.output(n)
    h.run(
        "hg_sample_batch",
        n,
        np.float32(g),
        h.buffer(HG_DIR.astype(np.float32)),
        np.int32(n),
        h.buffer(u.astype(np.float32)),
        ob,
        pb,
    )
    return h.read(out, ob).astype(np.float64), h.read(pdf, pb).astype(np.float64)


def hg_pdf(h, g: float, wi: np.ndarray) -> np.ndarray:
    n = len(wi)
    out, ob = h.output(n)
    h.run(
        "hg_pdf_batch",
        n,
        np.float32(g),
        h.buffer(HG_DIR.astype(np.float32)),
        np.int32(n),
        h.buffer(wi.astype(np.float32)),
        ob,
    )
    return h.read(out, ob).astype(np.float64)


def uniforms(n: int, seed: int, dims: int = 2) -> np.ndarray:
    return np.random.default_rng(seed).random((n, dims), dtype=np.float32)


@pytest.mark.parametrize("g", HG_G)
def test_hg_sample_chi2(h, g):
    """Directions from hg_sample about an off-axis direction, seen in a frame whose +z is the
    lobe's axis (dir for g >= 0, -dir for g < 0), against the numpy HG pdf of the angle to
    dir. The lobes of |g| = 0.999 (1 - cos theta ~ 5e-7 wide) get cos bins that shrink
    geometrically towards the pole (chi2.cos_edges_near_pole)."""
    g32 = float(np.float32(g))
    dirs, _ = hg_sample(h, g, uniforms(N, seed=31 + HG_G.index(g)))
    assert np.all(np.isfinite(dirs))
    axis = HG_DIR if g >= 0 else -HG_DIR
    rot = rotation_to_z(axis)
    unit = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    local = unit @ rot.T

    def pdf(w_local: np.ndarray) -> np.ndarray:
        # 1 - cos of the angle to the lobe axis (+z here) as |w - z|^2 / 2; the angle to dir
        # is that to the axis for g >= 0, its supplement for g < 0 (where g cos is the same)
        omc_axis = 0.5 * (w_local[:, 0] ** 2 + w_local[:, 1] ** 2 + (w_local[:, 2] - 1) ** 2)
        return hg_numpy_omc(abs(g32), omc_axis)

    lobe = (1 - abs(g32)) ** 2 / (2 * max(abs(g32), 1e-3))
    peaked = abs(g) > 0.9
    result = assert_directions_follow_pdf(
        local,
        pdf,
        n_tests=len(HG_G),
        cos_bins=cos_edges_near_pole(40, lobe) if peaked else 20,
        phi_bins=20 if peaked else 40,
        sub=8,
        what=f"hg_sample g={g}",
    )
    assert abs(result.total_probability - 1.0) < 1e-4
    # the mean cosine of HG is g (its first Legendre moment), std sqrt((1 - g^2) / 3) / sqrt(N)
    mean_cos = float(np.mean(unit @ HG_UNIT))
    assert abs(mean_cos - g32) <= sidak_z(len(HG_G)) * math.sqrt((1 - g32 * g32) / 3 / N) + 1e-6


def test_hg_sample_chi2_detects_a_wrong_lobe(h):
    """The chi-square above has power: g = 0.999 samples fail against g = 0.998 and against
    the lobe about -dir, and g = 0.5 samples against g = 0.48."""
    for g, wrong in [(0.999, 0.998), (0.5, 0.48)]:
        dirs, _ = hg_sample(h, g, uniforms(N, seed=41))
        local = dirs / np.linalg.norm(dirs, axis=1, keepdims=True) @ rotation_to_z(HG_DIR).T
        lobe = (1 - g) ** 2 / (2 * g)

        def pdf(w, a=wrong):
            return hg_numpy_omc(a, 0.5 * (w[:, 0] ** 2 + w[:, 1] ** 2 + (w[:, 2] - 1) ** 2))

        edges = cos_edges_near_pole(40, lobe) if g > 0.9 else 20
        with pytest.raises(AssertionError, match="does not follow"):
            assert_directions_follow_pdf(local, pdf, cos_bins=edges, phi_bins=20, sub=8)
    # samples of g = 0.999 rotated into the frame of -dir: every sample is where the pdf of
    # that frame's lobe is tiny (it fails on the grid's counts)
    dirs, _ = hg_sample(h, 0.999, uniforms(20_000, seed=42))
    flipped = dirs @ rotation_to_z(-HG_DIR).T
    with pytest.raises(AssertionError, match="does not follow"):
        assert_directions_follow_pdf(
            flipped,
            lambda w: hg_numpy_omc(0.999, 0.5 * (w[:, 0] ** 2 + w[:, 1] ** 2 + (w[:, 2] - 1) ** 2)),
            cos_bins=cos_edges_near_pole(40, 5e-7),
            phi_bins=20,
            sub=8,
        )


def omc_quadrature(g: float, panels: int = 400, order: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights in 1 - cos theta on [0, 2]: Gauss-Legendre on panels whose widths
    grow geometrically from far below the lobe's width, so a lobe of g = 0.999 is resolved."""
    lobe = max((1 - abs(g)) ** 2, 1e-12)
    edges = np.concatenate([[0.0], np.geomspace(lobe * 1e-4, 2.0, panels)])
    x, w = np.polynomial.legendre.leggauss(order)
    a, b = edges[:-1, None], edges[1:, None]
    return (a + 0.5 * (b - a) * (x + 1)).ravel(), (0.5 * (b - a) * w).ravel()


@pytest.mark.parametrize("g", HG_G)
def test_hg_normalization(h, g):
    """The numpy HG pdf integrates to 1 over the sphere (scipy quad in log(1 - cos theta));
    so does the kernel's hg_pdf, evaluated on directions about dir (float32) and integrated
    with a quadrature that resolves the lobe: within 1e-4, the float32 rounding of the
    directions (a few 1e-8 rad, at most 1.5 sqrt(g) / (1 - g) x that relative in the pdf,
    3.6e-5 at g = 0.999) and of the pdf itself, against the same quadrature in float64."""
    g32 = float(np.float32(g))
    a = abs(g32)  # p(g, cos) = p(-g, -cos): a lobe of g < 0 is that of |g| about -dir

    def in_log(s: float) -> float:  # 2 pi p(omc) d(omc), omc = e^s, about the lobe's axis
        omc = math.exp(s)
        return 2 * math.pi * float(hg_numpy_omc(a, np.array(omc))) * omc

    lo = math.log(1e-16)
    total, error = integrate.quad(in_log, lo, math.log(2.0), limit=400, epsabs=1e-12)
    total += 2 * math.pi * float(hg_numpy_omc(a, np.array(0.0))) * 1e-16  # [0, 1e-16]
    assert abs(total - 1.0) < 1e-7, (total, error)
    # the textbook form in cos theta agrees where quad resolves it without help
    if a <= 0.5:
        plain, _ = integrate.quad(lambda c: 2 * math.pi * float(hg_numpy(g32, np.array(c))), -1, 1)
        assert abs(plain - 1.0) < 1e-9

    omc, w_omc = omc_quadrature(g32)
    phi = (np.arange(16) + 0.5) / 16 * 2 * np.pi
    cos_t, sin_t = 1 - omc, np.sqrt(np.maximum(omc * (2 - omc), 0.0))
    local = np.stack(
        [
            (sin_t[:, None] * np.cos(phi)[None, :]).ravel(),
            (sin_t[:, None] * np.sin(phi)[None, :]).ravel(),
            np.repeat(cos_t, len(phi)),
        ],
        axis=1,
    )
    axis = HG_DIR if g >= 0 else -HG_DIR
    world = f32(local @ rotation_to_z(axis))  # about the lobe's axis, as the kernel sees them
    weights = np.repeat(w_omc, len(phi)) * (2 * np.pi / len(phi))
    kernel_total = float(np.sum(hg_pdf(h, g, world) * weights))
    reference = float(np.sum(hg_numpy_omc(a, np.repeat(omc, len(phi))) * weights))
    assert abs(reference - 1.0) < 1e-6, reference
    assert abs(kernel_total - 1.0) < 1e-4, f"g={g}: integral of hg_pdf = {kernel_total:.7f}"


def hg_rtol(g: float) -> float:
    """Relative tolerance between two float32 evaluations of the HG pdf at nearly the same
    direction: a few ulps of the pdf's arithmetic (4e-6), plus the pdf's sensitivity to the
    direction's rounding (2 ulp = 2.4e-7 rad): |d ln p / d theta| <= 1.5 sqrt(g) / (1 - g)."""
    a = abs(g)
    return 4e-6 + 1.5 * math.sqrt(a) / (1 - a) * 2.4e-7


@pytest.mark.parametrize("g", HG_G)
def test_hg_pdf_matches_sample_pdf_and_formula(h, g):
    """hg_sample's pdf equals hg_pdf at the sampled direction and the numpy formula there;
    hg_pdf equals the numpy formula on random directions; sampled directions are unit."""
    g32 = float(np.float32(g))
    dirs, pdf = hg_sample(h, g, uniforms(50_000, seed=51))
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0, atol=1e-6)
    assert np.all(pdf > 0) and np.all(np.isfinite(pdf))
    rtol = hg_rtol(g)
    np.testing.assert_allclose(hg_pdf(h, g, dirs), pdf, rtol=rtol, err_msg=f"g={g}")
    unit = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    # 1 - cos to dir, without cancellation: |u - dir|^2 / 2 of unit vectors (in float64, so
    # that 1 - cos near 2, the peak of g < 0, is not off by the float32 dir's 1e-8 in length)
    omc = 0.5 * np.sum((unit - HG_UNIT) ** 2, axis=1)
    np.testing.assert_allclose(hg_numpy_omc(g32, omc), pdf, rtol=rtol, err_msg=f"g={g}")
    rand = np.random.default_rng(52).normal(size=(50_000, 3))
    rand = f32(rand / np.linalg.norm(rand, axis=1, keepdims=True))
    rand /= np.linalg.norm(rand, axis=1, keepdims=True)
    omc = 0.5 * np.sum((rand - HG_UNIT) ** 2, axis=1)
    np.testing.assert_allclose(hg_pdf(h, g, rand), hg_numpy_omc(g32, omc), rtol=rtol)
    # and the textbook form where it has no cancellation (|g| <= 0.5)
    if abs(g) <= 0.5:
        np.testing.assert_allclose(hg_pdf(h, g, rand), hg_numpy(g32, rand @ HG_UNIT), rtol=1e-5)


# ---- free flights ---------------------------------------------------------------------------


def flights(h, m: Medium, t_max: float, hero: int, seed: int, n: int = N):
    """n free flights of sample_medium: (event, t, beta, r_u, r_l)."""
    records = h.buffer(medium_records([m]))
    event, eb = h.output(n, np.int32)
    t, tb = h.output(n)
    beta, bb = h.output((n, 3))
    r_u, ub = h.output((n, 3))
    r_l, lb = h.output((n, 3))
    h.run(
        "medium_flights",
        n,
        records,
        np.int32(0),
        np.float32(t_max),
        np.int32(hero),
        np.uint32(seed),
        np.int32(n),
        eb,
        tb,
        bb,
        ub,
        lb,
    )
    return (
        h.read(event, eb),
        h.read(t, tb).astype(np.float64),
        h.read(beta, bb).astype(np.float64),
        h.read(r_u, ub).astype(np.float64),
        h.read(r_l, lb).astype(np.float64),
    )


FLIGHT_CASES = [(s, real) for s in (0.5, 3.0, 1e5) for real in (1.0, 0.5)]
FLIGHT_ALBEDO = 0.7
FLIGHT_DEPTH = 1.5  # real optical depth of t_max: e^-1.5 = 22% of the flights pass


@pytest.mark.parametrize(
    "sigma, real", FLIGHT_CASES, ids=[f"s{s:g}-real{r:g}" for s, r in FLIGHT_CASES]
)
def test_free_flight_distances(h, sigma, real):
    """Grey medium, total sigma, real fraction `real`: the distances of real scattering events
    follow sigma_s exp(-sigma_real t) on [0, t_max) (chi-square; passes and absorptions are
    the rejected cell, expected N (1 - albedo (1 - e^{-sigma_real t_max}))); passes are
    binomial with e^{-sigma_real t_max}, absorptions among real events with 1 - albedo; a
    grey medium's weights stay exactly 1. Null collisions (real < 1) must not change any of
    it."""
    m = homogeneous(sigma, FLIGHT_ALBEDO, real)
    sigma_s, sigma_a, _ = device_coefficients(m)
    s_real = sigma_s[0] + sigma_a[0]
    t_max = float(np.float32(FLIGHT_DEPTH / (sigma * real)))
    event, t, beta, r_u, _ = flights(
        h, m, t_max, hero=0, seed=61 + FLIGHT_CASES.index((sigma, real))
    )
    assert set(np.unique(event)) <= {MEDIUM_PASS, MEDIUM_SCATTER, MEDIUM_ABSORB}
    scatter = event == MEDIUM_SCATTER
    ts = t[scatter]
    assert np.all((ts >= 0) & (ts < t_max)), (ts.min(), ts.max())
    n_tests = len(FLIGHT_CASES)
    assert_values_follow_pdf(
        ts,
        lambda x: sigma_s[0] * np.exp(-s_real * x),
        0.0,
        t_max,
        n_tests=n_tests,
        n_samples=N,
        bins=40,
        what=f"scatter distances (sigma {sigma:g}, real fraction {real:g})",
    )
    z = sidak_z(2 * n_tests)
    p_pass = math.exp(-s_real * t_max)
    n_pass = int(np.sum(event == MEDIUM_PASS))
    assert abs(n_pass - N * p_pass) <= z * math.sqrt(N * p_pass * (1 - p_pass)), (
        n_pass,
        N * p_pass,
    )
    real_events = N - n_pass
    n_absorb = int(np.sum(event == MEDIUM_ABSORB))
    q = sigma_a[0] / s_real
    assert abs(n_absorb - real_events * q) <= z * math.sqrt(real_events * q * (1 - q))
    assert np.all(beta[event != MEDIUM_ABSORB] == 1.0) and np.all(
        r_u[event != MEDIUM_ABSORB] == 1.0
    )


def test_free_flight_distances_detect_a_wrong_rate(h):
    """The chi-square of the distances has power: sigma = 3 against 3.15 (5%) fails."""
    m = homogeneous(3.0, FLIGHT_ALBEDO)
    t_max = FLIGHT_DEPTH / 3.0
    event, t, *_ = flights(h, m, t_max, hero=0, seed=62)
    with pytest.raises(AssertionError, match="does not follow"):
        assert_values_follow_pdf(
            t[event == MEDIUM_SCATTER],
            lambda x: 0.7 * 3.15 * np.exp(-3.15 * x),
            0.0,
            t_max,
            n_samples=N,
            bins=40,
        )


CHROMATIC_FLIGHTS = [
    ("real 1", np.array([0.5, 2.0, 8.0]), np.array([0.9, 0.5, 0.2]), 1.0),
    ("real 0.6", np.array([0.5, 2.0, 8.0]), np.array([0.9, 0.5, 0.2]), 0.6),
    ("channels 1e-6..1e5", np.array([1e-6, 1.0, 1e5]), np.array([0.8, 0.8, 0.8]), 1.0),
]


@pytest.mark.parametrize("case", CHROMATIC_FLIGHTS, ids=[c[0] for c in CHROMATIC_FLIGHTS])
def test_free_flight_spectral_mis_is_unbiased(h, case):
    """A chromatic medium: each hero channel samples distances at its own majorant; the
    one-sample MIS estimate over the three heroes, beta / mean(r_u), has the expectation
    sigma_s,c exp(-sigma_t,c t) dt per channel c for scattering in each distance bin and
    exp(-sigma_t,c t_max) for passing (balance heuristic over the channels, kernels/media.cl).
    Checked per bin and channel within a Sidak-corrected normal bound from the sample
    variance; and each hero's scatter distances follow its own pdf (chi-square)."""
    name, total, albedo, real = case
    m = homogeneous(total, albedo, real)
    sigma_s, sigma_a, maj = device_coefficients(m)
    sigma_t = sigma_s + sigma_a
    t_max = 1.0
    bins = np.linspace(0.0, t_max, 21)
    n = N // 2
    sums = np.zeros((len(bins), 3))  # 20 bins of scattering, then the pass
    sq = np.zeros((len(bins), 3))
    for hero in range(3):
        event, t, beta, r_u, _ = flights(h, m, t_max, hero, seed=71 + hero, n=n)
        assert np.all(np.isfinite(beta[event != MEDIUM_ABSORB]))
        w = beta / np.mean(r_u, axis=1, keepdims=True)
        scatter = event == MEDIUM_SCATTER
        cell = np.where(scatter, np.clip(np.searchsorted(bins, t, side="right") - 1, 0, 19), -1)
        cell = np.where(event == MEDIUM_PASS, len(bins) - 1, cell)
        for k in range(len(bins)):
            x = np.where((cell == k)[:, None], w, 0.0)
            mean = x.mean(axis=0)
            sums[k] += mean / 3
            sq[k] += x.var(axis=0, ddof=1) / n / 9
        # the hero's own distances: sigma_s,h exp(-sigma_t,h t), on [0, 10 / sigma_t,h) at most
        # (where 1 - e^-10 of the events are; those beyond join the rejected cell)
        if maj[hero] * t_max > 1e-3:
            hi = min(t_max, 10 / sigma_t[hero])
            assert_values_follow_pdf(
                t[scatter & (t < hi)],
                lambda x, hh=hero: sigma_s[hh] * np.exp(-sigma_t[hh] * x),
                0.0,
                hi,
                n_tests=9,
                n_samples=n,
                bins=20,
                what=f"{name}: hero {hero} scatter distances",
            )
        # the weights of scattering are exp(-(maj - maj_h) t) sigma_s / sigma_s,h exactly,
        # where no null collision came before
        if real == 1.0:
            expect = np.exp(-(maj - maj[hero]) * t[scatter, None]) * sigma_s / sigma_s[hero]
            np.testing.assert_allclose(beta[scatter], expect, rtol=1e-5, atol=1e-30)
            np.testing.assert_allclose(r_u[scatter], expect, rtol=1e-5, atol=1e-30)
    expected = np.zeros((len(bins), 3))
    for k in range(len(bins) - 1):
        a, b = bins[k], bins[k + 1]
        expected[k] = sigma_s / sigma_t * (np.exp(-sigma_t * a) - np.exp(-sigma_t * b))
    expected[-1] = np.exp(-sigma_t * t_max)
    sigma = np.sqrt(sq)
    z = sidak_z(expected.size * len(CHROMATIC_FLIGHTS))
    # below float32's resolution of a channel's total (1e-7 of it) nothing is tested: such
    # cells (sigma 1e-6: 4e-8 per bin; sigma 1e5 beyond its first bin: 0) are estimated only
    # by rare flights
    floor = 1e-7 * expected.sum(axis=0)
    excess = np.abs(sums - expected) - z * sigma - 1e-6 * expected - floor
    worst = np.unravel_index(np.argmax(excess), excess.shape)
    assert excess.max() <= 0, (
        f"{name}: cell {worst[0]} channel {worst[1]}: {sums[worst]:.6g} vs {expected[worst]:.6g} "
        f"(sigma {sigma[worst]:.3g}, bound {z:.2f} sigma)"
    )


# ---- transmittance --------------------------------------------------------------------------


def segments(h, m: Medium, d: np.ndarray, hero: int = 0, seed: int = 1):
    records = h.buffer(medium_records([m]))
    n = len(d)
    tr, tb = h.output((n, 3))
    r_u, ub = h.output((n, 3))
    r_l, lb = h.output((n, 3))
    h.run(
        "medium_segments",
        n,
        records,
        np.int32(0),
        np.int32(hero),
        np.uint32(seed),
        np.int32(n),
        h.buffer(np.asarray(d, np.float32)),
        tb,
        ub,
        lb,
    )
    return (h.read(tr, tb).astype(np.float64), h.read(r_u, ub).astype(np.float64),
            h.read(r_l, lb).astype(np.float64))  # fmt: skip


def test_segment_transmittance_analytic(h):
    """Without a null part, T = exp(-sigma_t d) per channel: 1 exactly at d = 0; optical depth
    80 (1.8e-35, a normal float32) to a relative 2e-5 (80 x the float rounding of sigma d,
    6e-8, plus exp's few ulps); depths beyond float32 (100, 1e5, d = inf) give 0 or a
    denormal, never NaN or Inf; channels 1e-6, 1, 1e5 per unit at d = 1e-4 and 1."""
    cases = [
        (np.array([1e-6, 1.0, 1e5]), np.array([0.0, 1e-4, 1.0, 1e-7, 3e-5])),
        (np.array([80.0, 8.0, 0.8]), np.array([0.0, 1.0, 10.0, 100.0])),
        (np.array([2.0, 0.0, 1e5]), np.array([0.0, 0.5, np.inf, 1e-5])),
        (np.array([1e5, 1e5, 1e5]), np.array([8e-4, 1e-3, 1.0, np.inf])),
    ]
    for albedo in (0.0, 0.6):  # absorbing only, and scattering (analytic for shadow rays too)
        for total, d in cases:
            m = homogeneous(total, albedo)
            _, _, maj = device_coefficients(m)
            tr, r_u, r_l = segments(h, m, d)
            with np.errstate(invalid="ignore"):  # 0 * inf: no medium in that channel
                depth = np.where(maj[None, :] > 0, maj[None, :] * f32(d)[:, None], 0.0)
            expected = np.exp(-depth)
            assert np.all(np.isfinite(tr)) and np.all(tr >= 0) and np.all(tr <= 1)
            assert np.all(tr[f32(d) == 0] == 1.0)
            normal = expected > 1.2e-38  # float32's normal range (PoCL may flush denormals)
            np.testing.assert_allclose(tr[normal], expected[normal], rtol=2e-5)
            assert np.all(tr[~normal] <= 1.2e-38)
            np.testing.assert_array_equal(r_l, 1.0)  # the light strategy passes with 1
            # a path passes with probability T (scattering media), or always (absorbing only)
            np.testing.assert_allclose(r_u, tr if albedo > 0 else 1.0, rtol=1e-6)


RATIO_CASES = [  # name, total, albedo, real fraction, d
    ("grey d=1", 2.0, 0.5, 0.5, 1.0),
    ("grey deep", 5.0, 0.5, 0.5, 2.0),  # real optical depth 5: Russian roulette is active
    ("chromatic", np.array([0.5, 2.0, 8.0]), 0.3, 0.5, 1.0),
    ("chromatic zero channel", np.array([0.0, 1.0, 4.0]), 0.3, 0.5, 3.0),
    ("1e5 per unit", 1e5, 0.9, 0.25, 1e-4),
    ("mostly null", 3.0, 0.5, 0.02, 5.0),
]


def mean_and_sigma(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return x.mean(axis=0), x.std(axis=0, ddof=1) / math.sqrt(len(x))


@pytest.mark.parametrize("case", RATIO_CASES, ids=[c[0] for c in RATIO_CASES])
def test_ratio_tracking_mean(h, case):
    """With a null part, segment_transmittance is ratio tracking (with Russian roulette once
    the estimate is small). A grey medium (one hero): the mean of tr over many seeds is
    exp(-sigma_real d). A chromatic one: with each hero h, tr_h is ratio tracking at its own
    majorant (mean T_h), and the spectral-MIS estimate over the three heroes, tr_c /
    mean(r_l) (the light strategy's balance heuristic, as next_event divides), has the mean
    T_c in every channel. (tr_c alone is unbiased too but heavy-tailed where the hero's
    majorant is smaller than channel c's, and degenerate where it is larger and d is large.)
    Sidak-corrected normal bounds from the sample variance."""
    name, total, albedo, real, d = case
    m = homogeneous(total, albedo, real)
    sigma_s, sigma_a, _ = device_coefficients(m)
    expected = np.exp(-(sigma_s + sigma_a) * float(np.float32(d)))
    chromatic = np.ptp(np.broadcast_to(total, 3)) > 0
    seed = 81 + 3 * RATIO_CASES.index(case)
    z = sidak_z(6 * len(RATIO_CASES))
    if not chromatic:
        tr, r_u, r_l = segments(h, m, np.full(N, d), hero=0, seed=seed)
        assert np.all(np.isfinite(tr)) and np.all(tr >= 0)
        mean, sigma = mean_and_sigma(tr)
    else:
        n = N // 3
        parts, own = [], []
        for hero in range(3):
            tr, r_u, r_l = segments(h, m, np.full(n, d), hero=hero, seed=seed + hero)
            assert np.all(np.isfinite(tr)) and np.all(tr >= 0) and np.all(np.isfinite(r_l))
            parts.append(tr / np.mean(r_l, axis=1, keepdims=True))
            own.append(mean_and_sigma(tr[:, hero]))
        for hero, (mean_h, sigma_h) in enumerate(own):
            assert abs(mean_h - expected[hero]) <= z * sigma_h + 1e-6 * expected[hero], (
                f"{name}, hero {hero}: mean of its own channel {mean_h:.6g} vs "
                f"{expected[hero]:.6g} (sigma {sigma_h:.3g})"
            )
        means = [mean_and_sigma(p) for p in parts]  # one stratum per hero, equal sizes
        mean = sum(mu for mu, _ in means) / 3
        sigma = np.sqrt(sum(s**2 for _, s in means)) / 3
    assert np.all(np.abs(mean - expected) <= z * sigma + 1e-6 * expected), (
        f"{name}: mean {mean} vs exp(-sigma_real d) {expected} (sigma {sigma})"
    )
    # the bound means something: the mean is known to 3% or better
    assert np.all(sigma < 0.03 * expected), (sigma, expected)
    zero, *_ = segments(h, m, np.zeros(8), hero=0)
    assert np.all(zero == 1.0)  # d = 0 is exactly 1 under ratio tracking too


def sphere_interval(o, d, centre, radius):
    """(t0, t1) of the unit-direction rays o + t d inside a sphere (nan where they miss)."""
    oc = o - np.asarray(centre)
    b = np.sum(oc * d, axis=1)
    c = np.sum(oc * oc, axis=1) - radius * radius
    disc = b * b - c
    root = np.sqrt(np.where(disc > 0, disc, np.nan))
    return -b - root, -b + root


def inside_length(t0, t1, dist):
    """Length of [t0, t1] within [0, dist] (0 where the ray misses)."""
    length = np.minimum(t1, dist) - np.maximum(t0, 0.0)
    return np.where(np.isfinite(length) & (length > 0), length, 0.0)


def crossings(t0, t1, dist):
    """How many of the interval's ends lie in (0, dist)."""
    return sum(np.where(np.isfinite(t) & (t > 0) & (t < dist), 1, 0) for t in (t0, t1))


def shadow_rays(h, origins, dirs, dist, inside, world, media_buf=None, hero=0, seed=1):
    n = len(origins)
    tr, tb = h.output((n, 3))
    r_u, ub = h.output((n, 3))
    r_l, lb = h.output((n, 3))
    args = list(h.scene_args)
    if media_buf is not None:
        args[9] = media_buf  # SCENE_ARGS: media follow the alias tables
    h.run(
        "shadow_rays",
        n,
        *args,
        np.int32(world),
        np.int32(hero),
        np.uint32(seed),
        np.int32(n),
        h.buffer(origins.astype(np.float32)),
        h.buffer(dirs.astype(np.float32)),
        h.buffer(dist.astype(np.float32)),
        h.buffer(inside.astype(np.int32)),
        tb,
        ub,
        lb,
    )
    return tuple(h.read(a, b).astype(np.float64) for a, b in [(tr, tb), (r_u, ub), (r_l, lb)])


def random_shadow_rays(n: int, seed: int):
    """Rays from random points (outside, inside A, inside B) towards random points near the
    spheres, over random lengths (some ending inside a sphere): origins, dirs, dist, and the
    materials entered at the start (2 per ray, -1 for none). Rays within 1e-3 of grazing a
    sphere are dropped (the renders test grazing)."""
    rng = np.random.default_rng(seed)
    kind = rng.integers(0, 3, n)  # 0 outside, 1 inside A only, 2 inside B
    radius = np.select(
        [kind == 0, kind == 1],
        [rng.uniform(1.1, 2.5, n), rng.uniform(0.55, 0.95, n)],
        rng.uniform(0.0, 0.45, n),
    )
    o = rng.normal(size=(n, 3))
    o = o / np.linalg.norm(o, axis=1, keepdims=True) * radius[:, None]
    # towards A and B, C (30%) or the wall (15%)
    centres = np.array([[0.0, 0, 0], [3.0, 0, 0], [0.0, 3, 0]])
    target = rng.normal(size=(n, 3)) * 1.2
    target += centres[rng.choice(3, n, p=[0.55, 0.3, 0.15])]
    d = target - o
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o, d = f32(o), f32(d)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    dist = f32(rng.uniform(0.3, 6.0, n))
    dist[rng.random(n) < 0.1] = np.inf
    inside = np.full((n, 2), -1)
    inside[kind >= 1, 0] = MATERIAL_INDEX["shell a"]
    inside[kind == 2, 1] = MATERIAL_INDEX["shell b"]
    keep = np.ones(n, bool)
    for centre, r, _ in SPHERES.values():
        oc = o - np.asarray(centre)
        b = np.sum(oc * d, axis=1)
        impact = np.sqrt(np.maximum(np.sum(oc * oc, axis=1) - b * b, 0.0))
        keep &= np.abs(impact - r) > 1e-3 * r
        keep &= np.abs(np.linalg.norm(oc, axis=1) - r) > 1e-3  # not on a sphere
    return o[keep], d[keep], dist[keep], inside[keep]


def expected_shadow(o, d, dist, sigma: dict[str, np.ndarray], world: str | None):
    """Transmittance through the harness scene in float64: media A minus B, B, C (tinted at
    each crossing), the world medium outside A and C, 0 where the wall blocks; the tint; and a
    bound on the optical depth's error in float32 per ray: each boundary crossing moves the
    boundary by the spawn offset (2e-6 |p|, kernels/common.h offset_origin) and the float32
    root of the sphere's quadratic (~1.2e-7 |o - c|^2 / (2 r)), both over the cosine of
    incidence, times the largest sigma on either side (3x for safety)."""
    lengths, tint_count = {}, 0
    blocked = np.zeros(len(o), bool)
    slack = np.full(len(o), 1e-5)
    sigma_max = max(float(np.max(v)) for v in sigma.values())
    for name, (centre, r, _) in SPHERES.items():
        t0, t1 = sphere_interval(o, d, centre, r)
        if name == "wall":
            blocked = np.isfinite(t0) & (t0 > 0) & (t0 < dist)
            continue
        lengths[name] = inside_length(t0, t1, dist)
        if name == "c":
            tint_count = crossings(t0, t1, dist)
        oc2 = np.sum((o - np.asarray(centre)) ** 2, axis=1)
        for t in (t0, t1):
            crossed = np.isfinite(t) & (t > 0) & (t < dist)
            tc = np.where(crossed, t, 0.0)
            p = o + tc[:, None] * d
            cos = np.abs(np.sum((p - np.asarray(centre)) * d, axis=1)) / r
            move = 3 * (2e-6 * np.abs(p).max(axis=1) + 1.2e-7 * oc2 / (2 * r))
            slack += np.where(crossed, sigma_max * move / np.maximum(cos, 1e-6), 0.0)
    depth = sigma["a"] * (lengths["a"] - lengths["b"])[:, None]
    depth += sigma["b"] * lengths["b"][:, None] + sigma["c"] * lengths["c"][:, None]
    if world is not None:
        outside = np.where(np.isinf(dist), np.inf, dist - lengths["a"] - lengths["c"])
        with np.errstate(invalid="ignore"):
            fog = np.where(sigma[world] > 0, sigma[world] * outside[:, None], 0.0)
        depth = depth + fog
    tint = TINT[None, :] ** tint_count[:, None]
    return np.where(blocked[:, None], 0.0, np.exp(-depth) * tint), slack, tint


SHADOW_SIGMA = {
    "a": np.array([0.5, 1.0, 2.0]),
    "b": np.array([3.0, 0.2, 1.0]),
    "c": np.array([1.0, 1.0, 1.0]),
    "fog": np.array([0.1, 0.05, 0.0]),
}


@pytest.mark.parametrize("world", [None, "fog"], ids=["vacuum", "world fog"])
def test_shadow_transmittance_through_spheres(h, world):
    """shadow_transmittance from outside, inside A and inside B (the stack entered as a path
    would), through nested spheres, a tinted boundary and the world medium (to finite points
    and to infinity), against chords in float64: the optical depth within the float32 bound
    of expected_shadow (a few 1e-5 for most rays, more near grazing); 0 where the opaque
    sphere blocks; without a null part r_l stays 1 and r_u is the untinted transmittance (a
    path would pass these scattering media with probability T)."""
    o, d, dist, inside = random_shadow_rays(4000, seed=91)
    media = [homogeneous(SHADOW_SIGMA[k], 0.4) for k in ("a", "b", "c", "fog")]
    buf = h.buffer(medium_records(media))
    sigma = {
        k: device_coefficients(m)[2] for k, m in zip(("a", "b", "c", "fog"), media, strict=True)
    }
    w = MEDIUM_INDEX[world] if world else -1
    tr, r_u, r_l = shadow_rays(h, o, d, dist, inside, w, buf)
    expected, slack, tint = expected_shadow(o, d, dist, sigma, world)
    assert np.all(np.isfinite(tr)) and np.all(tr >= 0)
    assert np.all((tr == 0) == (expected == 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        error = np.where(expected > 0, np.abs(np.log(tr / expected)), 0.0)
    excess = error - slack[:, None]
    bad = np.flatnonzero((excess > 0).any(axis=1))
    i = int(np.argmax(excess.max(axis=1)))
    assert not len(bad), (
        f"{len(bad)} of {len(o)} rays differ, worst: origin {o[i]}, dir {d[i]}, dist "
        f"{dist[i]}, inside {inside[i]}: {tr[i]} vs {expected[i]} (bound {slack[i]:.2g} on the "
        "optical depth)"
    )
    np.testing.assert_allclose(r_l, 1.0)
    # r_u: a path would pass these scattering media with probability T (untinted)
    open_rays = (expected > 0).all(axis=1)
    np.testing.assert_allclose((r_u * tint)[open_rays], tr[open_rays], rtol=1e-5, atol=1e-30)
    # every kind of ray occurred
    assert (expected == 0).all(axis=1).sum() > 20  # blocked
    assert ((expected > 0) & (expected < 0.5)).any(axis=1).sum() > 500
    assert np.median(slack) < 1e-4  # the bound is tight for most rays


def test_shadow_transmittance_ratio_tracking_mean(h):
    """The same scene with null parts (real fraction 0.5): shadow rays use ratio tracking;
    over many seeds and the three heroes, the light strategy's spectral-MIS estimate
    tr_c / mean(r_l) has the mean of the analytic transmittance of the real parts, per ray
    and channel within a Sidak-corrected bound."""
    o, d, dist, inside = random_shadow_rays(40, seed=92)
    media = [homogeneous(2 * SHADOW_SIGMA[k], 0.4, real=0.5) for k in ("a", "b", "c", "fog")]
    buf = h.buffer(medium_records(media))
    real = {k: 0.5 * f32(2 * SHADOW_SIGMA[k]) for k in ("a", "b", "c", "fog")}
    seeds = 1500
    rep = lambda a: np.repeat(a, seeds, axis=0)  # noqa: E731
    mean, var = 0.0, 0.0
    for hero in range(3):
        tr, _, r_l = shadow_rays(
            h, rep(o), rep(d), rep(dist), rep(inside), MEDIUM_INDEX["fog"], buf, hero, seed=hero
        )
        assert np.all(np.isfinite(tr)) and np.all(np.isfinite(r_l))
        x = (tr / np.maximum(np.mean(r_l, axis=1, keepdims=True), 1e-30)).reshape(len(o), seeds, 3)
        mean = mean + x.mean(axis=1) / 3
        var = var + x.var(axis=1, ddof=1) / seeds / 9
    sigma = np.sqrt(var)
    expected, *_ = expected_shadow(o, d, dist, real, "fog")
    z = sidak_z(expected.size)
    excess = np.abs(mean - expected) - z * sigma - 1e-4 * expected
    worst = np.unravel_index(np.argmax(excess), excess.shape)
    assert excess.max() <= 0, (worst, mean[worst], expected[worst], sigma[worst])
    assert np.sum(sigma > 0) > 60  # most rays crossed a medium with a null part


# ---- renders with closed forms ----------------------------------------------------------------


def load(scene: dict, directory: Path | str = ".") -> pyrt.scene.Scene:
    return harness.scene_from_dict(scene, directory)


def render(scene: dict, spp: int, seed: int, directory: Path | str = ".") -> pyrt.RenderResult:
    """pyrt.render, with what every media render must give: no dropped samples (no NaN or
    Inf reached the accumulator), finite pixels and variances, every pixel sampled."""
    result = pyrt.render(load(scene, directory), spp=spp, seed=seed)
    assert result.stats.dropped_samples == 0
    assert np.all(result.sample_count == spp)
    assert np.all(np.isfinite(result.image)) and np.all(np.isfinite(result.variance))
    assert np.all(result.image >= 0)
    return result


def pixel_rays(scene: dict, sub: int, gauss: bool, directory: Path | str = ".", edges=False):
    """Camera rays of every pixel in float64 (kernels/camera.cl's pinhole model, box filter):
    the origin, directions (H, W, sub * sub, 3) at sub x sub positions per pixel (midpoints,
    Gauss-Legendre nodes for smooth integrands, or with ``edges`` a grid that includes the
    pixel's edges and corners) and the positions' weights (sum 1)."""
    cam = load(scene, directory).camera.record()[0]
    if edges:
        pos, wts = np.linspace(0.0, 1.0, sub), np.full(sub, 1.0 / sub)
    elif gauss:
        x, w = np.polynomial.legendre.leggauss(sub)
        pos, wts = 0.5 * (x + 1), 0.5 * w
    else:
        pos, wts = (np.arange(sub) + 0.5) / sub, np.full(sub, 1.0 / sub)
    width, height = int(cam["width"]), int(cam["height"])
    px = np.arange(width)[:, None] + pos[None, :]  # (W, sub)
    py = np.arange(height)[:, None] + pos[None, :]  # (H, sub)
    tan, aspect = float(cam["tan_half_fov"]), float(cam["aspect"])
    sx = (2 * px / width - 1) * tan * aspect
    sy = (1 - 2 * py / height) * tan
    right, up, fwd = (cam[k].astype(np.float64) for k in ("right", "up", "forward"))
    d = (
        sx[None, :, None, :, None] * right  # (1, W, 1, sub_x, 3)
        + sy[:, None, :, None, None] * up  # (H, 1, sub_y, 1, 3)
        + fwd
    )  # (H, W, sub_y, sub_x, 3)
    d = d.reshape(height, width, sub * sub, 3)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    weights = (wts[:, None] * wts[None, :]).ravel()
    return cam["origin"].astype(np.float64), d, weights


def pixel_means(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(H, W, K, 3) per-ray values to (H, W, 3) pixel means."""
    return np.einsum("hwkc,k->hwc", values, weights)


def assert_pixels(result, expected, slack=0.0, what="image", rel=1e-5):
    """A stochastic image: every pixel and channel within the Sidak-corrected normal bound of
    its mean's variance (the renderer's estimate), plus ``slack`` and a relative ``rel`` for
    float32; and the image's mean per channel within its bound (pixels are independent, so a
    bias too small for one pixel's bound shows in the sum). Returns numbers for reports."""
    mean = result.image.astype(np.float64)
    var = result.variance_of_mean.astype(np.float64)
    z = sidak_z(mean.size)
    bound = z * np.sqrt(var) + slack + rel * np.abs(expected) + 1e-7
    excess = np.abs(mean - expected) - bound
    worst = np.unravel_index(int(np.argmax(excess)), excess.shape)
    assert excess.max() <= 0, (
        f"{what}: pixel {worst[:2]} channel {worst[2]}: {mean[worst]:.6g} vs expected "
        f"{expected[worst]:.6g} (sigma {math.sqrt(var[worst]):.3g}, bound {bound[worst]:.3g})"
    )
    return assert_image_mean(mean, expected, var, slack, rel, what)


def assert_blocks(result, expected, block: int, what="image", rel=1e-5):
    """As assert_pixels, on the means of block x block pixel regions: many more samples per
    mean (the spectral-MIS weights of a furnace are bounded but skewed, and a normal bound
    from one pixel's 64-256 samples' variance is not reliable near a silhouette, where few of
    them see the medium)."""
    h, w, _ = result.image.shape
    shape = (h // block, block, w // block, block, 3)
    mean = result.image.astype(np.float64).reshape(shape).mean(axis=(1, 3))
    var = result.variance_of_mean.astype(np.float64).reshape(shape).sum(axis=(1, 3)) / block**4
    exp = np.asarray(expected, dtype=np.float64).reshape(shape).mean(axis=(1, 3))
    z = sidak_z(mean.size)
    bound = z * np.sqrt(var) + rel * np.abs(exp) + 1e-7
    excess = np.abs(mean - exp) - bound
    worst = np.unravel_index(int(np.argmax(excess)), excess.shape)
    assert excess.max() <= 0, (
        f"{what}: block {worst[:2]} channel {worst[2]}: {mean[worst]:.6g} vs expected "
        f"{exp[worst]:.6g} (sigma {math.sqrt(var[worst]):.3g}, bound {bound[worst]:.3g})"
    )
    return assert_image_mean(mean, exp, var, 0.0, rel, what)


def assert_image_mean(mean, expected, var, slack, rel, what):
    total_var = var.reshape(-1, 3).sum(axis=0)
    diff = (mean - expected).reshape(-1, 3).sum(axis=0)
    allowed = (
        sidak_z(3) * np.sqrt(total_var)
        + np.broadcast_to(slack, mean.shape).reshape(-1, 3).sum(axis=0)
        + (rel * np.abs(expected) + 1e-7).reshape(-1, 3).sum(axis=0)
    )
    pixels = mean.size // 3
    assert np.all(np.abs(diff) <= allowed), (
        f"{what}: the image's mean per channel is off by {diff / pixels} (allowed "
        f"{allowed / pixels})"
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        z_pixel = np.where(var > 0, np.abs(mean - expected) / np.sqrt(var), np.nan)
        return {
            "max_z_pixel": float(np.nanmax(z_pixel, initial=0.0)),
            "z_image": np.round(diff / np.sqrt(total_var), 2).tolist(),
            "max_abs_error": float(np.abs(mean - expected).max()),
            "max_rel_error": float(np.max(np.abs(mean - expected) / np.maximum(expected, 1e-30))),
        }


@dataclass
class RayImage:
    """An image whose every sample is a known function of its camera ray (no scattering):
    per pixel the footprint mean, the variance of one sample and its range (midpoint rule on
    32 x 32 sub-pixels), and the quadrature's error bound (2 |mean_16 - mean_32|)."""

    mean: np.ndarray
    var: np.ndarray
    spread: np.ndarray
    quadrature: np.ndarray


def ray_image(scene, radiance, directory=".") -> RayImage:
    """``radiance(o, dirs)``: (H, W, K, 3) per camera ray, in float64."""
    means = []
    for sub in (16, 32):
        o, d, w = pixel_rays(scene, sub, gauss=False, directory=directory)
        values = radiance(o, d)
        means.append(pixel_means(values, w))
    mean = means[1]
    var = pixel_means((values - mean[:, :, None, :]) ** 2, w)
    spread = values.max(axis=2) - values.min(axis=2)
    return RayImage(mean, var, spread, 2 * np.abs(means[0] - means[1]))


def assert_ray_image(result, spp, ref: RayImage, what, slack=0.0, rel=1e-5):
    """Each pixel's mean of spp samples of a bounded variable with known variance: within
    Bernstein's bound at the Sidak-corrected level (the samples near a silhouette are
    two-valued and skewed, where a normal bound from 16 samples' variance is not valid),
    plus the quadrature's error, ``slack`` and float32's relative ``rel``; the image's mean
    per channel within its normal bound."""
    mean = result.image.astype(np.float64)
    per_pixel = sidak_alpha_level(mean.size)
    log_term = math.log(2 / per_pixel)
    b = (ref.spread + ref.quadrature + 1e-12) * log_term / (3 * spp)
    bernstein = b + np.sqrt(b * b + 2 * ref.var * log_term / spp)
    total_slack = ref.quadrature + slack + rel * ref.mean + 1e-7
    excess = np.abs(mean - ref.mean) - bernstein - total_slack
    worst = np.unravel_index(int(np.argmax(excess)), excess.shape)
    assert excess.max() <= 0, (
        f"{what}: pixel {worst[:2]} channel {worst[2]}: {mean[worst]:.6g} vs expected "
        f"{ref.mean[worst]:.6g} (Bernstein {bernstein[worst]:.3g}, slack "
        f"{np.broadcast_to(total_slack, mean.shape)[worst]:.3g})"
    )
    return assert_image_mean(mean, ref.mean, ref.var / spp, ref.quadrature + slack, rel, what)


def camera(eye, at, fov, res, **extra) -> dict:
    return {
        "transform": {
            "from": [float(v) for v in eye],
            "at": [float(v) for v in at],
            "up": [0, 1, 0],
        },
        "vertical fov": fov,
        "resolution": [res, res] if np.isscalar(res) else list(res),
        **extra,
    }


# -- furnaces: an albedo-1 medium under a uniform background of radiance 1 gives 1 --------------

FURNACE_TOTAL = [0.3, 1.0, 3.0]
FURNACE_CASES = [
    ("transparent", 0.0),
    ("transparent", 0.7),
    ("transparent", 0.999),
    ("transparent", -0.999),
    ("dielectric", 0.0),
    ("dielectric", 0.7),
]


def furnace_scene(medium: dict, boundary: str = "transparent", res: int = 16, **cam) -> dict:
    shell = {"name": "shell", "type": boundary, "interior medium": "m"}
    if boundary == "dielectric":
        shell["ior"] = 1.5
    return {
        "camera": camera(
            cam.get("eye", (0, 0, 4)), cam.get("at", (0, 0, 0)), cam.get("fov", 35), res
        ),
        "background": 1,
        "integrator": {"type": "volpath", "max bounces": 1000, "russian roulette": False},
        "media": [{"name": "m", **medium}],
        "materials": [shell],
        "surfaces": [{"type": "sphere", "radius": 1, "material": "shell"}],
    }


@pytest.mark.parametrize(
    "boundary, g", FURNACE_CASES, ids=[f"{b}-g{g:g}" for b, g in FURNACE_CASES]
)
def test_furnace_medium_in_sphere(boundary, g):
    """An albedo-1 medium (chromatic total 0.3, 1, 3 per unit; isotropic, g = 0.7 and
    g = +-0.999) in a unit sphere behind a transparent or a glass (ior 1.5) boundary, under a
    uniform background of radiance 1, russian roulette off, 1000 bounces: every pixel is 1
    within its variance bound (spectral MIS noise only; glass and transparent boundaries lose
    nothing), checked on 2 x 2 pixel blocks and on the whole image."""
    medium = {"type": "homogeneous", "albedo": 1, "total": FURNACE_TOTAL}
    medium["phase function"] = {"type": "hg", "g": g} if g else {"type": "isotropic"}
    result = render(furnace_scene(medium, boundary), spp=256, seed=3)
    assert_blocks(result, np.ones_like(result.image), 2, what=f"furnace {boundary} g={g}")
    # the medium is seen (spectral MIS noise inside the silhouette), and the image's mean is
    # known to 0.5% per channel (1 sigma)
    assert result.variance.max() > 1e-4
    assert np.all(np.sqrt(result.variance_of_mean.reshape(-1, 3).sum(axis=0)) / 256 < 0.005)


def test_furnace_dense_nearly_white_medium():
    """sigma_t = 1e5 per unit, albedo 0.9999 (a random walk of up to 1000 steps of 1e-5):
    finite, no dropped samples, and at most 1 within the bound (absorption and the bounce
    limit only lose energy); at least the single-scattering albedo's share comes back
    (>= 0.5: a dense half-space of albedo 0.9999 reflects about 97%)."""
    medium = {"type": "homogeneous", "albedo": 0.9999, "total": 1e5}
    result = render(furnace_scene(medium, res=8), spp=32, seed=4)
    mean, sigma = result.image.astype(np.float64), np.sqrt(result.variance_of_mean)
    z = sidak_z(mean.size)
    assert np.all(mean <= 1 + z * sigma + 1e-5), mean.max()
    assert np.all(mean >= 0.5 - z * sigma), mean.min()


def test_furnace_diffuse_sphere_inside_fog():
    """A surface inside a medium: an albedo-1 diffuse sphere (radius 0.5) inside an albedo-1
    fog sphere (radius 1, total 2, grey), background 1, no roulette: every path leaves with
    throughput 1, so every pixel is 1 with no noise at all."""
    scene = furnace_scene({"type": "homogeneous", "albedo": 1, "total": 2.0})
    scene["materials"].append({"name": "white", "type": "diffuse", "color": 1})
    scene["surfaces"].append({"type": "sphere", "radius": 0.5, "material": "white"})
    result = render(scene, spp=32, seed=5)
    assert np.all(np.abs(result.image - 1.0) < 2e-5), (result.image.min(), result.image.max())


# -- absorbing media in front of an emitter: E exp(-sigma chord) ---------------------------------

EMISSION = 2.0


def panel_scene(media, materials, surfaces, res=24, fov=35, scale=1.0, eye=(0, 0, 4), at=(0, 0, 0),
                max_bounces=1000) -> dict:  # fmt: skip
    """The given media and surfaces in front of a large emissive quad (radiance EMISSION,
    facing +z at z = -3 scale), seen from eye * scale; background 0."""
    return {
        "camera": camera(np.multiply(eye, scale), np.multiply(at, scale), fov, res),
        "background": 0,
        "integrator": {"type": "volpath", "max bounces": max_bounces, "russian roulette": False},
        "media": media,
        "materials": [{"name": "panel", "type": "emission", "color": EMISSION}, *materials],
        "surfaces": [
            {"type": "quad", "size": 20 * scale, "material": "panel",
             "transform": {"translate": [0, 0, -3 * scale]}},
            *surfaces,
        ],
    }  # fmt: skip


def sphere_chords(o, d, centre, radius):
    """Chord lengths of rays from o (outside) along unit dirs d (..., 3) through a sphere."""
    oc = o - np.asarray(centre, dtype=np.float64)
    b = d @ oc
    disc = b * b - (oc @ oc - radius * radius)
    return np.where(disc > 0, 2 * np.sqrt(np.maximum(disc, 0.0)), 0.0)


ABSORBING_CASES = [
    ("chromatic", [0.5, 1.0, 2.0], 0.0),
    ("1e5 black", 1e5, 0.0),
    ("1e-6 vacuum", 1e-6, 0.5),  # scattering, but 1e-6 per unit: vacuum within 2e-6
]


@pytest.mark.parametrize("case", ABSORBING_CASES, ids=[c[0] for c in ABSORBING_CASES])
def test_absorbing_sphere_chords(case):
    """A unit sphere of medium (transparent boundary) in front of an emitter: each pixel is
    the footprint mean of EMISSION exp(-sigma_t chord), chords in float64 (the silhouette's
    pixels too). sigma_t = 1e5: black inside the silhouette; sigma_t = 1e-6 with albedo 0.5:
    vacuum (its in-scattering and extinction are below sigma_t chord = 2e-6 of EMISSION)."""
    name, total, albedo = case
    media = [{"name": "m", "type": "homogeneous", "albedo": albedo, "total": total}]
    shell = {"name": "shell", "type": "transparent", "interior medium": "m"}
    scene = panel_scene(media, [shell], [{"type": "sphere", "radius": 1, "material": "shell"}])
    spp = 64
    result = render(scene, spp=spp, seed=6)
    sigma = f32(np.broadcast_to(total, 3))

    def radiance(o, d):
        return EMISSION * np.exp(-sphere_chords(o, d, (0, 0, 0), 1.0)[..., None] * sigma)

    ref = ray_image(scene, radiance)
    # in-scattering of the 1e-6 medium: at most sigma_s chord EMISSION (and the same again as
    # the bound on how far a scattered sample is from this ray's value)
    slack = 2 * float(sigma.max()) * 2 * EMISSION if albedo > 0 else 0.0
    assert_ray_image(result, spp, ref, what=name, slack=slack)
    o, d, _ = pixel_rays(scene, 5, gauss=False, edges=True)
    inside = (sphere_chords(o, d, (0, 0, 0), 1.0) > 0.3).all(axis=-1)
    assert inside.sum() > 100  # most of the view looks through the sphere
    if name == "1e5 black":
        assert np.all(result.image[inside] == 0.0)


def nested_transmittance(sigma_a, sigma_b, r_a=1.0, r_b=0.5):
    def transmittance(o, d):
        chord_a = sphere_chords(o, d, (0, 0, 0), r_a)[..., None]
        chord_b = sphere_chords(o, d, (0, 0, 0), r_b)[..., None]
        return np.exp(-(sigma_a * (chord_a - chord_b) + sigma_b * chord_b))

    return transmittance


def test_absorbing_nested_spheres():
    """Leaving one medium straight into another: sphere B (radius 0.5, sigma_B) inside sphere
    A (radius 1, sigma_A), both absorbing behind transparent boundaries: each ray's
    transmittance is exp(-(sigma_A (chord_A - chord_B) + sigma_B chord_B)), on the central
    chord exp(-(sigma_A (2 R_A - 2 R_B) + sigma_B 2 R_B))."""
    s_a, s_b = np.array([0.3, 1.0, 0.1]), np.array([2.0, 0.2, 3.0])
    media = [
        {"name": "a", "type": "homogeneous", "albedo": 0, "total": s_a.tolist()},
        {"name": "b", "type": "homogeneous", "albedo": 0, "total": s_b.tolist()},
    ]
    materials = [
        {"name": "shell a", "type": "transparent", "interior medium": "a"},
        {"name": "shell b", "type": "transparent", "interior medium": "b"},
    ]
    surfaces = [
        {"type": "sphere", "radius": 1, "material": "shell a"},
        {"type": "sphere", "radius": 0.5, "material": "shell b"},
    ]
    scene = panel_scene(media, materials, surfaces, res=24)
    spp = 64
    result = render(scene, spp=spp, seed=7)
    s_a32, s_b32 = f32(s_a), f32(s_b)
    ref = ray_image(scene, lambda o, d: EMISSION * nested_transmittance(s_a32, s_b32)(o, d))
    assert_ray_image(result, spp, ref, what="nested spheres")
    # the central chord alone: one pixel of 1e-3 degrees on the axis
    scene["camera"] = camera((0, 0, 4), (0, 0, 0), 1e-3, 1)
    centre = render(scene, spp=4, seed=7).image[0, 0]
    expected = EMISSION * np.exp(-(s_a32 * 1.0 + s_b32 * 1.0))  # 2 R_A - 2 R_B = 1, 2 R_B = 1
    np.testing.assert_allclose(centre, expected, rtol=1e-5)


def box_obj(path: Path, lo, hi) -> str:
    """A closed box as an OBJ file, wound outwards (12 triangles)."""
    corners = [[(lo, hi)[(k >> a) & 1][a] for a in range(3)] for k in range(8)]
    quads = [(0, 4, 6, 2), (1, 3, 7, 5), (0, 1, 5, 4), (2, 6, 7, 3), (0, 2, 3, 1), (4, 5, 7, 6)]
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in corners]
    for a, b, c, e in quads:
        lines += [f"f {a + 1} {b + 1} {c + 1}", f"f {a + 1} {c + 1} {e + 1}"]
    path.write_text("\n".join(lines) + "\n")
    return path.name


def test_adjacent_boxes(tmp_path):
    """Two absorbing boxes 1e-3 apart along x: a ray leaves medium A and goes straight into
    medium B. Seen along +x through both (every ray passes both boxes' full length), each
    pixel is EMISSION exp(-(sigma_A + sigma_B) / |d_x|). test_coincident_boxes has them
    share a face."""
    s_a, s_b = np.array([0.3, 0.6, 1.2]), np.array([1.0, 0.1, 0.5])
    media = [
        {"name": "a", "type": "homogeneous", "albedo": 0, "total": s_a.tolist()},
        {"name": "b", "type": "homogeneous", "albedo": 0, "total": s_b.tolist()},
    ]
    materials = [
        {"name": "shell a", "type": "transparent", "interior medium": "a"},
        {"name": "shell b", "type": "transparent", "interior medium": "b"},
    ]
    surfaces = [
        {"type": "mesh", "filename": box_obj(tmp_path / "a.obj", (-1, -1, -1), (0, 1, 1)),
         "material": "shell a"},
        {"type": "mesh", "filename": box_obj(tmp_path / "b.obj", (1e-3, -1, -1), (1 + 1e-3, 1, 1)),
         "material": "shell b"},
        {"type": "quad", "size": 20, "material": "panel",
         "transform": [{"rotate": [-90, 0, 1, 0]}, {"translate": [3, 0, 0]}]},
    ]  # fmt: skip
    scene = panel_scene(media, materials, surfaces, res=16, fov=16, eye=(-4, 0, 0), at=(0, 0, 0))
    scene["surfaces"].pop(0)  # the panel along x instead of the one behind z
    spp = 16
    result = render(scene, spp=spp, seed=8, directory=tmp_path)
    sigma = f32(s_a) + f32(s_b)
    o, d, _ = pixel_rays(scene, 2, gauss=True, directory=tmp_path)
    assert np.all(np.abs(o[1:] + d[..., 1:] * (1 - o[0]) / d[..., :1]) < 1)  # through both
    ref = ray_image(scene, lambda o, d: EMISSION * np.exp(-sigma / d[..., :1]), tmp_path)
    assert_ray_image(result, spp, ref, what="adjacent boxes")


TWO_MEDIA = [
    {"name": "a", "type": "homogeneous", "albedo": 0, "total": [0.3, 0.6, 1.2]},
    {"name": "b", "type": "homogeneous", "albedo": 0, "total": [1.0, 0.1, 0.5]},
]
TWO_SHELLS = [
    {"name": "shell a", "type": "transparent", "interior medium": "a"},
    {"name": "shell b", "type": "transparent", "interior medium": "b"},
]
SIGMA_A, SIGMA_B = (f32(m["total"]) for m in TWO_MEDIA)


@pytest.mark.parametrize("eye_x", [-4.0, 4.0], ids=["a first", "b first"])
def test_coincident_boxes(tmp_path, eye_x):
    """Two absorbing boxes that share the face x = 0 (coincident boundaries of two media: a
    ray leaves A and enters B at one point, and the float tests find either face first), seen
    along the x axis through both from either side: each pixel is EMISSION exp(-(sigma_A +
    sigma_B) / |d_x|). Before the boundaries were passed at a point (kernels/media.cl,
    "Coincident boundaries"), a ray spawned past one face skipped the other: B's medium was
    missing behind it."""
    surfaces = [
        {"type": "mesh", "filename": box_obj(tmp_path / "a.obj", (-1, -1, -1), (0, 1, 1)),
         "material": "shell a"},
        {"type": "mesh", "filename": box_obj(tmp_path / "b.obj", (0, -1, -1), (1, 1, 1)),
         "material": "shell b"},
        {"type": "quad", "size": 20, "material": "panel",
         "transform": [{"rotate": [-90 if eye_x < 0 else 90, 0, 1, 0]},
                       {"translate": [-3 * np.sign(eye_x), 0, 0]}]},
    ]  # fmt: skip
    scene = panel_scene(TWO_MEDIA, TWO_SHELLS, surfaces, res=16, fov=16, eye=(eye_x, 0, 0))
    scene["surfaces"].pop(0)  # the panel along x instead of the one behind z
    spp = 16
    result = render(scene, spp=spp, seed=8, directory=tmp_path)
    sigma = SIGMA_A + SIGMA_B
    ref = ray_image(scene, lambda o, d: EMISSION * np.exp(-sigma / np.abs(d[..., :1])), tmp_path)
    assert_ray_image(result, spp, ref, what=f"coincident boxes, eye at x = {eye_x}")


def box_on_floor_scene(tmp_path, floor: dict, light: dict, max_bounces: int) -> dict:
    """An absorbing box [-1, 1]^2 x [0, 1] (medium A) standing on a floor at z = 0 (its bottom
    face coincident with the floor), seen from (0, 0, 5) looking down, 8 degrees: every camera
    ray passes the box's top and meets the floor where the box's bottom is."""
    surfaces = [
        {
            "type": "mesh",
            "filename": box_obj(tmp_path / "box.obj", (-1, -1, 0), (1, 1, 1)),
            "material": "shell a",
        },
        {"type": "quad", "size": 20, "material": "floor"},
        light,
    ]
    scene = panel_scene(TWO_MEDIA[:1], [TWO_SHELLS[0], floor], surfaces, res=12, fov=8,
                        eye=(0, 0, 5), max_bounces=max_bounces)  # fmt: skip
    scene["surfaces"].pop(0)  # no panel behind
    return scene


def test_box_on_a_diffuse_floor(tmp_path):
    """Next-event estimation from a floor point that is also a point of the box's bottom face:
    a point light (power P at height 3) through the box onto a diffuse floor (albedo rho),
    one bounce: each pixel is rho / pi I cos / r^2 exp(-sigma_A (1 / cos_light + 1 / cos_view)),
    I = P / (4 pi), for the floor point x the camera ray meets. A ray that meets the box's
    bottom first turns back to the light across it (kernels/media.cl turn_back); before, it
    went on below the floor and found nothing."""
    power, rho, height = 60.0, 0.5, 3.0
    floor = {"name": "floor", "type": "diffuse", "color": rho}
    light = {"type": "point light", "power": power, "transform": {"translate": [0, 0, height]}}
    scene = box_on_floor_scene(tmp_path, floor, light, max_bounces=1)
    spp = 16
    result = render(scene, spp=spp, seed=11, directory=tmp_path)
    intensity = f32(power) / (4 * math.pi)

    def radiance(o, d):
        x = o + d * (-o[2] / d[..., 2:3])  # the floor point, z = 0
        to_light = np.array([0.0, 0.0, height]) - x
        r2 = np.sum(to_light * to_light, axis=-1, keepdims=True)
        cos_light = to_light[..., 2:3] / np.sqrt(r2)
        depth = SIGMA_A * (1 / cos_light + 1 / np.abs(d[..., 2:3]))
        return rho / math.pi * intensity * cos_light / r2 * np.exp(-depth)

    ref = ray_image(scene, radiance, tmp_path)
    assert_ray_image(result, spp, ref, what="box on a diffuse floor")


def test_box_on_a_mirror_floor(tmp_path):
    """A path that bounces at a floor point that is also a point of the box's bottom face: a
    mirror floor (darts' metal, roughness 0, colour R) under the box, an emitter of radiance E
    facing down at height 6 above the camera: each pixel is R E exp(-2 sigma_A / cos_view),
    the box passed twice. A reflected ray that left the box through its bottom first must be
    back in the box's medium (turn_back), else it sees E exp(-sigma_A / cos) R."""
    reflectance = 0.8
    floor = {"name": "floor", "type": "metal", "color": reflectance, "roughness": 0}
    sky = {"type": "quad", "size": 40, "material": "panel",
           "transform": [{"rotate": [180, 1, 0, 0]}, {"translate": [0, 0, 6]}]}  # fmt: skip
    scene = box_on_floor_scene(tmp_path, floor, sky, max_bounces=2)
    spp = 16
    result = render(scene, spp=spp, seed=12, directory=tmp_path)

    def radiance(o, d):
        return reflectance * EMISSION * np.exp(-2 * SIGMA_A / np.abs(d[..., 2:3]))

    ref = ray_image(scene, radiance, tmp_path)
    assert_ray_image(result, spp, ref, what="box on a mirror floor")


def test_thin_slab(tmp_path):
    """A box of medium 1e-4 thick (sigma_t = 1e4 per unit: optical depth 1 head-on) across
    the view, in front of the emitter: each pixel is EMISSION exp(-sigma d / |cos theta|).
    The bound allows float32's resolution of the slab's faces and hit points (a few 1e-7 of
    the coordinates' magnitude ~1 per crossing, over cos) times sigma."""
    thickness, sigma = 1e-4, 1e4
    media = [{"name": "slab", "type": "homogeneous", "albedo": 0, "total": sigma}]
    materials = [{"name": "shell", "type": "transparent", "interior medium": "slab"}]
    mesh = box_obj(tmp_path / "slab.obj", (-2, -2, -thickness / 2), (2, 2, thickness / 2))
    surfaces = [{"type": "mesh", "filename": mesh, "material": "shell"}]
    scene = panel_scene(media, materials, surfaces, res=16, fov=20, eye=(0, 0, 3))
    spp = 16
    result = render(scene, spp=spp, seed=9, directory=tmp_path)
    d_true = float(np.float32(thickness / 2)) * 2

    def radiance(o, d):
        return EMISSION * np.exp(-sigma * d_true / np.abs(d[..., 2:3])) * np.ones(3)

    def float_error(o, d):
        # float32 resolves the faces and the hit points to ~1.2e-7 of the coordinates (|p| up
        # to 1 here): 4 such per crossing, 2 crossings, along the ray (1 / cos), times sigma
        cos = np.abs(d[..., 2:3])
        p = np.abs(o[:2] + d[..., :2] * (o[2] / cos)).max(axis=-1, keepdims=True)
        return radiance(o, d) * sigma * 8 * 1.2e-7 * np.maximum(p, 1e-4) / cos

    ref = ray_image(scene, radiance, tmp_path)
    slack = ray_image(scene, float_error, tmp_path).mean
    assert_ray_image(result, spp, ref, what="thin slab", slack=slack)
    assert 0.3 < result.image.mean() / EMISSION < 0.4  # about e^-1: the slab is there


# -- grazing rays: views zoomed onto the limb of the sphere ----------------------------------------

LIMB = math.asin(1 / 4)  # the tangent rays from (0, 0, 4) to the unit sphere
LIMB_AT = (4 * math.sin(LIMB) * math.cos(LIMB), 0.0, 4 - 4 * math.cos(LIMB) ** 2)


def test_grazing_absorbing_limb():
    """A 0.5-degree view centred on rays tangent to an absorbing sphere (impact parameters
    1 +- 0.017: chords 0 .. 0.37, many rays within float rounding of tangent): each pixel is
    the footprint mean of EMISSION exp(-sigma chord), no NaN, no leak."""
    media = [{"name": "m", "type": "homogeneous", "albedo": 0, "total": [1.0, 3.0, 10.0]}]
    shell = {"name": "shell", "type": "transparent", "interior medium": "m"}
    scene = panel_scene(media, [shell], [{"type": "sphere", "radius": 1, "material": "shell"}],
                        res=16, fov=0.5, at=LIMB_AT)  # fmt: skip
    spp = 32
    result = render(scene, spp=spp, seed=10)
    sigma = f32([1.0, 3.0, 10.0])

    def radiance(o, d):
        return EMISSION * np.exp(-sphere_chords(o, d, (0, 0, 0), 1.0)[..., None] * sigma)

    ref = ray_image(scene, radiance)
    assert_ray_image(result, spp, ref, what="grazing limb")
    assert ref.mean[..., 2].min() < 0.1 * EMISSION and ref.mean[..., 2].max() == EMISSION


def test_grazing_furnace_limb():
    """The same grazing view of an albedo-1 chromatic medium in the furnace: 1 everywhere
    (a path that entered at grazing incidence and missed its way out would be trapped in the
    medium until the bounce limit, and give 0)."""
    medium = {"type": "homogeneous", "albedo": 1, "total": FURNACE_TOTAL}
    scene = furnace_scene(medium, res=16, fov=0.5, at=LIMB_AT)
    result = render(scene, spp=128, seed=11)
    assert_blocks(result, np.ones_like(result.image), 2, what="grazing furnace")


# -- scene scale: an opaque-dense absorbing sphere stays black at 1e-3 and 1e3 ---------------------


@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e3])
def test_dense_sphere_black_at_scale(scale):
    """A unit sphere (times scale) of absorbing medium with sigma_t = 1e4 / scale per unit in
    front of the emitter, the whole scene scaled: no light leaks through the interior (the
    spawn offsets, relative to the coordinates, never skip a boundary), EMISSION around it,
    the silhouette's pixels as the chords say."""
    sigma = 1e4 / scale
    media = [{"name": "m", "type": "homogeneous", "albedo": 0, "total": sigma}]
    shell = {"name": "shell", "type": "transparent", "interior medium": "m"}
    sphere = {"type": "sphere", "radius": scale, "material": "shell"}
    scene = panel_scene(media, [shell], [sphere], res=16, scale=scale)
    spp = 16
    result = render(scene, spp=spp, seed=12)
    sigma32 = f32([sigma] * 3)

    def radiance(o, d):
        return EMISSION * np.exp(-sphere_chords(o, d, (0, 0, 0), scale)[..., None] * sigma32)

    ref = ray_image(scene, radiance)
    assert_ray_image(result, spp, ref, what=f"scale {scale:g}")
    o, d, _ = pixel_rays(scene, 5, gauss=False, edges=True)
    inside = (sphere_chords(o, d, (0, 0, 0), scale) > 1e-2 * scale).all(axis=-1)
    assert inside.sum() > 50
    assert np.all(result.image[inside] == 0.0)


# -- single scattering from a point light ---------------------------------------------------------

POWER = 4 * math.pi * 10.0  # intensity I = POWER / (4 pi) = 10


def hg_phase(g: float, cos_theta: float) -> float:
    return float(hg_numpy(g, np.array(cos_theta))) if g else 1 / (4 * math.pi)


def single_scatter(o, w, light, sigma_t, sigma_s, g, t0=0.0, t1=math.inf, chord_light=None):
    """L = int_t0^t1 exp(-sigma_t (t - t0)) sigma_s p(theta) I exp(-sigma_t r) / r^2 dt along
    the ray o + t w, r the distance to the light (the whole segment in one medium, and the
    light in it too; scipy quad)."""
    intensity = POWER / (4 * math.pi)

    def f(t):
        x = o + t * w
        to = light - x
        r = math.sqrt(to @ to)
        return (
            math.exp(-sigma_t * (t - t0) - sigma_t * r)
            * sigma_s
            * hg_phase(g, (w @ to) / r)
            * intensity
            / (r * r)
        )

    value, _ = integrate.quad(f, t0, t1, limit=200, epsrel=1e-9)
    return value


def expected_single_scatter(scene, light, sigma_t, sigma_s, g, sphere=None):
    """Pixel means by 2 x 2 Gauss-Legendre nodes per pixel (the integrand is smooth across a
    pixel); for a medium sphere (centre, radius), the camera ray's chord only."""
    o, d, w = pixel_rays(scene, 2, gauss=True)
    out = np.zeros(d.shape[:3] + (3,))
    for i, j, k in np.ndindex(*d.shape[:3]):
        t0, t1 = 0.0, math.inf
        if sphere is not None:
            a, b = sphere_interval(o[None], d[i, j, k][None], *sphere)
            if not np.isfinite(a[0]):
                continue
            t0, t1 = float(a[0]), float(b[0])
        for c in range(3):
            out[i, j, k, c] = single_scatter(
                o, d[i, j, k], light, sigma_t[c], sigma_s[c], g, t0, t1
            )
    return pixel_means(out, w)


@pytest.mark.parametrize("chromatic", [False, True], ids=["grey", "chromatic"])
def test_single_scattering_camera_in_world_fog(chromatic):
    """The camera inside world fog (the camera's medium), a point light of intensity 10 at
    distance ~2.3, one bounce, background 0: each pixel is the integral along the camera ray
    of T(t) sigma_s p I T(r) / r^2 (isotropic), by scipy quad at 2 x 2 nodes per pixel;
    chromatic coefficients exercise spectral MIS in next-event estimation."""
    total = [0.3, 0.6, 1.2] if chromatic else 0.6
    albedo = [0.9, 0.7, 0.5] if chromatic else 0.8
    fog = {"name": "fog", "type": "homogeneous", "albedo": albedo, "total": total}
    light = np.array([0.0, 1.2, -2.0])
    scene = {
        "camera": camera((0, 0, 0), (0, 0, -1), 30, 4, medium="fog"),
        "background": 0,
        "integrator": {"type": "volpath", "max bounces": 1},
        "media": [fog],
        "surfaces": [
            {"type": "point light", "power": POWER, "transform": {"translate": light.tolist()}}
        ],
    }
    result = render(scene, spp=8192, seed=13)
    m = homogeneous(total, albedo)
    sigma_s, sigma_a, _ = device_coefficients(m)
    expected = expected_single_scatter(scene, f32(light), sigma_s + sigma_a, sigma_s, 0.0)
    assert_pixels(result, expected, rel=1e-4, what="single scattering in world fog")
    assert np.all(np.sqrt(result.variance_of_mean) < 0.03 * expected)  # the bound has power


def test_equiangular_sampling_in_thin_fog():
    """Thin world fog (sigma_t 0.05, albedo 0.9) around the camera and a point light: single
    scattering equals the closed form with equiangular sampling (kernels/media.cl) combined
    with the free flight, and its variance is far below the free flight's alone (the program
    built with NO_EQUIANGULAR, same scene and seed): measured 0.0025 of it. The bound 0.05
    leaves a 20x margin for the variance estimates' own noise (256 pixels x 256 samples)."""
    fog = {"name": "fog", "type": "homogeneous", "albedo": 0.9, "total": 0.05}
    light = np.array([0.3, 0.5, -3.0])
    scene = {
        "camera": camera((0, 0, 0), (0, 0, -1), 40, 16, medium="fog"),
        "background": 0,
        "integrator": {"type": "volpath", "max bounces": 1},
        "media": [fog],
        "surfaces": [
            {"type": "point light", "power": POWER, "transform": {"translate": light.tolist()}}
        ],
    }
    loaded = load(scene)
    variance = {}
    for off in (False, True):
        flat = flatten(loaded)
        assert "HAS_LIGHT_DELTA_POINT" in flat.flags
        if off:
            flat.flags.add("NO_EQUIANGULAR")
        result = pyrt.Renderer(loaded, flat=flat).render(spp=256, seed=15)
        assert result.stats.dropped_samples == 0
        variance[off] = float(result.variance_of_mean.mean())
        if not off:
            sigma_s, sigma_a, _ = device_coefficients(homogeneous(0.05, 0.9))
            expected = expected_single_scatter(scene, f32(light), sigma_s + sigma_a, sigma_s, 0.0)
            assert_pixels(result, expected, rel=1e-4, what="equiangular single scattering")
    assert variance[False] < 0.05 * variance[True], variance


def test_single_scattering_light_inside_medium_sphere():
    """A point light inside a sphere of scattering medium (HG g = 0.5), the camera outside in
    vacuum looking at part of the sphere (every camera ray crosses it, none passes within 0.5
    of the light), one bounce: each pixel is the single-scattering integral over the camera
    ray's chord; the light's shadow rays start and end inside the medium."""
    sigma_t, albedo, g = 1.5, 0.8, 0.5
    light = np.array([0.0, 0.6, 0.0])
    media = [{"name": "m", "type": "homogeneous", "albedo": albedo, "total": sigma_t,
              "phase function": {"type": "hg", "g": g}}]  # fmt: skip
    scene = {
        "camera": camera((0, 0, 4), (0, -0.4, 0), 12, 4),
        "background": 0,
        "integrator": {"type": "volpath", "max bounces": 1},
        "media": media,
        "materials": [{"name": "shell", "type": "transparent", "interior medium": "m"}],
        "surfaces": [
            {"type": "sphere", "radius": 1, "material": "shell"},
            {"type": "point light", "power": POWER, "transform": {"translate": light.tolist()}},
        ],
    }
    result = render(scene, spp=8192, seed=14)
    sigma_s, sigma_a, _ = device_coefficients(homogeneous(sigma_t, albedo))
    expected = expected_single_scatter(
        scene, f32(light), sigma_s + sigma_a, sigma_s, float(np.float32(g)), sphere=((0, 0, 0), 1.0)
    )
    assert_pixels(result, expected, rel=1e-4, what="light inside a medium sphere")
    o, d, _ = pixel_rays(scene, 2, gauss=False)
    assert np.all(sphere_chords(o, d, (0, 0, 0), 1.0) > 0.5)  # every ray crosses the sphere
    closest = np.linalg.norm(np.cross(d, f32(light) - o), axis=-1)
    assert closest.min() > 0.5
    assert np.all(np.sqrt(result.variance_of_mean) < 0.03 * expected)  # the bound has power


def test_light_inside_nested_absorbing_spheres():
    """A point light at the centre of three nested absorbing spheres (radii 1, 0.6, 0.3,
    different sigma per sphere and channel) above a diffuse plane, one bounce: every shadow
    ray crosses three boundaries and its transmittance is
    exp(-(sigma_A 0.4 + sigma_B 0.3 + sigma_C 0.3)) whatever its direction; the plane's
    radiance is albedo / pi I cos / r^2 times that (camera rays stay below the spheres)."""
    sig = {"a": [0.4, 0.8, 1.2], "b": [1.0, 0.5, 0.2], "c": [2.0, 2.0, 2.0]}
    radii = {"a": 1.0, "b": 0.6, "c": 0.3}
    centre = np.array([0.0, 1.5, 0.0])
    rho = 0.6
    scene = {
        "camera": camera((0, 1, 3), (0, 0, 1), 30, 16),
        "background": 0,
        "integrator": {"type": "volpath", "max bounces": 1},
        "media": [
            {"name": k, "type": "homogeneous", "albedo": 0, "total": v} for k, v in sig.items()
        ],
        "materials": [{"name": "floor", "type": "diffuse", "color": rho}]
        + [{"name": f"shell {k}", "type": "transparent", "interior medium": k} for k in sig],
        "surfaces": [
            {"type": "quad", "size": 100, "material": "floor",
             "transform": {"rotate": [-90, 1, 0, 0]}},
            *[{"type": "sphere", "radius": radii[k], "material": f"shell {k}",
               "transform": {"translate": centre.tolist()}} for k in sig],
            {"type": "point light", "power": POWER, "transform": {"translate": centre.tolist()}},
        ],
    }  # fmt: skip
    spp = 16
    result = render(scene, spp=spp, seed=15)
    depth = f32(sig["a"]) * 0.4 + f32(sig["b"]) * 0.3 + f32(sig["c"]) * 0.3
    intensity = POWER / (4 * math.pi)

    def radiance(o, d):
        assert np.all(d[..., 1] < 0)  # every camera ray goes down to the plane
        assert np.all(sphere_chords(o, d, centre, radii["a"]) == 0)  # below the spheres
        p = o + (-o[1] / d[..., 1])[..., None] * d
        to = f32(centre) - p
        r2 = np.sum(to * to, axis=-1)
        cos = to[..., 1] / np.sqrt(r2)
        return (rho / math.pi * intensity * cos / r2)[..., None] * np.exp(-depth)

    ref = ray_image(scene, radiance)
    assert_ray_image(result, spp, ref, rel=1e-4, what="light inside nested spheres")
