"""Beckmann pieces of kernels/microfacet.h tested directly (through kernels/warp_tests.cl),
below the BSDFs that use them (tests/test_conductor.py, tests/test_rough_dielectric.py):

- the erfc approximation (beckmann_erfcx) against scipy, and L(w) = |w_z| (1 + 2 Lambda(w))
  against its float64 form with erf, to float precision, from the normal to 1e-6 of the horizon;
- the inversion of the visible slope's CDF (beckmann_visible_slope_x): |C(x(u)) - u| on a grid
  of incidences up to 89.999 degrees and of u dense in both tails;
- Pearson's chi-square of the sampled visible normals h against D_wo(h) = G1(wo) max(0, wo.h)
  D(h) / wo_z at grazing incidence and high roughness (every sample counts here: the BSDF tests
  see only the reflected directions above the horizon, and at 89.9 degrees and alpha 1 most
  are not), with negative controls; and that the sampler's L(wo) is the one that
  microfacet_projected_roughness computes, bit for bit (MIS sees one pdf per direction).

Uniform inputs come from numpy with fixed seeds, so every run sees the same samples."""

from __future__ import annotations

import math

import harness
import numpy as np
import pytest
from bsdf_helpers import direction, ndf, smith_lambda, unit
from chi2 import directions_chi2, sidak_alpha
from scipy import special

from pyrt import layout

BECKMANN, GGX = layout.MICROFACET_BECKMANN, layout.MICROFACET_GGX
SQRT_PI = math.sqrt(math.pi)


@pytest.fixture(scope="module")
def h() -> harness.Harness:
    scene = harness.scene_from_dict(
        {
            "camera": {"resolution": [4, 4]},
            "materials": [{"type": "diffuse", "name": "d"}],
            "surfaces": [{"type": "sphere", "material": "d"}],
        }
    )
    return harness.harness(scene)


# ---- erfc and L(w) ----


def test_erfc_approximation(h):
    """e^{-z^2} beckmann_erfcx(z) against erfc(z): the fit's own error is 4e-8 (with float
    coefficients), its float32 evaluation about 4 ulps of erfc near z = 0 (measured 2.4e-7);
    finite and 0 at z = inf."""
    z = np.concatenate([np.linspace(0.0, 10.0, 200_001), [1e-8, 30.0, 1e10, np.inf]])
    z = z.astype(np.float32)
    out, buf = h.output(len(z))
    h.run("beckmann_erfc", len(z), np.int32(len(z)), h.buffer(z), buf)
    value = h.read(out, buf).astype(np.float64)
    assert np.all(np.isfinite(value))
    np.testing.assert_allclose(value, special.erfc(z.astype(np.float64)), rtol=0, atol=3e-7)
    assert value[-1] == 0.0


def projected_roughness(h, w: np.ndarray, au: float, av: float, dist: int) -> np.ndarray:
    out, buf = h.output(len(w))
    h.run(
        "projected_roughness_batch",
        len(w),
        np.int32(dist),
        np.float32(au),
        np.float32(av),
        np.int32(len(w)),
        h.buffer(np.ascontiguousarray(w, dtype=np.float32)),
        buf,
    )
    return h.read(out, buf).astype(np.float64)


@pytest.mark.parametrize("ab", [(1e-4, 1e-4), (0.01, 0.01), (0.3, 0.3), (1.0, 1.0), (0.1, 0.6)])
def test_projected_roughness_matches_reference(h, ab):
    """L(w) = |w_z| erf(a) + r e^{-a^2} / sqrt(pi) (r = |alpha w_xy|, a = |w_z| / r) in float64
    against the kernel on both sides of the surface, |w_z| from 1 down to 1e-6: relative error
    below 5e-7 (measured 3.5e-7), and L >= |w_z| (Lambda >= 0) exactly."""
    rng = np.random.default_rng(11)
    n = 100_000
    z = np.concatenate([rng.uniform(0, 1, n // 2), 10 ** rng.uniform(-6, 0, n // 2)])
    z = z * rng.choice([-1.0, 1.0], n)
    phi = rng.uniform(0, 2 * np.pi, n)
    s = np.sqrt(1 - z**2)
    w = np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1).astype(np.float32)
    value = projected_roughness(h, w, *ab, BECKMANN)
    w = w.astype(np.float64)
    ref = np.abs(w[:, 2]) * (1.0 + 2.0 * smith_lambda(w, *ab, "beckmann"))
    np.testing.assert_allclose(value, ref, rtol=5e-7, atol=0)
    assert np.all(value >= np.abs(w[:, 2]).astype(np.float32))


# ---- the visible slope's CDF ----


def slope_cdf(x: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """C(x) = N(x) / N(a) of kernels/microfacet.h, N(x) = c sqrt(pi) erfc(-x) + s e^{-x^2},
    a = c / s (N(a) = 2 c sqrt(pi) at s = 0)."""

    def n_of(x):
        return c * SQRT_PI * special.erfc(-x) + s * np.exp(-(x**2))

    with np.errstate(divide="ignore"):
        a = np.where(s > 0, c / s, np.inf)
    n_max = np.where(s > 0, n_of(np.minimum(a, 30.0)), 2.0 * c * SQRT_PI)
    return n_of(x) / n_max


def test_visible_slope_inverts_its_cdf(h):
    """x(u) against the float64 CDF on 96 incidences (0 to 89.999 degrees) x 1640 u (19 at
    each end 2^-24 apart, 400 log-spaced to 1e-7 at each end, 801 in between): |C(x) - u| below
    4e-7 (measured 2.3e-7; the former iteration to convergence 2.1e-7), x finite and at most
    the largest visible slope a. u is clamped to [2^-24, 1 - 2^-24] by the kernel."""
    degrees = np.concatenate(
        [np.linspace(0, 85, 86), [0.01, 0.1, 0.5, 86, 87, 88, 89, 89.5, 89.9, 89.99, 89.999]]
    )
    tiny = 2.0**-24 * np.arange(1, 20)
    u = np.concatenate(
        [tiny, np.logspace(-7, -1, 400), np.linspace(0.1, 0.9, 801)]
        + [1 - np.logspace(-1, -7, 400), 1 - tiny]
    ).astype(np.float32)
    theta, uu = np.meshgrid(np.radians(degrees), u, indexing="ij")
    c = np.cos(theta).astype(np.float32)
    s = np.sin(theta).astype(np.float32)
    cs = np.stack([c.ravel(), s.ravel()], axis=1)
    n = cs.shape[0]
    out, buf = h.output(n)
    h.run("beckmann_slopes", n, np.int32(n), h.buffer(cs), h.buffer(uu.ravel()), buf)
    x = h.read(out, buf).astype(np.float64).reshape(uu.shape)
    c64, s64 = c.astype(np.float64), s.astype(np.float64)
    assert np.all(np.isfinite(x))
    with np.errstate(divide="ignore"):
        assert np.all(x <= np.where(s > 0, c / s, np.inf))
    u_clamped = np.clip(uu.astype(np.float64), 2.0**-24, 1 - 2.0**-24)
    error = np.abs(slope_cdf(x, c64, s64) - u_clamped)
    i, j = np.unravel_index(np.argmax(error), error.shape)
    assert error.max() <= 4e-7, (
        f"|C(x) - u| = {error.max():.3g} at theta {degrees[i]} degrees, u {u[j]!r}, x {x[i, j]}"
    )


# ---- sampled visible normals ----

N_CHI2 = 200_000
PHI_O = 0.7  # azimuth of wo, off the tangent axes so that anisotropy shows
# Gauss-Legendre nodes per cell and axis (chi2.py checks them against twice as many)
SUB = 8
# (alpha_u, alpha_v, theta_o in degrees): grazing incidence and high roughness, where the
# slope's CDF is least Gaussian and its density vanishes at the largest slope, and a few
# references nearer the normal
CHI2_CASES = [
    (1.0, 1.0, 89.9),
    (1.0, 1.0, 89.0),
    (1.0, 1.0, 80.0),
    (1.0, 1.0, 45.0),
    (0.5, 0.5, 89.99),
    (0.5, 0.5, 85.0),
    (0.3, 0.3, 89.0),
    (0.2, 0.6, 89.0),
    (0.6, 0.2, 75.0),
    (0.1, 0.1, 60.0),
]


def visible_normals(h, dist: int, au: float, av: float, wo: np.ndarray, u: np.ndarray):
    """(normals h, the L(wo) returned with each) from microfacet_sample_visible_normal."""
    n = len(u)
    hs, hb = h.output((n, 3))
    ls, lb = h.output(n)
    h.run(
        "visible_normals",
        n,
        np.int32(dist),
        np.float32(au),
        np.float32(av),
        h.buffer(np.asarray(wo, dtype=np.float32)),
        np.int32(n),
        h.buffer(np.ascontiguousarray(u, dtype=np.float32)),
        hb,
        lb,
    )
    return h.read(hs, hb).astype(np.float64), h.read(ls, lb)


def vndf_reference(hv: np.ndarray, wo: np.ndarray, au: float, av: float) -> np.ndarray:
    """Beckmann's D_wo(h) = G1(wo) max(0, wo.h) D(h) / wo_z, G1 = 1 / (1 + Lambda(wo)), in
    float64 (tests/bsdf_helpers.py's tan-theta forms)."""
    g1 = 1.0 / (1.0 + smith_lambda(wo[None, :], au, av, "beckmann")[0])
    return g1 * np.maximum(hv @ wo, 0.0) * ndf(hv, au, av, "beckmann") / wo[2]


def wo_frame(wo: np.ndarray) -> np.ndarray:
    """Rows e1, e2, e3 = wo of an orthonormal frame, e1 towards the normal z: in it the edge
    wo.h = 0 of D_wo is the equator, a cell edge of the hemisphere's grid (in the normal's
    frame it crosses cells, and the quadrature misses its kink)."""
    e3 = wo / np.linalg.norm(wo)
    e1 = unit(np.array([0.0, 0.0, 1.0]) - e3[2] * e3)
    return np.stack([e1, np.cross(e3, e1), e3])


def vndf_chi2(h, au, av, theta, seed, pdf_alphas=None):
    """Chi-square of N_CHI2 Beckmann visible normals for wo at theta (azimuth PHI_O) against
    the VNDF of pdf_alphas (default: the sampled ones), on the hemisphere around wo."""
    wo = direction(theta, PHI_O).astype(np.float32).astype(np.float64)
    u = np.random.default_rng(seed).random((N_CHI2, 2), dtype=np.float32)
    hv, _ = visible_normals(h, BECKMANN, au, av, wo, u)
    pa, pv = pdf_alphas or (au, av)
    frame = wo_frame(wo)
    return directions_chi2(
        unit(hv) @ frame.T,
        lambda d: vndf_reference(d @ frame, wo, pa, pv),
        hemisphere=True,
        n_samples=N_CHI2,
        cos_bins=32,
        phi_bins=48,
        sub=SUB,
    )


@pytest.mark.parametrize(("au", "av", "theta"), CHI2_CASES)
def test_visible_normals_follow_the_vndf_chi2(h, au, av, theta):
    """Beckmann visible normals against D_wo(h) (float64), Sidak over the cases: no sample
    outside the hemisphere or where D_wo = 0, none rejected."""
    seed = 300 + CHI2_CASES.index((au, av, theta))
    result = vndf_chi2(h, au, av, theta, seed)
    level = sidak_alpha(0.01, len(CHI2_CASES))
    assert abs(result.total_probability - 1.0) <= 1e-3, result.describe()
    assert result.impossible == 0, result.describe()
    assert result.p_value >= level, f"p < {level:.3g}: {result.describe()}"


@pytest.mark.parametrize(
    ("au", "av", "theta", "wrong"),
    [
        (1.0, 1.0, 89.9, "alpha"),
        (0.5, 0.5, 85.0, "alpha"),
        (0.2, 0.6, 89.0, "swapped"),
        (1.0, 1.0, 80.0, "smaller alpha"),
    ],
)
def test_vndf_chi2_rejects_a_wrong_pdf(h, au, av, theta, wrong):
    """The same samples against the VNDF of alphas 3% larger or smaller, or of the alphas
    swapped, fail the test above."""
    seed = 300 + CHI2_CASES.index((au, av, theta))
    scale = {"alpha": 1.03, "smaller alpha": 0.97}
    alphas = (av, au) if wrong == "swapped" else (scale[wrong] * au, scale[wrong] * av)
    result = vndf_chi2(h, au, av, theta, seed, pdf_alphas=alphas)
    assert result.p_value < sidak_alpha(0.01, len(CHI2_CASES)), result.describe()


@pytest.mark.parametrize("dist", [BECKMANN, GGX])
def test_sampler_returns_the_projected_roughness_of_wo(h, dist):
    """The L(wo) that microfacet_sample_visible_normal returns is microfacet_projected_
    roughness(wo), bit for bit, from the normal to 1e-5 of the horizon, isotropic and not."""
    rng = np.random.default_rng(5)
    for au, av in [(0.3, 0.3), (1.0, 1.0), (0.05, 0.8), (1e-4, 1e-4)]:
        for z in [1.0, 0.7, 0.2, 1e-2, 1e-5]:
            phi = rng.uniform(0, 2 * np.pi)
            s = math.sqrt(1 - z * z)
            wo = np.array([s * math.cos(phi), s * math.sin(phi), z], dtype=np.float32)
            u = rng.random((64, 2), dtype=np.float32)
            hv, l_wo = visible_normals(h, dist, au, av, wo, u)
            expected = projected_roughness(h, wo[None, :], au, av, dist)[0]
            assert np.all(l_wo == np.float32(expected)), (au, av, z, l_wo[:3], expected)
            assert np.all(np.isfinite(hv)) and np.all(hv[:, 2] >= 0.0)
