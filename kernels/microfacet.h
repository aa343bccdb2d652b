/* Microfacet distributions shared by the rough conductor (kernels/conductor.cl) and the rough
 * dielectric (kernels/rough_dielectric.cl): the normal distribution D, the Smith masking
 * term and sampling of the distribution of visible normals, for GGX (Trowbridge-Reitz) and
 * Beckmann, anisotropic (alpha.x along the tangent dP/du, alpha.y along the bitangent),
 * chosen per material by Material.distribution (MICROFACET_GGX or MICROFACET_BECKMANN).
 *
 * Every Smith term is written with
 *     L(w) = |w_z| (1 + 2 Lambda(w)),   r(w)^2 = alpha_x^2 w_x^2 + alpha_y^2 w_y^2,
 *   GGX       L(w) = sqrt(w_z^2 + r^2)
 *             (Lambda = (sqrt(1 + alpha^2 tan^2 theta) - 1) / 2; L is the projected
 *             roughness s(w) of kernels/conductor.cl),
 *   Beckmann  L(w) = |w_z| erf(a) + r exp(-a^2) / sqrt(pi),   a = |w_z| / r = 1 / (alpha tan theta)
 *             (Lambda = (erf(a) - 1) / 2 + exp(-a^2) / (2 a sqrt(pi)), exact, not the rational
 *             fit of Walter et al. 2007),
 * which is finite at w_z = 0 (r for GGX, r / sqrt(pi) for Beckmann) and never divides by a
 * cosine, so that
 *     G1(w)      = 1 / (1 + Lambda(w))               = 2 |w_z| / (|w_z| + L(w)),
 *     G2(wo, wi) = 1 / (1 + Lambda(wo) + Lambda(wi)) = 2 |wo_z wi_z| / (L(wo) |wi_z| + L(wi) |wo_z|),
 * the height-correlated masking-shadowing term (Heitz 2014), exact for reflection. Lambda
 * depends on the slope of w only, so a transmitted wi (below the surface) takes the same form
 * with |wi_z|, as in Cycles and pbrt-v4 (Heitz's exact height-correlated term for refraction
 * is a Beta function of the two Lambdas, close to this one). */

/* Alphas below this are raised to it: the lobe stays representable in float (D <= 3.2e7). */
#define MICROFACET_MIN_ALPHA 1e-4f
#define INV_SQRT_PI 0.56418958354775628695f
#define SQRT_PI 1.77245385090551602730f

inline float2 microfacet_alphas(MaterialRef m) {
    return (float2)(fmax(m->alpha_u, MICROFACET_MIN_ALPHA), fmax(m->alpha_v, MICROFACET_MIN_ALPHA));
}

/* ---- GGX ---- */

/* D(h) = 1 / (pi au av (hx^2/au^2 + hy^2/av^2 + hz^2)^2) for a unit h; q >= min(1, 1/a^2). */
inline float ggx_d(float3 h, float2 alpha) {
    if (h.z <= 0.0f) return 0.0f;
    float x = h.x / alpha.x, y = h.y / alpha.y;
    float q = x * x + y * y + h.z * h.z;
    return 1.0f / fmax(PI * alpha.x * alpha.y * q * q, 1e-30f);
}

/* L(w) of the header comment: |w_z| sqrt(1 + alpha^2(phi) tan^2 theta). */
inline float ggx_projected_roughness(float3 w, float2 alpha) {
    float x = alpha.x * w.x, y = alpha.y * w.y;
    return sqrt(x * x + y * y + w.z * w.z);
}

/* A visible normal for wo (wo.z > 0), Heitz 2018: stretch wo to the alpha = 1 configuration,
 * sample the visible hemisphere there (a uniform point on the spherical cap z >= -v.z, offset
 * by v: Dupuy and Benyoub 2023) and unstretch. */
inline float3 ggx_sample_visible_normal(float3 wo, float2 alpha, float2 u) {
    float3 v = normalize((float3)(alpha.x * wo.x, alpha.y * wo.y, wo.z));
    float phi = 2.0f * PI * u.x;
    float z = fma(1.0f - u.y, 1.0f + v.z, -v.z);
    float sin_theta = safe_sqrt(1.0f - z * z);
    float3 hs = (float3)(sin_theta * cos(phi), sin_theta * sin(phi), z) + v;
    float3 h = (float3)(alpha.x * hs.x, alpha.y * hs.y, fmax(hs.z, 0.0f));
    float len2 = dot(h, h);
    return len2 > 1e-30f ? h * rsqrt(len2) : (float3)(0.0f, 0.0f, 1.0f);
}

/* ---- Beckmann ---- */

/* D(h) = exp(-(hx^2/au^2 + hy^2/av^2) / hz^2) / (pi au av hz^4) for a unit h (the slopes
 * -h_xy / h_z are Gaussian with variances alpha^2 / 2). Towards the horizon the exponential
 * reaches 0 long before hz^4 underflows. */
inline float beckmann_d(float3 h, float2 alpha) {
    if (h.z <= 0.0f) return 0.0f;
    float x = h.x / alpha.x, y = h.y / alpha.y;
    float z2 = h.z * h.z;
    float e = exp(-(x * x + y * y) / z2);
    return e / fmax(PI * alpha.x * alpha.y * z2 * z2, 1e-30f);
}

/* L(w) of the header comment; a = inf (r = 0: at the normal) gives |w_z|. */
inline float beckmann_projected_roughness(float3 w, float2 alpha) {
    float x = alpha.x * w.x, y = alpha.y * w.y;
    float r = sqrt(x * x + y * y);
    float z = fabs(w.z);
    if (!(r > 0.0f)) return z;
    float a = z / r;
    return fma(z, erf(a), r * exp(-a * a) * INV_SQRT_PI);
}

/* erf^-1(x) for |x| < 1: Giles' single-precision approximation ("Approximating the erfinv
 * function", GPU Computing Gems Jade Edition, 2011), relative error about 1e-7. */
inline float erfinv_approx(float x) {
    float w = -log((1.0f - x) * (1.0f + x));
    float p;
    if (w < 5.0f) {
        w -= 2.5f;
        p = 2.81022636e-08f;
        p = fma(p, w, 3.43273939e-07f);
        p = fma(p, w, -3.5233877e-06f);
        p = fma(p, w, -4.39150654e-06f);
        p = fma(p, w, 0.00021858087f);
        p = fma(p, w, -0.00125372503f);
        p = fma(p, w, -0.00417768164f);
        p = fma(p, w, 0.246640727f);
        p = fma(p, w, 1.50140941f);
    } else {
        w = sqrt(w) - 3.0f;
        p = -0.000200214257f;
        p = fma(p, w, 0.000100950558f);
        p = fma(p, w, 0.00134934322f);
        p = fma(p, w, -0.00367342844f);
        p = fma(p, w, 0.00573950773f);
        p = fma(p, w, -0.0076224613f);
        p = fma(p, w, 0.00943887047f);
        p = fma(p, w, 1.00167406f);
        p = fma(p, w, 2.83297682f);
    }
    return p * x;
}

/* The visible slope along wo's azimuth in the alpha = 1 configuration (below), for the
 * incidence (cos theta, sin theta) = (c, s), by inversion of its CDF:
 *     N(x) = c sqrt(pi) erfc(-x) + s exp(-x^2),   x <= x_max = c / s,   C(x) = N(x) / N(x_max),
 * N being twice the integral of exp(-t^2) (c - t s) up to x, and N' = 2 exp(-x^2) (c - x s)
 * > 0. x solves N(x) = u N(x_max) by Newton's method kept inside a bracket [lo, hi] that each
 * iterate shrinks (bisection whenever a Newton step would leave it), so it converges for every
 * u; to float precision (a few ulps), it is exact. Measured in a float32 emulation: 1 to 5
 * iterations on average (1 at normal incidence), at most 8 to 17 but near grazing incidence
 * with u -> 1, where the density vanishes at x_max and Newton converges only linearly. u is kept in [2^-24, 1 - 2^-24]: then N(-6) < u N(x_max)
 * (N(x_max) >= 1 on the quarter circle) and N(6) > u N(x_max), so [-6, min(x_max, 6)] brackets
 * the root (the mass cut off is below 1e-7). Initial guess: the exact inverse of the limit
 * s = 0 (a Gaussian: erf^-1(2u - 1)) or c = 0 (exp(-x^2) = u), whichever term dominates N. */
inline float beckmann_visible_slope_x(float c, float s, float u) {
    u = clamp(u, 0x1p-24f, 1.0f - 0x1p-24f);
    float x_max = c / s; /* +inf at normal incidence */
    float target = u * fma(c * SQRT_PI, erfc(-x_max), s * exp(-x_max * x_max));
    float lo = -6.0f, hi = fmin(x_max, 6.0f);
    float x = c * SQRT_PI >= s ? erfinv_approx(2.0f * u - 1.0f) : -sqrt(-log(u));
    if (!(x > lo && x < hi)) x = 0.5f * (lo + hi);
    for (int i = 0; i < 40; ++i) {
        float e = exp(-x * x);
        float f = fma(c * SQRT_PI, erfc(-x), s * e) - target;
        if (f == 0.0f) break;
        if (f > 0.0f) hi = x; else lo = x;
        float next = x - f / (2.0f * e * (c - x * s));
        if (!(next >= lo && next <= hi)) {
            next = 0.5f * (lo + hi); /* also where N' underflowed (NaN) */
        } else if (next == lo || next == hi || fabs(next - x) <= 4e-7f * fmax(1.0f, fabs(x))) {
            /* converged to a few ulps, or onto a bracket end: the root is there to float
             * precision (bisecting away from it would only cost iterations) */
            return next;
        }
        x = next;
    }
    return x;
}

/* A visible normal of the Beckmann distribution for wo (wo.z > 0), the construction of Heitz
 * and d'Eon 2014 with an exact inversion of its CDF (beckmann_visible_slope_x) instead of
 * their fitted approximation. Stretching wo by alpha maps the problem to alpha = 1, where the
 * microfacet slopes (x, y), with x along the azimuth of the stretched wo (at theta from the
 * normal), have the density exp(-x^2 - y^2) / pi, and a facet of slope (x, y) is seen from wo
 * with the weight max(0, cos theta - x sin theta) (its projected area over its area in the
 * plane). The visible slopes thus have the density ~ exp(-x^2) (cos theta - x sin theta)
 * exp(-y^2): y is independent of x, a Gaussian of variance 1/2 (y = erf^-1(2 u - 1)). The
 * slope rotated back and scaled by alpha is the facet's: h = (-sx, -sy, 1) / |...|. */
inline float3 beckmann_sample_visible_normal(float3 wo, float2 alpha, float2 u) {
    float3 v = normalize((float3)(alpha.x * wo.x, alpha.y * wo.y, wo.z));
    float s = sqrt(v.x * v.x + v.y * v.y);
    float cos_phi = 1.0f, sin_phi = 0.0f;
    if (s > 0.0f) {
        cos_phi = v.x / s;
        sin_phi = v.y / s;
    }
    float x = beckmann_visible_slope_x(v.z, s, u.x);
    float y = erfinv_approx(clamp(2.0f * u.y - 1.0f, -ONE_MINUS_EPSILON, ONE_MINUS_EPSILON));
    float sx = alpha.x * (cos_phi * x - sin_phi * y);
    float sy = alpha.y * (sin_phi * x + cos_phi * y);
    return normalize((float3)(-sx, -sy, 1.0f));
}

/* ---- by distribution ---- */

inline float microfacet_d(float3 h, float2 alpha, int distribution) {
    return distribution == MICROFACET_BECKMANN ? beckmann_d(h, alpha) : ggx_d(h, alpha);
}

/* L(w) = |w_z| (1 + 2 Lambda(w)) of the header comment. */
inline float microfacet_projected_roughness(float3 w, float2 alpha, int distribution) {
    return distribution == MICROFACET_BECKMANN ? beckmann_projected_roughness(w, alpha)
                                               : ggx_projected_roughness(w, alpha);
}

/* A normal drawn from the distribution of normals visible from wo (wo.z > 0), whose density
 * is D_wo(h) = G1(wo) max(0, wo.h) D(h) / wo_z = 2 max(0, wo.h) D(h) / (wo_z + L(wo)). */
inline float3 microfacet_sample_visible_normal(float3 wo, float2 alpha, float2 u,
                                               int distribution) {
    return distribution == MICROFACET_BECKMANN ? beckmann_sample_visible_normal(wo, alpha, u)
                                               : ggx_sample_visible_normal(wo, alpha, u);
}
