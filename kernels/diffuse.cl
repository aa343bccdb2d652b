/* Diffuse reflection, sampled with the cosine-weighted hemisphere.
 * roughness 0: Lambert, f = albedo / pi.
 * roughness sigma > 0: Fujii's improved Oren-Nayar model (the model of Cycles' Oren-Nayar
 * closure, which Blender's Diffuse BSDF uses above roughness 0):
 *   f = albedo (A + B s / t),  A = 1 / (pi + (pi/2 - 2/3) sigma),  B = sigma A,
 *   s = dot(wi, wo) - cos_i cos_o,  t = max(cos_i, cos_o) where s > 0, else 1. */

/* f / albedo of Oren-Nayar, for directions above the surface. */
#ifdef HAS_MAT_DIFFUSE
inline float oren_nayar(float sigma, float3 wo, float3 wi) {
    float a = 1.0f / (M_PI_F + (0.5f * M_PI_F - 2.0f / 3.0f) * sigma);
    float s = dot(wi, wo) - wi.z * wo.z;
    float t = s > 0.0f ? fmax(wi.z, wo.z) : 1.0f;
    return a * (1.0f + sigma * s / t);
}

inline bool diffuse_sample(MaterialRef m, float3 wo, float4 u, BsdfSample* s) {
    if (wo.z <= 0.0f) return false;
    s->wi = sample_cosine_hemisphere(u.xy);
    s->pdf = cosine_hemisphere_pdf(s->wi.z);
    s->weight = V3(m->color);
    if (m->roughness > 0.0f && s->wi.z > 0.0f) {
        s->weight *= M_PI_F * oren_nayar(m->roughness, wo, s->wi); /* f cos / pdf */
    }
    s->delta = 0;
    return s->pdf > 0.0f;
}

inline float3 diffuse_eval(MaterialRef m, float3 wo, float3 wi) {
    if (wo.z <= 0.0f || wi.z <= 0.0f) return (float3)(0.0f);
    float f = m->roughness > 0.0f ? oren_nayar(m->roughness, wo, wi) : INV_PI;
    return V3(m->color) * (wi.z * f);
}

inline float diffuse_pdf(MaterialRef m, float3 wo, float3 wi) {
    return wo.z > 0.0f ? cosine_hemisphere_pdf(wi.z) : 0.0f;
}
#endif
