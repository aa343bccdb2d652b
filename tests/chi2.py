"""Chi-square goodness-of-fit tests for sampling routines (the way Mitsuba and pbrt test theirs).

Samples are histogrammed on a grid over a 2D parameterization of their domain; the expected
count of each cell is the sample count times the pdf integrated numerically over the cell
(Gauss-Legendre with ``sub x sub`` nodes per cell); cells whose expected count is
below 5 are pooled; Pearson's statistic is compared with the chi-square distribution
(scipy). A test fails when its p-value is below the Sidak-corrected level
``1 - (1 - alpha) ** (1 / n_tests)``, so a parameterized suite of ``n_tests`` cases has an
overall false-failure rate of ``alpha`` (0.01). Use fixed seeds, so results repeat.

Samples that the routine rejected are accounted for: pass ``n_samples`` (the number of
attempts) and the missing ``n_samples - len(samples)`` are one more cell, whose expected
count is ``n_samples * (1 - integral of the pdf over the domain)``. A pdf that integrates to
less than 1 (a lobe cut off by the horizon) is then tested correctly.

API (each ``pdf`` is vectorized: an array of points or unit directions in, densities out):

- ``assert_directions_follow_pdf(dirs, pdf, n_tests=1, hemisphere=False, n_samples=None)``:
  unit directions, ``(N, 3)``, against a solid-angle pdf; grid in ``(cos theta, phi)``
  (20 x 40 cells; on ``hemisphere=True`` only z >= 0, where dirs below are a failure).
- ``assert_points_follow_pdf(points, pdf, domain, n_tests=1, n_samples=None)``: 2D points
  ``(N, 2)`` against an area pdf on ``domain`` ``"square"`` ([0, 1]^2, grid in x, y),
  ``"disk"`` (unit disk, grid in (r^2, phi)) or ``"triangle"`` (barycentrics (b1, b2) with
  b1, b2 >= 0, b1 + b2 <= 1, area 1/2, grid in (b1, b2 / (1 - b1))).
- ``assert_values_follow_pdf(x, pdf, lo, hi, n_tests=1, n_samples=None)``: 1D.
- ``directions_chi2`` / ``points_chi2`` / ``values_chi2``: the same, returning a
  ``Chi2Result`` (statistic, dof, p_value, ...) instead of asserting.
- ``pearson_pooled(observed, expected)`` and ``sidak_alpha(alpha, n_tests)``: the pieces.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

ALPHA = 0.01
MIN_EXPECTED = 5.0

Pdf = Callable[[np.ndarray], np.ndarray]


def sidak_alpha(alpha: float, n_tests: int) -> float:
    """Per-test level so that n_tests independent tests fail together with probability alpha."""
    return 1.0 - (1.0 - alpha) ** (1.0 / max(n_tests, 1))


@dataclass
class Chi2Result:
    statistic: float
    dof: int
    p_value: float
    n_samples: int
    total_probability: float  # integral of the pdf over the domain (numerical)
    impossible: int  # samples in cells where the pdf integrates to exactly zero
    worst: list[str]  # the cells that contribute most, for the failure message

    def describe(self) -> str:
        return (
            f"chi2 = {self.statistic:.1f}, dof = {self.dof}, p = {self.p_value:.3g}, "
            f"N = {self.n_samples}, integral of pdf = {self.total_probability:.5f}, "
            f"samples where pdf = 0: {self.impossible}; worst cells: {'; '.join(self.worst)}"
        )


def pearson_pooled(
    observed: np.ndarray, expected: np.ndarray, labels: list[str] | None = None
) -> tuple[float, int, float, list[str]]:
    """Pearson's chi-square after pooling all cells with expected count < 5 into one cell.

    If the pool itself stays below 5 it joins the smallest remaining cell. Returns
    (statistic, degrees of freedom, p-value, descriptions of the worst cells)."""
    observed = np.asarray(observed, dtype=np.float64).ravel()
    expected = np.asarray(expected, dtype=np.float64).ravel()
    labels = labels or [f"cell {i}" for i in range(len(observed))]
    small = expected < MIN_EXPECTED
    obs = list(observed[~small])
    exp = list(expected[~small])
    names = [labels[i] for i in np.flatnonzero(~small)]
    pool_obs, pool_exp = float(observed[small].sum()), float(expected[small].sum())
    if small.any():
        if pool_exp < MIN_EXPECTED and exp:
            j = int(np.argmin(exp))
            obs[j] += pool_obs
            exp[j] += pool_exp
            names[j] += " + pooled"
        else:
            obs.append(pool_obs)
            exp.append(pool_exp)
            names.append(f"pool of {int(small.sum())} cells")
    o, e = np.array(obs), np.array(exp)
    if len(o) < 2:
        raise ValueError("fewer than two cells with enough expected samples; take more samples")
    terms = (o - e) ** 2 / e
    statistic = float(terms.sum())
    dof = len(o) - 1
    p_value = float(stats.chi2.sf(statistic, dof))
    order = np.argsort(terms)[::-1][:4]
    worst = [f"{names[i]}: observed {o[i]:.0f}, expected {e[i]:.1f}" for i in order]
    return statistic, dof, p_value, worst


def _cell_integrals(
    density: Callable[[np.ndarray, np.ndarray], np.ndarray],
    a_edges: np.ndarray,
    b_edges: np.ndarray,
    sub: int,
) -> np.ndarray:
    """Integral of density(a, b) over each cell of the (a, b) grid: shape (len(a)-1, len(b)-1).

    Gauss-Legendre with sub x sub nodes per cell: exact for polynomials of degree 2 sub - 1,
    and its nodes are inside the cell, so a pdf that is cut off exactly on a cell edge (the
    horizon of a hemisphere) is integrated from the correct side."""
    nodes, weights = np.polynomial.legendre.leggauss(sub)
    s = 0.5 * (nodes + 1.0)
    w = 0.5 * weights
    a = a_edges[:-1, None] + np.diff(a_edges)[:, None] * s[None, :]  # (na, sub)
    b = b_edges[:-1, None] + np.diff(b_edges)[:, None] * s[None, :]  # (nb, sub)
    aa = np.broadcast_to(a[:, None, :, None], (len(a), len(b), sub, sub))
    bb = np.broadcast_to(b[None, :, None, :], (len(a), len(b), sub, sub))
    values = np.asarray(density(aa.ravel(), bb.ravel()), dtype=np.float64)
    values = values.reshape(len(a), len(b), sub, sub)
    if not np.all(np.isfinite(values)) or np.any(values < 0):
        raise ValueError("the pdf must be finite and >= 0 on the whole domain")
    mean = np.einsum("ijkl,k,l->ij", values, w, w)
    return mean * np.diff(a_edges)[:, None] * np.diff(b_edges)[None, :]


def _grid_chi2(
    a: np.ndarray,
    b: np.ndarray,
    density: Callable[[np.ndarray, np.ndarray], np.ndarray],
    a_edges: np.ndarray,
    b_edges: np.ndarray,
    n_samples: int | None,
    sub: int,
    axis_names: tuple[str, str],
) -> Chi2Result:
    n_valid = len(a)
    n_total = n_valid if n_samples is None else int(n_samples)
    if n_total < n_valid:
        raise ValueError("n_samples is smaller than the number of samples")
    counts, _, _ = np.histogram2d(a, b, bins=[a_edges, b_edges])
    if counts.sum() != n_valid:
        raise AssertionError(f"{n_valid - int(counts.sum())} samples lie outside the domain")
    prob = _cell_integrals(density, a_edges, b_edges, sub)
    # The quadrature must be far more accurate than the counting noise: compare with twice
    # the nodes and demand agreement to a tenth of a standard deviation in every cell.
    fine = _cell_integrals(density, a_edges, b_edges, 2 * sub)
    error = n_total * np.abs(fine - prob) / np.sqrt(np.maximum(n_total * fine, 1.0))
    if error.max() > 0.1:
        i, j = np.unravel_index(int(np.argmax(error)), error.shape)
        raise ValueError(
            f"the pdf is not integrated accurately on this grid: {error.max():.2f} sigma in the "
            f"cell {axis_names[0]} [{a_edges[i]:.4g}, {a_edges[i + 1]:.4g}] {axis_names[1]} "
            f"[{b_edges[j]:.4g}, {b_edges[j + 1]:.4g}] (expected {n_total * fine[i, j]:.1f} "
            f"samples, {n_total * prob[i, j]:.1f} with half the nodes); use finer bins where it "
            "is peaked (cos_edges_near_pole), cell edges at its discontinuities, or a larger sub"
        )
    prob = fine
    total = float(prob.sum())
    impossible = int(counts[prob == 0.0].sum())
    labels = [
        f"{axis_names[0]} [{a_edges[i]:.3g}, {a_edges[i + 1]:.3g}] "
        f"{axis_names[1]} [{b_edges[j]:.3g}, {b_edges[j + 1]:.3g}]"
        for i in range(len(a_edges) - 1)
        for j in range(len(b_edges) - 1)
    ]
    observed = list(counts.ravel())
    expected = list(n_total * prob.ravel())
    # Samples the routine rejected: their expected count is the pdf's missing mass.
    missing_mass = max(1.0 - total, 0.0)
    if n_samples is not None or missing_mass * n_total >= MIN_EXPECTED:
        observed.append(n_total - n_valid)
        expected.append(n_total * missing_mass)
        labels.append("rejected samples")
    statistic, dof, p_value, worst = pearson_pooled(np.array(observed), np.array(expected), labels)
    return Chi2Result(statistic, dof, p_value, n_total, total, impossible, worst)


def _check(result: Chi2Result, n_tests: int, alpha: float, what: str) -> None:
    level = sidak_alpha(alpha, n_tests)
    if result.total_probability > 1.0 + 1e-3:
        raise AssertionError(f"{what}: the pdf integrates to more than 1; {result.describe()}")
    if result.impossible:
        raise AssertionError(
            f"{what}: {result.impossible} samples where the pdf is 0; {result.describe()}"
        )
    if not result.p_value >= level:
        raise AssertionError(
            f"{what} does not follow its pdf (p < {level:.3g}, Sidak over {n_tests} tests): "
            f"{result.describe()}"
        )


# ---- directions on the sphere ----


def _directions_from_grid(cos_theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    sin_theta = np.sqrt(np.maximum(0.0, 1.0 - cos_theta**2))
    return np.stack([sin_theta * np.cos(phi), sin_theta * np.sin(phi), cos_theta], axis=-1)


def cos_edges_near_pole(bins: int, lobe_width: float, hemisphere: bool = False) -> np.ndarray:
    """cos theta edges for a lobe around +z whose 1 - cos theta is about ``lobe_width``: on
    [0, 1], 1 - cos theta grows geometrically from lobe_width / 8 to 1, so the bins resolve
    the peak and the tail alike; the full sphere adds bins // 4 equal bins on [-1, 0] (an
    edge at the horizon, where pdfs are often cut off)."""
    lower = 0 if hemisphere else bins // 4
    upper = bins - lower
    start = min(lobe_width / 8.0, 1.0 / upper)
    one_minus_cos = np.geomspace(start, 1.0, upper)
    top = np.concatenate([[0.0], (1.0 - one_minus_cos)[::-1][1:], [1.0]])
    return np.concatenate([np.linspace(-1.0, 0.0, lower + 1)[:-1], top])


def directions_chi2(
    dirs: np.ndarray,
    pdf: Pdf,
    hemisphere: bool = False,
    n_samples: int | None = None,
    cos_bins: int | Sequence[float] = 20,
    phi_bins: int = 40,
    sub: int = 6,
) -> Chi2Result:
    """Chi-square of unit directions (N, 3) against a solid-angle pdf on the sphere.

    The solid angle is d(cos theta) d(phi), so the pdf is integrated over the cells of the
    (cos theta, phi) grid without a Jacobian. ``cos_bins`` is a number of equal bins or the
    edges themselves (increasing, from 0 or -1 to 1; see ``cos_edges_near_pole``)."""
    dirs = np.asarray(dirs, dtype=np.float64).reshape(-1, 3)
    length = np.linalg.norm(dirs, axis=1)
    bad = ~(np.abs(length - 1.0) < 1e-4)
    if bad.any():
        example = dirs[bad][0]
        raise AssertionError(f"{int(bad.sum())} directions are not unit length, e.g. {example}")
    if hemisphere and np.any(dirs[:, 2] < 0.0):
        raise AssertionError(f"{int((dirs[:, 2] < 0).sum())} directions lie below the hemisphere")
    cos_theta = np.clip(dirs[:, 2], -1.0, 1.0)
    phi = np.mod(np.arctan2(dirs[:, 1], dirs[:, 0]), 2.0 * np.pi)
    lo = 0.0 if hemisphere else -1.0
    if isinstance(cos_bins, int):
        cos_edges = np.linspace(lo, 1.0, cos_bins + 1)
    else:
        cos_edges = np.asarray(cos_bins, dtype=np.float64)
        if cos_edges[0] != lo or cos_edges[-1] != 1.0 or np.any(np.diff(cos_edges) <= 0):
            raise ValueError(f"cos edges must increase from {lo} to 1")
    phi_edges = np.linspace(0.0, 2.0 * np.pi, phi_bins + 1)

    def density(c: np.ndarray, p: np.ndarray) -> np.ndarray:
        return pdf(_directions_from_grid(c, p))

    return _grid_chi2(
        cos_theta, phi, density, cos_edges, phi_edges, n_samples, sub, ("cos theta", "phi")
    )


def assert_directions_follow_pdf(
    dirs: np.ndarray,
    pdf: Pdf,
    n_tests: int = 1,
    hemisphere: bool = False,
    n_samples: int | None = None,
    alpha: float = ALPHA,
    cos_bins: int | Sequence[float] = 20,
    phi_bins: int = 40,
    sub: int = 6,
    what: str = "directions",
) -> Chi2Result:
    result = directions_chi2(dirs, pdf, hemisphere, n_samples, cos_bins, phi_bins, sub)
    _check(result, n_tests, alpha, what)
    return result


# ---- points on the unit square, disk and triangle ----


def _square(points: np.ndarray, pdf: Pdf):
    def density(x, y):
        return pdf(np.stack([x, y], axis=-1))

    return points[:, 0], points[:, 1], density, (0.0, 1.0), (0.0, 1.0), ("x", "y")


def _disk(points: np.ndarray, pdf: Pdf):
    r2 = points[:, 0] ** 2 + points[:, 1] ** 2
    if np.any(r2 > 1.0 + 1e-6):
        raise AssertionError(f"{int((r2 > 1 + 1e-6).sum())} points lie outside the unit disk")
    phi = np.mod(np.arctan2(points[:, 1], points[:, 0]), 2.0 * np.pi)

    def density(s, p):  # dA = r dr dphi = 1/2 d(r^2) dphi
        r = np.sqrt(s)
        return 0.5 * pdf(np.stack([r * np.cos(p), r * np.sin(p)], axis=-1))

    return np.minimum(r2, 1.0), phi, density, (0.0, 1.0), (0.0, 2.0 * np.pi), ("r^2", "phi")


def _triangle(points: np.ndarray, pdf: Pdf):
    b1, b2 = points[:, 0], points[:, 1]
    tol = 1e-6
    if np.any((b1 < -tol) | (b2 < -tol) | (b1 + b2 > 1.0 + tol)):
        raise AssertionError("barycentrics lie outside the triangle")
    t = np.where(b1 < 1.0, b2 / np.maximum(1.0 - b1, 1e-30), 0.0)

    def density(a, s):  # b1 = a, b2 = s (1 - a): dA = (1 - a) da ds
        return (1.0 - a) * pdf(np.stack([a, s * (1.0 - a)], axis=-1))

    return (
        np.clip(b1, 0.0, 1.0),
        np.clip(t, 0.0, 1.0),
        density,
        (0.0, 1.0),
        (0.0, 1.0),
        ("b1", "b2 / (1 - b1)"),
    )


_DOMAINS = {"square": _square, "disk": _disk, "triangle": _triangle}


def points_chi2(
    points: np.ndarray,
    pdf: Pdf,
    domain: str = "square",
    n_samples: int | None = None,
    bins: tuple[int, int] = (20, 20),
    sub: int = 6,
) -> Chi2Result:
    """Chi-square of 2D points (N, 2) against an area pdf on the unit square, disk or triangle."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    a, b, density, a_range, b_range, names = _DOMAINS[domain](points, pdf)
    a_edges = np.linspace(*a_range, bins[0] + 1)
    b_edges = np.linspace(*b_range, bins[1] + 1)
    return _grid_chi2(a, b, density, a_edges, b_edges, n_samples, sub, names)


def assert_points_follow_pdf(
    points: np.ndarray,
    pdf: Pdf,
    domain: str = "square",
    n_tests: int = 1,
    n_samples: int | None = None,
    alpha: float = ALPHA,
    bins: tuple[int, int] = (20, 20),
    sub: int = 6,
    what: str = "points",
) -> Chi2Result:
    result = points_chi2(points, pdf, domain, n_samples, bins, sub)
    _check(result, n_tests, alpha, f"{what} on the {domain}")
    return result


# ---- 1D ----


def values_chi2(
    x: np.ndarray,
    pdf: Pdf,
    lo: float,
    hi: float,
    n_samples: int | None = None,
    bins: int = 50,
    sub: int = 6,
) -> Chi2Result:
    """Chi-square of scalars in [lo, hi] against a pdf (one grid row, so the 2D code applies)."""
    x = np.asarray(x, dtype=np.float64).ravel()

    def density(v, _):
        return pdf(v)

    return _grid_chi2(
        x,
        np.full(len(x), 0.5),
        density,
        np.linspace(lo, hi, bins + 1),
        np.array([0.0, 1.0]),
        n_samples,
        sub,
        ("x", "-"),
    )


def assert_values_follow_pdf(
    x: np.ndarray,
    pdf: Pdf,
    lo: float,
    hi: float,
    n_tests: int = 1,
    n_samples: int | None = None,
    alpha: float = ALPHA,
    bins: int = 50,
    sub: int = 6,
    what: str = "values",
) -> Chi2Result:
    result = values_chi2(x, pdf, lo, hi, n_samples, bins, sub)
    _check(result, n_tests, alpha, what)
    return result
