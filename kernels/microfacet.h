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
 *             (Lambda = (erf(a) - 1) / 2 + exp(-a^2) / (2 a sqrt(pi)), the exact form, its
 *             erf from beckmann_erfcx to float precision, not the rational fit of G1 by
 *             Walter et al. 2007),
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

/* the rough materials' (and the tests'): other scenes compile none of it */
#if defined(HAS_MAT_ROUGH_DIELECTRIC) || defined(HAS_MAT_ROUGH_CONDUCTOR) || defined(TEST_KERNELS)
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
    float2 cs = cos_sin_turn(u.x);
    float z = fma(1.0f - u.y, 1.0f + v.z, -v.z);
    float sin_theta = safe_sqrt(1.0f - z * z);
    float3 hs = (float3)(sin_theta * cs.x, sin_theta * cs.y, z) + v;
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

/* erfcx(z) = e^{z^2} erfc(z) for z >= 0, in the form of Abramowitz and Stegun 7.1.26,
 *     erfc(z) ~ e^{-z^2} t P(t),   t = 1 / (1 + p z) in (0, 1],
 * with one more term: P of degree 5 and p = 0.55, fitted here (Lawson's iteratively reweighted
 * least squares on 20000 points of t) to the minimax absolute error of erfc(z), which is
 * 1.7e-8 (4e-8 with the coefficients rounded to float; 7.1.26's own is 1.5e-7; evaluated in
 * float, e^{-z^2} erfcx(z) is within 2.4e-7 of erfc, 4 ulps near z = 0: tests/test_microfacet.py).
 * Every use below multiplies it by e^{-z^2}, so an absolute error in erfc is what they need;
 * one division and six fmas (PoCL's erfc, measured in a loop of calls: 8 times the cost of an
 * exp; erf 5 times). */
inline float beckmann_erfcx(float z) {
    float t = 1.0f / fma(0.55f, z, 1.0f);
    float p = fma(0.10732489f, t, -0.51803982f);
    p = fma(p, t, 0.75971681f);
    p = fma(p, t, -0.04142795f);
    p = fma(p, t, 0.39084277f);
    p = fma(p, t, 0.30158335f);
    return t * p;
}

/* L(w) of the header comment, |w_z| erf(a) + r e^{-a^2} / sqrt(pi) with erf(a) = 1 - e^{-a^2}
 * erfcx(a):  L = |w_z| - e^{-a^2} (|w_z| erfcx(a) - r / sqrt(pi)),  one exp. The error of the
 * erfc moves L by at most 2.4e-7 |w_z| <= 2.4e-7 L (measured with float rounding: 3.5e-7 of L
 * at most, from the normal to 1e-6 of the horizon); L >= |w_z| (Lambda >= 0) is kept exactly.
 * a = inf (r = 0: at the normal) gives |w_z|. The terms that the visible-normal sampler shares
 * (r = |alpha w_xy|, a, e^{-a^2}, erfcx(a)) come back through the pointers. */
inline float beckmann_projected_roughness_terms(float3 w, float2 alpha, float* r_out,
                                                float* a_out, float* e_out, float* erfcx_out) {
    float x = alpha.x * w.x, y = alpha.y * w.y;
    float r = sqrt(x * x + y * y);
    float z = fabs(w.z);
    float a = z / r; /* inf at r = 0 */
    float e = exp(-a * a);
    float erfcx = beckmann_erfcx(a);
    *r_out = r;
    *a_out = a;
    *e_out = e;
    *erfcx_out = erfcx;
    if (!(r > 0.0f)) return z;
    float l = fma(-e, fma(z, erfcx, -r * INV_SQRT_PI), z);
    return fmax(l, z);
}

inline float beckmann_projected_roughness(float3 w, float2 alpha) {
    float r, a, e, erfcx;
    return beckmann_projected_roughness_terms(w, alpha, &r, &a, &e, &erfcx);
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

/* Stopping rules of beckmann_visible_slope_x: a Halley step of at most BECKMANN_HALLEY_STOP
 * (relative to max(1, |x|)) or a Newton step of at most BECKMANN_NEWTON_STOP leaves an error
 * below float precision (cubic and quadratic convergence), so the iteration ends after it
 * without evaluating N again. BECKMANN_UPPER: the u above which it solves for the survival
 * (below). Measured in float32 on 400000 uniform (cos theta, u): 1.98 steps on average (1 in
 * 8%, 2 in 87%, 3 in 5%, 4 in 0.2%), never more than 4; on a grid of 97 incidences (0 to
 * 89.999 degrees) x 1656 u (dense in both tails, down to 2^-24) at most 6, and the largest
 * error of the CDF at the returned x, |C(x) - u|, 2.1e-7, as with the former bracketed
 * iteration to convergence (5-10 steps of erfc and exp each, and an erfc and an erf more). */
#define BECKMANN_HALLEY_STOP 3e-3f
#define BECKMANN_NEWTON_STOP 1e-4f
#define BECKMANN_MAX_STEPS 8
#define BECKMANN_UPPER 0.9f

/* The visible slope along wo's azimuth in the alpha = 1 configuration (below), for the
 * incidence (cos theta, sin theta) = (c, s), by inversion of its CDF:
 *     N(x) = c sqrt(pi) erfc(-x) + s e^{-x^2},   x <= a = c / s,   C(x) = N(x) / N(a),
 * N being twice the integral of e^{-t^2} (c - t s) up to x, N' = 2 e^{-x^2} (c - x s) > 0 below
 * a, where the density vanishes (linearly: 1 - C ~ (a - x)^2). With z = |x| and
 * erfc(z) = e^{-z^2} erfcx(z) (beckmann_erfcx), N costs one exp:
 *     x <= 0:  N = e^{-x^2} (k erfcx(-x) + s),          k = c sqrt(pi),
 *     x > 0:   N = 2k - phi(x),  phi(x) = e^{-x^2} (k erfcx(x) - s),
 * and for u near 1 the survival S = N(a) - N = phi(x) - phi(a) is taken from that
 * difference, without cancelling against N(a).
 *
 * First guess, in the erf domain b = erf(x) where Jakob 2014 ("An improved visible normal
 * sampling routine for the Beckmann distribution") iterates, N = k (1 + b) + s e^{-erf^-1(b)^2}
 * (linear in b at normal incidence): with the approximation e^{-erf^-1(b)^2} ~ 1 - b^2 of
 * Open Shading Language's testrender (also in Cycles; exact at b = 0 and +-1), N(x) = u N(a)
 * becomes the quadratic K b^2 - b + (1 + K - u Z) = 0, K = tan theta / sqrt(pi),
 * Z = (1 + B)(1 + K (1 - B)), B = erf(a), normalized by its own value at b = B so that u = 1
 * maps to B. Its root near u Z - 1, written without cancellation for any K (the discriminant
 * is D = (1 - 2 K B)^2 + 4 K (1 - u) Z), is b = -2 W / (1 + sqrt(D)) with
 * W = B (K B - 1) + (1 - u) Z, and x0 = erf^-1(b): exact at normal incidence, within 0.08 of C
 * everywhere (measured). Near the top, where that guess can land
 * within float noise of a for theta of 20-45 degrees, it is replaced by the top's own
 * asymptote: S(a - d) = 2 s int_0^d t e^{-(a - t)^2} dt >= s e^{-a^2} d^2 for d <= 2a, so
 * d_top = sqrt(S / (s e^{-a^2})) is at least the true distance and near it as u -> 1.
 *
 * Refinement: for u <= BECKMANN_UPPER, Halley's method on N(x) - u N(a) (cubic; N'' =
 * -2 e^{-x^2} (2 x (c - x s) + s) comes with the same exp); above, Newton's method on
 * sqrt(S(x)) - sqrt((1 - u) N(a)), which is close to linear in x near the top, so that the
 * double root of the density at a costs nothing (on N itself Newton and Halley crawl there,
 * and N - u N(a) cancels). Each step keeps a bracket [lo, hi] of the root and bisects where a
 * step leaves it. u is kept in [2^-24, 1 - 2^-24], so that [-4.5, min(a, 4.5)] brackets the
 * root (C(-4.5) < 2e-9).
 * a = c / s (+inf at normal incidence), e^{-a^2} and erfcx(a) come from the caller, which has
 * them from L(wo) (beckmann_projected_roughness_terms). */
inline float beckmann_visible_slope_x(float c, float s, float a, float e_a, float erfcx_a,
                                      float u) {
    u = clamp(u, 0x1p-24f, 1.0f - 0x1p-24f);
    float k = c * SQRT_PI;
    float phi_a = e_a * fma(k, erfcx_a, -s);
    float n_max = 2.0f * k - phi_a; /* N(a) = sqrt(pi) (c + L) */
    bool upper = u > BECKMANN_UPPER;
    float one_minus_u = 1.0f - u;
    float target = upper ? one_minus_u * n_max : u * n_max; /* of S, or of N */

    /* first guess */
    float kk = fmin(s / k, 1e3f); /* K; beyond 89.94 degrees the guess of 89.94 degrees */
    float erfc_a = e_a * erfcx_a, b_a = 1.0f - erfc_a;
    float z = (1.0f + b_a) * fma(kk, erfc_a, 1.0f);
    float kb = kk * b_a;
    float w = fma(one_minus_u, z, b_a * (kb - 1.0f));
    float disc = fma(4.0f * kk * one_minus_u, z, (1.0f - 2.0f * kb) * (1.0f - 2.0f * kb));
    float b = -2.0f * w / (1.0f + sqrt(disc));
    float x = erfinv_approx(clamp(b, -ONE_MINUS_EPSILON, ONE_MINUS_EPSILON));
    float lo = -4.5f, hi = fmin(a, 4.5f);
    if (upper) {
        float inv_se = 1.0f / (s * e_a); /* inf at normal incidence or far from grazing */
        float d_top = sqrt(target * inv_se);
        float d_noise = sqrt(0x1p-20f * n_max * inv_se); /* S below ~1e-6 N(a): float noise */
        if (!(a - x >= d_noise) && a * d_top <= 1.0f) x = a - d_top;
    }
    if (!(x > lo && x < hi)) x = 0.5f * (lo + hi);

    float sqrt_target = sqrt(target);
    for (int i = 0; i < BECKMANN_MAX_STEPS; ++i) {
        float e = exp(-x * x);
        float tail = e * beckmann_erfcx(fabs(x)); /* erfc(|x|) */
        float q = s > 0.0f ? s * (a - x) : c;    /* c - x s */
        float dn = 2.0f * e * q;                  /* N'(x) */
        float f, step, stop;
        if (!upper) {
            float n = x <= 0.0f ? fma(k, tail, s * e) : fma(-k, tail, fma(s, e, 2.0f * k));
            f = n - target;
            float half_d2 = -e * fma(2.0f * x, q, s); /* N'' / 2 */
            float den = fma(-f, half_d2, dn * dn);
            step = den > 0.5f * dn * dn ? f * dn / den : f / dn; /* Halley, else Newton */
            stop = BECKMANN_HALLEY_STOP;
        } else {
            float surv = x > 0.0f ? fma(k, tail, -s * e) - phi_a : n_max - fma(k, tail, s * e);
            float root_s = sqrt(fmax(surv, 0.0f));
            f = sqrt_target - root_s;        /* increasing in x, like N - target */
            step = 2.0f * f * root_s / dn;  /* d sqrt(S) / dx = -N' / (2 sqrt(S)) */
            stop = BECKMANN_NEWTON_STOP;
        }
        if (f > 0.0f) hi = x; else lo = x;
        float next = x - step;
        if (!(next >= lo && next <= hi)) next = 0.5f * (lo + hi); /* also NaN steps */
        bool done = fabs(next - x) <= stop * fmax(1.0f, fabs(x));
        x = next;
        if (done) break;
    }
    return x;
}

/* A visible normal of the Beckmann distribution for wo (wo.z > 0), the construction of Heitz
 * and d'Eon 2014 with an inversion of its CDF to float precision (beckmann_visible_slope_x).
 * Stretching wo by alpha maps the problem to alpha = 1, where the microfacet slopes (x, y),
 * with x along the azimuth of the stretched wo (at theta from the normal), have the density
 * exp(-x^2 - y^2) / pi, and a facet of slope (x, y) is seen from wo with the weight
 * max(0, cos theta - x sin theta) (its projected area over its area in the plane). The visible
 * slopes thus have the density ~ exp(-x^2) (cos theta - x sin theta) exp(-y^2): y is
 * independent of x, a Gaussian of variance 1/2 (y = erf^-1(2 u - 1)). The slope rotated back
 * and scaled by alpha is the facet's: h = (-sx, -sy, 1) / |...|. The stretched wo is
 * (alpha wo_xy, wo_z) = (r cos phi, r sin phi, wo_z), so cot theta = wo_z / r is the a of
 * L(wo), whose terms the slope's CDF shares; L(wo) is returned in *l_wo. */
inline float3 beckmann_sample_visible_normal(float3 wo, float2 alpha, float2 u, float* l_wo) {
    float r, a, e_a, erfcx_a;
    *l_wo = beckmann_projected_roughness_terms(wo, alpha, &r, &a, &e_a, &erfcx_a);
    float n = rsqrt(fma(r, r, wo.z * wo.z)); /* 1 / |stretched wo| */
    float cos_phi = 1.0f, sin_phi = 0.0f;
    if (r > 0.0f) {
        cos_phi = alpha.x * wo.x / r;
        sin_phi = alpha.y * wo.y / r;
    }
    float x = beckmann_visible_slope_x(wo.z * n, r * n, a, e_a, erfcx_a, u.x);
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
 * is D_wo(h) = G1(wo) max(0, wo.h) D(h) / wo_z = 2 max(0, wo.h) D(h) / (wo_z + L(wo)), and
 * L(wo) (*l_wo, the value microfacet_projected_roughness gives), which Beckmann's sampler
 * computes on the way. */
inline float3 microfacet_sample_visible_normal(float3 wo, float2 alpha, float2 u,
                                               int distribution, float* l_wo) {
    if (distribution == MICROFACET_BECKMANN) {
        return beckmann_sample_visible_normal(wo, alpha, u, l_wo);
    }
    *l_wo = ggx_projected_roughness(wo, alpha);
    return ggx_sample_visible_normal(wo, alpha, u);
}
#endif
