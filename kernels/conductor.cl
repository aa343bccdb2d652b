/* Conductors (metals): a complex index of refraction eta + i k per RGB channel, relative to the
 * outside medium, and a tint (color) that multiplies the Fresnel reflectance.
 *   conductor        a smooth mirror: weight = tint * F(cos theta_o), a delta lobe.
 *   rough conductor  GGX microfacets (Walter et al. 2007), anisotropic alpha_u along the
 *                    tangent and alpha_v along the bitangent, the height-correlated Smith
 *                    masking-shadowing term (Heitz 2014), and sampling of the distribution of
 *                    visible normals (Heitz 2018; the stretched hemisphere sampled with the
 *                    spherical-cap construction of Dupuy and Benyoub 2023), so a sample's
 *                    weight F G2 / G1 never exceeds F, even at grazing angles.
 *
 * Every GGX term is written with the projected roughness
 *     s(w) = sqrt(w_z^2 + alpha_u^2 w_x^2 + alpha_v^2 w_y^2),
 * for which Lambda(w) = (s(w) / w_z - 1) / 2, so
 *     G1(wo)     = 2 wo_z / (wo_z + s(wo)),
 *     G2(wo, wi) = 1 / (1 + Lambda(wo) + Lambda(wi)) = 2 wo_z wi_z / (s(wo) wi_z + s(wi) wo_z),
 *     f cos      = F D G2 / (4 wo_z)                  = F D wi_z / (2 (s(wo) wi_z + s(wi) wo_z)),
 *     pdf(wi)    = G1(wo) D (wo.h) / wo_z / (4 wo.h)  = D / (2 (wo_z + s(wo))),
 *     weight     = f cos / pdf = F wi_z (wo_z + s(wo)) / (s(wo) wi_z + s(wi) wo_z),
 * none of which divides by a cosine, so cos theta -> 0 stays finite. */

/* Alphas below this are raised to it: the lobe stays representable in float (D <= 3.2e7). */
#define GGX_MIN_ALPHA 1e-4f

/* Unpolarized Fresnel reflectance of a conductor per channel, exact for complex eta + i k
 * (the closed form of the complex Fresnel equations, as in pbrt's FrConductor). The real part
 * a^2 of the complex cosine is taken from whichever form does not cancel: for metals
 * t0 = eta^2 - k^2 - sin^2 is large and negative, and (a2b2 + t0) / 2 would lose digits. */
inline float3 fresnel_conductor(float cos_i, float3 eta, float3 k) {
    float c = clamp(cos_i, 0.0f, 1.0f);
    float c2 = c * c;
    float s2 = 1.0f - c2;
    float3 eta2 = eta * eta, k2 = k * k;
    float3 t0 = (eta2 - k2 - 1.0f) + c2; /* eta^2 - k^2 - sin^2, exact for eta = 1 at grazing */
    float3 a2b2 = sqrt(t0 * t0 + 4.0f * eta2 * k2); /* |n^2 - sin^2| */
    float3 a2_plus = 0.5f * (a2b2 + t0);
    float3 a2_minus = 2.0f * eta2 * k2 / fmax(a2b2 - t0, 1e-30f);
    float3 a2 = t0 >= 0.0f ? a2_plus : a2_minus;
    float3 a = sqrt(fmax(a2, 0.0f));
    float3 t1 = a2b2 + c2;
    float3 t2 = 2.0f * c * a;
    float3 rs = (t1 - t2) / fmax(t1 + t2, 1e-30f);
    float3 t3 = c2 * a2b2 + s2 * s2;
    float3 t4 = t2 * s2;
    float3 rp = rs * (t3 - t4) / fmax(t3 + t4, 1e-30f);
    return clamp(0.5f * (rs + rp), 0.0f, 1.0f);
}

inline float3 conductor_reflectance(__global const Material* m, float cos_i) {
    return V3(m->color) * fresnel_conductor(cos_i, V3(m->eta), V3(m->k));
}

inline bool conductor_sample(__global const Material* m, float3 wo, float4 u, BsdfSample* s) {
    if (wo.z <= 0.0f) return false;
    s->wi = (float3)(-wo.x, -wo.y, wo.z);
    s->weight = conductor_reflectance(m, wo.z);
    s->pdf = 0.0f;
    s->delta = 1;
    return true;
}

/* ---- GGX ---- */

inline float2 ggx_alphas(__global const Material* m) {
    return (float2)(fmax(m->alpha_u, GGX_MIN_ALPHA), fmax(m->alpha_v, GGX_MIN_ALPHA));
}

/* D(h) = 1 / (pi au av (hx^2/au^2 + hy^2/av^2 + hz^2)^2) for a unit h; q >= min(1, 1/a^2). */
inline float ggx_d(float3 h, float2 alpha) {
    if (h.z <= 0.0f) return 0.0f;
    float x = h.x / alpha.x, y = h.y / alpha.y;
    float q = x * x + y * y + h.z * h.z;
    return 1.0f / fmax(PI * alpha.x * alpha.y * q * q, 1e-30f);
}

/* s(w) of the header comment: w_z times sqrt(1 + alpha^2(phi) tan^2 theta). */
inline float ggx_projected_roughness(float3 w, float2 alpha) {
    float x = alpha.x * w.x, y = alpha.y * w.y;
    return sqrt(x * x + y * y + w.z * w.z);
}

/* A visible normal for wo (wo.z > 0): stretch wo to the alpha = 1 configuration, sample the
 * visible hemisphere there (a uniform point on the spherical cap z >= -v.z, offset by v) and
 * unstretch. */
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

inline bool rough_conductor_sample(__global const Material* m, float3 wo, float4 u, BsdfSample* s) {
    if (wo.z <= 0.0f) return false;
    float2 alpha = ggx_alphas(m);
    float3 h = ggx_sample_visible_normal(wo, alpha, u.xy);
    float wo_h = dot(wo, h);
    if (wo_h <= 0.0f) return false;
    float3 wi = 2.0f * wo_h * h - wo;
    if (wi.z <= 0.0f) return false; /* reflected below the horizon: the path is absorbed */
    float so = ggx_projected_roughness(wo, alpha);
    float si = ggx_projected_roughness(wi, alpha);
    s->wi = wi;
    /* the pdf from wo + wi, exactly as rough_conductor_pdf computes it, so MIS sees one value
     * for a direction whichever strategy produced it (at grazing angles and tiny alphas the
     * float32 round trip h -> wi -> h moves D by a few percent) */
    s->pdf = ggx_d(normalize(wo + wi), alpha) / (2.0f * (wo.z + so));
    s->weight = conductor_reflectance(m, wo_h) * (wi.z * (wo.z + so) / fmax(so * wi.z + si * wo.z, 1e-30f));
    s->delta = 0;
    return s->pdf > 0.0f;
}

inline float3 rough_conductor_eval(__global const Material* m, float3 wo, float3 wi) {
    if (wo.z <= 0.0f || wi.z <= 0.0f) return (float3)(0.0f);
    float2 alpha = ggx_alphas(m);
    float3 h = normalize(wo + wi);
    float so = ggx_projected_roughness(wo, alpha);
    float si = ggx_projected_roughness(wi, alpha);
    float g2_term = wi.z / fmax(2.0f * (so * wi.z + si * wo.z), 1e-30f);
    return conductor_reflectance(m, dot(wo, h)) * (ggx_d(h, alpha) * g2_term);
}

inline float rough_conductor_pdf(__global const Material* m, float3 wo, float3 wi) {
    if (wo.z <= 0.0f || wi.z <= 0.0f) return 0.0f;
    float2 alpha = ggx_alphas(m);
    float3 h = normalize(wo + wi);
    float so = ggx_projected_roughness(wo, alpha);
    return ggx_d(h, alpha) / (2.0f * (wo.z + so));
}
