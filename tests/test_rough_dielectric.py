"""Rough and thin dielectrics (kernels/rough_dielectric.cl, kernels/thin_dielectric.cl).

The rough dielectric against a float64 reference of Walter et al.'s BSDF (written here in its
textbook form: generalized half vector, Smith Lambda in tan-theta form): eval and pdf on
direction pairs from both sides, the sampled directions against the pdf (Pearson's chi-square,
reflection and transmission separately, GGX and Beckmann, alphas 0.05 to 0.8, from outside
(eta 1.5) and inside (1 / 1.5), incidence up to 89 degrees), weight = eval / pdf, the
generalized reciprocity f(wo, wi) n_i^2 = f(wi, wo) n_o^2, energy (white furnace: the sample
weights with the (n_i / n_t)^2 radiance scale taken out never exceed 1), a furnace render and
the integrators' agreement through rough glass, and Mitsuba 3's ``roughdielectric``: its BSDF
values on direction pairs and its sampled directions, each with a negative control. The thin
dielectric against its closed-form R' = 2R / (1 + R) and T' = 1 - R'.

Uniform inputs come from numpy with fixed seeds, so every run sees the same samples."""

from __future__ import annotations

import math

import harness
import numpy as np
import pytest
from bsdf_helpers import (
    direction,
    evaluate,
    fresnel_dielectric,
    max_z_between,
    ndf,
    sample,
    smith_lambda,
    uniforms,
    unit,
)
from chi2 import Chi2Result, directions_chi2, sidak_alpha
from scipy import stats
from scipy.interpolate import PchipInterpolator

import pyrt
from pyrt import SceneError, layout

IOR = 1.5
DISTRIBUTIONS = ["ggx", "beckmann"]
ALPHAS = [0.05, 0.3, 0.8]

# Materials of the test program, by index in the scene's material list.
MATERIALS: list[dict] = []


def _material(entry: dict) -> int:
    MATERIALS.append({"name": f"m{len(MATERIALS)}", **entry})
    return len(MATERIALS) - 1


def _rough(dist: str, alpha_u: float, alpha_v: float | None = None, ior: float = IOR, **more):
    alphas = {"alpha": alpha_u} if alpha_v is None else {"alpha u": alpha_u, "alpha v": alpha_v}
    return _material(
        {"type": "rough dielectric", "distribution": dist, "ior": ior, **alphas, **more}
    )


ROUGH = {(d, a): _rough(d, a) for d in DISTRIBUTIONS for a in ALPHAS + [1e-4, 1.0]}
ANISO = {d: _rough(d, 0.1, 0.4) for d in DISTRIBUTIONS}
TINT_R, TINT_T = [0.9, 0.5, 0.2], [0.3, 0.6, 0.95]
TINTED = _rough("ggx", 0.3, reflectance=TINT_R, transmittance=TINT_T)
EXTREME_IORS = [1.01, 1 / 1.5, 3.0]
EXTREME = {
    (d, a, ior): _rough(d, a, ior=ior)
    for d in DISTRIBUTIONS
    for a in (1e-4, 1.0)
    for ior in EXTREME_IORS + [IOR]
}
# Negative controls: alpha 10% too large, ior 1.45 instead of 1.5.
WRONG_ALPHA = {d: _rough(d, 0.33) for d in DISTRIBUTIONS}
WRONG_IOR = {d: _rough(d, 0.3, ior=1.45) for d in DISTRIBUTIONS}
THIN_IORS = [1.0, 1.33, 1.5, 2.4]
THIN = {
    ior: _material(
        {"type": "thin dielectric", "ior": ior, "reflectance": TINT_R, "transmittance": TINT_T}
    )
    for ior in THIN_IORS
}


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
    assert {"HAS_MAT_ROUGH_DIELECTRIC", "HAS_MAT_THIN_DIELECTRIC", "HAS_ANISOTROPY"} <= flat.flags
    return harness.harness(flat)


def alphas_of(material: int) -> tuple[float, float]:
    entry = MATERIALS[material]
    if "alpha" in entry:
        return entry["alpha"], entry["alpha"]
    return entry["alpha u"], entry["alpha v"]


# ---- the float64 reference ----


def walter_reference(
    wo: np.ndarray, wi: np.ndarray, au: float, av: float, ior: float, dist: str
) -> tuple[np.ndarray, np.ndarray]:
    """(f cos theta_i, pdf) of Walter et al. 2007's rough dielectric, for radiance, with the
    height-correlated Smith term 1 / (1 + Lambda(wo) + Lambda(wi)) and visible-normal sampling.
    n_o, n_i: the indices on the sides of wo and wi. Reflection: h = (wo + wi) / |.|,
    f = F D G2 / (4 |cos_o cos_i|); transmission: h = -(n_o wo + n_i wi) / |.| turned to wo's
    side, f = |wi.h| |wo.h| / |cos_i cos_o| n_o^2 (1 - F) D G2 / (n_o wo.h + n_i wi.h)^2
    (Walter's eq. 21, whose n_o^2 makes it the BTDF for radiance). pdf: F (or 1 - F) times the
    visible normals' density G1(wo) D (wo.h) / |cos_o| times dh / dwi: 1 / (4 wo.h) for
    reflection, n_i^2 |wi.h| / (n_o wo.h + n_i wi.h)^2 for transmission (Walter's eq. 17)."""
    wo = np.asarray(wo, dtype=np.float64)
    wi = np.asarray(wi, dtype=np.float64)
    wo, wi = np.broadcast_arrays(wo, wi)
    outside = wo[:, 2] > 0
    n_o = np.where(outside, 1.0, ior)[:, None]
    n_i = np.where(outside, ior, 1.0)[:, None]
    side = np.where(outside, 1.0, -1.0)  # the macro normal on wo's side is side * z
    reflect = wo[:, 2] * wi[:, 2] > 0
    h = np.where(reflect[:, None], wo + wi, -(n_o * wo + n_i * wi))
    h = unit(h)
    h = h * np.where(h[:, 2] * side < 0, -1.0, 1.0)[:, None]
    wo_h, wi_h = np.sum(wo * h, axis=1), np.sum(wi * h, axis=1)
    # D of the facet as seen from wo's side of the macro surface (mirrored to z > 0)
    d = ndf(h * np.stack([np.ones_like(side), np.ones_like(side), side], axis=1), au, av, dist)
    f = fresnel_dielectric(wo_h, n_o[:, 0], n_i[:, 0])
    lam_o, lam_i = smith_lambda(wo, au, av, dist), smith_lambda(wi, au, av, dist)
    g2 = 1.0 / (1.0 + lam_o + lam_i)
    visible = d * wo_h / (1.0 + lam_o) / np.abs(wo[:, 2])
    cos_o, cos_i = np.abs(wo[:, 2]), np.abs(wi[:, 2])
    no, ni = n_o[:, 0], n_i[:, 0]
    denom = (no * wo_h + ni * wi_h) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        f_r = f * d * g2 / (4.0 * cos_o)
        pdf_r = f * visible / (4.0 * wo_h)
        f_t = np.abs(wi_h) * wo_h / cos_o * no**2 * (1.0 - f) * d * g2 / denom
        pdf_t = (1.0 - f) * visible * ni**2 * np.abs(wi_h) / denom
    valid = (wo_h > 0) & np.where(reflect, wi_h > 0, wi_h < 0) & (cos_o > 0) & (cos_i > 0)
    f_cos = np.where(valid, np.where(reflect, f_r, f_t), 0.0)
    pdf = np.where(valid, np.where(reflect, pdf_r, pdf_t), 0.0)
    return np.nan_to_num(f_cos), np.nan_to_num(pdf)


def random_sphere(n: int, seed: int, min_cos: float = 0.02) -> np.ndarray:
    """Uniform directions on the sphere with |cos theta| >= min_cos, as float32 values (what
    the kernels see; the references take them exactly)."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(min_cos, 1.0, n) * rng.choice([-1.0, 1.0], n)
    phi = rng.uniform(0, 2 * np.pi, n)
    s = np.sqrt(1 - z**2)
    dirs = np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)
    return dirs.astype(np.float32).astype(np.float64)


def direction_pairs(h: harness.Harness, material: int, n: int, seed: int, min_cos: float = 0.02):
    """n pairs (wo, wi): half of them independent and uniform on the sphere, half with wi
    drawn by the kernel's sampler for wo (so that narrow lobes are evaluated too); float32
    values."""
    wo = random_sphere(n, seed, min_cos)
    wi = random_sphere(n, seed + 1, min_cos)
    half = n // 2
    drawn = sample(h, material, wo[half:], uniforms(n - half, seed + 2))
    ok = (drawn["pdf"] > 0) & (np.abs(drawn["wi"][:, 2]) >= min_cos)
    wi[half:][ok] = drawn["wi"][ok]
    return wo, wi.astype(np.float32).astype(np.float64)


def fresnel_condition(wo: np.ndarray, wi: np.ndarray, ior: float = IOR) -> np.ndarray:
    """The relative condition number of 1 - F for refracted pairs (0 for reflected ones).
    Near total internal reflection 1 - F goes to 0 like the cosine c_1 on the facet's side of
    index 1 (outside), and c_1 dc_1 = ior^2 c_n dc_n (Snell's law; c_n on the side of index
    ior), so a rounding e of either cosine moves 1 - F by up to e ior^2 c_n / c_1^2 relatively:
    the float32 kernels' inputs and half vector carry such roundings (about 6e-8)."""
    outside = wo[:, 2] > 0
    n_o, n_i = np.where(outside, 1.0, ior), np.where(outside, ior, 1.0)
    h = unit(-(n_o[:, None] * wo + n_i[:, None] * wi))
    c_o, c_i = np.abs(np.sum(wo * h, axis=1)), np.abs(np.sum(wi * h, axis=1))
    c_1, c_n = np.where(outside, c_o, c_i), np.where(outside, c_i, c_o)
    kappa = ior**2 * c_n / np.maximum(c_1, 1e-12) ** 2
    return np.where(wo[:, 2] * wi[:, 2] < 0, kappa, 0.0)


def assert_close(
    actual: np.ndarray, ref: np.ndarray, wo: np.ndarray, wi: np.ndarray, renderers: int = 1
) -> None:
    """|actual - ref| <= (2e-3 + 4 renderers 2^-24 kappa) |ref|: the float32 kernels'
    precision (as the conductor's tests take it) plus the rounding of the cosines propagated
    through 1 - F near total internal reflection (fresnel_condition), once per float32
    renderer compared; exact zeros where the reference is 0."""
    tol = (2e-3 + 4 * renderers * 2.0**-24 * fresnel_condition(wo, wi)) * np.abs(ref)
    bad = ~(np.abs(actual - ref) <= tol + 1e-30)
    assert not bad.any(), (
        f"{bad.sum()} of {len(ref)} values differ, e.g. at {np.flatnonzero(bad)[:4]}: "
        f"{actual[bad][:4]} vs {ref[bad][:4]}"
    )


def eta_of_side(wo: np.ndarray, ior: float = IOR) -> np.ndarray:
    """n_t / n_o for wo: ior from outside, 1 / ior from inside."""
    return np.where(np.asarray(wo)[..., 2] > 0, ior, 1.0 / ior)


# ---- eval and pdf against the reference ----


@pytest.mark.parametrize("dist", DISTRIBUTIONS)
@pytest.mark.parametrize("alpha", ALPHAS + ["aniso"])
def test_eval_and_pdf_match_reference(h, dist, alpha):
    """Pairs of directions on the whole sphere (reflection and transmission, from both
    sides): f cos and pdf within the float32 kernels' precision (assert_close), and zero
    exactly where the reference is."""
    material = ANISO[dist] if alpha == "aniso" else ROUGH[(dist, alpha)]
    au, av = alphas_of(material)
    wo, wi = direction_pairs(h, material, 8000, 3)
    pdf, f_cos = evaluate(h, material, wo, wi)
    ref_f, ref_pdf = walter_reference(wo, wi, au, av, IOR, dist)
    transmitted = wo[:, 2] * wi[:, 2] < 0
    assert np.count_nonzero(ref_f[transmitted] > 1e-6) > 500  # both lobes are exercised
    assert np.count_nonzero(ref_f[~transmitted] > 1e-6) > 500
    assert_close(f_cos[:, 0], ref_f, wo, wi)
    assert_close(pdf, ref_pdf, wo, wi)


def test_tints_multiply_reflection_and_transmission(h):
    wo, wi = direction_pairs(h, TINTED, 4000, 5)
    _, f_cos = evaluate(h, TINTED, wo, wi)
    ref, _ = walter_reference(wo, wi, 0.3, 0.3, IOR, "ggx")
    tint = np.where((wo[:, 2] * wi[:, 2] > 0)[:, None], TINT_R, TINT_T)
    for c in range(3):
        assert_close(f_cos[:, c], ref * tint[:, c], wo, wi)


@pytest.mark.parametrize("dist", DISTRIBUTIONS)
@pytest.mark.parametrize("alpha", [0.05, 0.3, "aniso"])
def test_generalized_reciprocity(h, dist, alpha):
    """f is the BTDF for radiance, f = Walter's f / eta^2 on refraction, so that
    f(wo, wi) n_i^2 = f(wi, wo) n_o^2 (n_o, n_i: the indices on the sides of wo and wi);
    reflection is reciprocal as it is."""
    material = ANISO[dist] if alpha == "aniso" else ROUGH[(dist, alpha)]
    wo, wi = direction_pairs(h, material, 6000, 11, min_cos=0.05)
    _, f_cos_1 = evaluate(h, material, wo, wi)
    _, f_cos_2 = evaluate(h, material, wi, wo)
    n_o = np.where(wo[:, 2] > 0, 1.0, IOR)
    n_i = np.where(wi[:, 2] > 0, 1.0, IOR)
    f1 = f_cos_1[:, 0] / np.abs(wi[:, 2]) * n_i**2
    f2 = f_cos_2[:, 0] / np.abs(wo[:, 2]) * n_o**2
    big = np.maximum(f1, f2) > 1e-20
    assert big.sum() > 1000
    assert_close(f1[big], f2[big], wo[big], wi[big])


# ---- sampling: weight, pdf and eval agree; energy ----

THETAS = [0.0, 45.0, 75.0, 89.0]  # incidence, degrees from the normal on wo's side
SIDES = ["outside", "inside"]  # wo above the surface (eta = 1.5) or below it (eta = 1 / 1.5)
PHI_O = 0.7


def wo_of(theta: float, side: str) -> np.ndarray:
    return direction(theta, PHI_O, below=side == "inside")


@pytest.mark.parametrize("dist", DISTRIBUTIONS)
@pytest.mark.parametrize("alpha", ALPHAS + [1e-4, 1.0, "aniso"])
@pytest.mark.parametrize("side", SIDES)
def test_sample_weight_pdf_and_eval_agree(h, dist, alpha, side):
    """For every sampled direction: the pdf returned by sampling is the pdf the integrators
    evaluate (MIS), weight = eval / pdf, and the weight with the radiance scale taken out
    (reflection: the weight; refraction: eta^2 times it) is G2 / G1 <= 1."""
    material = ANISO[dist] if alpha == "aniso" else ROUGH[(dist, alpha)]
    for theta in THETAS:
        wo = wo_of(theta, side)
        out = sample(h, material, wo, uniforms(20000, 5))
        ok = out["pdf"] > 0
        assert ok.mean() > 0.5, (theta, ok.mean())
        np.testing.assert_allclose(out["eval_pdf"][ok], out["pdf"][ok], rtol=1e-6)
        np.testing.assert_allclose(
            out["weight"][ok], out["eval"][ok] / out["pdf"][ok, None], rtol=2e-3
        )
        transmitted = out["wi"][:, 2] * wo[2] < 0
        descaled = out["weight"][:, 0] * np.where(transmitted, eta_of_side(wo) ** 2, 1.0)
        assert descaled.max() <= 1.0 + 1e-5, theta
        assert np.all(out["weight"][~ok] == 0.0)


@pytest.mark.parametrize("dist", DISTRIBUTIONS)
@pytest.mark.parametrize("alpha", ALPHAS)
def test_white_furnace_energy_at_most_one(h, dist, alpha):
    """White furnace at the BSDF: the directional albedo (the mean sample weight, rejected
    samples 0) with the radiance scale 1 / eta^2 of refraction taken out is at most 1 (+ 5
    standard errors and 1e-6 for the float32 weights), from both sides."""
    n = 100_000
    for side in SIDES:
        for theta in THETAS:
            wo = wo_of(theta, side)
            out = sample(h, ROUGH[(dist, alpha)], wo, uniforms(n, 13))
            transmitted = out["wi"][:, 2] * wo[2] < 0
            eta2 = float(eta_of_side(wo)) ** 2
            w = out["weight"][:, 0] * np.where(transmitted, eta2, 1.0)
            mean, sigma = w.mean(), w.std(ddof=1) / math.sqrt(n)
            assert mean <= 1.0 + 5 * sigma + 1e-6, (side, theta, mean, sigma)  # + float32


@pytest.mark.parametrize("dist", DISTRIBUTIONS)
def test_smooth_limit_is_the_smooth_dielectric(h, dist):
    """alpha 1e-4: Lambda is below 1e-7 up to 75 degrees, so no energy is lost (the
    descaled albedo is 1 to 1e-4), the reflected fraction is the smooth interface's Fresnel
    reflectance (binomial, 5 standard errors), and the directions are the mirror and the
    refracted ones of Snell's law (the median distance below 1e-3; the median slope of a
    facet is about alpha, GGX's tail reaches further)."""
    n = 100_000
    for side in SIDES:
        for theta in [0.0, 30.0, 60.0, 75.0]:
            wo = wo_of(theta, side)
            out = sample(h, ROUGH[(dist, 1e-4)], wo, uniforms(n, 19))
            transmitted = out["wi"][:, 2] * wo[2] < 0
            eta = float(eta_of_side(wo))
            w = out["weight"][:, 0] * np.where(transmitted, eta**2, 1.0)
            assert w.mean() >= 1.0 - 1e-4, (side, theta, w.mean())
            n_o, n_i = (1.0, IOR) if side == "outside" else (IOR, 1.0)
            r = float(fresnel_dielectric(np.array([abs(wo[2])]), n_o, n_i)[0])
            sigma = math.sqrt(max(r * (1 - r), 1.0 / n) / n)
            assert abs((~transmitted).mean() - r) <= 5 * sigma, (side, theta, r)
            mirror = np.array([-wo[0], -wo[1], wo[2]])
            assert np.median(np.linalg.norm(out["wi"][~transmitted] - mirror, axis=1)) < 1e-3
            if r < 1.0:
                cos_t = math.sqrt(1.0 - (1.0 - wo[2] ** 2) / eta**2)
                refracted = np.array([-wo[0] / eta, -wo[1] / eta, -math.copysign(cos_t, wo[2])])
                distance = np.linalg.norm(out["wi"][transmitted] - refracted, axis=1)
                assert np.median(distance) < 1e-3


def test_total_internal_reflection(h):
    """From inside beyond the critical angle (41.8 degrees for 1.5) a smooth-ish surface
    reflects almost everything (Beckmann alpha 0.05: facets tilted by more than 33 degrees
    towards wo are needed to refract, exp(-(tan 33 / 0.05)^2) ~ 0), and a sample's weight is
    G2 / G1 = (1 + Lambda(wo)) / (1 + Lambda(wo) + Lambda(wi)), F = 1 having cancelled."""
    wo = wo_of(75.0, "inside")
    out = sample(h, ROUGH[("beckmann", 0.05)], wo, uniforms(20000, 17))
    reflected = (out["wi"][:, 2] < 0) & (out["pdf"] > 0)
    assert reflected.mean() > 0.999
    wi = out["wi"][reflected]
    lam_o = smith_lambda(wo[None, :], 0.05, 0.05, "beckmann")
    g_ratio = (1.0 + lam_o) / (1.0 + lam_o + smith_lambda(wi, 0.05, 0.05, "beckmann"))
    np.testing.assert_allclose(out["weight"][reflected, 0], g_ratio, rtol=2e-3)


@pytest.mark.parametrize("case", list(EXTREME))
def test_extremes_are_finite(h, case):
    """alpha 1e-4 and 1, ior 1.01, 1 / 1.5 and 3, |cos theta| down to 1e-6 on both sides:
    finite values, descaled weights in [0, 1], pdfs >= 0."""
    dist, alpha, ior = case
    material = EXTREME[case]
    for c in [1.0, 0.5, 1e-2, 1e-4, 1e-6, -1.0, -0.5, -1e-2, -1e-4, -1e-6]:
        wo = np.array([math.sqrt(1 - c * c), 0.0, c])
        out = sample(h, material, wo, uniforms(5000, 15))
        for key, value in out.items():
            assert np.all(np.isfinite(value)), (case, c, key)
        transmitted = out["wi"][:, 2] * c < 0
        eta2 = (ior if c > 0 else 1.0 / ior) ** 2
        descaled = out["weight"] * np.where(transmitted, eta2, 1.0)[:, None]
        assert np.all(descaled >= 0) and np.all(descaled <= 1.0 + 1e-4), (case, c)
        assert np.all(out["pdf"] >= 0)
        wi = random_sphere(2000, 16, min_cos=0.0)
        wi[:6, 2] = [1e-6, -1e-6, 0.0, 1.0, -1.0, 1e-5]
        wi[:6] = unit(wi[:6])
        pdf, f = evaluate(h, material, wo, wi)
        assert np.all(np.isfinite(pdf)) and np.all(np.isfinite(f)), (case, c)
        assert np.all(pdf >= 0) and np.all(f >= 0)


# ---- chi-square: sampled directions against the reference pdf ----


class WarpedAxis:
    """t' = S(t), a smooth CDF on [lo, hi] that follows the distribution of values: the
    mixture of Cauchy CDFs (truncated to [lo, hi]) centred on the values' quantiles of
    probability (j + 1/2) / KERNELS, each as wide as the spacing of its neighbours, so S is
    analytic, its density never 0, its tails heavy (those of GGX: never far below a lobe's),
    and it adapts to a lobe's width wherever the lobe lies; plus FLOOR of the uniform CDF. Too
    few values (< 64): the identity. S is tabulated on points that resolve every kernel, and
    the warp is the monotone cubic interpolation of the table's inverse, t = T(t') (C1, so its
    Jacobian 1 / T' is continuous); samples go the other way through the interpolation of the
    table itself, which inverts T to about 1e-6."""

    KERNELS = 32
    FLOOR = 0.01
    WIDTH = 1.0

    def __init__(self, values: np.ndarray, lo: float, hi: float) -> None:
        spread = np.tan(np.linspace(-1.55, 1.55, 41))
        t = np.linspace(lo, hi, 4001)
        u = (t - lo) / (hi - lo)
        if len(values) >= 64:
            q = np.quantile(values, (np.arange(self.KERNELS) + 0.5) / self.KERNELS)
            padded = np.concatenate([[q[0] - (q[1] - q[0])], q, [q[-1] + (q[-1] - q[-2])]])
            b = np.maximum(self.WIDTH * 0.5 * (padded[2:] - padded[:-2]), 1e-9 * (hi - lo))
            t = np.unique(np.clip(np.concatenate([t, (q + b * spread[:, None]).ravel()]), lo, hi))
            u = (t - lo) / (hi - lo)
            cdf = np.arctan((t[:, None] - q) / b).sum(axis=1)
            cdf = (cdf - cdf[0]) / (cdf[-1] - cdf[0])
            u = (1.0 - self.FLOOR) * cdf + self.FLOOR * u
        keep = np.concatenate([[True], np.diff(u) > 0])
        self.forward = PchipInterpolator(t[keep], u[keep])
        self.inverse = PchipInterpolator(u[keep], t[keep])
        self.inverse_slope = self.inverse.derivative()


class NormalFrame:
    """Coordinates of the upper hemisphere: x = cos theta in [0, 1] and phi = the azimuth
    from mu, in [-pi, pi); d omega = dx dphi. The horizon is x = 0."""

    def __init__(self, mu: float) -> None:
        self.mu = mu
        self.circles: list[float] = []  # values of x where the pdf is not smooth

    def coords(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        phi = np.mod(np.arctan2(d[:, 1], d[:, 0]) - self.mu + np.pi, 2.0 * np.pi) - np.pi
        return np.clip(d[:, 2], 0.0, 1.0), phi

    def direction(self, x: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(directions, d omega / (dx dphi))."""
        return _direction(x, self.mu + phi), np.ones_like(x)


class PoleAtWoFrame:
    """Coordinates of the upper hemisphere about v (wo mirrored to it, at elevation e): the
    angle gamma from v, x = sqrt((cos gamma - c_lo) / (1 - c_lo)) in [0, 1] with c_lo =
    -cos e (the farthest point above the horizon), and the azimuth psi about v from the
    direction towards the normal, scaled to phi = pi psi / psi_h(gamma) in [-pi, pi], psi_h
    the half-width of the arc of the circle gamma that is above the horizon (pi for gamma <=
    e). So the horizon is phi = +-pi, and circles about v are circles of the grid: for
    reflection from inside, total internal reflection sets in where wo.h = cos(gamma / 2)
    falls below the critical cosine, a circle about wo where F has a square-root cusp. psi_h
    has a kink at gamma = e (a circle of the grid too) and goes to 0 like the square root of
    cos gamma - c_lo at the far end, which the square root in x makes smooth (psi_h ~ x).
    d omega = d(cos gamma) dpsi = (1 - c_lo) 2 x psi_h(gamma) / pi dx dphi."""

    def __init__(self, v: np.ndarray, cusp_cos_gamma: float | None) -> None:
        self.v = v
        self.sin_e, self.cos_e = v[2], math.hypot(v[0], v[1])
        azimuth = math.atan2(v[1], v[0])
        horizontal = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
        self.up = np.array([0.0, 0.0, 1.0]) * self.cos_e - horizontal * self.sin_e
        self.across = np.cross(v, self.up)
        self.c_lo = -self.cos_e
        scale = 1.0 - self.c_lo
        self.circles = [math.sqrt((self.cos_e - self.c_lo) / scale)]  # gamma = e: psi_h's kink
        if cusp_cos_gamma is not None:
            self.circles.append(math.sqrt(max(cusp_cos_gamma - self.c_lo, 0.0) / scale))

    def _psi_h(self, cos_g: np.ndarray) -> np.ndarray:
        sin_g = np.sqrt(np.maximum(1.0 - cos_g**2, 0.0))
        # above the horizon: cos_g sin_e + sin_g cos(psi) cos_e > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            c = -cos_g * self.sin_e / (sin_g * self.cos_e)
        return np.arccos(np.clip(np.nan_to_num(c, nan=-1.0, posinf=1.0, neginf=-1.0), -1, 1))

    def coords(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cos_g = np.clip(d @ self.v, -1.0, 1.0)
        psi = np.arctan2(d @ self.across, d @ self.up)
        phi = np.clip(np.pi * psi / np.maximum(self._psi_h(cos_g), 1e-300), -np.pi, np.pi)
        return np.sqrt(np.clip((cos_g - self.c_lo) / (1.0 - self.c_lo), 0.0, 1.0)), phi

    def direction(self, x: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cos_g = self.c_lo + x * x * (1.0 - self.c_lo)
        sin_g = np.sqrt(np.maximum(1.0 - cos_g**2, 0.0))
        psi_h = self._psi_h(cos_g)
        psi = phi * psi_h / np.pi
        d = (
            cos_g[:, None] * self.v
            + (sin_g * np.cos(psi))[:, None] * self.up
            + (sin_g * np.sin(psi))[:, None] * self.across
        )
        return d, (1.0 - self.c_lo) * 2.0 * x * psi_h / np.pi


class PilotWarp:
    """A bijection of the hemisphere z >= 0 that spreads a lobe over the chi-square grid, in a
    frame's coordinates (x, phi) (NormalFrame, PoleAtWoFrame): x' = G(x), and in each slab of
    the grid between two x' edges its own u' = W_k(phi), phi' = 2 pi u'. G and the W_k are
    smooth CDFs (WarpedAxis) of a pilot sample drawn with another seed than the tested one,
    the W_k of the pilot directions in their slab: a lobe's spread in azimuth changes with x
    (wide towards the pole, narrow at a grazing horizon), which one W for all x would not
    follow. So the warped samples are close to uniform and the warped pdf is smooth inside
    every cell; it may jump only on the slabs' edges, which are cell edges. d omega' /
    d omega = G'(x) 2 pi W_k'(phi) / J, J = d omega / (dx dphi) of the frame; chi-square on
    warped samples against pdf / Jacobian at the warped grid tests the original samples, the
    map being a bijection fixed before them. ``edges``: the x' edges, CHI2_COS_BINS equal
    bins, those nearest to the images of the frame's circles (where the pdf or J is not
    smooth) moved onto them."""

    def __init__(self, pilot: np.ndarray, frame) -> None:
        self.frame = frame
        x, phi = frame.coords(pilot)
        self.g = WarpedAxis(x, 0.0, 1.0)
        edges = np.linspace(0.0, 1.0, CHI2_COS_BINS + 1)
        moved: set[int] = set()
        for circle in frame.circles:
            if 0.0 < circle < 1.0:
                xp = float(self.g.forward(np.array([circle]))[0])
                order = np.argsort(np.abs(edges[1:-1] - xp)) + 1
                k = next(int(i) for i in order if int(i) not in moved)
                edges[k] = xp
                moved.add(k)
        self.edges = np.sort(edges)
        slab = self._slab(self.g.forward(x))
        self.w = [WarpedAxis(phi[slab == k], -np.pi, np.pi) for k in range(len(edges) - 1)]

    def _slab(self, xp: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self.edges, xp, side="right") - 1, 0, len(self.edges) - 2)

    def forward(self, d: np.ndarray) -> np.ndarray:
        x, phi = self.frame.coords(d)
        xp = np.clip(self.g.forward(x), 0.0, 1.0)
        slab = self._slab(xp)
        up = np.zeros_like(xp)
        for k, w in enumerate(self.w):
            here = slab == k
            up[here] = w.forward(phi[here])
        return _direction(xp, 2.0 * np.pi * np.clip(up, 0.0, 1.0))

    def inverse(self, dp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(original directions, Jacobian d omega' / d omega) at warped directions."""
        xp = np.clip(dp[:, 2], 0.0, 1.0)
        up = np.mod(np.arctan2(dp[:, 1], dp[:, 0]), 2.0 * np.pi) / (2.0 * np.pi)
        x = self.g.inverse(xp)
        slab = self._slab(xp)
        phi, dphi_du = np.zeros_like(xp), np.zeros_like(xp)
        for k, w in enumerate(self.w):
            here = slab == k
            phi[here] = w.inverse(up[here])
            dphi_du[here] = w.inverse_slope(up[here])
        d, frame_jacobian = self.frame.direction(x, phi)
        jacobian = 2.0 * np.pi / (self.g.inverse_slope(xp) * dphi_du * frame_jacobian)
        return d, jacobian


def _direction(cos_theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    s = np.sqrt(np.maximum(0.0, 1.0 - cos_theta**2))
    return np.stack([s * np.cos(phi), s * np.sin(phi), cos_theta], axis=-1)


LOBES = ["reflection", "transmission"]
CHI2_CASES = [
    (dist, alpha, side, theta)
    for dist in DISTRIBUTIONS
    for alpha in ALPHAS
    for side in SIDES
    for theta in THETAS
]
N_CHI2 = 100_000
# Gauss-Legendre nodes per cell and axis; reflection at 89 degrees, whose lobe lies on the
# horizon, needs more (chi2.py demands that doubling them moves no cell by 0.1 sigma).
CHI2_COS_BINS, CHI2_SUB, CHI2_SUB_GRAZING = 20, 12, 20
# A lobe that draws fewer samples than this is tested by its count alone (below).
MIN_LOBE_SAMPLES = 2000


def lobe_chi2(
    h: harness.Harness,
    material: int,
    pdf_params: tuple,
    side: str,
    theta: float,
    lobe: str,
    seed: int,
) -> tuple[Chi2Result | None, int, float]:
    """The samples of one lobe (wi on wo's side, or through the surface) against the
    reference pdf with pdf_params (au, av, ior, dist), on PilotWarp's grid of the hemisphere
    (transmitted directions mirrored to it); the other lobe's and the rejected samples are
    the 'rejected' cell, expected N (1 - integral of this lobe's pdf), so the Fresnel split
    is tested too. The frame: PoleAtWoFrame for reflection from inside beyond normal
    incidence (the cusp of total internal reflection a circle of its grid), else
    NormalFrame, with the circle where GGX's refraction pdf jumps (below). Returns (result
    or None for a lobe with < MIN_LOBE_SAMPLES samples in the pilot, this lobe's sample
    count, the pilot's fraction)."""
    wo = wo_of(theta, side).astype(np.float32).astype(np.float64)
    sign = 1.0 if side == "outside" else -1.0  # z of wo's side
    flip = sign if lobe == "reflection" else -sign  # z of this lobe's side
    mirror = np.array([1.0, 1.0, flip])

    def lobe_dirs(out: dict) -> np.ndarray:
        wi = unit(out["wi"][out["pdf"] > 0])
        return wi[wi[:, 2] * flip > 0] * mirror  # on the upper hemisphere

    pilot = lobe_dirs(sample(h, material, wo, uniforms(N_CHI2, seed + 1)))
    tested = lobe_dirs(sample(h, material, wo, uniforms(N_CHI2, seed)))
    if len(pilot) < MIN_LOBE_SAMPLES:
        return None, len(tested), len(pilot) / N_CHI2
    au, av, ior, dist = pdf_params
    eta = ior if side == "outside" else 1.0 / ior
    if lobe == "reflection" and side == "inside" and theta > 0.0:
        # wo.h = cos(gamma / 2) = sqrt(1 - 1 / eta^2) at the critical angle (eta = n_t / n_o)
        cos_crit = math.sqrt(1.0 - eta**2)
        frame = PoleAtWoFrame(wo * mirror, 2.0 * cos_crit**2 - 1.0)
    else:
        frame = NormalFrame(PHI_O + math.pi)  # both lobes leave on the far side of wo
        if lobe == "transmission":
            # Refraction needs the facet h ~ +-(wo + eta wi) on wo's side: where wo_z + eta
            # wi_z = 0 it lies in the surface plane, and beyond it no facet refracts wo into
            # wi. GGX's D is not 0 there, so the pdf jumps at |wi_z| = wo_z / eta.
            frame.circles.append(abs(wo[2]) / eta)
    warp = PilotWarp(pilot, frame)

    def pdf_warped(dp: np.ndarray) -> np.ndarray:
        d, jacobian = warp.inverse(dp)
        _, pdf = walter_reference(wo[None, :], d * mirror, au, av, ior, dist)
        return pdf / jacobian

    result = directions_chi2(
        warp.forward(tested),
        pdf_warped,
        hemisphere=True,
        n_samples=N_CHI2,
        cos_bins=warp.edges,
        sub=CHI2_SUB_GRAZING if lobe == "reflection" and theta >= 89.0 else CHI2_SUB,
    )
    return result, len(tested), len(pilot) / N_CHI2


@pytest.mark.parametrize("lobe", LOBES)
@pytest.mark.parametrize(("dist", "alpha", "side", "theta"), CHI2_CASES)
def test_sampling_follows_pdf_chi2(h, dist, alpha, side, theta, lobe):
    """Pearson's chi-square of one lobe's sampled directions against the reference pdf,
    Sidak-corrected over all cases and both lobes. A lobe the sampler hardly ever picks
    (transmission beyond the critical angle from inside) is tested by its count: within 5
    standard errors of N times its probability, estimated from the pilot's independent
    count (both binomial)."""
    seed = 1000 + 10 * CHI2_CASES.index((dist, alpha, side, theta)) + 2 * LOBES.index(lobe)
    result, count, pilot_fraction = lobe_chi2(
        h, ROUGH[(dist, alpha)], (alpha, alpha, IOR, dist), side, theta, lobe, seed
    )
    if result is None:
        p = pilot_fraction
        sigma = math.sqrt(2.0 * max(p, 1.0 / N_CHI2) * (1.0 - p) / N_CHI2)
        assert abs(count / N_CHI2 - p) <= 5.0 * sigma, (count, p)
        return
    level = sidak_alpha(0.01, 2 * len(CHI2_CASES))
    assert result.total_probability <= 1.0 + 1e-3, result.describe()
    assert result.impossible == 0, result.describe()
    assert result.p_value >= level, f"p < {level:.3g}: {result.describe()}"


@pytest.mark.parametrize(
    ("dist", "side", "theta", "lobe", "wrong"),
    [
        ("ggx", "outside", 45.0, "transmission", "alpha"),
        ("beckmann", "inside", 0.0, "transmission", "alpha"),
        ("ggx", "outside", 0.0, "reflection", "ior"),
        ("beckmann", "outside", 45.0, "reflection", "ior"),
        ("ggx", "inside", 45.0, "reflection", "distribution"),
    ],
)
def test_chi2_rejects_a_wrong_pdf(h, dist, side, theta, lobe, wrong):
    """The same samples (alpha 0.3) against the pdf of alpha 0.33, of ior 1.45, or of the
    other distribution fail the test above."""
    params = {
        "alpha": (0.33, 0.33, IOR, dist),
        "ior": (0.3, 0.3, 1.45, dist),
        "distribution": (0.3, 0.3, IOR, "beckmann" if dist == "ggx" else "ggx"),
    }[wrong]
    result, _, _ = lobe_chi2(h, ROUGH[(dist, 0.3)], params, side, theta, lobe, 7)
    assert result is not None
    assert result.p_value < sidak_alpha(0.01, 2 * len(CHI2_CASES)), result.describe()


# ---- thin dielectric ----


def thin_reflectance(cos_o: np.ndarray, ior: float) -> np.ndarray:
    """R' = R + T^2 R / (1 - R^2) with R of one interface from outside, T = 1 - R."""
    r = fresnel_dielectric(cos_o, 1.0, ior)
    t = 1.0 - r
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(r < 1.0, r + t * t * r / (1.0 - r * r), 1.0)


@pytest.mark.parametrize("ior", THIN_IORS)
@pytest.mark.parametrize("side", SIDES)
def test_thin_dielectric_matches_closed_form(h, ior, side):
    """Sampled frequencies of reflection against R' (binomial: within 5 standard errors),
    reflection into the mirror direction, transmission straight through (wi = -wo), the
    weights the tints, delta lobes, the same from both sides; ior 1 passes everything."""
    n = 200_000
    for theta in [0.0, 30.0, 60.0, 80.0, 89.0]:
        wo = wo_of(theta, side)
        out = sample(h, THIN[ior], wo, uniforms(n, 21))
        assert np.all(out["pdf"] == 0.0) and np.all(out["eval"] == 0.0)
        reflected = out["wi"][:, 2] * wo[2] > 0
        mirror = np.array([-wo[0], -wo[1], wo[2]])
        np.testing.assert_allclose(
            out["wi"][reflected], np.broadcast_to(mirror, (reflected.sum(), 3)), atol=1e-6
        )
        np.testing.assert_allclose(
            out["wi"][~reflected], np.broadcast_to(-wo, ((~reflected).sum(), 3)), atol=1e-6
        )
        np.testing.assert_allclose(
            out["weight"][reflected], np.broadcast_to(TINT_R, (reflected.sum(), 3)), rtol=1e-6
        )
        np.testing.assert_allclose(
            out["weight"][~reflected], np.broadcast_to(TINT_T, ((~reflected).sum(), 3)), rtol=1e-6
        )
        r = float(thin_reflectance(np.array([abs(wo[2])]), ior)[0])
        if ior == 1.0:
            assert r < 1e-12 and not reflected.any()
            continue
        sigma = math.sqrt(r * (1 - r) / n)
        assert abs(reflected.mean() - r) <= 5 * sigma, (theta, reflected.mean(), r, sigma)


# ---- Mitsuba 3's roughdielectric ----


def _mitsuba():
    import mitsuba as mi

    mi.set_variant("scalar_rgb")  # whatever variant earlier tests left set
    return mi


def mitsuba_bsdf(mi, dist: str, alpha: float, ior: float):
    return mi.load_dict(
        {
            "type": "roughdielectric",
            "distribution": dist,
            "alpha": alpha,
            "int_ior": ior,
            "ext_ior": 1.0,  # Mitsuba's default is air (1.000277)
            "sample_visible": True,
        }
    )


def mitsuba_f_over_g(dist: str, alpha: float, ior: float, wo: np.ndarray, wi: np.ndarray):
    """Mitsuba's f cos (its wi is pyrt's wo, its wo pyrt's wi; both return f |cos| of the
    light's direction, for radiance) over its own masking term G (the separable G1 G1, for
    Beckmann with Walter's rational fit of G1) at its half vector."""
    mi = _mitsuba()
    bsdf = mitsuba_bsdf(mi, dist, alpha, ior)
    kind = mi.MicrofacetType.GGX if dist == "ggx" else mi.MicrofacetType.Beckmann
    distr = mi.MicrofacetDistribution(kind, alpha, alpha, True)
    ctx, si = mi.BSDFContext(), mi.SurfaceInteraction3f()
    out = np.zeros(len(wo))
    for i in range(len(wo)):
        si.wi = mi.Vector3f(*wo[i])
        light = mi.Vector3f(*wi[i])
        reflect = wo[i, 2] * wi[i, 2] > 0
        eta = ior if wo[i, 2] > 0 else 1.0 / ior
        m = unit(wo[i] + wi[i] * (1.0 if reflect else eta))
        m = m * math.copysign(1.0, m[2])
        g = distr.G(si.wi, light, mi.Vector3f(*m))
        out[i] = bsdf.eval(ctx, si, light)[0] / g if g > 0 else 0.0
    return out


@pytest.mark.parametrize("dist", DISTRIBUTIONS)
def test_matches_mitsuba_roughdielectric_eval(h, dist):
    """Mitsuba 3's roughdielectric (alpha 0.3, ior 1.5) on direction pairs from both sides,
    reflection and transmission (half of them drawn by pyrt's sampler). Mitsuba's masking term
    is the separable G1(wo) G1(wi) (and for Beckmann a rational fit of G1), pyrt's the
    height-correlated 1 / (1 + Lambda(wo) + Lambda(wi)), so each side's f cos is divided by
    its own term (pyrt's from the float64 reference, tested above): what remains, D, Fresnel,
    the refraction Jacobian and the (n_i / n_t)^2 scale, must agree to the precision of two
    float32 renderers (assert_close with twice the conditioning term). Negative controls:
    Mitsuba with alpha 0.33 or ior 1.45 misses the same bound on most pairs."""
    wo, wi = direction_pairs(h, ROUGH[(dist, 0.3)], 1200, 31, min_cos=0.05)
    _, f_cos = evaluate(h, ROUGH[(dist, 0.3)], wo, wi)
    g2 = 1.0 / (1.0 + smith_lambda(wo, 0.3, 0.3, dist) + smith_lambda(wi, 0.3, 0.3, dist))
    ours = f_cos[:, 0] / g2
    theirs = mitsuba_f_over_g(dist, 0.3, IOR, wo, wi)
    big = np.maximum(ours, theirs) > 1e-4 * theirs.max()
    transmitted = wo[:, 2] * wi[:, 2] < 0
    assert (big & transmitted).sum() > 300 and (big & ~transmitted).sum() > 300
    assert_close(ours[big], theirs[big], wo[big], wi[big], renderers=2)
    for alpha, ior in [(0.33, IOR), (0.3, 1.45)]:
        wrong = mitsuba_f_over_g(dist, alpha, ior, wo[big], wi[big])
        tol = (2e-3 + 8 * 2.0**-24 * fresnel_condition(wo[big], wi[big])) * wrong
        assert np.mean(np.abs(ours[big] - wrong) > tol) > 0.5, (alpha, ior)


def lobe_statistics(wi: np.ndarray, accepted: np.ndarray, wo_z: float) -> np.ndarray:
    """Per sample: [reflected, transmitted, and of each lobe wi_x, wi_y, |wi_z| and
    wi_x^2 + wi_y^2] (0 where rejected or in the other lobe), whose means are the lobes'
    probabilities, mean directions and spreads."""
    reflected = accepted & (wi[:, 2] * wo_z > 0)
    transmitted = accepted & (wi[:, 2] * wo_z < 0)
    cols = [reflected, transmitted]
    for lobe in (reflected, transmitted):
        x, y = lobe * wi[:, 0], lobe * wi[:, 1]
        cols += [x, y, lobe * np.abs(wi[:, 2]), x * x + y * y]
    return np.stack(cols, axis=1).astype(np.float64)


MITSUBA_SAMPLE_CASES = [
    (dist, side, theta)
    for dist in DISTRIBUTIONS
    for side, theta in [("outside", 0.0), ("outside", 60.0), ("inside", 30.0), ("inside", 60.0)]
]


@pytest.mark.parametrize(("dist", "side", "theta"), MITSUBA_SAMPLE_CASES)
def test_sampled_directions_match_mitsuba(h, dist, side, theta):
    """pyrt's and Mitsuba's sampling of alpha 0.3, ior 1.5, each 100000 samples with its
    own fixed seed: the probabilities of reflection and transmission and the mean direction of
    each lobe agree within z standard errors of the difference (both sample variances), z the
    two-sided normal quantile of 1e-3 Sidak-corrected over 10 statistics and these cases. The
    weights are not compared (Mitsuba's carry its separable G). Negative controls: pyrt with
    alpha 0.33 or ior 1.45 against the same Mitsuba samples exceeds the bound."""
    n = 100_000
    wo = wo_of(theta, side)
    mi = _mitsuba()
    bsdf = mitsuba_bsdf(mi, dist, 0.3, IOR)
    ctx, si = mi.BSDFContext(), mi.SurfaceInteraction3f()
    si.wi = mi.Vector3f(*wo)
    u = np.random.default_rng(41 + MITSUBA_SAMPLE_CASES.index((dist, side, theta))).random((n, 3))
    theirs_wi, theirs_ok = np.zeros((n, 3)), np.zeros(n, dtype=bool)
    for i in range(n):
        bs, weight = bsdf.sample(
            ctx, si, float(u[i, 0]), mi.Point2f(float(u[i, 1]), float(u[i, 2]))
        )
        theirs_wi[i] = [bs.wo[0], bs.wo[1], bs.wo[2]]
        theirs_ok[i] = bs.pdf > 0 and weight[0] > 0
    theirs = lobe_statistics(theirs_wi, theirs_ok, wo[2])
    k = len(MITSUBA_SAMPLE_CASES) * theirs.shape[1]
    z_crit = float(stats.norm.isf(sidak_alpha(1e-3, k) / 2.0))

    def worst_z(material: int) -> float:
        out = sample(h, material, wo, uniforms(n, 43))
        ours = lobe_statistics(out["wi"], out["pdf"] > 0, wo[2])
        diff = ours.mean(axis=0) - theirs.mean(axis=0)
        sigma = np.sqrt(ours.var(axis=0, ddof=1) / n + theirs.var(axis=0, ddof=1) / n)
        return float(np.max(np.abs(diff) / np.maximum(sigma, 1e-12)))

    assert worst_z(ROUGH[(dist, 0.3)]) < z_crit
    assert worst_z(WRONG_ALPHA[dist]) > z_crit
    assert worst_z(WRONG_IOR[dist]) > z_crit


# ---- renders ----


def furnace_scene(material: dict, size: int = 32) -> dict:
    """A sphere of the material under a uniform sky of radiance 1, seen by the path tracer
    with BSDF sampling only (no Russian roulette, 64 bounces)."""
    return {
        "camera": {
            "transform": {"from": [0, 0, 4], "at": [0, 0, 0], "up": [0, 1, 0]},
            "vertical fov": 30,
            "resolution": [size, size],
        },
        "background": 1.0,
        "integrator": {"type": "path tracer mats", "max bounces": 64, "russian roulette": False},
        "materials": [{"name": "glass", **material}],
        "surfaces": [{"type": "sphere", "radius": 1.0, "material": "glass"}],
    }


@pytest.mark.parametrize(
    "material",
    [
        {"type": "rough dielectric", "alpha": 1e-3},
        {"type": "rough dielectric", "alpha": 0.05, "distribution": "beckmann"},
        {"type": "rough dielectric", "alpha": 0.3},
        {"type": "rough dielectric", "alpha": 0.8, "distribution": "beckmann"},
        {"type": "thin dielectric", "ior": 1.5},
    ],
    ids=["ggx-0.001", "beckmann-0.05", "ggx-0.3", "beckmann-0.8", "thin"],
)
def test_furnace_never_gains_energy(material):
    """A path that leaves the sphere crossed its surface an even number of times, so the
    radiance scales 1 / eta^2 in and eta^2 out cancel and its weight is a product of
    descaled weights, each at most 1: no pixel exceeds 1 (+ 1e-5, float32), the sky is 1.
    The thin dielectric (tints 1) loses nothing, R' + T' = 1: every pixel is 1; alpha 1e-3
    loses only what masking takes (Lambda < 1e-5 below 80 degrees), so the sphere's centre
    (incidence below 30 degrees) is 1 to 1e-4."""
    size = 32
    result = pyrt.render(harness.scene_from_dict(furnace_scene(material, size)), spp=64, seed=3)
    assert result.stats.dropped_samples == 0
    image = result.image.astype(np.float64)
    assert image.max() <= 1.0 + 1e-5
    corners = image[[0, 0, -1, -1], [0, -1, 0, -1]]  # they see the sky only
    np.testing.assert_allclose(corners, 1.0, rtol=1e-6)
    centre = image[12:20, 12:20]
    if material["type"] == "thin dielectric":
        np.testing.assert_allclose(image, 1.0, rtol=1e-6)
    elif material["alpha"] == 1e-3:
        assert centre.min() >= 1.0 - 1e-4


def glass_scene(integrator: str, glass: list[dict]) -> dict:
    """A rough glass pane (one interface, so next-event estimation reaches the lamp through
    it) and a rough glass sphere in front of a quad lamp, in the dark: every path that
    carries light has passed rough glass."""
    return {
        "camera": {
            "transform": {"from": [0, 0.6, 3.6], "at": [0, 0.5, 0], "up": [0, 1, 0]},
            "vertical fov": 30,
            "resolution": [40, 24],
        },
        "integrator": {"type": integrator, "max bounces": 6},
        "materials": [
            {"name": "lamp", "type": "emission", "color": 2.0},
            {"name": "pane", **glass[0]},
            {"name": "ball", **glass[1]},
        ],
        "surfaces": [
            {
                "type": "quad",
                "size": [4.0, 3.0],
                "material": "lamp",
                "transform": {"translate": [0.0, 0.6, -1.5]},  # facing the camera (+z)
            },
            {
                "type": "quad",
                "size": [3.0, 2.0],
                "material": "pane",
                "transform": {"translate": [0.0, 0.5, -0.3]},
            },
            {
                "type": "sphere",
                "radius": 0.35,
                "material": "ball",
                "transform": {"translate": [-0.5, 0.45, 0.2]},
            },
        ],
    }


@pytest.mark.parametrize(
    "glass",
    [
        [
            {"type": "rough dielectric", "alpha": 0.5},
            {"type": "rough dielectric", "alpha": 0.1, "distribution": "beckmann"},
        ],
        [
            {"type": "rough dielectric", "alpha u": 0.2, "alpha v": 0.6, "ior": 1.33},
            {"type": "thin dielectric", "ior": 1.5},
        ],
    ],
    ids=["isotropic", "anisotropic-and-thin"],
)
def test_integrators_agree_through_rough_glass(glass):
    """BSDF sampling alone, light sampling, MIS, the volumetric path tracer and one-sample
    MIS weight the same paths differently: they agree only if the rough dielectric's pdf is
    the density its sampling draws and its transmission is evaluated for light behind the
    surface, and if every integrator lets its refracted directions through (material_
    transmits). The means of 2 x 2 blocks within 5 sigma (Sidak over 4 blocks x 3 channels x
    3 pairs would allow 3.9). Power, measured: with the rough dielectric's refraction eval
    10% too large, light sampling's image is 8% brighter, 7 sigma."""
    renders = {}
    for integrator in ("path tracer mats", "path tracer nee", "path tracer mis", "volpath"):
        scene = harness.scene_from_dict(glass_scene(integrator, glass))
        renders[integrator] = pyrt.render(scene, spp=1024, seed=7)
        assert renders[integrator].stats.dropped_samples == 0
    mis = renders["path tracer mis"]
    assert float(mis.image.mean()) > 0.2
    for integrator in ("path tracer mats", "path tracer nee", "volpath"):
        assert max_z_between(renders[integrator], mis, blocks=2) < 5.0, integrator


# ---- parsing ----


def test_parse_rough_and_thin_dielectrics():
    m = harness.material_of({"type": "rough dielectric", "roughness": 0.5})
    assert m.type == layout.MAT_ROUGH_DIELECTRIC and (m.alpha_u, m.alpha_v) == (0.25, 0.25)
    assert m.distribution == layout.MICROFACET_GGX and m.ior == 1.5  # the defaults
    np.testing.assert_allclose([m.color, m.color2], 1.0)
    m = harness.material_of(
        {
            "type": "rough dielectric",
            "alpha": 0.3,
            "distribution": "beckmann",
            "ior": 1.33,
            "reflectance": [0.9, 0.8, 0.7],
            "transmittance": 0.5,
        }
    )
    assert (m.alpha_u, m.distribution, m.ior) == (0.3, layout.MICROFACET_BECKMANN, 1.33)
    np.testing.assert_allclose(m.color, [0.9, 0.8, 0.7])
    np.testing.assert_allclose(m.color2, 0.5)
    m = harness.material_of({"type": "rough dielectric", "alpha u": 0.1, "alpha v": 0.3})
    assert m.is_anisotropic and (m.alpha_u, m.alpha_v) == (0.1, 0.3)
    assert (
        harness.material_of({"type": "rough dielectric", "distribution": "blinn"}).distribution == 1
    )
    assert harness.material_of({"type": "rough dielectric"}).alpha_u == 0.1  # Mitsuba's default
    # no roughness: the smooth dielectric; index matched: the thin dielectric of index 1
    assert (
        harness.material_of({"type": "rough dielectric", "roughness": 0}).type
        == layout.MAT_DIELECTRIC
    )
    m = harness.material_of({"type": "rough dielectric", "roughness": 0.2, "ior": 1.0})
    assert m.type == layout.MAT_THIN_DIELECTRIC and m.ior == 1.0
    m = harness.material_of(
        {"type": "thin dielectric", "ior": 1.0, "transmittance": [0.2, 0.4, 0.6]}
    )
    assert m.type == layout.MAT_THIN_DIELECTRIC
    np.testing.assert_allclose(m.color2, [0.2, 0.4, 0.6])
    records = pyrt.materials.material_records(
        [
            harness.material_of(
                {"type": "rough dielectric", "distribution": "beckmann", "alpha": 0.2}
            )
        ]
    )
    assert records[0]["distribution"] == layout.MICROFACET_BECKMANN


@pytest.mark.parametrize(
    ("material", "words"),
    [
        ({"type": "rough dielectric", "ior": 0.0}, "ior must be > 0"),
        ({"type": "rough dielectric", "distribution": "phong"}, "unsupported distribution"),
        ({"type": "rough dielectric", "roughness": 1.5}, r"\[0, 1\]"),
        ({"type": "rough dielectric", "roughness": 0.2, "alpha": 0.1}, "not both"),
        ({"type": "rough dielectric", "eta": 1.5}, "unknown key"),
        ({"type": "thin dielectric", "roughness": 0.2}, "unknown key"),
        ({"type": "thin dielectric", "ior": -1.0}, "ior must be > 0"),
    ],
)
def test_parse_errors_name_the_json_path(material, words):
    with pytest.raises(SceneError, match=words) as info:
        harness.material_of(material)
    assert "materials[0]" in str(info.value)


def test_feature_flags():
    scene = harness.scene_from_dict(
        {
            "camera": {"resolution": [4, 4]},
            "materials": [
                {"name": "a", "type": "rough dielectric", "alpha u": 0.1, "alpha v": 0.2},
                {"name": "b", "type": "thin dielectric"},
            ],
            "surfaces": [
                {"type": "sphere", "material": "a"},
                {"type": "sphere", "material": "b", "transform": {"translate": [3, 0, 0]}},
            ],
        }
    )
    flags = harness.flatten(scene).flags
    assert {"HAS_MAT_ROUGH_DIELECTRIC", "HAS_MAT_THIN_DIELECTRIC", "HAS_ANISOTROPY"} <= flags
