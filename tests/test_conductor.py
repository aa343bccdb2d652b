"""Conductors (kernels/conductor.cl): complex Fresnel against numpy, GGX sampling against its
pdf (chi-square), reciprocity, energy bounds, a furnace with a known answer, extremes, scene
parsing, the tangent frame, and a statistical cross-check against Mitsuba's roughconductor.

The kernels are driven through bsdf_sample_batch / bsdf_eval_batch (kernels/bsdf.cl). Uniform
inputs come from numpy with fixed seeds, so every run sees the same samples."""

from __future__ import annotations

import math

import harness
import numpy as np
import pytest
from bsdf_helpers import (
    conductor_reference,
    evaluate,
    max_z_between,
    sample,
    smith_lambda,
    uniforms,
    unit,
)
from chi2 import (
    Chi2Result,
    assert_directions_follow_pdf,
    directions_chi2,
    points_chi2,
    sidak_alpha,
)
from scipy.ndimage import binary_dilation

import pyrt
from pyrt import SceneError, layout, metals

NAMED = ["Cu", "Au", "Ag", "Al", "Cr", "stainless"]

# Materials of the test program, by index in the scene's material list.
MATERIALS: list[dict] = []


def _material(entry: dict) -> int:
    MATERIALS.append({"name": f"m{len(MATERIALS)}", **entry})
    return len(MATERIALS) - 1


MIRROR_OF = {name: _material({"type": "conductor", "material": name}) for name in NAMED}
EXTREME_IOR = [(1.0, 0.0), (1.0, 100.0), (0.2, 0.0), (1.5, 3.0), (0.0, 1.0)]
MIRROR_EXTREME = {
    ek: _material({"type": "conductor", "eta": ek[0], "k": ek[1]}) for ek in EXTREME_IOR
}
ISO_ALPHAS = [0.001, 0.01, 0.1, 0.5, 1.0]
ANISO_ALPHAS = [(0.01, 0.3), (0.5, 0.05), (0.001, 0.1)]
ALPHA_PAIRS = [(a, a) for a in ISO_ALPHAS] + ANISO_ALPHAS
# F = 1 exactly (eta 0, k 1): the sampling tests see the bare GGX lobe.
ROUGH_WHITE = {
    ab: _material({"type": "rough conductor", "alpha u": ab[0], "alpha v": ab[1]})
    for ab in ALPHA_PAIRS + [(1e-4, 1e-4), (1e-4, 1.0), (0.2, 0.4)]
}
ROUGH_GOLD = {
    ab: _material({"type": "rough conductor", "material": "Au", "alpha u": ab[0], "alpha v": ab[1]})
    for ab in [(0.2, 0.2), (0.05, 0.4)]
}
# The slope-space chi-square's negative check: both alphas 5% too large.
WRONG_ALPHA_SCALE = 1.05
ROUGH_WHITE_WRONG = {
    ab: _material(
        {
            "type": "rough conductor",
            "alpha u": WRONG_ALPHA_SCALE * ab[0],
            "alpha v": WRONG_ALPHA_SCALE * ab[1],
        }
    )
    for ab in ANISO_ALPHAS
}
ROUGH_K100 = {
    a: _material({"type": "rough conductor", "eta": 1.0, "k": 100.0, "alpha": a})
    for a in (0.001, 0.01)
}
ROUGH_EXTREME = {
    (a, ek): _material({"type": "rough conductor", "eta": ek[0], "k": ek[1], "alpha": a})
    for a in (1e-4, 1.0)
    for ek in EXTREME_IOR
}

# The Beckmann distribution, F = 1 (eta 0, k 1); "blinn" is Beckmann too (pyrt/materials.py).
BECKMANN_PAIRS = [(a, a) for a in (0.01, 0.1, 0.5, 1.0)] + [(0.2, 0.4), (0.05, 0.3)]
ROUGH_BECKMANN = {
    ab: _material(
        {
            "type": "rough conductor",
            "distribution": "beckmann",
            "eta": 0.0,
            "k": 1.0,
            "alpha u": ab[0],
            "alpha v": ab[1],
        }
    )
    for ab in BECKMANN_PAIRS + [(1e-4, 1e-4), (1e-4, 1.0)]
}
ROUGH_GOLD_BECKMANN = _material(
    {"type": "rough conductor", "distribution": "beckmann", "material": "Au", "alpha": 0.3}
)

THETAS = [0.0, 30.0, 60.0, 80.0, 89.9]  # incident angles, degrees
PHI_O = 0.7  # azimuth of wo, away from the tangent axes so anisotropy shows


@pytest.fixture(scope="module")
def h() -> harness.Harness:
    scene = harness.scene_from_dict(
        {
            "camera": {"resolution": [4, 4]},
            "materials": MATERIALS,
            "surfaces": [{"type": "sphere", "material": "m0"}],
        }
    )
    flat = harness.flatten(scene)
    assert {"HAS_MAT_CONDUCTOR", "HAS_MAT_ROUGH_CONDUCTOR"} <= flat.flags
    return harness.harness(flat)


def direction(theta_deg: float, phi: float = PHI_O) -> np.ndarray:
    t = math.radians(theta_deg)
    return np.array([math.sin(t) * math.cos(phi), math.sin(t) * math.sin(phi), math.cos(t)])


# ---- numpy references (float64, textbook forms, independent of the kernel's algebra) ----


def fresnel_complex(cos_i: np.ndarray, eta: float, k: float) -> np.ndarray:
    """Unpolarized reflectance of a conductor n = eta + i k from the complex Fresnel equations."""
    n = complex(eta, k)
    cos_i = np.asarray(cos_i, dtype=np.complex128)
    cos_t = np.sqrt(1.0 - (1.0 - cos_i**2) / n**2)
    rs = (cos_i - n * cos_t) / (cos_i + n * cos_t)
    rp = (n * cos_i - cos_t) / (n * cos_i + cos_t)
    return 0.5 * (np.abs(rs) ** 2 + np.abs(rp) ** 2)


def ggx_reference(wo: np.ndarray, wi: np.ndarray, au: float, av: float) -> tuple:
    """(f cos theta_i, pdf of visible-normal sampling) with F = 1, from D, Lambda and G1 in
    their tan-theta forms (Heitz 2014)."""
    h = unit(wo + wi)
    cos2 = h[:, 2] ** 2
    tan2 = (h[:, 0] ** 2 + h[:, 1] ** 2) / cos2
    cos_phi2 = h[:, 0] ** 2 / np.maximum(h[:, 0] ** 2 + h[:, 1] ** 2, 1e-300)
    e = tan2 * (cos_phi2 / au**2 + (1.0 - cos_phi2) / av**2)
    d = 1.0 / (np.pi * au * av * cos2**2 * (1.0 + e) ** 2)

    def lam(w):
        tan2_w = (w[:, 0] ** 2 + w[:, 1] ** 2) / w[:, 2] ** 2
        c2 = w[:, 0] ** 2 / np.maximum(w[:, 0] ** 2 + w[:, 1] ** 2, 1e-300)
        a2 = c2 * au**2 + (1.0 - c2) * av**2
        return 0.5 * (-1.0 + np.sqrt(1.0 + a2 * tan2_w))

    lo, li = lam(wo), lam(wi)
    g2 = 1.0 / (1.0 + lo + li)
    g1 = 1.0 / (1.0 + lo)
    f_cos = d * g2 / (4.0 * wo[:, 2])
    wo_h = np.sum(wo * h, axis=1)
    pdf = g1 * wo_h * d / wo[:, 2] / (4.0 * wo_h)
    ok = (wo[:, 2] > 0) & (wi[:, 2] > 0)
    return np.where(ok, f_cos, 0.0), np.where(ok, pdf, 0.0)


def random_hemisphere(n: int, seed: int, min_cos: float = 0.02) -> np.ndarray:
    rng = np.random.default_rng(seed)
    z = rng.uniform(min_cos, 1.0, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    s = np.sqrt(1 - z**2)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)


# ---- Fresnel ----


@pytest.mark.parametrize("name", NAMED)
def test_fresnel_matches_complex_equations(h, name):
    eta, k = metals.lookup(name)
    cos_i = np.concatenate([np.linspace(0.0, 1.0, 201), [1e-6, 1e-4, 1e-3]])
    wo = np.stack([np.sqrt(1 - cos_i**2), np.zeros_like(cos_i), cos_i], axis=1)
    # the smooth conductor's sample weight is tint * F(cos theta_o)
    out = sample(h, MIRROR_OF[name], wo, uniforms(len(cos_i), 1))
    ok = cos_i > 0
    expected = np.stack([fresnel_complex(cos_i, eta[c], k[c]) for c in range(3)], axis=1)
    np.testing.assert_allclose(out["weight"][ok], expected[ok], atol=2e-6, rtol=1e-5)
    mirror = np.stack([-wo[:, 0], -wo[:, 1], wo[:, 2]], axis=1)
    np.testing.assert_allclose(out["wi"][ok], mirror[ok], atol=1e-6)


@pytest.mark.parametrize("eta_k", EXTREME_IOR)
def test_fresnel_extreme_ior(h, eta_k):
    cos_i = np.concatenate([np.linspace(1e-6, 1.0, 101), [1e-6, 1e-5]])
    wo = np.stack([np.sqrt(1 - cos_i**2), np.zeros_like(cos_i), cos_i], axis=1)
    out = sample(h, MIRROR_EXTREME[eta_k], wo, uniforms(len(cos_i), 2))
    assert np.all(np.isfinite(out["weight"]))
    expected = fresnel_complex(cos_i, *eta_k)
    np.testing.assert_allclose(out["weight"][:, 1], expected, atol=2e-5, rtol=1e-4)


# ---- GGX against the textbook formulas ----


@pytest.mark.parametrize("ab", ALPHA_PAIRS)
def test_eval_and_pdf_match_reference(h, ab):
    wo = random_hemisphere(4000, 3)
    wi = random_hemisphere(4000, 4)
    pdf, f_cos = evaluate(h, ROUGH_WHITE[ab], wo, wi)
    ref_f, ref_pdf = ggx_reference(wo, wi, *ab)
    # float32 kernels: relative error grows with the slope of D (1/alpha) in the far tail
    np.testing.assert_allclose(f_cos[:, 0], ref_f, rtol=2e-3, atol=1e-30)
    np.testing.assert_allclose(pdf, ref_pdf, rtol=2e-3, atol=1e-30)


@pytest.mark.parametrize("ab", ALPHA_PAIRS)
@pytest.mark.parametrize("theta", THETAS)
def test_sample_weight_pdf_and_eval_agree(h, ab, theta):
    out = sample(h, ROUGH_WHITE[ab], direction(theta), uniforms(20000, 5))
    ok = out["pdf"] > 0
    assert ok.mean() > 0.2
    # the pdf returned by sampling is the pdf the integrator evaluates for MIS
    np.testing.assert_allclose(out["eval_pdf"][ok], out["pdf"][ok], rtol=1e-6)
    # weight = f cos / pdf, and with F = 1 it is G2 / G1 <= 1
    np.testing.assert_allclose(out["weight"][ok], out["eval"][ok] / out["pdf"][ok, None], rtol=2e-3)
    assert out["weight"].max() <= 1.0 + 1e-6


# ---- chi-square: sampling against the GGX visible-normal pdf ----

# (alpha_u, alpha_v), theta, phi of wo. Isotropic lobes and a mildly anisotropic one at an
# azimuth between its axes are tested on LobeWarp (pole = the normal); strongly anisotropic
# lobes on SideWarp, with wo in the plane of one of their axes (phi 0: the tangent, alpha_u,
# lies in the plane of incidence; phi pi / 2: alpha_v does).
CHI2_CASES = [((a, a), t, PHI_O) for a in ISO_ALPHAS for t in THETAS] + [
    ((0.2, 0.4), t, PHI_O) for t in THETAS
]
HALF_PI = 0.5 * math.pi
# Strongly anisotropic lobes on SideWarp. Covered: the wide axis in the plane of incidence at
# every angle (for (0.5, 0.05) up to 80 degrees), and (0.5, 0.05) with its wide axis across
# the plane from 30 to 89.9 degrees. SideWarp does not resolve (quadrature errors of several
# sigma: a lobe wide across the plane and thin in it bends towards the horizon as it spreads,
# which a warp along the two axes does not follow) (0.01, 0.3) and (0.001, 0.1) with the wide
# axis across, (0.5, 0.05) in-plane at 89.9 and across at 0 degrees: SLOPE_CASES tests those
# in the slope space of the half vector (SlopeWarp), against the kernel's own pdf.
SIDE_CASES = (
    [((0.01, 0.3), t, HALF_PI) for t in THETAS]
    + [((0.001, 0.1), t, HALF_PI) for t in THETAS]
    + [((0.5, 0.05), t, 0.0) for t in THETAS[:4]]
    + [((0.5, 0.05), t, HALF_PI) for t in THETAS[1:]]
)
N_CHI2 = 100_000


class CauchyMap:
    """x' = truncated Cauchy CDF on [0, 1], centred on c with scale s (closed-form inverse)."""

    def __init__(self, c: float, s: float) -> None:
        self.c, self.s = c, s
        self.lo, self.hi = math.atan(-c / s), math.atan((1.0 - c) / s)

    def forward(self, x: np.ndarray) -> np.ndarray:
        return (np.arctan((x - self.c) / self.s) - self.lo) / (self.hi - self.lo)

    def inverse(self, xp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.tan(self.lo + xp * (self.hi - self.lo))
        return self.c + self.s * t, 1.0 / ((self.hi - self.lo) * self.s * (1.0 + t * t))


class LogMap:
    """x' = log(1 + x / eps) / log(1 + 1 / eps): every decade of x above eps gets the same
    share of the grid (a lobe pressed against the horizon at grazing incidence)."""

    def __init__(self, eps: float) -> None:
        self.eps, self.norm = eps, math.log1p(1.0 / eps)

    def forward(self, x: np.ndarray) -> np.ndarray:
        return np.log1p(x / self.eps) / self.norm

    def inverse(self, xp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = self.eps * np.expm1(xp * self.norm)
        return x, 1.0 / ((x + self.eps) * self.norm)


# Azimuth warp: the lobe's wrapped Cauchy, the same at the opposite azimuth (a lobe reaching
# over the pole), and a uniform floor, so the density never falls below 0.1 / (2 pi).
PHI_SHARES = (0.6, 0.3, 0.1)


class LobeWarp:
    """A smooth bijection of the hemisphere that spreads a peaked lobe over the whole grid, in
    (x = cos theta, phi) coordinates: x' = G(x) (CauchyMap or LogMap, G(0) = 0, G(1) = 1);
    phi' = 2 pi W(phi; x), the CDF of a wrapped Cauchy centred on the lobe's azimuth, whose
    concentration rho(x) = exp(-gamma(x)) may depend on x (near the horizon a grazing lobe
    narrows in azimuth), mixed with the same at the opposite azimuth (a lobe may reach over
    the pole) and a uniform share (PHI_SHARES). x' depends on x alone, so the horizon x = 0,
    where the GGX lobe is cut off, stays a grid edge and the pdf is smooth inside every cell.
    The Jacobian d omega' / d omega = G'(x) d phi' / d phi is triangular; chi-square on the
    warped samples tests the original ones, since the map is a bijection."""

    def __init__(self, x_map, phi_center: float, gamma) -> None:
        self.x_map, self.mu, self.gamma = x_map, phi_center, gamma

    def _c(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rho = np.exp(-np.minimum(self.gamma(x), 50.0))
        return rho, (1.0 - rho) / (1.0 + rho)

    def forward(self, d: np.ndarray) -> np.ndarray:
        x = np.clip(d[:, 2], 0.0, 1.0)
        phi = np.arctan2(d[:, 1], d[:, 0])
        _, c = self._c(x)
        dphi = np.mod(phi - self.mu + np.pi, 2.0 * np.pi) - np.pi
        u = self._phi_cdf(dphi, c)
        return _direction_from(np.clip(self.x_map.forward(x), 0.0, 1.0), 2.0 * np.pi * u)

    @staticmethod
    def _wrapped_cdf(dphi: np.ndarray, c: np.ndarray) -> np.ndarray:
        """CDF on [-pi, pi) of a wrapped Cauchy centred on 0, c = (1 - rho) / (1 + rho)."""
        return 0.5 + np.arctan(np.tan(0.5 * dphi) / c) / np.pi

    def _phi_cdf(self, dphi: np.ndarray, c: np.ndarray) -> np.ndarray:
        # the opposite peak's CDF: its mass from -pi to dphi is that of the centred one from 0
        # to dphi + pi (taken modulo the full turn)
        back = self._wrapped_cdf(np.mod(dphi + 2.0 * np.pi, 2.0 * np.pi) - np.pi, c)
        back = np.where(dphi >= 0.0, back + 0.5, back - 0.5)
        return (
            PHI_SHARES[0] * self._wrapped_cdf(dphi, c)
            + PHI_SHARES[1] * back
            + PHI_SHARES[2] * (dphi + np.pi) / (2.0 * np.pi)
        )

    def _phi_density(self, dphi: np.ndarray, rho: np.ndarray) -> np.ndarray:
        def wrapped(d):
            return (1.0 - rho**2) / (2.0 * np.pi * (1.0 + rho**2 - 2.0 * rho * np.cos(d)))

        return (
            PHI_SHARES[0] * wrapped(dphi)
            + PHI_SHARES[1] * wrapped(dphi + np.pi)
            + PHI_SHARES[2] / (2.0 * np.pi)
        )

    def inverse(self, dp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(original directions, Jacobian d omega' / d omega) at warped directions."""
        xp = np.clip(dp[:, 2], 0.0, 1.0)
        u = np.mod(np.arctan2(dp[:, 1], dp[:, 0]), 2.0 * np.pi) / (2.0 * np.pi)
        x, g_prime = self.x_map.inverse(xp)
        x = np.clip(x, 0.0, 1.0)
        rho, c = self._c(x)
        lo, hi = np.full_like(u, -np.pi), np.full_like(u, np.pi)
        for _ in range(30):  # the mixture's CDF has no closed-form inverse: bisection
            mid = 0.5 * (lo + hi)
            below = self._phi_cdf(mid, c) < u
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        dphi = 0.5 * (lo + hi)
        p_phi = self._phi_density(dphi, rho)
        return _direction_from(x, self.mu + dphi), g_prime * 2.0 * np.pi * p_phi


def _direction_from(cos_theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    sin_theta = np.sqrt(np.maximum(0.0, 1.0 - cos_theta**2))
    return np.stack([sin_theta * np.cos(phi), sin_theta * np.sin(phi), cos_theta], axis=-1)


class IntervalCauchy:
    """t' = CDF on [lo, hi] of a Cauchy centred on c with scale s, and its inverse."""

    def __init__(self, lo: float, hi: float, c, s) -> None:
        self.c, self.s = c, s
        self.a, self.b = np.arctan((lo - c) / s), np.arctan((hi - c) / s)

    def forward(self, t: np.ndarray) -> np.ndarray:
        return (np.arctan((t - self.c) / self.s) - self.a) / (self.b - self.a)

    def inverse(self, tp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(t, dt'/dt at t)."""
        q = np.tan(self.a + tp * (self.b - self.a))
        return self.c + self.s * q, 1.0 / ((self.b - self.a) * self.s * (1.0 + q * q))


class SideWarp:
    """Spherical coordinates whose pole is the axis across the plane of incidence: a = wi .
    e_across in [-1, 1] and psi = atan2(wi_z, wi . e_in) in [0, pi] (d omega = da dpsi). The
    horizon is psi = 0 and psi = pi, so it stays a grid edge, and the lobe sits on the equator,
    far from the singular pole, with its in-plane and across extents along the two axes
    (anisotropic lobes whose axes lie in and across the plane of incidence). psi' = a Cauchy
    CDF around the mirror direction psi_r = pi / 2 - theta (scale 2 alpha_in), then a' = a
    Cauchy CDF around 0 whose scale 2 alpha_across (wo.h) follows psi (wo.h = cos of half the
    angle from wo: the lobe narrows towards grazing reflections). The helper sees the
    direction with cos theta = 2 a' - 1 and phi = 2 pi psi'; d omega' / d omega =
    4 pi (da'/da) (dpsi'/dpsi)."""

    def __init__(self, theta_deg: float, phi: float, alpha_in: float, alpha_across: float):
        t = math.radians(theta_deg)
        self.e_in = -np.array([math.cos(phi), math.sin(phi), 0.0])
        self.e_across = np.array([-math.sin(phi), math.cos(phi), 0.0])
        self.psi_o = 0.5 * math.pi + t
        self.alpha_across = alpha_across
        self.psi_map = IntervalCauchy(0.0, math.pi, 0.5 * math.pi - t, 2.0 * alpha_in)

    def _a_given_psi(self, psi: np.ndarray) -> IntervalCauchy:
        wo_h = np.cos(0.5 * (self.psi_o - psi))
        return IntervalCauchy(-1.0, 1.0, 0.0, 2.0 * self.alpha_across * wo_h + 1e-9)

    def forward(self, d: np.ndarray) -> np.ndarray:
        a = np.clip(d @ self.e_across, -1.0, 1.0)
        psi = np.arctan2(np.maximum(d[:, 2], 0.0), d @ self.e_in)
        psi_p, a_p = self.psi_map.forward(psi), self._a_given_psi(psi).forward(a)
        return _direction_from(np.clip(2.0 * a_p - 1.0, -1.0, 1.0), 2.0 * np.pi * psi_p)

    def inverse(self, dp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a_p = 0.5 * (np.clip(dp[:, 2], -1.0, 1.0) + 1.0)
        psi_p = np.mod(np.arctan2(dp[:, 1], dp[:, 0]), 2.0 * np.pi) / (2.0 * np.pi)
        psi, dpsi = self.psi_map.inverse(psi_p)
        a, da = self._a_given_psi(psi).inverse(a_p)
        a = np.clip(a, -1.0, 1.0)
        r = np.sqrt(np.maximum(1.0 - a * a, 0.0))
        n = np.array([0.0, 0.0, 1.0])
        d = (
            a[:, None] * self.e_across
            + (r * np.cos(psi))[:, None] * self.e_in
            + (r * np.sin(psi))[:, None] * n
        )
        return d, 4.0 * np.pi * da * dpsi


def lobe_warp(ab: tuple[float, float], theta_deg: float, phi: float) -> LobeWarp:
    """The warp for the lobe around the mirror direction of direction(theta_deg, phi). A half
    vector tilted by dx along the plane of incidence and dy across it reflects wo to wi with
    wi_z ~ cos(theta) + 2 sin(theta) dx and wi_across ~ 2 (wo.h) dy: the lobe spans
    2 alpha_in sin(theta) + 2 alpha_in^2 in cos theta and 2 alpha_across (cos(theta) +
    alpha_in) / sin(theta) in azimuth. At grazing incidence wo.h ~ (wi_z + cos(theta)) / 2,
    so the azimuthal width shrinks towards the horizon: a wedge, warped with LogMap in x and
    a width proportional to x + cos(theta)."""
    au, av = ab
    sin_t = math.sin(math.radians(theta_deg))
    cos_t = math.cos(math.radians(theta_deg))
    if au == av or phi in (0.0, 0.5 * math.pi):
        alpha_in, alpha_across = (au, av) if phi == 0.0 or au == av else (av, au)
    else:
        alpha_in = alpha_across = min(au, av)

    def gamma(x: np.ndarray) -> np.ndarray:
        # wi_across ~ (wi_z + cos(theta) + 2 alpha_in) alpha_across, over the radius sin(theta_i)
        # of the circle of azimuths at wi_z = x: wide towards the pole, narrow at the horizon
        sin_i = np.maximum(np.sqrt(np.maximum(1.0 - x**2, 0.0)), 1e-12)
        return alpha_across * (x + cos_t + 2.0 * alpha_in) / sin_i

    if theta_deg >= 89.0:
        return LobeWarp(LogMap(0.5 * cos_t), phi + math.pi, gamma)
    scale = 2.0 * alpha_in * sin_t + 2.0 * alpha_in**2
    return LobeWarp(CauchyMap(cos_t, scale), phi + math.pi, gamma)


@pytest.mark.parametrize(("ab", "theta", "phi"), CHI2_CASES)
def test_sampling_follows_pdf_chi2(h, ab, theta, phi):
    """Sampled directions against the GGX visible-normal pdf, Pearson's chi-square with a
    Sidak-corrected level over all cases, on the hemisphere warped by LobeWarp so that a grid
    of 20 x 40 cells resolves lobes from alpha 0.001 to 1 at incident angles up to 89.9
    degrees. Rejected samples (reflected below the horizon) are a cell of their own, expected
    n * (1 - integral of the pdf).

    The expected density is the float64 reference (ggx_reference), not the kernel's float32
    pdf: at 89.9 degrees and alpha 0.001 the pdf changes by percents between neighbouring
    float32 directions (h = normalize(wo + wi) cancels), which is noise to the quadrature.
    That the kernel's pdf is this pdf, and is what sampling reports, is tested above."""
    au, av = ab
    material = ROUGH_WHITE[ab]
    wo = direction(theta, phi)
    warp = lobe_warp(ab, theta, phi)
    out = sample(h, material, wo, uniforms(N_CHI2, 6))
    ok = out["pdf"] > 0
    warped = warp.forward(unit(out["wi"][ok]))

    def pdf_warped(dp: np.ndarray) -> np.ndarray:
        d, jacobian = warp.inverse(dp)
        _, pdf = ggx_reference(np.broadcast_to(wo, d.shape), d, au, av)
        return np.where(jacobian > 0, pdf / np.maximum(jacobian, 1e-300), 0.0)

    assert_directions_follow_pdf(
        warped,
        pdf_warped,
        n_tests=len(CHI2_CASES),
        hemisphere=True,
        n_samples=N_CHI2,
        cos_bins=20,
        phi_bins=40,
        sub=8,
        what=f"GGX samples, alpha {ab}, theta {theta}",
    )


# ---- Beckmann ----


@pytest.mark.parametrize("ab", BECKMANN_PAIRS)
def test_beckmann_eval_and_pdf_match_reference(h, ab):
    """The Beckmann rough conductor (F = 1) against D, Lambda (exact, with erf) and G1 in
    their tan-theta forms (tests/bsdf_helpers.py), to the float32 kernels' precision."""
    wo = random_hemisphere(4000, 3)
    wi = random_hemisphere(4000, 4)
    # half of the pairs with wi drawn by the sampler, so that narrow lobes are evaluated too
    drawn = sample(h, ROUGH_BECKMANN[ab], wo[2000:], uniforms(2000, 4))
    ok = drawn["pdf"] > 0
    wi[2000:][ok] = drawn["wi"][ok]
    wi = wi.astype(np.float32).astype(np.float64)
    pdf, f_cos = evaluate(h, ROUGH_BECKMANN[ab], wo, wi)
    ref_f, ref_pdf = conductor_reference(wo, wi, *ab, "beckmann")
    assert np.count_nonzero(ref_f > 1e-3) > 1000
    np.testing.assert_allclose(f_cos[:, 0], ref_f, rtol=2e-3, atol=1e-30)
    np.testing.assert_allclose(pdf, ref_pdf, rtol=2e-3, atol=1e-30)


def test_microfacet_reference_ggx_is_the_tan_theta_reference():
    """The shared helper's GGX terms are those of ggx_reference (the Beckmann tests use the
    helper's other branch)."""
    wo, wi = random_hemisphere(2000, 5), random_hemisphere(2000, 6)
    for ab in [(0.1, 0.1), (0.05, 0.4)]:
        np.testing.assert_allclose(
            conductor_reference(wo, wi, *ab, "ggx"), ggx_reference(wo, wi, *ab), rtol=1e-12
        )


@pytest.mark.parametrize("ab", BECKMANN_PAIRS + [(1e-4, 1e-4), (1e-4, 1.0)])
@pytest.mark.parametrize("theta", THETAS)
def test_beckmann_sample_weight_pdf_and_eval_agree(h, ab, theta):
    out = sample(h, ROUGH_BECKMANN[ab], direction(theta), uniforms(20000, 5))
    ok = out["pdf"] > 0
    assert ok.mean() > 0.2
    np.testing.assert_allclose(out["eval_pdf"][ok], out["pdf"][ok], rtol=1e-6)
    np.testing.assert_allclose(out["weight"][ok], out["eval"][ok] / out["pdf"][ok, None], rtol=2e-3)
    assert out["weight"].max() <= 1.0 + 1e-6  # G2 / G1 with F = 1
    assert np.all(np.isfinite(out["weight"])) and np.all(out["pdf"] >= 0)


BECKMANN_CHI2_CASES = [((a, a), t, PHI_O) for a in (0.01, 0.1, 0.5, 1.0) for t in THETAS] + [
    ((0.2, 0.4), t, PHI_O) for t in THETAS
]


def beckmann_chi2(h, ab, theta, phi, dist: str, seed: int) -> Chi2Result:
    """Beckmann samples against the reference pdf of distribution dist, on LobeWarp's grid."""
    wo = direction(theta, phi)
    out = sample(h, ROUGH_BECKMANN[ab], wo, uniforms(N_CHI2, seed))
    ok = out["pdf"] > 0
    warp = lobe_warp(ab, theta, phi)
    warped = warp.forward(unit(out["wi"][ok]))

    def pdf_warped(dp: np.ndarray) -> np.ndarray:
        d, jacobian = warp.inverse(dp)
        _, pdf = conductor_reference(np.broadcast_to(wo, d.shape), d, *ab, dist)
        return np.where(jacobian > 0, pdf / np.maximum(jacobian, 1e-300), 0.0)

    # 12 nodes per cell and axis (GGX's test takes 8): at 89.9 degrees Beckmann's lobe falls
    # off faster than LobeWarp's Cauchy maps, and 8 miss the 0.1-sigma bound of chi2.py
    return directions_chi2(
        warped, pdf_warped, hemisphere=True, n_samples=N_CHI2, cos_bins=20, phi_bins=40, sub=12
    )


@pytest.mark.parametrize(("ab", "theta", "phi"), BECKMANN_CHI2_CASES)
def test_beckmann_sampling_follows_pdf_chi2(h, ab, theta, phi):
    """Beckmann visible-normal sampling (kernels/microfacet.h: the slope's CDF inverted by
    a bracketed Newton iteration) against the reference pdf, as test_sampling_follows_pdf_chi2
    does for GGX (Sidak over these cases)."""
    seed = 200 + BECKMANN_CHI2_CASES.index((ab, theta, phi))
    result = beckmann_chi2(h, ab, theta, phi, "beckmann", seed)
    level = sidak_alpha(0.01, len(BECKMANN_CHI2_CASES))
    assert result.total_probability <= 1.0 + 1e-3, result.describe()
    assert result.impossible == 0, result.describe()
    assert result.p_value >= level, f"p < {level:.3g}: {result.describe()}"


@pytest.mark.parametrize(("ab", "theta"), [((0.5, 0.5), 30.0), ((0.1, 0.1), 60.0)])
def test_beckmann_chi2_rejects_the_ggx_pdf(h, ab, theta):
    """The same Beckmann samples against GGX's pdf of the same alpha fail the test above."""
    result = beckmann_chi2(h, ab, theta, PHI_O, "ggx", 200)
    assert result.p_value < sidak_alpha(0.01, len(BECKMANN_CHI2_CASES)), result.describe()


def test_blinn_and_beckmann_parse_to_beckmann():
    for name in ("beckmann", "Beckmann", "blinn"):
        m = harness.material_of({"type": "rough conductor", "distribution": name, "roughness": 0.5})
        assert m.distribution == layout.MICROFACET_BECKMANN and m.alpha_u == 0.25
    m = harness.material_of({"type": "rough conductor", "roughness": 0.5})
    assert m.distribution == layout.MICROFACET_GGX


def test_beckmann_matches_mitsuba_roughconductor_eval():
    """Mitsuba 3's roughconductor (Beckmann, gold) on direction pairs: pyrt's f cos over the
    reference's height-correlated G2 against Mitsuba's f cos over its own G (Mitsuba uses the
    separable G1 G1 with Walter's rational fit of Beckmann's G1, pyrt the exact
    height-correlated term; the rest, D and the complex Fresnel term, must agree), to the
    float32 renderers' precision (rtol 2e-3). Negative control: Mitsuba with alpha 0.33 for
    pyrt's 0.3 differs by more than that."""
    import mitsuba as mi

    mi.set_variant("scalar_rgb")  # whatever variant earlier tests left set
    eta, k = metals.lookup("Au")
    wo, wi = random_hemisphere(1500, 21, min_cos=0.05), random_hemisphere(1500, 22, min_cos=0.05)
    wo, wi = wo.astype(np.float32).astype(np.float64), wi.astype(np.float32).astype(np.float64)
    scene = harness.scene_from_dict(
        {
            "camera": {"resolution": [4, 4]},
            "materials": [
                {
                    "name": "gold",
                    "type": "rough conductor",
                    "distribution": "beckmann",
                    "material": "Au",
                    "alpha": 0.3,
                }
            ],
            "surfaces": [{"type": "sphere", "material": "gold"}],
        }
    )
    hh = harness.harness(scene)
    _, f_cos = evaluate(hh, 0, wo, wi)
    h_vec = unit(wo + wi)
    lam = [smith_lambda(w, 0.3, 0.3, "beckmann") for w in (wo, wi)]
    pyrt_free = f_cos[:, 1] * (1.0 + lam[0] + lam[1])  # f cos / G2

    def mitsuba_free(alpha: float) -> np.ndarray:
        bsdf = mi.load_dict(
            {
                "type": "roughconductor",
                "distribution": "beckmann",
                "alpha": alpha,
                "eta": {"type": "rgb", "value": [float(c) for c in eta]},
                "k": {"type": "rgb", "value": [float(c) for c in k]},
            }
        )
        dist = mi.MicrofacetDistribution(mi.MicrofacetType.Beckmann, alpha, alpha, True)
        ctx, si = mi.BSDFContext(), mi.SurfaceInteraction3f()
        out = np.zeros(len(wo))
        for i in range(len(wo)):
            si.wi = mi.Vector3f(*wo[i])
            value = bsdf.eval(ctx, si, mi.Vector3f(*wi[i]))[1]
            g = dist.G(si.wi, mi.Vector3f(*wi[i]), mi.Vector3f(*h_vec[i]))
            out[i] = value / g if g > 0 else 0.0
        return out

    ref = mitsuba_free(0.3)
    big = ref > 1e-6 * ref.max()
    assert big.sum() > 500
    rel = np.abs(pyrt_free[big] - ref[big]) / ref[big]
    assert rel.max() < 2e-3, rel.max()
    wrong = mitsuba_free(0.33)
    assert np.median(np.abs(pyrt_free[big] - wrong[big]) / wrong[big]) > 2e-3


# ---- reciprocity, energy, extremes ----


@pytest.mark.parametrize(
    "material",
    [
        ROUGH_WHITE[(0.1, 0.1)],
        ROUGH_WHITE[(0.01, 0.3)],
        ROUGH_GOLD[(0.2, 0.2)],
        ROUGH_GOLD[(0.05, 0.4)],
    ],
)
def test_reciprocity(h, material):
    wo = random_hemisphere(5000, 11)
    wi = random_hemisphere(5000, 12)
    _, f_cos_1 = evaluate(h, material, wo, wi)
    _, f_cos_2 = evaluate(h, material, wi, wo)
    f1 = f_cos_1 / wi[:, 2:3]
    f2 = f_cos_2 / wo[:, 2:3]
    np.testing.assert_allclose(f1, f2, rtol=1e-4, atol=1e-30)
    assert np.all(f1 > 0)


ALBEDO_THETAS = [0.0, 45.0, 70.0, 85.0, 89.0]


@pytest.mark.parametrize("ab", ALPHA_PAIRS)
def test_directional_albedo_at_most_one(h, ab):
    """With F = 1, a sample's weight is G2 / G1 <= 1, so the albedo (its mean) is too."""
    n = 100_000
    for theta in ALBEDO_THETAS:
        out = sample(h, ROUGH_WHITE[ab], direction(theta), uniforms(n, 13))
        w = out["weight"][:, 0]  # rejected samples count as 0
        assert w.max() <= 1.0 + 1e-6
        mean, sigma = w.mean(), w.std(ddof=1) / math.sqrt(n)
        assert mean <= 1.0 + 1e-6 and mean > 0.0, (theta, mean, sigma)


@pytest.mark.parametrize("alpha", [0.001, 0.01])
def test_albedo_close_to_one_for_smooth_strong_metal(h, alpha):
    """k = 100 makes F > 0.9996 at every angle; small alpha loses almost nothing to masking,
    so the albedo is within a few 1e-3 of 1 (0.4% lower bound below 80 degrees)."""
    n = 100_000
    for theta in [0.0, 30.0, 60.0, 80.0]:
        out = sample(h, ROUGH_K100[alpha], direction(theta), uniforms(n, 14))
        w = out["weight"]
        assert np.all(w <= 1.0 + 1e-6)
        mean = w.mean(axis=0)
        sigma = w.std(axis=0, ddof=1) / math.sqrt(n)
        assert np.all(mean <= 1.0 + 1e-6)
        assert np.all(mean > 0.996 - 5 * sigma), (theta, mean)


@pytest.mark.parametrize("case", list(ROUGH_EXTREME) + ["smooth"])
def test_extremes_are_finite(h, case):
    """alpha 1e-4 and 1, cos theta down to 1e-6, k = 0 and 100, eta = 1: finite values,
    weights within [0, 1] (F <= 1 and G2 <= G1), pdfs >= 0."""
    cos_o = np.array([1.0, 0.5, 1e-2, 1e-4, 1e-6])
    materials = (list(MIRROR_EXTREME.values()) if case == "smooth" else [ROUGH_EXTREME[case]]) + (
        [ROUGH_WHITE[(1e-4, 1e-4)], ROUGH_WHITE[(1e-4, 1.0)]] if case == "smooth" else []
    )
    for material in materials:
        for c in cos_o:
            wo = np.array([math.sqrt(1 - c * c), 0.0, c])
            out = sample(h, material, wo, uniforms(5000, 15))
            for key, value in out.items():
                assert np.all(np.isfinite(value)), (material, c, key)
            assert np.all(out["weight"] >= 0) and np.all(out["weight"] <= 1.0 + 1e-5)
            assert np.all(out["pdf"] >= 0)
            wi = random_hemisphere(2000, 16, min_cos=0.0)
            wi[:5, 2] = [1e-6, 1e-5, 0.0, 1e-6, 1.0]
            wi[:5] = unit(wi[:5])
            pdf, f = evaluate(h, material, wo, wi)
            assert np.all(np.isfinite(pdf)) and np.all(np.isfinite(f)), (material, c)
            assert np.all(pdf >= 0) and np.all(f >= 0)


# ---- furnace: a sphere of F = 1 under a uniform sky of radiance 1 ----


def furnace_scene(material: dict, size: int = 32) -> dict:
    return {
        "camera": {
            "transform": {"from": [0, 0, 4], "at": [0, 0, 0], "up": [0, 1, 0]},
            "vertical fov": 30,
            "resolution": [size, size],
        },
        "background": 1.0,
        "integrator": {"type": "path tracer mats", "max bounces": 3, "russian roulette": False},
        "materials": [{"name": "metal", **material}],
        "surfaces": [{"type": "sphere", "radius": 1.0, "material": "metal"}],
    }


def albedo_reference(alpha: float, cos_o: np.ndarray) -> np.ndarray:
    """Directional albedo of isotropic GGX with F = 1: the integral of f cos over the
    hemisphere (Gauss-Legendre in cos theta_i and phi_i, float64, textbook formulas)."""
    nodes, weights = np.polynomial.legendre.leggauss(200)
    mu, wmu = 0.5 * (nodes + 1), 0.5 * weights
    phi, wphi = np.pi * (nodes + 1), np.pi * weights
    m, p = np.meshgrid(mu, phi, indexing="ij")
    wi = _direction_from(m.ravel(), p.ravel())
    w = np.outer(wmu, wphi).ravel()
    out = []
    for c in cos_o:
        wo = np.broadcast_to([math.sqrt(max(0.0, 1 - c * c)), 0.0, c], wi.shape)
        f_cos, _ = ggx_reference(np.ascontiguousarray(wo), wi, alpha, alpha)
        out.append(float(np.sum(f_cos * w)))
    return np.array(out)


def furnace_expectation(size: int, fov_deg: float, albedo):
    """Per pixel: the expected value (albedo at the view angle, averaged over 4 x 4 points of
    the pixel's box filter), whether the whole pixel sees the sphere, and whether any of it
    does."""
    tan_half = math.tan(math.radians(fov_deg) / 2)
    sub = (np.arange(4) + 0.5) / 4
    px = (np.arange(size)[:, None] + sub[None, :]).ravel()  # (size * 4,)
    sx = (2 * px / size - 1) * tan_half
    sy = (1 - 2 * px / size) * tan_half
    dx, dy = np.meshgrid(sx, sy)  # rows: y
    d = unit(np.stack([dx, dy, -np.ones_like(dx)], axis=-1))
    o = np.array([0.0, 0.0, 4.0])
    b = d @ o
    disc = b**2 - (o @ o - 1.0)
    hit = disc > 0
    t = -b - np.sqrt(np.maximum(disc, 0))
    n = o + t[..., None] * d
    cos_o = np.clip(np.sum(-d * n, axis=-1), 0, 1)
    value = np.where(hit, albedo(cos_o.ravel()).reshape(cos_o.shape), 1.0)
    value = value.reshape(size, 4, size, 4).mean(axis=(1, 3))
    inside = hit.reshape(size, 4, size, 4).all(axis=(1, 3))
    touched = hit.reshape(size, 4, size, 4).any(axis=(1, 3))
    return value, inside, touched


def test_smooth_conductor_with_unit_fresnel_is_invisible_in_the_furnace():
    result = pyrt.render(harness.scene_from_dict(furnace_scene({"type": "conductor"})), spp=4)
    np.testing.assert_allclose(result.image, 1.0, rtol=1e-6)


@pytest.mark.parametrize("alpha", [0.01, 0.5, 1.0])
def test_rough_conductor_furnace_matches_albedo(alpha):
    """eta 0, k 1 give F = 1, so each sphere pixel is the single-scattering albedo at its view
    angle (the sphere is convex: one bounce, then the sky). Pixels are grouped by that angle;
    each group's mean must match the numpy albedo within 5 sigma of pyrt's own variance."""
    size = 32
    material = {"type": "rough conductor", "eta": 0.0, "k": 1.0, "alpha": alpha}
    result = pyrt.render(harness.scene_from_dict(furnace_scene(material, size)), spp=64, seed=3)
    assert result.stats.dropped_samples == 0
    if alpha >= 0.5:  # a lobe the quadrature resolves
        table_cos = np.linspace(1e-3, 1.0, 200)
        table = albedo_reference(alpha, table_cos)
        assert np.all(table <= 1.0 + 1e-9)
    else:  # hardly any masking: the furnace is white (albedo 1 up to ~0.3% at cos 0.1)
        table_cos, table = np.array([0.0, 1.0]), np.array([1.0, 1.0])
    albedo = lambda c: np.interp(c, table_cos, table)  # noqa: E731
    expected, inside, touched = furnace_expectation(size, 30.0, albedo)
    view_cos, _, _ = furnace_expectation(size, 30.0, lambda c: c)
    image = result.image[..., 1].astype(np.float64)
    var = result.variance_of_mean[..., 1].astype(np.float64)
    sky = ~binary_dilation(touched, iterations=2)  # pixels far from the silhouette
    np.testing.assert_allclose(image[sky], 1.0, rtol=1e-6)
    groups = np.digitize(view_cos, np.quantile(view_cos[inside], [0.2, 0.4, 0.6, 0.8]))
    for g in range(5):
        cell = inside & (groups == g)
        count = cell.sum()
        assert count > 10
        mean, ref = image[cell].mean(), expected[cell].mean()
        sigma = math.sqrt(var[cell].sum()) / count + 2e-4 * ref  # + table interpolation
        if alpha >= 0.5:
            assert abs(mean - ref) <= 5 * sigma, (alpha, g, mean, ref, sigma)
        else:
            assert 0.99 - 5 * sigma <= mean <= 1.0 + 5 * sigma, (alpha, g, mean, sigma)


# ---- Mitsuba cross-check ----

MITSUBA_RENDERS = 8


def spheres_scene(metals: list[dict], fov: float = 30.0) -> dict:
    """Metal spheres on a grey floor, lit by a quad area light, seen from the front."""
    return {
        "camera": {
            "transform": {"from": [0, 1.0, 3.6], "at": [0, 0.4, 0], "up": [0, 1, 0]},
            "vertical fov": fov,
            "resolution": [40, 24],
        },
        "background": 0.1,
        "integrator": {"type": "path tracer mis", "max bounces": 4},
        "materials": [
            {"name": "floor", "type": "diffuse", "color": 0.5},
            {"name": "lamp", "type": "emission", "color": 8.0},
            *[{"name": f"metal{i}", **m} for i, m in enumerate(metals)],
        ],
        "surfaces": [
            {
                "type": "quad",
                "size": 6,
                "material": "floor",
                "transform": {"rotate": [-90, 1, 0, 0]},
            },
            {
                "type": "quad",
                "size": [2.0, 1.0],
                "material": "lamp",
                "transform": [{"rotate": [120, 1, 0, 0]}, {"translate": [0, 2.2, 1.5]}],
            },
            *[
                {
                    "type": "sphere",
                    "radius": 0.4,
                    "material": f"metal{i}",
                    "transform": {"translate": [(i - (len(metals) - 1) / 2) * 0.9, 0.4, 0]},
                }
                for i in range(len(metals))
            ],
        ],
    }


@pytest.mark.parametrize(
    "metals",
    [
        [
            {"type": "rough conductor", "material": "Cu", "alpha": 0.2},
            {"type": "rough conductor", "material": "Au", "alpha": 0.05},
            {"type": "conductor", "material": "stainless"},
        ],
        [
            {"type": "rough conductor", "material": "Au", "alpha u": 0.05, "alpha v": 0.4},
            {"type": "rough conductor", "material": "Ag", "alpha u": 0.4, "alpha v": 0.08},
        ],
    ],
    ids=["isotropic", "anisotropic"],
)
def test_matches_mitsuba_roughconductor(metals):
    """Region means of pyrt and of 8 Mitsuba renders (scalar_rgb) agree within Sidak-corrected
    bounds from both variances. For the anisotropic spheres, the same scene with alpha_u and
    alpha_v swapped must disagree: the tangent (dP/du, around the world z axis on spheres)
    lines up with Mitsuba's, and the comparison is sharp enough to see it."""
    from pyrt.compare import compare_images, render_mitsuba_seeds

    scene = harness.scene_from_dict(spheres_scene(metals, fov=16.0))
    result = pyrt.render(scene, spp=256, seed=1)
    assert result.stats.dropped_samples == 0
    images = render_mitsuba_seeds(scene, 64, range(1, 1 + MITSUBA_RENDERS))
    comparison = compare_images(result, images, blocks=4, alpha=1e-4)
    mean = comparison.image_means[1]
    assert np.all(comparison.image_sigma < 0.01 * mean), comparison.report()
    assert comparison.ok, comparison.report()
    if any("alpha u" in m for m in metals):
        swapped = [{**m, "alpha u": m["alpha v"], "alpha v": m["alpha u"]} for m in metals]
        other = pyrt.render(harness.scene_from_dict(spheres_scene(swapped, fov=16.0)), spp=256)
        assert not compare_images(other, images, blocks=4, alpha=1e-4).ok


# ---- tangent frame ----


def plate_scene(plate: list[dict]) -> dict:
    """An anisotropic plate in the y = 0 plane under a quad light, seen at an angle."""
    return {
        "camera": {
            "transform": {"from": [0.3, 1.2, 1.6], "at": [0, 0, 0], "up": [0, 1, 0]},
            "vertical fov": 45,
            "resolution": [24, 24],
        },
        "integrator": {"type": "path tracer mis", "max bounces": 2},
        "materials": [
            {
                "name": "brushed",
                "type": "rough conductor",
                "material": "Al",
                "alpha u": 0.03,
                "alpha v": 0.5,
            },
            {"name": "lamp", "type": "emission", "color": 5.0},
        ],
        "surfaces": [
            *plate,
            {
                "type": "quad",
                "size": [0.6, 0.3],
                "material": "lamp",
                "transform": [{"rotate": [90, 1, 0, 0]}, {"translate": [-0.2, 1.0, -0.5]}],
            },
        ],
    }


QUAD_PLATE = [
    {"type": "quad", "size": 2, "material": "brushed", "transform": {"rotate": [-90, 1, 0, 0]}}
]  # local x (u) = world x


def triangle_plate(uv_of) -> list[dict]:
    """The same plate as two triangles; uv_of(x, z) gives a vertex's uv (None: no uvs)."""
    corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    out = []
    for tri in ((0, 2, 1), (0, 3, 2)):
        entry = {
            "type": "triangle",
            "material": "brushed",
            "positions": [[corners[i][0], 0, corners[i][1]] for i in tri],
        }
        if uv_of is not None:
            entry["uvs"] = [list(uv_of(*corners[i])) for i in tri]
        out.append(entry)
    return out


def test_tangent_follows_uvs_and_falls_back_to_world_x():
    """Triangles whose u runs along world x render as the analytic quad (whose dP/du is world
    x); without uvs the tangent is world x projected onto the plane, the same image; with u
    along world z the highlight turns, a different image. Bound: 5 sigma, Sidak over the 16
    blocks x 3 channels (about 4.3 sigma at 1e-4 would do)."""
    spp = 128
    quad = pyrt.render(harness.scene_from_dict(plate_scene(QUAD_PLATE)), spp=spp, seed=1)
    along_x = pyrt.render(
        harness.scene_from_dict(plate_scene(triangle_plate(lambda x, z: (0.5 * x, 0.5 * z)))),
        spp=spp,
        seed=2,
    )
    no_uvs = pyrt.render(
        harness.scene_from_dict(plate_scene(triangle_plate(None))), spp=spp, seed=3
    )
    along_z = pyrt.render(
        harness.scene_from_dict(plate_scene(triangle_plate(lambda x, z: (0.5 * z, 0.5 * x)))),
        spp=spp,
        seed=4,
    )
    assert max_z_between(quad, along_x) < 5.0
    assert max_z_between(quad, no_uvs) < 5.0
    assert max_z_between(quad, along_z) > 10.0


# ---- scene parsing ----


def test_parse_roughness_conventions():
    m = harness.material_of({"type": "rough conductor", "roughness": 0.5, "material": "Au"})
    assert m.type == layout.MAT_ROUGH_CONDUCTOR
    assert (m.alpha_u, m.alpha_v) == (0.25, 0.25)  # Blender: alpha = roughness^2
    np.testing.assert_allclose(m.eta, metals.METALS["Au"][0])
    np.testing.assert_allclose(m.k, metals.METALS["Au"][1])
    m = harness.material_of({"type": "rough conductor", "alpha": 0.3, "eta": [1, 2, 3], "k": 4})
    assert (m.alpha_u, m.alpha_v) == (0.3, 0.3)
    np.testing.assert_allclose(m.eta, [1, 2, 3])
    np.testing.assert_allclose(m.k, [4, 4, 4])
    m = harness.material_of({"type": "rough conductor", "alpha u": 0.1, "alpha v": 0.2})
    assert (m.alpha_u, m.alpha_v) == (0.1, 0.2) and m.is_anisotropic
    np.testing.assert_allclose(m.eta, 0.0)  # no metal given: the perfect mirror
    np.testing.assert_allclose(m.k, 1.0)
    # Cycles' Glossy BSDF anisotropy mapping
    m = harness.material_of({"type": "rough conductor", "roughness": 0.5, "anisotropy": 0.5})
    np.testing.assert_allclose((m.alpha_u, m.alpha_v), (0.125, 0.5))
    m = harness.material_of({"type": "rough conductor", "roughness": 0.5, "anisotropy": -0.5})
    np.testing.assert_allclose((m.alpha_u, m.alpha_v), (0.5, 0.125))
    m = harness.material_of({"type": "rough conductor", "alpha": 0.2, "anisotropy": 1.0})
    np.testing.assert_allclose((m.alpha_u, m.alpha_v), (0.002, 20.0))  # clamped to 0.99
    m = harness.material_of({"type": "rough conductor", "roughness": 0, "material": "Cu"})
    assert m.type == layout.MAT_CONDUCTOR  # no roughness at all: the smooth mirror
    m = harness.material_of({"type": "conductor", "material": "gold", "color": [1, 0.5, 0.5]})
    assert m.type == layout.MAT_CONDUCTOR
    np.testing.assert_allclose(m.color, [1, 0.5, 0.5])
    np.testing.assert_allclose(m.eta, metals.METALS["Au"][0])


@pytest.mark.parametrize(
    ("material", "words"),
    [
        ({"roughness": 0.2, "alpha": 0.1}, "not both"),
        ({"alpha u": 0.1}, "go together"),
        ({"alpha u": 0.1, "alpha v": 0.2, "roughness": 0.3}, "not both"),
        ({"distribution": "phong"}, "unsupported distribution"),
        ({"material": "unobtainium"}, "unknown metal"),
        ({"material": "Cu", "eta": 1.0, "k": 2.0}, "not both"),
        ({"eta": 1.0}, "needs 'k'"),
        ({"k": -1.0, "eta": 1.0}, ">= 0"),
        ({"roughness": 1.5}, r"\[0, 1\]"),
        ({"alpha": -0.1}, ">= 0"),
        ({"anisotropy": 2.0}, r"\[-1, 1\]"),
        ({"shininess": 2.0}, "unknown key"),
    ],
)
def test_parse_errors_name_the_json_path(material, words):
    with pytest.raises(SceneError, match=words) as info:
        harness.material_of({"type": "rough conductor", **material})
    assert "materials[0]" in str(info.value)


def test_conductor_with_a_roughness_is_rough():
    m = harness.material_of({"type": "conductor", "roughness": 0.3, "distribution": "ggx"})
    assert m.type == layout.MAT_ROUGH_CONDUCTOR
    np.testing.assert_allclose((m.alpha_u, m.alpha_v), (0.09, 0.09))
    assert harness.material_of({"type": "conductor", "roughness": 0.0}).type == layout.MAT_CONDUCTOR
    assert harness.material_of({"type": "conductor"}).type == layout.MAT_CONDUCTOR
    with pytest.raises(SceneError, match="unknown key 'ior'"):
        harness.material_of({"type": "conductor", "ior": 1.5})


def test_bsdf_sampling_light_sampling_and_mis_agree():
    """The three integrators weight the same paths differently; they agree only if the GGX
    pdf used for MIS and light sampling is the density that BSDF sampling draws from."""
    metals_list = [
        {"type": "rough conductor", "material": "Cu", "alpha": 0.15},
        {"type": "rough conductor", "material": "Au", "alpha u": 0.08, "alpha v": 0.3},
    ]
    results = {}
    for kind in ("mats", "nee", "mis"):
        data = spheres_scene(metals_list, fov=16.0)
        data["integrator"]["type"] = f"path tracer {kind}"
        results[kind] = pyrt.render(harness.scene_from_dict(data), spp=256, seed=5)
        assert results[kind].stats.dropped_samples == 0
    # 3 pairs x 16 blocks x 3 channels: 5 sigma is Sidak-safe (about 4.2 at 1e-3)
    assert max_z_between(results["mats"], results["mis"]) < 5.0
    assert max_z_between(results["nee"], results["mis"]) < 5.0
    assert max_z_between(results["mats"], results["nee"]) < 5.0


@pytest.mark.parametrize(("ab", "theta", "phi"), SIDE_CASES)
def test_anisotropic_sampling_follows_pdf_chi2(h, ab, theta, phi):
    """As test_sampling_follows_pdf_chi2, for strongly anisotropic lobes (aspect ratios 10 to
    100) on SideWarp's grid, all incident angles, both axes in the plane of incidence."""
    au, av = ab
    alpha_in, alpha_across = (au, av) if phi == 0.0 else (av, au)
    warp = SideWarp(theta, phi, alpha_in, alpha_across)
    wo = direction(theta, phi)
    out = sample(h, ROUGH_WHITE[ab], wo, uniforms(N_CHI2, 9))
    ok = out["pdf"] > 0
    warped = warp.forward(unit(out["wi"][ok]))

    def pdf_warped(dp: np.ndarray) -> np.ndarray:
        d, jacobian = warp.inverse(dp)
        _, pdf = ggx_reference(np.broadcast_to(wo, d.shape), d, au, av)
        return np.where((jacobian > 0) & (d[:, 2] > 0), pdf / np.maximum(jacobian, 1e-300), 0.0)

    assert_directions_follow_pdf(
        warped,
        pdf_warped,
        n_tests=len(SIDE_CASES),
        n_samples=N_CHI2,
        cos_bins=20,
        phi_bins=40,
        sub=8,
        what=f"GGX samples, alpha {ab}, theta {theta}, phi {phi:.3f}",
    )


# ---- chi-square in the slope space of the half vector ----

# The strongly anisotropic lobes SideWarp does not resolve. wo lies in the plane of a tangent
# axis (phi 0: alpha_u in the plane of incidence; phi pi / 2: alpha_v), so the lobe's axes
# are the in-plane and across axes of the slope plane.
SLOPE_CASES = (
    [((0.01, 0.3), t, 0.0) for t in THETAS]
    + [((0.001, 0.1), t, 0.0) for t in THETAS]
    + [((0.5, 0.05), 89.9, 0.0), ((0.5, 0.05), 0.0, HALF_PI)]
)
SLOPE_BINS = (20, 20)


class SlopeWarp:
    """A bijection of the reflected directions onto the unit square through the slope of the
    half vector, h = (m_x, m_y, 1) / sqrt(1 + m^2), where GGX is an ellipse of semi-axes
    (alpha_u, alpha_v) (stretched: isotropic, 1 / (pi (1 + s^2)^2)). The reflection
    wi = 2 (wo.h) h - wo lies above the horizon exactly inside the circle |m - c| < R,
    c = wo_xy / wo_z, R = |wo| / wo_z. With m_e, m_a the slopes in and across the plane of
    incidence, m_e = c_e - R cos(gamma), gamma in [0, pi], and the circle's chord at m_e is
    m_a in c_a +- R sin(gamma). e' = a Cauchy CDF of gamma centred on the ridge m_e = 0 with
    the lobe's width alpha_in in gamma; a' = a Cauchy CDF of m_a on the chord (scale
    alpha_across sqrt(1 + (m_e / alpha_in)^2), the conditional width of GGX). The horizon is
    the square's edges a' = 0, a' = 1 (and the chord's length R sin(gamma) times
    dm_e / dgamma = R sin(gamma) keeps the density smooth at e' = 0), so the pdf is smooth in
    every cell however thin or grazing the lobe is. d omega_wi / d m = 4 (wo.h) h_z^3
    (reflection times the gnomonic map); the triangular map's Jacobian is
    (de' / dm_e) (da' / dm_a)."""

    def __init__(self, wo: np.ndarray, phi: float, alpha_in: float, alpha_across: float):
        self.wo = np.asarray(wo, dtype=np.float64)  # the float32 wo the kernel sees
        self.length = float(np.linalg.norm(self.wo))
        self.e, self.a = (0, 1) if phi == 0.0 else (1, 0)
        self.alpha_in, self.alpha_across = alpha_in, alpha_across
        wz = self.wo[2]
        self.c_e, self.c_a = self.wo[self.e] / wz, self.wo[self.a] / wz
        self.radius = self.length / wz
        # R - c_e without cancellation at grazing incidence: R^2 - c_e^2 = 1 + (wo_a / wo_z)^2
        self.r_minus_c = (1.0 + self.c_a**2) / (self.radius + self.c_e)
        # the ridge m_e = 0 and the gamma that moves m_e by alpha_in from it
        gamma0 = 2.0 * math.asin(math.sqrt(self.r_minus_c / (2.0 * self.radius)))
        r_sin, r_cos = self.radius * math.sin(gamma0), self.radius * abs(math.cos(gamma0))
        width = 2.0 * alpha_in / (r_sin + math.sqrt(r_sin**2 + 2.0 * r_cos * alpha_in))
        self.e_map = IntervalCauchy(0.0, math.pi, gamma0, width)

    def _a_map(self, m_e: np.ndarray, gamma: np.ndarray) -> IntervalCauchy:
        half = self.radius * np.sin(gamma)
        scale = self.alpha_across * np.sqrt(1.0 + (m_e / self.alpha_in) ** 2)
        return IntervalCauchy(self.c_a - half, self.c_a + half, 0.0, scale)

    def forward(self, wi: np.ndarray) -> np.ndarray:
        """Unit square points of sampled directions (float32 from the kernel)."""
        wi = np.array(wi, dtype=np.float64)
        length = np.linalg.norm(wi, axis=1)
        assert np.all(np.abs(length - self.length) < 1e-5), "sampled wi are not unit length"
        # Reflection keeps |wi| = |wo|. The component nearest +-1 (wi_x ~ -wo_x at grazing
        # incidence) holds a float32 rounding that is a large part of wo + wi there; take it
        # from the others, which carry their full precision.
        rows = np.arange(len(wi))
        k = np.argmax(np.abs(wi), axis=1)
        others = np.sum(wi**2, axis=1) - wi[rows, k] ** 2
        wi[rows, k] = np.sign(wi[rows, k]) * np.sqrt(np.maximum(self.length**2 - others, 0.0))
        half = self.wo + wi
        m = half[:, :2] / half[:, 2:3]
        m_e, m_a = m[:, self.e], m[:, self.a]
        # m_e = c_e - R + 2 R sin^2(gamma / 2)
        u = np.clip((m_e + self.r_minus_c) / (2.0 * self.radius), 0.0, 1.0)
        gamma = 2.0 * np.arcsin(np.sqrt(u))
        points = np.stack([self.e_map.forward(gamma), self._a_map(m_e, gamma).forward(m_a)], axis=1)
        assert np.all((points > -1e-6) & (points < 1.0 + 1e-6)), "samples outside the circle"
        return np.clip(points, 0.0, 1.0)

    def inverse(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(directions wi, d(unit square) / d omega_wi) at unit square points."""
        gamma, dgamma = self.e_map.inverse(points[:, 0])
        m_e = 2.0 * self.radius * np.sin(0.5 * gamma) ** 2 - self.r_minus_c
        de = dgamma / (self.radius * np.sin(gamma))
        m_a, da = self._a_map(m_e, gamma).inverse(points[:, 1])
        m = np.zeros((len(points), 2))
        m[:, self.e], m[:, self.a] = m_e, m_a
        h = np.concatenate([m, np.ones((len(m), 1))], axis=1)
        h /= np.linalg.norm(h, axis=1, keepdims=True)
        wo_h = h @ self.wo
        wi = 2.0 * wo_h[:, None] * h - self.wo  # wo + wi is exactly along h
        domega_dm = 4.0 * (wo_h / self.length) * h[:, 2] ** 3
        return wi, de * da / domega_dm


def float32_with_same_half_vector(wo: np.ndarray, wi: np.ndarray) -> np.ndarray:
    """float32 directions wi' with wo + wi' along wo + wi (wo: float32 values).

    Rounding wi to float32 moves wo + wi by half an ulp of its largest component, which at
    grazing incidence (wi_x ~ -wo_x ~ -1) is a percent of a thin lobe's width in slope, so
    the pdf would be sampled at a jittered half vector. The GGX pdf depends on wi only through
    h = normalize(wo + wi); wi' = wi + t (wo + wi) with t chosen so that that component is
    exactly a float32 keeps h (the kernel's wo_k + wi'_k is exact, by Sterbenz), and moves
    |wi'| by lambda^2 t, at most 1e-6 here."""
    rows = np.arange(len(wi))
    k = np.argmax(np.abs(wi), axis=1)
    rounded = wi[rows, k].astype(np.float32).astype(np.float64)
    total = wo[k] + wi[rows, k]
    safe = np.where(total == 0.0, 1.0, total)
    t = np.where(total == 0.0, 0.0, (rounded - wi[rows, k]) / safe)
    moved = wi + t[:, None] * (wo + wi)
    moved[rows, k] = rounded
    keep = (
        (np.abs(t) <= 1.0)
        & (np.abs(np.linalg.norm(moved, axis=1) - np.linalg.norm(wi, axis=1)) < 1e-6)
        & (np.sign(moved[:, 2]) == np.sign(wi[:, 2]))
    )
    return np.where(keep[:, None], moved, wi).astype(np.float32)


def slope_chi2(
    h: harness.Harness, ab: tuple, theta: float, phi: float, pdf_material: int
) -> Chi2Result:
    """Samples of the white rough conductor with alphas ab, against the pdf that the kernel
    (bsdf_eval_batch) reports for pdf_material, on SlopeWarp's square. Each case has its own
    seed: SlopeWarp nearly inverts the sampler, so cases sharing uniforms would share their
    statistic, and the Sidak level assumes independent tests."""
    au, av = ab
    alpha_in, alpha_across = (au, av) if phi == 0.0 else (av, au)
    wo = direction(theta, phi).astype(np.float32).astype(np.float64)
    warp = SlopeWarp(wo, phi, alpha_in, alpha_across)
    seed = 100 + SLOPE_CASES.index((ab, theta, phi))
    out = sample(h, ROUGH_WHITE[ab], wo, uniforms(N_CHI2, seed))
    ok = out["pdf"] > 0
    points = warp.forward(out["wi"][ok])

    def pdf_square(p: np.ndarray) -> np.ndarray:
        wi, jacobian = warp.inverse(p)
        pdf, _ = evaluate(h, pdf_material, wo, float32_with_same_half_vector(wo, wi))
        return pdf / jacobian

    return points_chi2(points, pdf_square, "square", n_samples=N_CHI2, bins=SLOPE_BINS, sub=8)


@pytest.mark.parametrize(("ab", "theta", "phi"), SLOPE_CASES)
def test_anisotropic_sampling_follows_pdf_in_slope_space_chi2(h, ab, theta, phi):
    """The lobes that neither direction-space grid resolves, in the slope space of the half
    vector (SlopeWarp), against the kernel's own pdf: Pearson's chi-square, Sidak-corrected
    over SLOPE_CASES; rejected samples (wi below the horizon) are a cell of their own."""
    result = slope_chi2(h, ab, theta, phi, ROUGH_WHITE[ab])
    level = sidak_alpha(0.01, len(SLOPE_CASES))
    assert result.total_probability <= 1.0 + 1e-3, result.describe()
    assert result.impossible == 0, result.describe()
    assert result.p_value >= level, f"p < {level:.3g}: {result.describe()}"


@pytest.mark.parametrize(
    ("ab", "theta", "phi"),
    [((0.01, 0.3), 0.0, 0.0), ((0.001, 0.1), 89.9, 0.0), ((0.5, 0.05), 89.9, 0.0)],
)
def test_slope_space_chi2_rejects_a_pdf_with_alphas_5_percent_off(h, ab, theta, phi):
    """The same samples against the pdf of alphas scaled by 1.05 fail the test above."""
    result = slope_chi2(h, ab, theta, phi, ROUGH_WHITE_WRONG[ab])
    assert result.p_value < sidak_alpha(0.01, len(SLOPE_CASES)), result.describe()
