"""Helpers for the BSDF tests (tests/test_conductor.py, tests/test_rough_dielectric.py): the
batch kernels of kernels/bsdf.cl driven from numpy, and float64 references of the microfacet
terms (GGX and Beckmann, anisotropic) in their textbook tan-theta forms, independent of the
kernels' algebra (kernels/microfacet.h writes them without dividing by a cosine)."""

from __future__ import annotations

import math

import harness
import numpy as np
from scipy import special


def sample(h: harness.Harness, material: int, wo: np.ndarray, u: np.ndarray) -> dict:
    """bsdf_sample_batch: wi, weight, pdf (from sampling), eval_pdf and eval (at wi)."""
    n = len(u)
    wo = np.broadcast_to(np.asarray(wo, dtype=np.float32), (n, 3))
    outs = {
        "wi": h.output((n, 3)),
        "weight": h.output((n, 3)),
        "pdf": h.output(n),
        "eval_pdf": h.output(n),
        "eval": h.output((n, 3)),
    }
    h.run(
        "bsdf_sample_batch",
        n,
        h.buffer(h.flat.materials),
        np.int32(material),
        np.int32(n),
        h.buffer(wo),
        h.buffer(u.astype(np.float32)),
        *[buf for _, buf in outs.values()],
    )
    return {name: h.read(host, buf).astype(np.float64) for name, (host, buf) in outs.items()}


def evaluate(h: harness.Harness, material: int, wo: np.ndarray, wi: np.ndarray):
    """bsdf_eval_batch: (pdf, f cos theta_i) for pairs of directions."""
    wo = np.ascontiguousarray(np.broadcast_to(wo, wi.shape), dtype=np.float32)
    n = len(wi)
    pdf, pb = h.output(n)
    f, fb = h.output((n, 3))
    h.run(
        "bsdf_eval_batch",
        n,
        h.buffer(h.flat.materials),
        np.int32(material),
        np.int32(n),
        h.buffer(wo),
        h.buffer(wi.astype(np.float32)),
        pb,
        fb,
    )
    return h.read(pdf, pb).astype(np.float64), h.read(f, fb).astype(np.float64)


def uniforms(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).random((n, 4), dtype=np.float32)


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def direction_from(cos_theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    sin_theta = np.sqrt(np.maximum(0.0, 1.0 - cos_theta**2))
    return np.stack([sin_theta * np.cos(phi), sin_theta * np.sin(phi), cos_theta], axis=-1)


def direction(theta_deg: float, phi: float = 0.0, below: bool = False) -> np.ndarray:
    t = math.radians(theta_deg)
    z = -math.cos(t) if below else math.cos(t)
    return np.array([math.sin(t) * math.cos(phi), math.sin(t) * math.sin(phi), z])


# ---- microfacet references (float64) ----


def ndf(hv: np.ndarray, au: float, av: float, dist: str) -> np.ndarray:
    """D(h) for unit h (0 where h_z <= 0): GGX 1 / (pi au av cos^4 (1 + e)^2), Beckmann
    exp(-e) / (pi au av cos^4), e = tan^2 theta (cos^2 phi / au^2 + sin^2 phi / av^2)."""
    hz = hv[..., 2]
    up = hz > 0
    cos2 = np.where(up, hz**2, 1.0)
    e = (hv[..., 0] ** 2 / au**2 + hv[..., 1] ** 2 / av**2) / cos2
    if dist == "ggx":
        d = 1.0 / (np.pi * au * av * cos2**2 * (1.0 + e) ** 2)
    else:
        d = np.exp(-e) / (np.pi * au * av * cos2**2)
    return np.where(up, d, 0.0)


def smith_lambda(w: np.ndarray, au: float, av: float, dist: str) -> np.ndarray:
    """Lambda(w) (on either side of the surface: it depends on the slope of w only), with the
    projected alpha^2 = cos^2 phi au^2 + sin^2 phi av^2: GGX (sqrt(1 + alpha^2 tan^2) - 1) / 2,
    Beckmann (erf(a) - 1) / 2 + exp(-a^2) / (2 a sqrt(pi)), a = 1 / (alpha tan theta)."""
    r2 = w[..., 0] ** 2 * au**2 + w[..., 1] ** 2 * av**2  # alpha^2 sin^2 theta
    tan_alpha2 = r2 / np.maximum(w[..., 2] ** 2, 1e-300)  # alpha^2 tan^2 theta
    if dist == "ggx":
        return 0.5 * (np.sqrt(1.0 + tan_alpha2) - 1.0)
    with np.errstate(divide="ignore"):
        a = 1.0 / np.sqrt(tan_alpha2)
    finite = np.isfinite(a) & (a < 30.0)  # beyond, Lambda < 1e-390
    a = np.where(finite, a, 1.0)
    lam = 0.5 * (special.erf(a) - 1.0) + np.exp(-(a**2)) / (2.0 * a * math.sqrt(math.pi))
    return np.where(finite, np.maximum(lam, 0.0), 0.0)


def fresnel_dielectric(cos_i: np.ndarray, n_i, n_t) -> np.ndarray:
    """Unpolarized Fresnel reflectance from the side of index n_i into n_t (1 on total
    internal reflection), from the s and p amplitudes."""
    cos_i = np.clip(np.abs(cos_i), 0.0, 1.0)
    sin2_t = (n_i / n_t) ** 2 * (1.0 - cos_i**2)
    cos_t = np.sqrt(np.maximum(0.0, 1.0 - sin2_t))
    rs = (n_i * cos_i - n_t * cos_t) / (n_i * cos_i + n_t * cos_t)
    rp = (n_t * cos_i - n_i * cos_t) / (n_t * cos_i + n_i * cos_t)
    return np.where(sin2_t >= 1.0, 1.0, 0.5 * (rs**2 + rp**2))


def conductor_reference(wo: np.ndarray, wi: np.ndarray, au: float, av: float, dist: str):
    """(f cos theta_i, pdf of visible-normal sampling) of a microfacet mirror with F = 1:
    f = D G2 / (4 cos_o cos_i), pdf = G1(wo) D (wo.h) / cos_o / (4 wo.h)."""
    h = unit(wo + wi)
    lo, li = smith_lambda(wo, au, av, dist), smith_lambda(wi, au, av, dist)
    d = ndf(h, au, av, dist)
    f_cos = d / (1.0 + lo + li) / (4.0 * wo[:, 2])
    pdf = d / (1.0 + lo) / (4.0 * wo[:, 2])
    ok = (wo[:, 2] > 0) & (wi[:, 2] > 0)
    return np.where(ok, f_cos, 0.0), np.where(ok, pdf, 0.0)


# ---- renders ----


def max_z_between(a, b, blocks: int = 4) -> float:
    """Largest |difference| / standard error of block means of two independent renders."""
    h, w = a.image.shape[:2]
    ys, xs = np.linspace(0, h, blocks + 1).astype(int), np.linspace(0, w, blocks + 1).astype(int)
    worst = 0.0
    for i in range(blocks):
        for j in range(blocks):
            sl = (slice(ys[i], ys[i + 1]), slice(xs[j], xs[j + 1]))
            n = a.image[sl].shape[0] * a.image[sl].shape[1]
            diff = a.image[sl].mean(axis=(0, 1)) - b.image[sl].mean(axis=(0, 1))
            var = a.variance_of_mean[sl].sum(axis=(0, 1)) + b.variance_of_mean[sl].sum(axis=(0, 1))
            worst = max(worst, float(np.max(np.abs(diff) / np.sqrt(var / n**2 + 1e-30))))
    return worst
